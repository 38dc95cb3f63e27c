//! Training of every model of the pipeline (`tod train`), end to end and deterministic.
//!
//! 1. **Layers** (spec §1): k-means over the training obstacles ([`layers`]).
//! 2. **Size prior** (spec §5): row bands of the obstacles' sizes ([`size_prior`]).
//! 3. The **edge forest** is taken from a given bundle (`tod train-edges` makes one).
//! 4. **Occlusion classifier** (spec §4): the core chain runs on every training frame up to the
//!    atomic edges; each edge's features and its label (near a ground-truth object boundary
//!    or not) train the ridge classifier ([`occlusion`]).
//! 5. **Regressor** (spec §7): the chain runs again with the classifier, up to the proposal
//!    features; the proposals' IoUs with the instance masks, and the ground-truth boxes,
//!    train the random forest ([`regressor`]).
//!
//! The chain is the fixed-point core's own [`tod_core::detector::detect`], watched through
//! its stage observer, so training sees exactly the features inference computes. Frames run
//! in parallel (rayon) and their results are gathered in frame order, so the bundle does not
//! depend on the thread count.

pub mod layers;
pub mod occlusion;
pub mod regressor;
pub mod size_prior;

use crate::bundle::BundleWriter;
use crate::dataset::laf::{self, Dataset, Frame};
use crate::dataset::layout::FramePaths;
use crate::rng::Rng;
use anyhow::{bail, Context, Result};
use rayon::prelude::*;
use std::path::Path;
use tod_core::bundle::Bundle;
use tod_core::config::{Camera, FusionMode, PipelineConfig};
use tod_core::detector::{self, DetectorConfig, Models, Output, Stage};
use tod_core::edge_forest::model::TAG as EDGF;
use tod_core::layers::LayerFrame;
use tod_core::proposal_features::{self, PROPOSAL_FEATURES};
use tod_core::proposals::Proposal;
use tod_core::{ImageView, Rect};

/// Settings of `tod train`.
#[derive(Clone, Debug)]
pub struct TrainParams {
    /// Layer learning.
    pub layers: layers::LayerParams,
    /// Working-scale shift per layer, near to far (missing entries are 0).
    pub shifts: Vec<i8>,
    /// Fusion mode stored in the bundle.
    pub fusion: FusionMode,
    /// The baseline: proposals on the fused edges, no superpixels or occlusion classifier.
    pub plain_edges: bool,
    /// The release blend's U from the ultrametric contour map (CONF flags bit 1).
    pub ucm_contours: bool,
    /// With `ucm_contours`: the UCM's boundary strength is `1 − A_st` from the edge forest's
    /// leaf segmentations (CONF flags bit 2).
    pub ucm_affinity: bool,
    /// The occlusion map floored by the fused edges (CONF flags bit 3).
    pub fused_floor: bool,
    /// Ridge penalty of the occlusion classifier.
    pub ridge_gamma: f64,
    /// Regression forest.
    pub forest: regressor::ForestParams,
    /// Row bands of the size prior.
    pub prior_bands: usize,
    /// Per-layer limits in the size prior (SPRI version 2): each layer searches only the
    /// centre rows and sizes of its own cluster's obstacles, widened.
    pub layer_prior: bool,
    /// Rows added above and below each layer limit's centre rows (frame pixels; 48, as the
    /// layer regions' margin: 96 measured no better on validation frames and gave back most
    /// of the time saved, `docs/results-notes.md`).
    pub layer_prior_margin: u32,
    /// R_1 also covers the training frames' free space from its top row down
    /// ([`layers::cover_road`]).
    pub near_road: bool,
    /// Which proposals become regressor samples.
    pub samples: regressor::SampleParams,
    /// Camera height in metres (the synthetic and Lost and Found rigs: 1.2 m).
    pub camera_height_m: f64,
    /// Focal length in pixels at 2048 px width (Lost and Found: about 2260).
    pub focal_px_at_2048: f64,
    /// Horizon row as a fraction of the height (about 0.39 at zero pitch).
    pub horizon_frac: f64,
    /// Use only the first N training frames.
    pub limit: Option<usize>,
    /// A bundle whose `CONF` (frame size, camera, layers and their scales, fusion, flags) and
    /// `SPRI` (size prior, with any layer limits) are copied instead of learned: the
    /// occlusion classifier and the regressor are then trained on this dataset for that
    /// bundle's geometry, which keeps its speed and memory.
    pub geometry: Option<std::path::PathBuf>,
}

