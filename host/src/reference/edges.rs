//! Float reference of structured edge detection (spec §2.4), stage for stage as
//! `tod_core::edge_forest::detect`: votes (with sharpening), normalisation and crop,
//! smoothing, orientation, non-maximum suppression and the multiscale average, in f64 from
//! the float channels of [`super::channels::channels`].
//!
//! Tree thresholds are integers in the core's channel formats; here they are compared in real
//! units: channels 0-2 (Q0.16) divided by 65536, channels 3-12 (Q5.11) by 2048.
//!
//! Also here: [`synthetic_forest`], a random forest of realistic shape (thresholds drawn from
//! real feature values, two-segment leaves with their bands), for tests and benchmarks before
//! a trained model exists.

use super::channels::{channels, triangle};
use crate::edges::model::{EdgeForest, ForestShape, Leaf, Node};
use crate::rng::Rng;
use std::f64::consts::PI;
use tod_core::edge_forest::features::{tap, Tap, FEATURES, PIXEL_FEATURES};
use tod_core::edge_forest::model::EdgeForestModel;
use tod_core::edge_forest::pad::{padded_size, symmetric, PAD};

/// Real-unit scale of channel `z` (LSB per unit).
pub fn channel_scale(z: usize) -> f64 {
    if z < 3 {
        65536.0
    } else {
        2048.0
    }
}

/// Channel of feature `f`.
pub fn feature_channel(f: usize) -> usize {
    match tap(f) {
        Some(Tap::Pixel { z, .. }) | Some(Tap::Pair { z, .. }) => z as usize,
        None => 0,
    }
}

/// A real-valued image of `w` x `h` pixels, row-major.
#[derive(Clone, Debug)]
pub struct Plane {
    /// Width.
    pub w: usize,
    /// Height.
    pub h: usize,
    /// Values.
    pub v: Vec<f64>,
}

/// The frame padded as the core pads it (symmetric, `PAD`, sizes to multiples of 4).
pub fn pad(rgb: &[[u8; 3]], w: usize, h: usize) -> (Vec<[u8; 3]>, usize, usize) {
    let (pw, ph) = padded_size(w, h);
    let mut out = Vec::with_capacity(pw * ph);
    for y in 0..ph {
        let sy = symmetric(y as isize - PAD as isize, h);
        for x in 0..pw {
            out.push(rgb[sy * w + symmetric(x as isize - PAD as isize, w)]);
        }
    }
    (out, pw, ph)
}

/// Feature `f` of the patch at channel (`r0`, `c0`) in real units.
fn feature(reg: &[Vec<f64>], sim: &[Vec<f64>], cw: usize, f: usize, r0: usize, c0: usize) -> f64 {
    let at = |p: &[f64], r: u8, c: u8| p[(r0 + r as usize) * cw + c0 + c as usize];
    match tap(f) {
        Some(Tap::Pixel { z, r, c }) => at(&reg[z as usize], r, c),
        Some(Tap::Pair { z, a, b }) => {
            at(&sim[z as usize], a.0, a.1) - at(&sim[z as usize], b.0, b.1)
        }
        None => 0.0,
    }
}

/// The leaf tree `t` reaches for the patch at (`r0`, `c0`).
fn walk(
    forest: &EdgeForest,
    t: usize,
    reg: &[Vec<f64>],
    sim: &[Vec<f64>],
    cw: usize,
    r0: usize,
    c0: usize,
) -> usize {
    let tree = &forest.trees[t];
    let mut k = 0;
    loop {
        match tree[k] {
            Node::Leaf(l) => return l as usize,
            Node::Split {
                feature: f,
                threshold,
                left,
            } => {
                let f = f as usize;
                let thr = f64::from(threshold) / channel_scale(feature_channel(f));
                let v = feature(reg, sim, cw, f, r0, c0);
                k = left as usize + usize::from(v >= thr);
            }
        }
    }
}

/// The leaves of every grid location of a `w` x `h` frame: `(gw, gh, leaves)` with
/// `leaves[(r · gw + c) · T + t]` the leaf index the location's t-th tree reaches (T trees
/// per location, chosen by the location's parity as in [`votes`]).
pub fn leaf_grid(
    forest: &EdgeForest,
    rgb: &[[u8; 3]],
    w: usize,
    h: usize,
) -> (usize, usize, Vec<usize>) {
    let (padded, pw, ph) = pad(rgb, w, h);
    let (reg, sim) = channels(&padded, pw, ph);
    let (gw, gh) = ((pw - 32).div_ceil(2), (ph - 32).div_ceil(2));
    let cw = pw / 2;
    let per = usize::from(forest.shape.trees_per_location);
    let trees = forest.trees.len();
    let mut leaves = Vec::with_capacity(gw * gh * per);
    for r in 0..gh {
        for c in 0..gw {
            for t in 0..per {
                let tree = (((r + c) % 2) * per + t) % trees;
                leaves.push(walk(forest, tree, &reg, &sim, cw, r, c));
            }
        }
    }
    (gw, gh, leaves)
}

/// Triangle-smoothed (r = 1) RGB of the padded frame, in [0, 1], for sharpening.
pub fn smooth_rgb(rgb: &[[u8; 3]], w: usize, h: usize) -> [Vec<f64>; 3] {
    std::array::from_fn(|k| {
        let p: Vec<f64> = rgb.iter().map(|c| f64::from(c[k]) / 255.0).collect();
        triangle(&p, w, h, 1)
    })
}

