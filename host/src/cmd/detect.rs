//! `tod detect`: runs the whole fixed-point chain of a model bundle on frames and writes, per
//! frame, `<frame>_prob.png` (16-bit grey, 65535 = probability 1), `<frame>_boxes.json`
//! (ranked `[x, y, w, h, score]`, the formats `tod eval` reads), `<frame>_overlay.png`
//! (heat map and the top boxes over the image) and one `detect.json` with the per-frame
//! counts, overflow flags and times.
//!
//! Input: one image, a folder of images, or a dataset root in the Lost and Found layout (then
//! the frames of `--split`). Frame names: `<frame>` of `<frame>_leftImg8bit.png`, else the
//! file stem. `--proposals FILE.json` scores the given boxes (`[[x, y, w, h], ...]` or
//! `[[x, y, w, h, score], ...]`) instead of searching, for a single input image.

use crate::cmd::edges::image_files;
use crate::dataset::laf::Dataset;
use crate::dataset::layout;
use crate::imageio::{self, Gray16Image};
use crate::output::prepare_dir;
use crate::overlay;
use anyhow::{anyhow, bail, Context, Result};
use clap::Args as ClapArgs;
use rayon::prelude::*;
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::time::Instant;
use tod_core::detector::{self, DetectorConfig, Models, Output, Report, Stage};
use tod_core::prob_map::ScoredBox;
use tod_core::proposals::Proposal;
use tod_core::{ImageView, Rect};

/// `img` with every colour value moved by one level at random: down or up with probability
/// 1/4 each, unchanged otherwise, saturating at 0 and 255. The stream depends only on `seed`
/// and `name`, so a frame gets the same change whatever the thread or the order.
pub fn jitter(mut img: image::RgbImage, seed: u64, name: &str) -> image::RgbImage {
    let key = name.bytes().fold(0xCBF2_9CE4_8422_2325u64, |h, b| {
        (h ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01B3)
    });
    let mut rng = crate::rng::Rng::stream(seed, key);
    let mut bits = 0u64;
    for (i, v) in img.as_mut().iter_mut().enumerate() {
        if i % 32 == 0 {
            bits = rng.next_u64();
        }
        *v = match bits & 3 {
            0 => v.saturating_sub(1),
            1 => v.saturating_add(1),
            _ => *v,
        };
        bits >>= 2;
    }
    img
}

/// Arguments of `tod detect`.
#[derive(ClapArgs, Debug)]
pub struct Args {
    /// Model bundle (.todm) with every section (`tod train` writes one).
    #[arg(long)]
    pub model: PathBuf,
    /// An image, a folder of images, or a dataset root in the Lost and Found layout.
    #[arg(long)]
    pub input: PathBuf,
    /// Split of a dataset root given as --input.
    #[arg(long, default_value = "test")]
    pub split: String,
    /// Output folder.
    #[arg(long)]
    pub out: PathBuf,
    /// Score these boxes (JSON `[[x, y, w, h(, score)], ...]`, frame pixels) instead of
    /// searching for proposals; needs a single input image.
    #[arg(long)]
    pub proposals: Option<PathBuf>,
    /// What `<frame>_boxes.json` holds: `ranked` (the regressor's ranking after NMS, the
    /// default) or `proposals` (the pooled edge-box proposals of every layer by objectness,
    /// before the regressor: the proposal stage's own recall).
    #[arg(long, default_value = "ranked")]
    pub boxes: String,
    /// Resample frames of another size to the bundle's frame size (bilinear) instead of
    /// refusing them; outputs are at the bundle's size.
    #[arg(long)]
    pub resize: bool,
    /// Boxes drawn on the overlay.
    #[arg(long, default_value_t = 20)]
    pub overlay_boxes: usize,
    /// Write into a non-empty output folder, overwriting files of the same name.
    #[arg(long)]
    pub force: bool,
    /// Run the f64 float reference of the chain (`reference::pipeline`) instead of the
    /// fixed-point core: same files and formats, much slower.
    #[arg(long)]
    pub float: bool,
    /// Before detecting, move every colour value of every frame by one level at random
    /// (down or up with probability 1/4 each, unchanged otherwise, saturating at 0 and 255;
    /// the stream is seeded by this value and the frame's name). A measurement tool: two
    /// runs that differ only by this show how much the outputs depend on rounding-level
    /// changes of the input, the scale against which fixed vs float differences are read.
    #[arg(long, value_name = "SEED")]
    pub jitter: Option<u64>,
}