impl Default for TrainParams {
    fn default() -> Self {
        Self {
            layers: layers::LayerParams::default(),
            shifts: Vec::new(),
            fusion: FusionMode::FarToNear,
            plain_edges: false,
            ucm_contours: false,
            ucm_affinity: false,
            fused_floor: false,
            ridge_gamma: 1.0,
            forest: regressor::ForestParams::default(),
            prior_bands: 3,
            layer_prior: false,
            layer_prior_margin: 48,
            near_road: false,
            samples: regressor::SampleParams::default(),
            camera_height_m: 1.2,
            focal_px_at_2048: 2260.0,
            horizon_frac: 0.39,
            limit: None,
            geometry: None,
        }
    }
}

/// What training saw and made, for the closing report.
#[derive(Clone, Debug, Default)]
pub struct TrainSummary {
    /// Training frames.
    pub frames: usize,
    /// Training obstacles.
    pub obstacles: usize,
    /// The learned layers, near to far.
    pub layers: Vec<LayerFrame>,
    /// Atomic edges used to train the occlusion classifier, and how many were positive.
    pub atomic_edges: (usize, usize),
    /// Regressor samples.
    pub regressor_samples: usize,
    /// Proposals per frame, mean.
    pub proposals_per_frame: f64,
}

/// A frame's ground truth boundaries at frame resolution.
fn frame_boundaries(frame: &Frame) -> Vec<bool> {
    let (w, h) = frame.gt.labels.dimensions();
    occlusion::gt_boundaries(
        frame.gt.instances.as_raw(),
        frame.gt.labels.as_raw(),
        w as usize,
        h as usize,
    )
}

/// A frame-resolution mask sampled into a layer's working coordinates (nearest pixel).
fn to_working(mask: &[bool], width: usize, layer: &LayerFrame) -> Vec<bool> {
    let (ww, wh) = layer.working_size();
    let mut out = vec![false; ww * wh];
    for y in 0..wh {
        for x in 0..ww {
            let (fx, fy) = match layer.shift {
                s if s < 0 => (2 * x, 2 * y),
                s if s > 0 => (x / 2, y / 2),
                _ => (x, y),
            };
            let fx = (layer.rect.x as usize + fx).min(layer.rect.right() as usize - 1);
            let fy = (layer.rect.y as usize + fy).min(layer.rect.bottom() as usize - 1);
            out[y * ww + x] = mask[fy * width + fx];
        }
    }
    out
}

