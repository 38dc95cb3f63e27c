//! `tod synth`: write a synthetic road-scene dataset in the Lost and Found layout.

use clap::Args as ClapArgs;
use std::path::PathBuf;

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
pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("tod synth: generator not built yet")
}
