//! The detector's scratch layout (`detector::scratch_layout`) suffices for every kind of layer
//! set: shared edges or not, layers at half, full and double scale, both fusion orders, plain
//! edges, the UCM merged by the affinities. Each bundle runs on exactly `scratch_len` bytes
//! filled with noise and on twice that filled with zeros, and must give the same bytes; one
//! byte less is refused up front.

mod common;

use tod_core::config::{Camera, FusionMode, PipelineConfig};
use tod_core::detector::{self, DetectorConfig, Models, Output, Report};
use tod_core::layers::LayerFrame;
use tod_core::prob_map::ScoredBox;
use tod_core::proposals::PRIOR_TAG;
use tod_core::{Error, ImageView, Rect};
use tod_host::bundle::BundleWriter;
use tod_host::train::size_prior;

const W: usize = 384;
const H: usize = 192;

/// Nested rectangles R_1 ⊃ R_2 ⊃ R_3 of the test frame.
const RECTS: [Rect; 3] = [
    Rect::new(0, 60, 384, 132),
    Rect::new(64, 70, 256, 70),
    Rect::new(128, 76, 128, 40),
];

/// The shipped bundle's edge forest, occlusion classifier and regressor under a frame
/// configuration of `shifts` (one layer per entry, on [`RECTS`]), `fusion` and `plain` (else
/// the UCM, merged by the affinities with `affinity`), with one size band admitting every box.
fn bundle(shifts: &[i8], fusion: FusionMode, plain: bool, affinity: bool) -> Vec<u8> {
    let cam = Camera {
        focal_q16: 420 << 16,
        height_mm: 1200,
        horizon_q16: 60 << 16,
    };
    let layers: Vec<LayerFrame> = shifts
        .iter()
        .zip(RECTS)
        .map(|(&shift, rect)| LayerFrame { rect, shift })
        .collect();
    let mut conf = PipelineConfig::new(W, H, cam, fusion, &layers).unwrap();
    conf.plain_edges = plain;
    conf.ucm_contours = !plain;
    conf.ucm_affinity = !plain && affinity;
    let bands = [common::open_band(W, H)];
    let mut wr = BundleWriter::new();
    wr.section(tod_core::config::TAG, common::conf_section(&conf))
        .unwrap();
    for tag in [
        tod_core::edge_forest::model::TAG,
        tod_core::occlusion::TAG,
        tod_core::regressor::TAG,
    ] {
        wr.section(tag, common::model_section("tod-default.todm", tag))
            .unwrap();
    }
    wr.section(PRIOR_TAG, size_prior::encode_with_limits(&bands, None))
        .unwrap();
    wr.finish().unwrap()
}

/// Small tables (as a microcontroller build would set them), so that the per-pixel buffers
/// decide the layout rather than the fixed-size tables.
fn small() -> DetectorConfig {
    let d = DetectorConfig::default();
    DetectorConfig {
        edge_boxes: tod_core::proposals::edge_boxes::EdgeBoxConfig {
            max_groups: 1024,
            max_affinities: 8192,
            max_candidates: 1000,
            ..d.edge_boxes
        },
        max_regions: 512,
        max_atomic_edges: 1536,
        proposals_per_layer: 300,
        max_proposals: 900,
        prob: tod_core::prob_map::ProbConfig {
            max_kept: 200,
            ..d.prob
        },
        ..d
    }
}

type Run = (Vec<u16>, Vec<ScoredBox>, Report);

fn run(
    models: &Models<'_>,
    cfg: &DetectorConfig,
    rgb: &[[u8; 3]],
    scratch: &mut [u8],
) -> Result<Run, Error> {
    let mut prob = vec![0u16; W * H];
    let mut boxes = vec![ScoredBox::default(); cfg.prob.max_kept];
    let report = detector::detect(
        models,
        cfg,
        ImageView::new(rgb, W, H).unwrap(),
        None,
        scratch,
        Output {
            prob: &mut prob,
            boxes: &mut boxes,
        },
        &mut |_| {},
    )?;
    Ok((prob, boxes, report))
}

