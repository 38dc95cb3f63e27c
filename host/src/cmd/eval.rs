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

use crate::dataset::laf::{self, Dataset, InstanceSource};
use crate::dataset::layout::FramePaths;
use crate::metrics::instance::{match_frame, Band, InstanceMatch, RecallSummary};
use crate::metrics::pixel::PixelHistogram;
use crate::report::{self, EvalReport, InstanceResults};
use crate::{imageio, output, progress};
use anyhow::{bail, Context, Result};
use clap::Args as ClapArgs;
use rayon::prelude::*;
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

/// Suffix of a probability map in the predictions folder.
pub const PROB_SUFFIX: &str = "_prob.png";
/// Suffix of a ranked box list in the predictions folder.
pub const BOXES_SUFFIX: &str = "_boxes.json";
/// Frames named in an error about missing files.
const NAMES_SHOWN: usize = 5;

/// Runs `tod eval`.
pub fn run(args: Args) -> Result<()> {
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
    output::prepare_dir(&args.out, args.force)?;

    let bar = progress::bar(frames.len() as u64, "eval");
    let acc = frames
        .par_iter()
        .enumerate()
        .try_fold(Acc::default, |mut acc, (i, f)| -> Result<Acc> {
            let boxes_file = boxes.then(|| boxes_of(f));
            acc.add(i, f, &prob_of(f), boxes_file.as_deref())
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
    println!("\nreport written to {}", args.out.display());
    Ok(())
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
    from_file: usize,
}

impl Acc {
    fn add(
        &mut self,
        index: usize,
        f: &FramePaths,
        prob: &Path,
        boxes: Option<&Path>,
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
        self.matches
            .push((index, match_frame(&gt_boxes, size.1, &ranked)));
        Ok(())
    }

    fn merge(&mut self, other: Acc) {
        self.hist.merge(&other.hist);
        self.matches.extend(other.matches);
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
