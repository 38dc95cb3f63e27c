//! `tod train`: trains every model of the pipeline on a dataset in the Lost and Found layout
//! and writes one bundle (`crate::train`). The edge forest comes from a given edge bundle
//! (`tod train-edges` makes one; the shipped default is `models/edges-bsds.todm`).

use crate::dataset::laf::Dataset;
use crate::output::check_file_writable;
use crate::train::{self, TrainParams};
use anyhow::{bail, Context, Result};
use clap::Args as ClapArgs;
use std::path::PathBuf;
use std::time::Instant;
use tod_core::config::FusionMode;
use tod_core::detector::DetectorConfig;

/// Arguments of `tod train`.
#[derive(ClapArgs, Debug)]
pub struct Args {
    /// Dataset root in the Lost and Found layout.
    #[arg(long)]
    pub dataset: PathBuf,
    /// Split to train on.
    #[arg(long, default_value = "train")]
    pub split: String,
    /// Bundle to write (.todm).
    #[arg(long)]
    pub out: PathBuf,
    /// Bundle whose edge forest (EDGF section) the pipeline uses.
    #[arg(long, default_value = "models/edges-bsds.todm")]
    pub edges: PathBuf,
    /// Number of pseudo-distance layers K (1..=4).
    #[arg(long, default_value_t = 4, value_parser = clap::value_parser!(u8).range(1..=4))]
    pub layers: u8,
    /// Working-scale shift per layer, near to far, comma separated (-1 half, 0, 1 doubled),
    /// e.g. `0,0,0,1` processes the farthest layer upscaled x2.
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    pub shifts: Vec<i8>,
    /// Edge fusion: `paper` (far to near) or `release` (every layer crops the full sum).
    #[arg(long, default_value = "paper")]
    pub fusion: String,
    /// The baseline: a bundle whose proposals are searched on the fused edges themselves (no
    /// superpixels, no occlusion classifier); with `--layers 1` it is the single-layer
    /// edges + Edge Boxes + regressor baseline.
    #[arg(long)]
    pub plain_edges: bool,
    /// The release blend's U is the superpixels' ultrametric contour map (greedy merging by
    /// mean boundary strength) instead of the fused strength on boundary pixels; stored in
    /// the bundle (CONF flags bit 1), so `tod detect` uses it too.
    #[arg(long)]
    pub ucm: bool,
    /// With --ucm: the UCM merges by the boundary strength 1 − A_st, the superpixels'
    /// affinities under the edge forest's leaf segmentations (the release's UCM), instead of
    /// the mean fused strength along each atomic edge; CONF flags bit 2. Computes the edge
    /// channels a second time per layer: slower.
    #[arg(long, requires = "ucm")]
    pub ucm_affinity: bool,
    /// Each layer's proposal search keeps to the centre rows and sizes of its own cluster's
    /// training obstacles (widened; per-layer limits in the size prior, SPRI version 2)
    /// instead of every size its region's rows admit: fewer windows, far less search time.
    #[arg(long)]
    pub layer_prior: bool,
    /// Each layer's occlusion map is raised to its fused edge map wherever that is stronger
    /// (CONF flags bit 3), so the proposal search still sees outlines no superpixel boundary
    /// follows: the low-contrast top of an obstacle against the road. May be added to a
    /// --geometry bundle's flags (the floor changes neither the layers nor the memory).
    #[arg(long, conflicts_with = "plain_edges")]
    pub fused_floor: bool,
    /// The nearest region R_1 also covers the training frames' drivable area (free-space
    /// label) from its top row down, not only the training obstacles: an obstacle can stand
    /// anywhere on the road, also where no training obstacle stood. Farther regions are
    /// unchanged.
    #[arg(long)]
    pub near_road: bool,
    /// Copy the frame size, camera, layers (regions, scales), fusion, flags and size prior of
    /// this bundle instead of learning them; only the occlusion classifier and the regressor
    /// are trained on --dataset. Keeps a deployed bundle's speed and memory while training
    /// on other or more frames. The dataset's frames must be the bundle's size.
    #[arg(long, conflicts_with_all = ["layers", "shifts", "fusion", "plain_edges", "ucm", "ucm_affinity", "layer_prior", "near_road"])]
    pub geometry: Option<PathBuf>,
    /// Trees of the regression forest.
    #[arg(long)]
    pub trees: Option<usize>,
    /// Seed of the regression forest.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Use only the first N training frames.
    #[arg(long)]
    pub limit: Option<usize>,
    /// Overwrite an existing --out.
    #[arg(long)]
    pub force: bool,
}

/// The fusion mode named on the command line.
pub fn fusion_mode(name: &str) -> Result<FusionMode> {
    match name {
        "paper" => Ok(FusionMode::FarToNear),
        "release" => Ok(FusionMode::FullCrop),
        other => bail!("--fusion {other}: expected `paper` or `release`"),
    }
}

/// Runs `tod train`.
pub fn run(args: Args) -> Result<()> {
    check_file_writable(&args.out, args.force)?;
    let ds = Dataset::open(&args.dataset)?;
    let mut params = TrainParams {
        fusion: fusion_mode(&args.fusion)?,
        shifts: args.shifts.clone(),
        plain_edges: args.plain_edges,
        ucm_contours: args.ucm,
        ucm_affinity: args.ucm_affinity,
        fused_floor: args.fused_floor,
        layer_prior: args.layer_prior,
        near_road: args.near_road,
        geometry: args.geometry.clone(),
        limit: args.limit,
        ..TrainParams::default()
    };
    params.layers.layers = args.layers as usize;
    if let Some(t) = args.trees {
        params.forest.trees = t;
    }
    if let Some(s) = args.seed {
        params.forest.seed = s;
    }
    let t = Instant::now();
    let (bytes, summary) = train::train(
        &ds,
        &args.split,
        &args.edges,
        &params,
        &DetectorConfig::default(),
    )?;
    std::fs::write(&args.out, &bytes)
        .with_context(|| format!("{}: cannot write", args.out.display()))?;
    println!(
        "trained on {} frames ({} obstacles) in {:.1} s → {} ({} bytes)",
        summary.frames,
        summary.obstacles,
        t.elapsed().as_secs_f64(),
        args.out.display(),
        bytes.len()
    );
    let prior = tod_core::bundle::Bundle::parse(&bytes)
        .ok()
        .and_then(|b| tod_core::proposals::SizePrior::from_bundle(&b).ok());
    for (k, l) in summary.layers.iter().enumerate() {
        let limit = prior
            .and_then(|p| p.layer_limit(k))
            .map(|b| {
                format!(
                    "; searches centre rows {}..{}, h {}-{}, w {}-{}",
                    b.row_lo, b.row_hi, b.h_lo, b.h_hi, b.w_lo, b.w_hi
                )
            })
            .unwrap_or_default();
        println!(
            "  layer {}: x {} y {} w {} h {} shift {}{limit}",
            k + 1,
            l.rect.x,
            l.rect.y,
            l.rect.w,
            l.rect.h,
            l.shift
        );
    }
    println!(
        "  occlusion classifier: {} atomic edges ({} positive); regressor: {} samples, {:.0} proposals per frame",
        summary.atomic_edges.0,
        summary.atomic_edges.1,
        summary.regressor_samples,
        summary.proposals_per_frame
    );
    Ok(())
}
