//! The whole per-frame chain (spec §0): layers, edges, fusion, superpixels, atomic edges,
//! occlusion edges, proposals, proposal features, regressor, ranking and the probability map.
//!
//! [`detect`] only chains the public stage functions of the other modules; every
//! intermediate result is shown to an observer ([`Stage`]) before its memory is reused, which
//! is how the host collects training data, the golden vectors hash every stage, and tests
//! look inside. All memory is the caller's: [`scratch_len`] bytes of scratch and the outputs.
//!
//! Order: with [`FusionMode::FarToNear`] (the paper) the layers run far to near, each right
//! after its edges were added to the running fusion sum; with [`FusionMode::FullCrop`] (the
//! release) every layer's edges are summed first and each layer then reads its crop of the
//! full sum. Layer stages run in the layer's working coordinates; proposals come out in frame
//! coordinates and are pooled over the layers (B^f); the frame-level occlusion edge map that
//! the proposal features read is the pixel-wise maximum of the layers' maps.

use crate::arena::{bytes_for, Arena};
use crate::atomic_edges::{self, AtomicEdge};
use crate::bundle::Bundle;
use crate::config::{FusionMode, PipelineConfig};
use crate::edge_forest::detect::{self as edges, resize, resize_rgb, EdgeConfig};
use crate::edge_forest::model::EdgeForestModel;
use crate::edge_forest::orient;
use crate::error::ModelError;
use crate::layers::LayerFrame;
use crate::occlusion::{self, OcclusionModel};
use crate::prob_map::{self, ProbConfig, ScoredBox};
use crate::proposal_features::{self, PROPOSAL_FEATURES};
use crate::proposals::edge_boxes::{self, EdgeBoxConfig};
use crate::proposals::prior::SizePrior;
use crate::proposals::{Proposal, ProposalCount};
use crate::regressor::{self, RegressionForest};
use crate::superpixels::{self, SuperpixelConfig};
use crate::{affinity, fusion, triangle, ucm, Error, ImageView, Rect};

/// The models of a bundle. The occlusion classifier and the regressor are optional so that
/// the trainer can run the chain before they exist; [`detect`] stops where a model is missing.
#[derive(Clone, Copy, Debug)]
pub struct Models<'a> {
    /// Frame size, camera, layers.
    pub config: PipelineConfig,
    /// The structured edge forest.
    pub edges: EdgeForestModel<'a>,
    /// The pseudo-distance size prior of the proposals.
    pub prior: SizePrior<'a>,
    /// The occlusion-edge classifier.
    pub occlusion: Option<OcclusionModel<'a>>,
    /// The proposal regressor.
    pub regressor: Option<RegressionForest<'a>>,
}

impl<'a> Models<'a> {
    /// Every model of a complete bundle; a missing section is an error.
    pub fn from_bundle(bytes: &'a [u8]) -> Result<Self, ModelError> {
        let m = Self::partial(bytes)?;
        if m.occlusion.is_none() && !m.config.plain_edges {
            return Err(ModelError::MissingSection {
                tag: occlusion::TAG,
            });
        }
        if m.regressor.is_none() {
            return Err(ModelError::MissingSection {
                tag: regressor::TAG,
            });
        }
        Ok(m)
    }

    /// The models of a bundle that may lack the occlusion classifier and the regressor (a
    /// bundle in training).
    pub fn partial(bytes: &'a [u8]) -> Result<Self, ModelError> {
        let b = Bundle::parse(bytes)?;
        let optional = |tag| match b.section(tag) {
            Ok(_) => Ok(true),
            Err(ModelError::MissingSection { .. }) => Ok(false),
            Err(e) => Err(e),
        };
        let config = PipelineConfig::from_bundle(&b)?;
        let prior = SizePrior::from_bundle(&b)?;
        if prior.layer_limits() != 0 && prior.layer_limits() != config.layers().len() {
            return Err(ModelError::Malformed {
                tag: crate::proposals::PRIOR_TAG,
                what: "layer limit count differs from the bundle's layer count",
            });
        }
        Ok(Self {
            config,
            edges: EdgeForestModel::from_bundle(&b)?,
            prior,
            occlusion: if optional(occlusion::TAG)? {
                Some(OcclusionModel::from_bundle(&b)?)
            } else {
                None
            },
            regressor: if optional(regressor::TAG)? {
                Some(RegressionForest::from_bundle(&b)?)
            } else {
                None
            },
        })
    }
}

/// How a layer's occlusion edge map is formed from the classifier's per-edge score s and the
/// fused edge strength E of the edge's pixels (spec §4).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum OcclusionBlend {
    /// s · E, normalised by the layer's maximum: only edges the classifier believes are
    /// occlusion edges keep their strength.
    Product,
    /// The release's F = s² + (1 − s) · U with U = E on boundary pixels (or, with the
    /// bundle's `ucm_contours`, the ultrametric contour map of [`crate::ucm`]), normalised by
    /// the maximum: every boundary keeps its strength, occlusion edges are boosted.
    Release,
}

/// Run-time settings and capacities; defaults follow the reference where it has one.
#[derive(Clone, Copy, Debug)]
pub struct DetectorConfig {
    /// Edge detection per layer (unthinned: the superpixels want the soft map).
    pub edges: EdgeConfig,
    /// Superpixels per layer.
    pub superpixels: SuperpixelConfig,
    /// Edge-box search per layer.
    pub edge_boxes: EdgeBoxConfig,
    /// Ranking and the probability map.
    pub prob: ProbConfig,
    /// Occlusion edge map of a layer.
    pub occlusion_blend: OcclusionBlend,
    /// Triangle radius that spreads the frame's occlusion map into the probability map's
    /// background, and the fused edges into its dense tie-break image (at most
    /// [`triangle::MAX_RADIUS`]).
    pub background_radius: usize,
    /// Block size (pixels) of the coarse term of the probability map's dense tie-break image.
    pub background_block: usize,
    /// Triangle radius, in blocks, of that coarse term (at most [`triangle::MAX_RADIUS`]).
    pub background_block_radius: usize,
    /// Largest value (Q0.16) of the frame-wide contrast floor of the dense tie-break image:
    /// the frame's luma contrast per block, normalised to its maximum and scaled to this. The
    /// dense image is at least this floor everywhere, so the pixels no layer reaches (beyond
    /// R_1 and the coarse term's spread) are still ordered instead of tied at 0. 0 = none.
    pub contrast_ceiling: u16,
    /// Triangle radius, in blocks of [`DetectorConfig::background_block`] pixels, of that
    /// floor (at most [`triangle::MAX_RADIUS`]).
    pub contrast_radius: usize,
    /// Pixels per superpixel: a layer of n pixels asks for n / this regions.
    pub superpixel_area: usize,
    /// Most superpixels per layer.
    pub max_regions: usize,
    /// Most atomic edges per layer (more are counted in [`Report::atomic_edge_overflow`]).
    pub max_atomic_edges: usize,
    /// Most proposals kept per layer.
    pub proposals_per_layer: usize,
    /// Most proposals pooled over the layers (B^f).
    pub max_proposals: usize,
}

impl Default for DetectorConfig {
    fn default() -> Self {
        Self {
            edges: EdgeConfig {
                thin: false,
                ..EdgeConfig::default()
            },
            superpixels: SuperpixelConfig::default(),
            edge_boxes: EdgeBoxConfig::default(),
            prob: ProbConfig::default(),
            occlusion_blend: OcclusionBlend::Release,
            // About the height of a far obstacle: its interior gets a share of its outline.
            background_radius: 8,
            // 8 x 8 blocks spread over 8 blocks: about 64 px, the size of a near obstacle, so
            // its flat interior and the road around it still get a graded level.
            background_block: 8,
            background_block_radius: 8,
            // A sixteenth of the dense image's range (16 of the tie band's 256 levels): on 40
            // validation frames (`tod synth --test 40 --seed 77`) the pixel metrics were the
            // same with 0, 2048 and 4096, and FPR95 rose from 8192 on (0.501 -> 0.513 at 8192,
            // 0.588 at 16384), where the floor outranks the layers' own weak evidence. Two
            // blocks (16 px) carry a near obstacle's outline into its flat faces.
            contrast_ceiling: 4096,
            contrast_radius: 2,
            // With superpixel_area this holds a 1.6 Mpixel layer; 3/4 of it is the target.
            // 16 x 16 pixels: tiny far obstacles (10-20 px) still get their own regions.
            superpixel_area: 256,
            max_regions: 8192,
            // About 3 atomic edges per region in a planar adjacency graph: the shipped
            // bundle's layers have at most 7.5 k on 140 synthetic frames (about 3000
            // regions), 4.5 k on the real frames; more are counted, not dropped silently.
            max_atomic_edges: 16384,
            // The release's maxBoxes is 1e4 per call; 2000 per layer keep the regressor's
            // work bounded and are more than the 1000 the evaluation ranks.
            proposals_per_layer: 2000,
            max_proposals: 6000,
        }
    }
}

