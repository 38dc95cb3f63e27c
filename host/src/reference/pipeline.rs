//! Float reference of the whole chain (spec §0): `tod_core::detector::detect` stage for stage
//! with the f64 stages of this module's siblings, on the same (quantised) models of a bundle.
//!
//! Order and stage boundaries are the core's: layers far to near; a layer's working image
//! (its rectangle cropped and resampled bilinearly, rounded to 8 bits as the core's); its own
//! edges E_k ([`super::edges::detect_float`], unthinned, clamped to [0, 1] as the core's Q0.16
//! saturates); the fusion ([`super::fusion`], far to near or, in the release's mode, every
//! layer reading its crop of the full sum); superpixels (per layer [`superpixel_count`]
//! regions asked for), atomic edges, occlusion features, the linear classifier's score, the
//! occlusion map O_k ([`occlusion_of_scores`]: the release's blend `O² + (1 − O)·U` or the
//! product `s · E`, normalised by its maximum; O_k = Ê_k with `plain_edges`); the frame
//! occlusion map as the pixel-wise maximum of the layers' maps resampled to frame pixels;
//! edge-box proposals per layer (orientation from [`super::edges::orientation`]) pooled far to
//! near into B^f; the 20 proposal features on the frame map, the forest's score; every box
//! ranked (min score 0, NMS, at most `max_kept`); the probability map of the leading boxes
//! scoring above `min_score` ("strong") with the background [`background`] (the frame
//! occlusion map smoothed by a triangle filter and normalised to a maximum of 1).
//!
//! Units: every map is real-valued with 1 standing for the core's 65535 (edge strengths for
//! the core's 65536; the difference, 2^−16, is far below every error measured). The stages
//! whose float reference takes a u16 map (superpixels, atomic edges, occlusion features and
//! map) get the float fused map rounded to Q0.16 (`round(v · 65535)`), the only rounding in
//! the chain apart from the 8-bit working image and the proposals' edge-box scores stored as
//! Q16.16 in [`Proposal`] (the feature code reads them from there).
//!
//! Models: the edge forest as [`super::edges::forest_of_model`] decodes it; the occlusion
//! classifier's decoded weights `m · 2^−e` and bias / 2^32 ([`LinearScore`]); the regression
//! forest's nodes with thresholds compared as `x < threshold / 65536` on float features and
//! leaves `value / 65536` ([`forest_of_model`]). Capacities are the core's
//! ([`DetectorConfig`]): atomic edges per layer, proposals per layer and pooled.

use super::channels::triangle;
use super::edges::{self, Plane};
use super::fusion::FloatFusion;
use super::occlusion::{self as occ, LinearScore, OcclusionInput};
use super::prob_map::{self, ProbParams, RankedBox};
use super::proposals::{propose_float, FloatBox, FloatConfig};
use super::regressor;
use super::superpixels::{extract_float, segment_float};
use crate::edges::model::EdgeForest;
use crate::train::regressor::{Node, TrainedForest};
use anyhow::{bail, ensure, Result};
use tod_core::atomic_edges::AtomicEdge;
use tod_core::config::FusionMode;
use tod_core::detector::{DetectorConfig, Models, OcclusionBlend};
use tod_core::layers::LayerFrame;
use tod_core::occlusion::{OcclusionModel, FEATURES};
use tod_core::proposal_features::PROPOSAL_FEATURES;
use tod_core::proposals::Proposal;
use tod_core::regressor::RegressionForest;
use tod_core::Rect;

/// The models of a bundle decoded once for the float chain.
#[derive(Clone, Debug)]
pub struct FloatModels {
    /// The edge forest as plain data.
    pub edges: EdgeForest,
    /// The occlusion classifier in real units (`None` for a plain-edges bundle).
    pub occlusion: Option<LinearScore>,
    /// The regression forest with float leaves (integer thresholds, compared / 65536).
    pub regressor: TrainedForest,
}

impl FloatModels {
    /// Decodes the models of a complete bundle (an error when the classifier or the regressor
    /// the chain needs is missing).
    pub fn new(models: &Models<'_>) -> Result<Self> {
        let occlusion = models.occlusion.as_ref().map(linear_of_model);
        if occlusion.is_none() && !models.config.plain_edges {
            bail!("the bundle has no occlusion classifier (OCCL) and is not a plain-edges bundle");
        }
        let Some(forest) = models.regressor.as_ref() else {
            bail!("the bundle has no regression forest (RFRG)");
        };
        Ok(Self {
            edges: edges::forest_of_model(&models.edges),
            occlusion,
            regressor: forest_of_model(forest)?,
        })
    }
}

