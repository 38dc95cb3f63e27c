//! The fixed-point structured edge detector against the f64 reference, stage by stage, with the
//! shipped model (`models/edges-bsds.todm`) on real images (`TOD_DATA`, default
//! `../shared/data` from the repository root). Missing model or data fail the tests rather
//! than skipping them.
//!
//! `real_bsds_image_matches_float` (run by default) asserts the bounds on one BSDS500 test
//! image; `stage_differences_on_real_images` (ignored, `cargo test --release -p tod-host --test
//! edges_float -- --ignored --nocapture`) prints the figures of `docs/edges.md` for a few BSDS
//! test images and the road frame, and writes the 8-bit edge maps `docs/edges-bsds-100007.png`
//! and `docs/edges-road-frame.png`.

use std::path::{Path, PathBuf};
use tod_core::bundle::Bundle;
use tod_core::edge_forest::detect as core_detect;
use tod_core::edge_forest::model::EdgeForestModel;
use tod_core::ImageView;
use tod_host::edges::model::EdgeForest;
use tod_host::reference::edges as reference;

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn data() -> PathBuf {
    std::env::var("TOD_DATA")
        .map(PathBuf::from)
        .unwrap_or_else(|_| repo().join("../shared/data"))
}

fn model_bytes() -> Vec<u8> {
    let path = repo().join("models/edges-bsds.todm");
    std::fs::read(&path).unwrap_or_else(|e| {
        panic!(
            "{}: {e} (the shipped model must be present in models/)",
            path.display()
        )
    })
}

fn read_rgb(path: &Path) -> (Vec<[u8; 3]>, usize, usize) {
    assert!(
        path.is_file(),
        "{} not found: the project's data lives in ../shared/data (set TOD_DATA)",
        path.display()
    );
    let img = image::open(path)
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
        .into_rgb8();
    let (w, h) = (img.width() as usize, img.height() as usize);
    (img.pixels().map(|p| p.0).collect(), w, h)
}

/// Fixed-vs-float differences of one image (sharpening 2, single scale).
struct Stages {
    /// Fraction of vote-map pixels whose counts differ.
    votes_differ: f64,
    /// Mean and largest absolute difference of a vote count where they differ.
    vote_diff_mean: f64,
    vote_diff_max: f64,
    /// Unthinned edge map E, mean and max absolute error (float clamped to the Q0.16 range).
    e_mean: f64,
    e_max: f64,
    /// Fraction of pixels that are an edge (> 0) after NMS in one and not the other, and the
    /// float's NMS edge pixels.
    nms_differ: f64,
    nms_flips: usize,
    nms_edges: usize,
    /// Of those, the pixels where the stronger of the two values is ≥ 0.01 (the benchmark's
    /// lowest threshold).
    nms_strong_flips: usize,
    /// The core's unthinned and thinned maps (for the pictures).
    fixed_e: Vec<u16>,
    fixed_t: Vec<u16>,
}

fn stages(
    model: &EdgeForestModel<'_>,
    forest: &EdgeForest,
    rgb: &[[u8; 3]],
    w: usize,
    h: usize,
) -> Stages {
    let sharpen = 2u8;
    // Votes: the core's stage functions on the core's padded frame.
    let (v, _, _) = reference::core_votes(model, rgb, w, h, sharpen);
    let (padded, pw, ph) = reference::pad(rgb, w, h);
    let rv = reference::votes(forest, &padded, pw, ph, sharpen);
    assert_eq!(rv.v.len(), v.len());
    let diffs: Vec<f64> =
        rv.v.iter()
            .zip(&v)
            .map(|(&a, &b)| (a - f64::from(b)).abs())
            .filter(|&d| d > 0.0)
            .collect();
    let votes_differ = diffs.len() as f64 / v.len() as f64;
    let vote_diff_mean = diffs.iter().sum::<f64>() / diffs.len().max(1) as f64;
    let vote_diff_max = diffs.iter().copied().fold(0.0, f64::max);

    let view = ImageView::new(rgb, w, h).unwrap();
    let run = |thin: bool| {
        let cfg = core_detect::EdgeConfig {
            sharpen,
            thin,
            ..Default::default()
        };
        let mut out = vec![0u16; w * h];
        let mut s = vec![0u8; core_detect::detect_scratch_len(&cfg, w, h)];
        core_detect::detect(model, &cfg, view, &mut s, &mut out).unwrap();
        out
    };
    let (fixed_e, fixed_t) = (run(false), run(true));
    let re = reference::edge_map(forest, rgb, w, h, sharpen, false);
    let err: Vec<f64> = fixed_e
        .iter()
        .zip(&re.v)
        .map(|(&q, &f)| (f64::from(q) / 65536.0 - f.min(65535.0 / 65536.0)).abs())
        .collect();
    let e_mean = err.iter().sum::<f64>() / err.len() as f64;
    let e_max = err.iter().copied().fold(0.0, f64::max);
    let rt = reference::nms(&re, &reference::orientation(&re), 1, 5, 1.01);
    let on = |f: f64| f >= 0.5 / 65536.0;
    let nms_flips = fixed_t
        .iter()
        .zip(&rt.v)
        .filter(|(&q, &f)| (q > 0) != on(f))
        .count();
    let nms_edges = rt.v.iter().filter(|&&f| on(f)).count();
    let nms_strong_flips = fixed_t
        .iter()
        .zip(&rt.v)
        .filter(|(&q, &f)| (q > 0) != on(f) && (f64::from(q) / 65536.0).max(f) >= 0.01)
        .count();
    Stages {
        votes_differ,
        vote_diff_mean,
        vote_diff_max,
        e_mean,
        e_max,
        nms_differ: nms_flips as f64 / (w * h) as f64,
        nms_flips,
        nms_edges,
        nms_strong_flips,
        fixed_e,
        fixed_t,
    }
}

