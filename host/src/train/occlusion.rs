//! Training of the occlusion-edge classifier (spec §4) and its `OCCL` bundle section.
//!
//! - [`gt_boundaries`]: the ground-truth object boundaries of a frame from its Lost and Found
//!   label and instance maps;
//! - [`edge_labels`]: 1 for an atomic edge most of whose pixels lie within 2 px of such a
//!   boundary, 0 otherwise;
//! - [`train`]: ridge regression `min Σ (u − cᵀz − b)² + γ‖c‖²` on standardised features z,
//!   solved in closed form in f64 (Cholesky), the standardisation then folded into weights per
//!   feature unit ([`TrainedOcclusion::linear`]);
//! - [`encode`]: the `OCCL` section parsed by `tod_core::occlusion::OcclusionModel`.
//!
//! Also here, for tests and measurements before the superpixel stage exists: [`toy_scene`], a
//! small generated road scene with its superpixels, and [`simple_atomic_edges`], a plain
//! boundary tracer in the spec's convention (§3: between differently labelled right/down
//! neighbours, mark the pixel with the larger edge value).

// Dense linear algebra and per-channel loops read clearer with indices.
#![allow(clippy::needless_range_loop)]

use crate::reference::occlusion::LinearScore;
use crate::rng::Rng;
use anyhow::{bail, ensure, Result};
use std::collections::HashMap;
use tod_core::atomic_edges::AtomicEdge;
use tod_core::occlusion::model::{
    ACC_FRAC, BIAS_FRAC, FEATURE_FORMAT, HEADER_LEN, MAX_EXPONENT, SECTION_LEN, SECTION_VERSION,
};
use tod_core::occlusion::FEATURES;

/// Distance (pixels, Euclidean) within which an edge pixel counts as on a ground-truth boundary.
pub const GT_RADIUS: i64 = 2;

/// Training data: the feature vectors of atomic edges and their labels.
#[derive(Clone, Debug, Default)]
pub struct OcclusionSample {
    /// Fixed-point features from `tod_core::occlusion::features`.
    pub features: Vec<[i32; FEATURES]>,
    /// 1 occlusion edge, 0 trivial edge.
    pub labels: Vec<f64>,
}

/// A trained classifier with the float weights and what it was trained with.
#[derive(Clone, Debug)]
pub struct TrainedOcclusion {
    /// Coefficients on the standardised features.
    pub coef: [f64; FEATURES],
    /// Intercept on the standardised features (the mean label).
    pub intercept: f64,
    /// Feature means.
    pub mean: [f64; FEATURES],
    /// Feature standard deviations (1 where a feature is constant; its coefficient is 0).
    pub std: [f64; FEATURES],
    /// Ridge parameter γ.
    pub gamma: f64,
    /// Training edges.
    pub edges: usize,
    /// Fraction of positive training edges.
    pub positive_rate: f64,
}

impl TrainedOcclusion {
    /// The classifier in feature units (standardisation folded in).
    pub fn linear(&self) -> LinearScore {
        let mut weights = [0.0; FEATURES];
        let mut bias = self.intercept;
        for j in 0..FEATURES {
            weights[j] = self.coef[j] / self.std[j];
            bias -= weights[j] * self.mean[j];
        }
        LinearScore { weights, bias }
    }
}

/// Ground-truth boundary pixels: between 4-neighbours whose instance ids differ, or whose
/// label ids differ when one of them is an obstacle (label ≥ 2); both pixels are marked.
/// Instance values on non-obstacle pixels (Cityscapes-style class ids) thus give the
/// boundaries of other objects too (see `crate::dataset::laf`).
pub fn gt_boundaries(
    instance_ids: &[u16],
    label_ids: &[u8],
    width: usize,
    height: usize,
) -> Vec<bool> {
    let n = width * height;
    let mut out = vec![false; n];
    if instance_ids.len() < n || label_ids.len() < n {
        return out;
    }
    let differs = |p: usize, q: usize| {
        instance_ids[p] != instance_ids[q]
            || (label_ids[p] != label_ids[q] && (label_ids[p] >= 2 || label_ids[q] >= 2))
    };
    for y in 0..height {
        for x in 0..width {
            let p = y * width + x;
            for q in [
                (x + 1 < width).then_some(p + 1),
                (y + 1 < height).then_some(p + width),
            ]
            .into_iter()
            .flatten()
            {
                if differs(p, q) {
                    out[p] = true;
                    out[q] = true;
                }
            }
        }
    }
    out
}

