//! The structured edge forest, parsed zero-copy from a bundle's `EDGF` section
//! (`docs/model-format.md`).
//!
//! [`EdgeForestModel::parse`] validates once everything detection relies on: the header values
//! this build supports, the exact section length, increasing tree starts, every child index
//! inside its tree and greater than its node (so every walk ends inside the tree), feature ids,
//! leaf indices, band offsets, segment labels and pool pixels. The accessors then decode the
//! little-endian fields on the fly, with no alignment assumption (an `include_bytes!` model has
//! alignment 1), and never fail on a parsed model.

use super::features::{CELLS, FEATURES};
use super::rows;
use crate::bundle::{read_i32, read_u16, read_u32, Bundle};
use crate::channels::CHANNELS;
use crate::error::{Error, ModelError};

/// The section's tag.
pub const TAG: [u8; 4] = *b"EDGF";
/// Section version this build reads.
pub const SECTION_VERSION: u32 = 1;
/// Channel format this build computes (`crate::channels`).
pub const CHANNEL_FORMAT: u32 = 1;
/// Bytes of the section header.
pub const HEADER_LEN: usize = 48;
/// Bytes of one node record.
pub const NODE_LEN: usize = 12;
/// Edge bands per leaf.
pub const BANDS: usize = 3;
/// Image patch side this build supports (pixels).
pub const IMAGE_PATCH: usize = 32;
/// Channel shrink this build supports.
pub const SHRINK: usize = 2;
/// Detection stride this build supports (pixels).
pub const STRIDE: usize = 2;
/// Largest output patch side (pool entries are bytes, so g² ≤ 256).
pub const MAX_OUT: usize = 16;
/// Most trees evaluated per location: keeps the per-pixel vote count,
/// `(g / stride)² · trees per location`, inside a `u16`.
pub const MAX_TREES_PER_LOCATION: usize = 255;

/// One node of a tree, decoded.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct NodeRecord {
    /// Feature id of a split, leaf index of a leaf.
    pub a: u32,
    /// Threshold of a split: go left iff the feature value is below it.
    pub threshold: i32,
    /// Absolute index of the left child (right = left + 1); 0 for a leaf.
    pub child: u32,
}

/// A validated edge forest over the bytes of its `EDGF` section.
#[derive(Clone, Copy, Debug)]
pub struct EdgeForestModel<'a> {
    data: &'a [u8],
    out: usize,
    trees: usize,
    trees_per_location: usize,
    nodes: usize,
    leaves: usize,
    pool: usize,
    starts_at: usize,
    nodes_at: usize,
    offsets_at: usize,
    counts_at: usize,
    segs_at: usize,
    pool_at: usize,
    /// Per sharpening level s = 1, 2: whether every two-segment leaf's vote bands 0..=s hold
    /// each pixel once and every pixel a relabelling of bands 0..s can leave with a
    /// 4-neighbour of the other label ([`Self::votes_cover_edges`]).
    covers: [bool; 2],
}

const fn bad(what: &'static str) -> ModelError {
    ModelError::Malformed { tag: TAG, what }
}

impl<'a> EdgeForestModel<'a> {
    /// The forest of a validated bundle (its `EDGF` section).
    pub fn from_bundle(bundle: &Bundle<'a>) -> Result<Self, ModelError> {
        Self::parse(bundle.section(TAG)?)
    }

