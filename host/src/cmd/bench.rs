//! `tod bench`: per-stage time and scratch memory of the fixed-point chain on one frame, single
//! threaded. Stage times are the intervals between the detector's stage callbacks, so they
//! cost nothing extra; the frame is a synthetic road scene of the bundle's size (or
//! `--input`).

use anyhow::{anyhow, bail, Context, Result};
use clap::Args as ClapArgs;
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::Instant;
use tod_core::detector::{self, DetectorConfig, Models, Output, Reuse, Stage};
use tod_core::prob_map::ScoredBox;
use tod_core::ImageView;

/// Arguments of `tod bench`.
#[derive(ClapArgs, Debug)]
pub struct Args {
    /// Model bundle (.todm).
    #[arg(long)]
    pub model: PathBuf,
    /// Frame to run on (default: a synthetic road frame).
    #[arg(long)]
    pub input: Option<PathBuf>,
    /// Frame width; must match the bundle.
    #[arg(long)]
    pub width: Option<usize>,
    /// Frame height; must match the bundle.
    #[arg(long)]
    pub height: Option<usize>,
    /// Runs to time (the first is a warm-up and not counted).
    #[arg(long, default_value_t = 3)]
    pub runs: usize,
}

/// The stage a callback ends.
fn stage_name(s: &Stage<'_>) -> String {
    match s {
        Stage::LayerImage { layer, .. } => format!("L{} crop+resample", layer + 1),
        Stage::SharedEdges { .. } => "shared edges (frame-scale layers)".into(),
        Stage::LayerEdges { layer, .. } => format!("L{} edges", layer + 1),
        Stage::Fused { layer, .. } => format!("L{} fusion", layer + 1),
        Stage::Superpixels { layer, .. } => format!("L{} superpixels", layer + 1),
        Stage::AtomicEdges { layer, .. } => format!("L{} atomic edges", layer + 1),
        Stage::OcclusionFeatures { layer, .. } => format!("L{} occlusion features", layer + 1),
        Stage::Occlusion { layer, .. } => format!("L{} occlusion map", layer + 1),
        Stage::LayerProposals { layer, .. } => format!("L{} proposals", layer + 1),
        Stage::FrameOcclusion { .. } => "frame occlusion map".into(),
        Stage::Features { .. } => "proposal features".into(),
        Stage::Scores { .. } => "regressor".into(),
        Stage::Ranked { .. } => "ranking + NMS".into(),
        Stage::Probability { .. } => "probability map".into(),
    }
}

