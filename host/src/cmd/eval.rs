//! `tod eval`: pixel- and instance-level metrics of any detector's outputs on a dataset.
//!
//! Takes a dataset in the Lost and Found layout, a split and a flat predictions folder with,
//! per frame, `<frame>_prob.png` (16-bit grey, 65535 = probability 1, the label map's size)
//! and optionally `<frame>_boxes.json` (a JSON array of `[x, y, w, h, score]` in pixels,
//! best first: the array order is the rank, the score is not used). Gives the report of
//! [`crate::report`] in `--out`. Frames are evaluated in parallel; every count is an exact
//! integer sum, so the report does not depend on the thread count.
//!
//! Box corners are rounded to whole pixels: the box covers columns `round(x)..round(x + w)`
//! and rows `round(y)..round(y + h)`, negative coordinates clipped to 0.
//!
//! Beyond the report, `metrics.json` gets the sections the regression check reads
//! (`per_frame`, `unlabeled`, `bundle`, `benchmark`; [`crate::regression::frames`]) and the
//! folder gets `thumbs/<frame>_prob.png` (quarter-size 8-bit probability maps). With
//! `--baseline FILE.json` the run is compared with a stored `metrics.json`
//! ([`crate::regression::compare`]): `comparison.md`, `comparison.json`,
//! `frames/<frame>_baseline_vs_now.png`, and an error (exit status 1) when a metric is worse
//! than its tolerance. `docs/regression.md` is the how-to.

use crate::dataset::laf::{self, Dataset, InstanceSource};
use crate::dataset::layout::FramePaths;
use crate::metrics::instance::{match_frame, Band, InstanceMatch, RecallSummary};
use crate::metrics::pixel::PixelHistogram;
use crate::regression::compare::{self, Tolerances};
use crate::regression::frames::{self, FrameStats, UnlabeledStats, FRAMES_DIR, THUMBS_DIR};
use crate::regression::sha256::sha256_hex;
use crate::report::{self, EvalReport, InstanceResults};
use crate::{imageio, output, progress};
use anyhow::{bail, Context, Result};
use clap::Args as ClapArgs;
use rayon::prelude::*;
use serde_json::{json, Value};
use std::path::{Path, PathBuf};
use tod_core::Rect;

/// Arguments of `tod eval`.
#[derive(ClapArgs, Debug)]
pub struct Args {
    /// Dataset folder in the Lost and Found layout (real or synthetic).
    #[arg(long)]
    pub dataset: PathBuf,
    /// Split to evaluate.
    #[arg(long, default_value = "test")]
    pub split: String,
    /// Flat folder of `<frame>_prob.png` (16-bit grey, 65535 = probability 1) and optional
    /// `<frame>_boxes.json` (ranked `[x, y, w, h, score]`).
    #[arg(long)]
    pub predictions: PathBuf,
    /// Report folder (metrics.json, metrics.md, plots).
    #[arg(long)]
    pub out: PathBuf,
    /// Write into a non-empty report folder, overwriting files of the same name.
    #[arg(long)]
    pub force: bool,
}

/// The regression options of `tod eval` (docs/regression.md), kept apart from [`Args`] so
/// that callers building [`Args`] (`tod demo`) need not know them.
#[derive(ClapArgs, Debug, Default, Clone)]
pub struct RegressionArgs {
    /// Compare with this stored metrics.json (a baseline): comparison.md, comparison.json,
    /// frames/*.png; exit status 1 when a metric is worse than its tolerance.
    #[arg(long)]
    pub baseline: Option<PathBuf>,
    /// Absolute tolerance of every metric, replacing the built-in defaults (docs/regression.md).
    #[arg(long)]
    pub tolerance: Option<f64>,
    /// Per-metric tolerances (TOML: `default = T` and a `[tolerance]` table of metric = T,
    /// `*` wildcards allowed); they win over --tolerance.
    #[arg(long)]
    pub tolerances: Option<PathBuf>,
    /// The model bundle that made the predictions: its SHA-256 goes into metrics.json and a
    /// baseline from another bundle is refused.
    #[arg(long)]
    pub bundle: Option<PathBuf>,
    /// Name of the benchmark (e.g. `synth-seed2026-test4+real1`), stored and compared.
    #[arg(long)]
    pub benchmark: Option<String>,
    /// Frames without ground truth (images, or folders of images) whose `<frame>_prob.png`
    /// and `<frame>_boxes.json` are in --predictions: their score statistics are stored and
    /// compared (repeatable).
    #[arg(long)]
    pub unlabeled: Vec<PathBuf>,
    /// Compare with a baseline of another bundle (a warning instead of an error).
    #[arg(long)]
    pub allow_other_bundle: bool,
    /// Side-by-side overlays written for the most changed frames.
    #[arg(long, default_value_t = 4)]
    pub frames_shown: usize,
}

