//! `tod demo`: the main job on the embedded default. Synthesises a small test set (scenes the
//! shipped bundle never saw in training), runs the shipped bundle on it, evaluates, and writes
//! a report with plots and overlays:
//!
//! ```text
//! <out>/data/          the synthetic frames (Lost and Found layout)
//! <out>/detections/    <frame>_prob.png, <frame>_boxes.json, <frame>_overlay.png, detect.json
//! <out>/eval/          metrics.json, metrics.md, roc.png, pr.png, recall_*.png
//! <out>/report.md      the headline numbers and links to the plots and overlays
//! ```

use crate::cmd::{detect, eval, synth};
use anyhow::{Context, Result};
use clap::Args as ClapArgs;
use std::fmt::Write as _;
use std::path::PathBuf;
use std::time::Instant;

/// Seed of the demo's synthetic test scenes (the shipped bundle trains on seed 1's train
/// split; test scenes are disjoint from training scenes for every seed).
pub const DEMO_SEED: u64 = 1;

/// Arguments of `tod demo`.
#[derive(ClapArgs, Debug)]
pub struct Args {
    /// Report folder.
    #[arg(long, default_value = "out/demo")]
    pub out: PathBuf,
    /// Model bundle.
    #[arg(long, default_value = "models/tod-default.todm")]
    pub model: PathBuf,
    /// Synthetic test frames.
    #[arg(long, default_value_t = 4)]
    pub frames: usize,
    /// Also run on this real image (e.g. a Lost and Found frame); overlay only.
    #[arg(long)]
    pub real: Option<PathBuf>,
    /// Write into a non-empty report folder, overwriting files of the same name.
    #[arg(long)]
    pub force: bool,
}

/// Runs `tod demo`.
pub fn run(args: Args) -> Result<()> {
    let t = Instant::now();
    crate::output::prepare_dir(&args.out, args.force)?;
    let data = args.out.join("data");
    let det = args.out.join("detections");
    let ev = args.out.join("eval");
    println!(
        "[1/3] synthesising {} test frames → {}",
        args.frames,
        data.display()
    );
    synth::run(synth::Args {
        out: data.clone(),
        train: 0,
        test: args.frames,
        seed: DEMO_SEED,
        config: None,
        width: 2048,
        height: 1024,
        preview: None,
        force: args.force,
    })?;
    println!("[2/3] detecting with {}", args.model.display());
    detect::run(detect::Args {
        model: args.model.clone(),
        input: data.clone(),
        split: "test".into(),
        out: det.clone(),
        proposals: None,
        boxes: "ranked".into(),
        overlay_boxes: 20,
        force: args.force,
        float: false,
        jitter: None,
        resize: false,
    })?;
    if let Some(real) = &args.real {
        detect::run(detect::Args {
            model: args.model.clone(),
            input: real.clone(),
            split: "test".into(),
            out: args.out.join("real"),
            proposals: None,
            boxes: "ranked".into(),
            overlay_boxes: 20,
            force: args.force,
            float: false,
            jitter: None,
            resize: true,
        })?;
    }
    println!("[3/3] evaluating → {}", ev.display());
    eval::run(eval::Args {
        dataset: data.clone(),
        split: "test".into(),
        predictions: det.clone(),
        out: ev.clone(),
        force: args.force,
    })?;
    let metrics: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(ev.join("metrics.json")).context("reading metrics.json")?,
    )?;
    let mut md = String::new();
    writeln!(md, "# tod demo\n")?;
    writeln!(
        md,
        "Bundle `{}` on {} synthetic test frames (seed {DEMO_SEED}, default scene config), {:.0} s.\n",
        args.model.display(),
        args.frames,
        t.elapsed().as_secs_f64()
    )?;
    let f = |v: &serde_json::Value| v.as_f64().map_or("—".to_string(), |x| format!("{x:.4}"));
    writeln!(md, "| metric | value |\n|---|---|")?;
    for key in ["ap", "fpr95", "best_f1", "average_recall"] {
        writeln!(md, "| {key} | {} |", f(&metrics[key]))?;
    }
    let tpr = &metrics["tpr_at_fpr"];
    writeln!(
        md,
        "| TPR at FPR 0.5 / 1 / 1.5 / 2 % | {} / {} / {} / {} |",
        f(&tpr["0.005"]),
        f(&tpr["0.01"]),
        f(&tpr["0.015"]),
        f(&tpr["0.02"])
    )?;
    let r = &metrics["recall_at_1000"];
    writeln!(
        md,
        "| recall at 1000 boxes, IoU 0.5 / 0.7 | {} / {} |",
        f(&r["0.5"]),
        f(&r["0.7"])
    )?;
    writeln!(
        md,
        "\nFull table: [eval/metrics.md](eval/metrics.md). Plots:\n"
    )?;
    for p in ["roc.png", "pr.png", "recall_vs_iou.png", "recall_vs_n.png"] {
        if ev.join(p).is_file() {
            writeln!(md, "![{p}](eval/{p})")?;
        }
    }
    writeln!(md, "\n## Overlays\n")?;
    let mut overlays: Vec<_> = std::fs::read_dir(&det)?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.to_string_lossy().ends_with("_overlay.png"))
        .collect();
    overlays.sort();
    for p in overlays {
        let name = p
            .file_name()
            .map(|n| n.to_string_lossy().to_string())
            .unwrap_or_default();
        writeln!(md, "![{name}](detections/{name})")?;
    }
    let report = args.out.join("report.md");
    crate::output::write_text(&report, &md)?;
    println!(
        "report → {} ({:.0} s)",
        report.display(),
        t.elapsed().as_secs_f64()
    );
    Ok(())
}