/// Runs `tod bench`.
pub fn run(args: Args) -> Result<()> {
    let bytes = std::fs::read(&args.model)
        .with_context(|| format!("{}: cannot read model bundle", args.model.display()))?;
    let models =
        Models::from_bundle(&bytes).map_err(|e| anyhow!("{}: {e}", args.model.display()))?;
    let (w, h) = (models.config.width, models.config.height);
    if args.width.is_some_and(|x| x != w) || args.height.is_some_and(|x| x != h) {
        bail!(
            "{}: the bundle was trained for {w}x{h} frames; --width/--height must match (train a bundle for another size)",
            args.model.display()
        );
    }
    let img = match &args.input {
        Some(p) => crate::imageio::read_rgb8(p, Some((w as u32, h as u32)))?,
        None => {
            crate::synth::check_size(w as u32, h as u32)?;
            let id = crate::synth::FrameId {
                split: crate::synth::Split::Test,
                index: 0,
            };
            let f = crate::synth::render_frame(
                &crate::synth::config::SynthConfig::default(),
                w as u32,
                h as u32,
                1,
                id,
            );
            image::RgbImage::from_raw(w as u32, h as u32, f.rgb).context("synthetic frame")?
        }
    };
    let cfg = DetectorConfig::default();
    let scratch_bytes = detector::scratch_len(&models, &cfg);
    let px: Vec<[u8; 3]> = img.pixels().map(|p| p.0).collect();
    let view = ImageView::new(&px, w, h).map_err(|e| anyhow!("{e}"))?;
    let mut scratch = vec![0u8; scratch_bytes];
    let mut prob = vec![0u16; w * h];
    let mut boxes = vec![ScoredBox::default(); cfg.prob.max_kept];
    let mut totals: BTreeMap<(usize, String), f64> = BTreeMap::new();
    let mut frame_ms = Vec::new();
    for run in 0..args.runs.max(1) + 1 {
        let start = Instant::now();
        let mut last = start;
        let mut order = 0usize;
        let mut times: Vec<(usize, String, f64)> = Vec::new();
        detector::detect(
            &models,
            &cfg,
            view,
            None,
            &mut scratch,
            Output {
                prob: &mut prob,
                boxes: &mut boxes,
            },
            &mut |s| {
                let now = Instant::now();
                times.push((order, stage_name(s), (now - last).as_secs_f64() * 1e3));
                order += 1;
                last = now;
            },
        )
        .map_err(|e| anyhow!("{e}"))?;
        if run > 0 {
            frame_ms.push(start.elapsed().as_secs_f64() * 1e3);
            for (o, name, ms) in times {
                *totals.entry((o, name)).or_default() += ms;
            }
        }
    }
    let runs = frame_ms.len() as f64;
    println!(
        "tod bench: {w}x{h}, one thread, {} timed runs",
        frame_ms.len()
    );
    println!("{:<28} {:>10}", "stage", "ms");
    for ((_, name), ms) in &totals {
        println!("{name:<28} {:>10.2}", ms / runs);
    }
    let mean = frame_ms.iter().sum::<f64>() / runs;
    println!("{:<28} {:>10.2}", "frame", mean);
    // On a shared or throttled machine the fastest run is the steadier figure.
    let fastest = frame_ms.iter().copied().fold(f64::INFINITY, f64::min);
    println!("{:<28} {:>10.2}", "frame, fastest run", fastest);
    println!(
        "scratch: {} bytes ({:.2} MiB); outputs: {:.2} MiB probability map + {} box slots",
        scratch_bytes,
        scratch_bytes as f64 / (1 << 20) as f64,
        (w * h * 2) as f64 / (1 << 20) as f64,
        cfg.prob.max_kept
    );
    let mut parts = detector::scratch_parts(&models, &cfg).to_vec();
    parts.sort_by(|a, b| b.bytes.cmp(&a.bytes).then(a.name.cmp(b.name)));
    let layout = detector::scratch_layout(&models, &cfg);
    let mib = |b: usize| b as f64 / (1 << 20) as f64;
    let list = |keep: &dyn Fn(&detector::ScratchPart) -> bool| {
        for p in parts.iter().filter(|p| keep(p) && p.bytes > 0) {
            let over = match p.reuse {
                Reuse::Tail => " (+ fused, label, edge-id planes)",
                Reuse::Planes => " (+ layer planes but occlusion, orientation)",
                Reuse::All => " (+ all layer planes)",
                _ => "",
            };
            let name = format!("{}{over}", p.name);
            println!("  {name:<62} {:>8.2}", mib(p.bytes));
        }
    };
    println!(
        "shared edges, first in the scratch: {:.2} MiB",
        mib(layout.shared)
    );
    println!(
        "then, before anything else is held: {:.2} MiB",
        mib(layout.shared_stage)
    );
    list(&|p| p.reuse == Reuse::Frame);
    println!(
        "or, for the rest of the frame: {:.2} MiB = held {:.2} + layer planes {:.2} + stage region {:.2}",
        mib(layout.held + layout.planes + layout.stage),
        mib(layout.held),
        mib(layout.planes),
        mib(layout.stage)
    );
    println!("held for the whole frame:");
    list(&|p| p.reuse == Reuse::Held);
    println!("layer planes (one block):");
    list(&|p| p.reuse == Reuse::Plane);
    println!(
        "stages, one at a time (the region is the largest need beyond the planes it may use):"
    );
    list(&|p| p.stage && p.reuse != Reuse::Frame);
    Ok(())
}
