//! Encoding an [`EdgeForest`] as the `EDGF` section of a model bundle, byte for byte as
//! `docs/model-format.md` specifies, and writing a whole `.todm` holding it.
//!
//! The encoder checks the forest against everything the core parser
//! (`tod_core::edge_forest::model`) validates, so a forest that encodes also parses, and an
//! inconsistent one is refused here with a message that names the tree, node or leaf.

use super::model::{EdgeForest, Node};
use crate::bundle::BundleWriter;
use anyhow::{bail, ensure, Context, Result};
use std::path::Path;
use tod_core::channels::CHANNELS;
use tod_core::edge_forest::features::{CELLS, FEATURES};

/// The section's tag.
pub const TAG: [u8; 4] = *b"EDGF";
/// Section version written.
pub const SECTION_VERSION: u32 = 1;
/// Channel format written: `tod_core::channels` as documented in `docs/fixed-point.md`.
pub const CHANNEL_FORMAT: u32 = 1;
/// Edge bands per leaf.
pub const BANDS: usize = 3;
/// Bytes of the section header.
pub const HEADER_LEN: usize = 48;

fn u32_of(n: usize, what: &str) -> Result<u32> {
    u32::try_from(n).with_context(|| format!("{what} ({n}) does not fit in u32"))
}

fn u16_of(n: usize, what: &str) -> Result<u16> {
    u16::try_from(n).with_context(|| format!("{what} ({n}) does not fit in u16"))
}

/// Checks `forest` for everything the format and the core parser require.
pub fn check(forest: &EdgeForest) -> Result<()> {
    let s = &forest.shape;
    let g = usize::from(s.out);
    ensure!(
        (1..=16).contains(&g),
        "output patch side {g} must be 1..=16"
    );
    ensure!(
        s.patch == 32 && s.shrink == 2 && s.stride == 2,
        "patch {}, shrink {}, stride {}: only 32, 2, 2 are supported",
        s.patch,
        s.shrink,
        s.stride
    );
    ensure!(!forest.trees.is_empty(), "the forest has no tree");
    let t = forest.trees.len();
    ensure!(
        s.trees_per_location >= 1 && usize::from(s.trees_per_location) <= t,
        "{} trees per location with {t} trees",
        s.trees_per_location
    );
    u16_of(t, "number of trees")?;
    let leaves = forest.leaves.len();
    for (ti, tree) in forest.trees.iter().enumerate() {
        ensure!(!tree.is_empty(), "tree {ti} has no node");
        for (ni, node) in tree.iter().enumerate() {
            match *node {
                Node::Leaf(l) => ensure!(
                    (l as usize) < leaves,
                    "tree {ti} node {ni}: leaf index {l} ≥ {leaves} leaves"
                ),
                Node::Split {
                    feature, left: lc, ..
                } => {
                    ensure!(
                        (feature as usize) < FEATURES,
                        "tree {ti} node {ni}: feature id {feature} ≥ {FEATURES}"
                    );
                    let lc = lc as usize;
                    ensure!(
                        lc > ni && lc + 1 < tree.len(),
                        "tree {ti} node {ni}: children {lc}, {} outside {}..{}",
                        lc + 1,
                        ni + 1,
                        tree.len()
                    );
                }
            }
        }
    }
    for (li, leaf) in forest.leaves.iter().enumerate() {
        ensure!(leaf.segments >= 1, "leaf {li} has no segment");
        ensure!(
            leaf.segmentation.len() == g * g,
            "leaf {li}: segmentation has {} labels, {} expected",
            leaf.segmentation.len(),
            g * g
        );
        if let Some(&bad) = leaf.segmentation.iter().find(|&&v| v >= leaf.segments) {
            bail!("leaf {li}: label {bad} ≥ {} segments", leaf.segments);
        }
        for (b, band) in leaf.bands.iter().enumerate() {
            if let Some(&bad) = band.iter().find(|&&p| usize::from(p) >= g * g) {
                bail!("leaf {li} band {b}: pixel {bad} ≥ {}", g * g);
            }
        }
    }
    Ok(())
}

/// Levels of child pairs laid out together by [`block_layout`].
pub const BLOCK_LEVELS: usize = 3;

