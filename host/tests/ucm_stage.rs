//! The ultrametric contour map stage (`tod_core::ucm`, CONF flags bit 1): a hand-built
//! three-region case, the fixed-point merging against the f64 reference on real layer data
//! (synthetic frames through the detector, stages captured by the observer), the ultrametric
//! property, and random inputs that must never panic.

mod common;

use proptest::prelude::*;
use tod_core::atomic_edges::{self, AtomicEdge};
use tod_core::config::{Camera, FusionMode, PipelineConfig};
use tod_core::detector::{self, DetectorConfig, Models, Output, Stage};
use tod_core::layers::LayerFrame;
use tod_core::prob_map::ScoredBox;
use tod_core::ucm::{contours, mean_strength, paint, scratch_len};
use tod_core::{Error, ImageView, Rect};
use tod_host::bundle::BundleWriter;
use tod_host::reference::ucm as reference;
use tod_host::train::occlusion as occ_train;
use tod_host::train::size_prior;

fn core_levels(regions: usize, table: &[AtomicEdge], strength: &[u16]) -> Vec<u16> {
    let mut s = vec![0u8; scratch_len(regions, table.len())];
    let mut l = vec![0u16; table.len()];
    contours(regions, table, strength, &mut s, &mut l).unwrap();
    l
}

fn core_strength(map: &[u16], ids: &[u16], w: usize, h: usize, e: usize) -> Vec<u16> {
    let mut s = vec![0u8; scratch_len(0, e)];
    let mut out = vec![0u16; e];
    mean_strength(
        ImageView::new(map, w, h).unwrap(),
        ImageView::new(ids, w, h).unwrap(),
        &mut s,
        &mut out,
    )
    .unwrap();
    out
}

fn find(p: &mut [usize], mut i: usize) -> usize {
    while p[i] != i {
        p[i] = p[p[i]];
        i = p[i];
    }
    i
}

/// Thresholding at every level closes the contours: no edge above t separates two regions
/// that edges at or below t already connect.
fn ultrametric<T: PartialOrd + Copy>(regions: usize, t: &[AtomicEdge], l: &[T]) -> bool {
    l.iter().all(|&th| {
        let mut p: Vec<usize> = (0..regions).collect();
        for (x, &lv) in t.iter().zip(l) {
            if lv <= th {
                let (a, b) = (find(&mut p, x.a.into()), find(&mut p, x.b.into()));
                p[a] = b;
            }
        }
        t.iter()
            .zip(l)
            .filter(|&(_, &lv)| lv > th)
            .all(|(x, _)| find(&mut p, x.a.into()) != find(&mut p, x.b.into()))
    })
}