#[test]
fn every_layer_set_runs_in_exactly_its_scratch() {
    let rgb = common::synth_test_frame(W as u32, H as u32, 9, 2);
    let cases: [(&[i8], FusionMode, bool, bool); 9] = [
        (&[0, 0, 0], FusionMode::FarToNear, false, false),
        (&[-1, 0, 0], FusionMode::FarToNear, false, false),
        (&[0], FusionMode::FarToNear, false, false),
        (&[0, 1], FusionMode::FarToNear, false, false),
        (&[-1, 0, 1], FusionMode::FarToNear, false, false),
        (&[-1, -1, 0], FusionMode::FarToNear, false, false),
        (&[0, 0, 0], FusionMode::FullCrop, false, false),
        (&[0, 0], FusionMode::FarToNear, true, false),
        (&[-1, 0, 1], FusionMode::FarToNear, false, true),
    ];
    for ((shifts, fusion, plain, affinity), tables) in cases
        .into_iter()
        .flat_map(|c| [(c, "default"), (c, "small")])
    {
        let cfg = if tables == "small" {
            small()
        } else {
            DetectorConfig::default()
        };
        let what = format!(
            "shifts {shifts:?}, {fusion:?}, plain edges {plain}, affinity {affinity}, {tables} tables"
        );
        let bytes = bundle(shifts, fusion, plain, affinity);
        let models = Models::from_bundle(&bytes).unwrap();
        let layout = detector::scratch_layout(&models, &cfg);
        let len = detector::scratch_len(&models, &cfg);
        assert_eq!(layout.total(), len, "{what}");
        // Noise in exactly the bytes asked for.
        let mut exact = vec![0u8; len];
        let mut s = 0x2545_f491_u32;
        for b in exact.iter_mut() {
            s = s.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
            *b = (s >> 24) as u8;
        }
        let tight =
            run(&models, &cfg, &rgb, &mut exact).unwrap_or_else(|e| panic!("{what}: {e:?}"));
        let mut roomy = vec![0u8; 2 * len];
        let loose = run(&models, &cfg, &rgb, &mut roomy).unwrap();
        assert!(tight.0 == loose.0, "{what}: probability maps differ");
        assert!(tight.1 == loose.1, "{what}: boxes differ");
        assert_eq!(tight.2, loose.2, "{what}: reports differ");
        assert!(tight.2.proposals > 0, "{what}: no proposals");
        // The tables held what the layers made (the stages ran to the end).
        let r = tight.2;
        assert_eq!(
            r.edge_group_overflow + r.affinity_overflow + r.atomic_edge_overflow,
            0,
            "{what}: {r:?}"
        );
        let short = run(&models, &cfg, &rgb, &mut exact[..len - 1]);
        assert!(
            matches!(short, Err(Error::BufferTooSmall { needed, .. }) if needed == len),
            "{what}: {short:?}"
        );
    }
}

/// The shipped bundle's scratch at its 2048x1024 frame stays within the 16 MiB budget of the
/// pipeline issue (a computed size, not a timing), and `tod bench` reports that number with
/// the layout's parts.
#[test]
fn the_shipped_bundle_fits_its_memory_budget() {
    let model = common::root().join("models/tod-default.todm");
    let bytes = std::fs::read(&model).unwrap();
    let models = Models::from_bundle(&bytes).unwrap();
    let len = detector::scratch_len(&models, &DetectorConfig::default());
    assert!(len <= 16 << 20, "{len} bytes");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_tod"))
        .args(["bench", "--model", model.to_str().unwrap(), "--runs", "1"])
        .env("RAYON_NUM_THREADS", "1")
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains(&format!("scratch: {len} bytes")), "{text}");
    for part in [
        "edge detector, shared layer",
        "layer planes (one block):",
        "edge boxes (+ layer planes but occlusion, orientation)",
        "frame, fastest run",
    ] {
        assert!(text.contains(part), "no {part:?} in:\n{text}");
    }
}
