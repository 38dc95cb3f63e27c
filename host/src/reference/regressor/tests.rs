use super::*;
use crate::rng::Rng;
use crate::train::regressor::{train, ForestParams};
use tod_core::proposal_features as pf;
use tod_core::regressor::RegressionForest;
use tod_core::ImageView;

/// A synthetic frame: colour ramps with noise and flat rectangles, and an edge map (Q0.16) of
/// random segments of random strength plus a sprinkle of weak isolated responses.
pub(crate) fn frame(w: usize, h: usize, seed: u64) -> (Vec<[u8; 3]>, Vec<u16>) {
    let mut rng = Rng::new(seed);
    let mut rgb: Vec<[u8; 3]> = (0..w * h)
        .map(|i| {
            let (x, y) = (i % w, i / w);
            let n = rng.below(40) as usize;
            [
                (x * 255 / w) as u8,
                (y * 200 / h + n) as u8,
                (128 + n) as u8,
            ]
        })
        .collect();
    for _ in 0..12 {
        let (x0, y0) = (rng.below(w as u64) as usize, rng.below(h as u64) as usize);
        let (rw, rh) = (1 + rng.below(40) as usize, 1 + rng.below(30) as usize);
        let c = [
            rng.below(256) as u8,
            rng.below(256) as u8,
            rng.below(256) as u8,
        ];
        for y in y0..(y0 + rh).min(h) {
            for x in x0..(x0 + rw).min(w) {
                rgb[y * w + x] = c;
            }
        }
    }
    let mut edges = vec![0u16; w * h];
    for _ in 0..40 {
        let (mut x, mut y) = (rng.uniform(0.0, w as f64), rng.uniform(0.0, h as f64));
        let a = rng.uniform(0.0, std::f64::consts::TAU);
        let v = rng.below(65536) as u16;
        for _ in 0..rng.below(60) {
            if (0.0..w as f64).contains(&x) && (0.0..h as f64).contains(&y) {
                edges[y as usize * w + x as usize] = v.max(1);
            }
            x += a.cos();
            y += a.sin();
        }
    }
    for e in edges.iter_mut() {
        if rng.chance(0.02) {
            *e = rng.below(2000) as u16;
        }
    }
    (rgb, edges)
}

pub(crate) fn boxes(w: usize, h: usize, n: usize, seed: u64) -> Vec<Proposal> {
    let mut rng = Rng::new(seed);
    (0..n)
        .map(|_| {
            let bw = 1 + rng.below(w as u64 / 2) as u32;
            let bh = 1 + rng.below(h as u64 / 2) as u32;
            Proposal {
                x: rng.below(w as u64 - u64::from(bw) + 1) as u32,
                y: rng.below(h as u64 - u64::from(bh) + 1) as u32,
                w: bw,
                h: bh,
                score: rng.below(3 << 16) as u32,
            }
        })
        .collect()
}

fn fixed(rgb: &[[u8; 3]], edges: &[u16], w: usize, h: usize, b: &[Proposal]) -> Vec<[i32; 20]> {
    let mut scratch = vec![0u8; pf::scratch_len(w, h)];
    let maps = pf::prepare(
        ImageView::new(rgb, w, h).unwrap(),
        ImageView::new(edges, w, h).unwrap(),
        &mut scratch,
    )
    .unwrap();
    let mut out = vec![[0; 20]; b.len()];
    pf::features(&maps, b, &mut out).unwrap();
    out
}

/// Per-feature bounds (max, mean absolute error, real units), set from the measured values on a
/// 192x128 synthetic frame with 600 boxes: exact for max, mode, objectness; ≤ 0.5 LSB
/// (7.63e-6) for the ratios; std and contrast max 1.75e-5 / 1.53e-5, mean ≤ 8.8e-6.
const BOUNDS: [(f64, f64); PROPOSAL_FEATURES] = [
    (1e-9, 1e-9),   // max edge: exact
    (1e-9, 1e-9),   // mode: exact
    (7.7e-6, 4e-6), // fraction: rounding (≤ 0.5 LSB)
    (7.7e-6, 4e-6), // central mean
    (7.7e-6, 4e-6), // central count
    (7.7e-6, 4e-6), // mean
    (7.7e-6, 4e-6), // count
    (7.7e-6, 4e-6), // area
    (7.7e-6, 4e-6), // aspect
    (1e-9, 1e-9),   // objectness: copied
    (7.7e-6, 4e-6), // centre x
    (7.7e-6, 4e-6), // centre y
    (7.7e-6, 4e-6), // w / W
    (7.7e-6, 4e-6), // h / H
    (2e-5, 1e-5),   // std H
    (2e-5, 1e-5),   // std S
    (2e-5, 1e-5),   // std V
    (2e-5, 1e-5),   // contrast H
    (2e-5, 1e-5),   // contrast S
    (2e-5, 1e-5),   // contrast V
];

#[test]
fn features_match_float() {
    let (w, h) = (192, 128);
    let (rgb, edges) = frame(w, h, 11);
    let b = boxes(w, h, 600, 12);
    let fx = fixed(&rgb, &edges, w, h, &b);
    let ef: Vec<f64> = edges.iter().map(|&e| f64::from(e) / 65536.0).collect();
    let fl = features(&rgb, &ef, w, h, &b);
    let mut fails = Vec::new();
    for k in 0..PROPOSAL_FEATURES {
        let errs: Vec<f64> = fx
            .iter()
            .zip(&fl)
            .map(|(a, f)| (f64::from(a[k]) / 65536.0 - f[k]).abs())
            .collect();
        let max = errs.iter().copied().fold(0.0, f64::max);
        let mean = errs.iter().sum::<f64>() / errs.len() as f64;
        eprintln!("feature {k:2}: max {max:.3e}  mean {mean:.3e}");
        if max > BOUNDS[k].0 || mean > BOUNDS[k].1 {
            fails.push((k, max, mean));
        }
    }
    assert!(fails.is_empty(), "over the bounds: {fails:?}");
}