/// Label of every atomic edge: 1 when more than half of its pixels (in `edge_id`) lie within
/// [`GT_RADIUS`] px of a `gt_boundary` pixel, else 0 (also for an edge with no pixel).
pub fn edge_labels(
    edge_id: &[u16],
    width: usize,
    table: &[AtomicEdge],
    gt_boundary: &[bool],
) -> Vec<f64> {
    let height = edge_id.len().checked_div(width).unwrap_or(0);
    let near = dilate(gt_boundary, width, height, GT_RADIUS);
    let mut hits = vec![(0usize, 0usize); table.len()];
    for (i, &id) in edge_id.iter().enumerate().take(width * height) {
        if let Some(h) = usize::from(id).checked_sub(1).and_then(|k| hits.get_mut(k)) {
            h.0 += 1;
            h.1 += usize::from(near.get(i).copied().unwrap_or(false));
        }
    }
    hits.iter()
        .map(|&(n, k)| if n > 0 && 2 * k > n { 1.0 } else { 0.0 })
        .collect()
}

/// Pixels within Euclidean distance `r` of a set pixel.
fn dilate(m: &[bool], w: usize, h: usize, r: i64) -> Vec<bool> {
    let mut out = vec![false; w * h];
    for y in 0..h as i64 {
        for x in 0..w as i64 {
            if !m.get((y * w as i64 + x) as usize).copied().unwrap_or(false) {
                continue;
            }
            for dy in -r..=r {
                for dx in -r..=r {
                    let (u, v) = (x + dx, y + dy);
                    if dx * dx + dy * dy <= r * r
                        && u >= 0
                        && v >= 0
                        && u < w as i64
                        && v < h as i64
                    {
                        out[(v * w as i64 + u) as usize] = true;
                    }
                }
            }
        }
    }
    out
}

/// Ridge regression on the standardised features of all samples, in closed form.
pub fn train(samples: &[OcclusionSample], gamma: f64) -> Result<TrainedOcclusion> {
    ensure!(
        gamma >= 0.0 && gamma.is_finite(),
        "ridge parameter γ = {gamma} must be ≥ 0"
    );
    let mut rows: Vec<(&[i32; FEATURES], f64)> = Vec::new();
    for (i, s) in samples.iter().enumerate() {
        ensure!(
            s.features.len() == s.labels.len(),
            "sample {i}: {} feature vectors, {} labels",
            s.features.len(),
            s.labels.len()
        );
        rows.extend(s.features.iter().zip(s.labels.iter().copied()));
    }
    ensure!(
        rows.len() >= 2,
        "at least two training edges needed, got {}",
        rows.len()
    );
    let n = rows.len() as f64;
    let mut mean = [0.0; FEATURES];
    for (x, _) in &rows {
        for j in 0..FEATURES {
            mean[j] += f64::from(x[j]) / n;
        }
    }
    let mut std = [0.0; FEATURES];
    for (x, _) in &rows {
        for j in 0..FEATURES {
            std[j] += (f64::from(x[j]) - mean[j]).powi(2) / n;
        }
    }
    let constant: Vec<bool> = std.iter().map(|&v| v.sqrt() < 1e-9).collect();
    for j in 0..FEATURES {
        std[j] = if constant[j] { 1.0 } else { std[j].sqrt() };
    }
    let ubar = rows.iter().map(|r| r.1).sum::<f64>() / n;
    // Normal equations (ZᵀZ + γI) c = Zᵀ(u − ū).
    let mut a = [[0.0; FEATURES]; FEATURES];
    let mut rhs = [0.0; FEATURES];
    let mut z = [0.0; FEATURES];
    for (x, u) in &rows {
        for j in 0..FEATURES {
            z[j] = if constant[j] {
                0.0
            } else {
                (f64::from(x[j]) - mean[j]) / std[j]
            };
        }
        for j in 0..FEATURES {
            rhs[j] += z[j] * (u - ubar);
            for k in 0..=j {
                a[j][k] += z[j] * z[k];
            }
        }
    }
    for j in 0..FEATURES {
        for k in 0..j {
            a[k][j] = a[j][k];
        }
        // A constant feature's row is the identity, so its coefficient is 0.
        a[j][j] += if constant[j] { 1.0 } else { gamma };
    }
    let coef = cholesky_solve(a, rhs)?;
    Ok(TrainedOcclusion {
        coef,
        intercept: ubar,
        mean,
        std,
        gamma,
        edges: rows.len(),
        positive_rate: ubar,
    })
}

