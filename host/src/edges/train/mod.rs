//! Training of the structured edge forest (spec §2.5, Dollár & Zitnick's `edgesTrain`).
//!
//! Takes images with one or more segmentations each ([`Source`]: BSDS500 images with their
//! annotators, or road scenes in the Lost and Found layout whose (label, instance) regions are
//! the segments); gives an [`EdgeForest`] whose thresholds are integers in the domain of
//! `tod_core::edge_forest::features::value` on `tod_core::channels` output, so detection
//! compares exactly what training compared.
//!
//! Steps: per tree a random fraction of the feature ids and its own sample streams
//! ([`sample`]); per image, channels computed once on the padded frame and sampled for every
//! tree; trees grown in parallel ([`grow`]) from per-tree seeds, collected in order, so the
//! forest is the same for any thread count.

pub mod grow;
pub mod labels;
pub mod sample;

use crate::dataset::bsds::Bsds;
use crate::dataset::laf;
use crate::dataset::layout::FramePaths;
use crate::edges::model::{EdgeForest, ForestShape, Node};
use crate::rng::Rng;
use anyhow::{bail, ensure, Context, Result};
use grow::{grow_tree, GrowParams, TreeData};
use image::RgbImage;
use rayon::prelude::*;
use sample::{sample_image, Chunk, Quota, Segmentation, TreeRequest};
use serde::{Deserialize, Serialize};
use std::collections::VecDeque;
use tod_core::edge_forest::features::FEATURES;

/// Training parameters. Defaults are the shipped profile; the reference values (spec §2.1)
/// are named beside each field where they differ.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TrainConfig {
    /// Trees in the forest (reference 8).
    pub trees: usize,
    /// Trees evaluated per detection location (reference 4).
    pub trees_per_location: usize,
    /// Positive samples per tree, about (reference 500 000; shipped 20 000 to train in
    /// minutes on two cores).
    pub positives: usize,
    /// Negative samples per tree, about (reference 500 000; shipped 20 000).
    pub negatives: usize,
    /// Maximum tree depth (reference 64).
    pub max_depth: usize,
    /// Fewest samples per child of a split (reference 8).
    pub min_child: usize,
    /// Fraction of the 7228 feature ids each tree sees (reference 1/4).
    pub feature_fraction: f64,
    /// Candidate features per node; 0 = √(features per tree), rounded (reference: 43).
    pub split_features: usize,
    /// Pixel pairs of the label discretisation (reference 256).
    pub label_pairs: usize,
    /// A location is positive when its window centre is closer than this to a boundary
    /// (pixels; reference gtRadius = min(10, 16/2) = 8).
    pub boundary_radius: usize,
    /// Seed of every random choice.
    pub seed: u64,
}

impl Default for TrainConfig {
    fn default() -> Self {
        Self {
            trees: 8,
            trees_per_location: 4,
            positives: 20_000,
            negatives: 20_000,
            max_depth: 64,
            min_child: 8,
            feature_fraction: 0.25,
            split_features: 0,
            label_pairs: 256,
            boundary_radius: 8,
            seed: 1,
        }
    }
}

impl TrainConfig {
    /// Feature ids per tree.
    pub fn tree_features(&self) -> usize {
        ((FEATURES as f64 * self.feature_fraction).round() as usize).clamp(1, FEATURES)
    }

    /// Candidate features per node.
    pub fn node_features(&self) -> usize {
        match self.split_features {
            0 => ((self.tree_features() as f64).sqrt().round() as usize).max(1),
            k => k.min(self.tree_features()),
        }
    }

    /// Checks the ranges training relies on.
    pub fn validate(&self) -> Result<()> {
        ensure!(
            (1..=u16::MAX as usize).contains(&self.trees),
            "trees must be 1..=65535"
        );
        ensure!(
            (1..=self.trees).contains(&self.trees_per_location),
            "trees_per_location must be 1..=trees"
        );
        ensure!(
            self.positives + self.negatives > 0,
            "positives + negatives must be positive"
        );
        ensure!(self.min_child >= 1, "min_child must be at least 1");
        ensure!(
            self.feature_fraction > 0.0 && self.feature_fraction <= 1.0,
            "feature_fraction must be in (0, 1]"
        );
        ensure!(self.label_pairs >= 1, "label_pairs must be at least 1");
        ensure!(
            self.boundary_radius >= 1,
            "boundary_radius must be at least 1"
        );
        Ok(())
    }
}

