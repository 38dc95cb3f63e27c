//! Training of the proposal regression forest (spec §7) and its `RFRG` bundle section.
//!
//! - Targets: [`box_iou_with_instances`], the IoU of a box with the ground-truth instance masks,
//!   `|M∩B| / (|M| + |B| − |M∩B|)`, maximised over instances.
//! - Samples per image: [`select_samples`] (the top-2 IoU proposals per instance as positives,
//!   low-IoU proposals on the road as negatives, plus the ground-truth boxes).
//! - Forest: [`train`], CART regression trees on bootstrap samples, `mtry` features tried per
//!   split, splits maximising the variance reduction, with thresholds in the features' own
//!   integer domain (Q16.16, `tod_core::proposal_features`), so the core's integer comparison
//!   routes a feature vector exactly as training did. Trees are independent: tree `t` draws
//!   from `Rng::stream(seed, t)` and rayon's order-preserving map collects them, so the forest
//!   is the same for any thread count.
//! - [`encode`] writes the forest as the `RFRG` section `docs/model-format.md` specifies.

use crate::dataset::laf::GroundTruth;
use crate::dataset::layout::{LABEL_FIRST_OBSTACLE, LABEL_FREE};
use crate::rng::Rng;
use rayon::prelude::*;
use std::collections::BTreeMap;
use tod_core::proposal_features::PROPOSAL_FEATURES;
use tod_core::regressor::{FEATURE_FORMAT, HEADER_LEN, SECTION_VERSION};
use tod_core::Rect;

pub use tod_core::regressor::TAG;

/// The instance ids of a frame's obstacle pixels, row-major: the instance map's value where the
/// label is an obstacle class (≥ 2), 0 elsewhere. Instance maps in the Lost and Found layout
/// store plain class ids on free-space and ignored pixels (see `dataset::laf`), which are not
/// obstacle instances.
pub fn obstacle_instance_ids(gt: &GroundTruth) -> Vec<u16> {
    gt.labels
        .pixels()
        .zip(gt.instances.pixels())
        .map(|(l, i)| {
            if l.0[0] >= LABEL_FIRST_OBSTACLE {
                i.0[0]
            } else {
                0
            }
        })
        .collect()
}

/// The instance masks of one frame: every distinct non-zero value of a row-major `u16` map is
/// one instance, 0 is background. Pass [`obstacle_instance_ids`] for a Lost and Found frame.
#[derive(Clone, Debug)]
pub struct InstanceMasks<'a> {
    ids: &'a [u16],
    width: usize,
    /// Pixel count |M| per instance id.
    areas: BTreeMap<u16, u64>,
}

impl<'a> InstanceMasks<'a> {
    /// Counts the instances of `ids` (`width` pixels per row).
    pub fn new(ids: &'a [u16], width: usize) -> Self {
        let mut areas = BTreeMap::new();
        for &i in ids.iter().filter(|&&i| i != 0) {
            *areas.entry(i).or_insert(0) += 1;
        }
        Self { ids, width, areas }
    }

    /// Instance ids and their pixel counts, by id.
    pub fn areas(&self) -> impl Iterator<Item = (u16, u64)> + '_ {
        self.areas.iter().map(|(&i, &a)| (i, a))
    }

    /// IoU of `b` with every instance it overlaps, by id. |B| is the box's full area `w·h`;
    /// only the part inside the map can meet a mask.
    pub fn ious(&self, b: Rect) -> Vec<(u16, f64)> {
        let height = self.ids.len().checked_div(self.width).unwrap_or(0);
        let mut inter: BTreeMap<u16, u64> = BTreeMap::new();
        let x1 = (b.right() as usize).min(self.width);
        let y1 = (b.bottom() as usize).min(height);
        for y in (b.y as usize).min(y1)..y1 {
            let row = &self.ids[y * self.width..(y + 1) * self.width];
            for &i in &row[(b.x as usize).min(x1)..x1] {
                if i != 0 {
                    *inter.entry(i).or_insert(0) += 1;
                }
            }
        }
        inter
            .into_iter()
            .map(|(i, n)| {
                let m = self.areas[&i];
                (i, n as f64 / (m + b.area() - n) as f64)
            })
            .collect()
    }

    /// The largest IoU of `b` with any instance (0 with none).
    pub fn max_iou(&self, b: Rect) -> f64 {
        self.ious(b).into_iter().map(|(_, v)| v).fold(0.0, f64::max)
    }
}

/// IoU of box `b` with the instance masks of `instance_ids` (row-major, `width` per row; every
/// distinct non-zero value is one instance, see [`InstanceMasks`]),
/// `|M∩B| / (|M| + |B| − |M∩B|)`, the maximum over instances; 0 when it meets none.
pub fn box_iou_with_instances(b: Rect, instance_ids: &[u16], width: usize) -> f64 {
    InstanceMasks::new(instance_ids, width).max_iou(b)
}

