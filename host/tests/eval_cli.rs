//! `tod eval` end to end: the real binary on a tiny dataset with hand-placed obstacles and
//! hand-made predictions whose metrics are derived by hand below (docs/metrics.md repeats
//! them).
//!
//! The dataset: two 64x256 frames.
//! - `01_Alpha_000000_000010`: rows 0..37 ignored (37·64 = 2368 px), the rest free space,
//!   with instance file: near obstacle (8, 100, 10x20) class 2 id 1, mid obstacle
//!   (30, 150, 10x10) class 3 id 2. Free: 16384 − 2368 − 300 = 13716.
//! - `02_Beta_000000_000020`: all free space, no instance file (connected-component
//!   fallback): far obstacle (20, 200, 20x5) class 2. Free: 16384 − 100 = 16284.
//!
//! Totals: 400 obstacle, 30000 free-space, 2368 ignored pixels; at 256 rows the band limits
//! are 6 and 16 px, so the boxes 20, 10 and 5 px tall are near, mid and far.

use image::{GrayImage, ImageBuffer, Luma, RgbImage};
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use tod_host::dataset::layout::FramePaths;

type Gray16 = ImageBuffer<Luma<u16>, Vec<u16>>;

const W: u32 = 64;
const H: u32 = 256;
const A: &str = "01_Alpha_000000_000010";
const B: &str = "02_Beta_000000_000020";
const NEAR: (u32, u32, u32, u32) = (8, 100, 10, 20);
const MID: (u32, u32, u32, u32) = (30, 150, 10, 10);
const FAR: (u32, u32, u32, u32) = (20, 200, 20, 5);

fn inside(r: (u32, u32, u32, u32), x: u32, y: u32) -> bool {
    x >= r.0 && x < r.0 + r.2 && y >= r.1 && y < r.1 + r.3
}

