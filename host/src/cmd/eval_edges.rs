//! `tod eval-edges`: the BSDS boundary benchmark (ODS, OIS, AP) on edge-map PNGs.

use clap::Args as ClapArgs;
use std::path::PathBuf;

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
    #[arg(long)]
    pub predictions: PathBuf,
    /// Report folder (edges.json, edges.md, PR curve).
    #[arg(long)]
    pub out: PathBuf,
    /// Write into a non-empty report folder, overwriting files of the same name.
    #[arg(long)]
    pub force: bool,
}

/// Runs `tod eval-edges`.
pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("tod eval-edges: not built yet")
}
