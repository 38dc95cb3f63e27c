//! `tod eval-edges`: the BSDS boundary benchmark (ODS, OIS, AP) on edge-map PNGs, or with
//! `--human` the agreement of each annotator with the others (the benchmark's human figure).
//!
//! Writes `edges.json`, `edges.md` and `pr.png` into the report folder and prints the table.
//! The protocol and its summaries are described in [`crate::metrics::boundary`].

use crate::dataset::bsds::{BoolMap, Bsds};
use crate::imageio;
use crate::metrics::boundary::{summarize, Config, Counts, GroundTruth, PrPoint, Scratch, Summary};
use crate::output::{prepare_dir, write_text};
use crate::plot::{line_chart, Chart, Series};
use anyhow::{bail, Result};
use clap::Args as ClapArgs;
use rayon::prelude::*;
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Version of the `edges.json` layout.
pub const FORMAT_VERSION: u32 = 1;

/// Arguments of `tod eval-edges`.
#[derive(ClapArgs, Debug)]
pub struct Args {
    /// BSDS500 folder (images/, boundaries/, segmentation/).
    #[arg(long)]
    pub bsds: PathBuf,
    /// Split to evaluate.
    #[arg(long, default_value = "test")]
    pub split: String,
    /// Flat folder of `<image id>.png` edge maps (8- or 16-bit grey, brighter = stronger).
    #[arg(long, required_unless_present = "human", conflicts_with = "human")]
    pub predictions: Option<PathBuf>,
    /// Score each annotator against the other annotators of the same image instead of edge
    /// maps (binary maps, one threshold; counts summed over all images and annotators).
    #[arg(long)]
    pub human: bool,
    /// Report folder (edges.json, edges.md, PR curve).
    #[arg(long)]
    pub out: PathBuf,
    /// Write into a non-empty report folder, overwriting files of the same name.
    #[arg(long)]
    pub force: bool,
}

/// The `edges.json` report.
#[derive(Debug, Serialize)]
pub struct Report {
    /// Layout version of this file.
    pub format_version: u32,
    /// `"predictions"` or `"human"`.
    pub mode: String,
    /// Split evaluated.
    pub split: String,
    /// Number of images.
    pub images: usize,
    /// Number of scored maps (images for predictions; (image, annotator) pairs for human).
    pub maps: usize,
    /// Matching tolerance as a fraction of the image diagonal.
    pub tolerance: f64,
    /// Number of thresholds (1 for human).
    pub thresholds: usize,
    /// ODS F (interpolated along the PR curve).
    pub ods: f64,
    /// Threshold at the ODS point (interpolated between thresholds).
    pub ods_threshold: f64,
    /// Precision at the ODS point.
    pub ods_precision: f64,
    /// Recall at the ODS point.
    pub ods_recall: f64,
    /// Best F at the thresholds themselves (no interpolation).
    pub ods_at_thresholds: PrPoint,
    /// OIS F.
    pub ois: f64,
    /// Precision of the OIS counts.
    pub ois_precision: f64,
    /// Recall of the OIS counts.
    pub ois_recall: f64,
    /// Area under the PR curve; null for human (one point).
    pub ap: Option<f64>,
    /// Dataset precision, recall and F per threshold.
    pub per_threshold: Vec<PrPoint>,
    /// Wall-clock seconds of the evaluation.
    pub seconds: f64,
}

/// Runs `tod eval-edges`.
pub fn run(args: Args) -> Result<()> {
    let bsds = Bsds::open(&args.bsds)?;
    let ids = bsds.ids(&args.split)?;
    let cfg = Config::default();
    let start = Instant::now();
    let report = match &args.predictions {
        Some(dir) => {
            let paths = prediction_paths(dir, &ids)?;
            prepare_dir(&args.out, args.force)?;
            let per_image = score_predictions(&bsds, &args.split, &ids, &paths, &cfg)?;
            let s = summarize(&cfg.threshold_values(), &per_image);
            report_of(
                "predictions",
                &args.split,
                ids.len(),
                ids.len(),
                &cfg,
                &s,
                Some(s.ap),
                start,
            )
        }
        None => {
            prepare_dir(&args.out, args.force)?;
            let (total, maps) = score_human(&bsds, &args.split, &ids, &cfg)?;
            let s = summarize(&[0.5], &[vec![total]]);
            let mut r = report_of("human", &args.split, ids.len(), maps, &cfg, &s, None, start);
            r.thresholds = 1;
            r
        }
    };
    let json = serde_json::to_string_pretty(&report)?;
    write_text(&args.out.join("edges.json"), &(json + "\n"))?;
    let md = markdown(&report, &args);
    write_text(&args.out.join("edges.md"), &md)?;
    plot(&args.out.join("pr.png"), &report)?;
    print!("{md}");
    Ok(())
}

/// `<dir>/<id>.png` for every id; all missing ones are counted and the first is named.
fn prediction_paths(dir: &Path, ids: &[String]) -> Result<Vec<PathBuf>> {
    if !dir.is_dir() {
        bail!("{}: predictions folder not found", dir.display());
    }
    let paths: Vec<PathBuf> = ids.iter().map(|id| dir.join(format!("{id}.png"))).collect();
    let missing: Vec<&PathBuf> = paths.iter().filter(|p| !p.is_file()).collect();
    if let Some(first) = missing.first() {
        bail!(
            "{}: missing prediction ({} of {} images have none)",
            first.display(),
            missing.len(),
            ids.len()
        );
    }
    Ok(paths)
}