/// The occlusion classifier's decoded weights in real units: weight `m · 2^−e` per feature
/// LSB, bias / 2^32.
pub fn linear_of_model(model: &OcclusionModel<'_>) -> LinearScore {
    let weights = std::array::from_fn(|j| {
        let (m, e) = model.weight(j);
        f64::from(m) * 2f64.powi(-i32::from(e))
    });
    LinearScore {
        weights,
        bias: model.bias() as f64 / 2f64.powi(32),
    }
}

/// The regression forest of a parsed `RFRG` section as trees of [`Node`]s: children become
/// indices inside their tree, leaves their value / 65536. Tree boundaries are recovered by
/// walking each tree from its root (the next tree starts after the last node reached), and
/// must end exactly at the section's node count.
pub fn forest_of_model(model: &RegressionForest<'_>) -> Result<TrainedForest> {
    let mut trees = Vec::with_capacity(model.trees());
    let mut start = 0usize;
    for t in 0..model.trees() {
        ensure!(start < model.nodes(), "tree {t} starts beyond the nodes");
        let mut end = start + 1;
        let mut stack = vec![start];
        while let Some(i) = stack.pop() {
            let n = model.node(i);
            if n.child != 0 {
                let c = n.child as usize;
                ensure!(
                    c > i && c + 1 < model.nodes(),
                    "node {i}: child {c} out of range"
                );
                end = end.max(c + 2);
                stack.extend([c, c + 1]);
            }
        }
        let nodes = (start..end)
            .map(|i| {
                let n = model.node(i);
                if n.child == 0 {
                    Node::Leaf(f64::from(n.a) / 65536.0)
                } else {
                    Node::Split {
                        feature: n.a as u8,
                        threshold: n.threshold,
                        left: (n.child as usize - start) as u32,
                    }
                }
            })
            .collect();
        trees.push(nodes);
        start = end;
    }
    ensure!(
        start == model.nodes(),
        "trees span {start} of {} nodes",
        model.nodes()
    );
    Ok(TrainedForest { trees })
}

/// Everything the float chain computed for one layer (working coordinates unless stated).
#[derive(Clone, Debug)]
pub struct FloatLayer {
    /// Where the layer sits in the frame.
    pub frame: LayerFrame,
    /// The working image, 8-bit RGB.
    pub rgb: Vec<[u8; 3]>,
    /// Own edge map E_k, [0, 1].
    pub edges: Plane,
    /// Fused map Ê_k, [0, 1], maximum 1 (0 everywhere when there is no edge).
    pub fused: Plane,
    /// Superpixel count (0 with `plain_edges`).
    pub regions: usize,
    /// Superpixel labels (empty with `plain_edges`).
    pub labels: Vec<u16>,
    /// Atomic-edge ids per pixel: 0 none, else 1 + index into `table`.
    pub edge_id: Vec<u16>,
    /// The atomic-edge table.
    pub table: Vec<AtomicEdge>,
    /// Atomic edges beyond the capacity.
    pub atomic_edge_overflow: usize,
    /// Occlusion features per atomic edge (units of the core's features).
    pub occ_features: Vec<[f64; FEATURES]>,
    /// Classifier score per atomic edge, [0, 1].
    pub edge_scores: Vec<f64>,
    /// Occlusion map O_k, [0, 1], maximum 1 (Ê_k with `plain_edges`); see
    /// [`occlusion_of_scores`].
    pub occlusion: Plane,
    /// The layer's proposals, frame coordinates, best first (empty when boxes were given).
    pub proposals: Vec<FloatBox>,
}

