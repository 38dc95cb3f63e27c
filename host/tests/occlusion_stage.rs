//! The occlusion-edge stage (spec §4): fixed-point features and scores against the f64
//! reference, the `OCCL` section round trip, bad sections and inputs as typed errors, and the
//! classifier's quality on held-out generated scenes.

#![allow(clippy::needless_range_loop)]

use proptest::prelude::*;
use tod_core::atomic_edges::AtomicEdge;
use tod_core::bundle::Bundle;
use tod_core::occlusion::{
    self, features, occlusion_map, score, scratch_len, OcclusionModel, FEATURES, F_E_MEAN, TAG,
};
use tod_core::{Error, ImageView, ModelError};
use tod_host::bundle::BundleWriter;
use tod_host::reference::occlusion as reference;
use tod_host::train::occlusion::{
    average_precision, encode, quantised, scene_sample, toy_scene, train, OcclusionSample,
    ToyScene, TrainedOcclusion,
};

const W: usize = 96;
const H: usize = 64;

fn input(s: &ToyScene) -> reference::OcclusionInput<'_> {
    reference::OcclusionInput {
        width: s.width,
        height: s.height,
        rgb: &s.rgb,
        edges: &s.edges,
        labels: &s.labels,
        regions: s.regions,
        edge_id: &s.edge_id,
        table: &s.table,
    }
}

fn trained(seeds: std::ops::Range<u64>) -> (TrainedOcclusion, Vec<OcclusionSample>) {
    let samples: Vec<OcclusionSample> = seeds
        .map(|s| scene_sample(&toy_scene(s, W, H)).unwrap())
        .collect();
    (train(&samples, 1.0).unwrap(), samples)
}

fn core_scores(model: &OcclusionModel<'_>, f: &[[i32; FEATURES]]) -> Vec<u16> {
    let mut out = vec![0u16; f.len()];
    score(model, f, &mut out).unwrap();
    out
}

/// Per feature: (max, mean) absolute difference between fixed and float, in feature LSB.
#[test]
fn fixed_features_match_float() {
    let mut max = [0.0f64; FEATURES];
    let mut sum = [0.0f64; FEATURES];
    let mut count = 0usize;
    for seed in 0..8 {
        let s = toy_scene(seed, W, H);
        let fixed = scene_sample(&s).unwrap().features;
        let float = reference::features(&input(&s)).unwrap();
        assert_eq!(fixed.len(), float.len());
        for (a, b) in fixed.iter().zip(&float) {
            for j in 0..FEATURES {
                let d = (f64::from(a[j]) - b[j]).abs();
                max[j] = max[j].max(d);
                sum[j] += d;
            }
        }
        count += fixed.len();
    }
    for j in 0..FEATURES {
        println!(
            "feature {j:2}: max {:.3} LSB, mean {:.3} LSB",
            max[j],
            sum[j] / count as f64
        );
    }
    println!("{count} edges");
    for j in 0..FEATURES {
        // Every feature is one rounding of an exact integer quotient (≤ 0.5 LSB), except the
        // standard deviation (floors of 2^-8 LSB² and 2^-4 LSB, then a rounding: < 0.57 LSB) and the
        // chi-square distances (a floor of 2^-20 per bin, ≤ 24/96 or 8/32 LSB, then one
        // rounding: ≤ 0.75 LSB).
        let bound = match j {
            occlusion::F_E_STD => 0.57,
            occlusion::F_CHI2_COLOUR | occlusion::F_CHI2_TEXTURE => 0.75,
            _ => 0.5 + 1e-9,
        };
        assert!(
            max[j] <= bound,
            "feature {j}: max error {} > {bound}",
            max[j]
        );
    }
}