/// One input frame: its name and image file.
#[derive(Clone, Debug)]
pub struct Input {
    /// Frame name used for the output files.
    pub name: String,
    /// Image file.
    pub path: PathBuf,
}

/// The frames named by `--input` (and `--split` for a dataset root).
pub fn inputs(input: &Path, split: &str) -> Result<Vec<Input>> {
    if input.is_dir() && input.join(layout::IMAGE_DIR).is_dir() {
        let ds = Dataset::open(input)?;
        return Ok(ds
            .frames(split)?
            .into_iter()
            .map(|f| Input {
                name: f.name.clone(),
                path: f.image.clone(),
            })
            .collect());
    }
    Ok(image_files(input)?
        .into_iter()
        .map(|p| {
            let file = p.file_name().and_then(|n| n.to_str()).unwrap_or_default();
            let name = layout::frame_name_of_image(file)
                .map(str::to_string)
                .or_else(|| p.file_stem().and_then(|s| s.to_str()).map(str::to_string))
                .unwrap_or_else(|| "frame".into());
            Input { name, path: p }
        })
        .collect())
}

/// Reads a proposals file: `[[x, y, w, h], ...]` or with a fifth number (objectness in
/// [0, 1], stored as the proposal's score).
pub fn read_proposals(path: &Path, width: usize, height: usize) -> Result<Vec<Proposal>> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("{}: cannot read", path.display()))?;
    let rows: Vec<Vec<f64>> = serde_json::from_str(&text).with_context(|| {
        format!(
            "{}: not a JSON array of [x, y, w, h(, score)] boxes",
            path.display()
        )
    })?;
    rows.iter()
        .enumerate()
        .map(|(i, r)| {
            if r.len() != 4 && r.len() != 5 {
                bail!("{}: box {} has {} numbers, expected 4 or 5", path.display(), i + 1, r.len());
            }
            let (x, y, w, h) = (r[0], r[1], r[2], r[3]);
            if !(x >= 0.0 && y >= 0.0 && w >= 1.0 && h >= 1.0)
                || x + w > width as f64
                || y + h > height as f64
            {
                bail!(
                    "{}: box {} [{x}, {y}, {w}, {h}] is empty or outside the {width}x{height} frame",
                    path.display(),
                    i + 1
                );
            }
            let score = r.get(4).copied().unwrap_or(0.0).clamp(0.0, 65535.0);
            Ok(Proposal {
                x: x.round() as u32,
                y: y.round() as u32,
                w: w.round() as u32,
                h: h.round() as u32,
                score: (score * 65536.0).round() as u32,
            })
        })
        .collect()
}

/// A frame's results.
pub struct Detection {
    /// Probability map, Q0.16.
    pub prob: Vec<u16>,
    /// Ranked boxes.
    pub boxes: Vec<ScoredBox>,
    /// Counts and overflow flags.
    pub report: Report,
}