/// Solves `a x = b` for symmetric positive definite `a`.
fn cholesky_solve(
    mut a: [[f64; FEATURES]; FEATURES],
    b: [f64; FEATURES],
) -> Result<[f64; FEATURES]> {
    for j in 0..FEATURES {
        let mut d = a[j][j];
        for k in 0..j {
            d -= a[j][k] * a[j][k];
        }
        if d <= 1e-12 * a[j][j].abs().max(1.0) {
            bail!("normal equations are singular (feature {j}); use a ridge parameter γ > 0");
        }
        let d = d.sqrt();
        a[j][j] = d;
        for i in j + 1..FEATURES {
            let mut s = a[i][j];
            for k in 0..j {
                s -= a[i][k] * a[j][k];
            }
            a[i][j] = s / d;
        }
    }
    let mut y = [0.0; FEATURES];
    for i in 0..FEATURES {
        let mut s = b[i];
        for k in 0..i {
            s -= a[i][k] * y[k];
        }
        y[i] = s / a[i][i];
    }
    let mut x = [0.0; FEATURES];
    for i in (0..FEATURES).rev() {
        let mut s = y[i];
        for k in i + 1..FEATURES {
            s -= a[k][i] * x[k];
        }
        x[i] = s / a[i][i];
    }
    Ok(x)
}

/// Weight `w` (score per feature LSB) as (mantissa, exponent) with `w ≈ m · 2^-e`: the largest
/// exponent ≤ [`MAX_EXPONENT`] that keeps `|m| < 2^30`.
pub fn quantise_weight(w: f64) -> (i32, u16) {
    if w == 0.0 || !w.is_finite() {
        return (0, 0);
    }
    let e = (29 - w.abs().log2().floor() as i64).clamp(0, i64::from(MAX_EXPONENT));
    let m = (w * 2f64.powi(e as i32)).round();
    (
        m.clamp(-(2f64.powi(31)), 2f64.powi(31) - 1.0) as i32,
        e as u16,
    )
}

/// The classifier the section encodes, decoded back to real units (what the core computes,
/// up to its final rounding to Q0.16).
pub fn quantised(model: &TrainedOcclusion) -> LinearScore {
    let lin = model.linear();
    let mut weights = [0.0; FEATURES];
    for (q, &w) in weights.iter_mut().zip(&lin.weights) {
        let (m, e) = quantise_weight(w);
        *q = f64::from(m) * 2f64.powi(-i32::from(e));
    }
    let b = quantise_bias(lin.bias);
    LinearScore {
        weights,
        bias: b as f64 / 2f64.powi(BIAS_FRAC as i32),
    }
}

fn quantise_bias(b: f64) -> i64 {
    (b * 2f64.powi(BIAS_FRAC as i32))
        .round()
        .clamp(-9.2e18, 9.2e18) as i64
}

/// The `OCCL` section of `model` (`docs/model-format.md`).
pub fn encode(model: &TrainedOcclusion) -> Vec<u8> {
    let _ = ACC_FRAC;
    let lin = model.linear();
    let mut out = Vec::with_capacity(SECTION_LEN);
    out.extend_from_slice(&SECTION_VERSION.to_le_bytes());
    out.extend_from_slice(&(FEATURES as u16).to_le_bytes());
    out.extend_from_slice(&FEATURE_FORMAT.to_le_bytes());
    out.extend_from_slice(&quantise_bias(lin.bias).to_le_bytes());
    debug_assert_eq!(out.len(), HEADER_LEN);
    for &w in &lin.weights {
        let (m, e) = quantise_weight(w);
        out.extend_from_slice(&m.to_le_bytes());
        out.extend_from_slice(&e.to_le_bytes());
        out.extend_from_slice(&0u16.to_le_bytes());
    }
    out
}

