//! The synthetic generator and the evaluator together: `tod synth` writes a dataset, the
//! Lost and Found reader reads it as it would the real download, and `tod eval` scores
//! predictions made from its own ground truth exactly as derived by hand.

use image::{ImageBuffer, Luma};
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Command;
use tod_host::dataset::laf::{load_ground_truth, Dataset};

fn tod(args: &[&str]) {
    let out = Command::new(env!("CARGO_BIN_EXE_tod"))
        .args(args)
        .output()
        .expect("run tod");
    assert!(
        out.status.success(),
        "tod {args:?} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
}

fn temp(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("tod-synth-eval-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// Runs `tod eval` on the test split into a fresh report folder; returns it and its metrics.
fn eval(data: &Path, predictions: &Path, tag: &str) -> (PathBuf, Value) {
    let report = temp(tag);
    let arg = |p: &Path| p.to_str().unwrap().to_string();
    let (d, p, r) = (arg(data), arg(predictions), arg(&report));
    tod(&[
        "eval",
        "--dataset",
        &d,
        "--split",
        "test",
        "--predictions",
        &p,
        "--out",
        &r,
    ]);
    let m = serde_json::from_slice(&std::fs::read(report.join("metrics.json")).unwrap()).unwrap();
    (report, m)
}

#[test]
fn ground_truth_scores_perfectly_and_a_constant_map_scores_its_prior() {
    let data = temp("data");
    tod(&[
        "synth",
        "--out",
        data.to_str().unwrap(),
        "--train",
        "0",
        "--test",
        "6",
        "--seed",
        "5",
        "--width",
        "512",
        "--height",
        "256",
    ]);
    let ds = Dataset::open(&data).unwrap();
    let frames = ds.frames("test").unwrap();
    assert_eq!(frames.len(), 6);

    // Perfect predictions: probability 1 on obstacle pixels, boxes = the instance boxes.
    // Constant predictions: 0.5 everywhere, no boxes.
    let (perfect, constant) = (temp("perfect"), temp("constant"));
    std::fs::create_dir_all(&perfect).unwrap();
    std::fs::create_dir_all(&constant).unwrap();
    let (mut obstacle_px, mut free_px, mut instances) = (0u64, 0u64, 0usize);
    for f in &frames {
        let gt = load_ground_truth(f).unwrap();
        let (w, h) = gt.labels.dimensions();
        let prob = ImageBuffer::<Luma<u16>, Vec<u16>>::from_fn(w, h, |x, y| {
            Luma([if gt.labels.get_pixel(x, y).0[0] >= 2 {
                65535
            } else {
                0
            }])
        });
        prob.save(perfect.join(format!("{}_prob.png", f.name)))
            .unwrap();
        ImageBuffer::<Luma<u16>, Vec<u16>>::from_pixel(w, h, Luma([32768]))
            .save(constant.join(format!("{}_prob.png", f.name)))
            .unwrap();
        let boxes: Vec<[f64; 5]> = gt
            .obstacles
            .iter()
            .map(|o| [o.bbox.x, o.bbox.y, o.bbox.w, o.bbox.h].map(f64::from))
            .map(|[x, y, w, h]| [x, y, w, h, 1.0])
            .collect();
        std::fs::write(
            perfect.join(format!("{}_boxes.json", f.name)),
            serde_json::to_vec(&boxes).unwrap(),
        )
        .unwrap();
        instances += gt.obstacles.len();
        for &l in gt.labels.as_raw() {
            match l {
                0 => {}
                1 => free_px += 1,
                _ => obstacle_px += 1,
            }
        }
    }
    assert!(
        instances > 0,
        "the generator placed no obstacle in 6 frames"
    );

    let (report, m) = eval(&data, &perfect, "report-perfect");
    for k in ["0.005", "0.01", "0.015", "0.02"] {
        assert_eq!(m["tpr_at_fpr"][k], 1.0, "TPR at FPR {k}");
    }
    assert_eq!(m["ap"], 1.0);
    assert_eq!(m["fpr95"], 0.0);
    assert_eq!(m["best_f1"], 1.0);
    assert_eq!(m["recall_at_1000"]["0.95"], 1.0);
    assert_eq!(m["average_recall"], 1.0);
    assert_eq!(m["pixels"]["obstacle"], obstacle_px);
    assert_eq!(m["pixels"]["free"], free_px);
    for png in ["roc.png", "pr.png", "recall_vs_iou.png", "recall_vs_n.png"] {
        assert!(report.join(png).is_file(), "{png} missing");
    }

    // A constant map ranks nothing: every pixel is one operating point, so precision there is
    // the obstacle share, AP equals it, and no box list means no instance metrics.
    let (constant_report, m) = eval(&data, &constant, "report-constant");
    let prior = obstacle_px as f64 / (obstacle_px + free_px) as f64;
    assert!(
        (m["ap"].as_f64().unwrap() - prior).abs() < 1e-12,
        "AP {} vs {prior}",
        m["ap"]
    );
    assert_eq!(m["fpr95"], 1.0);
    assert!(m["recall_at_1000"].is_null());

    for d in [data, perfect, constant, report, constant_report] {
        let _ = std::fs::remove_dir_all(d);
    }
}