/// A | B on top of C. Atomic edges (flat edge map: the left and upper pixel is marked):
/// 1 = A-B (2 px), 2 = A-C (2 px), 3 = B-C (3 px). Strength map on those pixels: edge 1
/// {1000, 3000} → 2000, edge 2 {9000, 9000} → 9000, edge 3 {6000, 6000, 6001} → 6000.33
/// (6000 in Q0.16). A+B merge first at 2000; AB-C then has mean (2·9000 + 3·6000)/5 = 7200
/// (float: (18000 + 18001)/5 = 7200.2).
#[test]
fn three_regions_by_hand() {
    let rows = ["AAABBB", "AAABBB", "AAACCC", "AAACCC"];
    let (w, h) = (6, 4);
    let labels: Vec<u16> = rows
        .iter()
        .flat_map(|r| r.bytes().map(|b| u16::from(b - b'A')))
        .collect();
    let zeros = vec![0u16; w * h];
    let mut s = vec![0u8; atomic_edges::scratch_len(w, h, 3)];
    let mut ids = vec![0u16; w * h];
    let mut table = vec![AtomicEdge::default(); 8];
    let c = atomic_edges::extract(
        ImageView::new(&labels, w, h).unwrap(),
        3,
        ImageView::new(&zeros, w, h).unwrap(),
        &mut s,
        &mut ids,
        &mut table,
    )
    .unwrap();
    table.truncate(c.count);
    assert_eq!(
        ids,
        [0, 0, 1, 0, 0, 0, 0, 0, 1, 3, 3, 3, 0, 0, 2, 0, 0, 0, 0, 0, 2, 0, 0, 0]
    );
    let mut map = vec![0u16; w * h];
    for (i, v) in [
        (2, 1000),
        (8, 3000),
        (14, 9000),
        (20, 9000),
        (9, 6000),
        (10, 6000),
        (11, 6001),
    ] {
        map[i] = v;
    }
    let st = core_strength(&map, &ids, w, h, 3);
    assert_eq!(st, [2000, 9000, 6000]);
    let l = core_levels(3, &table, &st);
    assert_eq!(l, [2000, 7200, 7200]);
    let mut px = vec![0u16; w * h];
    paint(ImageView::new(&ids, w, h).unwrap(), &l, &mut px).unwrap();
    assert_eq!(px[2], 2000);
    assert_eq!(px[14], 7200);
    assert_eq!(px[9], 7200);
    assert_eq!(px[0], 0);

    let fl = reference::contours(3, &table, &reference::mean_strength(&map, &ids, 3));
    let want = [2000.0, 7200.2, 7200.2];
    for (a, b) in fl.iter().zip(want) {
        assert!((a * 65536.0 - b).abs() < 1e-9, "{fl:?}");
    }
    let u = reference::ucm_map(3, &table, &map, &ids);
    assert!((u[9] * 65536.0 - 7200.2).abs() < 1e-9);
}

/// A partial bundle (no regressor; with `occlusion` a toy-trained classifier, else none) at
/// 512x256 with two layers: the detector runs up to the occlusion features, or with the
/// classifier up to the occlusion maps.
fn partial_bundle(ucm_contours: bool, occlusion: bool, affinity: bool) -> Vec<u8> {
    let (w, h) = (512usize, 256usize);
    let cam = Camera {
        focal_q16: 565 << 16,
        height_mm: 1200,
        horizon_q16: 100 << 16,
    };
    let layers = [
        LayerFrame {
            rect: Rect::new(0, 60, 512, 196),
            shift: 0,
        },
        LayerFrame {
            rect: Rect::new(128, 80, 256, 80),
            shift: 1,
        },
    ];
    let mut conf = PipelineConfig::new(w, h, cam, FusionMode::FarToNear, &layers).unwrap();
    conf.ucm_contours = ucm_contours;
    conf.ucm_affinity = affinity;
    let cb = common::conf_section(&conf);
    let edgf = common::model_section("edges-bsds-small.todm", tod_core::edge_forest::model::TAG);
    let boxes = [
        (Rect::new(200, 120, 20, 16), h),
        (Rect::new(100, 180, 60, 40), h),
    ];
    let prior = size_prior::encode(&size_prior::learn(&boxes, 2, size_prior::RELEASE_MARGIN));
    let mut wr = BundleWriter::new();
    wr.section(tod_core::config::TAG, cb).unwrap();
    wr.section(tod_core::edge_forest::model::TAG, edgf).unwrap();
    wr.section(tod_core::proposals::prior::PRIOR_TAG, prior)
        .unwrap();
    if occlusion {
        let samples: Vec<_> = (0..4)
            .map(|s| occ_train::scene_sample(&occ_train::toy_scene(s, 96, 64)).unwrap())
            .collect();
        let model = occ_train::train(&samples, 1.0).unwrap();
        wr.section(tod_core::occlusion::TAG, occ_train::encode(&model))
            .unwrap();
    }
    wr.finish().unwrap()
}

/// One layer's UCM inputs as the detector showed them.
struct LayerData {
    w: usize,
    h: usize,
    rgb: Vec<[u8; 3]>,
    fused: Vec<u16>,
    labels: Vec<u16>,
    regions: usize,
    edge_id: Vec<u16>,
    table: Vec<AtomicEdge>,
    features: Vec<[i32; tod_core::occlusion::FEATURES]>,
    occlusion: Vec<u16>,
}