#[test]
fn model_round_trips_within_the_quantisation_bound() {
    let (model, samples) = trained(0..12);
    let bytes = encode(&model);
    let m = OcclusionModel::parse(&bytes).unwrap();
    let q = quantised(&model);
    let lin = model.linear();
    let (mut max_q, mut max_full, mut sum_full, mut n) = (0.0f64, 0.0f64, 0.0f64, 0usize);
    for seed in 100..104 {
        let s = toy_scene(seed, W, H);
        let fixed = scene_sample(&s).unwrap().features;
        let float = reference::features(&input(&s)).unwrap();
        let got = core_scores(&m, &fixed);
        for ((f, g), x) in fixed.iter().zip(&got).zip(&float) {
            let xf: [f64; FEATURES] = f.map(f64::from);
            // Against the decoded weights on the same fixed features: the final rounding only.
            let want = q.score(&xf) * 65536.0;
            let dq = (f64::from(*g) - want.min(65535.0)).abs();
            max_q = max_q.max(dq);
            // Against the float model on float features.
            let dfull = (f64::from(*g) - (lin.score(x) * 65536.0).min(65535.0)).abs();
            max_full = max_full.max(dfull);
            sum_full += dfull;
            n += 1;
        }
    }
    // Score LSB per feature LSB: which features' rounding reaches the score most.
    let per_lsb: Vec<String> = lin
        .weights
        .iter()
        .enumerate()
        .map(|(j, w)| format!("{j}:{:.2}", w.abs() * 65536.0))
        .collect();
    println!("score LSB per feature LSB: {}", per_lsb.join(" "));
    // The float weights against the decoded ones, on the training features.
    let mut max_w = 0.0f64;
    for s in &samples {
        for f in &s.features {
            let xf: [f64; FEATURES] = f.map(f64::from);
            max_w = max_w.max((q.response(&xf) - lin.response(&xf)).abs() * 65536.0);
        }
    }
    println!(
        "score vs decoded model: max {max_q:.3} LSB; decoded vs float weights: max {max_w:.2e} LSB; \
         fixed vs float end to end: max {max_full:.2} LSB, mean {:.3} LSB over {n} edges",
        sum_full / n as f64
    );
    assert!(max_q <= 0.5 + 1e-6, "{max_q}");
    assert!(max_w <= 1e-3, "{max_w}");
    assert!(max_full <= 1.5 && sum_full / n as f64 <= 0.5, "{max_full}");
}

#[test]
fn held_out_quality() {
    let (model, _) = trained(0..60);
    let bytes = encode(&model);
    let m = OcclusionModel::parse(&bytes).unwrap();
    let (mut scores, mut labels, mut emean) = (Vec::new(), Vec::new(), Vec::new());
    for seed in 1000..1030 {
        let s = scene_sample(&toy_scene(seed, W, H)).unwrap();
        let got = core_scores(&m, &s.features);
        scores.extend(got.iter().map(|&v| f64::from(v) / 65536.0));
        emean.extend(s.features.iter().map(|f| f64::from(f[F_E_MEAN])));
        labels.extend(s.labels);
    }
    let pos = labels.iter().filter(|&&l| l > 0.5).count();
    let correct = scores
        .iter()
        .zip(&labels)
        .filter(|(s, l)| (**s >= 0.5) == (**l > 0.5))
        .count();
    let acc = correct as f64 / labels.len() as f64;
    let ap = average_precision(&scores, &labels);
    let ap_e = average_precision(&emean, &labels);
    println!(
        "held out: {} edges, {pos} positive ({:.1} %); accuracy {:.3} at 0.5 (all-negative {:.3}); \
         AP {ap:.3}; AP of mean edge strength alone {ap_e:.3}; trained on {} edges",
        labels.len(),
        100.0 * pos as f64 / labels.len() as f64,
        acc,
        1.0 - pos as f64 / labels.len() as f64,
        model.edges
    );
    assert!(
        ap > ap_e + 0.15,
        "AP {ap} not above the edge-strength baseline {ap_e}"
    );
    assert!(ap > 0.5, "AP {ap}");
}

#[test]
fn bundle_round_trip_and_foreign_sections() {
    let (model, _) = trained(0..4);
    let mut w = BundleWriter::new();
    w.section(TAG, encode(&model)).unwrap();
    w.section(*b"EDGF", vec![0; 48]).unwrap();
    let file = w.finish().unwrap();
    let b = Bundle::parse(&file).unwrap();
    assert!(OcclusionModel::from_bundle(&b).is_ok());
    // Another section's bytes, and a bundle without the section.
    assert!(matches!(
        OcclusionModel::parse(b.section(*b"EDGF").unwrap()),
        Err(ModelError::Malformed { tag: TAG, .. })
    ));
    let mut w = BundleWriter::new();
    w.section(*b"EDGF", vec![0; 48]).unwrap();
    let file = w.finish().unwrap();
    assert_eq!(
        OcclusionModel::from_bundle(&Bundle::parse(&file).unwrap()).unwrap_err(),
        ModelError::MissingSection { tag: TAG }
    );
}

