//! `tod train-edges`: trains the structured edge forest (spec §2.5) on BSDS500 train+val,
//! on road scenes in the Lost and Found layout, or on both, and writes it as the `EDGF`
//! section of a model bundle (`docs/model-format.md`, `docs/edges-training.md`).

use crate::bundle::BundleWriter;
use crate::dataset::bsds::Bsds;
use crate::dataset::laf;
use crate::edges::model::Node;
use crate::edges::train::{self, Progress, Source, TrainConfig};
use crate::output::check_file_writable;
use anyhow::{bail, Context, Result};
use clap::Args as ClapArgs;
use indicatif::ProgressBar;
use std::path::PathBuf;
use std::sync::Mutex;
use std::time::Instant;

/// BSDS500 splits used for training.
pub const BSDS_SPLITS: [&str; 2] = ["train", "val"];

/// Arguments of `tod train-edges`.
#[derive(ClapArgs, Debug)]
pub struct Args {
    /// BSDS500 folder (images/, segmentation/); its train and val splits are used.
    #[arg(long, required_unless_present = "dataset")]
    pub bsds: Option<PathBuf>,
    /// Dataset in the Lost and Found layout; segments are regions of equal (label, instance).
    #[arg(long)]
    pub dataset: Option<PathBuf>,
    /// Split of --dataset to train on.
    #[arg(long, default_value = "train")]
    pub split: String,
    /// Model bundle to write (.todm).
    #[arg(long)]
    pub out: PathBuf,
    /// TOML file with `TrainConfig` fields (missing fields take their defaults).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Trees (overrides the config).
    #[arg(long)]
    pub trees: Option<usize>,
    /// Positive and negative samples per tree, each (overrides the config).
    #[arg(long)]
    pub samples: Option<usize>,
    /// Maximum depth (overrides the config).
    #[arg(long)]
    pub max_depth: Option<usize>,
    /// Seed (overrides the config).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Use only the first N images (quick runs).
    #[arg(long)]
    pub limit: Option<usize>,
    /// Overwrite an existing --out.
    #[arg(long)]
    pub force: bool,
}

/// Progress bars for the two phases.
struct Bars {
    images: ProgressBar,
    trees: ProgressBar,
    /// When the last image was sampled.
    sampled: Mutex<Option<Instant>>,
}

impl Progress for Bars {
    fn image_done(&self) {
        self.images.inc(1);
        if self.images.position() == self.images.length().unwrap_or(0) {
            self.images.finish_and_clear();
            *self.sampled.lock().unwrap_or_else(|e| e.into_inner()) = Some(Instant::now());
        }
    }
    fn tree_done(&self) {
        self.trees.inc(1);
    }
}

