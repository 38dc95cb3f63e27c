//! Superpixels and atomic edges: the fixed-point core against the f64 reference, on a
//! generated road-like image and a `tod synth` frame, plus property tests of the atomic-edge
//! extraction on random label maps.
//!
//! Superpixels are discrete and iterative, so the comparison is by segmentation measures:
//! boundary recall within 1 px both ways, achievable segmentation accuracy (ASA) both ways and
//! the region count ratio. The atomic-edge stage has no arithmetic beyond comparisons, so core
//! and reference must agree exactly.

use proptest::prelude::*;
use tod_core::atomic_edges::{self, AtomicEdge};
use tod_core::bundle::Bundle;
use tod_core::edge_forest::{detect, detect_scratch_len, EdgeConfig, EdgeForestModel};
use tod_core::superpixels::{self, SuperpixelConfig};
use tod_core::ImageView;
use tod_host::reference::superpixels as reference;
use tod_host::synth::config::SynthConfig;
use tod_host::synth::{render_frame, FrameId, Split};

const MODEL: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../models/edges-bsds-small.todm"
);

fn core_segment(
    cfg: &SuperpixelConfig,
    rgb: &[[u8; 3]],
    e: &[u16],
    w: usize,
    h: usize,
) -> (usize, Vec<u16>) {
    let mut scratch = vec![0u8; superpixels::scratch_len(cfg, w, h)];
    let mut labels = vec![0u16; w * h];
    let n = superpixels::segment(
        cfg,
        ImageView::new(rgb, w, h).unwrap(),
        ImageView::new(e, w, h).unwrap(),
        &mut scratch,
        &mut labels,
    )
    .unwrap();
    (n, labels)
}

fn edges_of(rgb: &[[u8; 3]], w: usize, h: usize) -> Vec<u16> {
    let bytes = std::fs::read(MODEL).expect("shipped small model");
    let bundle = Bundle::parse(&bytes).unwrap();
    let model = EdgeForestModel::from_bundle(&bundle).unwrap();
    let cfg = EdgeConfig::default();
    let mut scratch = vec![0u8; detect_scratch_len(&cfg, w, h)];
    let mut out = vec![0u16; w * h];
    detect(
        &model,
        &cfg,
        ImageView::new(rgb, w, h).unwrap(),
        &mut scratch,
        &mut out,
    )
    .unwrap();
    out
}

/// A road-like picture: sky, grey road with a vertical gradient and lane marks, three boxes,
/// deterministic noise.
fn road(w: usize, h: usize) -> Vec<[u8; 3]> {
    let boxes = [
        (w / 5, h / 2, w / 10, h / 6, [150u8, 60, 40]),
        (w / 2, h * 3 / 5, w / 16, h / 10, [30, 30, 120]),
        (w * 3 / 4, h / 2 + 4, w / 8, h / 5, [200, 200, 60]),
    ];
    (0..w * h)
        .map(|i| {
            let (x, y) = (i % w, i / w);
            let n = ((i as u32).wrapping_mul(2_654_435_761) >> 28) as u8;
            let mut p = if y < h / 3 {
                [120, 160, 220]
            } else {
                let v = (70 + (y * 60) / h) as u8;
                [v, v, v + 5]
            };
            if y > h / 2
                && (x as isize - (w / 2) as isize).unsigned_abs() < 2 + y / 40
                && (y / 8) % 2 == 0
            {
                p = [230, 230, 230];
            }
            for &(bx, by, bw, bh, c) in &boxes {
                if (bx..bx + bw).contains(&x) && (by..by + bh).contains(&y) {
                    p = c;
                }
            }
            p.map(|v| v.saturating_add(n))
        })
        .collect()
}

struct Agreement {
    n_fixed: usize,
    n_float: usize,
    recall_fixed: f64,
    recall_float: f64,
    asa_fixed: f64,
    asa_float: f64,
}

