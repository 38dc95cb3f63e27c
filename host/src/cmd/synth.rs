//! `tod synth`: write a synthetic road-scene dataset in the Lost and Found layout.

use crate::synth::{self, config::SynthConfig};
use anyhow::{bail, Context};
use clap::Args as ClapArgs;
use std::path::PathBuf;
use std::time::Instant;

/// Arguments of `tod synth`.
#[derive(ClapArgs, Debug)]
pub struct Args {
    /// Output dataset folder (gets leftImg8bit/ and gtCoarse/).
    #[arg(long)]
    pub out: PathBuf,
    /// Number of training frames.
    #[arg(long, default_value_t = 0)]
    pub train: usize,
    /// Number of test frames.
    #[arg(long, default_value_t = 0)]
    pub test: usize,
    /// Benchmark seed: the same (config, seed, counts) always gives the same files.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Scene-distribution config (TOML); default: the built-in one, written out in
    /// configs/synth-default.toml.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Frame width in pixels.
    #[arg(long, default_value_t = 2048)]
    pub width: u32,
    /// Frame height in pixels.
    #[arg(long, default_value_t = 1024)]
    pub height: u32,
    /// Also write a contact sheet of frames with label overlays to this PNG.
    #[arg(long)]
    pub preview: Option<PathBuf>,
    /// Write into a non-empty output folder, overwriting files of the same name.
    #[arg(long)]
    pub force: bool,
}

/// Runs `tod synth`.
pub fn run(args: Args) -> anyhow::Result<()> {
    synth::check_size(args.width, args.height).context("--width/--height")?;
    if args.train + args.test == 0 {
        bail!("nothing to generate: pass --train N and/or --test M");
    }
    let cfg = match &args.config {
        Some(p) => SynthConfig::load(p)?,
        None => SynthConfig::default(),
    };
    if let Some(p) = &args.preview {
        crate::output::check_file_writable(p, args.force)?;
    }
    crate::output::prepare_dir(&args.out, args.force)?;
    let start = Instant::now();
    let total = args.train + args.test;
    let bar = crate::progress::bar(total as u64, "synth");
    let summary = synth::write_dataset(
        &cfg,
        &args.out,
        args.train,
        args.test,
        args.seed,
        args.width,
        args.height,
        &bar,
    )?;
    bar.finish_and_clear();
    if let Some(p) = &args.preview {
        synth::write_png_fast(p, &synth::preview::sheet(&summary.thumbnails))?;
    }
    let secs = start.elapsed().as_secs_f64();
    println!(
        "tod synth: {} frames ({} train, {} test) at {}x{} in {:.1} s ({:.2} s/frame), {} obstacles, seed {}, into {}",
        summary.frames,
        args.train,
        args.test,
        args.width,
        args.height,
        secs,
        secs / summary.frames.max(1) as f64,
        summary.obstacles,
        args.seed,
        args.out.display()
    );
    Ok(())
}
