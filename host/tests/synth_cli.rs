//! `tod synth` end to end: the written layout, its formats and label consistency, determinism,
//! split independence and the refusals of bad input.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use tod_host::imageio::{read_gray16, read_gray8, read_rgb8};

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("tod-synth-cli-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn synth(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_tod"))
        .arg("synth")
        .args(args)
        .output()
        .expect("run tod")
}

fn ok(out: &Output) {
    assert!(
        out.status.success(),
        "tod failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
}

fn files(root: &Path) -> Vec<PathBuf> {
    let mut v = Vec::new();
    let mut stack = vec![root.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                v.push(p);
            }
        }
    }
    v.sort();
    v
}

#[test]
fn writes_the_lost_and_found_layout_with_consistent_labels() {
    let out = tmp("layout");
    let preview = out.with_extension("png");
    let o = out.to_str().unwrap();
    let r = synth(&[
        "--out",
        o,
        "--train",
        "5",
        "--test",
        "3",
        "--seed",
        "3",
        "--width",
        "256",
        "--height",
        "128",
        "--preview",
        preview.to_str().unwrap(),
        "--force",
    ]);
    ok(&r);
    let stdout = String::from_utf8_lossy(&r.stdout);
    assert!(
        stdout.contains("8 frames") && stdout.contains("obstacles"),
        "{stdout}"
    );
    let all = files(&out);
    assert_eq!(all.len(), 8 * 4);
    let images: Vec<&PathBuf> = all
        .iter()
        .filter(|p| p.to_str().unwrap().ends_with("_leftImg8bit.png"))
        .collect();
    assert_eq!(images.len(), 8);
    let mut scenes = [BTreeSet::new(), BTreeSet::new()];
    let mut obstacles = 0;
    for img in images {
        let s = img.to_str().unwrap();
        let split = if s.contains("/leftImg8bit/train/") {
            0
        } else {
            1
        };
        let scene = img
            .parent()
            .unwrap()
            .file_name()
            .unwrap()
            .to_str()
            .unwrap()
            .to_string();
        assert!(scene.starts_with(if split == 0 {
            "synth_train_"
        } else {
            "synth_test_"
        }));
        scenes[split].insert(scene);
        let rgb = read_rgb8(img, Some((256, 128))).unwrap();
        assert!(rgb.as_raw().iter().any(|&v| v > 0));
        let base = s
            .replace("/leftImg8bit/", "/gtCoarse/")
            .replace("_leftImg8bit.png", "_gtCoarse_");
        let labels =
            read_gray8(Path::new(&format!("{base}labelIds.png")), Some((256, 128))).unwrap();
        let inst = read_gray16(
            Path::new(&format!("{base}instanceIds.png")),
            Some((256, 128)),
        )
        .unwrap();
        let json: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(format!("{base}polygons.json")).unwrap())
                .unwrap();
        assert_eq!(json["imgWidth"], 256);
        assert_eq!(json["imgHeight"], 128);
        let mut ids_in_map = BTreeSet::new();
        for (l, k) in labels.as_raw().iter().zip(inst.as_raw()) {
            assert!(*l <= 6);
            assert_eq!(*k != 0, *l >= 2);
            if *k != 0 {
                ids_in_map.insert(*k);
            }
        }
        assert!(labels.as_raw().contains(&1), "no free space in {s}");
        let mut ids_in_json = BTreeSet::new();
        for obj in json["objects"].as_array().unwrap() {
            let label = obj["label"].as_str().unwrap();
            let id = obj["instanceId"].as_u64().unwrap() as u16;
            assert!(obj["polygon"].as_array().unwrap().len() >= 3);
            if label == "free" {
                assert_eq!(obj["labelId"], 1);
                assert_eq!(id, 0);
            } else {
                assert!(["crate", "cylinder", "ball", "rock", "toy"].contains(&label));
                assert!(obj["distance_m"].as_f64().unwrap() >= 5.0);
                assert!(obj["height_m"].as_f64().unwrap() > 0.0);
                ids_in_json.insert(id);
            }
        }
        assert_eq!(ids_in_map, ids_in_json, "{s}");
        obstacles += ids_in_map.len();
    }
    assert!(obstacles > 0);
    assert!(scenes[0].is_disjoint(&scenes[1]));
    let sheet = read_rgb8(&preview, None).unwrap();
    assert!(sheet.width() > 256 && sheet.height() > 128);
    std::fs::remove_dir_all(&out).unwrap();
    std::fs::remove_file(&preview).unwrap();
}