/// Runs the chain on one RGB image (which must have the bundle's frame size).
pub fn detect_image(
    models: &Models<'_>,
    cfg: &DetectorConfig,
    img: &image::RgbImage,
    proposals: Option<&[Proposal]>,
    raw_proposals: bool,
    scratch: &mut Vec<u8>,
) -> Result<Detection> {
    let (w, h) = (img.width() as usize, img.height() as usize);
    let c = &models.config;
    if (w, h) != (c.width, c.height) {
        bail!(
            "frame is {w}x{h}, the bundle was trained for {}x{} frames",
            c.width,
            c.height
        );
    }
    let px: Vec<[u8; 3]> = img.pixels().map(|p| p.0).collect();
    let view = ImageView::new(&px, w, h).map_err(|e| anyhow!("{e}"))?;
    scratch.resize(detector::scratch_len(models, cfg), 0);
    let mut prob = vec![0u16; w * h];
    let mut boxes = vec![ScoredBox::default(); cfg.prob.max_kept];
    let mut pooled: Vec<Proposal> = Vec::new();
    let report = detector::detect(
        models,
        cfg,
        view,
        proposals,
        scratch,
        Output {
            prob: &mut prob,
            boxes: &mut boxes,
        },
        &mut |s| {
            if let (true, Stage::Features { boxes, .. }) = (raw_proposals, s) {
                pooled = boxes.to_vec();
            }
        },
    )
    .map_err(|e| anyhow!("{e}"))?;
    boxes.truncate(report.detections);
    if raw_proposals {
        // Objectness order; scores rescaled to [0, 1] by the frame's best.
        pooled.sort_by_key(|p| std::cmp::Reverse(p.score));
        let best = pooled.first().map_or(1, |p| p.score.max(1)) as u64;
        boxes = pooled
            .iter()
            .take(cfg.prob.max_kept)
            .map(|p| ScoredBox {
                x: p.x,
                y: p.y,
                w: p.w,
                h: p.h,
                score: (p.score as u64 * 65535 / best) as u16,
                reserved: 0,
            })
            .collect();
    }
    Ok(Detection {
        prob,
        boxes,
        report,
    })
}

/// Per-frame line of `detect.json`.
#[derive(Serialize)]
struct FrameLog {
    frame: String,
    ms: f64,
    proposals: usize,
    detections: usize,
    regions: Vec<usize>,
    atomic_edges: Vec<usize>,
    overflow: bool,
    atomic_edge_overflow: usize,
    layer_proposal_overflow: usize,
    edge_group_overflow: usize,
    affinity_overflow: usize,
    proposal_overflow: usize,
    detection_overflow: usize,
}

/// Box as `[x, y, w, h, score]` with the score in [0, 1].
pub fn box_row(b: &ScoredBox) -> [f64; 5] {
    [
        b.x as f64,
        b.y as f64,
        b.w as f64,
        b.h as f64,
        b.score as f64 / 65535.0,
    ]
}

/// Writes one frame's files.
pub fn write_frame(
    out: &Path,
    name: &str,
    img: &image::RgbImage,
    d: &Detection,
    overlay_boxes: usize,
) -> Result<()> {
    let (w, h) = img.dimensions();
    let prob = Gray16Image::from_raw(w, h, d.prob.clone()).context("probability map size")?;
    imageio::write_png(&out.join(format!("{name}_prob.png")), &prob)?;
    let rows: Vec<[f64; 5]> = d.boxes.iter().map(box_row).collect();
    let p = out.join(format!("{name}_boxes.json"));
    std::fs::write(&p, serde_json::to_string(&rows)?)
        .with_context(|| format!("{}: cannot write", p.display()))?;
    let drawn: Vec<(Rect, f64)> = d
        .boxes
        .iter()
        .map(|b| (Rect::new(b.x, b.y, b.w, b.h), b.score as f64 / 65535.0))
        .collect();
    let ov = overlay::overlay(img, &d.prob, &drawn, overlay_boxes);
    imageio::write_png(&out.join(format!("{name}_overlay.png")), &ov)?;
    Ok(())
}

