//! The report of `tod eval`: `metrics.json` (machine-readable, schema in `docs/metrics.md`),
//! `metrics.md` (Markdown tables, also printed to stdout) and PNG plots.

use crate::metrics::instance::{
    Band, RecallSummary, IOU_PERCENT, N_POINTS, RECALL_VS_N_IOU_PERCENT,
};
use crate::metrics::pixel::{self, PixelMetrics, FPR_POINTS, ROC_STEPS};
use crate::output::write_text;
use crate::plot::{line_chart, Chart, Series};
use anyhow::{Context, Result};
use serde_json::{json, Map, Value};
use std::path::{Path, PathBuf};

/// Version of the `metrics.json` layout; raised whenever a key changes meaning or goes away.
pub const FORMAT_VERSION: u32 = 1;
/// The ROC plot shows false-positive rates up to this (the paper's operating range).
pub const ROC_PLOT_MAX_FPR: f64 = 0.05;

/// Recall figures overall and per distance band.
#[derive(Clone, Debug, PartialEq)]
pub struct InstanceResults {
    /// All instances.
    pub overall: RecallSummary,
    /// Per band, near to far.
    pub bands: Vec<(Band, RecallSummary)>,
}

/// Everything `tod eval` measured.
#[derive(Clone, Debug, PartialEq)]
pub struct EvalReport {
    /// Dataset root as given.
    pub dataset: PathBuf,
    /// Split evaluated.
    pub split: String,
    /// Predictions folder as given.
    pub predictions: PathBuf,
    /// Frames evaluated.
    pub frames: usize,
    /// Frames whose instances came from the instance-id file.
    pub frames_instances_from_file: usize,
    /// Frames whose instances came from connected components (fallback).
    pub frames_instances_from_components: usize,
    /// Pixel metrics.
    pub pixel: PixelMetrics,
    /// Whether box files were given; without them the recall figures are absent.
    pub boxes: bool,
    /// Recall figures (instance counts are meaningful even without boxes).
    pub instances: InstanceResults,
}

const NO_BOXES_NOTE: &str =
    "no <frame>_boxes.json in the predictions folder: instance metrics not computed";

fn opt(v: Option<f64>, present: bool) -> Value {
    match v {
        Some(x) if present => json!(x),
        _ => Value::Null,
    }
}

fn iou_key(pct: u64) -> String {
    format!("{}", pct as f64 / 100.0)
}

fn recall_by_iou(s: &RecallSummary, present: bool) -> Value {
    if !present {
        return Value::Null;
    }
    let mut m = Map::new();
    for (k, &pct) in IOU_PERCENT.iter().enumerate() {
        m.insert(iou_key(pct), opt(s.recall_at_max[k], true));
    }
    Value::Object(m)
}

fn summary_json(s: &RecallSummary, present: bool) -> Value {
    json!({
        "instances": s.instances,
        "recall_at_1000": recall_by_iou(s, present),
        "average_recall": opt(s.average_recall, present),
        "recall_vs_n": if present {
            json!(s.recall_vs_n.to_vec())
        } else {
            Value::Null
        },
        "average_recall_vs_n": if present {
            json!(s.average_recall_vs_n.to_vec())
        } else {
            Value::Null
        },
    })
}