/// The vote counts of a padded `pw` x `ph` frame (width `pw − 32 + g`).
pub fn votes(forest: &EdgeForest, padded: &[[u8; 3]], pw: usize, ph: usize, sharpen: u8) -> Plane {
    let (reg, sim) = channels(padded, pw, ph);
    let g = usize::from(forest.shape.out);
    let (vw, vh) = (pw - 32 + g, ph - 32 + g);
    let (gw, gh) = ((pw - 32).div_ceil(2), (ph - 32).div_ceil(2));
    let cw = pw / 2;
    let colour = (sharpen > 0).then(|| smooth_rgb(padded, pw, ph));
    let per = usize::from(forest.shape.trees_per_location);
    let trees = forest.trees.len();
    let margin = (32 - g) / 2;
    let mut v = vec![0.0; vw * vh];
    for r in 0..gh {
        for c in 0..gw {
            for t in 0..per {
                let tree = (((r + c) % 2) * per + t) % trees;
                let leaf = &forest.leaves[walk(forest, tree, &reg, &sim, cw, r, c)];
                let e0 = 2 * r * vw + 2 * c;
                let Some(colour) = &colour else {
                    for &p in &leaf.bands[0] {
                        let p = usize::from(p);
                        v[e0 + (p / g) * vw + p % g] += 1.0;
                    }
                    continue;
                };
                if leaf.segments < 2 {
                    continue;
                }
                let mut seg = leaf.segmentation.clone();
                let at = |i: usize, j: usize, k: usize| {
                    colour[k][(2 * r + margin + i) * pw + 2 * c + margin + j]
                };
                let m = usize::from(leaf.segments);
                let mut mus = vec![[0.0f64; 3]; m];
                let mut ns = vec![0.0f64; m];
                for i in (0..g).step_by(2) {
                    for j in (0..g).step_by(2) {
                        let s = usize::from(seg[i * g + j]);
                        ns[s] += 1.0;
                        for (k, mu) in mus[s].iter_mut().enumerate() {
                            *mu += at(i, j, k);
                        }
                    }
                }
                for (mu, n) in mus.iter_mut().zip(&ns) {
                    mu.iter_mut().for_each(|v| *v /= n);
                }
                let relabel = leaf.bands[..usize::from(sharpen)].iter().flatten();
                for &p in relabel {
                    let p = usize::from(p);
                    let (i, j) = (p / g, p % g);
                    let mut best: Option<(f64, u8)> = None;
                    for q in neighbours(p, g).into_iter().flatten() {
                        let s = seg[q];
                        if best.is_some_and(|b| b.1 == s) || ns[usize::from(s)] == 0.0 {
                            continue;
                        }
                        let e: f64 = (0..3)
                            .map(|k| (mus[usize::from(s)][k] - at(i, j, k)).powi(2))
                            .sum();
                        if best.is_none_or(|b| e < b.0) {
                            best = Some((e, s));
                        }
                    }
                    if let Some((_, s)) = best {
                        seg[p] = s;
                    }
                }
                for &p in leaf.bands[..=usize::from(sharpen)].iter().flatten() {
                    let p = usize::from(p);
                    let l = seg[p];
                    if neighbours(p, g).into_iter().flatten().any(|q| seg[q] != l) {
                        v[e0 + (p / g) * vw + p % g] += 1.0;
                    }
                }
            }
        }
    }
    Plane { w: vw, h: vh, v }
}

/// The in-window 4-neighbours of pixel `p` of a g x g window.
fn neighbours(p: usize, g: usize) -> [Option<usize>; 4] {
    let (i, j) = (p / g, p % g);
    [
        (j > 0).then(|| p - 1),
        (j + 1 < g).then(|| p + 1),
        (i > 0).then(|| p - g),
        (i + 1 < g).then(|| p + g),
    ]
}

/// The reference's gain k per sharpening level.
pub const GAIN: [f64; 3] = [2.0, 1.8, 1.66];

/// Normalised, cropped edge strength (unbounded, real units).
pub fn normalise(forest: &EdgeForest, votes: &Plane, sharpen: u8, w: usize, h: usize) -> Plane {
    let g = usize::from(forest.shape.out);
    let off = PAD - (32 - g) / 2;
    let t = 4.0 / (g * g) as f64 / f64::from(forest.shape.trees_per_location)
        * GAIN[usize::from(sharpen)];
    let mut v = Vec::with_capacity(w * h);
    for y in 0..h {
        for x in 0..w {
            v.push(votes.v[(y + off) * votes.w + x + off] * t);
        }
    }
    Plane { w, h, v }
}

/// Edge map of one scale: votes, normalisation, triangle(·, 1).
pub fn detect_single(
    forest: &EdgeForest,
    rgb: &[[u8; 3]],
    w: usize,
    h: usize,
    sharpen: u8,
) -> Plane {
    let (padded, pw, ph) = pad(rgb, w, h);
    let vt = votes(forest, &padded, pw, ph, sharpen);
    let n = normalise(forest, &vt, sharpen, w, h);
    Plane {
        w,
        h,
        v: triangle(&n.v, w, h, 1),
    }
}

/// Bilinear resampling (pixel centres aligned, clamped) of `src` to `dw` x `dh`.
pub fn resize(src: &Plane, dw: usize, dh: usize) -> Plane {
    let pos = |x: usize, s: usize, d: usize| {
        let p = ((x as f64 + 0.5) * s as f64 / d as f64 - 0.5).clamp(0.0, (s - 1) as f64);
        let i0 = p.floor() as usize;
        (i0, (i0 + 1).min(s - 1), p - i0 as f64)
    };
    let mut v = Vec::with_capacity(dw * dh);
    for y in 0..dh {
        let (y0, y1, fy) = pos(y, src.h, dh);
        for x in 0..dw {
            let (x0, x1, fx) = pos(x, src.w, dw);
            let at = |x: usize, y: usize| src.v[y * src.w + x];
            v.push(
                at(x0, y0) * (1.0 - fx) * (1.0 - fy)
                    + at(x1, y0) * fx * (1.0 - fy)
                    + at(x0, y1) * (1.0 - fx) * fy
                    + at(x1, y1) * fx * fy,
            );
        }
    }
    Plane { w: dw, h: dh, v }
}

