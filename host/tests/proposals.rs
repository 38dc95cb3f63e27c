//! The edge-box stage: fixed point (`tod_core::proposals::propose`) against the float
//! reference, recall on generated boxes, and random maps that must never panic.

use proptest::prelude::*;
use tod_core::edge_forest::orient;
use tod_core::layers::LayerFrame;
use tod_core::proposals::{propose, scratch_len, EdgeBoxConfig, Proposal};
use tod_core::{ImageView, Rect};
use tod_host::reference::proposals::{propose_float, FloatConfig};
use tod_host::rng::Rng;

/// A `w` x `h` map of box outlines (strength 0.3..1) plus short random strokes; returns the
/// map (Q0.16) and the boxes.
fn scene(seed: u64, w: usize, h: usize, nboxes: usize) -> (Vec<u16>, Vec<Rect>) {
    let mut rng = Rng::stream(seed, 0);
    let mut e = vec![0u16; w * h];
    let mut boxes = Vec::new();
    for _ in 0..nboxes {
        let bw = 8 + (rng.next_u64() % (w as u64 / 3)) as u32;
        let bh = 8 + (rng.next_u64() % (h as u64 / 3)) as u32;
        let x = (rng.next_u64() % (w as u64 - bw as u64)) as u32;
        let y = (rng.next_u64() % (h as u64 - bh as u64)) as u32;
        let v = 20000 + (rng.next_u64() % 45000) as u16;
        let r = Rect::new(x, y, bw, bh);
        for yy in y..y + bh {
            for xx in x..x + bw {
                if xx == x || yy == y || xx == x + bw - 1 || yy == y + bh - 1 {
                    let p = &mut e[yy as usize * w + xx as usize];
                    *p = (*p).max(v);
                }
            }
        }
        boxes.push(r);
    }
    for _ in 0..nboxes * 2 {
        let (mut x, mut y) = (
            (rng.next_u64() % w as u64) as i64,
            (rng.next_u64() % h as u64) as i64,
        );
        let (dx, dy) = (
            (rng.next_u64() % 3) as i64 - 1,
            (rng.next_u64() % 3) as i64 - 1,
        );
        for _ in 0..(5 + rng.next_u64() % 15) {
            if x < 0 || y < 0 || x >= w as i64 || y >= h as i64 {
                break;
            }
            e[y as usize * w + x as usize] = 30000;
            x += dx;
            y += dy;
        }
    }
    (e, boxes)
}

fn orientation(e: &[u16], w: usize, h: usize) -> Vec<u16> {
    let mut s = vec![0u8; orient::scratch_len(w, h)];
    let mut o = vec![0u16; w * h];
    orient::orientation(ImageView::new(e, w, h).unwrap(), &mut s, &mut o).unwrap();
    o
}

fn frame(w: usize, h: usize) -> LayerFrame {
    LayerFrame {
        rect: Rect::new(0, 0, w as u32, h as u32),
        shift: 0,
    }
}

fn fixed(
    cfg: &EdgeBoxConfig,
    e: &[u16],
    o: &[u16],
    w: usize,
    h: usize,
    cap: usize,
) -> Vec<Proposal> {
    let mut scratch = vec![0u8; scratch_len(cfg, w, h, cap)];
    let mut out = vec![Proposal::default(); cap];
    let c = propose(
        cfg,
        ImageView::new(e, w, h).unwrap(),
        ImageView::new(o, w, h).unwrap(),
        &frame(w, h),
        None,
        &mut scratch,
        &mut out,
    )
    .unwrap();
    out.truncate(c.count);
    out
}

fn iou(a: &Rect, b: &Rect) -> f64 {
    let (i, u) = a.iou_ratio(b);
    i as f64 / u.max(1) as f64
}