/// One training image and where its segmentations come from.
#[derive(Clone, Debug)]
pub enum Source {
    /// A BSDS500 image with all its annotators.
    Bsds {
        /// The dataset.
        bsds: Bsds,
        /// Split (`train`, `val`).
        split: String,
        /// Image id.
        id: String,
    },
    /// A frame in the Lost and Found layout: one segmentation, the connected regions of
    /// equal (label, instance id).
    Laf(FramePaths),
}

impl Source {
    /// Every image of the BSDS500 splits `splits`, in order.
    pub fn bsds(bsds: &Bsds, splits: &[&str]) -> Result<Vec<Source>> {
        let mut out = Vec::new();
        for split in splits {
            for id in bsds.ids(split)? {
                out.push(Source::Bsds {
                    bsds: bsds.clone(),
                    split: split.to_string(),
                    id,
                });
            }
        }
        Ok(out)
    }

    /// Every frame of split `split` of a Lost and Found layout dataset.
    pub fn laf(dataset: &laf::Dataset, split: &str) -> Result<Vec<Source>> {
        Ok(dataset
            .frames(split)?
            .into_iter()
            .map(Source::Laf)
            .collect())
    }

    /// A short name for messages.
    pub fn name(&self) -> String {
        match self {
            Source::Bsds { split, id, .. } => format!("bsds {split}/{id}"),
            Source::Laf(p) => p.name.clone(),
        }
    }

    /// Loads the image and its segmentations.
    pub fn load(&self) -> Result<(RgbImage, Vec<Segmentation>)> {
        match self {
            Source::Bsds { bsds, split, id } => {
                let img = bsds.load_image(split, id)?;
                let segs = bsds
                    .segmentations(split, id)?
                    .into_iter()
                    .map(|s| Segmentation {
                        width: s.width() as usize,
                        height: s.height() as usize,
                        ids: s.as_raw().iter().map(|&v| u32::from(v)).collect(),
                    })
                    .collect();
                Ok((img, segs))
            }
            Source::Laf(p) => {
                let f = laf::load_frame(p)?;
                let (w, h) = f.gt.labels.dimensions();
                let keys: Vec<u32> =
                    f.gt.labels
                        .as_raw()
                        .iter()
                        .zip(f.gt.instances.as_raw())
                        .map(|(&l, &i)| u32::from(l) << 16 | u32::from(i))
                        .collect();
                let ids = regions(&keys, w as usize, h as usize);
                Ok((
                    f.image,
                    vec![Segmentation {
                        width: w as usize,
                        height: h as usize,
                        ids,
                    }],
                ))
            }
        }
    }
}

/// 4-connected regions of equal key, numbered 0, 1, ... in raster order.
pub fn regions(keys: &[u32], w: usize, h: usize) -> Vec<u32> {
    let mut ids = vec![u32::MAX; keys.len()];
    let mut next = 0;
    let mut queue = VecDeque::new();
    for s in 0..keys.len() {
        if ids[s] != u32::MAX {
            continue;
        }
        ids[s] = next;
        queue.push_back(s);
        while let Some(p) = queue.pop_front() {
            let (y, x) = (p / w, p % w);
            let nb = [
                (x > 0).then(|| p - 1),
                (x + 1 < w).then(|| p + 1),
                (y > 0).then(|| p - w),
                (y + 1 < h).then(|| p + w),
            ];
            for q in nb.into_iter().flatten() {
                if ids[q] == u32::MAX && keys[q] == keys[p] {
                    ids[q] = next;
                    queue.push_back(q);
                }
            }
        }
        next += 1;
    }
    ids
}

/// Counts of a training run.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct TrainStats {
    /// Images sampled.
    pub images: usize,
    /// Positive samples of each tree.
    pub positives: Vec<usize>,
    /// Negative samples of each tree.
    pub negatives: Vec<usize>,
}

/// Progress callbacks (`()` ignores them).
pub trait Progress: Sync {
    /// One image sampled.
    fn image_done(&self) {}
    /// One tree grown.
    fn tree_done(&self) {}
}