/// The whole command line of `tod eval`.
#[derive(ClapArgs, Debug)]
pub struct CliArgs {
    /// The evaluation.
    #[command(flatten)]
    pub eval: Args,
    /// The regression check.
    #[command(flatten)]
    pub regression: RegressionArgs,
}

/// Runs `tod eval` from its command line.
pub fn run_cli(args: CliArgs) -> Result<()> {
    run_with(args.eval, &args.regression)
}

/// Suffix of a probability map in the predictions folder.
pub const PROB_SUFFIX: &str = "_prob.png";
/// Suffix of a ranked box list in the predictions folder.
pub const BOXES_SUFFIX: &str = "_boxes.json";
/// Frames named in an error about missing files.
const NAMES_SHOWN: usize = 5;

/// Runs `tod eval` without a regression check.
pub fn run(args: Args) -> Result<()> {
    run_with(args, &RegressionArgs::default())
}

/// Runs `tod eval` with the regression options.
pub fn run_with(args: Args, reg: &RegressionArgs) -> Result<()> {
    // Fail on bad options before any work.
    let tolerances = match &reg.tolerances {
        Some(p) => Tolerances::load(p, reg.tolerance)?,
        None => Tolerances {
            global: reg.tolerance,
            rules: Vec::new(),
        },
    };
    if let Some(t) = reg.tolerance {
        if !(t >= 0.0 && t.is_finite()) {
            bail!("--tolerance {t}: a tolerance is a finite number >= 0");
        }
    }
    let baseline = match &reg.baseline {
        Some(p) => {
            let text = std::fs::read_to_string(p)
                .with_context(|| format!("{}: cannot read baseline", p.display()))?;
            let v: Value = serde_json::from_str(&text)
                .with_context(|| format!("{}: baseline is not JSON", p.display()))?;
            Some((p.clone(), v))
        }
        None => None,
    };
    let bundle = match &reg.bundle {
        Some(p) => {
            let bytes =
                std::fs::read(p).with_context(|| format!("{}: cannot read bundle", p.display()))?;
            json!({"file": p.display().to_string(), "sha256": sha256_hex(&bytes), "bytes": bytes.len()})
        }
        None => Value::Null,
    };
    let dataset = Dataset::open(&args.dataset)?;
    let frames = dataset.frames(&args.split)?;
    let pred = &args.predictions;
    if !pred.is_dir() {
        bail!("{}: predictions folder not found", pred.display());
    }
    let prob_of = |f: &FramePaths| pred.join(format!("{}{PROB_SUFFIX}", f.name));
    let boxes_of = |f: &FramePaths| pred.join(format!("{}{BOXES_SUFFIX}", f.name));
    let missing: Vec<&FramePaths> = frames.iter().filter(|f| !prob_of(f).is_file()).collect();
    if !missing.is_empty() {
        bail!(
            "{}: {} of {} frames of split {} have no probability map: {}",
            pred.display(),
            missing.len(),
            frames.len(),
            args.split,
            name_list(&missing, PROB_SUFFIX)
        );
    }
    let without_boxes: Vec<&FramePaths> =
        frames.iter().filter(|f| !boxes_of(f).is_file()).collect();
    let boxes = without_boxes.len() < frames.len();
    if boxes && !without_boxes.is_empty() {
        bail!(
            "{}: {} of {} frames have a box list and {} have none: {}",
            pred.display(),
            frames.len() - without_boxes.len(),
            frames.len(),
            without_boxes.len(),
            name_list(&without_boxes, BOXES_SUFFIX)
        );
    }
    let mut unlabeled_inputs = Vec::new();
    for u in &reg.unlabeled {
        for i in crate::cmd::detect::inputs(u, &args.split)? {
            let p = pred.join(format!("{}{PROB_SUFFIX}", i.name));
            if !p.is_file() {
                bail!(
                    "{}: unlabelled frame {} ({}) has no probability map in the predictions folder",
                    p.display(),
                    i.name,
                    i.path.display()
                );
            }
            unlabeled_inputs.push(i);
        }
    }
    output::prepare_dir(&args.out, args.force)?;
    let thumbs = args.out.join(THUMBS_DIR);
    std::fs::create_dir_all(&thumbs)
        .with_context(|| format!("{}: cannot create", thumbs.display()))?;

    let bar = progress::bar(frames.len() as u64, "eval");
    let acc = frames
        .par_iter()
        .enumerate()
        .try_fold(Acc::default, |mut acc, (i, f)| -> Result<Acc> {
            let boxes_file = boxes.then(|| boxes_of(f));
            acc.add(i, f, &prob_of(f), boxes_file.as_deref(), &thumbs)
                .with_context(|| format!("frame {}", f.name))?;
            bar.inc(1);
            Ok(acc)
        })
        .try_reduce(Acc::default, |mut a, b| {
            a.merge(b);
            Ok(a)
        })?;
    bar.finish_and_clear();

    let Some(pixel) = acc.hist.metrics() else {
        bail!(
            "{}: split {} has {} obstacle and {} free-space pixels; pixel rates need both",
            args.dataset.display(),
            args.split,
            acc.hist.obstacle_pixels(),
            acc.hist.free_pixels()
        );
    };
    let mut matches = acc.matches;
    matches.sort_by_key(|&(i, _)| i);
    let matches: Vec<InstanceMatch> = matches.into_iter().flat_map(|(_, m)| m).collect();
    let all: Vec<&InstanceMatch> = matches.iter().collect();
    let bands = Band::ALL
        .iter()
        .map(|&b| {
            let sel: Vec<&InstanceMatch> = matches.iter().filter(|m| m.band == b).collect();
            (b, RecallSummary::of(&sel))
        })
        .collect();
    let report = EvalReport {
        dataset: args.dataset.clone(),
        split: args.split.clone(),
        predictions: pred.clone(),
        frames: frames.len(),
        frames_instances_from_file: acc.from_file,
        frames_instances_from_components: frames.len() - acc.from_file,
        pixel,
        boxes,
        instances: InstanceResults {
            overall: RecallSummary::of(&all),
            bands,
        },
    };
    report::write(&args.out, &report)?;
    print!("{}", report::to_markdown(&report));

    // The regression sections of metrics.json (report::write wrote the rest).
    let mut per_frame = acc.frames;
    per_frame.sort_by_key(|&(i, _)| i);
    let per_frame: Vec<FrameStats> = per_frame.into_iter().map(|(_, s)| s).collect();
    let unlabeled: Vec<UnlabeledStats> = unlabeled_inputs
        .par_iter()
        .map(|u| unlabeled_stats(&u.name, &u.path, pred, boxes, &thumbs))
        .collect::<Result<_>>()?;
    let mut doc = report::to_json(&report);
    doc["per_frame"] = serde_json::to_value(&per_frame)?;
    doc["unlabeled"] = serde_json::to_value(&unlabeled)?;
    doc["bundle"] = bundle;
    doc["benchmark"] = json!({
        "name": reg.benchmark,
        "frames": frames.len(),
        "unlabeled": unlabeled.iter().map(|u| u.frame.clone()).collect::<Vec<_>>(),
    });
    let text = serde_json::to_string_pretty(&doc).context("cannot format metrics.json")?;
    output::write_text(&args.out.join("metrics.json"), &(text + "\n"))?;
    println!("\nreport written to {}", args.out.display());

    let Some((base_path, base)) = baseline else {
        return Ok(());
    };
    let warnings = compare::check_identity(&base, &doc, reg.allow_other_bundle)
        .with_context(|| format!("baseline {}", base_path.display()))?;
    let mut cmp = compare::compare(
        &base,
        &doc,
        &tolerances,
        &base_path.display().to_string(),
        warnings,
    )?;
    // Side-by-side overlays of the most changed frames.
    let base_thumbs = base_path
        .parent()
        .unwrap_or_else(|| Path::new("."))
        .join(THUMBS_DIR);
    let shown: Vec<usize> = (0..cmp.frames.len())
        .filter(|&i| cmp.frames[i].change > compare::NOISE)
        .take(reg.frames_shown)
        .collect();
    if !shown.is_empty() {
        let dir = args.out.join(FRAMES_DIR);
        std::fs::create_dir_all(&dir)
            .with_context(|| format!("{}: cannot create", dir.display()))?;
    }
    let mut no_thumb = Vec::new();
    for i in shown {
        let name = cmp.frames[i].frame.clone();
        let image = match frames.iter().find(|f| f.name == name) {
            Some(f) => f.image.clone(),
            None => match unlabeled_inputs.iter().find(|u| u.name == name) {
                Some(u) => u.path.clone(),
                None => continue,
            },
        };
        let img = imageio::read_rgb8(&image, None)?;
        let bt = base_thumbs.join(format!("{name}_prob.png"));
        let base_thumb = if bt.is_file() {
            Some(imageio::read_gray8(&bt, None)?)
        } else {
            no_thumb.push(name.clone());
            None
        };
        let now_thumb = imageio::read_gray8(&thumbs.join(format!("{name}_prob.png")), None)?;
        let boxes_in = |d: &Value, key: &str| -> Vec<[f64; 5]> {
            d.get(key)
                .and_then(Value::as_array)
                .and_then(|a| a.iter().find(|x| x["frame"] == json!(name)))
                .and_then(|x| serde_json::from_value(x["top_boxes"].clone()).ok())
                .unwrap_or_default()
        };
        let key = if cmp.frames[i].labelled {
            "per_frame"
        } else {
            "unlabeled"
        };
        let pair = frames::side_by_side(
            &img,
            base_thumb.as_ref(),
            &boxes_in(&base, key),
            &now_thumb,
            &boxes_in(&doc, key),
        );
        let rel = format!("{FRAMES_DIR}/{name}_baseline_vs_now.png");
        imageio::write_png(&args.out.join(&rel), &pair)?;
        cmp.frames[i].overlay = Some(rel);
    }
    if !no_thumb.is_empty() {
        cmp.warnings.push(format!(
            "no baseline thumbnails in {} for {}: their left halves are crossed out",
            base_thumbs.display(),
            no_thumb.join(", ")
        ));
    }
    let md = cmp.to_markdown();
    output::write_text(&args.out.join("comparison.md"), &md)?;
    output::write_text(&args.out.join("comparison.json"), &cmp.to_json()?)?;
    println!("\n{md}");
    if !cmp.passed {
        bail!(
            "{} (table: {})",
            cmp.verdict(),
            args.out.join("comparison.md").display()
        );
    }
    println!("{}", cmp.verdict());
    Ok(())
}

