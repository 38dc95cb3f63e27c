//! End-to-end tests of training on a tiny BSDS-like folder.

use super::*;
use crate::bundle::BundleWriter;
use crate::dataset::bsds::{BOUNDARY_DIR, IMAGE_DIR, SEGMENTATION_DIR};
use crate::imageio::Gray16Image;
use image::Luma;
use std::path::{Path, PathBuf};

/// A folder with `n` 64x48 images in split `train`: a bright rectangle (different per image)
/// on a dark gradient, two annotators (the rectangle; the rectangle split in two).
pub(crate) fn tiny_bsds(tag: &str, n: u32) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("tod-train-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    for d in [IMAGE_DIR, BOUNDARY_DIR, SEGMENTATION_DIR] {
        std::fs::create_dir_all(dir.join(d).join("train")).unwrap();
    }
    for i in 0..n {
        let (x0, y0, x1, y1) = (8 + 3 * i, 6 + 2 * i, 40 + i, 36);
        let inside = |x: u32, y: u32| x >= x0 && x < x1 && y >= y0 && y < y1;
        let img = RgbImage::from_fn(64, 48, |x, y| {
            if inside(x, y) {
                image::Rgb([220, 200 - (x as u8), 40])
            } else {
                image::Rgb([(x * 2) as u8, 30, (y * 3) as u8])
            }
        });
        let id = format!("{i:03}");
        img.save(dir.join(IMAGE_DIR).join("train").join(format!("{id}.jpg")))
            .unwrap();
        for k in 0..2u32 {
            let seg = Gray16Image::from_fn(64, 48, |x, y| {
                Luma([match (inside(x, y), k == 1 && x >= (x0 + x1) / 2) {
                    (false, _) => 1,
                    (true, false) => 2,
                    (true, true) => 3,
                }])
            });
            let name = format!("{id}_{k}.png");
            seg.save(dir.join(SEGMENTATION_DIR).join("train").join(&name))
                .unwrap();
        }
    }
    dir
}

fn tiny_config() -> TrainConfig {
    TrainConfig {
        trees: 3,
        trees_per_location: 2,
        positives: 120,
        negatives: 120,
        ..TrainConfig::default()
    }
}

fn train_dir(dir: &Path, cfg: &TrainConfig) -> Result<(EdgeForest, TrainStats)> {
    let bsds = Bsds::open(dir)?;
    train(&Source::bsds(&bsds, &["train"])?, cfg, &())
}

fn bundle(forest: &EdgeForest) -> Vec<u8> {
    let mut w = BundleWriter::new();
    w.section(*b"EDGF", encode(forest).unwrap()).unwrap();
    w.finish().unwrap()
}