fn compare(rgb: &[[u8; 3]], e: &[u16], w: usize, h: usize) -> Agreement {
    let cfg = SuperpixelConfig {
        k: 256,
        ..SuperpixelConfig::default()
    };
    let (nf, lf) = core_segment(&cfg, rgb, e, w, h);
    let (nr, lr) = reference::segment_float(&cfg, rgb, e, w, h);
    let a = Agreement {
        n_fixed: nf,
        n_float: nr,
        recall_fixed: reference::boundary_recall(&lf, &lr, w, h, 1),
        recall_float: reference::boundary_recall(&lr, &lf, w, h, 1),
        asa_fixed: reference::asa(&lf, &lr),
        asa_float: reference::asa(&lr, &lf),
    };
    println!(
        "{w}x{h}: regions fixed {} float {}, boundary recall within 1 px {:.4} / {:.4}, ASA {:.4} / {:.4}, identical labels {}",
        a.n_fixed, a.n_float, a.recall_fixed, a.recall_float, a.asa_fixed, a.asa_float, lf == lr
    );
    a
}

/// Measured (320x160, k = 256): road image 254 vs 254 regions, recall 0.9995 / 0.9998, ASA
/// 0.9896 both ways; synth frame 254 vs 254, recall 0.9996 both, ASA 0.9940 both.
fn assert_bounds(a: &Agreement, recall: f64, asa: f64, ratio: f64) {
    let r = a.n_fixed as f64 / a.n_float as f64;
    assert!((1.0 / ratio..=ratio).contains(&r), "region count ratio {r}");
    assert!(
        a.recall_fixed >= recall && a.recall_float >= recall,
        "boundary recall"
    );
    assert!(a.asa_fixed >= asa && a.asa_float >= asa, "ASA");
}

#[test]
fn fixed_matches_float_on_a_road_like_image() {
    let (w, h) = (320, 160);
    let rgb = road(w, h);
    let e = edges_of(&rgb, w, h);
    let a = compare(&rgb, &e, w, h);
    assert_bounds(&a, 0.995, 0.985, 1.02);
}

#[test]
fn fixed_matches_float_on_a_synth_frame() {
    let cfg = SynthConfig::default();
    let f = render_frame(
        &cfg,
        320,
        160,
        7,
        FrameId {
            split: Split::Test,
            index: 2,
        },
    );
    let (w, h) = (f.width as usize, f.height as usize);
    let rgb: Vec<[u8; 3]> = f.rgb.chunks(3).map(|c| [c[0], c[1], c[2]]).collect();
    let e = edges_of(&rgb, w, h);
    let a = compare(&rgb, &e, w, h);
    assert_bounds(&a, 0.995, 0.985, 1.02);
}

#[test]
fn superpixels_are_connected_and_near_the_target_count() {
    let (w, h) = (320, 160);
    let rgb = road(w, h);
    let e = edges_of(&rgb, w, h);
    let cfg = SuperpixelConfig {
        k: 256,
        ..SuperpixelConfig::default()
    };
    let (n, mut l) = core_segment(&cfg, &rgb, &e, w, h);
    assert!(l.iter().all(|&x| (x as usize) < n));
    // Relabelling a relabelled map changes nothing: every region is one 4-connected piece.
    let before = l.clone();
    assert_eq!(reference::relabel(&mut l, w, h, 1), n);
    assert_eq!(l, before);
    assert!((128..=512).contains(&n), "{n} regions for k = 256");
}

fn core_extract(
    labels: &[u16],
    regions: usize,
    e: &[u16],
    w: usize,
    h: usize,
    cap: usize,
) -> (atomic_edges::AtomicEdgeCount, Vec<u16>, Vec<AtomicEdge>) {
    let mut scratch = vec![0u8; atomic_edges::scratch_len(w, h, regions)];
    let mut ids = vec![0u16; w * h];
    let mut table = vec![AtomicEdge::default(); cap];
    let c = atomic_edges::extract(
        ImageView::new(labels, w, h).unwrap(),
        regions,
        ImageView::new(e, w, h).unwrap(),
        &mut scratch,
        &mut ids,
        &mut table,
    )
    .unwrap();
    table.truncate(c.count);
    (c, ids, table)
}

