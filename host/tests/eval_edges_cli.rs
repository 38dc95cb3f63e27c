//! `tod eval-edges` and `tod edges-baseline` run as a user would, on a tiny BSDS-like folder
//! written to a temporary directory.

use image::{GrayImage, ImageBuffer, Luma, RgbImage};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

const W: u32 = 24;
const H: u32 = 16;

fn tod(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_tod"))
        .args(args)
        .output()
        .expect("run tod")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn temp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("tod-eval-edges-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// The boundary of image `i`: a vertical line at column 4 + 5 i plus a horizontal line at
/// row 8.
fn boundary(i: u32) -> GrayImage {
    GrayImage::from_fn(W, H, |x, y| {
        Luma([if x == 4 + 5 * i || y == 8 { 255 } else { 0 }])
    })
}

/// Three images, two annotators each who drew the same boundary.
fn tiny_bsds(root: &Path) -> Vec<String> {
    let ids: Vec<String> = (0..3).map(|i| format!("10{i}")).collect();
    for d in ["images", "boundaries", "segmentation"] {
        std::fs::create_dir_all(root.join(d).join("test")).unwrap();
    }
    for (i, id) in ids.iter().enumerate() {
        let b = boundary(i as u32);
        RgbImage::from_fn(W, H, |x, y| image::Rgb([(x * 10) as u8, (y * 10) as u8, 0]))
            .save(root.join("images/test").join(format!("{id}.jpg")))
            .unwrap();
        for k in 0..2 {
            b.save(root.join("boundaries/test").join(format!("{id}_{k}.png")))
                .unwrap();
            ImageBuffer::<Luma<u16>, Vec<u16>>::from_pixel(W, H, Luma([1]))
                .save(root.join("segmentation/test").join(format!("{id}_{k}.png")))
                .unwrap();
        }
    }
    ids
}

fn report(dir: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("edges.json")).unwrap()).unwrap()
}

fn eval(bsds: &Path, pred: &Path, out: &Path) -> Output {
    tod(&[
        "eval-edges",
        "--bsds",
        bsds.to_str().unwrap(),
        "--predictions",
        pred.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--force",
    ])
}