fn pearson(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len() as f64;
    let (ma, mb) = (a.iter().sum::<f64>() / n, b.iter().sum::<f64>() / n);
    let cov: f64 = a.iter().zip(b).map(|(x, y)| (x - ma) * (y - mb)).sum();
    let va: f64 = a.iter().map(|x| (x - ma).powi(2)).sum();
    let vb: f64 = b.iter().map(|y| (y - mb).powi(2)).sum();
    cov / (va * vb).sqrt()
}

#[test]
fn fixed_point_matches_the_float_reference() {
    let cfg = EdgeBoxConfig::default();
    let fc = FloatConfig::from(&cfg);
    let (w, h) = (160, 120);
    let (mut matched, mut total) = (0usize, 0usize);
    let (mut sf, mut sx) = (Vec::new(), Vec::new());
    for seed in 0..4 {
        let (e, _) = scene(seed, w, h, 6);
        let o = orientation(&e, w, h);
        let fx = fixed(&cfg, &e, &o, w, h, 1000);
        let ef: Vec<f64> = e.iter().map(|&v| f64::from(v) / 65536.0).collect();
        let of: Vec<f64> = o
            .iter()
            .map(|&v| f64::from(v) * std::f64::consts::PI / 65536.0)
            .collect();
        let fl = propose_float(&fc, &ef, &of, (w, h), &frame(w, h), None, 1000);
        for b in fl.iter().take(100) {
            total += 1;
            if let Some(m) = fx.iter().find(|p| iou(&p.rect(), &b.rect) >= 0.9) {
                matched += 1;
                sf.push(b.score);
                sx.push(f64::from(m.score) / 65536.0);
            }
        }
        let exact = fx
            .iter()
            .zip(&fl)
            .take(10)
            .filter(|(a, b)| a.rect() == b.rect)
            .count();
        eprintln!(
            "seed {seed}: fixed {} float {} boxes, top-10 identical {exact}",
            fx.len(),
            fl.len()
        );
    }
    let frac = matched as f64 / total as f64;
    let r = pearson(&sf, &sx);
    eprintln!("float top-100 matched at IoU>=0.9: {matched}/{total} = {frac:.3}; score correlation {r:.4}");
    // Measured 0.993 (397/400) and 1.0000 on these four scenes.
    assert!(frac >= 0.95, "{frac}");
    assert!(r >= 0.999, "{r}");
}

#[test]
fn recall_on_generated_boxes() {
    let cfg = EdgeBoxConfig::default();
    let (w, h) = (200, 150);
    let (mut hit5, mut hit7, mut n) = (0, 0, 0);
    for seed in 10..20 {
        let (e, boxes) = scene(seed, w, h, 5);
        let o = orientation(&e, w, h);
        let fx = fixed(&cfg, &e, &o, w, h, 1000);
        for b in &boxes {
            n += 1;
            let best = fx.iter().map(|p| iou(&p.rect(), b)).fold(0.0, f64::max);
            hit5 += usize::from(best >= 0.5);
            hit7 += usize::from(best >= 0.7);
        }
    }
    let (r5, r7) = (hit5 as f64 / n as f64, hit7 as f64 / n as f64);
    eprintln!("recall of {n} generated boxes with 1000 proposals: IoU .5 {r5:.3}, IoU .7 {r7:.3}");
    // Measured 1.000 and 0.960 (50 boxes; 0.980 and 0.920 with the paper's one-pixel margin).
    assert!(r5 >= 0.95 && r7 >= 0.85, "{r5} {r7}");
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]
    #[test]
    fn random_maps_never_panic(w in 1usize..40, h in 1usize..30, seed in any::<u64>(), cap in 0usize..20, groups in 1u32..200) {
        let mut rng = Rng::stream(seed, 1);
        let e: Vec<u16> = (0..w * h).map(|_| if rng.next_u64() % 3 == 0 { rng.next_u64() as u16 } else { 0 }).collect();
        let o: Vec<u16> = (0..w * h).map(|_| rng.next_u64() as u16).collect();
        let cfg = EdgeBoxConfig { max_groups: groups, max_affinities: groups * 4, ..EdgeBoxConfig::default() };
        let mut scratch = vec![0u8; scratch_len(&cfg, w, h, cap)];
        let mut out = vec![Proposal::default(); cap];
        let r = propose(&cfg, ImageView::new(&e, w, h).unwrap(), ImageView::new(&o, w, h).unwrap(), &frame(w, h), None, &mut scratch, &mut out);
        if let Ok(c) = r {
            prop_assert!(c.count <= cap);
            for p in &out[..c.count] {
                prop_assert!(p.rect().fits_in(w, h) && !p.rect().is_empty());
            }
        }
        // A short scratch is an error, not a panic.
        let mut short = vec![0u8; scratch.len() / 2];
        let r = propose(&cfg, ImageView::new(&e, w, h).unwrap(), ImageView::new(&o, w, h).unwrap(), &frame(w, h), None, &mut short, &mut out);
        prop_assert!(r.is_err() || scratch.len() < 2);
    }
}