/// Average precision (area under the precision-recall curve, step interpolation: the mean of
/// the precision at each positive's rank) of `scores` against binary `labels`.
pub fn average_precision(scores: &[f64], labels: &[f64]) -> f64 {
    let mut idx: Vec<usize> = (0..scores.len()).collect();
    idx.sort_by(|&a, &b| scores[b].total_cmp(&scores[a]).then(a.cmp(&b)));
    let positives = labels.iter().filter(|&&l| l > 0.5).count();
    if positives == 0 {
        return 0.0;
    }
    let (mut tp, mut sum) = (0usize, 0.0);
    for (rank, &i) in idx.iter().enumerate() {
        if labels[i] > 0.5 {
            tp += 1;
            sum += tp as f64 / (rank + 1) as f64;
        }
    }
    sum / positives as f64
}

/// Atomic edges of a label map in the spec's convention (§3): for every pixel and its right
/// and down neighbour with a different label, the one with the larger edge value (the first
/// on a tie) is a boundary pixel of the edge between the two labels, unless it already
/// belongs to another edge. Edges are numbered in raster order of their first pixel. Gives
/// the edge-id map (0 none, else 1 + index) and the table. A stand-in for the superpixel
/// stage's own tracer, for tests and training before it exists.
pub fn simple_atomic_edges(
    labels: &[u16],
    edges: &[u16],
    width: usize,
) -> (Vec<u16>, Vec<AtomicEdge>) {
    let n = labels.len().min(edges.len());
    let height = n.checked_div(width).unwrap_or(0);
    let mut ids = vec![0u16; n];
    let mut table: Vec<AtomicEdge> = Vec::new();
    let mut index: HashMap<(u16, u16), usize> = HashMap::new();
    for y in 0..height {
        for x in 0..width {
            let p = y * width + x;
            for q in [
                (x + 1 < width).then_some(p + 1),
                (y + 1 < height).then_some(p + width),
            ]
            .into_iter()
            .flatten()
            {
                let (lp, lq) = (labels[p], labels[q]);
                if lp == lq {
                    continue;
                }
                let at = if edges[q] > edges[p] { q } else { p };
                if ids[at] != 0 {
                    continue;
                }
                let key = (lp.min(lq), lp.max(lq));
                let k = *index.entry(key).or_insert_with(|| {
                    table.push(AtomicEdge {
                        a: key.0,
                        b: key.1,
                        len: 0,
                    });
                    table.len() - 1
                });
                if k >= usize::from(u16::MAX) {
                    continue;
                }
                table[k].len += 1;
                ids[at] = (k + 1) as u16;
            }
        }
    }
    (ids, table)
}

/// A generated road scene with superpixels: everything the occlusion stage and its training
/// need, row-major `width · height`.
#[derive(Clone, Debug)]
pub struct ToyScene {
    /// Pixels per row.
    pub width: usize,
    /// Rows.
    pub height: usize,
    /// Camera image.
    pub rgb: Vec<[u8; 3]>,
    /// Edge map, u16 Q0.16: the Sobel magnitude of R + G + B, / 1200, saturating.
    pub edges: Vec<u16>,
    /// Superpixel labels `0..regions`: jittered-grid Voronoi cells, split along the ground
    /// truth's segments except with probability 0.15 per obstacle (an under-segmented
    /// obstacle, whose outline then lies partly inside regions).
    pub labels: Vec<u16>,
    /// Number of labels.
    pub regions: usize,
    /// Edge ids of [`simple_atomic_edges`].
    pub edge_id: Vec<u16>,
    /// Atomic-edge table.
    pub table: Vec<AtomicEdge>,
    /// Lost and Found label ids (0 ignore above the road, 1 road, 2 obstacle).
    pub label_ids: Vec<u8>,
    /// Instance ids (obstacles 1.., 0 elsewhere).
    pub instance_ids: Vec<u16>,
}

