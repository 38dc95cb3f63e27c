//! `tod golden`: checks the golden vectors of the core (CRC-32 per stage of
//! `tod_core::detector::detect` on fixed inputs, [`crate::regression::golden`]) against the
//! checked-in file, naming the first stage that differs; `--update` rewrites the file and
//! prints which stages changed. Run from the repository root (the defaults are relative).

use crate::regression::golden;
use anyhow::{Context, Result};
use clap::Args as ClapArgs;
use std::path::PathBuf;
use std::time::Instant;

/// Arguments of `tod golden`.
#[derive(ClapArgs, Debug)]
pub struct Args {
    /// Rewrite the file with the vectors of this build (the only way it changes).
    #[arg(long)]
    pub update: bool,
    /// Model bundle the vectors are computed with.
    #[arg(long, default_value = "models/tod-default.todm")]
    pub model: PathBuf,
    /// The golden file.
    #[arg(long, default_value = golden::DEFAULT_FILE)]
    pub file: PathBuf,
}

/// Runs `tod golden`.
pub fn run(args: Args) -> Result<()> {
    let t = Instant::now();
    let bundle = std::fs::read(&args.model)
        .with_context(|| format!("{}: cannot read model bundle", args.model.display()))?;
    let got = golden::compute(&bundle).with_context(|| args.model.display().to_string())?;
    let old = match std::fs::read_to_string(&args.file) {
        Ok(text) => Some(golden::parse(&text).with_context(|| args.file.display().to_string())?),
        Err(e) if args.update && e.kind() == std::io::ErrorKind::NotFound => None,
        Err(e) => {
            return Err(e).with_context(|| {
                format!(
                    "{}: cannot read golden vectors (create them with `tod golden --update`)",
                    args.file.display()
                )
            })
        }
    };
    let secs = t.elapsed().as_secs_f64();
    if args.update {
        let changed = match &old {
            Some(o) => golden::differences(o, &got),
            None => got
                .iter()
                .map(|v| format!("{} (new file)", v.name))
                .collect(),
        };
        if let Some(dir) = args.file.parent() {
            std::fs::create_dir_all(dir)
                .with_context(|| format!("{}: cannot create", dir.display()))?;
        }
        let name = args.model.display().to_string();
        crate::output::write_text(&args.file, &golden::to_text(&got, &name))?;
        if changed.is_empty() {
            println!(
                "tod golden: no stage changed ({} vectors, {secs:.1} s); {} rewritten",
                got.len(),
                args.file.display()
            );
        } else {
            println!(
                "tod golden: {} of {} vectors changed; {} updated:",
                changed.len(),
                got.len(),
                args.file.display()
            );
            for c in &changed {
                println!("  {c}");
            }
        }
        return Ok(());
    }
    let expected = old.unwrap_or_default();
    golden::check(&expected, &got).with_context(|| args.file.display().to_string())?;
    println!(
        "tod golden: all {} vectors match {} ({secs:.1} s)",
        got.len(),
        args.file.display()
    );
    Ok(())
}
