//! `tod eval --baseline` and `tod golden` end to end with the real binary.
//!
//! Small cases: a 256x128 synthetic test set (3 frames, seed 3) with hand-made predictions
//! derived from its ground truth: "good" (probability 0.8 on obstacle pixels, 0.1 elsewhere,
//! the ground-truth boxes ranked first) and "worse" (0.3 on obstacles, a 0.6 false-positive
//! band, boxes shifted by their width so no IoU reaches 0.5). The large case runs the shipped
//! bundle and a copy with an inverted regressor on two 2048x1024 frames.

use image::{ImageBuffer, Luma};
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use tod_host::dataset::laf::{self, Dataset};

type Gray16 = ImageBuffer<Luma<u16>, Vec<u16>>;

fn tod(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_tod"))
        .args(args)
        .current_dir(root())
        .output()
        .expect("run tod")
}

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn temp(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("tod-regression-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

fn ok(o: &Output) {
    assert!(
        o.status.success(),
        "tod failed:\n{}\n{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
}

fn synth(dir: &Path, seed: &str) -> PathBuf {
    let data = dir.join(format!("data{seed}"));
    ok(&tod(&[
        "synth",
        "--out",
        s(&data),
        "--test",
        "3",
        "--seed",
        seed,
        "--width",
        "256",
        "--height",
        "128",
    ]));
    data
}

/// Writes hand-made predictions of every test frame of `data` into `out`.
fn predictions(data: &Path, out: &Path, worse: bool) {
    std::fs::create_dir_all(out).unwrap();
    let ds = Dataset::open(data).unwrap();
    for f in ds.frames("test").unwrap() {
        let gt = laf::load_ground_truth(&f).unwrap();
        let (w, h) = gt.labels.dimensions();
        let prob = Gray16::from_fn(w, h, |x, y| {
            let l = gt.labels.get_pixel(x, y).0[0];
            let p = match (l >= 2, worse) {
                (true, false) => 0.8,
                (true, true) => 0.3,
                (false, true) if (40..60).contains(&y) => 0.6,
                _ => 0.1,
            };
            Luma([(p * 65535.0f64).round() as u16])
        });
        prob.save(out.join(format!("{}_prob.png", f.name))).unwrap();
        let mut boxes: Vec<[f64; 5]> = gt
            .obstacles
            .iter()
            .map(|o| {
                let b = o.bbox;
                let dx = if worse { b.w as f64 } else { 0.0 };
                [b.x as f64 + dx, b.y as f64, b.w as f64, b.h as f64, 0.9]
            })
            .collect();
        boxes.push([0.0, 0.0, 10.0, 10.0, 0.1]);
        std::fs::write(
            out.join(format!("{}_boxes.json", f.name)),
            serde_json::to_string(&boxes).unwrap(),
        )
        .unwrap();
    }
}

fn eval(data: &Path, pred: &Path, out: &Path, extra: &[&str]) -> Output {
    let mut a = vec![
        "eval",
        "--dataset",
        s(data),
        "--predictions",
        s(pred),
        "--out",
        s(out),
    ];
    a.extend_from_slice(extra);
    tod(&a)
}

fn json(p: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
}

#[test]
fn a_baseline_passes_itself_and_a_worse_run_fails_with_the_table() {
    let d = temp("cmp");
    let data = synth(&d, "3");
    let (good, worse) = (d.join("good"), d.join("worse"));
    predictions(&data, &good, false);
    predictions(&data, &worse, true);
    let base = d.join("base");
    ok(&eval(&data, &good, &base, &[]));
    let m = json(&base.join("metrics.json"));
    // The existing keys are untouched; the regression sections are added.
    for k in [
        "format_version",
        "tpr_at_fpr",
        "ap",
        "fpr95",
        "recall_at_1000",
        "distance_bands",
    ] {
        assert!(m.get(k).is_some(), "{k}");
    }
    assert_eq!(m["per_frame"].as_array().unwrap().len(), 3);
    assert!(base.join("thumbs").is_dir());
    let bfile = base.join("metrics.json");

    let same = eval(&data, &good, &d.join("same"), &["--baseline", s(&bfile)]);
    ok(&same);
    let out = String::from_utf8_lossy(&same.stdout);
    assert!(out.contains("**PASSED"), "{out}");
    assert!(out.contains("| ap | higher |"), "{out}");
    let c = json(&d.join("same/comparison.json"));
    assert_eq!(c["passed"], Value::Bool(true));
    // Nothing changed: no side-by-side overlays.
    assert!(!d.join("same/frames").exists());

    let bad = eval(&data, &worse, &d.join("bad"), &["--baseline", s(&bfile)]);
    assert_eq!(bad.status.code(), Some(1));
    let err = String::from_utf8_lossy(&bad.stderr);
    assert!(err.contains("FAILED"), "{err}");
    let md = std::fs::read_to_string(d.join("bad/comparison.md")).unwrap();
    for row in [
        "| ap | higher |",
        "| fpr95 | lower |",
        "| recall_at_1000.0.5 | higher | 1.0000 | 0.0000 | -1.0000 |",
    ] {
        assert!(md.contains(row), "{row} in\n{md}");
    }
    assert!(md.contains("**WORSE**"));
    let c = json(&d.join("bad/comparison.json"));
    assert_eq!(c["passed"], Value::Bool(false));
    // Per-frame view: every frame with obstacles changed; overlays are two thumbnails wide.
    let frames = c["frames"].as_array().unwrap();
    let shown: Vec<&str> = frames
        .iter()
        .filter_map(|f| f["overlay"].as_str())
        .collect();
    assert!(!shown.is_empty());
    for rel in shown {
        let img = image::open(d.join("bad").join(rel)).unwrap();
        assert_eq!((img.width(), img.height()), (2 * 64 + 6, 32), "{rel}");
    }

    // Tolerances: a file that allows everything passes; a typo is an error.
    let tol = d.join("tol.toml");
    std::fs::write(&tol, "default = 1.0\n").unwrap();
    ok(&eval(
        &data,
        &worse,
        &d.join("lenient"),
        &["--baseline", s(&bfile), "--tolerances", s(&tol)],
    ));
    ok(&eval(
        &data,
        &worse,
        &d.join("lenient2"),
        &["--baseline", s(&bfile), "--tolerance", "1"],
    ));
    std::fs::write(&tol, "[tolerance]\n\"apx\" = 0.5\n").unwrap();
    let typo = eval(
        &data,
        &good,
        &d.join("typo"),
        &["--baseline", s(&bfile), "--tolerances", s(&tol)],
    );
    assert_eq!(typo.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&typo.stderr).contains("apx"));
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn unlike_baselines_are_refused_or_warned_about() {
    let d = temp("unlike");
    let data = synth(&d, "3");
    let good = d.join("good");
    predictions(&data, &good, false);
    let bundle_a = root().join("models/edges-bsds-small.todm");
    let bundle_b = root().join("models/tod-default.todm");
    let base = d.join("base");
    ok(&eval(
        &data,
        &good,
        &base,
        &["--bundle", s(&bundle_a), "--benchmark", "b1"],
    ));
    let bfile = base.join("metrics.json");
    let err = |o: &Output| {
        assert_eq!(o.status.code(), Some(1));
        String::from_utf8_lossy(&o.stderr).to_string()
    };

    // Another bundle: an error naming both digests; with --allow-other-bundle a warning.
    let e = err(&eval(
        &data,
        &good,
        &d.join("o1"),
        &[
            "--baseline",
            s(&bfile),
            "--bundle",
            s(&bundle_b),
            "--benchmark",
            "b1",
        ],
    ));
    assert!(
        e.contains("bundle: baseline from") && e.contains("SHA-256"),
        "{e}"
    );
    let o = eval(
        &data,
        &good,
        &d.join("o2"),
        &[
            "--baseline",
            s(&bfile),
            "--bundle",
            s(&bundle_b),
            "--benchmark",
            "b1",
            "--allow-other-bundle",
        ],
    );
    ok(&o);
    assert!(String::from_utf8_lossy(&o.stdout).contains("- warning: bundle"));
    // No bundle given although the baseline names one.
    let e = err(&eval(
        &data,
        &good,
        &d.join("o3"),
        &["--baseline", s(&bfile), "--benchmark", "b1"],
    ));
    assert!(e.contains("pass --bundle"), "{e}");
    // Another benchmark name.
    let e = err(&eval(
        &data,
        &good,
        &d.join("o4"),
        &[
            "--baseline",
            s(&bfile),
            "--bundle",
            s(&bundle_a),
            "--benchmark",
            "b2",
        ],
    ));
    assert!(e.contains("benchmark: baseline Some(\"b1\")"), "{e}");
    // Another seed: same frame names, other images and labels.
    let other = synth(&d, "4");
    let pred4 = d.join("pred4");
    predictions(&other, &pred4, false);
    let e = err(&eval(
        &other,
        &pred4,
        &d.join("o5"),
        &[
            "--baseline",
            s(&bfile),
            "--bundle",
            s(&bundle_a),
            "--benchmark",
            "b1",
        ],
    ));
    assert!(
        e.contains("benchmark frames differ") && e.contains("image CRC"),
        "{e}"
    );
    // A newer format version, and a file that is not a metrics.json.
    let mut m = json(&bfile);
    m["format_version"] = Value::from(99);
    let newer = d.join("newer.json");
    std::fs::write(&newer, m.to_string()).unwrap();
    let e = err(&eval(
        &data,
        &good,
        &d.join("o6"),
        &["--baseline", s(&newer), "--bundle", s(&bundle_a)],
    ));
    assert!(e.contains("format_version 99 is newer"), "{e}");
    let junk = d.join("junk.json");
    std::fs::write(&junk, "{\"ap\": 1}").unwrap();
    let e = err(&eval(
        &data,
        &good,
        &d.join("o7"),
        &["--baseline", s(&junk)],
    ));
    assert!(e.contains("not a metrics.json"), "{e}");
    // Another metric set: the baseline lacks best_f1 → warning; has a metric this run lacks → fails.
    let mut m = json(&bfile);
    m.as_object_mut().unwrap().remove("best_f1");
    m["tpr_at_fpr"]["0.05"] = Value::from(0.5);
    let fewer = d.join("fewer.json");
    std::fs::write(&fewer, m.to_string()).unwrap();
    let o = eval(
        &data,
        &good,
        &d.join("o8"),
        &[
            "--baseline",
            s(&fewer),
            "--bundle",
            s(&bundle_a),
            "--benchmark",
            "b1",
        ],
    );
    let e = err(&o);
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(
        out.contains("only in this run (not compared): best_f1"),
        "{out}"
    );
    assert!(
        out.contains("only in the baseline (counted as missing): tpr_at_fpr.0.05"),
        "{out}"
    );
    assert!(e.contains("tpr_at_fpr.0.05"), "{e}");
    let _ = std::fs::remove_dir_all(&d);
}

/// The shipped bundle against a copy whose regressor has every tree's leaves inverted, on
/// two 2048x1024 frames: the check fails and draws the changed frames.
#[test]
fn a_perturbed_regressor_is_caught() {
    let d = temp("perturbed");
    let data = d.join("data");
    ok(&tod(&[
        "synth",
        "--out",
        s(&data),
        "--test",
        "2",
        "--seed",
        "2026",
    ]));
    let shipped = root().join("models/tod-default.todm");
    let bytes = std::fs::read(&shipped).unwrap();
    let bad = tod_host::regression::perturb::regressor(&bytes, 1).unwrap();
    let bad_file = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("perturbed-regressor.todm");
    std::fs::write(&bad_file, &bad).unwrap();
    for (model, out) in [(&shipped, "p0"), (&bad_file, "p1")] {
        ok(&tod(&[
            "detect",
            "--model",
            s(model),
            "--input",
            s(&data),
            "--out",
            s(&d.join(out)),
        ]));
    }
    ok(&eval(
        &data,
        &d.join("p0"),
        &d.join("base"),
        &["--bundle", s(&shipped)],
    ));
    let o = eval(
        &data,
        &d.join("p1"),
        &d.join("now"),
        &[
            "--baseline",
            s(&d.join("base/metrics.json")),
            "--bundle",
            s(&bad_file),
            "--allow-other-bundle",
        ],
    );
    assert_eq!(
        o.status.code(),
        Some(1),
        "{}",
        String::from_utf8_lossy(&o.stdout)
    );
    let c = json(&d.join("now/comparison.json"));
    assert_eq!(c["passed"], Value::Bool(false));
    assert!(c["frames"]
        .as_array()
        .unwrap()
        .iter()
        .any(|f| f["overlay"].is_string()));
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn golden_check_names_the_first_stage_that_differs() {
    let d = temp("golden");
    let file = d.join("g.txt");
    // A missing file is an error, not a pass.
    let o = tod(&["golden", "--file", s(&file)]);
    assert_eq!(o.status.code(), Some(1));
    ok(&tod(&["golden", "--update", "--file", s(&file)]));
    ok(&tod(&["golden", "--file", s(&file)]));
    // Corrupt one stage's CRC: the check names it.
    let text = std::fs::read_to_string(&file).unwrap();
    let line = text
        .lines()
        .find(|l| l.starts_with("detect.fused.1 "))
        .unwrap()
        .to_string();
    let crc = line.split_whitespace().nth(1).unwrap();
    let flipped = if crc == "0x00000000" {
        "0x00000001"
    } else {
        "0x00000000"
    };
    std::fs::write(&file, text.replace(&line, &line.replace(crc, flipped))).unwrap();
    let o = tod(&["golden", "--file", s(&file)]);
    assert_eq!(o.status.code(), Some(1));
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(
        e.contains("first stage that differs: detect.fused.1"),
        "{e}"
    );
    // --update says which stage it rewrote.
    let o = tod(&["golden", "--update", "--file", s(&file)]);
    ok(&o);
    assert!(String::from_utf8_lossy(&o.stdout).contains("1 of 47 vectors changed"));
    let _ = std::fs::remove_dir_all(&d);
}
