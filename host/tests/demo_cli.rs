//! `tod demo`, the README's main job, end to end on two frames with the shipped bundle: it
//! writes the report with its numbers, plots and overlays, and refuses a non-empty folder.

use std::process::Command;

const BUNDLE: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../models/tod-default.todm");

#[test]
fn demo_writes_a_report_with_plots_and_overlays() {
    let out = std::env::temp_dir().join(format!("tod-demo-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let run = |extra: &[&str]| {
        Command::new(env!("CARGO_BIN_EXE_tod"))
            .args([
                "demo",
                "--out",
                out.to_str().unwrap(),
                "--model",
                BUNDLE,
                "--frames",
                "2",
            ])
            .args(extra)
            .output()
            .expect("run tod demo")
    };
    let o = run(&[]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    for needle in ["| ap |", "TPR at FPR", "eval/roc.png", "_overlay.png"] {
        assert!(
            report.contains(needle),
            "report.md lacks {needle}:\n{report}"
        );
    }
    let m: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("eval/metrics.json")).unwrap()).unwrap();
    assert_eq!(m["frames"].as_u64(), Some(2));
    assert!(out.join("eval/roc.png").is_file());
    let overlays = std::fs::read_dir(out.join("detections"))
        .unwrap()
        .filter(|e| {
            e.as_ref()
                .unwrap()
                .path()
                .to_string_lossy()
                .ends_with("_overlay.png")
        })
        .count();
    assert_eq!(overlays, 2);
    let again = run(&[]);
    assert!(!again.status.success());
    assert!(String::from_utf8_lossy(&again.stderr).contains("--force"));
}
