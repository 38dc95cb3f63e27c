//! The core's results do not depend on what the caller's scratch holds: some buffers are
//! carved without zeroing (`Arena::take_uncleared`) because they are written before they are
//! read, and this checks it. Every run fills the scratch differently (zeros, ones, a
//! pseudo-random pattern) and must give the same bytes.

mod common;

use tod_core::bundle::Bundle;
use tod_core::detector::{self, DetectorConfig, Models, Output, Report};
use tod_core::edge_forest::detect::{detect, detect_scratch_len, EdgeConfig};
use tod_core::edge_forest::model::EdgeForestModel;
use tod_core::prob_map::ScoredBox;
use tod_core::ImageView;

fn root() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// Fills `buf` with pattern `k`: 0 zeros, 1 all ones, otherwise a pseudo-random sequence.
fn fill(buf: &mut [u8], k: u32) {
    let mut s = k.wrapping_mul(2_654_435_761);
    for b in buf.iter_mut() {
        *b = match k {
            0 => 0,
            1 => 0xff,
            _ => {
                s = s.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
                (s >> 24) as u8
            }
        };
    }
}

fn frame(w: u32, h: u32, index: u64) -> Vec<[u8; 3]> {
    common::synth_test_frame(w, h, 7, index)
}

#[test]
fn the_shipped_pipeline_ignores_what_its_scratch_held() {
    let bytes = std::fs::read(root().join("models/tod-default.todm")).unwrap();
    let models = Models::from_bundle(&bytes).unwrap();
    let cfg = DetectorConfig::default();
    let (w, h) = (models.config.width, models.config.height);
    let rgb = frame(w as u32, h as u32, 3);
    let mut scratch = vec![0u8; detector::scratch_len(&models, &cfg)];
    let mut runs: Vec<(Vec<u16>, Vec<ScoredBox>, Report)> = Vec::new();
    for k in 0..3 {
        fill(&mut scratch, k);
        let mut prob = vec![0u16; w * h];
        let mut boxes = vec![ScoredBox::default(); cfg.prob.max_kept];
        let report = detector::detect(
            &models,
            &cfg,
            ImageView::new(&rgb, w, h).unwrap(),
            None,
            &mut scratch,
            Output {
                prob: &mut prob,
                boxes: &mut boxes,
            },
            &mut |_| {},
        )
        .unwrap();
        runs.push((prob, boxes, report));
    }
    assert!(runs[0].1.iter().any(|b| b.score > 0), "some boxes scored");
    assert!(runs[0].0.iter().any(|&p| p > 0), "some probability");
    for (k, r) in runs.iter().enumerate().skip(1) {
        assert!(r.0 == runs[0].0, "fill {k}: probability maps differ");
        assert!(r.1 == runs[0].1, "fill {k}: boxes differ");
        assert_eq!(r.2, runs[0].2, "fill {k}: reports differ");
    }
}

#[test]
fn edge_maps_ignore_what_their_scratch_held() {
    let bytes = std::fs::read(root().join("models/edges-bsds-small.todm")).unwrap();
    let bundle = Bundle::parse(&bytes).unwrap();
    let model = EdgeForestModel::from_bundle(&bundle).unwrap();
    let (w, h) = (97usize, 61usize);
    let rgb = frame(w as u32, h as u32, 1);
    let mut tested = 0;
    for sharpen in 0..=2 {
        for (thin, multiscale) in [(false, false), (true, false), (false, true)] {
            let config = EdgeConfig {
                sharpen,
                thin,
                multiscale,
                ..EdgeConfig::default()
            };
            let mut scratch = vec![0u8; detect_scratch_len(&config, w, h)];
            let mut maps = Vec::new();
            for k in 0..3 {
                fill(&mut scratch, k);
                let mut out = vec![0u16; w * h];
                detect(
                    &model,
                    &config,
                    ImageView::new(&rgb, w, h).unwrap(),
                    &mut scratch,
                    &mut out,
                )
                .unwrap();
                maps.push(out);
            }
            assert!(maps[0].iter().any(|&e| e > 0));
            assert!(
                maps[1] == maps[0] && maps[2] == maps[0],
                "sharpen {sharpen} thin {thin} multiscale {multiscale}"
            );
            tested += 1;
        }
    }
    assert_eq!(tested, 9);
}