/// Runs the core chain on `frame` and hands every stage to `observe`.
fn run_chain(
    models: &Models<'_>,
    cfg: &DetectorConfig,
    frame: &Frame,
    path: &FramePaths,
    proposals: Option<&[Proposal]>,
    observe: &mut dyn FnMut(&Stage<'_>),
) -> Result<()> {
    let (w, h) = frame.image.dimensions();
    let rgb = pixels(&frame.image);
    let view = ImageView::new(&rgb, w as usize, h as usize)?;
    let mut scratch = vec![0u8; detector::scratch_len(models, cfg)];
    let mut prob = vec![0u16; w as usize * h as usize];
    let mut boxes = vec![Default::default(); cfg.prob.max_kept];
    detector::detect(
        models,
        cfg,
        view,
        proposals,
        &mut scratch,
        Output {
            prob: &mut prob,
            boxes: &mut boxes,
        },
        observe,
    )
    .map_err(|e| anyhow::anyhow!("{}: {e}", path.image.display()))?;
    Ok(())
}

/// The pixels of an RGB image as the core's `[u8; 3]` values.
pub fn pixels(img: &image::RgbImage) -> Vec<[u8; 3]> {
    img.pixels().map(|p| p.0).collect()
}

/// `CONF` and `SPRI` learned from the training obstacles (spec §1, §5): the parsed
/// configuration and both sections' bytes.
fn learn_geometry(
    boxes: &[Rect],
    road: &[Option<(u32, u32)>],
    w: u32,
    h: u32,
    params: &TrainParams,
) -> Result<(PipelineConfig, Vec<u8>, Vec<u8>)> {
    let learned = layers::learn(boxes, w, h, &params.layers)?;
    let mut frames_k = learned.frames.clone();
    if let Some(near) = frames_k.first_mut() {
        near.rect = layers::cover_road(near.rect, road);
    }
    for (l, &s) in frames_k.iter_mut().zip(&params.shifts) {
        l.shift = s;
    }
    let camera = Camera {
        focal_q16: (params.focal_px_at_2048 * w as f64 / 2048.0 * 65536.0).round() as u32,
        height_mm: (params.camera_height_m * 1000.0).round() as u32,
        horizon_q16: (params.horizon_frac * h as f64 * 65536.0).round() as i32,
    };
    let mut conf = PipelineConfig::new(w as usize, h as usize, camera, params.fusion, &frames_k)
        .map_err(|e| anyhow::anyhow!("layers: {e}"))?;
    conf.plain_edges = params.plain_edges;
    conf.ucm_contours = params.ucm_contours;
    conf.ucm_affinity = params.ucm_contours && params.ucm_affinity;
    conf.fused_floor = params.fused_floor && !params.plain_edges;
    let mut conf_bytes = vec![0u8; 128];
    let n = conf.encode(&mut conf_bytes).context("encoding CONF")?;
    conf_bytes.truncate(n);
    let sized: Vec<(Rect, usize)> = boxes.iter().map(|&b| (b, h as usize)).collect();
    let bands = size_prior::learn(&sized, params.prior_bands, size_prior::RELEASE_MARGIN);
    let limits = params.layer_prior.then(|| {
        size_prior::layer_limits(
            boxes,
            &learned.assignment,
            learned.frames.len(),
            params.layer_prior_margin,
        )
    });
    let prior_bytes = size_prior::encode_with_limits(&bands, limits.as_deref());
    Ok((conf, conf_bytes, prior_bytes))
}

/// `CONF` and `SPRI` copied from the bundle at `path`, which must be for `w` x `h` frames.
fn geometry_of(path: &Path, w: u32, h: u32) -> Result<(PipelineConfig, Vec<u8>, Vec<u8>)> {
    let bytes = std::fs::read(path)
        .with_context(|| format!("{}: cannot read the geometry bundle", path.display()))?;
    let bundle = Bundle::parse(&bytes).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    let section = |tag: [u8; 4]| {
        bundle
            .section(tag)
            .map(<[u8]>::to_vec)
            .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))
    };
    let conf_bytes = section(tod_core::config::TAG)?;
    let prior_bytes = section(tod_core::proposals::prior::PRIOR_TAG)?;
    let conf = PipelineConfig::parse(&conf_bytes)
        .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    tod_core::proposals::SizePrior::parse(&prior_bytes)
        .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    if (conf.width, conf.height) != (w as usize, h as usize) {
        bail!(
            "{}: its layers are for {}x{} frames, the training frames are {w}x{h}",
            path.display(),
            conf.width,
            conf.height
        );
    }
    Ok((conf, conf_bytes, prior_bytes))
}