impl Progress for () {}

/// Trains a forest on `sources` with `cfg`.
pub fn train(
    sources: &[Source],
    cfg: &TrainConfig,
    progress: &dyn Progress,
) -> Result<(EdgeForest, TrainStats)> {
    cfg.validate()?;
    if sources.is_empty() {
        bail!("no training images");
    }
    // Per tree: its features, a sampling seed, and the growth stream.
    let f = cfg.tree_features();
    let mut all: Vec<u32> = (0..FEATURES as u32).collect();
    let mut plans = Vec::with_capacity(cfg.trees);
    for t in 0..cfg.trees {
        let mut rng = Rng::stream(cfg.seed, t as u64);
        for i in 0..f {
            let j = i + rng.below((FEATURES - i) as u64) as usize;
            all.swap(i, j);
        }
        let mut fids = all[..f].to_vec();
        fids.sort_unstable();
        let sample_seed = rng.next_u64();
        plans.push((fids, sample_seed, rng));
    }
    let n_img = sources.len();
    let per_image = |total: usize| total.div_ceil(n_img);

    let chunks: Vec<Vec<Chunk>> = (0..n_img)
        .into_par_iter()
        .map(|i| -> Result<Vec<Chunk>> {
            let src = &sources[i];
            let (img, segs) = src.load()?;
            if segs.is_empty() {
                bail!("{}: no segmentation", src.name());
            }
            let quota = Quota {
                positives: per_image(cfg.positives).div_ceil(segs.len()),
                negatives: per_image(cfg.negatives).div_ceil(segs.len()),
                radius: cfg.boundary_radius,
            };
            let reqs: Vec<TreeRequest> = plans
                .iter()
                .map(|(fids, seed, _)| TreeRequest {
                    fids: fids.clone(),
                    seed: Rng::stream(*seed, i as u64).next_u64(),
                })
                .collect();
            let out = sample_image(&img, &segs, &reqs, quota)
                .with_context(|| format!("{}: sampling", src.name()))?;
            progress.image_done();
            Ok(out)
        })
        .collect::<Result<_>>()?;

    // Per tree, the images' samples in image order.
    let mut stats = TrainStats {
        images: n_img,
        ..TrainStats::default()
    };
    let mut chunks = chunks;
    let mut datas = Vec::with_capacity(cfg.trees);
    for (t, (fids, _, _)) in plans.iter().enumerate() {
        let parts: Vec<Chunk> = chunks
            .iter_mut()
            .map(|c| std::mem::take(&mut c[t]))
            .collect();
        stats
            .positives
            .push(parts.iter().map(|c| c.positives).sum());
        stats
            .negatives
            .push(parts.iter().map(|c| c.negatives).sum());
        let data = TreeData::new(fids.clone(), parts);
        if data.is_empty() {
            bail!("no training samples (images smaller than 16x16?)");
        }
        datas.push(data);
    }
    drop(chunks);

    let params = GrowParams {
        max_depth: cfg.max_depth,
        min_child: cfg.min_child,
        split_features: cfg.node_features(),
        label_pairs: cfg.label_pairs,
    };
    let grown: Vec<_> = plans
        .into_par_iter()
        .zip(datas.into_par_iter())
        .map(|((_, _, mut rng), data)| {
            let tree = grow_tree(&data, &params, &mut rng);
            progress.tree_done();
            tree
        })
        .collect();

    let mut forest = EdgeForest {
        shape: ForestShape {
            trees_per_location: cfg.trees_per_location as u16,
            ..ForestShape::default()
        },
        ..EdgeForest::default()
    };
    for (nodes, leaves) in grown {
        let base = forest.leaves.len() as u32;
        forest.trees.push(
            nodes
                .into_iter()
                .map(|n| match n {
                    Node::Leaf(l) => Node::Leaf(base + l),
                    s => s,
                })
                .collect(),
        );
        forest.leaves.extend(leaves);
    }
    Ok((forest, stats))
}

/// The `EDGF` section bytes of a forest (see `docs/model-format.md`).
pub fn encode(forest: &EdgeForest) -> Result<Vec<u8>> {
    crate::edges::encode::encode(forest)
}

#[cfg(test)]
pub(crate) mod tests;