/// True when the centre pixel of `b` is labelled free space (`labels` row-major, `width` per
/// row): the "on road" test of the negatives.
pub fn centre_on_road(labels: &[u8], width: usize, b: Rect) -> bool {
    let (cx, cy) = ((b.x + b.w / 2) as usize, (b.y + b.h / 2) as usize);
    cx < width && labels.get(cy * width + cx) == Some(&LABEL_FREE)
}

/// How [`select_samples`] picks a frame's training samples.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SampleParams {
    /// Best proposals per instance taken as positives. Default 2 (the release).
    pub positives_per_instance: usize,
    /// Negatives must have a maximum IoU below this. Default 0.1: clearly not an obstacle box.
    pub negative_max_iou: f64,
    /// Most negatives per frame, drawn at random. Default 30: about ten per positive on a
    /// frame with one or two obstacles, so the forest sees both ends.
    pub negatives_per_frame: usize,
    /// Add each instance's ground-truth box as a sample. Default true (the release).
    pub ground_truth_boxes: bool,
}

impl Default for SampleParams {
    fn default() -> Self {
        Self {
            positives_per_instance: 2,
            negative_max_iou: 0.1,
            negatives_per_frame: 30,
            ground_truth_boxes: true,
        }
    }
}

/// Where a sample's box comes from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SampleSource {
    /// The proposal at this index of the frame's list.
    Proposal(usize),
    /// The ground-truth box of this instance id (no edge-box score: objectness 0).
    GroundTruth(u16),
}

/// One training sample: a box and its regression target.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sample {
    /// Where the box comes from.
    pub source: SampleSource,
    /// The box, frame pixels.
    pub rect: Rect,
    /// Target: maximum IoU with the instance masks.
    pub target: f64,
}

/// A frame's training samples (spec §7): for every instance the `positives_per_instance`
/// proposals with the highest IoU with it (IoU > 0; ties: the earlier proposal), then up to
/// `negatives_per_frame` proposals drawn with `rng` from those with maximum IoU below
/// `negative_max_iou` for which `on_road` holds, then the bounding box of every instance's
/// mask. Each proposal appears at most once; targets are the maximum IoU over instances.
pub fn select_samples(
    boxes: &[Rect],
    masks: &InstanceMasks<'_>,
    on_road: &dyn Fn(Rect) -> bool,
    params: &SampleParams,
    rng: &mut Rng,
) -> Vec<Sample> {
    let ious: Vec<Vec<(u16, f64)>> = boxes.iter().map(|&b| masks.ious(b)).collect();
    let max: Vec<f64> = ious
        .iter()
        .map(|v| v.iter().map(|p| p.1).fold(0.0, f64::max))
        .collect();
    let mut chosen = vec![false; boxes.len()];
    let mut out = Vec::new();
    for (id, _) in masks.areas() {
        let mut cands: Vec<(usize, f64)> = ious
            .iter()
            .enumerate()
            .filter_map(|(i, v)| v.iter().find(|p| p.0 == id).map(|p| (i, p.1)))
            .collect();
        cands.sort_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0)));
        for &(i, _) in cands.iter().take(params.positives_per_instance) {
            if !chosen[i] {
                chosen[i] = true;
                out.push(Sample {
                    source: SampleSource::Proposal(i),
                    rect: boxes[i],
                    target: max[i],
                });
            }
        }
    }
    let mut negs: Vec<usize> = (0..boxes.len())
        .filter(|&i| !chosen[i] && max[i] < params.negative_max_iou && on_road(boxes[i]))
        .collect();
    // Partial Fisher-Yates: the first k of a random permutation, in drawn order.
    let k = params.negatives_per_frame.min(negs.len());
    for j in 0..k {
        let r = j + rng.below((negs.len() - j) as u64) as usize;
        negs.swap(j, r);
        let i = negs[j];
        out.push(Sample {
            source: SampleSource::Proposal(i),
            rect: boxes[i],
            target: max[i],
        });
    }
    if params.ground_truth_boxes {
        for (id, _) in masks.areas() {
            if let Some(r) = mask_bbox(masks, id) {
                out.push(Sample {
                    source: SampleSource::GroundTruth(id),
                    rect: r,
                    target: masks.max_iou(r),
                });
            }
        }
    }
    out
}