/// Statistics and thumbnail of a frame without ground truth.
fn unlabeled_stats(
    name: &str,
    image: &Path,
    pred: &Path,
    boxes: bool,
    thumbs: &Path,
) -> Result<UnlabeledStats> {
    let p = pred.join(format!("{name}{PROB_SUFFIX}"));
    let (prob, max) = imageio::read_gray_any(&p, None)?;
    if max != u16::MAX {
        bail!(
            "{}: 8-bit probability map; expected 16-bit grey (65535 = probability 1)",
            p.display()
        );
    }
    let b = pred.join(format!("{name}{BOXES_SUFFIX}"));
    let rows = if boxes || b.is_file() {
        frames::read_scored_boxes(&b)?
    } else {
        Vec::new()
    };
    let (w, h) = prob.dimensions();
    imageio::write_png(
        &thumbs.join(format!("{name}_prob.png")),
        &frames::thumbnail(prob.as_raw(), w, h),
    )?;
    Ok(frames::unlabelled(
        name,
        frames::file_crc(image)?,
        prob.as_raw(),
        &rows,
    ))
}

fn name_list(frames: &[&FramePaths], suffix: &str) -> String {
    let mut s: Vec<String> = frames
        .iter()
        .take(NAMES_SHOWN)
        .map(|f| format!("{}{suffix}", f.name))
        .collect();
    if frames.len() > NAMES_SHOWN {
        s.push(format!("and {} more", frames.len() - NAMES_SHOWN));
    }
    s.join(", ")
}