/// Runs `tod train-edges`.
pub fn run(args: Args) -> Result<()> {
    check_file_writable(&args.out, args.force)?;
    let mut cfg = match &args.config {
        Some(p) => {
            let text = std::fs::read_to_string(p)
                .with_context(|| format!("{}: cannot read", p.display()))?;
            toml::from_str::<TrainConfig>(&text)
                .with_context(|| format!("{}: not a training config", p.display()))?
        }
        None => TrainConfig::default(),
    };
    if let Some(t) = args.trees {
        cfg.trees = t;
        cfg.trees_per_location = cfg.trees_per_location.min(t);
    }
    if let Some(s) = args.samples {
        cfg.positives = s;
        cfg.negatives = s;
    }
    if let Some(d) = args.max_depth {
        cfg.max_depth = d;
    }
    if let Some(s) = args.seed {
        cfg.seed = s;
    }
    cfg.validate()?;

    let mut sources = Vec::new();
    if let Some(root) = &args.bsds {
        sources.extend(Source::bsds(&Bsds::open(root)?, &BSDS_SPLITS)?);
    }
    if let Some(root) = &args.dataset {
        sources.extend(Source::laf(&laf::Dataset::open(root)?, &args.split)?);
    }
    if let Some(n) = args.limit {
        sources.truncate(n);
    }
    if sources.is_empty() {
        bail!("no training images (check --bsds / --dataset and --limit)");
    }

    let start = Instant::now();
    let bars = Bars {
        images: crate::progress::bar(sources.len() as u64, "sampling"),
        trees: crate::progress::bar(cfg.trees as u64, "trees"),
        sampled: Mutex::new(None),
    };
    let (forest, stats) = train::train(&sources, &cfg, &bars)?;
    bars.trees.finish_and_clear();
    let grown = Instant::now();
    let sampled = bars
        .sampled
        .lock()
        .unwrap_or_else(|e| e.into_inner())
        .unwrap_or(start);
    let section = train::encode(&forest)?;
    let mut w = BundleWriter::new();
    w.section(*b"EDGF", section)?;
    let bytes = w.finish()?;
    std::fs::write(&args.out, &bytes)
        .with_context(|| format!("{}: cannot write", args.out.display()))?;

    let nodes: usize = forest.trees.iter().map(Vec::len).sum();
    let depth_max = forest.trees.iter().map(|t| depth(t)).max().unwrap_or(0);
    println!(
        "trained {} trees on {} images: {} samples per tree on average ({} positive, {} negative)",
        forest.trees.len(),
        stats.images,
        (stats.positives.iter().sum::<usize>() + stats.negatives.iter().sum::<usize>())
            / forest.trees.len(),
        stats.positives.iter().sum::<usize>() / forest.trees.len(),
        stats.negatives.iter().sum::<usize>() / forest.trees.len(),
    );
    println!(
        "nodes {nodes}, leaves {}, deepest leaf {depth_max}; wrote {} ({} bytes) in {:.1} s",
        forest.leaves.len(),
        args.out.display(),
        bytes.len(),
        start.elapsed().as_secs_f64()
    );
    println!(
        "time: sampling {:.1} s, assembly and growth {:.1} s, encoding {:.1} s",
        (sampled - start).as_secs_f64(),
        (grown - sampled).as_secs_f64(),
        grown.elapsed().as_secs_f64()
    );
    Ok(())
}

/// Depth of the deepest leaf of a tree.
fn depth(tree: &[Node]) -> usize {
    let mut d = vec![0usize; tree.len()];
    let mut max = 0;
    for (i, n) in tree.iter().enumerate() {
        max = max.max(d[i]);
        if let Node::Split { left, .. } = *n {
            d[left as usize] = d[i] + 1;
            d[left as usize + 1] = d[i] + 1;
        }
    }
    max
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::edges::train::tests::tiny_bsds;
    use tod_core::bundle::Bundle;

    fn args(bsds: PathBuf, out: PathBuf, force: bool) -> Args {
        Args {
            bsds: Some(bsds),
            dataset: None,
            split: "train".into(),
            out,
            config: None,
            trees: Some(2),
            samples: Some(40),
            max_depth: None,
            seed: None,
            limit: None,
            force,
        }
    }

    #[test]
    fn writes_a_bundle_and_refuses_to_overwrite_it() {
        // Training reads the train and val splits: give the tiny folder a one-image val split.
        let dir = tiny_bsds("cmd", 2);
        for d in ["images", "segmentation", "boundaries"] {
            std::fs::create_dir_all(dir.join(d).join("val")).unwrap();
        }
        let from = |d: &str, f: &str| dir.join(d).join("train").join(f);
        let to = |d: &str, f: &str| dir.join(d).join("val").join(f);
        std::fs::copy(from("images", "000.jpg"), to("images", "900.jpg")).unwrap();
        std::fs::copy(
            from("segmentation", "000_0.png"),
            to("segmentation", "900_0.png"),
        )
        .unwrap();
        let out = dir.join("m.todm");
        run(args(dir.clone(), out.clone(), false)).unwrap();
        let bytes = std::fs::read(&out).unwrap();
        assert!(Bundle::parse(&bytes).unwrap().section(*b"EDGF").is_ok());
        let e = format!(
            "{:#}",
            run(args(dir.clone(), out.clone(), false)).unwrap_err()
        );
        assert!(e.contains("m.todm") && e.contains("--force"), "{e}");
        run(args(dir.clone(), out.clone(), true)).unwrap();
        assert_eq!(std::fs::read(&out).unwrap(), bytes, "same seed, same bytes");
        let e = format!(
            "{:#}",
            run(args(dir.join("nope"), dir.join("n.todm"), false)).unwrap_err()
        );
        assert!(e.contains("nope"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