/// The float chain's result and every intermediate stage.
#[derive(Clone, Debug)]
pub struct FloatDetection {
    /// Frame width.
    pub width: usize,
    /// Frame height.
    pub height: usize,
    /// Per layer, index 0 = nearest (as the core's `layer` numbers).
    pub layers: Vec<FloatLayer>,
    /// Frame occlusion map (maximum over layers), [0, 1], `width · height`.
    pub frame_occlusion: Vec<f64>,
    /// The probability map's background ([`background`] of the frame occlusion map), [0, 1].
    pub background: Vec<f64>,
    /// The probability map's dense tie-break image ([`dense`]), [0, 1].
    pub dense: Vec<f64>,
    /// The scored boxes: pooled B^f (edge-box score as Q16.16) or the given ones.
    pub boxes: Vec<Proposal>,
    /// Proposals that did not fit the pool.
    pub proposal_overflow: usize,
    /// Boxes above `min_score` the NMS would have kept past `max_kept`.
    pub detection_overflow: usize,
    /// Their 20 features, real units.
    pub features: Vec<[f64; PROPOSAL_FEATURES]>,
    /// Their forest scores, [0, 1].
    pub scores: Vec<f64>,
    /// Ranked detections, best first: every box scoring above 0 that survived the NMS, up to
    /// `max_kept`.
    pub ranked: Vec<RankedBox>,
    /// The leading ranked boxes scoring above `min_score`: the ones the probability map sums.
    pub strong: usize,
    /// Probability per frame pixel, [0, 1].
    pub prob: Vec<f64>,
}

/// The ranking parameters of a core configuration in real units.
pub fn prob_params(cfg: &DetectorConfig) -> ProbParams {
    let p = &cfg.prob;
    ProbParams {
        min_score: f64::from(p.min_score) / 65536.0,
        nms_iou: p.nms_iou.0 as f64 / p.nms_iou.1 as f64,
        max_kept: p.max_kept,
        ceiling: f64::from(p.background_ceiling) / 65535.0,
        tie: f64::from(p.tie_band) / 65535.0,
    }
}

/// Target superpixel count of an `n`-pixel layer, as the core's detector asks for it:
/// `n / superpixel_area` clamped to [64, max(64, min(3/4 · max_regions, 65535))].
pub fn superpixel_count(cfg: &DetectorConfig, n: usize) -> u16 {
    let cap = (cfg.max_regions * 3 / 4).min(u16::MAX as usize);
    (n / cfg.superpixel_area.max(1)).clamp(64, cap.max(64)) as u16
}

/// A map scaled so that its maximum is 1 (an all-zero map stays zero).
fn normalise_max(v: &mut [f64]) {
    let max = v.iter().copied().fold(0.0, f64::max);
    if max > 0.0 {
        for x in v.iter_mut() {
            *x /= max;
        }
    }
}

/// The release blend with the bundle's `ucm_contours`: `O² + (1 − O)·U` on the atomic edges'
/// pixels, O the edge's score and U (`ucm`, per pixel in [0, 1]) the ultrametric contour map
/// (`reference::ucm`), 0 elsewhere, divided by its maximum.
pub fn release_with_ucm(ucm: &[f64], edge_id: &[u16], scores: &[f64]) -> Vec<f64> {
    let mut o: Vec<f64> = ucm
        .iter()
        .zip(edge_id)
        .map(
            |(&u, &id)| match usize::from(id).checked_sub(1).and_then(|k| scores.get(k)) {
                Some(&s) => s * s + (1.0 - s) * u,
                None => 0.0,
            },
        )
        .collect();
    normalise_max(&mut o);
    o
}

/// A layer's occlusion map O_k in [0, 1] (maximum 1, all 0 without edges) from the fused map
/// `fused` (u16 Q0.16, as the stages read it), the atomic-edge ids (0 none, else 1 + index)
/// and the classifier's per-edge scores in [0, 1]. [`OcclusionBlend::Release`]: O = the edge's
/// score on its pixels, U = fused / 65536 on boundary pixels (0 elsewhere), `O² + (1 − O)·U`;
/// [`OcclusionBlend::Product`]: `s · E`; either divided by its maximum.
pub fn occlusion_of_scores(
    blend: OcclusionBlend,
    fused: &[u16],
    edge_id: &[u16],
    scores: &[f64],
) -> Vec<f64> {
    let mut o = match blend {
        OcclusionBlend::Product => occ::occlusion_map(fused, edge_id, scores),
        OcclusionBlend::Release => fused
            .iter()
            .zip(edge_id)
            .map(
                |(&e, &id)| match usize::from(id).checked_sub(1).and_then(|k| scores.get(k)) {
                    Some(&s) => s * s + (1.0 - s) * f64::from(e) / 65536.0,
                    None => 0.0,
                },
            )
            .collect(),
    };
    normalise_max(&mut o);
    o
}

