//! Growth of one structured decision tree (spec §2.5), breadth first, without bootstrap.
//!
//! At each node: discretise the samples' structured labels into two classes
//! ([`super::labels::discretise`]); stop when the node is pure, at the maximum depth or with
//! fewer than `2 · min_child` samples; otherwise draw about √F candidate features of the
//! tree's F, find for each the threshold of least weighted Gini impurity, take the best, and
//! split when it lowers the impurity and leaves both children at least `min_child` samples
//! (the reference's `forestTrain` rule). Leaves keep the representative segmentation and its
//! edge bands.

use super::labels::{discretise, edge_bands, random_pairs, segments, Label};
use super::sample::Chunk;
use crate::edges::model::{Leaf, Node};
use crate::rng::Rng;

/// The training samples of one tree, kept in the per-image chunks they were sampled into
/// (no copy: the samples are most of training's memory).
#[derive(Clone, Debug, Default)]
pub struct TreeData {
    /// The tree's feature ids, ascending.
    pub fids: Vec<u32>,
    /// Per-image samples, feature values sample-major (`fids.len()` per sample).
    parts: Vec<Chunk>,
    /// Chunk and row of each sample.
    index: Vec<(u32, u32)>,
}

impl TreeData {
    /// The samples of `parts`, numbered in order.
    pub fn new(fids: Vec<u32>, parts: Vec<Chunk>) -> Self {
        let index = parts
            .iter()
            .enumerate()
            .flat_map(|(c, p)| (0..p.labels.len() as u32).map(move |r| (c as u32, r)))
            .collect();
        Self { fids, parts, index }
    }

    /// Number of samples.
    pub fn len(&self) -> usize {
        self.index.len()
    }

    /// Whether there are no samples.
    pub fn is_empty(&self) -> bool {
        self.index.is_empty()
    }

    /// Value of tree feature `k` (an index into `fids`) for sample `i`.
    pub fn value(&self, i: u32, k: usize) -> i32 {
        let (c, r) = self.index[i as usize];
        self.parts[c as usize].values[r as usize * self.fids.len() + k]
    }

    /// Structured label of sample `i`.
    pub fn label(&self, i: u32) -> &Label {
        let (c, r) = self.index[i as usize];
        &self.parts[c as usize].labels[r as usize]
    }
}

/// Growth parameters.
#[derive(Clone, Copy, Debug)]
pub struct GrowParams {
    /// Depth at which a node becomes a leaf (the root has depth 0).
    pub max_depth: usize,
    /// Fewest samples a child may hold.
    pub min_child: usize,
    /// Candidate features per node.
    pub split_features: usize,
    /// Pixel pairs of the label discretisation.
    pub label_pairs: usize,
}

/// Smallest impurity decrease that counts as a split (the reference's `gain > 1e-10`).
const MIN_GAIN: f64 = 1e-10;

/// The best split of one feature.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Threshold {
    /// Go left iff `value < threshold`.
    pub threshold: i32,
    /// Weighted Gini impurity of the two children, `Σ n_child / n · (1 − Σ p²)`.
    pub impurity: f64,
    /// Samples going left.
    pub left: usize,
}

/// Gini impurity of class counts `c` over `n` samples, times `n`.
fn gini_n(c: [usize; 2], n: usize) -> f64 {
    if n == 0 {
        return 0.0;
    }
    let s = (c[0] * c[0] + c[1] * c[1]) as f64;
    n as f64 - s / n as f64
}

/// Exhaustive threshold search on `(value, class)` pairs (sorted in place): every cut between
/// two distinct consecutive values, least weighted Gini impurity, the lowest value on ties.
/// The threshold is the midpoint rounded up, `⌈(a + b) / 2⌉`, so `value < threshold` separates
/// exactly as the float rule `value < (a + b) / 2` would. `None` when all values are equal.
pub fn best_threshold(vc: &mut [(i32, u8)]) -> Option<Threshold> {
    vc.sort_unstable();
    let n = vc.len();
    let mut total = [0usize; 2];
    for &(_, c) in vc.iter() {
        total[usize::from(c & 1)] += 1;
    }
    let mut left = [0usize; 2];
    let mut best: Option<Threshold> = None;
    for i in 0..n.saturating_sub(1) {
        left[usize::from(vc[i].1 & 1)] += 1;
        let (a, b) = (vc[i].0, vc[i + 1].0);
        if a == b {
            continue;
        }
        let nl = i + 1;
        let right = [total[0] - left[0], total[1] - left[1]];
        let impurity = (gini_n(left, nl) + gini_n(right, n - nl)) / n as f64;
        if best.is_none_or(|t| impurity < t.impurity) {
            let threshold = (i64::from(a) + i64::from(b) + 1).div_euclid(2) as i32;
            best = Some(Threshold {
                threshold,
                impurity,
                left: nl,
            });
        }
    }
    best
}

/// `k` distinct values of `0..n` (partial Fisher-Yates on `scratch`, which holds `0..n` in
/// some order and keeps a permutation of it).
fn choose(k: usize, scratch: &mut [u32], rng: &mut Rng) -> Vec<u32> {
    let n = scratch.len();
    let k = k.min(n);
    for i in 0..k {
        let j = i + rng.below((n - i) as u64) as usize;
        scratch.swap(i, j);
    }
    scratch[..k].to_vec()
}