/// The `metrics.json` document.
pub fn to_json(r: &EvalReport) -> Value {
    let p = &r.pixel;
    let mut tpr = Map::new();
    for ((key, _), v) in FPR_POINTS.iter().zip(p.tpr_at_fpr) {
        tpr.insert(key.to_string(), json!(v));
    }
    let roc: Vec<Value> = p
        .roc
        .iter()
        .map(|q| json!({"threshold": q.threshold, "tp": q.tp, "fp": q.fp, "tpr": q.tpr, "fpr": q.fpr}))
        .collect();
    let present = r.boxes;
    let ov = &r.instances.overall;
    let mut bands = Map::new();
    for (band, s) in &r.instances.bands {
        bands.insert(band.name().to_string(), summary_json(s, present));
    }
    json!({
        "format_version": FORMAT_VERSION,
        "dataset": r.dataset.display().to_string(),
        "split": r.split,
        "predictions": r.predictions.display().to_string(),
        "frames": r.frames,
        "pixels": {
            "obstacle": p.obstacle_pixels,
            "free": p.free_pixels,
            "ignored": p.ignored_pixels,
        },
        "tpr_at_fpr": Value::Object(tpr),
        "ap": p.ap,
        "fpr95": p.fpr95,
        "best_f1": p.best_f1,
        "best_f1_threshold": p.best_f1_threshold,
        "roc": roc,
        "instances": {
            "count": ov.instances,
            "frames_from_instance_file": r.frames_instances_from_file,
            "frames_from_components": r.frames_instances_from_components,
            "boxes": present,
            "note": if present { Value::Null } else { json!(NO_BOXES_NOTE) },
        },
        "recall_at_1000": recall_by_iou(ov, present),
        "average_recall": opt(ov.average_recall, present),
        "recall_vs_n": {
            "iou": RECALL_VS_N_IOU_PERCENT as f64 / 100.0,
            "n": N_POINTS.to_vec(),
            "recall": if present { json!(ov.recall_vs_n.to_vec()) } else { Value::Null },
        },
        "average_recall_vs_n": {
            "n": N_POINTS.to_vec(),
            "average_recall": if present {
                json!(ov.average_recall_vs_n.to_vec())
            } else {
                Value::Null
            },
        },
        "distance_bands": Value::Object(bands),
        "distance_band_limits": {
            "reference_rows": crate::metrics::instance::BAND_REFERENCE_ROWS,
            "far_below_px": crate::metrics::instance::FAR_BELOW_PX,
            "near_above_px": crate::metrics::instance::NEAR_ABOVE_PX,
        },
    })
}

fn num(v: Option<f64>) -> String {
    v.map_or("—".to_string(), |x| format!("{x:.4}"))
}

/// The Markdown tables of `metrics.md`.
pub fn to_markdown(r: &EvalReport) -> String {
    let p = &r.pixel;
    let mut s = String::new();
    s += &format!(
        "# Evaluation of {} on {} / {}\n\n",
        r.predictions.display(),
        r.dataset.display(),
        r.split
    );
    s += &format!(
        "{} frames; {} obstacle, {} free-space, {} ignored pixels; {} obstacle instances \
         ({} frames from instance files, {} from connected components).\n\n",
        r.frames,
        p.obstacle_pixels,
        p.free_pixels,
        p.ignored_pixels,
        r.instances.overall.instances,
        r.frames_instances_from_file,
        r.frames_instances_from_components
    );
    s += "## Pixel level\n\n";
    s += "| TPR @ FPR 0.5 % | 1 % | 1.5 % | 2 % | AP | FPR95 | best F1 | at P >= |\n";
    s += "|---|---|---|---|---|---|---|---|\n";
    let t = p.tpr_at_fpr;
    s += &format!(
        "| {:.4} | {:.4} | {:.4} | {:.4} | {:.4} | {:.4} | {:.4} | {:.4} |\n\n",
        t[0], t[1], t[2], t[3], p.ap, p.fpr95, p.best_f1, p.best_f1_threshold
    );
    s += "## Instance level (box recall)\n\n";
    if !r.boxes {
        s += &format!("Not computed: {NO_BOXES_NOTE}.\n\n");
        s += "| set | instances |\n|---|---|\n";
        s += &format!("| all | {} |\n", r.instances.overall.instances);
        for (band, b) in &r.instances.bands {
            s += &format!("| {} | {} |\n", band.name(), b.instances);
        }
        return s;
    }
    let rows: Vec<(&str, &RecallSummary)> = std::iter::once(("all", &r.instances.overall))
        .chain(r.instances.bands.iter().map(|(b, x)| (b.name(), x)))
        .collect();
    s += "Recall at 1000 boxes by IoU, and average recall (AR, IoU 0.5:0.05:0.95) at 1000.\n\n";
    s += "| set | instances |";
    for &pct in &IOU_PERCENT {
        s += &format!(" {} |", iou_key(pct));
    }
    s += " AR |\n|---|---|";
    s += &"---|".repeat(IOU_PERCENT.len() + 1);
    s += "\n";
    for (name, x) in &rows {
        s += &format!("| {name} | {} |", x.instances);
        for v in x.recall_at_max {
            s += &format!(" {} |", num(v));
        }
        s += &format!(" {} |\n", num(x.average_recall));
    }
    for (title, pick) in [
        ("Recall at IoU 0.7 vs number of boxes n", 0usize),
        ("Average recall vs number of boxes n", 1usize),
    ] {
        s += &format!("\n{title}.\n\n| set |");
        for n in N_POINTS {
            s += &format!(" {n} |");
        }
        s += "\n|---|";
        s += &"---|".repeat(N_POINTS.len());
        s += "\n";
        for (name, x) in &rows {
            s += &format!("| {name} |");
            let vals = if pick == 0 {
                x.recall_vs_n
            } else {
                x.average_recall_vs_n
            };
            for v in vals {
                s += &format!(" {} |", num(v));
            }
            s += "\n";
        }
    }
    s
}