    /// Validates `data`, the bytes of an `EDGF` section.
    pub fn parse(data: &'a [u8]) -> Result<Self, ModelError> {
        if data.len() < HEADER_LEN {
            return Err(bad("shorter than its header"));
        }
        let r16 = |at| read_u16(data, at).map_or(0, usize::from);
        let r32 = |at| read_u32(data, at).map_or(0, |v| v as usize);
        if r32(0) != SECTION_VERSION as usize {
            return Err(bad("unsupported section version"));
        }
        if r32(4) != CHANNEL_FORMAT as usize {
            return Err(bad("thresholds quantised for another channel format"));
        }
        let out = r16(10);
        if r16(8) != IMAGE_PATCH || r16(12) != SHRINK || r16(14) != STRIDE {
            return Err(bad("unsupported patch size, shrink or stride"));
        }
        if out == 0 || out > MAX_OUT || out % STRIDE != 0 {
            return Err(bad("unsupported output patch side"));
        }
        if r16(16) != CHANNELS || r16(18) != CELLS || r32(24) != FEATURES {
            return Err(bad(
                "channel, cell or feature count differs from this build",
            ));
        }
        let trees = r16(20);
        let per_location = r16(22);
        if trees == 0 || per_location == 0 || per_location > trees {
            return Err(bad("tree counts"));
        }
        if per_location > MAX_TREES_PER_LOCATION {
            return Err(bad("too many trees per location"));
        }
        if r16(40) != BANDS || r16(42) != 0 || r32(44) != 0 {
            return Err(bad("band count or reserved fields"));
        }
        let (nodes, leaves, pool) = (r32(28), r32(32), r32(36));
        // Exact length, in checked arithmetic (the counts come from the file).
        let g2 = out * out;
        let parts = [
            (trees + 1).checked_mul(4),
            nodes.checked_mul(NODE_LEN),
            leaves
                .checked_mul(BANDS)
                .and_then(|n| n.checked_add(1))
                .and_then(|n| n.checked_mul(4)),
            Some(leaves),
            leaves.checked_mul(g2),
            Some(pool),
        ];
        let mut at = [0usize; 7];
        at[0] = HEADER_LEN;
        for (i, p) in parts.iter().enumerate() {
            at[i + 1] = p
                .and_then(|p| at[i].checked_add(p))
                .ok_or(bad("section length overflows"))?;
        }
        if at[6] != data.len() {
            return Err(bad("section length differs from its counts"));
        }
        let m = Self {
            data,
            out,
            trees,
            trees_per_location: per_location,
            nodes,
            leaves,
            pool,
            starts_at: at[0],
            nodes_at: at[1],
            offsets_at: at[2],
            counts_at: at[3],
            segs_at: at[4],
            pool_at: at[5],
            covers: [false; 2],
        };
        m.validate()?;
        let mut m = m;
        m.covers = m.two_segment_cover();
        Ok(m)
    }

    /// For s = 1, 2: true when every two-segment leaf satisfies, with E its segmentation's
    /// edge pixels (a 4-neighbour of the other label), R its bands 0..s (relabelled) and V
    /// its bands 0..=s (voted): V lists no pixel twice and E ∪ R ∪ N(R) ⊆ V. A relabelling
    /// changes only pixels of R, so a pixel with a differing neighbour afterwards is in E, in
    /// R or next to R: then the vote pixels of the leaf are exactly its edge pixels after the
    /// relabelling.
    fn two_segment_cover(&self) -> [bool; 2] {
        let g = self.out;
        let mut covers = [true; 2];
        for l in 0..self.leaves {
            if self.segments(l) != 2 {
                continue;
            }
            let edges = rows::edge_rows(&rows::label_rows(self.segmentation(l), g), g);
            for (s, cover) in covers.iter_mut().enumerate() {
                let (relabelled, _) = rows::pixel_rows(self.bands(l, 0, s + 1), g);
                let (voted, once) = rows::pixel_rows(self.bands(l, 0, s + 2), g);
                let reach = rows::union(&edges, &rows::grow(&relabelled, g));
                *cover &= once && rows::within(&reach, &voted);
            }
            if covers == [false; 2] {
                break;
            }
        }
        covers
    }

    /// Whether, at sharpening level `sharpen` (1 or 2), the vote pixels of every two-segment
    /// leaf are exactly the edge pixels of its relabelled segmentation (see `parse`): a
    /// property of the trained bands (band 0 the segmentation's boundary, bands 1 and 2 rings
    /// around it) checked at parse, which lets detection vote from the bit rows directly.
    pub fn votes_cover_edges(&self, sharpen: u8) -> bool {
        match sharpen {
            1 | 2 => self.covers[usize::from(sharpen) - 1],
            _ => false,
        }
    }