/// A scene of `width` x `height` from `seed`: a wall/sky band above a road with noise, lane
/// markings and shadows (strong trivial edges), and 1-4 obstacles of random colour and contrast
/// (some nearly the road's colour).
pub fn toy_scene(seed: u64, width: usize, height: usize) -> ToyScene {
    let mut rng = Rng::stream(seed, 0x0CC1);
    let (w, h) = (width, height);
    let horizon = (h as f64 * rng.uniform(0.25, 0.4)) as usize;
    let road = [rng.uniform(80.0, 140.0); 3];
    let tint = [
        rng.uniform(-10.0, 10.0),
        rng.uniform(-10.0, 10.0),
        rng.uniform(-10.0, 10.0),
    ];
    let wall = [
        rng.uniform(40.0, 220.0),
        rng.uniform(40.0, 220.0),
        rng.uniform(40.0, 220.0),
    ];
    let noise = rng.uniform(3.0, 12.0);
    let mut img = vec![[0.0f64; 3]; w * h];
    let mut label_ids = vec![0u8; w * h];
    let mut instance_ids = vec![0u16; w * h];
    // Segment key per pixel: 0 wall, 1 road, 2 marking, 3 shadow, 4.. obstacle.
    let mut seg = vec![0u16; w * h];
    let lane_x = rng.uniform(0.3, 0.7) * w as f64;
    let shadow = (
        rng.uniform(0.0, w as f64),
        rng.uniform(horizon as f64, h as f64),
        rng.uniform(6.0, 16.0),
    );
    for y in 0..h {
        for x in 0..w {
            let i = y * w + x;
            if y < horizon {
                img[i] = wall;
                continue;
            }
            label_ids[i] = 1;
            seg[i] = 1;
            let t = (y - horizon) as f64 / (h - horizon) as f64;
            let mut c = [
                road[0] + tint[0] + 20.0 * t,
                road[1] + tint[1] + 20.0 * t,
                road[2] + tint[2] + 20.0 * t,
            ];
            let lane_half = 0.5 + 2.5 * t;
            if (x as f64 - lane_x - (t - 0.5) * 10.0).abs() < lane_half && (y / 6) % 2 == 0 {
                c = [230.0, 230.0, 225.0];
                seg[i] = 2;
            } else if (x as f64 - shadow.0).powi(2) / 4.0 + (y as f64 - shadow.1).powi(2)
                < shadow.2 * shadow.2
            {
                c = [c[0] * 0.6, c[1] * 0.6, c[2] * 0.65];
                seg[i] = 3;
            }
            img[i] = c;
        }
    }
    let obstacles = 1 + rng.below(4) as usize;
    let mut merged = Vec::new();
    for k in 0..obstacles {
        let cy = rng.uniform(horizon as f64 + 4.0, h as f64 - 4.0);
        let t = (cy - horizon as f64) / (h - horizon) as f64;
        let r = rng.uniform(2.0, 6.0) * (0.5 + t);
        let (rx, ry) = (r * rng.uniform(0.8, 1.8), r);
        let cx = rng.uniform(rx, w as f64 - rx);
        let contrast = if rng.chance(0.3) {
            rng.uniform(10.0, 30.0)
        } else {
            rng.uniform(30.0, 120.0)
        };
        let sign = if rng.chance(0.5) { 1.0 } else { -1.0 };
        let hue = [
            rng.uniform(-1.0, 1.0),
            rng.uniform(-1.0, 1.0),
            rng.uniform(-1.0, 1.0),
        ];
        let base = [
            road[0] + sign * contrast + 20.0 * hue[0],
            road[1] + sign * contrast + 20.0 * hue[1],
            road[2] + sign * contrast + 20.0 * hue[2],
        ];
        merged.push(rng.chance(0.15));
        for y in 0..h {
            for x in 0..w {
                let (dx, dy) = ((x as f64 - cx) / rx, (y as f64 - cy) / ry);
                // Flat bottom: the lower half is a box, the upper half an ellipse.
                let inside = if dy > 0.0 {
                    dx.abs() <= 1.0 && dy <= 1.0
                } else {
                    dx * dx + dy * dy <= 1.0
                };
                if inside {
                    let i = y * w + x;
                    let shade = 1.0 - 0.25 * dy.max(-1.0);
                    img[i] = [base[0] * shade, base[1] * shade, base[2] * shade];
                    label_ids[i] = 2;
                    instance_ids[i] = k as u16 + 1;
                    seg[i] = 4 + k as u16;
                }
            }
        }
    }
    let rgb: Vec<[u8; 3]> = img
        .iter()
        .map(|c| {
            let mut p = [0u8; 3];
            for (o, v) in p.iter_mut().zip(c) {
                *o = (v + noise * rng.normal()).round().clamp(0.0, 255.0) as u8;
            }
            p
        })
        .collect();
    let edges = sobel_edges(&rgb, w, h);
    // Superpixels: jittered grid seeds, nearest seed, split by segment.
    let cell = 8usize;
    let (gx, gy) = (w.div_ceil(cell), h.div_ceil(cell));
    let seeds: Vec<(f64, f64)> = (0..gx * gy)
        .map(|s| {
            let (sx, sy) = (s % gx, s / gx);
            (
                (sx as f64 + rng.uniform(0.2, 0.8)) * cell as f64,
                (sy as f64 + rng.uniform(0.2, 0.8)) * cell as f64,
            )
        })
        .collect();
    let mut keys: HashMap<(usize, u16), u16> = HashMap::new();
    let mut labels = vec![0u16; w * h];
    for y in 0..h {
        for x in 0..w {
            let (cx, cy) = (x / cell, y / cell);
            let mut best = (f64::MAX, 0usize);
            for sy in cy.saturating_sub(1)..(cy + 2).min(gy) {
                for sx in cx.saturating_sub(1)..(cx + 2).min(gx) {
                    let s = sy * gx + sx;
                    let d = (seeds[s].0 - x as f64).powi(2) + (seeds[s].1 - y as f64).powi(2);
                    if d < best.0 {
                        best = (d, s);
                    }
                }
            }
            let i = y * w + x;
            let mut sg = seg[i];
            if sg >= 4 && merged[usize::from(sg - 4)] {
                sg = 1;
            }
            let next = keys.len() as u16;
            labels[i] = *keys.entry((best.1, sg)).or_insert(next);
        }
    }
    let regions = keys.len();
    let (edge_id, table) = simple_atomic_edges(&labels, &edges, w);
    ToyScene {
        width: w,
        height: h,
        rgb,
        edges,
        labels,
        regions,
        edge_id,
        table,
        label_ids,
        instance_ids,
    }
}

