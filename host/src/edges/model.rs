//! The structured edge forest as plain data, shared by the trainer (which builds it), the
//! encoder (which writes it as the `EDGF` section of `docs/model-format.md`) and the float
//! reference (which runs it).
//!
//! Thresholds are already integers in the feature's domain: the trainer computes features with
//! `tod_core::edge_forest::features::value` on `tod_core::channels` output, so quantisation is
//! exact by construction.

/// Shape parameters of a forest (the `EDGF` header's fixed fields).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ForestShape {
    /// Image patch side in pixels (32).
    pub patch: u16,
    /// Output patch side g in pixels (16).
    pub out: u16,
    /// Channel downsampling (2).
    pub shrink: u16,
    /// Detection stride in pixels (2).
    pub stride: u16,
    /// Trees evaluated per location (4).
    pub trees_per_location: u16,
}

impl Default for ForestShape {
    fn default() -> Self {
        Self {
            patch: 32,
            out: 16,
            shrink: 2,
            stride: 2,
            trees_per_location: 4,
        }
    }
}

/// One node of a tree.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Node {
    /// Go to `left` when `feature value < threshold`, else to `left + 1`. `left` is the index
    /// of the left child inside the same tree's node list, greater than this node's index.
    Split {
        /// Feature id (< `tod_core::edge_forest::features::FEATURES`).
        feature: u32,
        /// Integer threshold in the feature's domain.
        threshold: i32,
        /// Index of the left child in the tree's node list.
        left: u32,
    },
    /// A leaf: index into [`EdgeForest::leaves`].
    Leaf(u32),
}

/// A leaf's structured output.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Leaf {
    /// Number of segments (≥ 1).
    pub segments: u8,
    /// The g x g segmentation, row-major, labels < `segments`.
    pub segmentation: Vec<u8>,
    /// Edge pixels (row-major indices < g²) of band 0 (boundary, 2 px), band 1 and band 2
    /// (dilation rings).
    pub bands: [Vec<u8>; 3],
}

/// A structured edge forest.
#[derive(Clone, Debug, PartialEq, Eq, Default)]
pub struct EdgeForest {
    /// Patch geometry.
    pub shape: ForestShape,
    /// Trees, each a node list with the root at index 0.
    pub trees: Vec<Vec<Node>>,
    /// Leaves of all trees.
    pub leaves: Vec<Leaf>,
}