fn layers_of(models: &Models<'_>, cfg: &DetectorConfig, rgb: &[[u8; 3]]) -> Vec<LayerData> {
    let c = &models.config;
    let (w, h) = (c.width, c.height);
    let mut scratch = vec![0u8; detector::scratch_len(models, cfg)];
    let mut prob = vec![0u16; w * h];
    let mut boxes = vec![ScoredBox::default(); cfg.prob.max_kept];
    let mut out: Vec<LayerData> = c
        .layers()
        .iter()
        .map(|l| {
            let (w, h) = l.working_size();
            LayerData {
                w,
                h,
                rgb: Vec::new(),
                fused: Vec::new(),
                labels: Vec::new(),
                regions: 0,
                edge_id: Vec::new(),
                table: Vec::new(),
                features: Vec::new(),
                occlusion: Vec::new(),
            }
        })
        .collect();
    let flat = |v: &ImageView<'_, u16>| v.rows().flatten().copied().collect::<Vec<u16>>();
    detector::detect(
        models,
        cfg,
        ImageView::new(rgb, w, h).unwrap(),
        None,
        &mut scratch,
        Output {
            prob: &mut prob,
            boxes: &mut boxes,
        },
        &mut |s| match s {
            Stage::LayerImage { layer, rgb, .. } => {
                out[*layer].rgb = rgb.rows().flatten().copied().collect()
            }
            Stage::Fused { layer, edges } => out[*layer].fused = flat(edges),
            Stage::Superpixels {
                layer,
                regions,
                labels,
            } => {
                out[*layer].regions = *regions;
                out[*layer].labels = flat(labels);
            }
            Stage::AtomicEdges {
                layer,
                edge_id,
                table,
            } => {
                out[*layer].edge_id = flat(edge_id);
                out[*layer].table = table.to_vec();
            }
            Stage::OcclusionFeatures { layer, features } => {
                out[*layer].features = features.to_vec()
            }
            Stage::Occlusion { layer, map } => out[*layer].occlusion = flat(map),
            _ => {}
        },
    )
    .unwrap();
    out
}

/// Core against float on the layers of synthetic frames: per atomic edge, the level
/// difference in Q0.16 LSB. The core rounds each edge's mean strength and each pair's mean to
/// Q0.16, so equal-looking pairs may merge in another order than in f64; most edges agree to
/// a rounding, a few take another path through the tree.
#[test]
fn core_matches_float_on_real_layers() {
    let bundle = partial_bundle(true, false, false);
    let models = Models::partial(&bundle).unwrap();
    let cfg = DetectorConfig::default();
    let (mut edges, mut within1, mut within16) = (0usize, 0usize, 0usize);
    let (mut max, mut sum) = (0.0f64, 0.0f64);
    for index in 0..3 {
        let rgb = test_frame(index);
        for (k, l) in layers_of(&models, &cfg, &rgb).iter().enumerate() {
            let e = l.table.len();
            assert!(e > 100, "frame {index} layer {k}: {e} atomic edges");
            let st = core_strength(&l.fused, &l.edge_id, l.w, l.h, e);
            let fixed = core_levels(l.regions, &l.table, &st);
            let fst = reference::mean_strength(&l.fused, &l.edge_id, e);
            let float = reference::contours(l.regions, &l.table, &fst);
            assert!(
                ultrametric(l.regions, &l.table, &fixed),
                "fixed {index}/{k}"
            );
            assert!(
                ultrametric(l.regions, &l.table, &float),
                "float {index}/{k}"
            );
            // The strengths themselves: one rounding.
            for (&a, &b) in st.iter().zip(&fst) {
                assert!((f64::from(a) - b * 65536.0).abs() <= 0.5 + 1e-9);
            }
            for (&a, &b) in fixed.iter().zip(&float) {
                let d = (f64::from(a) - b * 65536.0).abs();
                max = max.max(d);
                sum += d;
                within1 += usize::from(d <= 1.0);
                within16 += usize::from(d <= 16.0);
            }
            edges += e;
            println!(
                "frame {index} layer {k}: {} regions, {e} atomic edges",
                l.regions
            );
        }
    }
    let (f1, f16) = (
        within1 as f64 / edges as f64,
        within16 as f64 / edges as f64,
    );
    println!(
        "{edges} edges: mean |fixed - float| {:.3} LSB, max {max:.1} LSB, {:.4} within 1 LSB, \
         {:.4} within 16 LSB",
        sum / edges as f64,
        f1,
        f16
    );
    assert!(f1 >= MIN_WITHIN_1, "{f1}");
    assert!(f16 >= MIN_WITHIN_16, "{f16}");
    assert!(sum / edges as f64 <= MAX_MEAN_LSB);
}