/// Sobel magnitude of R + G + B, / 1200, in Q0.16 (saturating).
fn sobel_edges(rgb: &[[u8; 3]], w: usize, h: usize) -> Vec<u16> {
    let i = |x: i64, y: i64| {
        let (x, y) = (
            x.clamp(0, w as i64 - 1) as usize,
            y.clamp(0, h as i64 - 1) as usize,
        );
        let p = rgb[y * w + x];
        f64::from(p[0]) + f64::from(p[1]) + f64::from(p[2])
    };
    let mut out = vec![0u16; w * h];
    for y in 0..h as i64 {
        for x in 0..w as i64 {
            let gx = i(x + 1, y - 1) + 2.0 * i(x + 1, y) + i(x + 1, y + 1)
                - i(x - 1, y - 1)
                - 2.0 * i(x - 1, y)
                - i(x - 1, y + 1);
            let gy = i(x - 1, y + 1) + 2.0 * i(x, y + 1) + i(x + 1, y + 1)
                - i(x - 1, y - 1)
                - 2.0 * i(x, y - 1)
                - i(x + 1, y - 1);
            let m = (gx * gx + gy * gy).sqrt() / 1200.0;
            out[(y * w as i64 + x) as usize] = (m * 65536.0).round().clamp(0.0, 65535.0) as u16;
        }
    }
    out
}