/// The probability map's background: the frame occlusion map (`w · h`, [0, 1]) smoothed by
/// the triangle filter of radius `radius` (border replicated; 0 = unchanged), values below
/// half a Q0.16 step set to 0, and divided by its maximum.
pub fn background(frame_occ: &[f64], w: usize, h: usize, radius: usize) -> Vec<f64> {
    let mut b = if radius == 0 {
        frame_occ.to_vec()
    } else {
        triangle(frame_occ, w, h, radius)
    };
    // Where the smoothed map rounds to 0 in the core's Q0.16 it is 0 here too: the
    // probability map's tie-break band starts where the background is exactly 0, a step
    // the two chains must take at the same pixels.
    for v in b.iter_mut().filter(|v| **v < 0.5 / 65535.0) {
        *v = 0.0;
    }
    normalise_max(&mut b);
    b
}

/// The probability map's dense tie-break image, as the core's (`tod_core::detector`'s
/// `dense_map`): over the base rectangle (`base`, `fused`: the fusion sum in real units, 0
/// outside) the mean of the sum smoothed by the triangle filter of `cfg.background_radius`
/// (border replicated) and divided by its maximum, and a coarse term; elsewhere the coarse
/// term alone. The coarse term is resampled bilinearly to the `w` x `h` frame from a grid of
/// `cfg.background_block`-pixel blocks, where it is the larger of the sum's block means
/// smoothed by `cfg.background_block_radius` blocks over their maximum, and the contrast
/// floor: the block means of the luma contrast of `rgb` ([`block_contrast`]) smoothed by
/// `cfg.contrast_radius` blocks, over their maximum, times `cfg.contrast_ceiling`.
pub fn dense(
    cfg: &DetectorConfig,
    w: usize,
    h: usize,
    base: Rect,
    fused: &[f64],
    rgb: &[[u8; 3]],
) -> Vec<f64> {
    let (bw, bh) = (base.w as usize, base.h as usize);
    let blk = cfg.background_block.max(1);
    let (gw, gh) = (w.div_ceil(blk), h.div_ceil(blk));
    let mut floor = vec![0.0; gw * gh];
    if cfg.contrast_ceiling > 0 {
        let contrast = block_contrast(rgb, w, h, blk);
        floor = triangle(&contrast, gw, gh, cfg.contrast_radius);
        normalise_max(&mut floor);
        let top = f64::from(cfg.contrast_ceiling) / 65535.0;
        floor.iter_mut().for_each(|v| *v *= top);
    }
    let mut spread = vec![0.0; gw * gh];
    let mut fine = Vec::new();
    if bw * bh > 0 {
        fine = triangle(fused, bw, bh, cfg.background_radius);
        normalise_max(&mut fine);
        let mut grid = vec![0.0; gw * gh];
        for (gy, row) in grid.chunks_exact_mut(gw).enumerate() {
            for (gx, g) in row.iter_mut().enumerate() {
                let (ys, xs) = (gy * blk..(gy + 1) * blk, gx * blk..(gx + 1) * blk);
                let mut total = 0.0;
                for y in ys {
                    for x in xs.clone() {
                        let (bx, by) = (
                            x.wrapping_sub(base.x as usize),
                            y.wrapping_sub(base.y as usize),
                        );
                        if bx < bw && by < bh {
                            total += fused[by * bw + bx];
                        }
                    }
                }
                *g = total / (blk * blk) as f64;
            }
        }
        spread = triangle(&grid, gw, gh, cfg.background_block_radius);
        normalise_max(&mut spread);
    }
    for (s, &f) in spread.iter_mut().zip(&floor) {
        *s = s.max(f);
    }
    let grid = Plane {
        w: gw,
        h: gh,
        v: spread,
    };
    let mut d = edges::resize(&grid, w, h).v;
    for (y, row) in fine.chunks_exact(bw.max(1)).enumerate() {
        let at = (base.y as usize + y) * w + base.x as usize;
        for (c, &v) in d[at..at + bw].iter_mut().zip(row) {
            *c = (*c + v) / 2.0;
        }
    }
    d
}