#[test]
fn forest_bytes_do_not_depend_on_the_thread_count() {
    let dir = tiny_bsds("threads", 4);
    let cfg = tiny_config();
    let run = |threads| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| train_dir(&dir, &cfg).unwrap())
    };
    let (one, s1) = run(1);
    let (two, s2) = run(2);
    assert_eq!(s1, s2);
    assert_eq!(bundle(&one), bundle(&two));
    // A different seed gives a different forest.
    let other = train_dir(
        &dir,
        &TrainConfig {
            seed: 2,
            ..cfg.clone()
        },
    )
    .unwrap()
    .0;
    assert_ne!(bundle(&one), bundle(&other));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn trees_are_well_formed() {
    let dir = tiny_bsds("shape", 3);
    let cfg = tiny_config();
    let (forest, stats) = train_dir(&dir, &cfg).unwrap();
    assert_eq!(stats.images, 3);
    assert_eq!(forest.trees.len(), 3);
    assert_eq!(forest.shape.trees_per_location, 2);
    // 120 / 3 images / 2 annotators = 20 per annotator and class, fewer when an image has
    // fewer candidates.
    for t in 0..3 {
        assert!(stats.positives[t] > 0 && stats.positives[t] <= 120);
        assert!(stats.negatives[t] > 0 && stats.negatives[t] <= 120);
    }
    let mut used = vec![0usize; forest.leaves.len()];
    let mut splits = 0;
    for tree in &forest.trees {
        let mut parents = vec![0usize; tree.len()];
        for (i, node) in tree.iter().enumerate() {
            match *node {
                Node::Split {
                    feature,
                    left,
                    threshold: _,
                } => {
                    splits += 1;
                    assert!((feature as usize) < FEATURES);
                    let l = left as usize;
                    assert!(l > i && l + 1 < tree.len(), "node {i} -> {l}");
                    parents[l] += 1;
                    parents[l + 1] += 1;
                }
                Node::Leaf(l) => used[l as usize] += 1,
            }
        }
        // Every node but the root has exactly one parent.
        assert_eq!(parents[0], 0);
        assert!(parents[1..].iter().all(|&p| p == 1));
    }
    assert!(splits > 0, "the tiny forest never split");
    assert!(
        used.iter().all(|&u| u == 1),
        "each leaf reached by one node"
    );
    for leaf in &forest.leaves {
        assert_eq!(leaf.segmentation.len(), 256);
        assert!(leaf.segmentation.iter().all(|&v| v < leaf.segments));
        assert_eq!(
            leaf.bands,
            labels::edge_bands(leaf.segmentation[..].try_into().unwrap())
        );
        assert_eq!(leaf.bands[0].is_empty(), leaf.segments == 1);
    }
    // The section parses back to the counts written.
    let bytes = encode(&forest).unwrap();
    let nodes: usize = forest.trees.iter().map(Vec::len).sum();
    assert_eq!(
        u32::from_le_bytes(bytes[28..32].try_into().unwrap()) as usize,
        nodes
    );
    let leaves = forest.leaves.len();
    assert_eq!(
        u32::from_le_bytes(bytes[32..36].try_into().unwrap()) as usize,
        leaves
    );
    // The section is exactly header + tree starts + nodes + band offsets + counts +
    // segmentations + pool (docs/model-format.md).
    let pool: usize = forest
        .leaves
        .iter()
        .map(|l| l.bands.iter().map(Vec::len).sum::<usize>())
        .sum();
    assert_eq!(
        u32::from_le_bytes(bytes[36..40].try_into().unwrap()) as usize,
        pool
    );
    let expected =
        48 + 4 * (3 + 1) + 12 * nodes + 4 * (3 * leaves + 1) + leaves + 256 * leaves + pool;
    assert_eq!(bytes.len(), expected);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn bad_inputs_are_named() {
    let dir = tiny_bsds("bad", 1);
    std::fs::remove_file(dir.join(SEGMENTATION_DIR).join("train").join("000_0.png")).unwrap();
    let e = format!("{:#}", train_dir(&dir, &tiny_config()).unwrap_err());
    assert!(e.contains("000_0.png") && e.contains("missing"), "{e}");
    let empty = dir.join(IMAGE_DIR).join("val");
    std::fs::create_dir_all(&empty).unwrap();
    let bsds = Bsds::open(&dir).unwrap();
    let e = format!("{:#}", Source::bsds(&bsds, &["val"]).unwrap_err());
    assert!(e.contains("val") && e.contains("no images"), "{e}");
    let e = format!("{:#}", train(&[], &tiny_config(), &()).unwrap_err());
    assert!(e.contains("no training images"), "{e}");
    let bad = TrainConfig {
        trees_per_location: 9,
        ..TrainConfig::default()
    };
    assert!(train_dir(&dir, &bad).is_err());
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn regions_split_equal_keys_that_do_not_touch() {
    // Keys:  1 1 2 1
    //        2 2 2 1
    let keys = [1, 1, 2, 1, 2, 2, 2, 1];
    assert_eq!(regions(&keys, 4, 2), [0, 0, 1, 2, 1, 1, 1, 2]);
}

#[test]
fn config_reads_from_toml_with_defaults() {
    let c: TrainConfig = toml::from_str("trees = 2\npositives = 10\n").unwrap();
    assert_eq!((c.trees, c.positives, c.negatives), (2, 10, 20_000));
    assert_eq!(TrainConfig::default().tree_features(), 1807);
    assert_eq!(TrainConfig::default().node_features(), 43);
    assert!(toml::from_str::<TrainConfig>("tress = 2").is_err());
}

#[test]
fn lost_and_found_frames_train_with_label_instance_regions() {
    use crate::dataset::layout::{frame_name, GT_DIR, IMAGE_DIR as LAF_IMAGES};
    let dir = std::env::temp_dir().join(format!("tod-train-laf-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let scene = "01_Test_Scene";
    for d in [LAF_IMAGES, GT_DIR] {
        std::fs::create_dir_all(dir.join(d).join("train").join(scene)).unwrap();
    }
    let ds = laf::Dataset::open(&dir).unwrap();
    let e = format!("{:#}", Source::laf(&ds, "train").unwrap_err());
    assert!(e.contains("no frame"), "{e}");
    // Top: ignore (0); bottom: road (1); two obstacles of class 2, instances 1 and 2, that
    // touch: they stay two segments.
    let label = |x: u32, y: u32| match (y < 20, (20..40).contains(&x) && (28..40).contains(&y)) {
        (true, _) => 0u8,
        (false, true) => 2,
        _ => 1,
    };
    let instance = |x: u32, y: u32| u16::from(label(x, y) == 2) * (1 + u16::from(x >= 30));
    let paths = FramePaths::new(&dir, "train", scene, &frame_name(scene, 0, 1));
    RgbImage::from_fn(64, 48, |x, y| {
        image::Rgb([label(x, y) * 90, (instance(x, y) * 70) as u8, (x + y) as u8])
    })
    .save(&paths.image)
    .unwrap();
    image::GrayImage::from_fn(64, 48, |x, y| Luma([label(x, y)]))
        .save(&paths.labels)
        .unwrap();
    Gray16Image::from_fn(64, 48, |x, y| Luma([instance(x, y)]))
        .save(&paths.instances)
        .unwrap();
    let sources = Source::laf(&ds, "train").unwrap();
    let (_, segs) = sources[0].load().unwrap();
    assert_eq!(segs.len(), 1);
    let mut ids = segs[0].ids.clone();
    ids.sort_unstable();
    ids.dedup();
    assert_eq!(ids, [0, 1, 2, 3]);
    let cfg = TrainConfig {
        trees: 1,
        trees_per_location: 1,
        positives: 50,
        negatives: 50,
        ..TrainConfig::default()
    };
    let (forest, stats) = train(&sources, &cfg, &()).unwrap();
    assert_eq!(stats.positives, [50]);
    assert!(stats.negatives[0] > 0);
    assert!(!forest.leaves.is_empty());
    std::fs::remove_dir_all(&dir).unwrap();
}