/// Grows one tree. Returns its nodes (root first, every child after its parent, right child
/// = left child + 1; leaf indices count from 0 in this tree) and its leaves.
pub fn grow_tree(data: &TreeData, p: &GrowParams, rng: &mut Rng) -> (Vec<Node>, Vec<Leaf>) {
    let f = data.fids.len();
    let mut order: Vec<u32> = (0..f as u32).collect();
    let mut nodes = vec![Node::Leaf(0)];
    let mut members: Vec<Vec<u32>> = vec![(0..data.len() as u32).collect()];
    let mut depth = vec![0usize];
    let mut leaves = Vec::new();
    let mut k = 0;
    while k < nodes.len() {
        let ids = std::mem::take(&mut members[k]);
        let labels: Vec<&Label> = ids.iter().map(|&i| data.label(i)).collect();
        let pairs = random_pairs(p.label_pairs, rng);
        let d = discretise(&labels, &pairs);
        let pure = d.uniform || d.classes.iter().all(|&c| c == d.classes[0]);
        let n = ids.len();
        let mut split = None;
        if !pure && depth[k] < p.max_depth && n >= 2 * p.min_child && f > 0 {
            let mut counts = [0usize; 2];
            d.classes.iter().for_each(|&c| counts[usize::from(c)] += 1);
            let parent = gini_n(counts, n) / n as f64;
            let mut best: Option<(u32, Threshold)> = None;
            let mut vc = Vec::with_capacity(n);
            for fk in choose(p.split_features, &mut order, rng) {
                vc.clear();
                vc.extend(
                    ids.iter()
                        .zip(&d.classes)
                        .map(|(&i, &c)| (data.value(i, fk as usize), c)),
                );
                if let Some(t) = best_threshold(&mut vc) {
                    if best.is_none_or(|(_, b)| t.impurity < b.impurity) {
                        best = Some((fk, t));
                    }
                }
            }
            if let Some((fk, t)) = best {
                if parent - t.impurity > MIN_GAIN
                    && t.left >= p.min_child
                    && n - t.left >= p.min_child
                {
                    split = Some((fk, t.threshold));
                }
            }
        }
        match split {
            Some((fk, threshold)) => {
                let (l, r): (Vec<u32>, Vec<u32>) = ids
                    .iter()
                    .partition(|&&i| data.value(i, fk as usize) < threshold);
                nodes[k] = Node::Split {
                    feature: data.fids[fk as usize],
                    threshold,
                    left: nodes.len() as u32,
                };
                for side in [l, r] {
                    nodes.push(Node::Leaf(0));
                    members.push(side);
                    depth.push(depth[k] + 1);
                }
            }
            None => {
                let seg = *labels[d.representative];
                nodes[k] = Node::Leaf(leaves.len() as u32);
                leaves.push(Leaf {
                    segments: segments(&seg),
                    segmentation: seg.to_vec(),
                    bands: edge_bands(&seg),
                });
            }
        }
        k += 1;
    }
    (nodes, leaves)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gini_search_finds_the_clean_cut() {
        // Values 1, 2, 5 are class 0; 9, 9, 12 are class 1; 5 and 9 are the nearest values
        // across the cut, so the threshold is ⌈(5 + 9) / 2⌉ = 7 and both children are pure.
        let mut vc = vec![(9, 1), (1, 0), (12, 1), (5, 0), (2, 0), (9, 1)];
        let t = best_threshold(&mut vc).unwrap();
        assert_eq!(
            t,
            Threshold {
                threshold: 7,
                impurity: 0.0,
                left: 3
            }
        );
    }

    #[test]
    fn gini_search_weighs_children_and_rounds_up() {
        // Sorted: -3:0 -2:0 4:1 5:0 8:1 8:1. Weighted impurity · 6 of each cut: after -3:
        // 0 + (5 - 13/5) = 2.4; after -2: 0 + (4 - 10/4) = 1.5; after 4: 4/3 + 4/3; after 5:
        // (4 - 10/4) + 0 = 1.5. The tie goes to the lowest cut, ⌈(-2 + 4) / 2⌉ = 1.
        let mut vc = vec![(8, 1), (-3, 0), (5, 0), (4, 1), (-2, 0), (8, 1)];
        let t = best_threshold(&mut vc).unwrap();
        assert_eq!(t.threshold, 1);
        assert_eq!(t.left, 2);
        assert!((t.impurity - 1.5 / 6.0).abs() < 1e-12, "{}", t.impurity);
        // Odd sums round up: values 3 and 4 give threshold 4 (3 < 4 goes left, 4 right);
        // negative ones too: -4 and -3 give -3.
        let mut vc = vec![(3, 0), (4, 1)];
        assert_eq!(best_threshold(&mut vc).unwrap().threshold, 4);
        let mut vc = vec![(-4, 0), (-3, 1)];
        assert_eq!(best_threshold(&mut vc).unwrap().threshold, -3);
        let mut vc = vec![(2, 0), (2, 1)];
        assert_eq!(best_threshold(&mut vc), None);
    }
}