/// Bounding box of instance `id`'s pixels.
fn mask_bbox(masks: &InstanceMasks<'_>, id: u16) -> Option<Rect> {
    let w = masks.width;
    let (mut x0, mut y0, mut x1, mut y1) = (usize::MAX, usize::MAX, 0, 0);
    for (k, _) in masks.ids.iter().enumerate().filter(|p| *p.1 == id) {
        let (x, y) = (k % w, k / w);
        x0 = x0.min(x);
        y0 = y0.min(y);
        x1 = x1.max(x);
        y1 = y1.max(y);
    }
    (x0 != usize::MAX).then(|| {
        Rect::new(
            x0 as u32,
            y0 as u32,
            (x1 - x0 + 1) as u32,
            (y1 - y0 + 1) as u32,
        )
    })
}

/// Forest hyper-parameters.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ForestParams {
    /// Trees. Default 50 (the release).
    pub trees: usize,
    /// Features tried per split. Default 6 (the release).
    pub mtry: usize,
    /// Fewest samples in a leaf. Default 5 (the release's minimum node size).
    pub min_leaf: usize,
    /// Deepest node (the root has depth 0). Default 30: far beyond what 5-sample leaves reach
    /// on tens of thousands of samples, a guard rather than a regulariser.
    pub max_depth: usize,
    /// Seed of the per-tree streams.
    pub seed: u64,
}

impl Default for ForestParams {
    fn default() -> Self {
        Self {
            trees: 50,
            mtry: 6,
            min_leaf: 5,
            max_depth: 30,
            seed: 1,
        }
    }
}

/// One node of a trained tree.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Node {
    /// A leaf: the mean target of its training samples.
    Leaf(f64),
    /// A split: go to `left` iff `x[feature] < threshold` (Q16.16), else to `left + 1`.
    Split {
        /// Feature id (< 20).
        feature: u8,
        /// Threshold in the feature's Q16.16 integer domain.
        threshold: i32,
        /// Index of the left child in the tree (> this node's).
        left: u32,
    },
}

/// A trained forest: trees of nodes, the root first, with float leaf means.
#[derive(Clone, Debug, PartialEq)]
pub struct TrainedForest {
    /// The trees.
    pub trees: Vec<Vec<Node>>,
}

impl TrainedForest {
    /// Walks one tree; `go_left(feature, threshold)` decides each split.
    pub fn tree_value(tree: &[Node], go_left: impl Fn(usize, i32) -> bool) -> f64 {
        let mut i = 0;
        loop {
            match tree[i] {
                Node::Leaf(v) => return v,
                Node::Split {
                    feature,
                    threshold,
                    left,
                } => {
                    i = left as usize + usize::from(!go_left(feature as usize, threshold));
                }
            }
        }
    }

    /// The mean of the float leaves for integer features (as the core routes them).
    pub fn predict(&self, x: &[i32; PROPOSAL_FEATURES]) -> f64 {
        let s: f64 = self
            .trees
            .iter()
            .map(|t| Self::tree_value(t, |f, th| x[f] < th))
            .sum();
        s / self.trees.len() as f64
    }
}

/// Grows one tree on the bootstrap sample of `Rng::stream(seed, index)`.
fn grow_tree(x: &[[i32; PROPOSAL_FEATURES]], y: &[f64], p: &ForestParams, index: u64) -> Vec<Node> {
    let mut rng = Rng::stream(p.seed, index);
    let n = x.len();
    let mut idx: Vec<u32> = (0..n).map(|_| rng.below(n as u64) as u32).collect();
    let mut nodes = vec![Node::Leaf(0.0)];
    let mut work = Vec::new();
    grow(x, y, p, &mut rng, &mut idx, 0, 0, &mut nodes, &mut work);
    nodes
}