fn score_predictions(
    bsds: &Bsds,
    split: &str,
    ids: &[String],
    paths: &[PathBuf],
    cfg: &Config,
) -> Result<Vec<Vec<Counts>>> {
    let pb = crate::progress::bar(ids.len() as u64, "eval-edges");
    let out = ids
        .par_iter()
        .zip(paths)
        .map_init(Scratch::new, |s, (id, path)| {
            let maps = bsds.boundaries(split, id)?;
            let size = (maps[0].width, maps[0].height);
            let (pred, max) = imageio::read_gray_any(path, Some(size))?;
            let refs: Vec<&BoolMap> = maps.iter().collect();
            let gt = GroundTruth::new(&refs, cfg.max_dist)?;
            let c = gt.count_edges(pred.as_raw(), max, cfg, s);
            pb.inc(1);
            Ok(c)
        })
        .collect::<Result<Vec<_>>>();
    pb.finish_and_clear();
    out
}

/// Each annotator of each image against the others; images with one annotator are skipped.
/// Returns the summed counts and the number of (image, annotator) maps scored.
fn score_human(bsds: &Bsds, split: &str, ids: &[String], cfg: &Config) -> Result<(Counts, usize)> {
    let pb = crate::progress::bar(ids.len() as u64, "human");
    let per_image = ids
        .par_iter()
        .map_init(Scratch::new, |s, id| {
            let maps = bsds.boundaries(split, id)?;
            let scored = GroundTruth::human(&maps, cfg, s)?;
            pb.inc(1);
            Ok(scored)
        })
        .collect::<Result<Vec<_>>>();
    pb.finish_and_clear();
    let mut total = Counts::default();
    let mut maps = 0;
    for (c, n) in per_image? {
        total.add(&c);
        maps += n;
    }
    if maps == 0 {
        bail!("no image of split {split} has two or more annotators");
    }
    Ok((total, maps))
}

#[allow(clippy::too_many_arguments)]
fn report_of(
    mode: &str,
    split: &str,
    images: usize,
    maps: usize,
    cfg: &Config,
    s: &Summary,
    ap: Option<f64>,
    start: Instant,
) -> Report {
    Report {
        format_version: FORMAT_VERSION,
        mode: mode.into(),
        split: split.into(),
        images,
        maps,
        tolerance: cfg.max_dist,
        thresholds: cfg.thresholds,
        ods: s.ods.f,
        ods_threshold: s.ods.threshold,
        ods_precision: s.ods.precision,
        ods_recall: s.ods.recall,
        ods_at_thresholds: s.ods_at_thresholds,
        ois: s.ois.f,
        ois_precision: s.ois.precision,
        ois_recall: s.ois.recall,
        ap,
        per_threshold: s.per_threshold.clone(),
        seconds: start.elapsed().as_secs_f64(),
    }
}

fn markdown(r: &Report, args: &Args) -> String {
    let source = match &args.predictions {
        Some(p) => format!("edge maps in `{}`", p.display()),
        None => "each annotator against the others (human agreement)".to_string(),
    };
    let ap = r.ap.map_or("–".to_string(), |a| format!("{a:.4}"));
    format!(
        "# BSDS boundary benchmark\n\n\
         Split `{}` of `{}`: {} images, {} maps scored; {source}. Tolerance {} of the image \
         diagonal, {} threshold(s), thinned detections.\n\n\
         | | F | precision | recall | threshold |\n\
         |---|---|---|---|---|\n\
         | ODS | {:.4} | {:.4} | {:.4} | {:.4} |\n\
         | ODS at thresholds | {:.4} | {:.4} | {:.4} | {:.2} |\n\
         | OIS | {:.4} | {:.4} | {:.4} | per image |\n\n\
         AP: {ap}. Evaluated in {:.1} s.\n",
        r.split,
        args.bsds.display(),
        r.images,
        r.maps,
        r.tolerance,
        r.thresholds,
        r.ods,
        r.ods_precision,
        r.ods_recall,
        r.ods_threshold,
        r.ods_at_thresholds.f,
        r.ods_at_thresholds.precision,
        r.ods_at_thresholds.recall,
        r.ods_at_thresholds.threshold,
        r.ois,
        r.ois_precision,
        r.ois_recall,
        r.seconds,
    )
}

fn plot(path: &Path, r: &Report) -> Result<()> {
    let chart = Chart {
        title: format!("BSDS boundaries ({}, {})", r.split, r.mode),
        x_label: "recall".into(),
        y_label: "precision".into(),
        x_range: (0.0, 1.0),
        y_range: (0.0, 1.0),
        log_x: false,
    };
    let mut series = Vec::new();
    let pts: Vec<(f64, f64)> = r
        .per_threshold
        .iter()
        .filter(|p| p.precision > 0.0 || p.recall > 0.0)
        .map(|p| (p.recall, p.precision))
        .collect();
    if pts.len() >= 2 {
        series.push(Series {
            label: format!("ODS {:.3}", r.ods),
            points: pts,
        });
    } else if let Some(&(x, y)) = pts.first() {
        // One operating point: a small cross.
        let d = 0.01;
        series.push(Series {
            label: "operating point".into(),
            points: vec![
                (x - d, y - d),
                (x + d, y + d),
                (x, y),
                (x - d, y + d),
                (x + d, y - d),
            ],
        });
    }
    if r.ods > 0.0 {
        // The iso-F curve through the ODS point: P = F R / (2R - F).
        let f = r.ods;
        let iso: Vec<(f64, f64)> = (0..=200)
            .map(|i| f / 2.0 + (1.0 - f / 2.0) * i as f64 / 200.0)
            .map(|x| (x, f * x / (2.0 * x - f)))
            .filter(|&(_, y)| y <= 1.0)
            .collect();
        series.push(Series {
            label: format!("F = {f:.3}"),
            points: iso,
        });
    }
    line_chart(path, &chart, &series)
}