/// Per-thread partial result: pooled histograms and per-frame instance matches (with the
/// frame index, to restore frame order).
#[derive(Default)]
struct Acc {
    hist: PixelHistogram,
    matches: Vec<(usize, Vec<InstanceMatch>)>,
    frames: Vec<(usize, FrameStats)>,
    from_file: usize,
}

impl Acc {
    fn add(
        &mut self,
        index: usize,
        f: &FramePaths,
        prob: &Path,
        boxes: Option<&Path>,
        thumbs: &Path,
    ) -> Result<()> {
        let gt = laf::load_ground_truth(f)?;
        let size = gt.labels.dimensions();
        let (prob_map, max) = imageio::read_gray_any(prob, Some(size))?;
        if max != u16::MAX {
            bail!(
                "{}: 8-bit probability map; expected 16-bit grey (65535 = probability 1)",
                prob.display()
            );
        }
        self.hist.add(gt.labels.as_raw(), prob_map.as_raw());
        if gt.instance_source == InstanceSource::File {
            self.from_file += 1;
        }
        let ranked = match boxes {
            Some(path) => read_boxes(path)?,
            None => Vec::new(),
        };
        let gt_boxes: Vec<Rect> = gt.obstacles.iter().map(|o| o.bbox).collect();
        let m = match_frame(&gt_boxes, size.1, &ranked);
        let scored = match boxes {
            Some(path) => frames::read_scored_boxes(path)?,
            None => Vec::new(),
        };
        let stats = frames::labelled(
            &f.name,
            frames::file_crc(&f.image)?,
            gt.labels.as_raw(),
            prob_map.as_raw(),
            &m,
            &scored,
        );
        imageio::write_png(
            &thumbs.join(format!("{}_prob.png", f.name)),
            &frames::thumbnail(prob_map.as_raw(), size.0, size.1),
        )?;
        self.frames.push((index, stats));
        self.matches.push((index, m));
        Ok(())
    }