/// What a frame produced and which capacities overflowed.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Report {
    /// Superpixels per layer.
    pub regions: [usize; crate::layers::MAX_LAYERS],
    /// Atomic edges per layer.
    pub atomic_edges: [usize; crate::layers::MAX_LAYERS],
    /// Atomic edges beyond [`DetectorConfig::max_atomic_edges`], summed over layers.
    pub atomic_edge_overflow: usize,
    /// Proposals beyond [`DetectorConfig::proposals_per_layer`], summed over layers.
    pub layer_proposal_overflow: usize,
    /// Edge groups beyond the Edge Boxes group capacity (`EdgeBoxConfig::max_groups`), left
    /// ungrouped, summed over layers.
    pub edge_group_overflow: usize,
    /// Affinity links beyond `EdgeBoxConfig::max_affinities`, left out, summed over layers.
    pub affinity_overflow: usize,
    /// Proposals beyond [`DetectorConfig::max_proposals`].
    pub proposal_overflow: usize,
    /// Proposals scored (B^f, or the boxes given from outside).
    pub proposals: usize,
    /// Ranked boxes written to [`Output::boxes`] (every proposal that survived the NMS, up
    /// to [`ProbConfig::max_kept`]).
    pub detections: usize,
    /// The leading ranked boxes scoring above [`ProbConfig::min_score`]: the ones the
    /// probability map sums.
    pub strong: usize,
    /// Boxes scoring above [`ProbConfig::min_score`] that the NMS would have kept but that
    /// came after [`ProbConfig::max_kept`] ranked boxes: missing from the box list and from
    /// the probability map.
    pub detection_overflow: usize,
}

impl Report {
    /// True when any capacity overflowed (results are still valid, but incomplete).
    pub fn overflowed(&self) -> bool {
        self.atomic_edge_overflow
            + self.layer_proposal_overflow
            + self.edge_group_overflow
            + self.affinity_overflow
            + self.proposal_overflow
            + self.detection_overflow
            > 0
    }
}

/// The caller's output buffers.
#[derive(Debug)]
pub struct Output<'o> {
    /// Obstacle probability per frame pixel, **u16 Q0.16** (65535 = 1), `width · height`.
    pub prob: &'o mut [u16],
    /// Ranked detections, best first.
    pub boxes: &'o mut [ScoredBox],
}

/// An intermediate result, shown to the observer of [`detect`].
#[derive(Clone, Copy, Debug)]
pub enum Stage<'s> {
    /// A layer's working image (its crop of the frame, resampled).
    LayerImage {
        /// Layer index, 0 = nearest.
        layer: usize,
        /// Where it sits in the frame.
        frame: LayerFrame,
        /// The image.
        rgb: ImageView<'s, [u8; 3]>,
    },
    /// The edge map of the [`shared_layer`] (the nearest layer at the frame's scale, R_1 when
    /// every layer is), **Q0.16**, computed once: the edge maps of the other layers at the
    /// frame's scale are cut from it.
    SharedEdges {
        /// The map.
        edges: ImageView<'s, u16>,
    },
    /// A layer's own edge map E_k, **Q0.16**.
    LayerEdges {
        /// Layer index.
        layer: usize,
        /// The map.
        edges: ImageView<'s, u16>,
    },
    /// A layer's fused edge map Ê_k, **Q0.16** normalised to its maximum.
    Fused {
        /// Layer index.
        layer: usize,
        /// The map.
        edges: ImageView<'s, u16>,
    },
    /// A layer's superpixel labels.
    Superpixels {
        /// Layer index.
        layer: usize,
        /// Labels 0..regions.
        labels: ImageView<'s, u16>,
        /// Region count.
        regions: usize,
    },
    /// A layer's atomic edges.
    AtomicEdges {
        /// Layer index.
        layer: usize,
        /// Per pixel 0 or 1 + the edge's index.
        edge_id: ImageView<'s, u16>,
        /// The edges.
        table: &'s [AtomicEdge],
    },
    /// The occlusion features of a layer's atomic edges.
    OcclusionFeatures {
        /// Layer index.
        layer: usize,
        /// One vector per atomic edge.
        features: &'s [[i32; occlusion::FEATURES]],
    },
    /// A layer's occlusion edge map O_k, **Q0.16**.
    Occlusion {
        /// Layer index.
        layer: usize,
        /// The map.
        map: ImageView<'s, u16>,
    },
    /// A layer's proposals, frame coordinates, best first.
    LayerProposals {
        /// Layer index.
        layer: usize,
        /// The boxes.
        boxes: &'s [Proposal],
    },
    /// The frame's occlusion edge map (maximum over layers), **Q0.16**.
    FrameOcclusion {
        /// The map.
        map: ImageView<'s, u16>,
    },
    /// The pooled proposals and their features.
    Features {
        /// The boxes.
        boxes: &'s [Proposal],
        /// One vector per box.
        features: &'s [[i32; PROPOSAL_FEATURES]],
    },
    /// The regressor's score per pooled proposal, **Q0.16**.
    Scores {
        /// One per box.
        scores: &'s [u16],
    },
    /// The ranked detections.
    Ranked {
        /// Best first.
        boxes: &'s [ScoredBox],
    },
    /// The probability map.
    Probability {
        /// **Q0.16**.
        map: ImageView<'s, u16>,
    },
}

/// Largest working size over the layers, in pixels.
fn largest_layer(config: &PipelineConfig) -> usize {
    config
        .layers()
        .iter()
        .map(|l| {
            let (w, h) = l.working_size();
            w * h
        })
        .fold(1, usize::max)
}

/// Stage bytes of [`dense_map`].
fn background_scratch_len(models: &Models<'_>, cfg: &DetectorConfig) -> usize {
    let c = &models.config;
    let base = c.layers().first().map_or(Rect::default(), |l| l.rect);
    let bw = base.w as usize;
    let (gw, gh) = background_grid(cfg, c.width, c.height);
    bytes_for::<u16>(bw * base.h as usize)
        + 3 * bytes_for::<u16>(gw * gh)
        + bytes_for::<u64>(gw)
        + bytes_for::<u16>(CONTRAST_ROWS * c.width)
        + bytes_for::<u32>(background_tmp_len(cfg, bw, gw))
}

/// What a stage's working memory may overlap besides the stage region, while it runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Reuse {
    /// The shared edges: first in the scratch, held for the whole frame.
    Shared,
    /// A buffer held for the whole frame, outside the layer planes.
    Held,
    /// A layer plane ([`LAYER_PLANES`]): held, but free between certain stages.
    Plane,
    /// The stage region only.
    Stage,
    /// The stage region and the fused, label and edge-id planes (free while a layer's edges
    /// are computed and summed).
    Tail,
    /// The stage region and every layer plane but the occlusion map and the orientation
    /// (free once the occlusion map is made: its merge, the orientation and Edge Boxes).
    Planes,
    /// The stage region and every layer plane (free after the last layer).
    All,
    /// Everything but the shared edges (and the frame it reads): the shared layer's edges are
    /// computed first, before anything else is held.
    Frame,
}

/// One buffer of [`detect`]'s scratch, for reports of where the memory goes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ScratchPart {
    /// What it holds.
    pub name: &'static str,
    /// Its bytes (alignment included).
    pub bytes: usize,
    /// `false`: held for the whole frame; `true`: a stage's working memory (stages run one at
    /// a time in the region they share, each also over the free memory `reuse` names).
    pub stage: bool,
    /// Where it lives.
    pub reuse: Reuse,
}

/// Entries of [`scratch_parts`].
pub const SCRATCH_PARTS: usize = 28;

/// The layer planes that lie, in this order, in one block ahead of the stage region: the
/// occlusion map and the orientation (first, so that Edge Boxes can read them while it works
/// over the rest), the working image, the layer's own edges, its fused edges, superpixel
/// labels and atomic-edge ids.
pub const LAYER_PLANES: usize = 7;

/// Bytes of the layer plane block for layers of at most `n` working pixels.
const fn planes_len(n: usize) -> usize {
    2 * bytes_for::<u16>(n) + free_planes_len(n)
}