/// Trains every model on the `split` frames of `dataset`, with the edge forest of
/// `edges_bundle`, and returns the bundle's bytes.
pub fn train(
    dataset: &Dataset,
    split: &str,
    edges_bundle: &Path,
    params: &TrainParams,
    cfg: &DetectorConfig,
) -> Result<(Vec<u8>, TrainSummary)> {
    let mut paths = dataset.frames(split)?;
    if let Some(n) = params.limit {
        paths.truncate(n);
    }
    let edges_bytes = std::fs::read(edges_bundle)
        .with_context(|| format!("{}: cannot read the edge bundle", edges_bundle.display()))?;
    let edgf = Bundle::parse(&edges_bytes)
        .and_then(|b| b.section(EDGF))
        .map_err(|e| anyhow::anyhow!("{}: {e}", edges_bundle.display()))?
        .to_vec();

    // Ground truth of every frame: sizes, boxes.
    let bar = crate::progress::bar(paths.len() as u64, "ground truth");
    let gts: Vec<laf::GroundTruth> = paths
        .par_iter()
        .map(|p| {
            let g = laf::load_ground_truth(p);
            bar.inc(1);
            g
        })
        .collect::<Result<_>>()?;
    bar.finish_and_clear();
    let (w, h) = gts[0].labels.dimensions();
    for (p, g) in paths.iter().zip(&gts) {
        if g.labels.dimensions() != (w, h) {
            bail!(
                "{}: frame is {}x{}, the first training frame is {w}x{h}; one bundle serves one frame size",
                p.labels.display(),
                g.labels.width(),
                g.labels.height()
            );
        }
    }
    let boxes: Vec<Rect> = gts
        .iter()
        .flat_map(|g| g.obstacles.iter().map(|o| o.bbox))
        .collect();
    if boxes.is_empty() {
        bail!(
            "{}: split {split} has no labelled obstacle; nothing to train on",
            dataset.root().display()
        );
    }
    let (conf, conf_bytes, prior_bytes) = match &params.geometry {
        Some(g) => {
            let (mut conf, mut conf_bytes, prior) = geometry_of(g, w, h)?;
            if params.fused_floor && conf.plain_edges {
                bail!(
                    "{}: a plain-edges bundle has no occlusion map to floor",
                    g.display()
                );
            }
            if params.fused_floor && !conf.fused_floor {
                // The one flag that may be added to a copied geometry: it changes neither
                // the layers nor the scratch.
                conf.fused_floor = true;
                let n = conf.encode(&mut conf_bytes).context("encoding CONF")?;
                conf_bytes.truncate(n);
            }
            (conf, conf_bytes, prior)
        }
        None => {
            let road = if params.near_road {
                layers::road_rows(gts.iter().map(|g| &g.labels), h)
            } else {
                Vec::new()
            };
            learn_geometry(&boxes, &road, w, h, params)?
        }
    };
    let frames_k = conf.layers().to_vec();

    let mut writer = BundleWriter::new();
    writer.section(tod_core::config::TAG, conf_bytes.clone())?;
    writer.section(EDGF, edgf.clone())?;
    writer.section(tod_core::proposals::prior::PRIOR_TAG, prior_bytes.clone())?;
    let stage1 = writer.finish()?;
    let models = Models::partial(&stage1).map_err(|e| anyhow::anyhow!("bundle: {e}"))?;

    let stage2;
    let (models, edges_total, positives) = if conf.plain_edges {
        (models, 0, 0)
    } else {
        // Pass 1: atomic edges, their features and labels.
        let bar = crate::progress::bar(paths.len() as u64, "occlusion edges");
        let samples: Vec<Vec<occlusion::OcclusionSample>> = paths
            .par_iter()
            .map(|p| {
                let frame = laf::load_frame(p)?;
                let gt = frame_boundaries(&frame);
                let mut out = Vec::new();
                let mut pending: Option<(
                    usize,
                    Vec<u16>,
                    usize,
                    Vec<tod_core::atomic_edges::AtomicEdge>,
                )> = None;
                let mut err = None;
                run_chain(&models, cfg, &frame, p, None, &mut |s| match s {
                    Stage::AtomicEdges {
                        layer,
                        edge_id,
                        table,
                    } => {
                        let data: Vec<u16> = edge_id.rows().flatten().copied().collect();
                        pending = Some((*layer, data, edge_id.width(), table.to_vec()));
                    }
                    Stage::OcclusionFeatures { layer, features } => {
                        if let Some((l, ids, ww, table)) = pending.take() {
                            if l != *layer {
                                err = Some("stage order");
                                return;
                            }
                            let mask = to_working(&gt, w as usize, &conf.layers()[l]);
                            let labels = occlusion::edge_labels(&ids, ww, &table, &mask);
                            out.push(occlusion::OcclusionSample {
                                features: features.to_vec(),
                                labels,
                            });
                        }
                    }
                    _ => {}
                })?;
                if let Some(e) = err {
                    bail!("{}: {e}", p.image.display());
                }
                bar.inc(1);
                Ok(out)
            })
            .collect::<Result<_>>()?;
        bar.finish_and_clear();
        let samples: Vec<occlusion::OcclusionSample> = samples.into_iter().flatten().collect();
        let edges_total: usize = samples.iter().map(|s| s.labels.len()).sum();
        let positives: usize = samples
            .iter()
            .map(|s| s.labels.iter().filter(|&&l| l > 0.5).count())
            .sum();
        let occ = occlusion::train(&samples, params.ridge_gamma)?;
        let occ_bytes = occlusion::encode(&occ);
        writer.section(tod_core::occlusion::TAG, occ_bytes)?;
        stage2 = writer.finish()?;
        (
            Models::partial(&stage2).map_err(|e| anyhow::anyhow!("bundle: {e}"))?,
            edges_total,
            positives,
        )
    };

    // Pass 2: proposals, their features and IoU targets, plus the ground-truth boxes.
    let bar = crate::progress::bar(paths.len() as u64, "proposals");
    let per_frame: Vec<(Vec<[i32; PROPOSAL_FEATURES]>, Vec<f64>, usize)> = paths
        .par_iter()
        .enumerate()
        .map(|(fi, p)| {
            let frame = laf::load_frame(p)?;
            let mut feats = Vec::new();
            let mut boxes = Vec::new();
            let mut occ_map = Vec::new();
            run_chain(&models, cfg, &frame, p, None, &mut |s| match s {
                Stage::FrameOcclusion { map } => {
                    occ_map = map.rows().flatten().copied().collect();
                }
                Stage::Features { boxes: b, features } => {
                    boxes = b.to_vec();
                    feats = features.to_vec();
                }
                _ => {}
            })?;
            let ids = regressor::obstacle_instance_ids(&frame.gt);
            let masks = regressor::InstanceMasks::new(&ids, w as usize);
            let rects: Vec<Rect> = boxes.iter().map(|b| b.rect()).collect();
            let labels = frame.gt.labels.as_raw();
            let on_road = |r: Rect| regressor::centre_on_road(labels, w as usize, r);
            let mut rng = Rng::stream(params.forest.seed ^ 0x5A4D_504C, fi as u64);
            let chosen =
                regressor::select_samples(&rects, &masks, &on_road, &params.samples, &mut rng);
            let mut x = Vec::with_capacity(chosen.len());
            let mut y = Vec::with_capacity(chosen.len());
            let mut extra = Vec::new();
            for s in &chosen {
                match s.source {
                    regressor::SampleSource::Proposal(i) => {
                        x.push(feats[i]);
                        y.push(s.target);
                    }
                    regressor::SampleSource::GroundTruth(_) => extra.push(*s),
                }
            }
            if !extra.is_empty() && !occ_map.is_empty() {
                // Ground-truth boxes get the features of this frame's maps (objectness 0:
                // no edge-box score exists for them).
                let rgb = pixels(&frame.image);
                let rgbv = ImageView::new(&rgb, w as usize, h as usize)?;
                let occv = ImageView::new(&occ_map, w as usize, h as usize)?;
                let gt_boxes: Vec<Proposal> = extra
                    .iter()
                    .map(|s| Proposal {
                        x: s.rect.x,
                        y: s.rect.y,
                        w: s.rect.w,
                        h: s.rect.h,
                        score: 0,
                    })
                    .collect();
                let mut scratch = vec![0u8; proposal_features::scratch_len(w as usize, h as usize)];
                let maps = proposal_features::prepare(rgbv, occv, &mut scratch)?;
                let mut f = vec![[0i32; PROPOSAL_FEATURES]; gt_boxes.len()];
                proposal_features::features(&maps, &gt_boxes, &mut f)?;
                for (s, fv) in extra.iter().zip(f) {
                    x.push(fv);
                    y.push(s.target);
                }
            }
            bar.inc(1);
            Ok((x, y, boxes.len()))
        })
        .collect::<Result<_>>()?;
    bar.finish_and_clear();
    let total_props: usize = per_frame.iter().map(|f| f.2).sum();
    let (x, y): (Vec<_>, Vec<_>) = per_frame
        .into_iter()
        .flat_map(|(x, y, _)| x.into_iter().zip(y))
        .unzip();
    if x.is_empty() {
        bail!("no regressor samples: the chain produced no proposals on the training frames");
    }
    let forest = regressor::train(&x, &y, &params.forest);
    writer.section(tod_core::regressor::TAG, regressor::encode(&forest))?;
    let bundle = writer.finish()?;
    Models::from_bundle(&bundle)
        .map_err(|e| anyhow::anyhow!("written bundle does not parse: {e}"))?;
    let summary = TrainSummary {
        frames: paths.len(),
        obstacles: boxes.len(),
        layers: frames_k,
        atomic_edges: (edges_total, positives),
        regressor_samples: x.len(),
        proposals_per_frame: total_props as f64 / paths.len() as f64,
    };
    Ok((bundle, summary))
}