/// The luma contrast per block of `blk` x `blk` frame pixels (a `w.div_ceil(blk)` x
/// `h.div_ceil(blk)` grid), in the core's units (32 × the mean per pixel): with
/// `Y = R + 2G + B`, each pixel adds `|Y(x + 1, y) − Y(x, y)| + |Y(x, y + 1) − Y(x, y)|`,
/// each term only where the neighbour is in the frame, and every block divides by `blk²`.
pub fn block_contrast(rgb: &[[u8; 3]], w: usize, h: usize, blk: usize) -> Vec<f64> {
    let (gw, gh) = (w.div_ceil(blk), h.div_ceil(blk));
    let luma = |x: usize, y: usize| {
        let p = rgb[y * w + x];
        f64::from(p[0]) + 2.0 * f64::from(p[1]) + f64::from(p[2])
    };
    let mut grid = vec![0.0; gw * gh];
    for y in 0..h {
        for x in 0..w {
            let v = luma(x, y);
            let mut t = 0.0;
            if x + 1 < w {
                t += (luma(x + 1, y) - v).abs();
            }
            if y + 1 < h {
                t += (luma(x, y + 1) - v).abs();
            }
            grid[(y / blk) * gw + x / blk] += t;
        }
    }
    let n = (blk * blk) as f64;
    grid.iter_mut().for_each(|g| *g = *g * 32.0 / n);
    grid
}

/// Ranks every box (score above 0, NMS, at most `max_kept`) and returns the ranked boxes, how
/// many of the leading ones score above `min_score` (those the probability map sums), and how
/// many boxes above `min_score` the NMS would have kept past `max_kept`.
pub fn rank_all(
    params: &ProbParams,
    boxes: &[Proposal],
    scores: &[f64],
) -> (Vec<RankedBox>, usize, usize) {
    let all = ProbParams {
        min_score: 0.0,
        ..*params
    };
    let (ranked, overflow) = prob_map::rank_counted(&all, boxes, scores, params.min_score);
    let strong = ranked
        .iter()
        .take_while(|b| b.score > params.min_score)
        .count();
    (ranked, strong, overflow)
}

/// A layer's working image: its rectangle of `rgb` (`width` pixels per row) resampled
/// bilinearly per channel in f64 and rounded to 8 bits.
pub fn working_image(rgb: &[[u8; 3]], width: usize, layer: &LayerFrame) -> Vec<[u8; 3]> {
    let r = layer.rect;
    let (rw, rh) = (r.w as usize, r.h as usize);
    let (ww, wh) = layer.working_size();
    let planes: Vec<Plane> = (0..3)
        .map(|k| {
            let mut v = Vec::with_capacity(rw * rh);
            for y in r.y as usize..r.y as usize + rh {
                for x in r.x as usize..r.x as usize + rw {
                    v.push(f64::from(rgb[y * width + x][k]));
                }
            }
            edges::resize(&Plane { w: rw, h: rh, v }, ww, wh)
        })
        .collect();
    (0..ww * wh)
        .map(|i| std::array::from_fn(|k| planes[k].v[i].round().clamp(0.0, 255.0) as u8))
        .collect()
}

/// A [0, 1] map as u16 Q0.16 (1 → 65535).
fn to_q16(v: &[f64]) -> Vec<u16> {
    v.iter()
        .map(|&x| (x * 65535.0).round().clamp(0.0, 65535.0) as u16)
        .collect()
}

/// The float chain's per-frame state.
struct Run<'m> {
    models: &'m Models<'m>,
    float: &'m FloatModels,
    cfg: &'m DetectorConfig,
    search: Option<FloatConfig>,
    fusion: FloatFusion,
    frame_occ: Vec<f64>,
    pool: Vec<Proposal>,
    overflow: usize,
    layers: Vec<Option<FloatLayer>>,
    /// The shared layer's edges when the layers at the frame's scale share them (as the
    /// core's, [`tod_core::detector::shared_layer`]), and its rectangle.
    shared: Option<Plane>,
    shared_rect: Rect,
}