/// Bytes of the planes after the occlusion map and the orientation (the [`Reuse::Planes`]
/// credit).
const fn free_planes_len(n: usize) -> usize {
    bytes_for::<[u8; 3]>(n) + 4 * bytes_for::<u16>(n)
}

/// Bytes of the fused, label and edge-id planes (the [`Reuse::Tail`] credit).
const fn tail_planes_len(n: usize) -> usize {
    3 * bytes_for::<u16>(n)
}

/// [`detect`]'s scratch buffer by buffer: the ones held for the whole frame, then each
/// stage's working memory (the largest over the layers where it runs per layer).
pub fn scratch_parts(models: &Models<'_>, cfg: &DetectorConfig) -> [ScratchPart; SCRATCH_PARTS] {
    let c = &models.config;
    let base = c.layers().first().map_or(0, fusion::scratch_elems);
    let sharing = shared_layer(c);
    let shared = sharing
        .and_then(|k| c.layers().get(k))
        .map_or(0, |l| bytes_for::<u16>(fusion::scratch_elems(l)));
    let shared_edges = sharing.and_then(|k| c.layers().get(k)).map_or(0, |l| {
        let (w, h) = l.working_size();
        edges::detect_scratch_len(&cfg.edges, w, h)
    });
    let n = largest_layer(c);
    let e = cfg.max_atomic_edges;
    let frame = c.width * c.height;
    let base_px = c.layers().first().map_or(0, |l| l.rect.area() as usize);
    let mut layer = [0usize; 8];
    for l in c.layers() {
        let (w, h) = l.working_size();
        // With a shared layer, the layers at the frame's scale cut their edges from its.
        let own_edges = sharing.is_none() || l.shift != 0;
        let each = [
            if own_edges {
                edges::detect_scratch_len(&cfg.edges, w, h)
            } else {
                0
            },
            superpixels::scratch_len(&cfg.superpixels, w, h),
            atomic_edges::scratch_len(w, h, cfg.max_regions),
            bytes_for::<[i32; occlusion::FEATURES]>(cfg.max_atomic_edges)
                + occlusion::scratch_len(w, h, cfg.max_regions, cfg.max_atomic_edges),
            if c.ucm_contours {
                let affinity = c.ucm_affinity.then_some((w, h));
                ucm_stage_len(cfg.max_regions, cfg.max_atomic_edges, affinity)
            } else {
                0
            },
            orient::scratch_len(w, h),
            edge_boxes::scratch_len(&cfg.edge_boxes, w, h, cfg.proposals_per_layer),
            bytes_for::<u16>(fusion::scratch_elems(l)),
        ];
        for (m, x) in layer.iter_mut().zip(each) {
            *m = (*m).max(x);
        }
    }
    let part = |name, bytes, reuse| ScratchPart {
        name,
        bytes,
        stage: !matches!(reuse, Reuse::Shared | Reuse::Held | Reuse::Plane),
        reuse,
    };
    use Reuse::*;
    [
        part("shared edges (frame-scale layers)", shared, Shared),
        part("fusion sum over R_1", bytes_for::<u16>(base), Held),
        part("occlusion map over R_1", bytes_for::<u16>(base_px), Held),
        part(
            "pooled proposals",
            bytes_for::<Proposal>(cfg.max_proposals),
            Held,
        ),
        part(
            "layer proposals",
            bytes_for::<Proposal>(cfg.proposals_per_layer),
            Held,
        ),
        part("atomic edge table", bytes_for::<AtomicEdge>(e), Held),
        part("atomic edge scores", bytes_for::<u16>(e), Held),
        part(
            "proposal feature vectors",
            bytes_for::<[i32; PROPOSAL_FEATURES]>(cfg.max_proposals),
            Held,
        ),
        part("proposal scores", bytes_for::<u16>(cfg.max_proposals), Held),
        part("layer occlusion map", bytes_for::<u16>(n), Plane),
        part("layer orientation", bytes_for::<u16>(n), Plane),
        part("layer working image", bytes_for::<[u8; 3]>(n), Plane),
        part("layer edges", bytes_for::<u16>(n), Plane),
        part("layer fused edges", bytes_for::<u16>(n), Plane),
        part("layer superpixel labels", bytes_for::<u16>(n), Plane),
        part("layer atomic edge ids", bytes_for::<u16>(n), Plane),
        part("edge detector, shared layer", shared_edges, Frame),
        part("edge detector", layer[0], Tail),
        part("superpixels", layer[1], Stage),
        part("atomic edges", layer[2], Stage),
        part("occlusion features and edges", layer[3], Stage),
        part("UCM", layer[4], Stage),
        part("orientation", layer[5], Planes),
        part("edge boxes", layer[6], Planes),
        part("fusion crop", layer[7], Tail),
        part(
            "proposal features (frame occlusion map, R_1 integral)",
            bytes_for::<u16>(frame)
                + proposal_features::scratch_len_within(
                    c.width,
                    c.height,
                    c.layers().first().map_or(Rect::default(), |l| l.rect),
                ),
            All,
        ),
        part(
            "ranking",
            bytes_for::<u16>(frame) + prob_map::rank_scratch_len(cfg.max_proposals),
            All,
        ),
        part(
            "background, dense image, probability map",
            2 * bytes_for::<u16>(frame)
                + bytes_for::<u32>(triangle::scratch_len(c.width, cfg.background_radius))
                    .max(prob_map::map_scratch_len(c.width, c.height))
                    .max(background_scratch_len(models, cfg)),
            All,
        ),
    ]
}

/// The layer whose edges are computed once and cut for the other layers at the frame's
/// scale: the nearest layer at that scale (its rectangle holds every farther layer's), when
/// at least one more layer is at that scale. With every layer at the frame's scale it is R_1.
pub fn shared_layer(c: &PipelineConfig) -> Option<usize> {
    let layers = c.layers();
    let first = layers.iter().position(|l| l.shift == 0)?;
    layers
        .iter()
        .skip(first + 1)
        .any(|l| l.shift == 0)
        .then_some(first)
}

/// How [`detect`] lays out its scratch: the shared edges first; then, for the rest of the
/// frame, the held buffers, the layer plane block and the stage region. Before any of those
/// is in use, the shared layer's edges are computed over everything after the shared edges.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ScratchLayout {
    /// Bytes of the shared edges (0 without a shared layer).
    pub shared: usize,
    /// Bytes the shared layer's edge detector needs after them.
    pub shared_stage: usize,
    /// Bytes held for the frame besides the shared edges and the layer planes.
    pub held: usize,
    /// Bytes of the layer plane block.
    pub planes: usize,
    /// Bytes of the stage region.
    pub stage: usize,
}

impl ScratchLayout {
    /// Bytes [`detect`] needs.
    pub const fn total(&self) -> usize {
        let rest = self.held + self.planes + self.stage;
        self.shared
            + if rest > self.shared_stage {
                rest
            } else {
                self.shared_stage
            }
    }
}

/// The layout of [`detect`]'s scratch for the bundle's frame size.
pub fn scratch_layout(models: &Models<'_>, cfg: &DetectorConfig) -> ScratchLayout {
    let parts = scratch_parts(models, cfg);
    let n = largest_layer(&models.config);
    let (planes, free, tail) = (planes_len(n), free_planes_len(n), tail_planes_len(n));
    let mut layout = ScratchLayout {
        shared: 0,
        shared_stage: 0,
        held: 0,
        planes,
        stage: 0,
    };
    for p in &parts {
        match p.reuse {
            Reuse::Shared => layout.shared = p.bytes,
            Reuse::Held => layout.held += p.bytes,
            Reuse::Plane => {}
            Reuse::Frame => layout.shared_stage = p.bytes,
            Reuse::Stage => layout.stage = layout.stage.max(p.bytes),
            Reuse::Tail => layout.stage = layout.stage.max(p.bytes.saturating_sub(tail)),
            Reuse::Planes => layout.stage = layout.stage.max(p.bytes.saturating_sub(free)),
            Reuse::All => layout.stage = layout.stage.max(p.bytes.saturating_sub(planes)),
        }
    }
    layout
}

/// Scratch bytes [`detect`] needs for the bundle's frame size.
pub fn scratch_len(models: &Models<'_>, cfg: &DetectorConfig) -> usize {
    scratch_layout(models, cfg).total()
}