    fn validate(&self) -> Result<(), ModelError> {
        // Tree starts: 0, strictly increasing, N.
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
                    if n.a as usize >= self.leaves {
                        return Err(bad("leaf index out of range"));
                    }
                } else {
                    let c = n.child as usize;
                    if c <= i || c + 1 >= hi {
                        return Err(bad("child index outside its tree or not after its node"));
                    }
                    if n.a as usize >= FEATURES {
                        return Err(bad("feature id out of range"));
                    }
                }
            }
        }
        // Band offsets: 0, non-decreasing, P.
        let mut prev = 0usize;
        for i in 0..=self.leaves * BANDS {
            let o = self.offset(i);
            if (i == 0 && o != 0) || o < prev {
                return Err(bad("band offsets not non-decreasing from 0"));
            }
            prev = o;
        }
        if prev != self.pool {
            return Err(bad("band offsets do not end at the pool length"));
        }
        let g2 = self.out * self.out;
        let counts = self.bytes(self.counts_at, self.leaves);
        for (l, &k) in counts.iter().enumerate() {
            if k == 0 {
                return Err(bad("leaf with no segment"));
            }
            if self.segmentation(l).iter().any(|&s| s >= k) {
                return Err(bad("segment label not below the segment count"));
            }
        }
        if self
            .bytes(self.pool_at, self.pool)
            .iter()
            .any(|&p| usize::from(p) >= g2)
        {
            return Err(bad("edge pixel outside the output patch"));
        }
        Ok(())
    }

    fn bytes(&self, at: usize, len: usize) -> &'a [u8] {
        self.data.get(at..at.saturating_add(len)).unwrap_or(&[])
    }

    fn offset(&self, i: usize) -> usize {
        read_u32(self.data, self.offsets_at + 4 * i).map_or(0, |v| v as usize)
    }

    /// Output patch side g (pixels).
    pub fn out(&self) -> usize {
        self.out
    }

    /// Image patch side (pixels).
    pub fn patch(&self) -> usize {
        IMAGE_PATCH
    }

    /// Trees T.
    pub fn trees(&self) -> usize {
        self.trees
    }

    /// Trees evaluated per location.
    pub fn trees_per_location(&self) -> usize {
        self.trees_per_location
    }

    /// The same forest evaluated with `n` trees per location instead of the bundle's count:
    /// the trees do not depend on it, so fewer trees trade accuracy for time (`docs/edges.md`,
    /// "Trees per location"). Errors unless 1 ≤ `n` ≤ [`Self::trees`] (and
    /// ≤ [`MAX_TREES_PER_LOCATION`]); the result equals a bundle stored with `n`.
    pub fn with_trees_per_location(self, n: usize) -> Result<Self, Error> {
        if n == 0 || n > self.trees || n > MAX_TREES_PER_LOCATION {
            return Err(Error::ParameterOutOfRange);
        }
        Ok(Self {
            trees_per_location: n,
            ..self
        })
    }

    /// Nodes of all trees.
    pub fn nodes(&self) -> usize {
        self.nodes
    }

    /// Leaves L.
    pub fn leaves(&self) -> usize {
        self.leaves
    }

    /// First node of tree `t` (`t ≤ T`; `start(T) = N`); 0 past the end.
    pub fn tree_start(&self, t: usize) -> usize {
        read_u32(self.data, self.starts_at + 4 * t).map_or(0, |v| v as usize)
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

    /// Walks tree `t` from its root, `value(feature id)` giving each split's feature value,
    /// and returns the leaf index reached (0 for a tree past the end).
    #[inline]
    pub fn walk(&self, t: usize, mut value: impl FnMut(usize) -> i32) -> usize {
        // The node records as one slice, so that a visit is one bounds check and a 12-byte
        // decode.
        let nodes = self.bytes(self.nodes_at, NODE_LEN * self.nodes);
        let mut k = self.tree_start(t);
        // Every child index is greater than its node, so this ends within the tree's nodes.
        for _ in 0..self.nodes {
            let Some(rec) = nodes
                .get(NODE_LEN * k..)
                .and_then(|r| r.first_chunk::<NODE_LEN>())
            else {
                return 0;
            };
            let a = u32::from_le_bytes([rec[0], rec[1], rec[2], rec[3]]);
            let threshold = i32::from_le_bytes([rec[4], rec[5], rec[6], rec[7]]);
            let child = u32::from_le_bytes([rec[8], rec[9], rec[10], rec[11]]);
            if child == 0 {
                return a as usize;
            }
            let left = value(a as usize) < threshold;
            k = child as usize + usize::from(!left);
        }
        0
    }

    /// Walks `L` trees at once, a node of each per step, and returns the leaf index each
    /// reaches: the same leaves as [`Self::walk`] of each tree (for trees `t < T`). The walks
    /// are independent chains of loads (node record, feature, next record), so interleaving
    /// them lets the memory latencies overlap. While every walk is at the same node (the
    /// same tree at neighbouring locations shares the first splits of its paths), that
    /// node's record is read once for all. A walk that has reached its leaf stays there (its
    /// record is read again, and `value` is called with the leaf index, whose result is
    /// ignored) until every walk has; `value(lane, id)` must accept any `id`.
    #[inline]
    pub fn walk_lanes<const L: usize>(
        &self,
        trees: [usize; L],
        mut value: impl FnMut(usize, usize) -> i32,
    ) -> [usize; L] {
        // The records as 12-byte arrays, so that a visit is one bounds check.
        let nodes: &[[u8; NODE_LEN]] =
            bytemuck::try_cast_slice(self.bytes(self.nodes_at, NODE_LEN * self.nodes))
                .unwrap_or(&[]);
        let decode = |k: usize| match nodes.get(k) {
            Some(rec) => (
                u32::from_le_bytes([rec[0], rec[1], rec[2], rec[3]]),
                i32::from_le_bytes([rec[4], rec[5], rec[6], rec[7]]),
                u32::from_le_bytes([rec[8], rec[9], rec[10], rec[11]]),
            ),
            None => (0, 0, 0),
        };
        let mut k = trees.map(|t| self.tree_start(t));
        // Together while every walk takes the same branch: one record per step. Every child
        // index is greater than its node, so this ends within `nodes` steps.
        if let Some(&start) = k.first() {
            if k.iter().all(|&x| x == start) {
                let mut at = start;
                for _ in 0..=self.nodes {
                    let (a, threshold, child) = decode(at);
                    if child == 0 {
                        return [a as usize; L];
                    }
                    let mut right = [false; L];
                    for (lane, r) in right.iter_mut().enumerate() {
                        *r = value(lane, a as usize) >= threshold;
                    }
                    let next = child as usize;
                    if right.iter().all(|&r| r) {
                        at = next + 1;
                    } else if right.iter().all(|&r| !r) {
                        at = next;
                    } else {
                        k = right.map(|r| next + usize::from(r));
                        break;
                    }
                }
            }
        }
        let mut leaf = [0usize; L];
        // Every child index is greater than its node, so each walk reaches its leaf within
        // `nodes` steps.
        for _ in 0..=self.nodes {
            let mut active = false;
            for lane in 0..L {
                let (a, threshold, child) = decode(k[lane]);
                let left = value(lane, a as usize) < threshold;
                let split = child != 0;
                let next = child as usize + usize::from(!left);
                k[lane] = if split { next } else { k[lane] };
                leaf[lane] = a as usize;
                active |= split;
            }
            if !active {
                return leaf;
            }
        }
        [0; L]
    }

    /// Segment count of leaf `l` (≥ 1; 1 past the end).
    pub fn segments(&self, l: usize) -> u8 {
        self.data
            .get(self.counts_at + l)
            .copied()
            .unwrap_or(1)
            .max(1)
    }

    /// The g x g segmentation of leaf `l`, row-major (empty past the end).
    pub fn segmentation(&self, l: usize) -> &'a [u8] {
        let g2 = self.out * self.out;
        if l >= self.leaves {
            return &[];
        }
        self.bytes(self.segs_at + l * g2, g2)
    }

    /// Edge pixels (row-major indices < g²) of bands `lo..hi` of leaf `l`: bands are
    /// consecutive in the pool, so a band range is one slice.
    pub fn bands(&self, l: usize, lo: usize, hi: usize) -> &'a [u8] {
        if l >= self.leaves || lo > hi || hi > BANDS {
            return &[];
        }
        let (a, b) = (self.offset(l * BANDS + lo), self.offset(l * BANDS + hi));
        self.bytes(self.pool_at + a, b.saturating_sub(a))
    }
}