/// Bounds of [`core_matches_float_on_real_layers`], set just below what it measures (3
/// frames, 5543 edges: 0.9876 within 1 LSB, 0.9888 within 16, mean 5.72 LSB, max 10611 LSB
/// where a tie broken differently sends a subtree through another merge order).
const MIN_WITHIN_1: f64 = 0.98;
const MIN_WITHIN_16: f64 = 0.98;
const MAX_MEAN_LSB: f64 = 8.0;

fn test_frame(index: u64) -> Vec<[u8; 3]> {
    common::synth_test_frame(512, 256, 5, index)
}

/// The layers of test frame `index` under two bundles, side by side.
fn paired_layers(a: &Models<'_>, b: &Models<'_>, index: u64) -> Vec<(LayerData, LayerData)> {
    let cfg = DetectorConfig::default();
    let rgb = test_frame(index);
    layers_of(a, &cfg, &rgb)
        .into_iter()
        .zip(layers_of(b, &cfg, &rgb))
        .collect()
}

/// The layer's occlusion scores under `model`, and O: each atomic edge's score on its pixels.
fn painted_scores(
    model: &tod_core::occlusion::OcclusionModel<'_>,
    l: &LayerData,
) -> (Vec<u16>, Vec<u16>) {
    let mut scores = vec![0u16; l.table.len()];
    tod_core::occlusion::score(model, &l.features, &mut scores).unwrap();
    let o = l
        .edge_id
        .iter()
        .map(|&id| usize::from(id).checked_sub(1).map_or(0, |k| scores[k]))
        .collect();
    (scores, o)
}

/// The core's UCM of per-edge `strength` on the layer's pixels.
fn ucm_pixels(l: &LayerData, strength: &[u16]) -> Vec<u16> {
    let levels = core_levels(l.regions, &l.table, strength);
    let mut u = vec![0u16; l.w * l.h];
    paint(
        ImageView::new(&l.edge_id, l.w, l.h).unwrap(),
        &levels,
        &mut u,
    )
    .unwrap();
    u
}

/// The release blend `fuse_with_ucm(O, U)` of a layer.
fn blend(l: &LayerData, o: &[u16], u: &[u16]) -> Vec<u16> {
    let mut out = vec![0u16; l.w * l.h];
    tod_core::occlusion::fuse_with_ucm(
        ImageView::new(o, l.w, l.h).unwrap(),
        ImageView::new(u, l.w, l.h).unwrap(),
        &mut out,
    )
    .unwrap();
    out
}