/// Writes `metrics.json`, `metrics.md` and the plots into `out` (already prepared).
pub fn write(out: &Path, r: &EvalReport) -> Result<()> {
    let json = serde_json::to_string_pretty(&to_json(r)).context("cannot format metrics.json")?;
    write_text(&out.join("metrics.json"), &(json + "\n"))?;
    write_text(&out.join("metrics.md"), &to_markdown(r))?;
    plots(out, r)
}

fn chart(title: &str, x: &str, y: &str, x_range: (f64, f64), log_x: bool) -> Chart {
    Chart {
        title: title.into(),
        x_label: x.into(),
        y_label: y.into(),
        x_range,
        y_range: (0.0, 1.0),
        log_x,
    }
}

fn plots(out: &Path, r: &EvalReport) -> Result<()> {
    let p = &r.pixel;
    // ROC from the highest threshold down, cut at the plotted FPR with an interpolated end.
    let max_num = (ROC_PLOT_MAX_FPR * ROC_STEPS as f64).round() as u64;
    let mut roc: Vec<(f64, f64)> = p
        .roc
        .iter()
        .rev()
        .map(|q| (q.fpr, q.tpr))
        .filter(|&(f, _)| f <= ROC_PLOT_MAX_FPR)
        .collect();
    let end = pixel::tpr_at_fpr(&p.roc, p.obstacle_pixels, p.free_pixels, max_num, ROC_STEPS);
    roc.push((ROC_PLOT_MAX_FPR, end));
    line_chart(
        &out.join("roc.png"),
        &chart(
            "Pixel ROC",
            "false-positive rate",
            "true-positive rate",
            (0.0, ROC_PLOT_MAX_FPR),
            false,
        ),
        &[Series {
            label: String::new(),
            points: roc,
        }],
    )?;
    line_chart(
        &out.join("pr.png"),
        &chart(
            &format!("Precision-recall (AP {:.4})", p.ap),
            "recall",
            "precision",
            (0.0, 1.0),
            false,
        ),
        &[Series {
            label: String::new(),
            points: p.pr.clone(),
        }],
    )?;
    if !r.boxes {
        return Ok(());
    }
    let sets: Vec<(String, &RecallSummary)> =
        std::iter::once(("all".to_string(), &r.instances.overall))
            .chain(
                r.instances
                    .bands
                    .iter()
                    .map(|(b, x)| (b.name().to_string(), x)),
            )
            .filter(|(_, x)| x.instances > 0)
            .collect();
    let label = |name: &str, x: &RecallSummary| format!("{name} ({})", x.instances);
    let by_iou: Vec<Series> = sets
        .iter()
        .map(|(name, x)| Series {
            label: label(name, x),
            points: IOU_PERCENT
                .iter()
                .zip(x.recall_at_max)
                .map(|(&pct, v)| (pct as f64 / 100.0, v.unwrap_or(0.0)))
                .collect(),
        })
        .collect();
    line_chart(
        &out.join("recall_vs_iou.png"),
        &chart("Recall at 1000 boxes", "IoU", "recall", (0.5, 0.95), false),
        &by_iou,
    )?;
    let vs_n = |pick: fn(&RecallSummary) -> [Option<f64>; 10]| -> Vec<Series> {
        sets.iter()
            .map(|(name, x)| Series {
                label: label(name, x),
                points: N_POINTS
                    .iter()
                    .zip(pick(x))
                    .map(|(&n, v)| (n as f64, v.unwrap_or(0.0)))
                    .collect(),
            })
            .collect()
    };
    line_chart(
        &out.join("recall_vs_n.png"),
        &chart(
            "Recall at IoU 0.7",
            "boxes per frame",
            "recall",
            (1.0, 1000.0),
            true,
        ),
        &vs_n(|x| x.recall_vs_n),
    )?;
    line_chart(
        &out.join("average_recall_vs_n.png"),
        &chart(
            "Average recall (IoU 0.5:0.95)",
            "boxes per frame",
            "average recall",
            (1.0, 1000.0),
            true,
        ),
        &vs_n(|x| x.average_recall_vs_n),
    )
}