impl Run<'_> {
    /// The float edge map of a working image, clamped to [0, 1].
    fn edges_of(&self, img: &[[u8; 3]], w: usize, h: usize) -> Plane {
        let e = &self.cfg.edges;
        let mut own = edges::detect_float(
            &self.float.edges,
            img,
            w,
            h,
            e.sharpen,
            e.multiscale,
            e.thin,
        );
        for v in own.v.iter_mut() {
            *v = v.clamp(0.0, 1.0);
        }
        own
    }

    /// Working image and own edges of layer `k`, added to the fusion sum.
    fn layer_edges(&mut self, rgb: &[[u8; 3]], k: usize) -> Result<()> {
        let c = &self.models.config;
        let layer = c.layers()[k];
        let (ww, wh) = layer.working_size();
        let img = working_image(rgb, c.width, &layer);
        let own = match &self.shared {
            // As the core: a layer at the frame's scale cuts its edges from the shared
            // layer's.
            Some(shared) if layer.shift == 0 => {
                let base = self.shared_rect;
                let (ox, oy) = (
                    (layer.rect.x - base.x) as usize,
                    (layer.rect.y - base.y) as usize,
                );
                let v = (0..wh)
                    .flat_map(|y| {
                        let at = (oy + y) * shared.w + ox;
                        shared.v[at..at + ww].iter().copied()
                    })
                    .collect();
                Plane { w: ww, h: wh, v }
            }
            _ => self.edges_of(&img, ww, wh),
        };
        self.fusion.accumulate(&layer, &own)?;
        self.layers[k] = Some(FloatLayer {
            frame: layer,
            rgb: img,
            edges: own,
            fused: Plane {
                w: ww,
                h: wh,
                v: Vec::new(),
            },
            regions: 0,
            labels: Vec::new(),
            edge_id: Vec::new(),
            table: Vec::new(),
            atomic_edge_overflow: 0,
            occ_features: Vec::new(),
            edge_scores: Vec::new(),
            occlusion: Plane {
                w: ww,
                h: wh,
                v: Vec::new(),
            },
            proposals: Vec::new(),
        });
        Ok(())
    }

    /// Everything after the fusion for layer `k`.
    fn layer_rest(&mut self, k: usize) -> Result<()> {
        let Some(mut l) = self.layers[k].take() else {
            bail!("layer {k}: fusion read before its edges were added");
        };
        let (ww, wh) = l.frame.working_size();
        l.fused = self.fusion.extract(&l.frame)?.0;
        if self.models.config.plain_edges {
            l.occlusion = l.fused.clone();
        } else {
            let Some(model) = self.float.occlusion.as_ref() else {
                bail!("no occlusion classifier");
            };
            let fused = to_q16(&l.fused.v);
            let sp = tod_core::superpixels::SuperpixelConfig {
                k: superpixel_count(self.cfg, ww * wh),
                ..self.cfg.superpixels
            };
            let (regions, labels) = segment_float(&sp, &l.rgb, &fused, ww, wh);
            ensure!(
                regions <= self.cfg.max_regions,
                "layer {k}: {regions} superpixels, capacity {}",
                self.cfg.max_regions
            );
            let (count, edge_id, table) =
                extract_float(&labels, &fused, ww, wh, self.cfg.max_atomic_edges);
            let feats = occ::features(&OcclusionInput {
                width: ww,
                height: wh,
                rgb: &l.rgb,
                edges: &fused,
                labels: &labels,
                regions,
                edge_id: &edge_id,
                table: &table,
            })?;
            let scores: Vec<f64> = feats.iter().map(|f| model.score(f)).collect();
            let o = if self.models.config.ucm_contours
                && self.cfg.occlusion_blend == OcclusionBlend::Release
            {
                let u = if self.models.config.ucm_affinity {
                    let strength = super::affinity::boundary_strength(
                        &self.float.edges,
                        &l.rgb,
                        &labels,
                        ww,
                        wh,
                        &table,
                    );
                    let levels = super::ucm::contours(regions, &table, &strength);
                    super::ucm::paint(&edge_id, &levels)
                } else {
                    super::ucm::ucm_map(regions, &table, &fused, &edge_id)
                };
                release_with_ucm(&u, &edge_id, &scores)
            } else {
                occlusion_of_scores(self.cfg.occlusion_blend, &fused, &edge_id, &scores)
            };
            let o = if self.models.config.fused_floor {
                o.iter().zip(&l.fused.v).map(|(&o, &f)| o.max(f)).collect()
            } else {
                o
            };
            l.regions = regions;
            l.labels = labels;
            l.edge_id = edge_id;
            l.table = table;
            l.atomic_edge_overflow = count.overflow;
            l.occ_features = feats;
            l.edge_scores = scores;
            l.occlusion = Plane { w: ww, h: wh, v: o };
        }
        self.merge(&l);
        if let Some(fc) = &self.search {
            let orient = edges::orientation(&l.occlusion);
            l.proposals = propose_float(
                fc,
                &l.occlusion.v,
                &orient.v,
                (ww, wh),
                &l.frame,
                Some(&self.models.prior.for_layer(k)),
                self.cfg.proposals_per_layer,
            );
            for b in &l.proposals {
                if self.pool.len() < self.cfg.max_proposals {
                    self.pool.push(Proposal {
                        x: b.rect.x,
                        y: b.rect.y,
                        w: b.rect.w,
                        h: b.rect.h,
                        score: (b.score * 65536.0).round().clamp(0.0, u32::MAX as f64) as u32,
                    });
                } else {
                    self.overflow += 1;
                }
            }
        }
        self.layers[k] = Some(l);
        Ok(())
    }

    /// Folds a layer's occlusion map into the frame map (pixel-wise maximum).
    fn merge(&mut self, l: &FloatLayer) {
        let r = l.frame.rect;
        let (rw, rh) = (r.w as usize, r.h as usize);
        let up = edges::resize(&l.occlusion, rw, rh);
        let w = self.models.config.width;
        for y in 0..rh {
            let at = (r.y as usize + y) * w + r.x as usize;
            for (o, &v) in self.frame_occ[at..at + rw]
                .iter_mut()
                .zip(&up.v[y * rw..(y + 1) * rw])
            {
                *o = o.max(v);
            }
        }
    }
}

