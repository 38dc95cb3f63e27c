//! f64 reference of the superpixel affinities (`tod_core::affinity`): per atomic edge of
//! regions s and t, over every forest window and tree, the pixel pairs (one of s, one of t)
//! that the leaf's segmentation puts in one segment, out of all such pairs; the boundary
//! strength is one minus that ratio (1 for an edge no window sees).
//!
//! Written from the definition with ordinary collections: a map from a region pair to its
//! counts, and per window a map from (segment, region) to pixels. The core's sampling is
//! kept (every `ROW_STEP`-th grid row, every `PIXEL_STEP`-th window row and column), and so
//! is its one limit: a window counts at most `MAX_LOCAL` regions, the first ones met in
//! raster order.

use super::edges::leaf_grid;
use crate::edges::model::EdgeForest;
use std::collections::HashMap;
use tod_core::affinity::{MAX_LOCAL, PIXEL_STEP, ROW_STEP};
use tod_core::atomic_edges::AtomicEdge;
use tod_core::edge_forest::pad::PAD;

/// `(same, pairs)` pixel-pair counts per atomic edge of `table` for a `w` x `h` layer's
/// `labels`, under the leaves `(gw, gh, leaves)` (as [`leaf_grid`] returns them; given, so
/// that the counting can be checked apart from the tree walks).
pub fn pair_counts(
    forest: &EdgeForest,
    (gw, gh, leaves): (usize, usize, &[usize]),
    labels: &[u16],
    w: usize,
    h: usize,
    table: &[AtomicEdge],
) -> Vec<(u64, u64)> {
    let g = usize::from(forest.shape.out);
    let per = usize::from(forest.shape.trees_per_location);
    let off = PAD - (32 - g) / 2;
    let index: HashMap<(u16, u16), usize> = table
        .iter()
        .enumerate()
        .map(|(k, e)| ((e.a, e.b), k))
        .collect();
    let mut counts = vec![(0u64, 0u64); table.len()];
    for r in (0..gh).step_by(ROW_STEP) {
        for c in 0..gw {
            // The window's sampled pixels inside the layer whose region is among the first MAX_LOCAL.
            let mut regions: Vec<u16> = Vec::new();
            let mut pixels: Vec<(usize, u16)> = Vec::new();
            for i in (0..g).step_by(PIXEL_STEP) {
                for j in (0..g).step_by(PIXEL_STEP) {
                    let (y, x) = (
                        (2 * r + i) as isize - off as isize,
                        (2 * c + j) as isize - off as isize,
                    );
                    if y < 0 || x < 0 || y as usize >= h || x as usize >= w {
                        continue;
                    }
                    let l = labels[y as usize * w + x as usize];
                    if !regions.contains(&l) {
                        if regions.len() == MAX_LOCAL {
                            continue;
                        }
                        regions.push(l);
                    }
                    pixels.push((i * g + j, l));
                }
            }
            for t in 0..per {
                let leaf = &forest.leaves[leaves[(r * gw + c) * per + t]];
                let mut by_segment: HashMap<(u8, u16), u64> = HashMap::new();
                let mut by_region: HashMap<u16, u64> = HashMap::new();
                for &(p, l) in &pixels {
                    *by_segment.entry((leaf.segmentation[p], l)).or_default() += 1;
                    *by_region.entry(l).or_default() += 1;
                }
                for (a, &s) in regions.iter().enumerate() {
                    for &t in &regions[a + 1..] {
                        let key = (s.min(t), s.max(t));
                        let Some(&k) = index.get(&key) else { continue };
                        let same: u64 = (0..=255u8)
                            .map(|sg| {
                                by_segment.get(&(sg, s)).copied().unwrap_or(0)
                                    * by_segment.get(&(sg, t)).copied().unwrap_or(0)
                            })
                            .sum();
                        counts[k].0 += same;
                        counts[k].1 += by_region[&s] * by_region[&t];
                    }
                }
            }
        }
    }
    counts
}

/// Boundary strength `1 − A_st` in [0, 1] per atomic edge of a `w` x `h` layer (`rgb`,
/// `labels`), with the leaves the float channels reach (1 where no window sees the edge).
pub fn boundary_strength(
    forest: &EdgeForest,
    rgb: &[[u8; 3]],
    labels: &[u16],
    w: usize,
    h: usize,
    table: &[AtomicEdge],
) -> Vec<f64> {
    let (gw, gh, leaves) = leaf_grid(forest, rgb, w, h);
    strength_of_counts(&pair_counts(forest, (gw, gh, &leaves), labels, w, h, table))
}

/// `1 − same / pairs` per edge (1 where `pairs` is 0).
pub fn strength_of_counts(counts: &[(u64, u64)]) -> Vec<f64> {
    counts
        .iter()
        .map(|&(same, pairs)| {
            if pairs == 0 {
                1.0
            } else {
                1.0 - same as f64 / pairs as f64
            }
        })
        .collect()
}