/// The detector's release blend: with the flag, its occlusion map is exactly
/// `fuse_with_ucm(O, UCM)` of its own stages; without it, `fuse_with_ucm(O, E on the
/// boundary)` as before, and every stage up to the occlusion features is the same either way.
/// The float reference's blend on the same inputs agrees to a small bound.
#[test]
fn detector_blends_the_ucm_behind_the_flag() {
    let bundles = [
        partial_bundle(true, true, false),
        partial_bundle(false, true, false),
    ];
    let [mw, mo] = bundles.each_ref().map(|b| Models::partial(b).unwrap());
    let model = mw.occlusion.unwrap();
    let (mut worst, mut changed) = (0.0f64, 0usize);
    for index in 0..2 {
        for (l, b) in &paired_layers(&mw, &mo, index) {
            assert_eq!(l.fused, b.fused);
            assert_eq!(l.table, b.table);
            assert_eq!(l.features, b.features);
            let (w, h) = (l.w, l.h);
            let (scores, o) = painted_scores(&model, l);
            let u = ucm_pixels(l, &core_strength(&l.fused, &l.edge_id, w, h, l.table.len()));
            let fuse = |u: &[u16]| blend(l, &o, u);
            assert_eq!(l.occlusion, fuse(&u));
            let e_on: Vec<u16> = l
                .fused
                .iter()
                .zip(&l.edge_id)
                .map(|(&v, &id)| if id > 0 { v } else { 0 })
                .collect();
            assert_eq!(b.occlusion, fuse(&e_on));
            changed += l
                .occlusion
                .iter()
                .zip(&b.occlusion)
                .filter(|(x, y)| x != y)
                .count();
            // Float blend on the same stages and the core's scores.
            let fs: Vec<f64> = scores.iter().map(|&s| f64::from(s) / 65536.0).collect();
            let fu = reference::ucm_map(l.regions, &l.table, &l.fused, &l.edge_id);
            let fo = tod_host::reference::pipeline::release_with_ucm(&fu, &l.edge_id, &fs);
            let d = l
                .occlusion
                .iter()
                .zip(&fo)
                .map(|(&a, &b)| (f64::from(a) / 65535.0 - b).abs())
                .sum::<f64>()
                / (w * h) as f64;
            worst = worst.max(d);
        }
    }
    println!("{changed} occlusion pixels changed by the flag; worst layer mean |core - float| {worst:.2e}");
    assert!(changed > 1000);
    assert!(worst <= MAX_BLEND_MEAN, "{worst}");
}

/// Bound of [`detector_blends_the_ucm_behind_the_flag`] (per-layer mean over pixels; 2 frames
/// x 2 layers measure 2.85e-5: the core's rounded strengths and merge ties).
const MAX_BLEND_MEAN: f64 = 5e-5;

/// The core's `1 − A_st` (u16 Q0.16) of a captured layer.
fn core_affinity(models: &Models<'_>, l: &LayerData) -> Vec<u16> {
    let e = l.table.len();
    let mut scratch = vec![0u8; tod_core::affinity::scratch_len(l.w, l.h, e)];
    let mut out = vec![0u16; e];
    tod_core::affinity::boundary_strength(
        &models.edges,
        ImageView::new(&l.rgb, l.w, l.h).unwrap(),
        ImageView::new(&l.labels, l.w, l.h).unwrap(),
        &l.table,
        &mut scratch,
        &mut out,
    )
    .unwrap();
    out
}

/// The leaves the core's tree walks reach on a captured layer (its fixed-point channels), in
/// the layout of `reference::edges::leaf_grid`.
fn core_leaves(models: &Models<'_>, l: &LayerData) -> (usize, usize, Vec<usize>) {
    use tod_core::edge_forest::{detect::grid_size, features, pad};
    let (pw, ph) = pad::padded_size(l.w, l.h);
    let mut padded = vec![[0u8; 3]; pw * ph];
    pad::pad(ImageView::new(&l.rgb, l.w, l.h).unwrap(), &mut padded).unwrap();
    let mut scratch = vec![0u8; tod_core::channels::scratch_len(pw, ph)];
    let ch = tod_core::channels::compute(ImageView::new(&padded, pw, ph).unwrap(), &mut scratch)
        .unwrap();
    let (gw, gh) = grid_size(pw, ph);
    let m = &models.edges;
    let (per, trees) = (m.trees_per_location(), m.trees());
    let mut leaves = Vec::with_capacity(gw * gh * per);
    for r in 0..gh {
        for c in 0..gw {
            for t in 0..per {
                let tree = (((r + c) % 2) * per + t) % trees;
                leaves.push(m.walk(tree, |f| features::value(&ch, f, r, c)));
            }
        }
    }
    (gw, gh, leaves)
}