/// The nodes of `tree` (root first) in the order the encoder writes them: blocks of
/// [`BLOCK_LEVELS`] levels, each block's child pairs breadth first, and the blocks below a
/// block's last level depth first, left to right. A walk then reads a few neighbouring cache
/// lines per block instead of one line per level, as in the trainer's breadth-first order:
/// on the shipped forest the edge detector is 4-8 % faster, with the same leaves everywhere
/// (`docs/edges.md`). Child indices are renumbered; every node still comes before its
/// children, and siblings stay adjacent. The order depends only on the tree's shape, so laying
/// out a laid-out tree changes nothing. A tree with nodes no walk reaches is kept as it is.
pub fn block_layout(tree: &[Node]) -> Vec<Node> {
    let left_of = |i: u32| match tree.get(i as usize) {
        Some(Node::Split { left, .. }) => Some(*left),
        _ => None,
    };
    let mut order = vec![0u32];
    let mut roots = vec![0u32];
    while let Some(root) = roots.pop() {
        let mut level = vec![root];
        for _ in 0..BLOCK_LEVELS {
            let mut next = Vec::with_capacity(2 * level.len());
            for &n in &level {
                if let Some(l) = left_of(n) {
                    order.extend([l, l + 1]);
                    next.extend([l, l + 1]);
                }
            }
            level = next;
        }
        // Pushed right to left, so the leftmost block below is laid out first.
        roots.extend(level.iter().rev().filter(|&&n| left_of(n).is_some()));
    }
    if tree.is_empty() || order.len() != tree.len() {
        return tree.to_vec();
    }
    let mut new_index = vec![0u32; tree.len()];
    for (new, &old) in order.iter().enumerate() {
        new_index[old as usize] = new as u32;
    }
    order
        .iter()
        .map(|&old| match tree[old as usize] {
            Node::Split {
                feature,
                threshold,
                left,
            } => Node::Split {
                feature,
                threshold,
                left: new_index[left as usize],
            },
            leaf => leaf,
        })
        .collect()
}

/// The `EDGF` section bytes of `forest`, each tree in [`block_layout`] order.
pub fn encode(forest: &EdgeForest) -> Result<Vec<u8>> {
    check(forest)?;
    let trees: Vec<Vec<Node>> = forest.trees.iter().map(|t| block_layout(t)).collect();
    let s = &forest.shape;
    let g = usize::from(s.out);
    let t = trees.len();
    let nodes: usize = trees.iter().map(Vec::len).sum();
    let leaves = forest.leaves.len();
    let pool: usize = forest
        .leaves
        .iter()
        .flat_map(|l| l.bands.iter().map(Vec::len))
        .sum();

    let mut out = Vec::with_capacity(
        HEADER_LEN
            + 4 * (t + 1)
            + 12 * nodes
            + 4 * (leaves * BANDS + 1)
            + leaves * (1 + g * g)
            + pool,
    );
    let p32 = |out: &mut Vec<u8>, v: u32| out.extend_from_slice(&v.to_le_bytes());
    let p16 = |out: &mut Vec<u8>, v: u16| out.extend_from_slice(&v.to_le_bytes());
    p32(&mut out, SECTION_VERSION);
    p32(&mut out, CHANNEL_FORMAT);
    p16(&mut out, s.patch);
    p16(&mut out, s.out);
    p16(&mut out, s.shrink);
    p16(&mut out, s.stride);
    p16(&mut out, CHANNELS as u16);
    p16(&mut out, CELLS as u16);
    p16(&mut out, u16_of(t, "number of trees")?);
    p16(&mut out, s.trees_per_location);
    p32(&mut out, FEATURES as u32);
    p32(&mut out, u32_of(nodes, "number of nodes")?);
    p32(&mut out, u32_of(leaves, "number of leaves")?);
    p32(&mut out, u32_of(pool, "edge-pixel pool length")?);
    p16(&mut out, BANDS as u16);
    p16(&mut out, 0);
    p32(&mut out, 0);
    debug_assert_eq!(out.len(), HEADER_LEN);

    // Tree starts.
    let mut start = 0usize;
    p32(&mut out, 0);
    for tree in &trees {
        start += tree.len();
        p32(&mut out, u32_of(start, "node index")?);
    }
    // Nodes, child indices made absolute.
    let mut base = 0usize;
    for tree in &trees {
        for node in tree {
            let (a, thr, child) = match *node {
                Node::Leaf(l) => (l, 0i32, 0u32),
                Node::Split {
                    feature,
                    threshold,
                    left,
                } => (
                    feature,
                    threshold,
                    u32_of(base + left as usize, "child index")?,
                ),
            };
            p32(&mut out, a);
            out.extend_from_slice(&thr.to_le_bytes());
            p32(&mut out, child);
        }
        base += tree.len();
    }
    // Band offsets.
    let mut off = 0usize;
    p32(&mut out, 0);
    for leaf in &forest.leaves {
        for band in &leaf.bands {
            off += band.len();
            p32(&mut out, u32_of(off, "band offset")?);
        }
    }
    // Segment counts, segmentations, pool.
    out.extend(forest.leaves.iter().map(|l| l.segments));
    for leaf in &forest.leaves {
        out.extend_from_slice(&leaf.segmentation);
    }
    for leaf in &forest.leaves {
        for band in &leaf.bands {
            out.extend_from_slice(band);
        }
    }
    Ok(out)
}