/// The unthinned edge map: one scale, or the average over scales 1/2, 1 and 2 (the RGB frame
/// resampled bilinearly in real values, then rounded to 8 bits as the core does).
pub fn edge_map(
    forest: &EdgeForest,
    rgb: &[[u8; 3]],
    w: usize,
    h: usize,
    sharpen: u8,
    multiscale: bool,
) -> Plane {
    if !multiscale {
        return detect_single(forest, rgb, w, h, sharpen);
    }
    let mut acc = vec![0.0; w * h];
    for s in [0.5, 1.0, 2.0] {
        let (sw, sh) = (
            ((w as f64 * s).round() as usize).max(1),
            ((h as f64 * s).round() as usize).max(1),
        );
        let planes: Vec<Plane> = (0..3)
            .map(|k| {
                let p = Plane {
                    w,
                    h,
                    v: rgb.iter().map(|c| f64::from(c[k])).collect(),
                };
                resize(&p, sw, sh)
            })
            .collect();
        let img: Vec<[u8; 3]> = (0..sw * sh)
            .map(|i| std::array::from_fn(|k| planes[k].v[i].round().clamp(0.0, 255.0) as u8))
            .collect();
        let e = detect_single(forest, &img, sw, sh, sharpen);
        for (a, v) in acc.iter_mut().zip(resize(&e, w, h).v) {
            *a += v;
        }
    }
    Plane {
        w,
        h,
        v: acc.into_iter().map(|a| a / 3.0).collect(),
    }
}

/// MATLAB's `gradient` along x and y: central differences inside, one-sided at the ends.
fn gradient2(p: &Plane) -> (Plane, Plane) {
    let (w, h) = (p.w, p.h);
    let d = |at: &dyn Fn(usize) -> f64, i: usize, n: usize| {
        if n < 2 {
            0.0
        } else if i == 0 {
            at(1) - at(0)
        } else if i == n - 1 {
            at(n - 1) - at(n - 2)
        } else {
            (at(i + 1) - at(i - 1)) / 2.0
        }
    };
    let mut gx = vec![0.0; w * h];
    let mut gy = vec![0.0; w * h];
    for y in 0..h {
        for x in 0..w {
            gx[y * w + x] = d(&|i| p.v[y * w + i], x, w);
            gy[y * w + x] = d(&|i| p.v[i * w + x], y, h);
        }
    }
    (Plane { w, h, v: gx }, Plane { w, h, v: gy })
}

/// Orientation of the edge normals, radians in [0, π): `atan(Oyy · sign(−Oxy) / (Oxx +
/// 1e-5)) mod π` on the second derivatives of triangle(E, 4).
pub fn orientation(e: &Plane) -> Plane {
    let s = Plane {
        w: e.w,
        h: e.h,
        v: triangle(&e.v, e.w, e.h, 4),
    };
    let (ox, oy) = gradient2(&s);
    let (oxx, _) = gradient2(&ox);
    let (oxy, oyy) = gradient2(&oy);
    let sign = |v: f64| {
        if v > 0.0 {
            1.0
        } else if v < 0.0 {
            -1.0
        } else {
            0.0
        }
    };
    let v = (0..e.w * e.h)
        .map(|i| {
            (oyy.v[i] * sign(-oxy.v[i]) / (oxx.v[i] + 1e-5))
                .atan()
                .rem_euclid(PI)
        })
        .collect();
    Plane { w: e.w, h: e.h, v }
}

/// Non-maximum suppression (r, s, m) as the reference's `edgesNmsMex`.
pub fn nms(e: &Plane, o: &Plane, r: i32, s: usize, m: f64) -> Plane {
    let (w, h) = (e.w, e.h);
    let interp = |x: f64, y: f64| {
        let x = x.max(0.0).min(w as f64 - 1.001);
        let y = y.max(0.0).min(h as f64 - 1.001);
        let (x0, y0) = (x.max(0.0) as usize, y.max(0.0) as usize);
        let (x1, y1) = ((x0 + 1).min(w - 1), (y0 + 1).min(h - 1));
        let (dx, dy) = (x - x0 as f64, y - y0 as f64);
        e.v[y0 * w + x0] * (1.0 - dx) * (1.0 - dy)
            + e.v[y0 * w + x1] * dx * (1.0 - dy)
            + e.v[y1 * w + x0] * (1.0 - dx) * dy
            + e.v[y1 * w + x1] * dx * dy
    };
    let mut out = e.v.clone();
    for y in 0..h {
        for x in 0..w {
            let v = e.v[y * w + x];
            if v == 0.0 {
                continue;
            }
            let (c, sn) = (o.v[y * w + x].cos(), o.v[y * w + x].sin());
            for d in (-r..=r).filter(|&d| d != 0) {
                let d = f64::from(d);
                if v * m < interp(x as f64 + d * c, y as f64 + d * sn) {
                    out[y * w + x] = 0.0;
                    break;
                }
            }
        }
    }
    let s = s.min(w / 2).min(h / 2);
    for k in 0..s {
        let f = k as f64 / s as f64;
        for y in 0..h {
            out[y * w + k] *= f;
            out[y * w + w - 1 - k] *= f;
        }
    }
    for k in 0..s {
        let f = k as f64 / s as f64;
        for x in 0..w {
            out[k * w + x] *= f;
            out[(h - 1 - k) * w + x] *= f;
        }
    }
    Plane { w, h, v: out }
}

/// The forest of a parsed `EDGF` section as plain data, for the float reference to run: node
/// children become indices inside their tree, leaves keep their global indices, bands are
/// copied from the edge-pixel pool.
pub fn forest_of_model(model: &EdgeForestModel<'_>) -> EdgeForest {
    let trees = (0..model.trees())
        .map(|t| {
            let (a, b) = (model.tree_start(t), model.tree_start(t + 1));
            (a..b)
                .map(|i| {
                    let n = model.node(i);
                    if n.child == 0 {
                        Node::Leaf(n.a)
                    } else {
                        Node::Split {
                            feature: n.a,
                            threshold: n.threshold,
                            left: n.child - a as u32,
                        }
                    }
                })
                .collect()
        })
        .collect();
    let leaves = (0..model.leaves())
        .map(|l| Leaf {
            segments: model.segments(l),
            segmentation: model.segmentation(l).to_vec(),
            bands: std::array::from_fn(|b| model.bands(l, b, b + 1).to_vec()),
        })
        .collect();
    EdgeForest {
        shape: ForestShape {
            out: model.out() as u16,
            trees_per_location: model.trees_per_location() as u16,
            ..ForestShape::default()
        },
        trees,
        leaves,
    }
}