/// The affinities' boundary strength, core against float, on the layers of synthetic frames.
/// Both count the same integer pixel pairs; they differ only where a tree walk on the float
/// channels reaches another leaf than on the fixed-point ones, and then by the rounding of
/// the ratio to Q0.16. The strengths spread over the range (not all one value).
#[test]
fn affinity_core_matches_float_on_real_layers() {
    let bundle = partial_bundle(true, false, true);
    let models = Models::partial(&bundle).unwrap();
    let float_forest = tod_host::reference::edges::forest_of_model(&models.edges);
    let cfg = DetectorConfig::default();
    let (mut edges, mut within1, mut max, mut sum) = (0usize, 0usize, 0.0f64, 0.0f64);
    let mut seen = std::collections::BTreeSet::new();
    let mut unseen = 0usize;
    for index in 0..2 {
        let rgb = test_frame(index);
        for (k, l) in layers_of(&models, &cfg, &rgb).iter().enumerate() {
            let fixed = core_affinity(&models, l);
            let float = tod_host::reference::affinity::boundary_strength(
                &float_forest,
                &l.rgb,
                &l.labels,
                l.w,
                l.h,
                &l.table,
            );
            // With the core's own leaves, the float counts give the core's strengths to the
            // rounding.
            let (gw, gh, leaves) = core_leaves(&models, l);
            let given = tod_host::reference::affinity::strength_of_counts(
                &tod_host::reference::affinity::pair_counts(
                    &float_forest,
                    (gw, gh, &leaves),
                    &l.labels,
                    l.w,
                    l.h,
                    &l.table,
                ),
            );
            for (&a, &b) in fixed.iter().zip(&given) {
                let b = (b * 65536.0).min(65535.0);
                assert!((f64::from(a) - b).abs() <= 0.5 + 1e-9, "{a} {b}");
            }
            unseen += fixed.iter().filter(|&&a| a == u16::MAX).count();
            for (&a, &b) in fixed.iter().zip(&float) {
                let d = (f64::from(a) - (b * 65536.0).min(65535.0)).abs();
                max = max.max(d);
                sum += d;
                within1 += usize::from(d <= 1.0);
                seen.insert(a >> 12);
            }
            edges += l.table.len();
            println!("frame {index} layer {k}: {} atomic edges", l.table.len());
        }
    }
    let f1 = within1 as f64 / edges as f64;
    println!(
        "{edges} edges: {f1:.4} within 1 LSB, mean |fixed - float| {:.3} LSB, max {max:.0} LSB, \
         {} of 16 strength bands used, {unseen} edges at full strength",
        sum / edges as f64,
        seen.len()
    );
    assert!(f1 >= MIN_AFFINITY_WITHIN_1, "{f1}");
    assert!(sum / edges as f64 <= MAX_AFFINITY_MEAN_LSB);
    assert!(seen.len() >= 8, "{seen:?}");
}

/// Bounds of [`affinity_core_matches_float_on_real_layers`], set near what it measures (2
/// frames x 2 layers, 3697 edges: 0.717 within 1 LSB, mean 58.3 LSB, max 2279 LSB; 3 edges
/// at full strength, which no sampled window sees). An edge pools tens to hundreds of leaf
/// predictions, and the float channels send some walks to another leaf (a feature within
/// rounding of its threshold), so some edges move by more than a rounding, by 0.09 % of the
/// range on average. Given the core's leaves, the float counts give the core's strengths to
/// the rounding (asserted above).
const MIN_AFFINITY_WITHIN_1: f64 = 0.65;
const MAX_AFFINITY_MEAN_LSB: f64 = 72.0;