#[test]
fn same_seed_same_bytes_and_test_frames_ignore_the_train_count() {
    let a = tmp("det-a");
    let b = tmp("det-b");
    ok(&synth(&[
        "--out",
        a.to_str().unwrap(),
        "--train",
        "2",
        "--test",
        "2",
        "--seed",
        "9",
        "--width",
        "256",
        "--height",
        "128",
    ]));
    ok(&synth(&[
        "--out",
        b.to_str().unwrap(),
        "--train",
        "4",
        "--test",
        "2",
        "--seed",
        "9",
        "--width",
        "256",
        "--height",
        "128",
    ]));
    let rel = |root: &Path| -> Vec<(PathBuf, Vec<u8>)> {
        files(root)
            .into_iter()
            .map(|p| {
                (
                    p.strip_prefix(root).unwrap().to_path_buf(),
                    std::fs::read(&p).unwrap(),
                )
            })
            .collect()
    };
    let (fa, fb) = (rel(&a), rel(&b));
    // Every file of the smaller run is in the larger one, byte for byte.
    for (p, bytes) in &fa {
        let other = fb
            .iter()
            .find(|(q, _)| q == p)
            .unwrap_or_else(|| panic!("{} missing", p.display()));
        assert!(&other.1 == bytes, "{} differs", p.display());
    }
    assert_eq!(fb.len(), fa.len() + 2 * 4);
    std::fs::remove_dir_all(&a).unwrap();
    std::fs::remove_dir_all(&b).unwrap();
}

#[test]
fn bad_input_gives_clear_errors() {
    let out = tmp("bad");
    let o = out.to_str().unwrap();
    let err = |r: &Output| {
        assert!(!r.status.success());
        String::from_utf8_lossy(&r.stderr).to_string()
    };
    let e = err(&synth(&[
        "--out", o, "--train", "1", "--width", "0", "--height", "128",
    ]));
    assert!(e.contains("--width") && e.contains("0x128"), "{e}");
    let e = err(&synth(&[
        "--out", o, "--train", "1", "--width", "100000", "--height", "50000",
    ]));
    assert!(e.contains("8192"), "{e}");
    let e = err(&synth(&["--out", o, "--width", "256", "--height", "128"]));
    assert!(e.contains("nothing to generate"), "{e}");

    std::fs::create_dir_all(&out).unwrap();
    let cfg = out.with_extension("toml");
    std::fs::write(&cfg, "[obstacles]\ndistance_max_m = \"far\"\n").unwrap();
    let e = err(&synth(&[
        "--out",
        o,
        "--train",
        "1",
        "--width",
        "256",
        "--height",
        "128",
        "--config",
        cfg.to_str().unwrap(),
    ]));
    assert!(
        e.contains(cfg.file_name().unwrap().to_str().unwrap()) && e.contains("distance_max_m"),
        "{e}"
    );
    std::fs::write(&cfg, "frames_per_scene = [\n").unwrap();
    let e = err(&synth(&[
        "--out",
        o,
        "--train",
        "1",
        "--width",
        "256",
        "--height",
        "128",
        "--config",
        cfg.to_str().unwrap(),
    ]));
    assert!(
        e.contains(cfg.file_name().unwrap().to_str().unwrap()),
        "{e}"
    );
    let e = err(&synth(&[
        "--out",
        o,
        "--train",
        "1",
        "--config",
        "/nonexistent/x.toml",
    ]));
    assert!(e.contains("x.toml"), "{e}");

    std::fs::write(out.join("keep.txt"), "mine").unwrap();
    let e = err(&synth(&[
        "--out", o, "--train", "1", "--width", "256", "--height", "128",
    ]));
    assert!(e.contains("not empty") && e.contains("--force"), "{e}");
    assert!(!e.contains("panicked"));
    ok(&synth(&[
        "--out", o, "--train", "1", "--width", "256", "--height", "128", "--force",
    ]));
    assert_eq!(
        std::fs::read_to_string(out.join("keep.txt")).unwrap(),
        "mine"
    );
    std::fs::write(&cfg, "[camera]\nheight_m = 1.4\n").unwrap();
    ok(&synth(&[
        "--out",
        o,
        "--train",
        "1",
        "--width",
        "256",
        "--height",
        "128",
        "--force",
        "--config",
        cfg.to_str().unwrap(),
    ]));
    std::fs::remove_dir_all(&out).unwrap();
    std::fs::remove_file(&cfg).unwrap();
}