/// The full float pipeline of `tod_core::edge_forest::detect`: the edge map of one scale or
/// the multiscale average, then, with `thin`, orientation and non-maximum suppression (r = 1,
/// s = 5, m = 1.01). Values are unbounded (they can exceed 1 where almost every tree votes).
pub fn detect_float(
    forest: &EdgeForest,
    rgb: &[[u8; 3]],
    w: usize,
    h: usize,
    sharpen: u8,
    multiscale: bool,
    thin: bool,
) -> Plane {
    let e = edge_map(forest, rgb, w, h, sharpen, multiscale);
    if !thin {
        return e;
    }
    let o = orientation(&e);
    nms(&e, &o, 1, 5, 1.01)
}

/// Bands of a g x g segmentation: band 0 the pixels with a 4-neighbour of another label (the
/// 2-px-wide boundary), bands 1 and 2 the next 1-px rings around it.
pub fn bands_of(seg: &[u8], g: usize) -> [Vec<u8>; 3] {
    let mut band = vec![u8::MAX; g * g];
    for p in 0..g * g {
        if neighbours(p, g)
            .into_iter()
            .flatten()
            .any(|q| seg[q] != seg[p])
        {
            band[p] = 0;
        }
    }
    for b in 1..3u8 {
        for p in 0..g * g {
            if band[p] == u8::MAX
                && neighbours(p, g)
                    .into_iter()
                    .flatten()
                    .any(|q| band[q] == b - 1)
            {
                band[p] = b;
            }
        }
    }
    std::array::from_fn(|b| {
        (0..g * g)
            .filter(|&p| band[p] == b as u8)
            .map(|p| p as u8)
            .collect()
    })
}

/// A random forest of `trees` full trees of depth `depth` (`2^depth` leaves each), 4 evaluated
/// per location, thresholds drawn from the features of `sample` (a frame of `w` x `h`, at
/// least 32x32) at random patches so that splits are realistic; leaves are one or two segments
/// split by a random straight line, with their bands.
pub fn synthetic_forest(
    seed: u64,
    trees: usize,
    depth: u32,
    sample: &[[u8; 3]],
    w: usize,
    h: usize,
) -> EdgeForest {
    let mut rng = Rng::new(seed);
    let mut scratch = vec![0u8; tod_core::channels::scratch_len(w, h)];
    let view = tod_core::ImageView::new(sample, w, h).expect("sample frame");
    let ch = tod_core::channels::compute(view, &mut scratch).expect("channels of the sample");
    let g = 16usize;
    let mut forest = EdgeForest {
        shape: ForestShape {
            trees_per_location: trees.min(4) as u16,
            ..ForestShape::default()
        },
        trees: Vec::new(),
        leaves: Vec::new(),
    };
    for _ in 0..trees {
        let mut nodes = Vec::new();
        let internal = (1usize << depth) - 1;
        // Breadth-first full tree: node i's children are 2i + 1, 2i + 2.
        for i in 0..internal + (1 << depth) {
            if i < internal {
                let f = rng.below(FEATURES as u64) as u32;
                let r0 = rng.below((ch.height - 15) as u64) as usize;
                let c0 = rng.below((ch.width - 15) as u64) as usize;
                let v = tod_core::edge_forest::features::value(&ch, f as usize, r0, c0);
                let jitter = if (f as usize) < PIXEL_FEATURES { 1 } else { 0 };
                nodes.push(Node::Split {
                    feature: f,
                    threshold: v + jitter,
                    left: (2 * i + 1) as u32,
                });
            } else {
                let l = forest.leaves.len() as u32;
                nodes.push(Node::Leaf(l));
                let segmentation: Vec<u8> = if rng.chance(0.2) {
                    vec![0; g * g]
                } else {
                    let a = rng.uniform(0.0, 2.0 * PI);
                    let (cx, cy) = (rng.uniform(3.0, 13.0), rng.uniform(3.0, 13.0));
                    (0..g * g)
                        .map(|p| {
                            let (x, y) = ((p % g) as f64 - cx, (p / g) as f64 - cy);
                            u8::from(x * a.cos() + y * a.sin() > 0.0)
                        })
                        .collect()
                };
                let segments = 1 + segmentation.iter().copied().max().unwrap_or(0);
                // Relabel so that labels are 0..segments even if one side is empty.
                let segmentation = if segmentation.iter().all(|&s| s == 1) {
                    vec![0; g * g]
                } else {
                    segmentation
                };
                let segments = if segmentation.iter().all(|&s| s == 0) {
                    1
                } else {
                    segments
                };
                forest.leaves.push(Leaf {
                    segments,
                    bands: bands_of(&segmentation, g),
                    segmentation,
                });
            }
        }
        forest.trees.push(nodes);
    }
    forest
}