/// Runs the float chain on one frame with models decoded by [`FloatModels::new`].
/// `proposals`: score these boxes (frame coordinates) instead of searching.
pub fn detect_float_with(
    models: &Models<'_>,
    float: &FloatModels,
    cfg: &DetectorConfig,
    rgb: &image::RgbImage,
    proposals: Option<&[Proposal]>,
) -> Result<FloatDetection> {
    let c = &models.config;
    let (w, h) = (c.width, c.height);
    ensure!(
        (rgb.width() as usize, rgb.height() as usize) == (w, h),
        "frame is {}x{}, the bundle was trained for {w}x{h} frames",
        rgb.width(),
        rgb.height()
    );
    let px: Vec<[u8; 3]> = rgb.pixels().map(|p| p.0).collect();
    let layers = c.layers();
    let base = layers.first().map_or(Rect::default(), |l| l.rect);
    let mut run = Run {
        models,
        float,
        cfg,
        search: proposals
            .is_none()
            .then(|| FloatConfig::from(&cfg.edge_boxes)),
        fusion: FloatFusion::new(base),
        frame_occ: vec![0.0; w * h],
        pool: Vec::new(),
        overflow: 0,
        layers: vec![None; layers.len()],
        shared: None,
        shared_rect: Rect::default(),
    };
    if let Some(near) = tod_core::detector::shared_layer(c).and_then(|k| layers.get(k)) {
        let (ww, wh) = near.working_size();
        let img = working_image(&px, w, near);
        run.shared = Some(run.edges_of(&img, ww, wh));
        run.shared_rect = near.rect;
    }
    for k in (0..layers.len()).rev() {
        run.layer_edges(&px, k)?;
        if c.fusion == FusionMode::FarToNear {
            run.layer_rest(k)?;
        }
    }
    if c.fusion == FusionMode::FullCrop {
        for k in (0..layers.len()).rev() {
            run.layer_rest(k)?;
        }
    }
    let boxes: Vec<Proposal> = match proposals {
        Some(given) => given.to_vec(),
        None => std::mem::take(&mut run.pool),
    };
    let features = regressor::features(&px, &run.frame_occ, w, h, &boxes);
    let scores: Vec<f64> = features
        .iter()
        .map(|f| regressor::predict(&float.regressor, f))
        .collect();
    let params = prob_params(cfg);
    let (ranked, strong, detection_overflow) = rank_all(&params, &boxes, &scores);
    let background = background(&run.frame_occ, w, h, cfg.background_radius);
    let dense = dense(cfg, w, h, run.fusion.base(), run.fusion.sum(), &px);
    let prob = prob_map::probability_map(
        &params,
        &ranked[..strong],
        Some(&background),
        Some(&dense),
        w,
        h,
    );
    Ok(FloatDetection {
        width: w,
        height: h,
        layers: run.layers.into_iter().flatten().collect(),
        frame_occlusion: run.frame_occ,
        background,
        dense,
        boxes,
        proposal_overflow: run.overflow,
        detection_overflow,
        features,
        scores,
        ranked,
        strong,
        prob,
    })
}