/// The working memory of one frame.
struct Run<'m, 'a> {
    models: &'m Models<'m>,
    cfg: &'m DetectorConfig,
    base: Rect,
    /// Fusion sum over R_1, Q2.14.
    acc: &'a mut [u16],
    /// The edges of the [`shared_layer`] (Q0.16, over its rectangle `shared_rect`): the edges
    /// of every other layer at the frame's scale are cut from it.
    shared: Option<&'a mut [u16]>,
    shared_rect: Rect,
    /// The frame occlusion map over R_1 (`base`), Q0.16 (maximum over layers); the frame's
    /// map is 0 outside R_1, as every layer lies inside it.
    frame_occ: &'a mut [u16],
    /// Pooled proposals B^f and how many are in use.
    pool: &'a mut [Proposal],
    pooled: usize,
    table: &'a mut [AtomicEdge],
    edge_scores: &'a mut [u16],
    props: &'a mut [Proposal],
    /// Pixels of the largest working image (the planes' size).
    n: usize,
    /// The layer plane block (carved by [`carve`]) and the stage region after it.
    block: &'a mut [u8],
    report: Report,
}

/// The layer plane block, carved: the occlusion map and the orientation, the working image
/// and the layer's own edges, then the rest of the block (`tail`: fused edges, labels, edge
/// ids and the stage region, see [`split_tail`]).
struct Planes<'b> {
    occ: &'b mut [u16],
    orient: &'b mut [u16],
    rgb: &'b mut [[u8; 3]],
    own: &'b mut [u16],
    tail: &'b mut [u8],
}

/// The fused edges, superpixel labels, atomic-edge ids (`n` each) and the stage region of a
/// [`Planes::tail`].
#[allow(clippy::type_complexity)]
fn split_tail(
    tail: &mut [u8],
    n: usize,
) -> Result<(&mut [u16], &mut [u16], &mut [u16], &mut [u8]), Error> {
    let mut a = Arena::new(tail);
    let fused = a.take_uncleared(n)?;
    let labels = a.take_uncleared(n)?;
    let edge_id = a.take_uncleared(n)?;
    Ok((fused, labels, edge_id, a.rest()))
}

/// A layer's crop of the frame at its working scale.
fn working_image(
    rgb: ImageView<'_, [u8; 3]>,
    layer: &LayerFrame,
    out: &mut [[u8; 3]],
) -> Result<(), Error> {
    let (ww, wh) = layer.working_size();
    let crop = rgb.crop(layer.rect)?;
    if (ww, wh) != (crop.width(), crop.height()) {
        return resize_rgb(crop, ww, wh, out);
    }
    // At the frame's scale the resampling is the identity (every source position is a whole
    // pixel): the rows are copied.
    let got = out.len();
    let rows = out
        .get_mut(..ww * wh)
        .ok_or(Error::BufferTooSmall {
            needed: ww * wh,
            got,
        })?
        .chunks_exact_mut(ww);
    for (dst, src) in rows.zip(crop.rows()) {
        dst.copy_from_slice(src);
    }
    Ok(())
}

/// The layer plane block `block` carved for planes of `n` pixels (the same places every
/// time: the planes keep their contents between calls unless a stage over the whole block
/// overwrote them).
fn carve(block: &mut [u8], n: usize) -> Result<Planes<'_>, Error> {
    let (occ, orient, rest) = carve_front(block, n)?;
    let mut a = Arena::new(rest);
    let rgb = a.take_uncleared(n)?;
    let own = a.take_uncleared(n)?;
    Ok(Planes {
        occ,
        orient,
        rgb,
        own,
        tail: a.rest(),
    })
}

/// The occlusion map and orientation planes at the front of the block, and the rest of it
/// (the planes [`carve`] places after them, then the stage region).
#[allow(clippy::type_complexity)]
fn carve_front(block: &mut [u8], n: usize) -> Result<(&mut [u16], &mut [u16], &mut [u8]), Error> {
    let mut a = Arena::new(block);
    let occ = a.take_uncleared(n)?;
    let orient = a.take_uncleared(n)?;
    Ok((occ, orient, a.rest()))
}