fn temp(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("tod-eval-cli-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Label maps of the two frames.
fn labels(frame: &str) -> GrayImage {
    GrayImage::from_fn(W, H, |x, y| {
        Luma([if frame == A {
            if y < 37 {
                0
            } else if inside(NEAR, x, y) {
                2
            } else if inside(MID, x, y) {
                3
            } else {
                1
            }
        } else if inside(FAR, x, y) {
            2
        } else {
            1
        }])
    })
}

fn write_dataset(root: &Path) {
    for (scene, name) in [("01_Alpha", A), ("02_Beta", B)] {
        let p = FramePaths::new(root, "test", scene, name);
        std::fs::create_dir_all(p.image.parent().unwrap()).unwrap();
        std::fs::create_dir_all(p.labels.parent().unwrap()).unwrap();
        RgbImage::new(W, H).save(&p.image).unwrap();
        labels(name).save(&p.labels).unwrap();
        if name == A {
            let inst = Gray16::from_fn(W, H, |x, y| {
                Luma([if inside(NEAR, x, y) {
                    1
                } else if inside(MID, x, y) {
                    2
                } else {
                    0
                }])
            });
            inst.save(&p.instances).unwrap();
        }
    }
}

/// Writes `<frame>_prob.png` for both frames from `f(label, index among free pixels)`.
fn write_probs(dir: &Path, f: impl Fn(u8, usize) -> u16) {
    std::fs::create_dir_all(dir).unwrap();
    let mut free_seen = 0usize;
    for name in [A, B] {
        let l = labels(name);
        let mut p = Gray16::new(W, H);
        for (x, y, v) in l.enumerate_pixels() {
            let label = v.0[0];
            p.put_pixel(x, y, Luma([f(label, free_seen)]));
            if label == 1 {
                free_seen += 1;
            }
        }
        p.save(dir.join(format!("{name}_prob.png"))).unwrap();
    }
}

fn ground_truth_probs(label: u8, _: usize) -> u16 {
    if label >= 2 {
        65535
    } else {
        0
    }
}

fn tod(args: &[&Path]) -> Output {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_tod"));
    cmd.arg("eval");
    for (flag, v) in ["--dataset", "--predictions", "--out"].iter().zip(args) {
        cmd.arg(flag).arg(v);
    }
    cmd.output().unwrap()
}

/// Runs `tod eval` and returns metrics.json.
fn eval_ok(ds: &Path, pred: &Path, out: &Path) -> Value {
    let o = tod(&[ds, pred, out]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = std::fs::read_to_string(out.join("metrics.json")).unwrap();
    serde_json::from_str(&text).unwrap()
}

fn eval_err(ds: &Path, pred: &Path, out: &Path) -> String {
    let o = tod(&[ds, pred, out]);
    assert!(!o.status.success());
    String::from_utf8_lossy(&o.stderr).to_string()
}

fn close(v: &Value, want: f64) {
    let got = v.as_f64().unwrap_or_else(|| panic!("not a number: {v}"));
    assert!((got - want).abs() < 1e-12, "got {got}, want {want}");
}

fn tpr(m: &Value) -> [f64; 4] {
    ["0.005", "0.01", "0.015", "0.02"].map(|k| m["tpr_at_fpr"][k].as_f64().unwrap())
}

#[test]
fn ground_truth_as_prediction_is_perfect() {
    let d = temp("gt");
    write_dataset(&d.join("ds"));
    write_probs(&d.join("pred"), ground_truth_probs);
    let m = eval_ok(&d.join("ds"), &d.join("pred"), &d.join("out"));
    assert_eq!(m["format_version"], 1);
    assert_eq!(m["frames"], 2);
    assert_eq!(m["split"], "test");
    assert_eq!(m["pixels"]["obstacle"], 400);
    assert_eq!(m["pixels"]["free"], 30000);
    assert_eq!(m["pixels"]["ignored"], 2368);
    assert_eq!(tpr(&m), [1.0; 4]);
    assert_eq!(
        (m["ap"].as_f64(), m["fpr95"].as_f64()),
        (Some(1.0), Some(0.0))
    );
    assert_eq!(m["best_f1"].as_f64(), Some(1.0));
    assert_eq!(m["roc"].as_array().unwrap().len(), 201);
    // No box files: instance metrics absent, not zero; instance counts still known.
    assert!(m["recall_at_1000"].is_null() && m["average_recall"].is_null());
    assert!(m["instances"]["note"]
        .as_str()
        .unwrap()
        .contains("boxes.json"));
    assert_eq!(m["instances"]["count"], 3);
    assert_eq!(m["instances"]["frames_from_instance_file"], 1);
    assert_eq!(m["instances"]["frames_from_components"], 1);
    for band in ["near", "mid", "far"] {
        assert_eq!(m["distance_bands"][band]["instances"], 1, "{band}");
        assert!(m["distance_bands"][band]["average_recall"].is_null());
    }
    for f in ["metrics.md", "roc.png", "pr.png"] {
        assert!(d.join("out").join(f).is_file(), "{f}");
    }
    assert!(!d.join("out/recall_vs_iou.png").exists());
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn constant_map() {
    // Every pixel 0.5: the ROC has only (0, 0) (t >= 0.5) and (1, 1) (t < 0.5), so linear
    // interpolation gives the chance diagonal TPR = FPR (no threshold reaches a small FPR
    // with any obstacle pixel; the interpolated value is that of a random mix of the two
    // operating points). One level holds every pixel: AP = precision at recall 1 =
    // 400 / 30400 = 1/76; 95 % TPR only with every free pixel: FPR95 = 1;
    // F1 = 2·400 / (2·400 + 30000) = 2/77.
    let d = temp("const");
    write_dataset(&d.join("ds"));
    write_probs(&d.join("pred"), |_, _| 32768);
    let m = eval_ok(&d.join("ds"), &d.join("pred"), &d.join("out"));
    for (got, want) in tpr(&m).into_iter().zip([0.005, 0.01, 0.015, 0.02]) {
        assert!((got - want).abs() < 1e-12, "{got} vs {want}");
    }
    close(&m["ap"], 1.0 / 76.0);
    close(&m["fpr95"], 1.0);
    close(&m["best_f1"], 2.0 / 77.0);
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn known_noise() {
    // Obstacle pixels at 39321/65535 = 0.6 exactly. Free pixels: the first 150 (0.5 % of
    // 30000) at 58982 (0.90001), the next 300 (1 %) at 39300 (0.59968, between 0.595 and
    // 0.6), all others 0. Ignored pixels at 1 must not matter.
    // ROC (P > t): t >= 0.905 → (FPR 0, TPR 0); 0.6 <= t <= 0.9 → (0.005, 0), the obstacle
    // value is not above 0.6; t <= 0.595 → (0.015, 1).
    // TPR @ 0.005: point exactly there, TPR 0. @ 0.01: halfway between (0.005, 0) and
    // (0.015, 1) → 0.5. @ 0.015: 1. @ 0.02: 1.
    // AP (P >= level): the level 0.6 brings recall 1 at precision 400 / (400 + 150) = 8/11.
    // FPR95: 150 / 30000 = 0.005. Best F1: 2·400 / (800 + 150) = 16/19 at P >= 0.6.
    let d = temp("noise");
    write_dataset(&d.join("ds"));
    write_probs(&d.join("pred"), |label, k| match label {
        0 => 65535,
        1 if k < 150 => 58982,
        1 if k < 450 => 39300,
        1 => 0,
        _ => 39321,
    });
    let m = eval_ok(&d.join("ds"), &d.join("pred"), &d.join("out"));
    assert_eq!(tpr(&m), [0.0, 0.5, 1.0, 1.0]);
    close(&m["ap"], 8.0 / 11.0);
    close(&m["fpr95"], 0.005);
    close(&m["best_f1"], 16.0 / 19.0);
    close(&m["best_f1_threshold"], 0.6);
    let roc = &m["roc"];
    assert_eq!(
        (roc[120]["tp"].as_u64(), roc[120]["fp"].as_u64()),
        (Some(0), Some(150))
    );
    assert_eq!(
        (roc[119]["tp"].as_u64(), roc[119]["fp"].as_u64()),
        (Some(400), Some(450))
    );
    let _ = std::fs::remove_dir_all(&d);
}

fn write_boxes(pred: &Path) {
    // Frame A: a decoy, then IoU 160/200 = 0.8 with near, then 60/100 = 0.6 with mid.
    // Frame B: IoU 50/100 = 0.5 with far (the score is ignored: array order is the rank).
    std::fs::write(
        pred.join(format!("{A}_boxes.json")),
        "[[0, 40, 5, 5, 0.9], [8, 100, 10, 16, 0.8], [30, 150, 6, 10, 0.7]]",
    )
    .unwrap();
    std::fs::write(
        pred.join(format!("{B}_boxes.json")),
        "[[20, 200, 10, 5, 0.1]]",
    )
    .unwrap();
}

#[test]
fn boxes_with_known_iou() {
    // Best IoUs: near 0.8, mid 0.6, far 0.5 (>= τ counts). Recall at 1000 by τ 0.5..0.95:
    // 3/3, 2/3, 2/3, 1/3, 1/3, 1/3, 1/3, 0, 0, 0; AR = 11/30. At τ 0.7: n = 1 → 0 (decoy
    // first), n >= 2 → 1/3. AR vs n: 1/30 (n = 1), 8/30 (n = 2), 11/30 (n >= 5).
    // Bands: near AR 7/10, mid 3/10, far 1/10.
    let d = temp("boxes");
    write_dataset(&d.join("ds"));
    write_probs(&d.join("pred"), ground_truth_probs);
    write_boxes(&d.join("pred"));
    let m = eval_ok(&d.join("ds"), &d.join("pred"), &d.join("out"));
    let r = &m["recall_at_1000"];
    let want = [3, 2, 2, 1, 1, 1, 1, 0, 0, 0];
    let keys = [
        "0.5", "0.55", "0.6", "0.65", "0.7", "0.75", "0.8", "0.85", "0.9", "0.95",
    ];
    for (k, w) in keys.iter().zip(want) {
        close(&r[*k], w as f64 / 3.0);
    }
    close(&m["average_recall"], 11.0 / 30.0);
    let rn = m["recall_vs_n"]["recall"].as_array().unwrap();
    close(&rn[0], 0.0);
    close(&rn[1], 1.0 / 3.0);
    close(&rn[9], 1.0 / 3.0);
    assert_eq!(m["recall_vs_n"]["n"][9], 1000);
    let arn = m["average_recall_vs_n"]["average_recall"]
        .as_array()
        .unwrap();
    close(&arn[0], 1.0 / 30.0);
    close(&arn[1], 8.0 / 30.0);
    close(&arn[2], 11.0 / 30.0);
    let bands = &m["distance_bands"];
    close(&bands["near"]["average_recall"], 0.7);
    close(&bands["mid"]["average_recall"], 0.3);
    close(&bands["far"]["average_recall"], 0.1);
    close(&bands["near"]["recall_at_1000"]["0.8"], 1.0);
    close(&bands["mid"]["recall_at_1000"]["0.65"], 0.0);
    close(&bands["far"]["recall_at_1000"]["0.5"], 1.0);
    for f in [
        "recall_vs_iou.png",
        "recall_vs_n.png",
        "average_recall_vs_n.png",
    ] {
        assert!(d.join("out").join(f).is_file(), "{f}");
    }
    let md = std::fs::read_to_string(d.join("out/metrics.md")).unwrap();
    assert!(md.contains("| all | 3 | 1.0000 | 0.6667 |"), "{md}");

    // Same result with one thread as with several.
    let one = Command::new(env!("CARGO_BIN_EXE_tod"))
        .env("RAYON_NUM_THREADS", "1")
        .args(["eval", "--force", "--dataset"])
        .arg(d.join("ds"))
        .arg("--predictions")
        .arg(d.join("pred"))
        .arg("--out")
        .arg(d.join("out1"))
        .output()
        .unwrap();
    assert!(one.status.success());
    assert_eq!(
        std::fs::read(d.join("out/metrics.json")).unwrap(),
        std::fs::read(d.join("out1/metrics.json")).unwrap()
    );
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn bad_inputs_give_errors_that_name_the_file() {
    let d = temp("bad");
    let (ds, pred, out) = (d.join("ds"), d.join("pred"), d.join("out"));
    write_dataset(&ds);
    write_probs(&pred, ground_truth_probs);
    let prob_b = pred.join(format!("{B}_prob.png"));

    // Missing probability map: says how many and which.
    std::fs::remove_file(&prob_b).unwrap();
    let e = eval_err(&ds, &pred, &out);
    assert!(
        e.contains("1 of 2") && e.contains(&format!("{B}_prob.png")),
        "{e}"
    );
    // Missing predictions folder.
    let e = eval_err(&ds, &d.join("nothing"), &out);
    assert!(e.contains("nothing") && e.contains("not found"), "{e}");

    // 8-bit probability map.
    GrayImage::new(W, H).save(&prob_b).unwrap();
    let e = eval_err(&ds, &pred, &out);
    assert!(
        e.contains(&format!("{B}_prob.png")) && e.contains("8-bit"),
        "{e}"
    );
    // Wrong size.
    Gray16::new(W, H / 2).save(&prob_b).unwrap();
    let e = eval_err(&ds, &pred, &d.join("out2"));
    assert!(
        e.contains(&format!("{B}_prob.png")) && e.contains("64x128"),
        "{e}"
    );
    // Corrupt PNG.
    std::fs::write(&prob_b, b"\x89PNG\r\n\x1a\nnot really").unwrap();
    let e = eval_err(&ds, &pred, &d.join("out3"));
    assert!(
        e.contains(&format!("{B}_prob.png")) && e.contains("corrupt"),
        "{e}"
    );
    write_probs(&pred, ground_truth_probs);

    // Boxes for one frame only; then malformed boxes.
    write_boxes(&pred);
    let boxes_b = pred.join(format!("{B}_boxes.json"));
    std::fs::remove_file(&boxes_b).unwrap();
    let e = eval_err(&ds, &pred, &d.join("out4"));
    assert!(
        e.contains("1 of 2") && e.contains(&format!("{B}_boxes.json")),
        "{e}"
    );
    std::fs::write(&boxes_b, "[[1, 2, 3]]").unwrap();
    let e = eval_err(&ds, &pred, &d.join("out5"));
    assert!(
        e.contains(&format!("{B}_boxes.json")) && e.contains("expected 5"),
        "{e}"
    );
    std::fs::write(&boxes_b, "{\"boxes\": 1}").unwrap();
    let e = eval_err(&ds, &pred, &d.join("out6"));
    assert!(
        e.contains(&format!("{B}_boxes.json")) && e.contains("JSON array"),
        "{e}"
    );
    std::fs::remove_file(&boxes_b).unwrap();
    std::fs::remove_file(pred.join(format!("{A}_boxes.json"))).unwrap();

    // Empty dataset folder; missing split.
    std::fs::create_dir_all(d.join("empty")).unwrap();
    let e = eval_err(&d.join("empty"), &pred, &d.join("out7"));
    assert!(e.contains("empty") && e.contains("leftImg8bit"), "{e}");
    std::fs::create_dir_all(d.join("empty/leftImg8bit")).unwrap();
    let e = eval_err(&d.join("empty"), &pred, &d.join("out7"));
    assert!(e.contains("test") && e.contains("not found"), "{e}");
    // Missing ground truth.
    let labels_a = FramePaths::new(&ds, "test", "01_Alpha", A).labels;
    let saved = std::fs::read(&labels_a).unwrap();
    std::fs::remove_file(&labels_a).unwrap();
    let e = eval_err(&ds, &pred, &d.join("out8"));
    assert!(e.contains("labelIds.png") && e.contains("not found"), "{e}");
    std::fs::write(&labels_a, saved).unwrap();

    // A non-empty report folder needs --force.
    std::fs::create_dir_all(&out).unwrap();
    std::fs::write(out.join("keep.txt"), b"x").unwrap();
    let e = eval_err(&ds, &pred, &out);
    assert!(e.contains("not empty") && e.contains("--force"), "{e}");
    let o = Command::new(env!("CARGO_BIN_EXE_tod"))
        .args(["eval", "--force", "--dataset"])
        .arg(&ds)
        .arg("--predictions")
        .arg(&pred)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(out.join("metrics.json").is_file() && out.join("keep.txt").is_file());
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains("TPR @ FPR 0.5 %"), "{stdout}");
    let _ = std::fs::remove_dir_all(&d);
}
