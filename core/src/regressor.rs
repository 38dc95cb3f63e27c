//! The random-forest regressor over proposal features (spec §7), parsed zero-copy from a
//! bundle's `RFRG` section (`docs/model-format.md`).
//!
//! Takes feature vectors (`[i32; 20]`, Q16.16, [`crate::proposal_features`]); gives one score
//! per box, **u16 Q0.16** (65535 = 1, saturating): the rounded mean of the trees' leaf values,
//! each leaf the mean IoU target of its training samples quantised to Q0.16.
//!
//! [`RegressionForest::parse`] validates once the header, the exact section length, the tree
//! starts, every child index (inside its tree and after its node, so every walk ends) and every
//! feature id and leaf value, so [`RegressionForest::predict`] indexes without failing.

use crate::bundle::{read_i32, read_u16, read_u32, Bundle};
use crate::error::ModelError;
use crate::proposal_features::PROPOSAL_FEATURES;
use crate::Error;

/// The section's tag.
pub const TAG: [u8; 4] = *b"RFRG";
/// Section version this build reads.
pub const SECTION_VERSION: u32 = 1;
/// Feature format this build computes (1 = `proposal_features` as documented there).
pub const FEATURE_FORMAT: u32 = 1;
/// Bytes of the section header.
pub const HEADER_LEN: usize = 16;
/// Bytes of one node record.
pub const NODE_LEN: usize = 12;
/// Most trees: keeps the sum of leaf values inside a `u32`.
pub const MAX_TREES: usize = 65535;

/// One node, decoded.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct NodeRecord {
    /// Feature id of a split; leaf value (u16 Q0.16) of a leaf.
    pub a: u32,
    /// Threshold of a split (go left iff feature < threshold), in the feature's Q16.16; 0 for
    /// a leaf.
    pub threshold: i32,
    /// Absolute index of the left child (right = left + 1); 0 for a leaf.
    pub child: u32,
}

/// A validated regression forest over the bytes of its `RFRG` section.
#[derive(Clone, Copy, Debug)]
pub struct RegressionForest<'a> {
    data: &'a [u8],
    trees: usize,
    nodes: usize,
    nodes_at: usize,
}

const fn bad(what: &'static str) -> ModelError {
    ModelError::Malformed { tag: TAG, what }
}

impl<'a> RegressionForest<'a> {
    /// The forest of a validated bundle (its `RFRG` section).
    pub fn from_bundle(bundle: &Bundle<'a>) -> Result<Self, ModelError> {
        Self::parse(bundle.section(TAG)?)
    }

    /// Validates `section`, the bytes of an `RFRG` section.
    pub fn parse(section: &'a [u8]) -> Result<Self, ModelError> {
        if section.len() < HEADER_LEN {
            return Err(bad("shorter than its header"));
        }
        let r16 = |at| read_u16(section, at).map_or(0, usize::from);
        let r32 = |at| read_u32(section, at).map_or(0, |v| v as usize);
        if r32(0) != SECTION_VERSION as usize {
            return Err(bad("unsupported section version"));
        }
        if r32(4) != FEATURE_FORMAT as usize {
            return Err(bad("thresholds quantised for another feature format"));
        }
        if r16(8) != PROPOSAL_FEATURES {
            return Err(bad("feature count differs from this build"));
        }
        let trees = r16(10);
        if trees == 0 {
            return Err(bad("no tree"));
        }
        let nodes = r32(12);
        let nodes_at = HEADER_LEN + (trees + 1) * 4;
        let end = nodes
            .checked_mul(NODE_LEN)
            .and_then(|n| n.checked_add(nodes_at))
            .ok_or(bad("section length overflows"))?;
        if end != section.len() {
            return Err(bad("section length differs from its counts"));
        }
        let f = Self {
            data: section,
            trees,
            nodes,
            nodes_at,
        };
        f.validate()?;
        Ok(f)
    }

    fn validate(&self) -> Result<(), ModelError> {
        if self.tree_start(0) != 0 || self.tree_start(self.trees) != self.nodes {
            return Err(bad("tree starts do not span the nodes"));
        }
        for t in 0..self.trees {
            let (lo, hi) = (self.tree_start(t), self.tree_start(t + 1));
            if hi <= lo {
                return Err(bad("tree starts not strictly increasing"));
            }
            for i in lo..hi {
                let n = self.node(i);
                if n.child == 0 {
                    if n.a > u32::from(u16::MAX) || n.threshold != 0 {
                        return Err(bad("leaf value above 65535 or leaf threshold not 0"));
                    }
                } else {
                    let c = n.child as usize;
                    if c <= i || c + 1 >= hi {
                        return Err(bad("child index outside its tree or not after its node"));
                    }
                    if n.a as usize >= PROPOSAL_FEATURES {
                        return Err(bad("feature id out of range"));
                    }
                }
            }
        }
        Ok(())
    }

    fn tree_start(&self, t: usize) -> usize {
        read_u32(self.data, HEADER_LEN + 4 * t).map_or(0, |v| v as usize)
    }

    /// Trees.
    pub fn trees(&self) -> usize {
        self.trees
    }

    /// Nodes of all trees.
    pub fn nodes(&self) -> usize {
        self.nodes
    }

    /// Node `i` (absolute index); a zero record past the end.
    pub fn node(&self, i: usize) -> NodeRecord {
        let at = self.nodes_at + NODE_LEN * i;
        NodeRecord {
            a: read_u32(self.data, at).unwrap_or(0),
            threshold: read_i32(self.data, at + 4).unwrap_or(0),
            child: read_u32(self.data, at + 8).unwrap_or(0),
        }
    }