    fn merge(&mut self, other: Acc) {
        self.hist.merge(&other.hist);
        self.matches.extend(other.matches);
        self.frames.extend(other.frames);
        self.from_file += other.from_file;
    }
}

/// Reads a ranked box list: a JSON array of `[x, y, w, h, score]`.
pub fn read_boxes(path: &Path) -> Result<Vec<Rect>> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("{}: cannot read", path.display()))?;
    let rows: Vec<Vec<f64>> = serde_json::from_str(&text).with_context(|| {
        format!(
            "{}: not a JSON array of [x, y, w, h, score] boxes",
            path.display()
        )
    })?;
    rows.iter()
        .enumerate()
        .map(|(i, r)| {
            let &[x, y, w, h, _score] = r.as_slice() else {
                bail!(
                    "{}: box {} has {} numbers, expected 5 ([x, y, w, h, score])",
                    path.display(),
                    i + 1,
                    r.len()
                );
            };
            if w < 0.0 || h < 0.0 {
                bail!("{}: box {} has a negative size", path.display(), i + 1);
            }
            Ok(box_of(x, y, w, h))
        })
        .collect()
}

/// The pixel box of `[x, y, w, h]`: corners rounded, negative coordinates clipped to 0.
fn box_of(x: f64, y: f64, w: f64, h: f64) -> Rect {
    // `as u32` saturates: negative → 0, beyond u32 → u32::MAX.
    let (x0, y0) = (x.round() as u32, y.round() as u32);
    let (x1, y1) = ((x + w).round() as u32, (y + h).round() as u32);
    Rect::new(x0, y0, x1.saturating_sub(x0), y1.saturating_sub(y0))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn boxes_are_rounded_and_clipped() {
        assert_eq!(box_of(1.0, 2.0, 3.0, 4.0), Rect::new(1, 2, 3, 4));
        // 1.4..4.6 → 1..5; -2..3 → 0..3.
        assert_eq!(box_of(1.4, -2.0, 3.2, 5.0), Rect::new(1, 0, 4, 3));
        assert_eq!(box_of(-5.0, 0.0, 2.0, 1.0), Rect::new(0, 0, 0, 1));
    }
}