impl Run<'_, '_> {
    /// Working image and own edges of layer `k`, added to the fusion sum.
    fn layer_edges(
        &mut self,
        rgb: ImageView<'_, [u8; 3]>,
        k: usize,
        observe: &mut dyn FnMut(&Stage<'_>),
    ) -> Result<(), Error> {
        let layer = self.models.config.layers()[k];
        let (ww, wh) = layer.working_size();
        let n = ww * wh;
        let planes = carve(&mut *self.block, self.n)?;
        working_image(rgb, &layer, planes.rgb)?;
        let img = ImageView::new(&planes.rgb[..n], ww, wh)?;
        observe(&Stage::LayerImage {
            layer: k,
            frame: layer,
            rgb: img,
        });
        match self.shared.as_deref() {
            // At the frame's scale a layer's edges are those of R_1 inside its rectangle
            // (up to the forest's border context): cut, not recomputed.
            Some(shared) if layer.shift == 0 => {
                fusion::cut(shared, self.shared_rect, layer.rect, &mut planes.own[..n])?
            }
            // The fused, label and edge-id planes are free while the edges are computed.
            _ => edges::detect(
                &self.models.edges,
                &self.cfg.edges,
                img,
                &mut *planes.tail,
                &mut *planes.own,
            )?,
        }
        let own = ImageView::new(&planes.own[..n], ww, wh)?;
        observe(&Stage::LayerEdges {
            layer: k,
            edges: own,
        });
        let tmp = Arena::new(&mut *planes.tail).take::<u16>(fusion::scratch_elems(&layer))?;
        fusion::accumulate(self.acc, self.base, &layer, own, tmp)
    }

    /// Everything after the fusion for layer `k`: superpixels, atomic edges, occlusion
    /// features, and (with the classifier) the occlusion map and, when `search`, proposals.
    fn layer_rest(
        &mut self,
        k: usize,
        search: bool,
        observe: &mut dyn FnMut(&Stage<'_>),
    ) -> Result<(), Error> {
        let layer = self.models.config.layers()[k];
        let (ww, wh) = layer.working_size();
        let n = ww * wh;
        let Planes {
            occ,
            orient,
            rgb,
            own,
            tail,
        } = carve(&mut *self.block, self.n)?;
        let (fused_plane, labels_plane, id_plane, stage) = split_tail(tail, self.n)?;
        fusion::extract(self.acc, self.base, &layer, fused_plane)?;
        let fused = ImageView::new(&fused_plane[..n], ww, wh)?;
        observe(&Stage::Fused {
            layer: k,
            edges: fused,
        });
        if self.models.config.plain_edges {
            occ[..n].copy_from_slice(&fused_plane[..n]);
            return self.search(k, search, observe);
        }
        let img = ImageView::new(&rgb[..n], ww, wh)?;
        // Superpixels of about the same size in every layer: the far layers' small
        // obstacles need small regions as much as the near ones.
        let sp = SuperpixelConfig {
            k: superpixel_count(self.cfg, n),
            ..self.cfg.superpixels
        };
        let regions = superpixels::segment(&sp, img, fused, &mut *stage, &mut labels_plane[..n])?;
        if regions > self.cfg.max_regions {
            return Err(Error::BufferTooSmall {
                needed: regions,
                got: self.cfg.max_regions,
            });
        }
        self.report.regions[k] = regions;
        let labels = ImageView::new(&labels_plane[..n], ww, wh)?;
        observe(&Stage::Superpixels {
            layer: k,
            labels,
            regions,
        });
        let count = atomic_edges::extract(
            labels,
            regions,
            fused,
            &mut *stage,
            &mut id_plane[..n],
            self.table,
        )?;
        self.report.atomic_edges[k] = count.count;
        self.report.atomic_edge_overflow += count.overflow;
        let table = &self.table[..count.count];
        let edge_id = ImageView::new(&id_plane[..n], ww, wh)?;
        observe(&Stage::AtomicEdges {
            layer: k,
            edge_id,
            table,
        });
        // The features live in the stage region, ahead of the stage's own scratch: the
        // classifier reads them once, right after.
        let mut arena = Arena::new(&mut *stage);
        let feats: &mut [[i32; occlusion::FEATURES]] = arena.take(count.count)?;
        let tmp = arena.rest();
        occlusion::features(img, fused, labels, regions, edge_id, table, tmp, feats)?;
        observe(&Stage::OcclusionFeatures {
            layer: k,
            features: feats,
        });
        let Some(model) = self.models.occlusion.as_ref() else {
            return Ok(());
        };
        let scores = &mut self.edge_scores[..count.count];
        occlusion::score(model, feats, scores)?;
        match self.cfg.occlusion_blend {
            OcclusionBlend::Product => {
                occlusion::occlusion_map(fused, edge_id, scores, &mut occ[..n])?;
                // The release normalises its map by the maximum: the proposal thresholds
                // are relative to the strongest occlusion edge of the layer.
                fusion::normalise_max(&mut occ[..n]);
            }
            OcclusionBlend::Release => {
                // O = the edge's score on its pixels, U = the boundary's fused strength
                // (the finest level of an ultrametric contour map), F = O² + (1 − O)·U.
                // `own` and `orient` are free here: the layer's own edges are in the sum,
                // and the orientation is computed from the result.
                let ids = &id_plane[..n];
                for (((o, u), &id), &e) in orient[..n]
                    .iter_mut()
                    .zip(own[..n].iter_mut())
                    .zip(ids)
                    .zip(&fused_plane[..n])
                {
                    let s = (id as usize)
                        .checked_sub(1)
                        .and_then(|i| scores.get(i).copied());
                    *o = s.unwrap_or(0);
                    *u = if s.is_some() { e } else { 0 };
                }
                if self.models.config.ucm_contours {
                    // U = the superpixels' ultrametric contour map of the mean fused
                    // strength along each atomic edge, or of `1 − A_st`.
                    let boundary = if self.models.config.ucm_affinity {
                        Boundary::Affinity {
                            model: &self.models.edges,
                            rgb: img,
                            labels,
                        }
                    } else {
                        Boundary::MeanFused(fused)
                    };
                    ucm_map(
                        boundary,
                        edge_id,
                        regions,
                        &self.table[..count.count],
                        &mut *stage,
                        &mut own[..n],
                    )?;
                }
                occlusion::fuse_with_ucm(
                    ImageView::new(&orient[..n], ww, wh)?,
                    ImageView::new(&own[..n], ww, wh)?,
                    &mut occ[..n],
                )?;
            }
        }
        if self.models.config.fused_floor {
            // Both maps are Q0.16 with their maxima at 65535: the floor keeps the blend's
            // boost of occlusion edges and gives back the outlines no boundary follows.
            for (o, &f) in occ[..n].iter_mut().zip(&fused_plane[..n]) {
                *o = (*o).max(f);
            }
        }
        self.search(k, search, observe)
    }

    /// The layer's occlusion map (in its plane) into the frame map, and its proposals.
    fn search(
        &mut self,
        k: usize,
        search: bool,
        observe: &mut dyn FnMut(&Stage<'_>),
    ) -> Result<(), Error> {
        let layer = self.models.config.layers()[k];
        let (ww, wh) = layer.working_size();
        let n = ww * wh;
        // The working image, own, fused, label and edge-id planes are free from here on: the
        // stages below work over the rest of the block.
        let (occ_plane, orient_plane, rest) = carve_front(&mut *self.block, self.n)?;
        let occ = ImageView::new(&occ_plane[..n], ww, wh)?;
        observe(&Stage::Occlusion { layer: k, map: occ });
        merge_occlusion(self.frame_occ, self.base, &layer, occ, &mut *rest)?;
        if !search {
            return Ok(());
        }
        orient::orientation(occ, &mut *rest, &mut orient_plane[..n])?;
        let orient = ImageView::new(&orient_plane[..n], ww, wh)?;
        let found: ProposalCount = edge_boxes::propose(
            &self.cfg.edge_boxes,
            occ,
            orient,
            &layer,
            Some(&self.models.prior.for_layer(k)),
            rest,
            self.props,
        )?;
        self.report.layer_proposal_overflow += found.overflow;
        self.report.edge_group_overflow += found.groups_dropped;
        self.report.affinity_overflow += found.links_dropped;
        let props = &self.props[..found.count];
        observe(&Stage::LayerProposals {
            layer: k,
            boxes: props,
        });
        let room = self.pool.len() - self.pooled;
        let take = props.len().min(room);
        self.pool[self.pooled..self.pooled + take].copy_from_slice(&props[..take]);
        self.pooled += take;
        self.report.proposal_overflow += props.len() - take;
        Ok(())
    }
}

/// Stage bytes of [`ucm_map`] for `regions` regions and `edges` atomic edges; with
/// `affinity`, the working size of the layer whose affinities are computed.
fn ucm_stage_len(regions: usize, edges: usize, affinity: Option<(usize, usize)>) -> usize {
    let merge = bytes_for::<u8>(ucm::scratch_len(regions, edges));
    let strength = affinity.map_or(0, |(w, h)| {
        bytes_for::<u8>(affinity::scratch_len(w, h, edges))
    });
    2 * bytes_for::<u16>(edges) + merge.max(strength)
}

/// Where [`ucm_map`] takes each atomic edge's boundary strength from.
enum Boundary<'v, 'm> {
    /// The mean fused strength along the edge ([`ucm::mean_strength`]).
    MeanFused(ImageView<'v, u16>),
    /// `1 − A_st` of the forest's leaf segmentations ([`affinity::boundary_strength`]) over
    /// the layer's working image and superpixel labels.
    Affinity {
        model: &'v EdgeForestModel<'m>,
        rgb: ImageView<'v, [u8; 3]>,
        labels: ImageView<'v, u16>,
    },
}

/// The layer's ultrametric contour map (u16 Q0.16 on boundary pixels, 0 elsewhere) into
/// `out`, from each atomic edge's boundary strength (`boundary`); `tmp` holds
/// [`ucm_stage_len`].
fn ucm_map(
    boundary: Boundary<'_, '_>,
    edge_id: ImageView<'_, u16>,
    regions: usize,
    table: &[AtomicEdge],
    tmp: &mut [u8],
    out: &mut [u16],
) -> Result<(), Error> {
    let e = table.len();
    let mut arena = Arena::new(tmp);
    let strength: &mut [u16] = arena.take(e)?;
    let levels: &mut [u16] = arena.take(e)?;
    // One scratch for the strengths and the merge (zeroed once, as the stages expect).
    let merge = ucm::scratch_len(regions, e);
    let need = match &boundary {
        Boundary::MeanFused(_) => merge,
        Boundary::Affinity { rgb, .. } => {
            merge.max(affinity::scratch_len(rgb.width(), rgb.height(), e))
        }
    };
    let scratch: &mut [u8] = arena.take(need)?;
    match boundary {
        Boundary::MeanFused(fused) => ucm::mean_strength(fused, edge_id, scratch, strength)?,
        Boundary::Affinity { model, rgb, labels } => {
            affinity::boundary_strength(model, rgb, labels, table, &mut *scratch, strength)?
        }
    }
    ucm::contours(regions, table, strength, scratch, levels)?;
    ucm::paint(edge_id, levels, out)
}

/// Target superpixel count of an `n`-pixel layer: `n / superpixel_area`, at least 64, and
/// leaving room under `max_regions` for the split of disconnected regions.
fn superpixel_count(cfg: &DetectorConfig, n: usize) -> u16 {
    let cap = (cfg.max_regions * 3 / 4).min(u16::MAX as usize);
    (n / cfg.superpixel_area.max(1)).clamp(64, cap.max(64)) as u16
}

/// Folds a layer's occlusion map into the frame map over `base` (R_1, which holds every
/// layer; pixel-wise maximum); `tmp` holds the layer's rectangle.
fn merge_occlusion(
    frame_occ: &mut [u16],
    base: Rect,
    layer: &LayerFrame,
    occ: ImageView<'_, u16>,
    tmp: &mut [u8],
) -> Result<(), Error> {
    let (rw, rh) = (layer.rect.w as usize, layer.rect.h as usize);
    let tmp = Arena::new(tmp).take::<u16>(rw * rh)?;
    resize(occ, rw, rh, tmp)?;
    if !layer
        .rect
        .fits_in(base.right() as usize, base.bottom() as usize)
        || layer.rect.x < base.x
        || layer.rect.y < base.y
    {
        return Err(Error::RectOutOfBounds);
    }
    let (x0, y0) = (
        (layer.rect.x - base.x) as usize,
        (layer.rect.y - base.y) as usize,
    );
    let bw = base.w as usize;
    for y in 0..rh {
        let at = (y0 + y) * bw + x0;
        let row = frame_occ
            .get_mut(at..at + rw)
            .ok_or(Error::RectOutOfBounds)?;
        for (o, &v) in row.iter_mut().zip(&tmp[y * rw..(y + 1) * rw]) {
            *o = (*o).max(v);
        }
    }
    Ok(())
}

/// The dense tie-break image of the probability map ([`prob_map`], u16 Q0.16, frame size):
/// the mean of two maps over R_1 (`base`), each normalised to its maximum: the fused edge sum
/// over R_1 (`acc`, Q2.14 over `base`, 0 outside) spread by a triangle filter of
/// [`DetectorConfig::background_radius`], and a coarse term resampled bilinearly from a grid of
/// [`DetectorConfig::background_block`]-pixel blocks; outside R_1 the coarse term alone. On the
/// grid the coarse term is the larger of
/// - the fused sum's block means spread by a triangle filter of
///   [`DetectorConfig::background_block_radius`] blocks, normalised, and
/// - the frame's contrast floor: the block means of the luma contrast of `rgb` (the whole
///   frame; see [`block_contrast`]) spread by [`DetectorConfig::contrast_radius`] blocks,
///   normalised and scaled to [`DetectorConfig::contrast_ceiling`].
///
/// It orders only the pixels that neither a box nor the occlusion edges reach: the fused
/// terms reach the flat interiors of large obstacles and the open road around them (where
/// the forest's edges are exactly 0), pixels amid edge structure first; the contrast floor
/// orders the rest of the frame, which no layer covers, by how much structure it holds, so
/// no large part of the frame is tied at 0.
#[allow(clippy::too_many_arguments)]
fn dense_map(
    cfg: &DetectorConfig,
    base: Rect,
    acc: &[u16],
    rgb: ImageView<'_, [u8; 3]>,
    (w, h): (usize, usize),
    stage: &mut [u8],
    out: &mut [u16],
) -> Result<(), Error> {
    let (bw, bh) = (base.w as usize, base.h as usize);
    let got = out.len();
    let out = out
        .get_mut(..w * h)
        .ok_or(Error::BufferTooSmall { needed: w * h, got })?;
    out.fill(0);
    let (gw, gh) = background_grid(cfg, w, h);
    let mut arena = Arena::new(stage);
    let fine: &mut [u16] = arena.take(bw * bh)?;
    let grid: &mut [u16] = arena.take(gw * gh)?;
    let spread: &mut [u16] = arena.take(gw * gh)?;
    let floor: &mut [u16] = arena.take(gw * gh)?;
    let sums: &mut [u64] = arena.take(gw)?;
    let rows: &mut [u16] = arena.take(CONTRAST_ROWS * w)?;
    let tmp: &mut [u32] = arena.take(background_tmp_len(cfg, bw, gw))?;
    if cfg.contrast_ceiling > 0 {
        block_contrast(rgb, cfg.background_block, gw, gh, sums, rows, grid)?;
        let g = ImageView::new(&*grid, gw, gh)?;
        triangle::smooth(g, cfg.contrast_radius, tmp, floor)?;
        fusion::normalise_max(floor);
        let top = u32::from(cfg.contrast_ceiling);
        for v in floor.iter_mut() {
            // v ≤ 65535, so the value is at most the ceiling.
            *v = (u32::from(*v) * top / 65535) as u16;
        }
    }
    if bw * bh > 0 {
        let sum = ImageView::new(acc.get(..bw * bh).ok_or(Error::RectOutOfBounds)?, bw, bh)?;
        triangle::smooth(sum, cfg.background_radius, tmp, fine)?;
        fusion::normalise_max(fine);
        block_mean(sum, base, cfg.background_block, gw, gh, grid)?;
        let g = ImageView::new(&*grid, gw, gh)?;
        triangle::smooth(g, cfg.background_block_radius, tmp, spread)?;
        fusion::normalise_max(spread);
    }
    for (s, &f) in spread.iter_mut().zip(&*floor) {
        *s = (*s).max(f);
    }
    resize(ImageView::new(&*spread, gw, gh)?, w, h, out)?;
    let (x0, y0) = (base.x as usize, base.y as usize);
    for (y, frow) in fine.chunks_exact(bw.max(1)).take(bh).enumerate() {
        let at = (y0 + y) * w + x0;
        let row = out.get_mut(at..at + bw).ok_or(Error::RectOutOfBounds)?;
        for (o, &f) in row.iter_mut().zip(frow) {
            *o = ((u32::from(*o) + u32::from(f) + 1) >> 1) as u16;
        }
    }
    Ok(())
}

/// Luma contrast of `rgb` per block of the `gw` x `gh` grid of [`dense_map`], into `grid`
/// (u16, 32 × the mean per pixel): with luma `Y = R + 2G + B` (0..=1020), a pixel adds
/// `|Y(x + 1, y) − Y(x, y)| + |Y(x, y + 1) − Y(x, y)|`, each term only where the neighbour
/// is in the frame, and a block divides its sum by `block²` (also a partial block at the
/// frame's right or bottom edge, as [`block_mean`]). A pixel adds at most 2040, so the value
/// is at most 65280. `sums`: `gw` accumulators; `rows`: [`CONTRAST_ROWS`] rows of the frame's
/// width (two rows of luma and one of per-pixel contrast).
fn block_contrast(
    rgb: ImageView<'_, [u8; 3]>,
    block: usize,
    gw: usize,
    gh: usize,
    sums: &mut [u64],
    rows: &mut [u16],
    grid: &mut [u16],
) -> Result<(), Error> {
    let (w, h) = (rgb.width(), rgb.height());
    let b = block.max(1);
    let n = (b * b) as u64;
    let got = grid.len();
    let grid = grid.get_mut(..gw * gh).ok_or(Error::BufferTooSmall {
        needed: gw * gh,
        got,
    })?;
    let got = sums.len();
    let sums = sums
        .get_mut(..gw)
        .ok_or(Error::BufferTooSmall { needed: gw, got })?;
    let got = rows.len();
    let rows = rows
        .get_mut(..CONTRAST_ROWS * w)
        .ok_or(Error::BufferTooSmall {
            needed: CONTRAST_ROWS * w,
            got,
        })?;
    let (mut cur, rest) = rows.split_at_mut(w);
    let (mut next, t) = rest.split_at_mut(w);
    let luma = |src: &[[u8; 3]], dst: &mut [u16]| {
        for (d, p) in dst.iter_mut().zip(src) {
            *d = u16::from(p[0]) + 2 * u16::from(p[1]) + u16::from(p[2]);
        }
    };
    let diff = |a: u16, c: u16| a.max(c) - a.min(c);
    if let Some(first) = rgb.row(0) {
        luma(first, cur);
    }
    let mut y = 0;
    for (gy, grow) in grid.chunks_exact_mut(gw.max(1)).enumerate() {
        sums.fill(0);
        while y < ((gy + 1) * b).min(h) {
            // The vertical term (0 on the bottom row, where the row stands for the one
            // below), then the horizontal one; each at most 1020.
            match rgb.row(y + 1) {
                Some(below) => {
                    luma(below, next);
                    for ((o, &c), &d) in t.iter_mut().zip(&*cur).zip(&*next) {
                        *o = diff(c, d);
                    }
                }
                None => t.fill(0),
            }
            for ((o, &c), &r) in t.iter_mut().zip(&*cur).zip(cur.get(1..).unwrap_or(&[])) {
                *o += diff(c, r);
            }
            for (s, chunk) in sums.iter_mut().zip(t.chunks(b)) {
                *s += chunk.iter().map(|&v| u64::from(v)).sum::<u64>();
            }
            core::mem::swap(&mut cur, &mut next);
            y += 1;
        }
        for (g, &s) in grow.iter_mut().zip(&*sums) {
            *g = (s * 32 / n).min(65535) as u16;
        }
    }
    Ok(())
}

/// Rows of the frame's width that [`block_contrast`] needs.
const CONTRAST_ROWS: usize = 3;

/// The block grid of [`dense_map`] over a `w` x `h` frame.
fn background_grid(cfg: &DetectorConfig, w: usize, h: usize) -> (usize, usize) {
    let b = cfg.background_block.max(1);
    (w.div_ceil(b), h.div_ceil(b))
}

/// `u32` elements of the triangle filters' row ring in [`dense_map`].
fn background_tmp_len(cfg: &DetectorConfig, bw: usize, gw: usize) -> usize {
    triangle::scratch_len(bw, cfg.background_radius)
        .max(triangle::scratch_len(gw, cfg.background_block_radius))
        .max(triangle::scratch_len(gw, cfg.contrast_radius))
}

/// Mean of `sum` (over `base`, frame pixels) in each `block` x `block` cell of the frame's
/// `gw` x `gh` grid, counting pixels outside `base` as 0 (also those of a partial block
/// beyond the frame's right or bottom edge: every cell divides by `block²`).
fn block_mean(
    sum: ImageView<'_, u16>,
    base: Rect,
    block: usize,
    gw: usize,
    gh: usize,
    grid: &mut [u16],
) -> Result<(), Error> {
    let b = block.max(1);
    let n = (b * b) as u64;
    let got = grid.len();
    let grid = grid.get_mut(..gw * gh).ok_or(Error::BufferTooSmall {
        needed: gw * gh,
        got,
    })?;
    grid.fill(0);
    for gy in 0..gh {
        for gx in 0..gw {
            let mut total = 0u64;
            let (ya, xa) = (gy * b, gx * b);
            let xb = xa + b;
            for y in ya..ya + b {
                let Some(ry) = y.checked_sub(base.y as usize) else {
                    continue;
                };
                let Some(row) = sum.row(ry) else { continue };
                let lo = xa.saturating_sub(base.x as usize).min(row.len());
                let hi = xb.saturating_sub(base.x as usize).min(row.len());
                total += row[lo..hi].iter().map(|&v| u64::from(v)).sum::<u64>();
            }
            if let Some(g) = grid.get_mut(gy * gw + gx) {
                *g = (total / n).min(65535) as u16;
            }
        }
    }
    Ok(())
}

/// Runs the chain on one frame. `proposals`: score these boxes (frame coordinates) instead
/// of searching (the "regressor on precomputed proposals" mode); `observe` sees every stage.
pub fn detect(
    models: &Models<'_>,
    cfg: &DetectorConfig,
    rgb: ImageView<'_, [u8; 3]>,
    proposals: Option<&[Proposal]>,
    scratch: &mut [u8],
    out: Output<'_>,
    observe: &mut dyn FnMut(&Stage<'_>),
) -> Result<Report, Error> {
    let c = &models.config;
    let (w, h) = (c.width, c.height);
    if (rgb.width(), rgb.height()) != (w, h) {
        return Err(Error::SizeMismatch {
            expected: (w, h),
            got: (rgb.width(), rgb.height()),
        });
    }
    if out.prob.len() < w * h {
        return Err(Error::BufferTooSmall {
            needed: w * h,
            got: out.prob.len(),
        });
    }
    if out.boxes.len() < cfg.prob.max_kept {
        return Err(Error::BufferTooSmall {
            needed: cfg.prob.max_kept,
            got: out.boxes.len(),
        });
    }
    let layout = scratch_layout(models, cfg);
    let needed = layout.total();
    if scratch.len() < needed {
        return Err(Error::BufferTooSmall {
            needed,
            got: scratch.len(),
        });
    }
    let layers = c.layers();
    let base = layers.first().map_or(Rect::default(), |l| l.rect);
    let mut arena = Arena::new(scratch);
    let n = largest_layer(c);
    let e = cfg.max_atomic_edges;
    let sharing = shared_layer(c).and_then(|k| layers.get(k)).copied();
    let mut shared = match sharing {
        Some(l) => Some(arena.take::<u16>(l.rect.w as usize * l.rect.h as usize)?),
        None => None,
    };
    let rest = arena.rest();
    // First the shared layer's edges, over everything after them (nothing else is in use
    // yet). It is at the frame's scale: its working image is the frame's crop, read in place.
    if let (Some(shared), Some(near)) = (shared.as_deref_mut(), sharing.as_ref()) {
        let (bw, bh) = (near.rect.w as usize, near.rect.h as usize);
        let img = rgb.crop(near.rect)?;
        edges::detect(&models.edges, &cfg.edges, img, &mut *rest, shared)?;
        observe(&Stage::SharedEdges {
            edges: ImageView::new(&*shared, bw, bh)?,
        });
    }
    // Then the rest of the frame's layout over the same bytes (zeroed where it must be).
    let mut arena = Arena::new(rest);
    let mut run = Run {
        models,
        cfg,
        base,
        acc: arena.take(base.w as usize * base.h as usize)?,
        shared,
        shared_rect: sharing.map_or(Rect::default(), |l| l.rect),
        frame_occ: arena.take(base.area() as usize)?,
        pool: arena.take(cfg.max_proposals)?,
        pooled: 0,
        props: arena.take(cfg.proposals_per_layer)?,
        table: arena.take(e)?,
        edge_scores: arena.take(e)?,
        n,
        block: &mut [],
        report: Report::default(),
    };
    let box_features: &mut [[i32; PROPOSAL_FEATURES]] = arena.take(cfg.max_proposals)?;
    let box_scores: &mut [u16] = arena.take(cfg.max_proposals)?;
    // The planes start zeroed; every stage carves its own zeroed buffers from the stage
    // region (or writes before it reads).
    let block: &mut [u8] = arena.take_uncleared(layout.planes + layout.stage)?;
    block[..layout.planes].fill(0);
    run.block = block;

    let search = proposals.is_none();
    for k in (0..layers.len()).rev() {
        run.layer_edges(rgb, k, observe)?;
        if c.fusion == FusionMode::FarToNear {
            run.layer_rest(k, search, observe)?;
        }
    }
    if c.fusion == FusionMode::FullCrop {
        for (k, layer) in layers.iter().enumerate().rev() {
            working_image(rgb, layer, carve(&mut *run.block, run.n)?.rgb)?;
            run.layer_rest(k, search, observe)?;
        }
    }
    let mut report = run.report;
    if models.occlusion.is_none() && !c.plain_edges {
        return Ok(report);
    }
    // Every layer plane is free now: the last stages work over the whole block. First the
    // frame occlusion map at the frame's size (0 outside R_1); the stages below carve theirs
    // from what follows it.
    let mut arena = Arena::new(&mut *run.block);
    let full: &mut [u16] = arena.take(w * h)?;
    let rest = arena.rest();
    let bw = base.w as usize;
    for (y, row) in run.frame_occ.chunks_exact(bw.max(1)).enumerate() {
        let at = (base.y as usize + y) * w + base.x as usize;
        full.get_mut(at..at + bw)
            .ok_or(Error::RectOutOfBounds)?
            .copy_from_slice(row);
    }
    let frame_occ = ImageView::new(&*full, w, h)?;
    observe(&Stage::FrameOcclusion { map: frame_occ });
    let boxes: &[Proposal] = match proposals {
        Some(given) => given,
        None => &run.pool[..run.pooled],
    };
    report.proposals = boxes.len();
    let feats = box_features
        .get_mut(..boxes.len())
        .ok_or(Error::BufferTooSmall {
            needed: boxes.len(),
            got: cfg.max_proposals,
        })?;
    {
        // The frame occlusion map is zero outside R_1 (every layer lies inside it): the
        // integral image needs only R_1.
        let maps = proposal_features::prepare_within(rgb, frame_occ, base, &mut *rest)?;
        proposal_features::features(&maps, boxes, feats)?;
    }
    observe(&Stage::Features {
        boxes,
        features: feats,
    });
    let Some(forest) = models.regressor.as_ref() else {
        return Ok(report);
    };
    let scores = &mut box_scores[..boxes.len()];
    regressor::score(forest, feats, scores)?;
    observe(&Stage::Scores { scores });
    // Every box is ranked (up to max_kept, after NMS) so that the box list serves the
    // recall-at-n evaluation; the probability map sums only those above min_score.
    let all = ProbConfig {
        min_score: 0,
        ..cfg.prob
    };
    let ranked = prob_map::rank_counted(
        &all,
        boxes,
        scores,
        cfg.prob.min_score,
        &mut *rest,
        out.boxes,
    )?;
    let kept = ranked.kept;
    report.detections = kept;
    report.detection_overflow = ranked.overflow;
    let ranked = &out.boxes[..kept];
    observe(&Stage::Ranked { boxes: ranked });
    let strong = ranked
        .iter()
        .take_while(|b| b.score > cfg.prob.min_score)
        .count();
    report.strong = strong;
    // The background of the probability map, in the stage region (free again): the occlusion
    // edges spread by a triangle filter, so pixels inside and near edge structure outrank
    // flat road.
    let mut arena = Arena::new(&mut *rest);
    // Every pixel is written below.
    let background: &mut [u16] = arena.take_uncleared(w * h)?;
    let rest = arena.rest();
    {
        // The map is 0 outside R_1, so the smoothed map is 0 farther than the radius from it
        // (the border is replicated, and the crop's border pixels are 0 like everything
        // beyond them): only R_1 grown by the radius is filtered, the same integers.
        let r = cfg.background_radius as u32;
        let (x0, y0) = (base.x.saturating_sub(r), base.y.saturating_sub(r));
        let x1 = (base.right() + u64::from(r)).min(w as u64) as u32;
        let y1 = (base.bottom() + u64::from(r)).min(h as u64) as u32;
        let crop = Rect::new(x0, y0, x1 - x0, y1 - y0);
        let (cx, cy, cw, ch) = (x0 as usize, y0 as usize, crop.w as usize, crop.h as usize);
        let src = ImageView::new(&*full, w, h)?.crop(crop)?;
        let tmp = Arena::new(&mut *rest).take::<u32>(triangle::scratch_len(cw, r as usize))?;
        triangle::smooth(src, r as usize, tmp, &mut background[..cw * ch])?;
        // From packed rows to their place in the frame, last row first: a row only moves to
        // higher addresses, never onto a row not yet moved.
        for y in (0..ch).rev() {
            background.copy_within(y * cw..(y + 1) * cw, (cy + y) * w + cx);
        }
        for (y, row) in background.chunks_exact_mut(w).enumerate() {
            if (cy..cy + ch).contains(&y) {
                row[..cx].fill(0);
                row[cx + cw..].fill(0);
            } else {
                row.fill(0);
            }
        }
        // Spread over the whole background band, so its levels stay distinct.
        fusion::normalise_max(background);
    }
    // The frame occlusion map has been read: its memory takes the dense tie-break image.
    dense_map(cfg, base, run.acc, rgb, (w, h), &mut *rest, full)?;
    prob_map::probability_map(
        &cfg.prob,
        &ranked[..strong],
        Some(ImageView::new(&*background, w, h)?),
        Some(ImageView::new(&*full, w, h)?),
        w,
        h,
        &mut *rest,
        out.prob,
    )?;
    observe(&Stage::Probability {
        map: ImageView::new(&out.prob[..w * h], w, h)?,
    });
    Ok(report)
}

#[cfg(test)]
mod tests {
    extern crate std;
    use super::*;
    use std::vec;

    #[test]
    fn working_image_at_the_frame_scale_is_the_identity_resampling() {
        let (w, h) = (37, 23);
        let frame: std::vec::Vec<[u8; 3]> = (0..w * h)
            .map(|i| [(i * 7) as u8, (i * 13 + 5) as u8, (i * 31) as u8])
            .collect();
        let rgb = ImageView::new(&frame, w, h).unwrap();
        let rect = Rect::new(3, 5, 29, 17);
        let layer = LayerFrame { rect, shift: 0 };
        let mut copied = vec![[0u8; 3]; 29 * 17];
        let mut resampled = vec![[0u8; 3]; 29 * 17];
        working_image(rgb, &layer, &mut copied).unwrap();
        resize_rgb(rgb.crop(rect).unwrap(), 29, 17, &mut resampled).unwrap();
        assert_eq!(copied, resampled);
        assert!(working_image(rgb, &layer, &mut copied[..10]).is_err());
    }

    /// The shared layer is the nearest at the frame's scale, when a farther one is too.
    #[test]
    fn the_shared_layer_is_the_nearest_at_the_frame_scale() {
        let rects = [
            Rect::new(0, 10, 200, 90),
            Rect::new(20, 20, 150, 60),
            Rect::new(40, 30, 100, 40),
            Rect::new(60, 40, 50, 20),
        ];
        let cases: [(&[i8], Option<usize>); 8] = [
            (&[0, 0, 0, 0], Some(0)),
            (&[-1, 0, 0, 0], Some(1)),
            (&[0, 0, 0, 1], Some(0)),
            (&[-1, -1, 0, 0], Some(2)),
            (&[-1, 0, 1, 1], None),
            (&[0, 1], None),
            (&[0], None),
            (&[1, 0, -1, 0], Some(1)),
        ];
        for (shifts, want) in cases {
            let layers: std::vec::Vec<LayerFrame> = shifts
                .iter()
                .zip(rects)
                .map(|(&shift, rect)| LayerFrame { rect, shift })
                .collect();
            let camera = crate::config::Camera {
                focal_q16: 1000 << 16,
                height_mm: 1200,
                horizon_q16: 20 << 16,
            };
            let c = PipelineConfig::new(200, 100, camera, FusionMode::FarToNear, &layers).unwrap();
            assert_eq!(shared_layer(&c), want, "{shifts:?}");
        }
    }

    /// A frame of pseudo-random colours (a small linear congruential sequence).
    fn noise_frame(w: usize, h: usize, seed: u32) -> std::vec::Vec<[u8; 3]> {
        let mut x = seed;
        (0..w * h)
            .map(|_| {
                x = x.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
                let b = x.to_le_bytes();
                [b[1], b[2], b[3]]
            })
            .collect()
    }

    /// The block contrast against the formula pixel by pixel, on sizes that leave partial
    /// blocks, blocks of 1 and a block larger than the frame.
    #[test]
    fn block_contrast_is_the_mean_luma_contrast_per_block() {
        for (w, h, b) in [(37, 23, 8), (16, 16, 8), (5, 9, 1), (7, 3, 16), (1, 1, 4)] {
            let frame = noise_frame(w, h, (w * 31 + h + b) as u32);
            let rgb = ImageView::new(&frame, w, h).unwrap();
            let (gw, gh) = (w.div_ceil(b), h.div_ceil(b));
            let y = |x: usize, yy: usize| {
                let p = frame[yy * w + x];
                i64::from(p[0]) + 2 * i64::from(p[1]) + i64::from(p[2])
            };
            let mut want = vec![0i64; gw * gh];
            for yy in 0..h {
                for x in 0..w {
                    let mut t = 0;
                    if x + 1 < w {
                        t += (y(x + 1, yy) - y(x, yy)).abs();
                    }
                    if yy + 1 < h {
                        t += (y(x, yy + 1) - y(x, yy)).abs();
                    }
                    want[(yy / b) * gw + x / b] += t;
                }
            }
            let mut sums = vec![0u64; gw];
            let mut rows = vec![0u16; CONTRAST_ROWS * w];
            let mut grid = vec![0u16; gw * gh];
            block_contrast(rgb, b, gw, gh, &mut sums, &mut rows, &mut grid).unwrap();
            let want: std::vec::Vec<u16> = want
                .iter()
                .map(|&t| (t * 32 / (b * b) as i64) as u16)
                .collect();
            assert_eq!(grid, want, "{w}x{h} block {b}");
            let r = &mut rows;
            assert!(block_contrast(rgb, b, gw, gh, &mut sums[..gw - 1], r, &mut grid).is_err());
            assert!(block_contrast(rgb, b, gw, gh, &mut sums, &mut r[1..], &mut grid).is_err());
            let g = &mut grid[..gw * gh - 1];
            assert!(block_contrast(rgb, b, gw, gh, &mut sums, r, g).is_err());
        }
    }

    /// With the contrast floor, a textured frame has no pixel at 0 in the dense image, also
    /// far from R_1 and with no fused edges at all; without it, everything beyond the coarse
    /// term's reach stays 0.
    #[test]
    fn the_contrast_floor_reaches_the_whole_frame() {
        let (w, h) = (160, 96);
        let frame = noise_frame(w, h, 7);
        let rgb = ImageView::new(&frame, w, h).unwrap();
        let base = Rect::new(8, 40, 40, 24);
        let mut acc = vec![0u16; 40 * 24];
        acc[12 * 40 + 20] = 30000;
        let mut stage = vec![0u8; 1 << 20];
        let mut out = vec![0u16; w * h];
        let cfg = DetectorConfig::default();
        dense_map(&cfg, base, &acc, rgb, (w, h), &mut stage, &mut out).unwrap();
        assert!(out.iter().all(|&v| v > 0));
        // Near the edge the layers' term is above the floor's ceiling; far away the floor.
        assert!(out[52 * w + 28] > cfg.contrast_ceiling);
        assert!(out[90 * w + 150] <= cfg.contrast_ceiling);
        let none = DetectorConfig {
            contrast_ceiling: 0,
            ..cfg
        };
        dense_map(&none, base, &acc, rgb, (w, h), &mut stage, &mut out).unwrap();
        assert_eq!(out[90 * w + 150], 0);
        assert!(out[52 * w + 28] > 0);
        // No R_1 at all: the floor alone.
        dense_map(
            &cfg,
            Rect::default(),
            &[],
            rgb,
            (w, h),
            &mut stage,
            &mut out,
        )
        .unwrap();
        assert!(out.iter().all(|&v| v > 0 && v <= cfg.contrast_ceiling));
    }
}