#[test]
fn perfect_empty_and_human() {
    let dir = temp("ok");
    let bsds = dir.join("bsds");
    let ids = tiny_bsds(&bsds);
    // Prediction = ground truth (8-bit): P = R = F = 1 at every threshold.
    let pred = dir.join("pred");
    std::fs::create_dir_all(&pred).unwrap();
    for (i, id) in ids.iter().enumerate() {
        boundary(i as u32)
            .save(pred.join(format!("{id}.png")))
            .unwrap();
    }
    let out = dir.join("out");
    let o = eval(&bsds, &pred, &out);
    assert!(o.status.success(), "{}", stderr(&o));
    let r = report(&out);
    assert_eq!(r["ods"], 1.0);
    assert_eq!(r["ois"], 1.0);
    // Recall is 1 at all thresholds: one distinct recall, so AP = 0 as in the benchmark.
    assert_eq!(r["ap"], 0.0);
    assert_eq!(
        (r["images"].as_u64(), r["thresholds"].as_u64()),
        (Some(3), Some(99))
    );
    assert_eq!(r["format_version"], 1);
    assert_eq!(r["per_threshold"].as_array().unwrap().len(), 99);
    assert!(out.join("edges.md").is_file() && out.join("pr.png").is_file());
    assert!(String::from_utf8_lossy(&o.stdout).contains("ODS"));

    // Empty predictions (16-bit zeros): nothing detected, P taken as 0, so F = 0.
    for id in &ids {
        ImageBuffer::<Luma<u16>, Vec<u16>>::new(W, H)
            .save(pred.join(format!("{id}.png")))
            .unwrap();
    }
    let o = eval(&bsds, &pred, &out);
    assert!(o.status.success(), "{}", stderr(&o));
    let r = report(&out);
    assert_eq!(
        (r["ods"].as_f64(), r["ois"].as_f64(), r["ap"].as_f64()),
        (Some(0.0), Some(0.0), Some(0.0))
    );
    assert_eq!(r["ods_precision"], 0.0);

    // Human agreement: the two annotators agree exactly.
    let hout = dir.join("human");
    let o = tod(&[
        "eval-edges",
        "--bsds",
        bsds.to_str().unwrap(),
        "--human",
        "--out",
        hout.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let r = report(&hout);
    assert_eq!(
        (r["ods"].as_f64(), r["maps"].as_u64(), r["ap"].is_null()),
        (Some(1.0), Some(6), true)
    );

    // The baseline writes one 16-bit map per image, and they can be scored.
    let base = dir.join("base");
    let o = tod(&[
        "edges-baseline",
        "--bsds",
        bsds.to_str().unwrap(),
        "--out",
        base.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    for id in &ids {
        let img = image::open(base.join(format!("{id}.png"))).unwrap();
        assert_eq!(
            (img.width(), img.height(), img.color()),
            (W, H, image::ColorType::L16)
        );
    }
    let o = eval(&bsds, &base, &dir.join("base-eval"));
    assert!(o.status.success(), "{}", stderr(&o));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn bad_inputs_are_named() {
    let dir = temp("bad");
    let bsds = dir.join("bsds");
    let ids = tiny_bsds(&bsds);
    let pred = dir.join("pred");
    std::fs::create_dir_all(&pred).unwrap();
    let out = dir.join("out");
    boundary(0)
        .save(pred.join(format!("{}.png", ids[0])))
        .unwrap();

    // Two of three predictions missing.
    let o = eval(&bsds, &pred, &out);
    let e = stderr(&o);
    assert!(
        !o.status.success() && e.contains("101.png") && e.contains("2 of 3"),
        "{e}"
    );

    // Wrong size.
    GrayImage::new(W + 1, H).save(pred.join("101.png")).unwrap();
    boundary(2).save(pred.join("102.png")).unwrap();
    let o = eval(&bsds, &pred, &out);
    let e = stderr(&o);
    assert!(
        !o.status.success() && e.contains("101.png") && e.contains("25x16"),
        "{e}"
    );

    // Corrupt PNG.
    std::fs::write(pred.join("101.png"), b"\x89PNG\r\n\x1a\ngarbage").unwrap();
    let o = eval(&bsds, &pred, &out);
    let e = stderr(&o);
    assert!(!o.status.success() && e.contains("101.png"), "{e}");

    // Empty split.
    std::fs::create_dir_all(bsds.join("images/val")).unwrap();
    let o = tod(&[
        "eval-edges",
        "--bsds",
        bsds.to_str().unwrap(),
        "--split",
        "val",
        "--predictions",
        pred.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--force",
    ]);
    let e = stderr(&o);
    assert!(!o.status.success() && e.contains("images/val"), "{e}");

    // --human and --predictions exclude each other; one of them is required.
    let o = tod(&[
        "eval-edges",
        "--bsds",
        bsds.to_str().unwrap(),
        "--human",
        "--predictions",
        pred.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(
        !o.status.success() && stderr(&o).contains("cannot be used with"),
        "{}",
        stderr(&o)
    );
    let o = tod(&[
        "eval-edges",
        "--bsds",
        bsds.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(
        !o.status.success() && stderr(&o).contains("--predictions"),
        "{}",
        stderr(&o)
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

/// One real BSDS500 test image (`TOD_DATA`, default `../shared/data` from the repository
/// root): the agreement of its annotators, which the benchmark puts near 0.8 over the whole
/// test split; per image it varies, so the range is loose. The data must be present: a missing folder fails
/// the test rather than skipping it.
#[test]
fn human_agreement_on_a_real_image() {
    let data = std::env::var("TOD_DATA")
        .map(PathBuf::from)
        .unwrap_or_else(|_| Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/data"));
    let root = data.join("bsds500");
    assert!(
        root.join("images/test/100007.jpg").is_file(),
        "BSDS500 not found at {}: the project's data lives in ../shared/data (set TOD_DATA)",
        root.display()
    );
    // A one-image split made of links to the real files.
    let dir = temp("real");
    for d in ["images", "boundaries", "segmentation"] {
        std::fs::create_dir_all(dir.join(d).join("one")).unwrap();
    }
    let link = |sub: &str, name: &str| {
        std::os::unix::fs::symlink(
            root.join(sub).join("test").join(name),
            dir.join(sub).join("one").join(name),
        )
        .unwrap();
    };
    link("images", "100007.jpg");
    for entry in std::fs::read_dir(root.join("boundaries/test")).unwrap() {
        let name = entry.unwrap().file_name().into_string().unwrap();
        if name.starts_with("100007_") {
            link("boundaries", &name);
        }
    }
    let out = dir.join("out");
    let o = tod(&[
        "eval-edges",
        "--bsds",
        dir.to_str().unwrap(),
        "--split",
        "one",
        "--human",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let f = report(&out)["ods"].as_f64().unwrap();
    assert!((0.6..0.95).contains(&f), "human F of 100007: {f}");
    std::fs::remove_dir_all(&dir).unwrap();
}