/// Runs `tod detect`.
pub fn run(args: Args) -> Result<()> {
    let bytes = std::fs::read(&args.model)
        .with_context(|| format!("{}: cannot read model bundle", args.model.display()))?;
    let models =
        Models::from_bundle(&bytes).map_err(|e| anyhow!("{}: {e}", args.model.display()))?;
    let cfg = DetectorConfig::default();
    let raw = match args.boxes.as_str() {
        "ranked" => false,
        "proposals" => true,
        other => bail!("--boxes {other}: expected `ranked` or `proposals`"),
    };
    if raw && args.float {
        bail!("--boxes proposals is a view of the fixed-point chain; it cannot be combined with --float");
    }
    let frames = inputs(&args.input, &args.split)?;
    let given = match &args.proposals {
        Some(p) => {
            if frames.len() != 1 {
                bail!(
                    "--proposals scores one frame's boxes; --input names {} frames",
                    frames.len()
                );
            }
            Some(read_proposals(
                p,
                models.config.width,
                models.config.height,
            )?)
        }
        None => None,
    };
    prepare_dir(&args.out, args.force)?;
    let float = args
        .float
        .then(|| crate::reference::pipeline::FloatModels::new(&models))
        .transpose()?;
    let bar = crate::progress::bar(frames.len() as u64, "detect");
    let logs: Vec<FrameLog> = frames
        .par_iter()
        .map_init(Vec::new, |scratch, f| {
            let img = imageio::read_rgb8(&f.path, None)?;
            let (bw, bh) = (models.config.width as u32, models.config.height as u32);
            let img = if args.resize && img.dimensions() != (bw, bh) {
                image::imageops::resize(&img, bw, bh, image::imageops::FilterType::Triangle)
            } else {
                img
            };
            let img = match args.jitter {
                Some(seed) => jitter(img, seed, &f.name),
                None => img,
            };
            let t = Instant::now();
            let d = match &float {
                Some(fm) => crate::reference::pipeline::detect_image_float(
                    &models,
                    fm,
                    &cfg,
                    &img,
                    given.as_deref(),
                ),
                None => detect_image(&models, &cfg, &img, given.as_deref(), raw, scratch),
            }
            .with_context(|| f.path.display().to_string())?;
            let ms = t.elapsed().as_secs_f64() * 1e3;
            write_frame(&args.out, &f.name, &img, &d, args.overlay_boxes)?;
            bar.inc(1);
            let r = d.report;
            let k = models.config.layers().len();
            Ok(FrameLog {
                frame: f.name.clone(),
                ms,
                proposals: r.proposals,
                detections: r.detections,
                regions: r.regions[..k].to_vec(),
                atomic_edges: r.atomic_edges[..k].to_vec(),
                overflow: r.overflowed(),
                atomic_edge_overflow: r.atomic_edge_overflow,
                layer_proposal_overflow: r.layer_proposal_overflow,
                edge_group_overflow: r.edge_group_overflow,
                affinity_overflow: r.affinity_overflow,
                proposal_overflow: r.proposal_overflow,
                detection_overflow: r.detection_overflow,
            })
        })
        .collect::<Result<_>>()?;
    bar.finish_and_clear();
    let log = args.out.join("detect.json");
    std::fs::write(&log, serde_json::to_string_pretty(&logs)?)
        .with_context(|| format!("{}: cannot write", log.display()))?;
    let overflowed = logs.iter().filter(|l| l.overflow).count();
    println!(
        "{} frames → {}{}",
        logs.len(),
        args.out.display(),
        if overflowed > 0 {
            format!(" ({overflowed} with an overflowed capacity; see detect.json)")
        } else {
            String::new()
        }
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::jitter;

    #[test]
    fn jitter_moves_values_by_one_level_reproducibly() {
        let mut img = image::RgbImage::new(64, 48);
        for (i, v) in img.as_mut().iter_mut().enumerate() {
            // Both ends of the range appear, so saturation is exercised.
            *v = [0u8, 255, 17, 128][i % 4];
        }
        let a = jitter(img.clone(), 7, "frame_a");
        assert_eq!(a, jitter(img.clone(), 7, "frame_a"));
        assert_ne!(a, jitter(img.clone(), 8, "frame_a"));
        assert_ne!(a, jitter(img.clone(), 7, "frame_b"));
        let (mut down, mut up) = (0usize, 0usize);
        for (&o, &j) in img.as_raw().iter().zip(a.as_raw()) {
            let d = i16::from(j) - i16::from(o);
            assert!(d.abs() <= 1, "{o} -> {j}");
            down += usize::from(d < 0);
            up += usize::from(d > 0);
        }
        // 9216 values: a quarter each way, less the saturated ends (a quarter of the values
        // cannot go down, another quarter cannot go up).
        let n = img.as_raw().len();
        for c in [down, up] {
            assert!(
                c > n * 3 / 16 - n / 40 && c < n * 3 / 16 + n / 40,
                "{c} of {n}"
            );
        }
    }
}