#[test]
fn hsv_matches_float_on_all_hues() {
    // Every colour on a coarse cube: fixed H, S, V within 0.5 LSB + rounding, bins equal except
    // where the float lands on a boundary.
    let mut worst = [0.0f64; 3];
    let mut bin_diffs = 0;
    for r in (0..256).step_by(5) {
        for g in (0..256).step_by(5) {
            for b in (0..256).step_by(5) {
                let p = [r as u8, g as u8, b as u8];
                let q = pf::hsv(p);
                let (v, bins) = hsv(p);
                for (c, x) in [q.h, q.s, q.v].into_iter().enumerate() {
                    worst[c] = worst[c].max((f64::from(x) / 65536.0 - v[c]).abs());
                }
                if [q.h_bin as usize, q.s_bin as usize, q.v_bin as usize] != bins {
                    bin_diffs += 1;
                }
            }
        }
    }
    eprintln!(
        "HSV max error {worst:?}, bin differences {bin_diffs} of {}",
        52 * 52 * 52
    );
    assert!(worst.iter().all(|&e| e <= 1.6e-5), "{worst:?}");
    assert_eq!(bin_diffs, 0);
}

#[test]
fn scores_match_float() {
    let (w, h) = (192, 128);
    let (rgb, edges) = frame(w, h, 21);
    let b = boxes(w, h, 1500, 22);
    let fx = fixed(&rgb, &edges, w, h, &b);
    // A learnable target: IoU with a fixed "obstacle" rectangle.
    let obstacle = Rect::new(60, 50, 30, 25);
    let y: Vec<f64> = b
        .iter()
        .map(|p| {
            let (i, u) = p.rect().iou_ratio(&obstacle);
            i as f64 / u as f64
        })
        .collect();
    let forest = train(
        &fx,
        &y,
        &ForestParams {
            trees: 20,
            ..ForestParams::default()
        },
    );
    let bytes = crate::train::regressor::encode(&forest);
    let core = RegressionForest::parse(&bytes).unwrap();
    let ef: Vec<f64> = edges.iter().map(|&e| f64::from(e) / 65536.0).collect();
    let test = boxes(w, h, 800, 23);
    let tx = fixed(&rgb, &edges, w, h, &test);
    let tf = features(&rgb, &ef, w, h, &test);
    let errs: Vec<f64> = tx
        .iter()
        .zip(&tf)
        .map(|(a, f)| (f64::from(core.predict(a)) / 65536.0 - predict(&forest, f)).abs())
        .collect();
    let max = errs.iter().copied().fold(0.0, f64::max);
    let mean = errs.iter().sum::<f64>() / errs.len() as f64;
    let over = errs.iter().filter(|&&e| e > 1e-4).count();
    eprintln!(
        "score error: max {max:.3e} mean {mean:.3e}, {over} of {} over 1e-4",
        errs.len()
    );
    // Measured: max 1.40e-2, mean 9.8e-5, 20 of 800 boxes over 1e-4 (a feature within an LSB of
    // a threshold takes the other branch in one tree).
    assert!(max <= 0.02 && mean <= 2e-4, "max {max}, mean {mean}");
}

/// Time and scratch of the fixed-point stages on a 2048x1024 frame with 5000 boxes (ignored:
/// prints figures, asserts nothing about time). `cargo test --release -p tod-host --lib --
/// full_frame_cost --ignored --nocapture`.
#[test]
#[ignore]
fn full_frame_cost() {
    use std::time::Instant;
    use tod_core::prob_map as pm;
    let (w, h) = (2048, 1024);
    let (rgb, edges) = frame(w, h, 41);
    let b = boxes(w, h, 5000, 42);
    let t = Instant::now();
    let fx = fixed(&rgb, &edges, w, h, &b);
    let t_feat = t.elapsed();
    let mut rng = Rng::new(43);
    let scores: Vec<u16> = (0..b.len()).map(|_| rng.below(65536) as u16).collect();
    let c = pm::ProbConfig::default();
    let t = Instant::now();
    let mut scratch = vec![0u8; pm::rank_scratch_len(b.len())];
    let mut out = vec![pm::ScoredBox::default(); 1000];
    let n = pm::rank(&c, &b, &scores, &mut scratch, &mut out).unwrap();
    let t_rank = t.elapsed();
    let t = Instant::now();
    let mut ms = vec![0u8; pm::map_scratch_len(w, h)];
    let mut map = vec![0u16; w * h];
    pm::probability_map(&c, &out[..n], None, None, w, h, &mut ms, &mut map).unwrap();
    let t_map = t.elapsed();
    eprintln!(
        "features: {} boxes in {t_feat:?} (scratch {} bytes); rank: {n} kept in {t_rank:?} \
         (scratch {} bytes); map in {t_map:?} (scratch {} bytes)",
        fx.len(),
        pf::scratch_len(w, h),
        pm::rank_scratch_len(b.len()),
        pm::map_scratch_len(w, h)
    );
}