/// With the affinity flag, the detector's occlusion map is the release blend of its own
/// scores and the UCM of the core's `1 − A_st`, and it differs from the mean-strength UCM's.
#[test]
fn detector_merges_by_affinity_behind_the_flag() {
    let bundles = [
        partial_bundle(true, true, true),
        partial_bundle(true, true, false),
    ];
    let [ma, mm] = bundles.each_ref().map(|b| Models::partial(b).unwrap());
    let model = ma.occlusion.unwrap();
    let mut changed = 0usize;
    for (l, b) in &paired_layers(&ma, &mm, 0) {
        assert_eq!(l.table, b.table);
        let (_, o) = painted_scores(&model, l);
        let u = ucm_pixels(l, &core_affinity(&ma, l));
        assert_eq!(l.occlusion, blend(l, &o, &u));
        changed += l
            .occlusion
            .iter()
            .zip(&b.occlusion)
            .filter(|(x, y)| x != y)
            .count();
    }
    println!("{changed} occlusion pixels differ from the mean-strength UCM's");
    assert!(changed > 1000);
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(200))]

    /// Random label maps through the atomic edges: both UCMs are ultrametric and within the
    /// strengths' range; the core never panics.
    #[test]
    fn random_label_maps_are_ultrametric(w in 1usize..14, h in 1usize..14, regions in 1usize..9,
                                         seed in any::<u64>()) {
        let mut x = seed | 1;
        let mut next = || { x ^= x << 13; x ^= x >> 7; x ^= x << 17; x };
        let labels: Vec<u16> = (0..w * h).map(|_| (next() % regions as u64) as u16).collect();
        let map: Vec<u16> = (0..w * h).map(|_| next() as u16).collect();
        let mut s = vec![0u8; atomic_edges::scratch_len(w, h, regions)];
        let mut ids = vec![0u16; w * h];
        let mut table = vec![AtomicEdge::default(); 64];
        let c = atomic_edges::extract(
            ImageView::new(&labels, w, h).unwrap(), regions,
            ImageView::new(&map, w, h).unwrap(), &mut s, &mut ids, &mut table).unwrap();
        table.truncate(c.count);
        let st = core_strength(&map, &ids, w, h, c.count);
        let fixed = core_levels(regions, &table, &st);
        prop_assert!(ultrametric(regions, &table, &fixed));
        let float = reference::contours(regions, &table,
            &reference::mean_strength(&map, &ids, c.count));
        prop_assert!(ultrametric(regions, &table, &float));
        if let (Some(lo), Some(hi)) = (st.iter().min(), st.iter().max()) {
            prop_assert!(fixed.iter().all(|v| (lo..=hi).contains(&v)));
        }
    }

    /// Arbitrary tables (bad labels, self-loops, repeats, zero lengths) and buffer sizes:
    /// an error or a result, never a panic.
    #[test]
    fn random_tables_never_panic(regions in 0usize..70000,
                                 edges in proptest::collection::vec(
                                     (any::<u16>(), any::<u16>(), any::<u32>(), any::<u16>()), 0..60),
                                 small in 0u16..12, short_levels in any::<bool>(),
                                 short_scratch in any::<bool>()) {
        let table: Vec<AtomicEdge> = edges.iter().map(|&(a, b, len, _)| {
            let (a, b) = if small > 0 { (a % small, b % small) } else { (a, b) };
            AtomicEdge { a, b, len }
        }).collect();
        let st: Vec<u16> = edges.iter().map(|e| e.3).collect();
        let r = if small > 0 { regions % (usize::from(small) + 2) } else { regions };
        let need = scratch_len(r.min(65535), table.len());
        let mut s = vec![0u8; if short_scratch { need / 2 } else { need }];
        let mut l = vec![0u16; if short_levels { table.len() / 2 } else { table.len() }];
        match contours(r, &table, &st, &mut s, &mut l) {
            Ok(c) => {
                prop_assert!(c.merges < r.max(1));
                prop_assert!(ultrametric(r, &table, &l));
            }
            Err(e) => {
                let known = matches!(e, Error::ParameterOutOfRange | Error::BufferTooSmall { .. });
                prop_assert!(known, "{:?}", e);
            }
        }
    }
}