#[test]
fn atomic_edges_of_real_superpixels_match_the_reference() {
    let (w, h) = (320, 160);
    let rgb = road(w, h);
    let e = edges_of(&rgb, w, h);
    let cfg = SuperpixelConfig {
        k: 256,
        ..SuperpixelConfig::default()
    };
    let (n, l) = core_segment(&cfg, &rgb, &e, w, h);
    let got = core_extract(&l, n, &e, w, h, 4096);
    let want = reference::extract_float(&l, &e, w, h, 4096);
    assert_eq!(got, want);
    assert!(got.0.count > n, "{} edges for {n} regions", got.0.count);
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(200))]

    #[test]
    fn atomic_edges_never_panic_and_name_neighbouring_regions(
        w in 1usize..12, h in 1usize..12, regions in 1usize..6, cap in 0usize..20,
        seed in any::<u64>(),
    ) {
        let mut s = seed | 1;
        let mut next = || { s ^= s << 13; s ^= s >> 7; s ^= s << 17; s };
        let labels: Vec<u16> = (0..w * h).map(|_| (next() % regions as u64) as u16).collect();
        let e: Vec<u16> = (0..w * h).map(|_| (next() % 4) as u16 * 20000).collect();
        let (c, ids, table) = core_extract(&labels, regions, &e, w, h, cap);
        prop_assert_eq!((c, ids.clone(), table.clone()), reference::extract_float(&labels, &e, w, h, cap));
        prop_assert!(table.windows(2).all(|p| (p[0].a, p[0].b) < (p[1].a, p[1].b)));
        for (i, &id) in ids.iter().enumerate() {
            if id == 0 { continue; }
            let t = table[id as usize - 1];
            let (x, y) = (i % w, i / w);
            let l = labels[i];
            prop_assert!(t.a < t.b && (t.a == l || t.b == l));
            let other = if t.a == l { t.b } else { t.a };
            let mut nb = vec![];
            if x > 0 { nb.push(labels[i - 1]); }
            if x + 1 < w { nb.push(labels[i + 1]); }
            if y > 0 { nb.push(labels[i - w]); }
            if y + 1 < h { nb.push(labels[i + w]); }
            prop_assert!(nb.contains(&other));
        }
        let total: u32 = table.iter().map(|t| t.len).sum();
        prop_assert_eq!(total as usize, ids.iter().filter(|&&i| i != 0).count());
    }

    #[test]
    fn segment_never_panics_on_random_input(
        w in 1usize..24, h in 1usize..24, k in 0u16..80, seed in any::<u64>(), min_area in 0u16..6,
    ) {
        let mut s = seed | 1;
        let mut next = || { s ^= s << 13; s ^= s >> 7; s ^= s << 17; s };
        let rgb: Vec<[u8; 3]> = (0..w * h).map(|_| { let v = next(); [v as u8, (v >> 8) as u8, (v >> 16) as u8] }).collect();
        let e: Vec<u16> = (0..w * h).map(|_| next() as u16).collect();
        let cfg = SuperpixelConfig { k, min_area, ..SuperpixelConfig::default() };
        let mut scratch = vec![0u8; superpixels::scratch_len(&cfg, w, h)];
        let mut labels = vec![0u16; w * h];
        let r = superpixels::segment(&cfg, ImageView::new(&rgb, w, h).unwrap(), ImageView::new(&e, w, h).unwrap(), &mut scratch, &mut labels);
        if k == 0 {
            prop_assert!(r.is_err());
        } else {
            let n = r.unwrap();
            prop_assert!(n >= 1 && labels.iter().all(|&l| (l as usize) < n));
            let (nr, lr) = reference::segment_float(&cfg, &rgb, &e, w, h);
            prop_assert!(nr >= 1 && lr.iter().all(|&l| (l as usize) < nr));
        }
    }
}