/// Runs the float chain on one frame (decoding the models first; use [`detect_float_with`]
/// for many frames).
pub fn detect_float(
    models: &Models<'_>,
    cfg: &DetectorConfig,
    rgb: &image::RgbImage,
    proposals: Option<&[Proposal]>,
) -> Result<FloatDetection> {
    detect_float_with(models, &FloatModels::new(models)?, cfg, rgb, proposals)
}

/// The float result in the core's output formats: probability map rounded to Q0.16
/// (65535 = 1) and the ranked boxes with their scores in [0, 1] as `[x, y, w, h, score]`.
pub fn outputs(d: &FloatDetection) -> (Vec<u16>, Vec<[f64; 5]>) {
    let rows = d
        .ranked
        .iter()
        .map(|b| {
            [
                f64::from(b.rect.x),
                f64::from(b.rect.y),
                f64::from(b.rect.w),
                f64::from(b.rect.h),
                b.score,
            ]
        })
        .collect();
    (to_q16(&d.prob), rows)
}

/// Runs the float chain on one image for `tod detect --float`: the result in the core's
/// [`crate::cmd::detect::Detection`] (probability map rounded to Q0.16, box scores rounded to
/// Q0.16 so that `box_row` writes them in [0, 1], the report's counts from the float stages;
/// proposals a layer cut at its capacity are not counted, as `propose_float` does not report them).
pub fn detect_image_float(
    models: &Models<'_>,
    float: &FloatModels,
    cfg: &DetectorConfig,
    img: &image::RgbImage,
    proposals: Option<&[Proposal]>,
) -> Result<crate::cmd::detect::Detection> {
    let d = detect_float_with(models, float, cfg, img, proposals)?;
    let mut report = tod_core::detector::Report::default();
    for (k, l) in d.layers.iter().enumerate() {
        report.regions[k] = l.regions;
        report.atomic_edges[k] = l.table.len();
        report.atomic_edge_overflow += l.atomic_edge_overflow;
    }
    report.proposal_overflow = d.proposal_overflow;
    report.detection_overflow = d.detection_overflow;
    report.proposals = d.boxes.len();
    report.detections = d.ranked.len();
    report.strong = d.strong;
    let boxes = d
        .ranked
        .iter()
        .map(|b| tod_core::prob_map::ScoredBox {
            x: b.rect.x,
            y: b.rect.y,
            w: b.rect.w,
            h: b.rect.h,
            score: (b.score * 65535.0).round().clamp(0.0, 65535.0) as u16,
            reserved: 0,
        })
        .collect();
    Ok(crate::cmd::detect::Detection {
        prob: to_q16(&d.prob),
        boxes,
        report,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::train::regressor::{encode, train, ForestParams};
    use tod_core::regressor::RegressionForest;

    #[test]
    fn forest_round_trips_through_the_core_section() {
        let mut rng = crate::rng::Rng::new(3);
        let x: Vec<[i32; PROPOSAL_FEATURES]> = (0..300)
            .map(|_| std::array::from_fn(|_| rng.below(65536) as i32))
            .collect();
        let y: Vec<f64> = x.iter().map(|f| f64::from(f[3] % 1000) / 1000.0).collect();
        let params = ForestParams {
            trees: 5,
            ..ForestParams::default()
        };
        let trained = train(&x, &y, &params);
        let bytes = encode(&trained);
        let core = RegressionForest::parse(&bytes).unwrap();
        let back = forest_of_model(&core).unwrap();
        assert_eq!(back.trees.len(), 5);
        for (a, b) in back.trees.iter().zip(&trained.trees) {
            assert_eq!(a.len(), b.len());
        }
        for f in &x[..50] {
            let want = f64::from(core.predict(f)) / 65536.0;
            let got = back.predict(f);
            // The core rounds the mean of the Q0.16 leaves once.
            assert!((want - got).abs() <= 0.5 / 65536.0 + 1e-12, "{want} {got}");
        }
    }
}