fn good_section() -> Vec<u8> {
    static ONCE: std::sync::OnceLock<Vec<u8>> = std::sync::OnceLock::new();
    ONCE.get_or_init(|| encode(&trained(0..2).0)).clone()
}

proptest! {
    /// Random bytes, truncations, extensions and bit flips never panic the parser; a wrong
    /// length, a flipped header field or exponent, or a non-zero reserved field is an error.
    #[test]
    fn damaged_sections_are_errors(data in proptest::collection::vec(any::<u8>(), 0..400),
                                   cut in 0usize..400, flip in 0usize..10_000) {
        let _ = OcclusionModel::parse(&data);
        let good = good_section();
        prop_assert!(OcclusionModel::parse(&good).is_ok());
        let cut = cut % good.len();
        prop_assert!(OcclusionModel::parse(&good[..cut]).is_err());
        let mut long = good.clone();
        long.push(0);
        prop_assert!(OcclusionModel::parse(&long).is_err());
        let mut bad = good.clone();
        let bit = flip % (bad.len() * 8);
        bad[bit / 8] ^= 1 << (bit % 8);
        let byte = bit / 8;
        let r = OcclusionModel::parse(&bad);
        let in_record = byte >= 16 && (byte - 16) % 8 >= 4;
        // Header fields (not the bias), reserved fields and exponent bits above 96's range.
        let exponent_hi = in_record && (byte - 16) % 8 == 4 && bit % 8 >= 7 || in_record && (byte - 16) % 8 == 5;
        let must_fail = byte < 8 || (in_record && (byte - 16) % 8 >= 6) || exponent_hi;
        if must_fail {
            prop_assert!(r.is_err(), "flip at byte {} accepted", byte);
        }
        if let Ok(m) = r {
            // Any accepted model scores without panicking.
            let x = [i32::MAX; FEATURES];
            let _ = m.score_one(&x);
            let _ = m.score_one(&[i32::MIN; FEATURES]);
        }
    }

    /// Random label maps, id maps and tables: features are computed or a typed error, never a
    /// panic; the occlusion map likewise.
    #[test]
    fn random_inputs_never_panic(w in 1usize..12, h in 1usize..12, regions in 0usize..6,
                                 edges in 0usize..6, seed in any::<u64>()) {
        let mut r = tod_host::rng::Rng::new(seed);
        let n = w * h;
        let rgb: Vec<[u8; 3]> = (0..n).map(|_| [r.below(256) as u8, r.below(256) as u8, r.below(256) as u8]).collect();
        let e: Vec<u16> = (0..n).map(|_| r.below(65536) as u16).collect();
        let lab: Vec<u16> = (0..n).map(|_| r.below(regions as u64 + 2) as u16).collect();
        let ids: Vec<u16> = (0..n).map(|_| r.below(edges as u64 + 2) as u16).collect();
        let table: Vec<AtomicEdge> = (0..edges)
            .map(|_| AtomicEdge { a: r.below(regions as u64 + 1) as u16, b: r.below(regions as u64 + 1) as u16, len: 0 })
            .collect();
        let mut scratch = vec![0u8; scratch_len(w, h, regions, edges)];
        let mut out = vec![[0; FEATURES]; edges];
        let res = features(
            ImageView::new(&rgb, w, h).unwrap(),
            ImageView::new(&e, w, h).unwrap(),
            ImageView::new(&lab, w, h).unwrap(),
            regions,
            ImageView::new(&ids, w, h).unwrap(),
            &table,
            &mut scratch,
            &mut out,
        );
        let valid = lab.iter().all(|&l| usize::from(l) < regions)
            && ids.iter().all(|&i| usize::from(i) <= edges)
            && table.iter().all(|t| usize::from(t.a) < regions && usize::from(t.b) < regions);
        prop_assert_eq!(res.is_ok(), valid);
        if let Err(err) = res {
            prop_assert_eq!(err, Error::ParameterOutOfRange);
        }
        let scores: Vec<u16> = (0..edges).map(|_| r.below(65536) as u16).collect();
        let mut map = vec![0u16; n];
        let res = occlusion_map(ImageView::new(&e, w, h).unwrap(), ImageView::new(&ids, w, h).unwrap(), &scores, &mut map);
        prop_assert_eq!(res.is_ok(), ids.iter().all(|&i| usize::from(i) <= edges));
    }
}

