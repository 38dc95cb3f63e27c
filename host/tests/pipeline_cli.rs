//! The whole pipeline through the command line on a small synthetic dataset (512x256, so it
//! runs in seconds): `tod train` makes a complete bundle deterministically whatever the
//! thread count, `tod detect` writes the files `tod eval` reads, the probability map has a
//! background that is not one tie, precomputed proposals are scored, and bad input is a
//! clear error naming the cause.

use image::GenericImageView;
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::OnceLock;
use tod_core::bundle::Bundle;

const EDGES: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../models/edges-bsds-small.todm"
);

fn run(args: &[&str], threads: Option<&str>) -> Output {
    let mut c = Command::new(env!("CARGO_BIN_EXE_tod"));
    c.args(args);
    if let Some(t) = threads {
        c.env("RAYON_NUM_THREADS", t);
    }
    c.output().expect("run tod")
}

fn tod(args: &[&str]) -> String {
    let out = run(args, None);
    assert!(
        out.status.success(),
        "tod {args:?} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).to_string()
}

fn fails(args: &[&str]) -> String {
    let out = run(args, None);
    assert!(!out.status.success(), "tod {args:?} should fail");
    String::from_utf8_lossy(&out.stderr).to_string()
}

fn temp(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("tod-pipeline-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// The dataset and one trained bundle, shared by the tests of this file.
fn fixture() -> &'static (PathBuf, PathBuf) {
    static F: OnceLock<(PathBuf, PathBuf)> = OnceLock::new();
    F.get_or_init(|| {
        let data = temp("data");
        tod(&[
            "synth",
            "--out",
            s(&data),
            "--train",
            "10",
            "--test",
            "3",
            "--seed",
            "5",
            "--width",
            "512",
            "--height",
            "256",
        ]);
        let bundle = temp("bundle").with_extension("todm");
        tod(&[
            "train",
            "--dataset",
            s(&data),
            "--out",
            s(&bundle),
            "--edges",
            EDGES,
            "--layers",
            "2",
            "--trees",
            "6",
        ]);
        (data, bundle)
    })
}

#[test]
fn training_is_deterministic_across_thread_counts() {
    let (data, bundle) = fixture();
    let again = temp("again").with_extension("todm");
    let out = run(
        &[
            "train",
            "--dataset",
            s(data),
            "--out",
            s(&again),
            "--edges",
            EDGES,
            "--layers",
            "2",
            "--trees",
            "6",
        ],
        Some("1"),
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(
        std::fs::read(bundle).unwrap(),
        std::fs::read(&again).unwrap(),
        "bundle bytes differ between the default thread count and one thread"
    );
}

#[test]
fn detect_writes_what_eval_reads_and_the_map_has_a_background() {
    let (data, bundle) = fixture();
    let det = temp("det");
    tod(&[
        "detect",
        "--model",
        s(bundle),
        "--input",
        s(data),
        "--split",
        "test",
        "--out",
        s(&det),
    ]);
    let log: Value =
        serde_json::from_slice(&std::fs::read(det.join("detect.json")).unwrap()).unwrap();
    let frames = log.as_array().unwrap();
    assert_eq!(frames.len(), 3);
    for f in frames {
        let name = f["frame"].as_str().unwrap();
        let prob = image::open(det.join(format!("{name}_prob.png"))).unwrap();
        assert_eq!(prob.dimensions(), (512, 256));
        let prob = prob.to_luma16();
        let boxes: Vec<Vec<f64>> =
            serde_json::from_slice(&std::fs::read(det.join(format!("{name}_boxes.json"))).unwrap())
                .unwrap();
        assert_eq!(boxes.len() as u64, f["detections"].as_u64().unwrap());
        for w in boxes.windows(2) {
            assert!(w[0][4] >= w[1][4], "{name}: boxes not ranked by score");
        }
        for b in &boxes {
            assert!(b[0] + b[2] <= 512.0 && b[1] + b[3] <= 256.0 && b[2] >= 1.0 && b[3] >= 1.0);
        }
        // The background (pixels no ranked box covers) is graded, not one tie.
        let covered = |x: u32, y: u32| {
            boxes.iter().any(|b| {
                let (x, y) = (x as f64, y as f64);
                x >= b[0] && x < b[0] + b[2] && y >= b[1] && y < b[1] + b[3]
            })
        };
        let mut levels: Vec<u16> = prob
            .enumerate_pixels()
            .filter(|(x, y, _)| !covered(*x, *y))
            .map(|(_, _, p)| p.0[0])
            .collect();
        levels.sort_unstable();
        levels.dedup();
        assert!(
            levels.len() > 16,
            "{name}: background has only {} levels",
            levels.len()
        );
        assert!(det.join(format!("{name}_overlay.png")).is_file());
    }
    let report = temp("eval");
    tod(&[
        "eval",
        "--dataset",
        s(data),
        "--split",
        "test",
        "--predictions",
        s(&det),
        "--out",
        s(&report),
    ]);
    let m: Value =
        serde_json::from_slice(&std::fs::read(report.join("metrics.json")).unwrap()).unwrap();
    assert_eq!(m["frames"].as_u64(), Some(3));
    assert!(m["ap"].as_f64().is_some() && m["recall_at_1000"]["0.5"].as_f64().is_some());
    // A second run into the same folder is refused without --force.
    let e = fails(&[
        "detect",
        "--model",
        s(bundle),
        "--input",
        s(data),
        "--out",
        s(&det),
    ]);
    assert!(e.contains("--force"), "{e}");
}

#[test]
fn precomputed_proposals_are_scored() {
    let (data, bundle) = fixture();
    let frame = std::fs::read_dir(data.join("leftImg8bit/test"))
        .unwrap()
        .flat_map(|d| std::fs::read_dir(d.unwrap().path()).unwrap())
        .map(|e| e.unwrap().path())
        .find(|p| p.to_string_lossy().ends_with("_leftImg8bit.png"))
        .unwrap();
    let props = temp("props").with_extension("json");
    std::fs::write(
        &props,
        "[[10, 100, 40, 30], [200, 120, 16, 12, 0.5], [0, 0, 512, 256]]",
    )
    .unwrap();
    let det = temp("det-props");
    tod(&[
        "detect",
        "--model",
        s(bundle),
        "--input",
        s(&frame),
        "--out",
        s(&det),
        "--proposals",
        s(&props),
    ]);
    let log: Value =
        serde_json::from_slice(&std::fs::read(det.join("detect.json")).unwrap()).unwrap();
    assert_eq!(log[0]["proposals"].as_u64(), Some(3));
    let bad = temp("bad-props").with_extension("json");
    std::fs::write(&bad, "[[500, 0, 40, 30]]").unwrap();
    let e = fails(&[
        "detect",
        "--model",
        s(bundle),
        "--input",
        s(&frame),
        "--out",
        s(&temp("det-bad")),
        "--proposals",
        s(&bad),
    ]);
    assert!(e.contains("outside the 512x256 frame"), "{e}");
}

#[test]
fn bad_input_names_the_cause() {
    let (data, bundle) = fixture();
    // A frame of another size.
    let big = temp("big").with_extension("png");
    image::RgbImage::new(640, 256).save(&big).unwrap();
    let e = fails(&[
        "detect",
        "--model",
        s(bundle),
        "--input",
        s(&big),
        "--out",
        s(&temp("d1")),
    ]);
    assert!(e.contains("640x256") && e.contains("512x256"), "{e}");
    // A bundle without the pipeline's sections (the edge-only bundle).
    let e = fails(&[
        "detect",
        "--model",
        EDGES,
        "--input",
        s(&big),
        "--out",
        s(&temp("d2")),
    ]);
    assert!(e.contains("CONF"), "{e}");
    // A truncated bundle.
    let cut = temp("cut").with_extension("todm");
    let bytes = std::fs::read(bundle).unwrap();
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let e = fails(&[
        "detect",
        "--model",
        s(&cut),
        "--input",
        s(&big),
        "--out",
        s(&temp("d3")),
    ]);
    assert!(e.contains(s(&cut)), "{e}");
    // An empty dataset folder.
    let empty = temp("empty");
    std::fs::create_dir_all(empty.join("leftImg8bit/train")).unwrap();
    let e = fails(&[
        "train",
        "--dataset",
        s(&empty),
        "--out",
        s(&temp("b").with_extension("todm")),
    ]);
    assert!(e.contains("no frame"), "{e}");
    // A split with frames but no obstacle.
    let e = fails(&[
        "train",
        "--dataset",
        s(data),
        "--split",
        "nosuch",
        "--out",
        s(&temp("b2").with_extension("todm")),
    ]);
    assert!(e.contains("split folder not found"), "{e}");
    // An existing bundle is not overwritten.
    let e = fails(&[
        "train",
        "--dataset",
        s(data),
        "--out",
        s(bundle),
        "--edges",
        EDGES,
    ]);
    assert!(e.contains("--force"), "{e}");
}

/// Retrains the fixture's bundle on its test split with `--geometry` (3 trees, `extra`
/// flags added); returns the fixture's bundle and the new one, as bytes.
fn retrain_on_geometry(tag: &str, extra: &[&str]) -> (Vec<u8>, Vec<u8>) {
    let (data, bundle) = fixture();
    let out = temp(tag).with_extension("todm");
    let mut args = vec![
        "train",
        "--dataset",
        s(data),
        "--split",
        "test",
        "--out",
        s(&out),
        "--edges",
        EDGES,
        "--geometry",
        s(bundle),
        "--trees",
        "3",
    ];
    args.extend_from_slice(extra);
    tod(&args);
    (std::fs::read(bundle).unwrap(), std::fs::read(&out).unwrap())
}

#[test]
fn geometry_is_copied_from_a_bundle() {
    let (data, _) = fixture();
    let (a, b) = retrain_on_geometry("geo", &[]);
    let (a, b) = (Bundle::parse(&a).unwrap(), Bundle::parse(&b).unwrap());
    for tag in [*b"CONF", *b"SPRI", *b"EDGF"] {
        assert_eq!(a.section(tag).unwrap(), b.section(tag).unwrap(), "{tag:?}");
    }
    // The classifier and the regressor were trained anew (3 trees, on other frames).
    assert_ne!(a.section(*b"RFRG").unwrap(), b.section(*b"RFRG").unwrap());
    assert!(b.section(*b"OCCL").is_ok());
    // A bundle for another frame size, or one without the pipeline's sections, is refused.
    let e = fails(&[
        "train",
        "--dataset",
        s(data),
        "--out",
        s(&temp("geo2").with_extension("todm")),
        "--edges",
        EDGES,
        "--geometry",
        concat!(env!("CARGO_MANIFEST_DIR"), "/../models/tod-default.todm"),
    ]);
    assert!(
        e.contains("2048x1024") && e.contains("512x256") && e.contains("tod-default.todm"),
        "{e}"
    );
    let e = fails(&[
        "train",
        "--dataset",
        s(data),
        "--out",
        s(&temp("geo3").with_extension("todm")),
        "--edges",
        EDGES,
        "--geometry",
        EDGES,
    ]);
    assert!(e.contains("CONF") && e.contains(EDGES), "{e}");
}

#[test]
fn fused_floor_may_be_added_to_a_copied_geometry() {
    let (a, b) = retrain_on_geometry("geo-floor", &["--fused-floor"]);
    let (a, b) = (Bundle::parse(&a).unwrap(), Bundle::parse(&b).unwrap());
    let (ca, cb) = (a.section(*b"CONF").unwrap(), b.section(*b"CONF").unwrap());
    // Only the flag byte differs, by the floor's bit; the size prior is the same.
    assert_eq!(ca.len(), cb.len());
    assert_eq!(ca[22] & tod_core::config::FLAG_FUSED_FLOOR, 0);
    for (i, (x, y)) in ca.iter().zip(cb).enumerate() {
        if i == 22 {
            assert_eq!(*y, *x | tod_core::config::FLAG_FUSED_FLOOR);
        } else {
            assert_eq!(x, y, "CONF byte {i}");
        }
    }
    assert_eq!(a.section(*b"SPRI").unwrap(), b.section(*b"SPRI").unwrap());
    let conf = tod_core::config::PipelineConfig::parse(cb).unwrap();
    assert!(conf.fused_floor && !conf.plain_edges);
}
