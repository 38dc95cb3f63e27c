//! Writes a bundle's edge forest as an OpenCV `ximgproc` structured-edge model (YAML), so the
//! same trees can be timed in OpenCV's implementation on this machine (`scripts/opencv-edges.sh`,
//! `docs/edges.md`, "Against OpenCV").
//!
//! `cargo run --release --example opencv_model -- BUNDLE.todm OUT.yml`
//!
//! What carries over:
//! - Feature ids need no change: both lay a patch out channel by channel, column-major inside
//!   the channel, and number the self-similarity pairs the same way on the same 5x5 grid.
//! - Thresholds are converted from the core's integer formats to real units by the float
//!   reference's channel scales (`host/src/reference/edges.rs`: LUV / 65536, gradient
//!   magnitude and histograms / 2048); a pairwise feature has its channel's scale.
//! - OpenCV reads one node count for every tree, so shorter trees are padded with leaves no
//!   walk reaches.
//! - Only band 0 of each leaf is written: OpenCV has no sharpening, so it votes like the core
//!   at `--sharpen 0`. Its edge bins are column-major, the core's row-major.

use anyhow::{bail, Context, Result};
use std::fmt::Write as _;
use tod_core::bundle::Bundle;
use tod_core::channels::CHANNELS;
use tod_core::edge_forest::model::EdgeForestModel;
use tod_host::edges::model::Node;
use tod_host::reference::edges::{channel_scale, feature_channel, forest_of_model};

/// One YAML list item holding a flow sequence.
fn item<T: std::fmt::Display>(out: &mut String, values: impl Iterator<Item = T>) {
    out.push_str("   - [ ");
    for (i, v) in values.enumerate() {
        if i > 0 {
            out.push_str(", ");
        }
        let _ = write!(out, "{v}");
    }
    out.push_str(" ]\n");
}

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.len() != 2 {
        bail!("usage: opencv_model BUNDLE.todm OUT.yml");
    }
    let bytes = std::fs::read(&args[0]).with_context(|| format!("{}: cannot read", args[0]))?;
    let bundle = Bundle::parse(&bytes).map_err(|e| anyhow::anyhow!("{}: {e}", args[0]))?;
    let model =
        EdgeForestModel::from_bundle(&bundle).map_err(|e| anyhow::anyhow!("{}: {e}", args[0]))?;
    let forest = forest_of_model(&model);
    let g = usize::from(forest.shape.out);
    if CHANNELS != 13 || g != 16 || forest.shape.patch != 32 {
        bail!(
            "{}: only the 32/16 patch, 13-channel forest is supported",
            args[0]
        );
    }
    let nodes = forest.trees.iter().map(Vec::len).max().unwrap_or(0);
    let mut childs = String::new();
    let mut ids = String::new();
    let mut thrs = String::new();
    let mut bounds = vec![0usize];
    let mut bins = Vec::new();
    for tree in &forest.trees {
        let mut c = Vec::with_capacity(nodes);
        let mut f = Vec::with_capacity(nodes);
        let mut t = Vec::with_capacity(nodes);
        for i in 0..nodes {
            match tree.get(i) {
                Some(Node::Split {
                    feature,
                    threshold,
                    left,
                }) => {
                    // OpenCV goes to `child − 1` below the threshold, `child` otherwise, both
                    // counted from the tree's root: the core's left child is `left`.
                    c.push(left + 1);
                    f.push(*feature);
                    t.push(
                        f64::from(*threshold) / channel_scale(feature_channel(*feature as usize)),
                    );
                }
                Some(Node::Leaf(leaf)) => {
                    c.push(0);
                    f.push(0);
                    t.push(0.0);
                    let band = &forest.leaves[*leaf as usize].bands[0];
                    bins.extend(band.iter().map(|&p| {
                        let (r, col) = (usize::from(p) / g, usize::from(p) % g);
                        col * g + r
                    }));
                }
                None => {
                    c.push(0);
                    f.push(0);
                    t.push(0.0);
                }
            }
            bounds.push(bins.len());
        }
        item(&mut childs, c.into_iter());
        item(&mut ids, f.into_iter());
        item(&mut thrs, t.into_iter().map(|v| format!("{v:e}")));
    }
    let mut out = String::from("%YAML:1.0\n---\noptions:\n");
    for (k, v) in [
        ("stride", forest.shape.stride),
        ("shrinkNumber", forest.shape.shrink),
        ("patchSize", forest.shape.patch),
        ("patchInnerSize", forest.shape.out),
        ("numberOfGradientOrientations", 4),
        ("gradientSmoothingRadius", 0),
        ("regFeatureSmoothingRadius", 2),
        ("ssFeatureSmoothingRadius", 8),
        ("gradientNormalizationRadius", 4),
        ("selfsimilarityGridSize", 5),
        ("numberOfTrees", forest.trees.len() as u16),
        ("numberOfTreesToEvaluate", forest.shape.trees_per_location),
    ] {
        let _ = writeln!(out, "   {k}: {v}");
    }
    out.push_str("childs:\n");
    out.push_str(&childs);
    out.push_str("featureIds:\n");
    out.push_str(&ids);
    out.push_str("thresholds:\n");
    out.push_str(&thrs);
    out.push_str("edgeBoundaries:\n");
    item(&mut out, bounds.into_iter());
    out.push_str("edgeBins:\n");
    item(&mut out, bins.into_iter());
    std::fs::write(&args[1], out).with_context(|| format!("{}: cannot write", args[1]))?;
    println!(
        "{}: {} trees of {} nodes (padded), {} trees per location",
        args[1],
        forest.trees.len(),
        nodes,
        forest.shape.trees_per_location
    );
    Ok(())
}