#[test]
fn occlusion_map_matches_float() {
    let (model, _) = trained(0..4);
    let bytes = encode(&model);
    let m = OcclusionModel::parse(&bytes).unwrap();
    let s = toy_scene(7, W, H);
    let f = scene_sample(&s).unwrap().features;
    let sc = core_scores(&m, &f);
    let mut map = vec![0u16; W * H];
    occlusion_map(
        ImageView::new(&s.edges, W, H).unwrap(),
        ImageView::new(&s.edge_id, W, H).unwrap(),
        &sc,
        &mut map,
    )
    .unwrap();
    let scf: Vec<f64> = sc.iter().map(|&v| f64::from(v) / 65536.0).collect();
    let want = reference::occlusion_map(&s.edges, &s.edge_id, &scf);
    let max = map
        .iter()
        .zip(&want)
        .map(|(&a, &b)| (f64::from(a) - b).abs())
        .fold(0.0, f64::max);
    assert!(max <= 0.5, "{max}");
    assert!(map
        .iter()
        .zip(&s.edge_id)
        .all(|(&v, &id)| id != 0 || v == 0));
}

/// γ sweep on the held-out scenes (float model on fixed features), printed for the record.
#[test]
fn gamma_sweep() {
    let samples: Vec<OcclusionSample> = (0..60)
        .map(|s| scene_sample(&toy_scene(s, W, H)).unwrap())
        .collect();
    let test: Vec<OcclusionSample> = (1000..1030)
        .map(|s| scene_sample(&toy_scene(s, W, H)).unwrap())
        .collect();
    let labels: Vec<f64> = test.iter().flat_map(|s| s.labels.iter().copied()).collect();
    for gamma in [1e-3, 1.0, 100.0, 1e4, 1e5] {
        let lin = train(&samples, gamma).unwrap().linear();
        let scores: Vec<f64> = test
            .iter()
            .flat_map(|s| s.features.iter().map(|f| lin.response(&f.map(f64::from))))
            .collect();
        println!(
            "γ {gamma:>8}: held-out AP {:.3}",
            average_precision(&scores, &labels)
        );
    }
    // One feature at a time, for the record.
    for j in 0..FEATURES {
        let scores: Vec<f64> = test
            .iter()
            .flat_map(|s| s.features.iter().map(move |f| f64::from(f[j])))
            .collect();
        let neg: Vec<f64> = scores.iter().map(|v| -v).collect();
        println!(
            "feature {j:2} alone: AP {:.3} (negated {:.3})",
            average_precision(&scores, &labels),
            average_precision(&neg, &labels)
        );
    }
}

#[test]
fn ucm_fusion_matches_float() {
    let mut r = tod_host::rng::Rng::new(11);
    let o: Vec<u16> = (0..W * H).map(|_| r.below(65536) as u16).collect();
    let u: Vec<u16> = (0..W * H).map(|_| r.below(65536) as u16).collect();
    let mut out = vec![0u16; W * H];
    occlusion::fuse_with_ucm(
        ImageView::new(&o, W, H).unwrap(),
        ImageView::new(&u, W, H).unwrap(),
        &mut out,
    )
    .unwrap();
    let want = reference::fuse_with_ucm(&o, &u);
    let max = out
        .iter()
        .zip(&want)
        .map(|(&a, &b)| (f64::from(a) - b).abs())
        .fold(0.0, f64::max);
    println!("UCM fusion: max {max:.4} LSB");
    assert!(max <= 0.5 + 1e-6, "{max}");
}