/// The core's vote stage on the core's padded frame, in host memory: the fixed-point side of
/// the vote comparisons (`votes` above is the float side). Returns the votes and their size.
pub fn core_votes(
    model: &EdgeForestModel<'_>,
    rgb: &[[u8; 3]],
    w: usize,
    h: usize,
    sharpen: u8,
) -> (Vec<u16>, usize, usize) {
    use tod_core::edge_forest::detect as core_detect;
    let (padded, pw, ph) = pad(rgb, w, h);
    let pv = tod_core::ImageView::new(&padded, pw, ph).expect("padded frame");
    let mut colour = vec![0u16; 3 * pw * ph];
    if sharpen > 0 {
        let mut tmp = vec![0u32; tod_core::triangle::scratch_len(pw, 1)];
        let mut plane = vec![0u16; pw * ph];
        core_detect::smooth_rgb(pv, &mut tmp, &mut plane, &mut colour).expect("colour");
    }
    let mut scratch = vec![0u8; tod_core::channels::scratch_len(pw, ph)];
    let ch = tod_core::channels::compute(pv, &mut scratch).expect("channels");
    let (vw, vh) = core_detect::vote_size(pw, ph, model.out());
    let mut v = vec![0u16; vw * vh];
    core_detect::votes(model, &ch, &colour, sharpen, &mut v).expect("votes");
    (v, vw, vh)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::edges::encode;
    use proptest::prelude::{any, prop_assert, prop_assert_eq, proptest};
    use tod_core::bundle::Bundle;
    use tod_core::edge_forest::detect as core_detect;
    use tod_core::edge_forest::model::EdgeForestModel;
    use tod_core::edge_forest::{nms as core_nms, orient as core_orient, pad as core_pad};
    use tod_core::ImageView;

    /// A road-like test frame: ramps, a bright box, a dark disc and noise.
    pub(super) fn test_frame(w: usize, h: usize, seed: u64) -> Vec<[u8; 3]> {
        let mut rng = Rng::new(seed);
        (0..w * h)
            .map(|i| {
                let (x, y) = (i % w, i / w);
                let base = 60.0 + 80.0 * y as f64 / h as f64;
                let in_box = (w / 3..w / 2).contains(&x) && (h / 2..3 * h / 4).contains(&y);
                let (dx, dy) = (x as f64 - 0.75 * w as f64, y as f64 - 0.4 * h as f64);
                let disc = dx * dx + dy * dy < (0.12 * h as f64).powi(2);
                let v = base + if in_box { 70.0 } else { 0.0 } - if disc { 50.0 } else { 0.0 }
                    + 5.0 * rng.normal();
                let c = |k: f64| (v * k).clamp(0.0, 255.0) as u8;
                [c(1.0), c(0.95), c(0.9 + 0.1 * (x as f64 / w as f64))]
            })
            .collect()
    }

    /// One tree that is a single leaf.
    fn one_leaf(segmentation: Vec<u8>, band0: Vec<u8>) -> EdgeForest {
        let segments = 1 + segmentation.iter().copied().max().unwrap_or(0);
        let mut bands = bands_of(&segmentation, 16);
        if !band0.is_empty() {
            bands = [band0, vec![], vec![]];
        }
        EdgeForest {
            shape: ForestShape {
                trees_per_location: 1,
                ..ForestShape::default()
            },
            trees: vec![vec![Node::Leaf(0)]],
            leaves: vec![Leaf {
                segments,
                segmentation,
                bands,
            }],
        }
    }

    fn parse(bytes: &[u8]) -> EdgeForestModel<'_> {
        EdgeForestModel::parse(bytes).expect("encoded forest parses")
    }

    /// The core's vote map of `rgb` under `forest`.
    fn core_votes(
        forest: &EdgeForest,
        rgb: &[[u8; 3]],
        w: usize,
        h: usize,
        sharpen: u8,
    ) -> (Vec<u16>, usize, usize) {
        let bytes = encode::encode(forest).unwrap();
        super::core_votes(&parse(&bytes), rgb, w, h, sharpen)
    }

    fn ascii(v: &[u16], w: usize, rows: usize, cols: usize) -> Vec<String> {
        (0..rows)
            .map(|y| {
                (0..cols)
                    .map(|x| match v[y * w + x] {
                        0 => '.',
                        1 => '#',
                        _ => '@',
                    })
                    .collect()
            })
            .collect()
    }

    /// One leaf voting at its window's top-left pixel: a vote at every even position of the
    /// 2x2 grid of a 4x4 frame (padded to 36x36), nothing else.
    #[test]
    fn single_leaf_votes_on_the_grid() {
        let f = one_leaf(vec![0; 256], vec![0]);
        let rgb = vec![[90u8, 20, 200]; 16];
        let (v, vw, vh) = core_votes(&f, &rgb, 4, 4, 0);
        assert_eq!((vw, vh), (20, 20));
        assert_eq!(ascii(&v, vw, 4, 5), ["#.#..", ".....", "#.#..", "....."]);
        assert_eq!(v.iter().map(|&x| u32::from(x)).sum::<u32>(), 4);
        // Normalised: 1 vote · 4 / 256 / 1 tree · 2 = 1/32 = 1024 in Q1.15 at the vote
        // positions (output pixel (y, x) is vote (y + 8, x + 8)): none fall inside the frame.
        let bytes = encode::encode(&f).unwrap();
        let model = parse(&bytes);
        let mut n = vec![0u16; 16];
        core_detect::normalise(&model, ImageView::new(&v, vw, vh).unwrap(), 0, 4, 4, &mut n)
            .unwrap();
        assert!(n.iter().all(|&x| x == 0));
    }

    /// A split on the lightness at patch pixel (8, 8): locations over the dark left half of
    /// the frame reach the leaf voting at window pixel 0, those over the bright right half
    /// the leaf voting at pixel 1 (one to the right).
    #[test]
    fn a_split_on_lightness_routes_locations() {
        let leaf = |p: u8| Leaf {
            segments: 1,
            segmentation: vec![0; 256],
            bands: [vec![p], vec![], vec![]],
        };
        let f = EdgeForest {
            shape: ForestShape {
                trees_per_location: 1,
                ..ForestShape::default()
            },
            trees: vec![vec![
                Node::Split {
                    feature: 8 * 16 + 8,
                    threshold: 12136,
                    left: 1,
                },
                Node::Leaf(0),
                Node::Leaf(1),
            ]],
            leaves: vec![leaf(0), leaf(1)],
        };
        let (w, h) = (8, 4);
        let rgb: Vec<[u8; 3]> = (0..w * h)
            .map(|i| if i % w < 4 { [0; 3] } else { [255; 3] })
            .collect();
        let (v, vw, _) = core_votes(&f, &rgb, w, h, 0);
        assert_eq!(vw, 24);
        assert_eq!(
            ascii(&v, vw, 3, 10),
            ["#.#..#.#..", "..........", "#.#..#.#.."]
        );
        // The float reference routes the same way.
        let (padded, pw, ph) = pad(&rgb, w, h);
        let rv = votes(&f, &padded, pw, ph, 0);
        assert!(rv.v.iter().zip(&v).all(|(&a, &b)| a == f64::from(b)));
    }

    /// Sharpening moves a leaf's straight boundary onto the colour step under the window: with
    /// a single two-segment leaf (vertical split between window columns 7 and 8) there are no
    /// thresholds, so core and float votes must agree exactly, and every vote lies on the two
    /// columns either side of the image's step (or on the leaf's own boundary where the step
    /// is outside the reach of bands 0-1).
    #[test]
    fn sharpening_matches_float_exactly_and_follows_the_step() {
        let seg: Vec<u8> = (0..256).map(|p| u8::from(p % 16 >= 8)).collect();
        let f = one_leaf(seg, vec![]);
        let (w, h) = (24, 6);
        let rgb: Vec<[u8; 3]> = (0..w * h)
            .map(|i| {
                if i % w < 11 {
                    [30, 40, 50]
                } else {
                    [220, 200, 180]
                }
            })
            .collect();
        for sharpen in [0u8, 1, 2] {
            let (v, vw, vh) = core_votes(&f, &rgb, w, h, sharpen);
            let (padded, pw, ph) = pad(&rgb, w, h);
            let rv = votes(&f, &padded, pw, ph, sharpen);
            assert_eq!((rv.w, rv.h), (vw, vh));
            let diff =
                rv.v.iter()
                    .zip(&v)
                    .filter(|(&a, &b)| a != f64::from(b))
                    .count();
            assert_eq!(diff, 0, "sharpen {sharpen}: {diff} vote counts differ");
        }
        // With sharpening 2 the column sums peak at the step: padded column 16 + 11 = 27 is
        // vote column 27 − 8 = 19; its neighbours 18 and 19 carry the most votes.
        let (v, vw, vh) = core_votes(&f, &rgb, w, h, 2);
        let col: Vec<u32> = (0..vw)
            .map(|x| (0..vh).map(|y| u32::from(v[y * vw + x])).sum())
            .collect();
        let best = (0..vw).max_by_key(|&x| col[x]).unwrap();
        assert!((18..=19).contains(&best), "column sums {col:?}");
    }

    fn fnv(h: u64, bytes: impl IntoIterator<Item = u8>) -> u64 {
        bytes.into_iter().fold(h, |h, b| {
            (h ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01b3)
        })
    }

    fn fnv16(data: &[u16]) -> u64 {
        fnv(
            0xcbf2_9ce4_8422_2325,
            data.iter().flat_map(|v| v.to_le_bytes()),
        )
    }

    /// A small fixed forest and frame for the golden vectors and the float comparison.
    fn fixture(w: usize, h: usize) -> (EdgeForest, Vec<[u8; 3]>) {
        let rgb = test_frame(w, h, 7);
        (synthetic_forest(11, 8, 6, &rgb, w, h), rgb)
    }

    /// Golden vectors: the FNV-1a hash of every core stage's output on a fixed frame and
    /// forest, pinned bit for bit (the same in debug and release builds).
    #[test]
    fn golden_hashes_of_every_stage() {
        let (w, h) = (64usize, 48usize);
        let (forest, rgb) = fixture(w, h);
        let bytes = encode::bundle(&forest).unwrap();
        let bundle = Bundle::parse(&bytes).unwrap();
        let model = EdgeForestModel::from_bundle(&bundle).unwrap();
        let view = ImageView::new(&rgb, w, h).unwrap();
        let (pw, ph) = core_pad::padded_size(w, h);
        let mut padded = vec![[0u8; 3]; pw * ph];
        core_pad::pad(view, &mut padded).unwrap();
        let pv = ImageView::new(&padded, pw, ph).unwrap();
        let mut tmp = vec![0u32; tod_core::triangle::scratch_len(pw, 1)];
        let mut plane = vec![0u16; pw * ph];
        let mut colour = vec![0u16; 3 * pw * ph];
        core_detect::smooth_rgb(pv, &mut tmp, &mut plane, &mut colour).unwrap();
        let mut scratch = vec![0u8; tod_core::channels::scratch_len(pw, ph)];
        let ch = tod_core::channels::compute(pv, &mut scratch).unwrap();
        let (vw, vh) = core_detect::vote_size(pw, ph, 16);
        let mut hashes = Vec::new();
        hashes.push(fnv(0xcbf2_9ce4_8422_2325, padded.iter().flatten().copied()));
        hashes.push(fnv16(&colour));
        for sharpen in [0u8, 2] {
            let mut v = vec![0u16; vw * vh];
            core_detect::votes(&model, &ch, &colour, sharpen, &mut v).unwrap();
            hashes.push(fnv16(&v));
            let mut n = vec![0u16; w * h];
            let vv = ImageView::new(&v, vw, vh).unwrap();
            core_detect::normalise(&model, vv, sharpen, w, h, &mut n).unwrap();
            hashes.push(fnv16(&n));
            let mut e = vec![0u16; w * h];
            core_detect::finish(ImageView::new(&n, w, h).unwrap(), &mut tmp, &mut e).unwrap();
            hashes.push(fnv16(&e));
        }
        let cfg = core_detect::EdgeConfig {
            thin: false,
            ..Default::default()
        };
        let mut e = vec![0u16; w * h];
        let mut big = vec![0u8; core_detect::detect_scratch_len(&cfg, w, h)];
        core_detect::detect(&model, &cfg, view, &mut big, &mut e).unwrap();
        hashes.push(fnv16(&e));
        let mut o = vec![0u16; w * h];
        let mut os = vec![0u8; core_orient::scratch_len(w, h)];
        let ev = ImageView::new(&e, w, h).unwrap();
        core_orient::orientation(ev, &mut os, &mut o).unwrap();
        hashes.push(fnv16(&o));
        let mut t = vec![0u16; w * h];
        let ov = ImageView::new(&o, w, h).unwrap();
        core_nms::suppress(ev, ov, &core_nms::NmsConfig::default(), &mut t).unwrap();
        hashes.push(fnv16(&t));
        let cfg = core_detect::EdgeConfig::default();
        let mut big = vec![0u8; core_detect::detect_scratch_len(&cfg, w, h)];
        let mut t2 = vec![0u16; w * h];
        core_detect::detect(&model, &cfg, view, &mut big, &mut t2).unwrap();
        assert_eq!(t, t2, "detect chains the stages");
        let cfg = core_detect::EdgeConfig {
            multiscale: true,
            ..Default::default()
        };
        let mut big = vec![0u8; core_detect::detect_scratch_len(&cfg, w, h)];
        core_detect::detect(&model, &cfg, view, &mut big, &mut t2).unwrap();
        hashes.push(fnv16(&t2));
        eprintln!("golden hashes: {hashes:?}");
        assert_eq!(hashes, GOLDEN);
    }

    const GOLDEN: [u64; 12] = [
        14689923336735260554,
        6453582693402233753,
        11596523948545239508,
        1464053815511373848,
        16025560768447180482,
        4401585657055156826,
        6487981970855654326,
        11596511510830064951,
        11596511510830064951,
        368913926237818237,
        13480681862789763021,
        13424390987040603386,
    ];

    /// Per-stage error of the core against this reference, as (mean, max) absolute error in
    /// real units, and the fraction of pixels that differ.
    fn errors(fixed: &[u16], scale: f64, float: &[f64]) -> (f64, f64) {
        let e: Vec<f64> = fixed
            .iter()
            .zip(float)
            .map(|(&q, &f)| (f64::from(q) / scale - f).abs())
            .collect();
        (
            e.iter().sum::<f64>() / e.len() as f64,
            e.iter().copied().fold(0.0, f64::max),
        )
    }

    /// Fixed point against f64, stage by stage, on a 96x64 frame with an 8-tree synthetic
    /// forest of depth 6. Bounds are the measured values rounded up (docs/fixed-point.md).
    #[test]
    fn stages_match_float() {
        let (w, h) = (96usize, 64usize);
        let (forest, rgb) = fixture(w, h);
        let bytes = encode::encode(&forest).unwrap();
        let model = parse(&bytes);
        let view = ImageView::new(&rgb, w, h).unwrap();
        let (padded, pw, ph) = pad(&rgb, w, h);
        let mut report = Vec::new();
        for sharpen in [0u8, 2] {
            let (v, _, _) = core_votes(&forest, &rgb, w, h, sharpen);
            let rv = votes(&forest, &padded, pw, ph, sharpen);
            let differ =
                rv.v.iter()
                    .zip(&v)
                    .filter(|(&a, &b)| a != f64::from(b))
                    .count();
            let frac_votes = differ as f64 / v.len() as f64;
            // Edge map (unthinned) and its orientation.
            let cfg = core_detect::EdgeConfig {
                sharpen,
                thin: false,
                ..Default::default()
            };
            let mut e = vec![0u16; w * h];
            let mut scratch = vec![0u8; core_detect::detect_scratch_len(&cfg, w, h)];
            core_detect::detect(&model, &cfg, view, &mut scratch, &mut e).unwrap();
            let re = detect_single(&forest, &rgb, w, h, sharpen);
            let rv_clamped: Vec<f64> = re.v.iter().map(|&x| x.min(65535.0 / 65536.0)).collect();
            let (mean_e, max_e) = errors(&e, 65536.0, &rv_clamped);
            // Thinned maps: the fraction of pixels that are an edge (> 0) in one and not in
            // the other.
            let cfg = core_detect::EdgeConfig {
                sharpen,
                ..Default::default()
            };
            let mut t = vec![0u16; w * h];
            let mut scratch = vec![0u8; core_detect::detect_scratch_len(&cfg, w, h)];
            core_detect::detect(&model, &cfg, view, &mut scratch, &mut t).unwrap();
            let ro = orientation(&re);
            let rt = nms(&re, &ro, 1, 5, 1.01);
            let flips = t
                .iter()
                .zip(&rt.v)
                .filter(|(&q, &f)| (q > 0) != (f > 0.5 / 65536.0))
                .count();
            let frac_nms = flips as f64 / t.len() as f64;
            let edges = rt.v.iter().filter(|&&f| f > 0.5 / 65536.0).count();
            report.push(format!(
                "sharpen {sharpen}: votes differ at {:.2} %, edge map mean {mean_e:.2e} max {max_e:.2e}, thinned edge pixels differ at {:.2} % ({flips} of {edges} edges)",
                100.0 * frac_votes,
                100.0 * frac_nms
            ));
            assert!(frac_votes <= 0.35, "{}", report.join("\n"));
            assert!(mean_e <= 3.5e-3 && max_e <= 0.025, "{}", report.join("\n"));
            assert!(frac_nms <= 0.09, "{}", report.join("\n"));
        }
        // The same chain with the channels computed in fixed point only differs through the
        // channels: with the orientation and NMS alone fed the same (fixed) edge map, the
        // stages' own errors are small.
        let cfg = core_detect::EdgeConfig {
            thin: false,
            ..Default::default()
        };
        let mut e = vec![0u16; w * h];
        let mut scratch = vec![0u8; core_detect::detect_scratch_len(&cfg, w, h)];
        core_detect::detect(&model, &cfg, view, &mut scratch, &mut e).unwrap();
        let ef = Plane {
            w,
            h,
            v: e.iter().map(|&q| f64::from(q) / 65536.0).collect(),
        };
        let ev = ImageView::new(&e, w, h).unwrap();
        let mut o = vec![0u16; w * h];
        let mut os = vec![0u8; core_orient::scratch_len(w, h)];
        core_orient::orientation(ev, &mut os, &mut o).unwrap();
        let of = orientation(&ef);
        let mut max_o = 0f64;
        let mut sum_o = 0f64;
        let mut n_o = 0usize;
        let mut over_o = 0usize;
        for (i, &q) in o.iter().enumerate() {
            if ef.v[i] > 0.05 {
                let d = (f64::from(q) / 65536.0 * PI - of.v[i]).abs();
                let d = d.min(PI - d);
                max_o = max_o.max(d);
                over_o += usize::from(d > 0.05);
                sum_o += d;
                n_o += 1;
            }
        }
        let mut t = vec![0u16; w * h];
        core_nms::suppress(
            ev,
            ImageView::new(&o, w, h).unwrap(),
            &core_nms::NmsConfig::default(),
            &mut t,
        )
        .unwrap();
        let tf = nms(&ef, &of, 1, 5, 1.01);
        let flips = t
            .iter()
            .zip(&tf.v)
            .filter(|(&q, &f)| (q > 0) != (f > 0.5 / 65536.0))
            .count();
        let (mean_t, max_t) = errors(&t, 65536.0, &tf.v);
        report.push(format!(
            "same edge map in: orientation mean {:.2e} max {max_o:.2e} rad (where E > 0.05), {over_o} over 0.05 rad, NMS flips {flips} of {} pixels, value mean {mean_t:.2e} max {max_t:.2e}",
            sum_o / n_o.max(1) as f64,
            w * h
        ));
        eprintln!("{}", report.join("\n"));
        let mean_o = sum_o / n_o.max(1) as f64;
        assert!(
            mean_o <= 5e-3 && over_o * 100 <= n_o,
            "{}",
            report.join("\n")
        );
        assert!(flips * 500 <= w * h, "{}", report.join("\n"));
    }

    /// Multiscale: the average over three scales, fixed against float (resampling included).
    #[test]
    fn multiscale_matches_float() {
        let (w, h) = (64usize, 48usize);
        let (forest, rgb) = fixture(w, h);
        let bytes = encode::encode(&forest).unwrap();
        let model = parse(&bytes);
        let cfg = core_detect::EdgeConfig {
            thin: false,
            multiscale: true,
            ..Default::default()
        };
        let mut e = vec![0u16; w * h];
        let mut scratch = vec![0u8; core_detect::detect_scratch_len(&cfg, w, h)];
        core_detect::detect(
            &model,
            &cfg,
            ImageView::new(&rgb, w, h).unwrap(),
            &mut scratch,
            &mut e,
        )
        .unwrap();
        let re = edge_map(&forest, &rgb, w, h, 2, true);
        let (mean_e, max_e) = errors(&e, 65536.0, &re.v);
        eprintln!("multiscale edge map: mean {mean_e:.2e}, max {max_e:.2e}");
        assert!(
            mean_e <= 1.5e-3 && max_e <= 0.012,
            "mean {mean_e}, max {max_e}"
        );
    }

    /// A forest of output side `g`: one split on a random feature into two leaves with random
    /// two-label segmentations, `per` trees per location out of 3.
    fn small_forest(g: usize, per: u16, rng: &mut Rng) -> EdgeForest {
        let leaf = |rng: &mut Rng| {
            let segmentation: Vec<u8> = (0..g * g).map(|_| rng.below(2) as u8).collect();
            Leaf {
                segments: 2,
                bands: bands_of(&segmentation, g),
                segmentation,
            }
        };
        let tree = |rng: &mut Rng, t: u32| {
            vec![
                Node::Split {
                    feature: rng.below(FEATURES as u64) as u32,
                    threshold: rng.below(2000) as i32 - 1000,
                    left: 1,
                },
                Node::Leaf(2 * t),
                Node::Leaf(2 * t + 1),
            ]
        };
        EdgeForest {
            shape: ForestShape {
                out: g as u16,
                trees_per_location: per,
                ..ForestShape::default()
            },
            trees: (0..3).map(|t| tree(rng, t)).collect(),
            leaves: (0..6).map(|_| leaf(rng)).collect(),
        }
    }

    /// A tiny valid forest for the robustness properties.
    fn tiny_forest() -> EdgeForest {
        let rgb = test_frame(40, 36, 1);
        synthetic_forest(3, 2, 3, &rgb, 40, 36)
    }

    proptest! {
        /// Random bytes, truncations and single bit flips of a valid section never panic the
        /// parser; truncations are always rejected; a bit flip inside a bundle always is.
        #[test]
        fn parser_rejects_damage_without_panicking(
            data in proptest::collection::vec(any::<u8>(), 0..600),
            cut in 0usize..100_000,
            flip in 0usize..1_000_000,
        ) {
            let _ = EdgeForestModel::parse(&data);
            let good = encode::encode(&tiny_forest()).unwrap();
            prop_assert!(EdgeForestModel::parse(&good).is_ok());
            let cut = cut % good.len();
            prop_assert!(EdgeForestModel::parse(&good[..cut]).is_err());
            let mut bad = good.clone();
            let bit = flip % (bad.len() * 8);
            bad[bit / 8] ^= 1 << (bit % 8);
            // A flipped threshold is still a valid forest; anything else parses or not, but
            // never panics, and a parsed model's walks stay inside it.
            if let Ok(m) = EdgeForestModel::parse(&bad) {
                for t in 0..m.trees() {
                    prop_assert!(m.walk(t, |f| f as i32 - 3000) < m.leaves());
                }
            }
            let b = encode::bundle(&tiny_forest()).unwrap();
            let mut bb = b.clone();
            let bit = flip % (bb.len() * 8);
            bb[bit / 8] ^= 1 << (bit % 8);
            prop_assert!(Bundle::parse(&bb).is_err());
            prop_assert!(Bundle::parse(&b[..cut % b.len()]).is_err());
        }

        /// Detection never panics on random small frames, with any configuration, and every
        /// scratch or output shortage is a typed error.
        #[test]
        fn detect_never_panics(
            w in 1usize..40, h in 1usize..40, seed in any::<u64>(),
            sharpen in 0u8..4, multiscale in any::<bool>(), thin in any::<bool>(),
            short in any::<bool>(),
        ) {
            let mut rng = Rng::new(seed);
            let forest = match seed % 3 {
                0 => tiny_forest(),
                1 => small_forest(8, 2, &mut rng),
                _ => small_forest(2 * (1 + rng.below(8) as usize), 3, &mut rng),
            };
            let bytes = encode::encode(&forest).unwrap();
            let model = parse(&bytes);
            let rgb: Vec<[u8; 3]> = (0..w * h)
                .map(|_| std::array::from_fn(|_| rng.below(256) as u8))
                .collect();
            let cfg = core_detect::EdgeConfig { sharpen, multiscale, thin, ..Default::default() };
            let len = core_detect::detect_scratch_len(&cfg, w, h);
            let mut scratch = vec![0u8; if short { len / 2 } else { len }];
            let mut out = vec![0u16; w * h];
            let r = core_detect::detect(
                &model, &cfg, ImageView::new(&rgb, w, h).unwrap(), &mut scratch, &mut out);
            prop_assert_eq!(r.is_ok(), sharpen <= 2 && !short, "{:?}", r);
            let r = core_detect::detect(
                &model, &cfg, ImageView::new(&rgb, w, h).unwrap(), &mut scratch, &mut out[1..]);
            prop_assert!(r.is_err());
        }
    }
}