fn report(name: &str, s: &Stages) -> String {
    format!(
        "{name}: votes differ at {:.3} % of vote pixels (|diff| mean {:.2}, max {}), E mean {:.2e} max {:.2e}, NMS edge/non-edge differs at {:.3} % of pixels ({} of {} float edges, {} with a value >= 0.01)",
        100.0 * s.votes_differ,
        s.vote_diff_mean,
        s.vote_diff_max,
        s.e_mean,
        s.e_max,
        100.0 * s.nms_differ,
        s.nms_flips,
        s.nms_edges,
        s.nms_strong_flips
    )
}

/// One real BSDS500 test image with the shipped model: bounds are the values measured on it
/// (docs/edges.md), rounded up.
#[test]
fn real_bsds_image_matches_float() {
    let bytes = model_bytes();
    let bundle = Bundle::parse(&bytes).expect("shipped model parses");
    let model = EdgeForestModel::from_bundle(&bundle).expect("shipped model has an EDGF");
    let forest = reference::forest_of_model(&model);
    let (rgb, w, h) = read_rgb(&data().join("bsds500/images/test/100007.jpg"));
    let s = stages(&model, &forest, &rgb, w, h);
    let r = report("100007", &s);
    eprintln!("{r}");
    assert!(s.votes_differ <= BOUND_VOTES, "{r}");
    assert!(s.e_mean <= BOUND_E_MEAN && s.e_max <= BOUND_E_MAX, "{r}");
    assert!(s.nms_differ <= BOUND_NMS, "{r}");
}

// Measured on 100007: 5.43 % of vote pixels, E mean 3.79e-4 and max 0.0162, NMS 0.79 %.
const BOUND_VOTES: f64 = 0.06;
const BOUND_E_MEAN: f64 = 4e-4;
const BOUND_E_MAX: f64 = 0.017;
const BOUND_NMS: f64 = 0.008;

/// 8-bit picture of an edge map: the unthinned map and the thinned map side by side, each
/// downscaled by `shrink` (brighter = stronger).
fn picture(s: &Stages, w: usize, h: usize, shrink: u32, path: &Path) {
    let to8 = |m: &[u16]| {
        let g = image::GrayImage::from_fn(w as u32, h as u32, |x, y| {
            image::Luma([(m[y as usize * w + x as usize] / 257) as u8])
        });
        if shrink > 1 {
            image::imageops::resize(
                &g,
                w as u32 / shrink,
                h as u32 / shrink,
                image::imageops::FilterType::Triangle,
            )
        } else {
            g
        }
    };
    let (a, b) = (to8(&s.fixed_e), to8(&s.fixed_t));
    let mut out = image::GrayImage::new(a.width() * 2 + 4, a.height());
    image::imageops::replace(&mut out, &a, 0, 0);
    image::imageops::replace(&mut out, &b, i64::from(a.width()) + 4, 0);
    out.save(path)
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
}

/// The figures of docs/edges.md: a few BSDS500 test images and the road frame.
#[test]
#[ignore]
fn stage_differences_on_real_images() {
    let bytes = model_bytes();
    let bundle = Bundle::parse(&bytes).expect("shipped model parses");
    let model = EdgeForestModel::from_bundle(&bundle).expect("shipped model has an EDGF");
    let forest = reference::forest_of_model(&model);
    let root = data();
    let mut lines = Vec::new();
    for id in ["100007", "100039", "103006", "106005", "108004"] {
        let (rgb, w, h) = read_rgb(&root.join(format!("bsds500/images/test/{id}.jpg")));
        let s = stages(&model, &forest, &rgb, w, h);
        lines.push(report(id, &s));
        eprintln!("{}", lines.last().unwrap());
        if id == "100007" {
            picture(&s, w, h, 1, &repo().join("docs/edges-bsds-100007.png"));
        }
    }
    let (rgb, w, h) =
        read_rgb(&root.join("road-frames/01_Hanns_Klemm_Str_45_000000_000270_leftImg8bit.jpg"));
    let s = stages(&model, &forest, &rgb, w, h);
    lines.push(report("road frame", &s));
    picture(&s, w, h, 2, &repo().join("docs/edges-road-frame.png"));
    eprintln!("{}", lines.join("\n"));
}