/// Ground-truth obstacle boxes of a synthetic frame (instance bounding boxes, frame pixels).
fn instance_boxes(f: &tod_host::synth::Frame) -> Vec<Rect> {
    let (w, h) = (f.width as usize, f.height as usize);
    let mut bb: std::collections::BTreeMap<u16, (usize, usize, usize, usize)> = Default::default();
    for y in 0..h {
        for x in 0..w {
            let id = f.instances[y * w + x];
            if id != 0 {
                let b = bb.entry(id).or_insert((x, y, x, y));
                *b = (b.0.min(x), b.1.min(y), b.2.max(x), b.3.max(y));
            }
        }
    }
    bb.values()
        .map(|&(x0, y0, x1, y1)| {
            Rect::new(
                x0 as u32,
                y0 as u32,
                (x1 - x0 + 1) as u32,
                (y1 - y0 + 1) as u32,
            )
        })
        .collect()
}

/// Recall of the instance boxes of `frames` synthetic 2048x1024 frames at IoU 0.5 and 0.7 with
/// 1000 proposals on the road crop (rows 380..900), from the shipped forest's thinned edges and
/// from a perfect map (the obstacles' inner boundaries at full strength). Returns per-source
/// (hits .5, hits .7, boxes) and prints per-size detail.
fn synth_recall(frames: u64, prior: bool) -> [(usize, usize, usize); 2] {
    use tod_core::bundle::Bundle;
    use tod_core::edge_forest::{detect, detect_scratch_len, EdgeConfig, EdgeForestModel};
    use tod_core::proposals::{prior::encode_into, SizeBand, SizePrior};
    use tod_host::synth::config::SynthConfig;
    use tod_host::synth::{render_frame, FrameId, Split};
    let bytes = std::fs::read(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../models/edges-bsds-small.todm"
    ))
    .unwrap();
    let bundle = Bundle::parse(&bytes).unwrap();
    let model = EdgeForestModel::from_bundle(&bundle).unwrap();
    let band = SizeBand {
        row_lo: 360,
        row_hi: 950,
        h_lo: 6,
        h_hi: 250,
        w_lo: 6,
        w_hi: 500,
        area_lo: 36,
        area_hi: 125_000,
    };
    let mut pb = vec![0u8; 28];
    encode_into(&[band], &mut pb).unwrap();
    let sp = SizePrior::parse(&pb).unwrap();
    let cfg = SynthConfig::default();
    let ecfg = EdgeConfig {
        thin: true,
        ..EdgeConfig::default()
    };
    let pcfg = EdgeBoxConfig::default();
    let crop = Rect::new(0, 380, 2048, 520);
    let (cw, ch) = (crop.w as usize, crop.h as usize);
    let lf = LayerFrame {
        rect: crop,
        shift: 0,
    };
    let mut res = [(0usize, 0usize, 0usize); 2];
    for i in 0..frames {
        let f = render_frame(
            &cfg,
            2048,
            1024,
            3,
            FrameId {
                split: Split::Test,
                index: i,
            },
        );
        let (w, h) = (f.width as usize, f.height as usize);
        let gt: Vec<Rect> = instance_boxes(&f)
            .into_iter()
            .filter(|r| r.y >= crop.y && r.bottom() <= crop.bottom())
            .collect();
        if gt.is_empty() {
            continue;
        }
        let rgb: Vec<[u8; 3]> = (0..ch)
            .flat_map(|y| (0..cw).map(move |x| (x, y)))
            .map(|(x, y)| {
                let p = ((y + crop.y as usize) * w + x) * 3;
                [f.rgb[p], f.rgb[p + 1], f.rgb[p + 2]]
            })
            .collect();
        let mut s = vec![0u8; detect_scratch_len(&ecfg, cw, ch)];
        let mut forest = vec![0u16; cw * ch];
        detect(
            &model,
            &ecfg,
            ImageView::new(&rgb, cw, ch).unwrap(),
            &mut s,
            &mut forest,
        )
        .unwrap();
        // Normalised like the occlusion map the pipeline feeds in (max = 65535).
        let mx = u32::from(forest.iter().copied().max().unwrap_or(0).max(1));
        for v in forest.iter_mut() {
            *v = (u32::from(*v) * 65535 / mx) as u16;
        }
        let inst = |x: usize, y: usize| f.instances[(y + crop.y as usize) * w + x];
        let mut perfect = vec![0u16; cw * ch];
        for y in 0..ch {
            for x in 0..cw {
                let id = inst(x, y);
                let edge = id != 0
                    && (x == 0
                        || y == 0
                        || x + 1 == cw
                        || y + 1 == ch
                        || inst(x - 1, y) != id
                        || inst(x + 1, y) != id
                        || inst(x, y - 1) != id
                        || inst(x, y + 1) != id);
                if edge {
                    perfect[y * cw + x] = 65535;
                }
            }
        }
        let _ = h;
        for (k, e) in [&forest, &perfect].into_iter().enumerate() {
            let o = orientation(e, cw, ch);
            let mut scratch = vec![0u8; scratch_len(&pcfg, cw, ch, 1000)];
            let mut out = vec![Proposal::default(); 1000];
            let c = propose(
                &pcfg,
                ImageView::new(e, cw, ch).unwrap(),
                ImageView::new(&o, cw, ch).unwrap(),
                &lf,
                prior.then_some(&sp),
                &mut scratch,
                &mut out,
            )
            .unwrap();
            let out = &out[..c.count];
            for g in &gt {
                let best =
                    out.iter()
                        .map(|p| (iou(&p.rect(), g), p))
                        .fold(
                            (0.0, None),
                            |a, (v, p)| if v > a.0 { (v, Some(p)) } else { a },
                        );
                res[k].0 += usize::from(best.0 >= 0.5);
                res[k].1 += usize::from(best.0 >= 0.7);
                res[k].2 += 1;
                eprintln!(
                    "frame {i} {} gt {:?}: best IoU {:.2} {:?}",
                    ["forest", "perfect"][k],
                    (g.x, g.y, g.w, g.h),
                    best.0,
                    best.1.map(|p| (p.x, p.y, p.w, p.h, p.score))
                );
            }
        }
    }
    res
}

/// Recall on synthetic road frames (slow: renders and runs the forest at 2048x1024);
/// `cargo test --release -p tod-host --test proposals synth_frame_recall -- --ignored --nocapture`.
#[test]
#[ignore]
fn synth_frame_recall() {
    for prior in [false, true] {
        let r = synth_recall(8, prior);
        for (k, name) in ["forest edges", "perfect edges"].iter().enumerate() {
            let (a, b, n) = r[k];
            eprintln!(
                "prior {prior}: {name}: recall of {n} obstacle boxes with 1000 proposals: IoU .5 {:.3}, IoU .7 {:.3}",
                a as f64 / n.max(1) as f64,
                b as f64 / n.max(1) as f64
            );
        }
    }
}
