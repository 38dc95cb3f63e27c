//! `tod eval`: pixel- and instance-level metrics of any detector's outputs on a dataset.

use clap::Args as ClapArgs;
use std::path::PathBuf;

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

/// Runs `tod eval`.
pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("tod eval: not built yet")
}