/// Fills `nodes[at]` with the subtree of the samples `idx`.
#[allow(clippy::too_many_arguments)]
fn grow(
    x: &[[i32; PROPOSAL_FEATURES]],
    y: &[f64],
    p: &ForestParams,
    rng: &mut Rng,
    idx: &mut [u32],
    at: usize,
    depth: usize,
    nodes: &mut Vec<Node>,
    work: &mut Vec<(i32, f64)>,
) {
    let n = idx.len();
    let sum: f64 = idx.iter().map(|&i| y[i as usize]).sum();
    let mean = sum / n.max(1) as f64;
    let leaf = Node::Leaf(mean);
    if n < 2 * p.min_leaf.max(1) || depth >= p.max_depth {
        nodes[at] = leaf;
        return;
    }
    // Features to try: the first mtry of a random permutation.
    let mut feats: [usize; PROPOSAL_FEATURES] = std::array::from_fn(|i| i);
    let mtry = p.mtry.clamp(1, PROPOSAL_FEATURES);
    for j in 0..mtry {
        let r = j + rng.below((PROPOSAL_FEATURES - j) as u64) as usize;
        feats.swap(j, r);
    }
    // Maximise sumL²/nL + sumR²/nR (= minimise the children's squared error).
    let parent = sum * sum / n as f64;
    let mut best: Option<(f64, usize, i32)> = None;
    let min_leaf = p.min_leaf.max(1);
    for &f in &feats[..mtry] {
        work.clear();
        work.extend(idx.iter().map(|&i| (x[i as usize][f], y[i as usize])));
        work.sort_by(|a, b| a.0.cmp(&b.0).then(a.1.total_cmp(&b.1)));
        let mut left = 0.0;
        for k in 1..n {
            left += work[k - 1].1;
            if k < min_leaf || n - k < min_leaf || work[k - 1].0 == work[k].0 {
                continue;
            }
            let right = sum - left;
            let gain = left * left / k as f64 + right * right / (n - k) as f64;
            if gain > parent * (1.0 + 1e-12) + 1e-12 && best.is_none_or(|b| gain > b.0) {
                let (a, b) = (i64::from(work[k - 1].0), i64::from(work[k].0));
                best = Some((gain, f, (a + (b - a + 1) / 2) as i32));
            }
        }
    }
    let Some((_, f, t)) = best else {
        nodes[at] = leaf;
        return;
    };
    // Partition in place: left samples first, order kept.
    idx.sort_by_key(|&i| x[i as usize][f] >= t);
    let nl = idx.iter().take_while(|&&i| x[i as usize][f] < t).count();
    let left = nodes.len();
    nodes.push(Node::Leaf(0.0));
    nodes.push(Node::Leaf(0.0));
    nodes[at] = Node::Split {
        feature: f as u8,
        threshold: t,
        left: left as u32,
    };
    let (l, r) = idx.split_at_mut(nl);
    grow(x, y, p, rng, l, left, depth + 1, nodes, work);
    grow(x, y, p, rng, r, left + 1, depth + 1, nodes, work);
}

/// Trains a regression forest on features `x` (Q16.16) and targets `y`, one tree per
/// parallel task, with a progress bar on stderr. Panics if `x` and `y` differ in length or
/// are empty.
pub fn train(x: &[[i32; PROPOSAL_FEATURES]], y: &[f64], params: &ForestParams) -> TrainedForest {
    assert_eq!(x.len(), y.len(), "one target per feature vector");
    assert!(!x.is_empty(), "no training sample");
    let pb = crate::progress::bar(params.trees as u64, "regressor");
    let trees = (0..params.trees as u64)
        .into_par_iter()
        .map(|t| {
            let tree = grow_tree(x, y, params, t);
            pb.inc(1);
            tree
        })
        .collect();
    pb.finish_and_clear();
    TrainedForest { trees }
}

/// A leaf mean as u16 Q0.16 (rounded, saturating at 65535 = 1).
pub fn quantise_leaf(v: f64) -> u16 {
    (v.clamp(0.0, 1.0) * 65536.0).round().min(65535.0) as u16
}

/// The `RFRG` section of `f` (`docs/model-format.md`). Panics on a forest the format cannot
/// hold (no tree, more than 65535 trees, or a node count beyond u32), which [`train`] never
/// produces.
pub fn encode(f: &TrainedForest) -> Vec<u8> {
    let trees = u16::try_from(f.trees.len()).expect("at most 65535 trees");
    assert!(trees > 0, "a forest needs a tree");
    let nodes: usize = f.trees.iter().map(Vec::len).sum();
    let mut s = Vec::with_capacity(HEADER_LEN + 4 * (f.trees.len() + 1) + 12 * nodes);
    s.extend_from_slice(&SECTION_VERSION.to_le_bytes());
    s.extend_from_slice(&FEATURE_FORMAT.to_le_bytes());
    s.extend_from_slice(&(PROPOSAL_FEATURES as u16).to_le_bytes());
    s.extend_from_slice(&trees.to_le_bytes());
    s.extend_from_slice(&u32::try_from(nodes).expect("node count").to_le_bytes());
    let mut start = 0u32;
    for t in &f.trees {
        s.extend_from_slice(&start.to_le_bytes());
        start += t.len() as u32;
    }
    s.extend_from_slice(&start.to_le_bytes());
    let mut base = 0u32;
    for t in &f.trees {
        for n in t {
            let (a, th, c) = match *n {
                Node::Leaf(v) => (u32::from(quantise_leaf(v)), 0, 0),
                Node::Split {
                    feature,
                    threshold,
                    left,
                } => (u32::from(feature), threshold, base + left),
            };
            s.extend_from_slice(&a.to_le_bytes());
            s.extend_from_slice(&th.to_le_bytes());
            s.extend_from_slice(&c.to_le_bytes());
        }
        base += t.len() as u32;
    }
    s
}

#[cfg(test)]
mod tests;
