//! Float reference of the proposal features (spec §6) and of the regression forest (§7).
//!
//! Mirrors `tod_core::proposal_features` and `tod_core::regressor` in f64, in real units
//! (the core's Q16.16 value / 65536): the same 20 features in the same order, the same
//! sampling grid (the core's `sample_stride`, `central_rect` and `ring_rect`, so both read
//! the same pixels), HSV in f64 with histogram bins decided on the float values, exact f64 sums
//! for the sum features, and the forest walked with the float features against the trained
//! integer thresholds / 65536, averaging the float leaf means.

use crate::train::regressor::TrainedForest;
use tod_core::proposal_features::{
    central_rect, ring_rect, sample_stride, HSV_BINS, H_BIN_EDGES, PROPOSAL_FEATURES,
};
use tod_core::proposals::Proposal;
use tod_core::Rect;

/// HSV of one pixel in f64: H as a fraction of the circle in [0, 1), S and V in [0, 1], and
/// the three histogram bins of spec §6.
pub fn hsv(p: [u8; 3]) -> ([f64; 3], [usize; 3]) {
    // On the 0..255 channel values, each quantity is one correctly rounded quotient of exact
    // integers, so comparisons with the integer bin boundaries are decided exactly.
    let [r, g, b] = p.map(f64::from);
    let max = r.max(g).max(b);
    let min = r.min(g).min(b);
    let d = max - min;
    let deg = if d == 0.0 {
        0.0
    } else if max == r && g >= b {
        60.0 * (g - b) / d
    } else if max == r {
        (360.0 * d - 60.0 * (b - g)) / d
    } else if max == g {
        (120.0 * d + 60.0 * (b - r)) / d
    } else {
        (240.0 * d + 60.0 * (r - g)) / d
    };
    let s = if max == 0.0 { 0.0 } else { d / max };
    let mut h_bin = 0;
    for (i, w) in H_BIN_EDGES.windows(2).enumerate() {
        if deg >= f64::from(w[0]) && deg < f64::from(w[1]) {
            h_bin = i % HSV_BINS;
        }
    }
    let s_bin = if max == 0.0 {
        0
    } else {
        ((16.0 * d / max).floor() as usize).min(HSV_BINS - 1)
    };
    let v_bin = ((16.0 * max / 255.0).floor() as usize).min(HSV_BINS - 1);
    ([deg / 360.0, s, max / 255.0], [h_bin, s_bin, v_bin])
}

/// Samples and histograms of one pixel set.
#[derive(Default)]
struct Colour {
    vals: [Vec<f64>; 3],
    hist: [[f64; HSV_BINS]; 3],
}

impl Colour {
    fn add(&mut self, p: [u8; 3]) {
        let (v, b) = hsv(p);
        for c in 0..3 {
            self.vals[c].push(v[c]);
            self.hist[c][b[c]] += 1.0;
        }
    }

    fn std(&self, c: usize) -> f64 {
        let v = &self.vals[c];
        let n = v.len() as f64;
        if v.len() < 2 {
            return 0.0;
        }
        let mean = v.iter().sum::<f64>() / n;
        (v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt()
    }
}

fn cosine_distance(a: &[f64; HSV_BINS], b: &[f64; HSV_BINS]) -> f64 {
    let dot: f64 = a.iter().zip(b).map(|(x, y)| x * y).sum();
    let na: f64 = a.iter().map(|x| x * x).sum();
    let nb: f64 = b.iter().map(|x| x * x).sum();
    if na == 0.0 || nb == 0.0 {
        1.0
    } else {
        1.0 - dot / (na * nb).sqrt()
    }
}

/// Grid positions `start, start + s, ...` below `start + len`.
fn grid(start: u32, len: u32, s: usize) -> impl Iterator<Item = usize> {
    (start as usize..start as usize + len as usize).step_by(s)
}

/// The 20 features of every box, in real units. `rgb` and `edges` (in [0, 1)) are row-major
/// `width` x `height`; boxes must lie inside the frame.
pub fn features(
    rgb: &[[u8; 3]],
    edges: &[f64],
    width: usize,
    height: usize,
    boxes: &[Proposal],
) -> Vec<[f64; PROPOSAL_FEATURES]> {
    assert_eq!(rgb.len(), width * height);
    assert_eq!(edges.len(), width * height);
    let sums = |r: Rect| {
        let (mut s, mut n) = (0.0, 0.0);
        for y in grid(r.y, r.h, 1) {
            for x in grid(r.x, r.w, 1) {
                let e = edges[y * width + x];
                s += e;
                n += f64::from(u8::from(e > 0.0));
            }
        }
        (s / r.area() as f64, n / r.area() as f64)
    };
    let (fw, fh) = (width as f64, height as f64);
    boxes
        .iter()
        .map(|p| {
            let r = p.rect();
            let (w, h) = (f64::from(r.w), f64::from(r.h));
            let mut f = [0.0; PROPOSAL_FEATURES];
            let s = sample_stride(r.w as usize, r.h as usize);
            let mut levels = [0usize; 256];
            let (mut max_e, mut nonzero) = (0.0f64, 0usize);
            let mut inner = Colour::default();
            for y in grid(r.y, r.h, s) {
                for x in grid(r.x, r.w, s) {
                    let e = edges[y * width + x];
                    if e > 0.0 {
                        max_e = max_e.max(e);
                        nonzero += 1;
                        levels[((e * 256.0).floor() as usize).min(255)] += 1;
                    }
                    inner.add(rgb[y * width + x]);
                }
            }
            if nonzero > 0 {
                let mut mode = 0;
                for i in 0..256 {
                    if levels[i] > levels[mode] {
                        mode = i;
                    }
                }
                f[0] = max_e;
                f[1] = (mode as f64 + 0.5) / 256.0;
                f[2] = levels[mode] as f64 / nonzero as f64;
            }
            (f[3], f[4]) = sums(central_rect(r));
            (f[5], f[6]) = sums(r);
            f[7] = w * h / (fw * fh);
            f[8] = w / h;
            f[9] = f64::from(p.score) / 65536.0;
            f[10] = (f64::from(r.x) + w / 2.0) / fw;
            f[11] = (f64::from(r.y) + h / 2.0) / fh;
            f[12] = w / fw;
            f[13] = h / fh;
            for c in 0..3 {
                f[14 + c] = inner.std(c);
            }
            let g = ring_rect(r, width, height);
            let gs = sample_stride(g.w as usize, g.h as usize);
            let mut ring = Colour::default();
            for y in grid(g.y, g.h, gs) {
                for x in grid(g.x, g.w, gs) {
                    let inside = (r.x as usize..r.right() as usize).contains(&x)
                        && (r.y as usize..r.bottom() as usize).contains(&y);
                    if !inside {
                        ring.add(rgb[y * width + x]);
                    }
                }
            }
            for c in 0..3 {
                f[17 + c] = cosine_distance(&inner.hist[c], &ring.hist[c]);
            }
            f
        })
        .collect()
}

/// The forest's score of float features `f` (real units): each split compares
/// `f[feature] < threshold / 65536`; the result is the mean of the float leaf means.
pub fn predict(forest: &TrainedForest, f: &[f64; PROPOSAL_FEATURES]) -> f64 {
    let s: f64 = forest
        .trees
        .iter()
        .map(|t| TrainedForest::tree_value(t, |i, th| f[i] < f64::from(th) / 65536.0))
        .sum();
    s / forest.trees.len() as f64
}

#[cfg(test)]
pub(crate) mod tests;