/// A whole `.todm` bundle holding only the `EDGF` section of `forest`.
pub fn bundle(forest: &EdgeForest) -> Result<Vec<u8>> {
    let mut w = BundleWriter::new();
    w.section(TAG, encode(forest)?)?;
    w.finish()
}

/// Writes [`bundle`] of `forest` to `path`.
pub fn write_bundle(forest: &EdgeForest, path: &Path) -> Result<()> {
    let bytes = bundle(forest)?;
    std::fs::write(path, bytes).with_context(|| format!("writing {}", path.display()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::edges::model::{ForestShape, Leaf};

    /// A random tree in the trainer's breadth-first order: each node splits with probability
    /// `p` while the tree is below `max` nodes; leaves numbered in order.
    fn random_tree(rng: &mut crate::rng::Rng, p: f64, max: usize) -> Vec<Node> {
        let mut nodes = vec![Node::Leaf(0)];
        let mut k = 0;
        let mut leaves = 0;
        while k < nodes.len() {
            if nodes.len() + 2 <= max && rng.chance(p) {
                nodes[k] = Node::Split {
                    feature: rng.below(64) as u32,
                    threshold: rng.below(100) as i32,
                    left: nodes.len() as u32,
                };
                nodes.extend([Node::Leaf(0), Node::Leaf(0)]);
            } else {
                nodes[k] = Node::Leaf(leaves);
                leaves += 1;
            }
            k += 1;
        }
        nodes
    }

    /// The leaf a walk reaches when feature `f` has value `values[f]`.
    fn walk(tree: &[Node], values: &[i32]) -> u32 {
        let mut i = 0;
        loop {
            match tree[i] {
                Node::Leaf(l) => return l,
                Node::Split {
                    feature,
                    threshold,
                    left,
                } => {
                    let go_right = values[feature as usize] >= threshold;
                    i = left as usize + usize::from(go_right);
                }
            }
        }
    }

    #[test]
    fn block_layout_keeps_every_walk_and_is_idempotent() {
        let mut rng = crate::rng::Rng::new(11);
        let mut reordered = 0;
        for case in 0..200 {
            let tree = random_tree(&mut rng, 0.5 + 0.45 * f64::from(case % 3) / 2.0, 400);
            let laid = block_layout(&tree);
            assert_eq!(laid.len(), tree.len());
            assert_eq!(block_layout(&laid), laid, "case {case}: not idempotent");
            reordered += usize::from(laid != tree);
            for (i, n) in laid.iter().enumerate() {
                if let Node::Split { left, .. } = n {
                    assert!(*left as usize > i && (*left as usize) + 1 < laid.len());
                }
            }
            for _ in 0..50 {
                let values: Vec<i32> = (0..64).map(|_| rng.below(100) as i32).collect();
                assert_eq!(walk(&laid, &values), walk(&tree, &values), "case {case}");
            }
        }
        // Trees of more than three levels are laid out differently from breadth first.
        assert!(reordered > 50, "only {reordered} of 200 trees reordered");
        // A node no walk reaches keeps the tree as it is.
        let orphan = vec![Node::Leaf(0), Node::Leaf(1), Node::Leaf(2)];
        assert_eq!(block_layout(&orphan), orphan);
    }

    /// One tree: a root split on feature 5 into two leaves.
    fn tiny() -> EdgeForest {
        let leaf = |seg: u8, band0: Vec<u8>| Leaf {
            segments: seg,
            segmentation: vec![0; 256],
            bands: [band0, vec![1], vec![]],
        };
        EdgeForest {
            shape: ForestShape {
                trees_per_location: 1,
                ..ForestShape::default()
            },
            trees: vec![vec![
                Node::Split {
                    feature: 5,
                    threshold: -3,
                    left: 1,
                },
                Node::Leaf(0),
                Node::Leaf(1),
            ]],
            leaves: vec![leaf(1, vec![0, 17]), leaf(2, vec![255])],
        }
    }

    #[test]
    fn layout_matches_the_format_page() {
        let b = encode(&tiny()).unwrap();
        let r32 = |at: usize| u32::from_le_bytes(b[at..at + 4].try_into().unwrap());
        let r16 = |at: usize| u16::from_le_bytes(b[at..at + 2].try_into().unwrap());
        assert_eq!((r32(0), r32(4)), (1, 1));
        assert_eq!([r16(8), r16(10), r16(12), r16(14)], [32, 16, 2, 2]);
        assert_eq!([r16(16), r16(18), r16(20), r16(22)], [13, 5, 1, 1]);
        assert_eq!([r32(24), r32(28), r32(32), r32(36)], [7228, 3, 2, 5]);
        assert_eq!((r16(40), r16(42), r32(44)), (3, 0, 0));
        // Tree starts 0, 3; the root node: feature 5, threshold -3, child 1.
        assert_eq!((r32(48), r32(52)), (0, 3));
        assert_eq!((r32(56), r32(60) as i32, r32(64)), (5, -3, 1));
        assert_eq!((r32(68), r32(76)), (0, 0));
        assert_eq!((r32(80), r32(88)), (1, 0));
        // Band offsets: leaf 0 bands of 2, 1, 0 pixels, leaf 1 of 1, 1, 0.
        let off: Vec<u32> = (0..7).map(|i| r32(92 + 4 * i)).collect();
        assert_eq!(off, [0, 2, 3, 3, 4, 5, 5]);
        let rest = &b[120..];
        assert_eq!(&rest[..2], &[1, 2]);
        assert_eq!(&rest[2 + 512..], &[0, 17, 1, 255, 1]);
    }

    #[test]
    fn rejects_inconsistent_forests() {
        let mut f = tiny();
        f.trees[0][0] = Node::Split {
            feature: 5,
            threshold: 0,
            left: 2,
        };
        assert!(encode(&f).unwrap_err().to_string().contains("children"));
        let mut f = tiny();
        f.trees[0][1] = Node::Leaf(9);
        assert!(encode(&f).unwrap_err().to_string().contains("leaf index"));
        let mut f = tiny();
        f.trees[0][0] = Node::Split {
            feature: FEATURES as u32,
            threshold: 0,
            left: 1,
        };
        assert!(encode(&f).unwrap_err().to_string().contains("feature"));
        let mut f = tiny();
        f.leaves[0].segmentation[3] = 1;
        assert!(encode(&f).unwrap_err().to_string().contains("label"));
        let mut f = tiny();
        f.leaves[0].segmentation.pop();
        assert!(encode(&f).is_err());
        let mut f = tiny();
        f.shape.trees_per_location = 2;
        assert!(encode(&f).is_err());
        assert!(bundle(&tiny()).is_ok());
    }

    /// Every field the core parser validates, damaged one at a time in an encoded section,
    /// gives `Malformed` with the matching reason.
    #[test]
    fn core_parser_rejects_each_inconsistency() {
        use tod_core::edge_forest::EdgeForestModel;
        use tod_core::ModelError;
        let good = encode(&tiny()).unwrap();
        let m = EdgeForestModel::parse(&good).unwrap();
        assert_eq!((m.trees(), m.nodes(), m.leaves(), m.out()), (1, 3, 2, 16));
        assert_eq!(m.bands(0, 0, 1), &[0, 17]);
        assert_eq!(m.bands(1, 0, 3), &[255, 1]);
        assert_eq!(m.segments(1), 2);
        assert_eq!(m.walk(0, |f| if f == 5 { -4 } else { 0 }), 0);
        assert_eq!(m.walk(0, |_| -3), 1);
        let put = |at: usize, v: u32| {
            let mut b = good.clone();
            b[at..at + 4].copy_from_slice(&v.to_le_bytes());
            b
        };
        let why = |b: &[u8]| match EdgeForestModel::parse(b) {
            Err(ModelError::Malformed { tag, what }) => {
                assert_eq!(&tag, b"EDGF");
                what
            }
            other => panic!("{other:?}"),
        };
        assert!(why(&put(0, 2)).contains("version"));
        assert!(why(&put(4, 2)).contains("channel format"));
        assert!(why(&put(28, 4)).contains("length"));
        assert!(why(&put(52, 2)).contains("tree starts"));
        assert!(why(&put(64, 2)).contains("child"));
        assert!(why(&put(64, 0x8000_0000)).contains("child"));
        assert!(why(&put(56, FEATURES as u32)).contains("feature"));
        assert!(why(&put(68, 2)).contains("leaf index"));
        assert!(why(&put(96, 9)).contains("band offsets"));
        assert!(why(&put(116, 4)).contains("band offsets"));
        let mut b = good.clone();
        b[120] = 0;
        assert!(why(&b).contains("segment"));
        let mut b = good.clone();
        b[122 + 7] = 1;
        assert!(why(&b).contains("label"));
        // Pool bytes are < 256 = g², so with g = 16 every value is valid; with g = 8 not.
        let mut f = tiny();
        f.shape.out = 8;
        for l in &mut f.leaves {
            l.segmentation.truncate(64);
            l.bands[0].retain(|&p| p < 64);
        }
        let mut b = encode(&f).unwrap();
        let n = b.len();
        b[n - 1] = 64;
        assert!(why(&b).contains("outside the output patch"));
        assert!(why(&good[..47]).contains("header"));
    }
}
