//! A minimal writer of the `EDGF` section (`docs/model-format.md`) for the trainer, kept
//! private until the shared encoder lands; it checks only what it needs to lay bytes out.

use crate::edges::model::{EdgeForest, Node};
use anyhow::{bail, ensure, Result};
use tod_core::channels::CHANNELS;
use tod_core::edge_forest::features::{CELLS, FEATURES};

/// Section version written.
const VERSION: u32 = 1;
/// Channel format: `tod_core::channels` as documented in `docs/fixed-point.md`.
const CHANNEL_FORMAT: u32 = 1;
/// Edge bands per leaf.
const BANDS: usize = 3;

/// The `EDGF` section bytes of `forest`.
pub(crate) fn encode(forest: &EdgeForest) -> Result<Vec<u8>> {
    let s = &forest.shape;
    let g2 = usize::from(s.out) * usize::from(s.out);
    ensure!(s.out <= 16, "output patch side {} > 16", s.out);
    let n_nodes: usize = forest.trees.iter().map(Vec::len).sum();
    let pool: usize = forest
        .leaves
        .iter()
        .map(|l| l.bands.iter().map(Vec::len).sum::<usize>())
        .sum();
    let mut out = Vec::new();
    let u16le = |o: &mut Vec<u8>, v: u16| o.extend_from_slice(&v.to_le_bytes());
    let u32le = |o: &mut Vec<u8>, v: u32| o.extend_from_slice(&v.to_le_bytes());
    u32le(&mut out, VERSION);
    u32le(&mut out, CHANNEL_FORMAT);
    for v in [
        s.patch,
        s.out,
        s.shrink,
        s.stride,
        CHANNELS as u16,
        CELLS as u16,
    ] {
        u16le(&mut out, v);
    }
    u16le(&mut out, u16::try_from(forest.trees.len())?);
    u16le(&mut out, s.trees_per_location);
    u32le(&mut out, FEATURES as u32);
    u32le(&mut out, u32::try_from(n_nodes)?);
    u32le(&mut out, u32::try_from(forest.leaves.len())?);
    u32le(&mut out, u32::try_from(pool)?);
    u16le(&mut out, BANDS as u16);
    u16le(&mut out, 0);
    u32le(&mut out, 0);
    let mut start = 0u32;
    u32le(&mut out, 0);
    for t in &forest.trees {
        start += u32::try_from(t.len())?;
        u32le(&mut out, start);
    }
    let mut base = 0u32;
    for t in &forest.trees {
        for (i, node) in t.iter().enumerate() {
            let (a, thr, child) = match *node {
                Node::Leaf(l) => {
                    ensure!(
                        (l as usize) < forest.leaves.len(),
                        "leaf index {l} out of range"
                    );
                    (l, 0, 0)
                }
                Node::Split {
                    feature,
                    threshold,
                    left,
                } => {
                    if left as usize <= i || left as usize + 1 >= t.len() {
                        bail!("node {i}: child {left} not after it inside its tree");
                    }
                    (feature, threshold, base + left)
                }
            };
            u32le(&mut out, a);
            out.extend_from_slice(&thr.to_le_bytes());
            u32le(&mut out, child);
        }
        base += t.len() as u32;
    }
    let mut off = 0u32;
    u32le(&mut out, 0);
    for l in &forest.leaves {
        for b in &l.bands {
            off += b.len() as u32;
            u32le(&mut out, off);
        }
    }
    for l in &forest.leaves {
        out.push(l.segments);
    }
    for l in &forest.leaves {
        ensure!(l.segmentation.len() == g2, "leaf segmentation is not g x g");
        out.extend_from_slice(&l.segmentation);
    }
    for l in &forest.leaves {
        for b in &l.bands {
            out.extend_from_slice(b);
        }
    }
    Ok(out)
}