/// The core's fixed-point features of a toy scene, and the scene's edge labels.
pub fn scene_sample(s: &ToyScene) -> Result<OcclusionSample> {
    use tod_core::occlusion::{features, scratch_len};
    use tod_core::ImageView;
    let (w, h) = (s.width, s.height);
    let mut scratch = vec![0u8; scratch_len(w, h, s.regions, s.table.len())];
    let mut feats = vec![[0i32; FEATURES]; s.table.len()];
    let err = |e: tod_core::Error| anyhow::anyhow!("occlusion features: {e}");
    features(
        ImageView::new(&s.rgb, w, h).map_err(err)?,
        ImageView::new(&s.edges, w, h).map_err(err)?,
        ImageView::new(&s.labels, w, h).map_err(err)?,
        s.regions,
        ImageView::new(&s.edge_id, w, h).map_err(err)?,
        &s.table,
        &mut scratch,
        &mut feats,
    )
    .map_err(err)?;
    let gt = gt_boundaries(&s.instance_ids, &s.label_ids, w, h);
    Ok(OcclusionSample {
        features: feats,
        labels: edge_labels(&s.edge_id, w, &s.table, &gt),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid(rows: &[&str]) -> (Vec<u16>, usize) {
        let w = rows[0].len();
        (
            rows.iter()
                .flat_map(|r| r.bytes().map(|b| u16::from(b - b'0')))
                .collect(),
            w,
        )
    }

    #[test]
    fn gt_boundaries_mark_obstacles_and_instances() {
        // Label ids: road 1 with an obstacle 2 (instance 1); the top row is ignore (0) with the
        // same instance value 0 as the road, so the road edge is not an object boundary.
        let (lab, w) = grid(&["0000", "1111", "1221", "1111"]);
        let lab: Vec<u8> = lab.iter().map(|&v| v as u8).collect();
        let inst: Vec<u16> = lab.iter().map(|&l| u16::from(l == 2)).collect();
        let b = gt_boundaries(&inst, &lab, w, 4);
        let got: Vec<u8> = b.iter().map(|&v| u8::from(v)).collect();
        assert_eq!(got, [0, 0, 0, 0, 0, 1, 1, 0, 1, 1, 1, 1, 0, 1, 1, 0]);
        // Another object of the instance map (value 7 on ignore pixels).
        let mut inst2 = inst.clone();
        inst2[0] = 7;
        let b = gt_boundaries(&inst2, &lab, w, 4);
        assert!(b[0] && b[1] && b[4] && !b[2]);
    }

    #[test]
    fn atomic_edges_and_labels_by_hand() {
        let (labels, w) = grid(&["0011", "0011", "2222"]);
        let mut e = vec![0u16; 12];
        e[2] = 9; // the right pixel of the first 0|1 pair is the stronger one
        let (ids, table) = simple_atomic_edges(&labels, &e, w);
        assert_eq!(
            table,
            [
                AtomicEdge { a: 0, b: 1, len: 2 },
                AtomicEdge { a: 0, b: 2, len: 1 },
                AtomicEdge { a: 1, b: 2, len: 2 },
            ]
        );
        // (1,0) loses to (2,0); (1,1) is taken by the 0|1 pair before its down pair, so the
        // 0-2 edge keeps only (0,1).
        assert_eq!(ids, [0, 0, 1, 0, 2, 1, 3, 3, 0, 0, 0, 0]);
        // Ground truth along the bottom row only: the 0-2 and 1-2 edges (row 1) are within
        // 2 px; the 0-1 edge has one pixel at row 0 (distance 2) and one at row 1 (1).
        let mut gt = vec![false; 12];
        gt[8..12].fill(true);
        assert_eq!(edge_labels(&ids, w, &table, &gt), [1.0, 1.0, 1.0]);
        let mut gt = vec![false; 12];
        gt[8] = true; // (0,2): reaches (0,1), (1,1), (0,0) but not (2,0) or (2,1) or (3,1)
        assert_eq!(edge_labels(&ids, w, &table, &gt), [0.0, 1.0, 0.0]);
    }

    #[test]
    fn ridge_recovers_a_linear_rule_and_encodes_it() {
        let mut rng = Rng::new(5);
        let mut s = OcclusionSample::default();
        for _ in 0..500 {
            let mut x = [0i32; FEATURES];
            for v in x.iter_mut() {
                *v = rng.below(65536) as i32;
            }
            x[3] = 7; // a constant feature gets weight 0
            s.labels
                .push(0.2 + f64::from(x[0]) / 65536.0 * 0.5 - f64::from(x[5]) / 65536.0 * 0.1);
            s.features.push(x);
        }
        let m = train(&[s], 1e-6).unwrap();
        let lin = m.linear();
        assert!((lin.weights[0] * 65536.0 - 0.5).abs() < 1e-6);
        assert!((lin.weights[5] * 65536.0 + 0.1).abs() < 1e-6);
        assert_eq!(lin.weights[3], 0.0);
        assert!((lin.bias - 0.2).abs() < 1e-6);
        let bytes = encode(&m);
        assert_eq!(bytes.len(), SECTION_LEN);
        assert!(tod_core::occlusion::OcclusionModel::parse(&bytes).is_ok());
        let q = quantised(&m);
        for j in 0..FEATURES {
            assert!((q.weights[j] - lin.weights[j]).abs() <= lin.weights[j].abs() * 2f64.powi(-29));
        }
    }
}