    /// The leaf value (u16 Q0.16) tree `t` gives `f`.
    pub fn tree_value(&self, t: usize, f: &[i32; PROPOSAL_FEATURES]) -> u16 {
        let mut i = self.tree_start(t);
        loop {
            let n = self.node(i);
            if n.child == 0 {
                return n.a as u16;
            }
            let v = f.get(n.a as usize).copied().unwrap_or(0);
            i = n.child as usize + usize::from(v >= n.threshold);
        }
    }

    /// The forest's score of `f`: the mean of the trees' leaf values, rounded, u16 Q0.16.
    pub fn predict(&self, f: &[i32; PROPOSAL_FEATURES]) -> u16 {
        let sum: u32 = (0..self.trees)
            .map(|t| u32::from(self.tree_value(t, f)))
            .sum();
        let t = self.trees as u32;
        ((sum + t / 2) / t) as u16
    }
}

/// Scores every feature vector into `out` (`out.len() ≥ feats.len()`).
pub fn score(
    forest: &RegressionForest<'_>,
    feats: &[[i32; PROPOSAL_FEATURES]],
    out: &mut [u16],
) -> Result<(), Error> {
    if out.len() < feats.len() {
        return Err(Error::BufferTooSmall {
            needed: feats.len(),
            got: out.len(),
        });
    }
    for (f, o) in feats.iter().zip(out.iter_mut()) {
        *o = forest.predict(f);
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    extern crate std;
    use super::*;
    use std::vec::Vec;

    /// Encodes (tree starts, nodes) as a section.
    fn section(trees: &[&[(u32, i32, u32)]]) -> Vec<u8> {
        let mut s = Vec::new();
        let n: usize = trees.iter().map(|t| t.len()).sum();
        s.extend_from_slice(&SECTION_VERSION.to_le_bytes());
        s.extend_from_slice(&FEATURE_FORMAT.to_le_bytes());
        s.extend_from_slice(&(PROPOSAL_FEATURES as u16).to_le_bytes());
        s.extend_from_slice(&(trees.len() as u16).to_le_bytes());
        s.extend_from_slice(&(n as u32).to_le_bytes());
        let mut start = 0u32;
        for t in trees {
            s.extend_from_slice(&start.to_le_bytes());
            start += t.len() as u32;
        }
        s.extend_from_slice(&start.to_le_bytes());
        let mut base = 0u32;
        for t in trees {
            for &(a, th, c) in t.iter() {
                let c = if c == 0 { 0 } else { c + base };
                s.extend_from_slice(&a.to_le_bytes());
                s.extend_from_slice(&th.to_le_bytes());
                s.extend_from_slice(&c.to_le_bytes());
            }
            base += t.len() as u32;
        }
        s
    }

    /// Tree 0: f7 < 0.5 ? 0.2 : (f2 < 0.25 ? 0.4 : 1.0); tree 1: f0 < 0 ? 0 : 0.6.
    /// (child indices relative to the tree in the builder, absolute in the section).
    fn two_trees() -> Vec<u8> {
        section(&[
            &[
                (7, 32768, 1),
                (13107, 0, 0),
                (2, 16384, 3),
                (26214, 0, 0),
                (65535, 0, 0),
            ],
            &[(0, 0, 1), (0, 0, 0), (39321, 0, 0)],
        ])
    }

    #[test]
    fn hand_made_forest_predicts_by_hand() {
        let bytes = two_trees();
        let f = RegressionForest::parse(&bytes).unwrap();
        assert_eq!((f.trees(), f.nodes()), (2, 8));
        let mut x = [0i32; PROPOSAL_FEATURES];
        // f7 = 0.25 -> 13107; f0 = 0 -> right -> 39321. Mean (13107 + 39321) / 2 = 26214.
        x[7] = 16384;
        assert_eq!(f.predict(&x), 26214);
        // f7 = 0.5 exactly goes right; f2 = 0.1 -> 26214; f0 = -1 -> 0 : 13107.
        x[7] = 32768;
        x[2] = 6554;
        x[0] = -1;
        assert_eq!(f.predict(&x), 13107);
        // f2 = 0.25 -> 65535, f0 = 5 -> 39321: (104856 + 1) / 2 = 52428.
        x[2] = 16384;
        x[0] = 5;
        assert_eq!(f.predict(&x), 52428);
        let mut out = [0u16; 2];
        score(&f, &[x, [0; PROPOSAL_FEATURES]], &mut out).unwrap();
        assert_eq!(out, [52428, (13107 + 39321) / 2]);
        assert!(score(&f, &[x, x, x], &mut out).is_err());
    }

    #[test]
    fn inconsistent_sections_are_rejected() {
        let good = two_trees();
        // Version and feature format.
        for (at, v) in [(0usize, 2u32), (4, 9)] {
            let mut b = good.clone();
            b[at..at + 4].copy_from_slice(&v.to_le_bytes());
            assert!(RegressionForest::parse(&b).is_err());
        }
        let nodes_at = HEADER_LEN + 3 * 4;
        let set = |node: usize, field: usize, v: u32| {
            let mut b = good.clone();
            let at = nodes_at + node * NODE_LEN + field;
            b[at..at + 4].copy_from_slice(&v.to_le_bytes());
            RegressionForest::parse(&b).map(|_| ())
        };
        assert!(set(0, 8, 4).is_err(), "children 4, 5 leave tree 0");
        assert!(set(2, 8, 2).is_err(), "child not after its node");
        assert!(set(0, 0, 20).is_err(), "feature 20");
        assert!(set(1, 0, 65536).is_err(), "leaf value");
        assert!(set(1, 4, 1).is_err(), "leaf threshold");
        assert!(set(5, 8, 0).is_ok(), "a root leaf is a valid tree");
        assert!(RegressionForest::parse(&good[..good.len() - 1]).is_err());
        assert!(RegressionForest::parse(&[]).is_err());
    }
}
