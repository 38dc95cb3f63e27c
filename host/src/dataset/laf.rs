//! Reader of the Lost and Found layout, as users download the real dataset and as the
//! synthetic generator writes it (file names from [`super::layout`]).
//!
//! Takes a dataset root; gives the sorted frame list of a split, and per frame the ground
//! truth — the 8-bit label map (0 ignore, 1 free space, >= 2 obstacle class), the instance map
//! and the obstacle instances with their bounding boxes — with or without the camera image.
//!
//! Obstacle instances (ALGORITHM.md §8 evaluates proposals against instance bounding boxes):
//!
//! - From the instance-id file when it exists: every distinct non-zero instance value found on
//!   obstacle-labelled pixels (label >= 2) is one obstacle. Its class is the most frequent label
//!   under it (ties: the smaller label id), its box the bounding box of those pixels. Instance
//!   values on free-space or ignored pixels are not obstacles (Cityscapes-style instance maps
//!   store plain class ids there); obstacle pixels with instance value 0 belong to no instance.
//! - Fallback, when the instance file is missing or holds no non-zero value on any obstacle
//!   pixel: the 8-connected components of obstacle-labelled pixels (any obstacle class) are the
//!   instances, numbered 1, 2, ... in raster order of their first pixel; the returned instance
//!   map then holds these numbers. [`GroundTruth::instance_source`] says which rule was used.
//!
//! The instance map may be stored with 16 bits (the layout's format) or 8 bits; both are read
//! exactly. The label map must be 8-bit grey, and every file of a frame must have the label
//! map's size. Errors name the file and the problem.

use super::layout::{self, FramePaths, LABEL_FIRST_OBSTACLE};
use crate::imageio::{self, Gray16Image};
use crate::rng::Rng;
use anyhow::{bail, Context, Result};
use image::{GrayImage, RgbImage};
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use tod_core::Rect;

/// A dataset root in the Lost and Found layout.
#[derive(Clone, Debug)]
pub struct Dataset {
    root: PathBuf,
}

/// One obstacle instance of a frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Obstacle {
    /// Instance id (the instance map's value, or the component number in the fallback).
    pub instance_id: u16,
    /// Obstacle class: the most frequent label id (>= 2) under the instance.
    pub class_id: u8,
    /// Bounding box of the instance's obstacle pixels.
    pub bbox: Rect,
    /// Number of obstacle pixels of the instance.
    pub pixels: u64,
}

/// Where a frame's instances came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum InstanceSource {
    /// The instance-id file.
    File,
    /// 8-connected components of obstacle pixels (no instance file, or no ids on obstacles).
    Components,
}

/// The ground truth of one frame.
#[derive(Clone, Debug)]
pub struct GroundTruth {
    /// Label ids: 0 ignore, 1 free space, >= 2 obstacle class.
    pub labels: GrayImage,
    /// Instance ids (see [`InstanceSource`]).
    pub instances: Gray16Image,
    /// Obstacle instances, sorted by instance id.
    pub obstacles: Vec<Obstacle>,
    /// Which rule gave the instances.
    pub instance_source: InstanceSource,
}

/// A frame with its camera image.
#[derive(Clone, Debug)]
pub struct Frame {
    /// Camera image, 8-bit RGB.
    pub image: RgbImage,
    /// Label map, instance map and obstacles.
    pub gt: GroundTruth,
}

impl Dataset {
    /// Opens a dataset root; it must be a folder holding `leftImg8bit/`.
    pub fn open(root: &Path) -> Result<Dataset> {
        if !root.is_dir() {
            bail!("{}: dataset folder not found", root.display());
        }
        let images = root.join(layout::IMAGE_DIR);
        if !images.is_dir() {
            bail!(
                "{}: not a dataset in the Lost and Found layout (no {} folder)",
                root.display(),
                layout::IMAGE_DIR
            );
        }
        Ok(Dataset {
            root: root.to_path_buf(),
        })
    }

    /// The dataset root.
    pub fn root(&self) -> &Path {
        &self.root
    }

    /// The frames of `split`: every `leftImg8bit/<split>/<scene>/*_leftImg8bit.png`, sorted by
    /// frame name. An error when the split folder is missing or holds no frame.
    pub fn frames(&self, split: &str) -> Result<Vec<FramePaths>> {
        let dir = self.root.join(layout::IMAGE_DIR).join(split);
        if !dir.is_dir() {
            bail!("{}: split folder not found", dir.display());
        }
        let mut frames = Vec::new();
        for scene in sorted_entries(&dir)? {
            let scene_dir = dir.join(&scene);
            if !scene_dir.is_dir() {
                continue;
            }
            for file in sorted_entries(&scene_dir)? {
                if let Some(name) = layout::frame_name_of_image(&file) {
                    frames.push(FramePaths::new(&self.root, split, &scene, name));
                }
            }
        }
        if frames.is_empty() {
            bail!(
                "{}: no frame (no <scene>/*{} file)",
                dir.display(),
                layout::IMAGE_SUFFIX
            );
        }
        frames.sort_by(|a, b| a.name.cmp(&b.name));
        Ok(frames)
    }
}

fn sorted_entries(dir: &Path) -> Result<Vec<String>> {
    let mut names = Vec::new();
    for entry in
        std::fs::read_dir(dir).with_context(|| format!("{}: cannot list folder", dir.display()))?
    {
        let entry = entry.with_context(|| format!("{}: cannot list folder", dir.display()))?;
        if let Some(name) = entry.file_name().to_str() {
            names.push(name.to_string());
        }
    }
    names.sort();
    Ok(names)
}

/// Loads a frame's ground truth without its camera image (all evaluation needs).
pub fn load_ground_truth(paths: &FramePaths) -> Result<GroundTruth> {
    if !paths.labels.is_file() {
        bail!(
            "{}: ground-truth label map not found",
            paths.labels.display()
        );
    }
    let labels = imageio::read_gray8(&paths.labels, None)?;
    let size = labels.dimensions();
    let file_instances = if paths.instances.is_file() {
        Some(imageio::read_gray_any(&paths.instances, Some(size))?.0)
    } else {
        None
    };
    let from_file = file_instances
        .as_ref()
        .map(|inst| instances_from_ids(&labels, inst))
        .filter(|obs| !obs.is_empty());
    let (instances, obstacles, instance_source) = match (file_instances, from_file) {
        (Some(inst), Some(obs)) => (inst, obs, InstanceSource::File),
        _ => {
            let (inst, obs) = instances_from_components(&labels);
            (inst, obs, InstanceSource::Components)
        }
    };
    Ok(GroundTruth {
        labels,
        instances,
        obstacles,
        instance_source,
    })
}

/// Loads a frame: camera image (checked to have the label map's size) and ground truth.
pub fn load_frame(paths: &FramePaths) -> Result<Frame> {
    let gt = load_ground_truth(paths)?;
    let image = imageio::read_rgb8(&paths.image, Some(gt.labels.dimensions()))?;
    Ok(Frame { image, gt })
}

/// Running bounding box, pixel count and class histogram of one instance.
struct Acc {
    x0: u32,
    y0: u32,
    x1: u32,
    y1: u32,
    pixels: u64,
    classes: [u64; 256],
}

impl Acc {
    fn new(x: u32, y: u32) -> Self {
        Acc {
            x0: x,
            y0: y,
            x1: x,
            y1: y,
            pixels: 0,
            classes: [0; 256],
        }
    }

    fn add(&mut self, x: u32, y: u32, label: u8) {
        self.x0 = self.x0.min(x);
        self.y0 = self.y0.min(y);
        self.x1 = self.x1.max(x);
        self.y1 = self.y1.max(y);
        self.pixels += 1;
        self.classes[label as usize] += 1;
    }

    fn obstacle(&self, id: u16) -> Obstacle {
        // Most frequent class; `max_by_key` keeps the last maximum, so scan in reverse to make
        // ties go to the smaller label id.
        let class_id = (0..256usize)
            .rev()
            .max_by_key(|&c| self.classes[c])
            .unwrap_or(0) as u8;
        Obstacle {
            instance_id: id,
            class_id,
            bbox: Rect::new(
                self.x0,
                self.y0,
                self.x1 - self.x0 + 1,
                self.y1 - self.y0 + 1,
            ),
            pixels: self.pixels,
        }
    }
}

fn instances_from_ids(labels: &GrayImage, inst: &Gray16Image) -> Vec<Obstacle> {
    let mut accs: BTreeMap<u16, Acc> = BTreeMap::new();
    for (x, y, l) in labels.enumerate_pixels() {
        let l = l.0[0];
        let id = inst.get_pixel(x, y).0[0];
        if l >= LABEL_FIRST_OBSTACLE && id != 0 {
            accs.entry(id)
                .or_insert_with(|| Acc::new(x, y))
                .add(x, y, l);
        }
    }
    accs.iter().map(|(&id, a)| a.obstacle(id)).collect()
}

fn instances_from_components(labels: &GrayImage) -> (Gray16Image, Vec<Obstacle>) {
    let (w, h) = labels.dimensions();
    let mut comp = Gray16Image::new(w, h);
    let mut obstacles = Vec::new();
    let mut stack = Vec::new();
    let is_obstacle = |x: u32, y: u32| labels.get_pixel(x, y).0[0] >= LABEL_FIRST_OBSTACLE;
    for y in 0..h {
        for x in 0..w {
            if !is_obstacle(x, y) || comp.get_pixel(x, y).0[0] != 0 {
                continue;
            }
            // Ids beyond u16 share the last value; no real frame comes near 65535 obstacles.
            let id = (obstacles.len() + 1).min(u16::MAX as usize) as u16;
            let mut acc = Acc::new(x, y);
            comp.put_pixel(x, y, image::Luma([id]));
            stack.push((x, y));
            while let Some((cx, cy)) = stack.pop() {
                acc.add(cx, cy, labels.get_pixel(cx, cy).0[0]);
                for dy in -1i64..=1 {
                    for dx in -1i64..=1 {
                        let (nx, ny) = (cx as i64 + dx, cy as i64 + dy);
                        if nx < 0 || ny < 0 || nx >= w as i64 || ny >= h as i64 {
                            continue;
                        }
                        let (nx, ny) = (nx as u32, ny as u32);
                        if is_obstacle(nx, ny) && comp.get_pixel(nx, ny).0[0] == 0 {
                            comp.put_pixel(nx, ny, image::Luma([id]));
                            stack.push((nx, ny));
                        }
                    }
                }
            }
            obstacles.push(acc.obstacle(id));
        }
    }
    (comp, obstacles)
}

/// Splits frames into (train, val) with whole scenes on one side, so that no scene feeds
/// both. The scenes (sorted by name) are shuffled with `seed` and the first
/// `round(val_fraction * scenes)` go to validation — at least one when `val_fraction > 0`, and
/// never all when there are two scenes or more. Deterministic for a given frame list and seed;
/// both lists keep the input order.
pub fn split_by_scene(
    frames: &[FramePaths],
    val_fraction: f64,
    seed: u64,
) -> (Vec<FramePaths>, Vec<FramePaths>) {
    let scenes: BTreeSet<&str> = frames.iter().map(|f| f.scene.as_str()).collect();
    let mut scenes: Vec<&str> = scenes.into_iter().collect();
    let n = scenes.len();
    let mut rng = Rng::new(seed);
    // Fisher-Yates with the project's pinned generator.
    for i in (1..n).rev() {
        let j = rng.below(i as u64 + 1) as usize;
        scenes.swap(i, j);
    }
    let mut n_val = (val_fraction.clamp(0.0, 1.0) * n as f64).round() as usize;
    if val_fraction > 0.0 && n_val == 0 {
        n_val = 1;
    }
    if n >= 2 && n_val >= n {
        n_val = n - 1;
    }
    let val: BTreeSet<&str> = scenes[..n_val.min(n)].iter().copied().collect();
    frames
        .iter()
        .cloned()
        .partition(|f| !val.contains(f.scene.as_str()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use image::Luma;

    fn temp(tag: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("tod-laf-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        d
    }

    /// Writes one frame: image, labels and (if given) instances.
    fn write_frame(
        root: &Path,
        split: &str,
        scene: &str,
        name: &str,
        labels: &GrayImage,
        instances: Option<&Gray16Image>,
    ) -> FramePaths {
        let p = FramePaths::new(root, split, scene, name);
        std::fs::create_dir_all(p.image.parent().unwrap()).unwrap();
        std::fs::create_dir_all(p.labels.parent().unwrap()).unwrap();
        let (w, h) = labels.dimensions();
        imageio::write_png(&p.image, &RgbImage::new(w, h)).unwrap();
        imageio::write_png(&p.labels, labels).unwrap();
        if let Some(i) = instances {
            imageio::write_png(&p.instances, i).unwrap();
        }
        p
    }

    /// Labels from ASCII art: '.' ignore, '_' free, digits obstacle class.
    fn labels_of(rows: &[&str]) -> GrayImage {
        let (w, h) = (rows[0].len() as u32, rows.len() as u32);
        GrayImage::from_fn(w, h, |x, y| {
            Luma([match rows[y as usize].as_bytes()[x as usize] {
                b'.' => 0,
                b'_' => 1,
                c => c - b'0',
            }])
        })
    }

    #[test]
    fn instances_from_ids_and_fallback_components() {
        let root = temp("inst");
        let labels = labels_of(&[
            "..........", //
            "__22___3__", //
            "__22___33_", //
            "__2____3__", //
            "_____4____", //
        ]);
        // Instance ids: 7 on the 2-blob; 9 on the 3-blob and on the lone 4 pixel (one instance
        // of two classes); 5 on a free-space pixel (not an obstacle).
        let mut inst = Gray16Image::new(10, 5);
        for (x, y) in [(2, 1), (3, 1), (2, 2), (3, 2), (2, 3)] {
            inst.put_pixel(x, y, Luma([7]));
        }
        for (x, y) in [(7, 1), (7, 2), (8, 2), (7, 3), (5, 4)] {
            inst.put_pixel(x, y, Luma([9]));
        }
        inst.put_pixel(0, 4, Luma([5]));
        let p = write_frame(
            &root,
            "test",
            "01_A",
            "01_A_000000_000001",
            &labels,
            Some(&inst),
        );
        let gt = load_ground_truth(&p).unwrap();
        assert_eq!(gt.instance_source, InstanceSource::File);
        assert_eq!(
            gt.obstacles,
            vec![
                Obstacle {
                    instance_id: 7,
                    class_id: 2,
                    bbox: Rect::new(2, 1, 2, 3),
                    pixels: 5
                },
                // Four pixels of class 3 and one of class 4: class 3; box spans (5..9, 1..5).
                Obstacle {
                    instance_id: 9,
                    class_id: 3,
                    bbox: Rect::new(5, 1, 4, 4),
                    pixels: 5
                },
            ]
        );

        // No instance file: three 8-connected components (the 4 pixel touches no other
        // obstacle pixel diagonally: (5,4) vs (7,3) are two columns apart).
        std::fs::remove_file(&p.instances).unwrap();
        let gt = load_ground_truth(&p).unwrap();
        assert_eq!(gt.instance_source, InstanceSource::Components);
        let boxes: Vec<_> = gt
            .obstacles
            .iter()
            .map(|o| (o.instance_id, o.class_id, o.bbox, o.pixels))
            .collect();
        assert_eq!(
            boxes,
            vec![
                (1, 2, Rect::new(2, 1, 2, 3), 5),
                (2, 3, Rect::new(7, 1, 2, 3), 4),
                (3, 4, Rect::new(5, 4, 1, 1), 1),
            ]
        );
        assert_eq!(gt.instances.get_pixel(8, 2).0[0], 2);

        // An instance file with ids only off obstacles also falls back.
        let mut off = Gray16Image::new(10, 5);
        off.put_pixel(0, 1, Luma([3]));
        imageio::write_png(&p.instances, &off).unwrap();
        assert_eq!(
            load_ground_truth(&p).unwrap().instance_source,
            InstanceSource::Components
        );

        // Diagonal neighbours join one component.
        let diag = labels_of(&["2_", "_2"]);
        let (_, obs) = instances_from_components(&diag);
        assert_eq!(obs.len(), 1);
        assert_eq!(obs[0].bbox, Rect::new(0, 0, 2, 2));
        let _ = std::fs::remove_dir_all(&root);
    }

    #[test]
    fn frames_are_listed_sorted_and_errors_name_the_file() {
        let root = temp("list");
        let labels = labels_of(&["__", "_2"]);
        let b = write_frame(&root, "test", "02_B", "02_B_000000_000003", &labels, None);
        let a2 = write_frame(&root, "test", "01_A", "01_A_000000_000002", &labels, None);
        let a1 = write_frame(&root, "test", "01_A", "01_A_000000_000001", &labels, None);
        std::fs::write(a1.image.with_file_name("notes.txt"), b"x").unwrap();
        let ds = Dataset::open(&root).unwrap();
        let names: Vec<_> = ds
            .frames("test")
            .unwrap()
            .into_iter()
            .map(|f| f.name)
            .collect();
        assert_eq!(names, [a1.name.clone(), a2.name.clone(), b.name.clone()]);
        let frame = load_frame(&a1).unwrap();
        assert_eq!(frame.image.dimensions(), (2, 2));
        assert_eq!(frame.gt.obstacles.len(), 1);

        let e = format!("{:#}", ds.frames("train").unwrap_err());
        assert!(e.contains("train") && e.contains("not found"), "{e}");
        let e = format!("{:#}", Dataset::open(&root.join("nope")).unwrap_err());
        assert!(e.contains("nope"), "{e}");
        std::fs::create_dir_all(root.join("leftImg8bit/empty/01_A")).unwrap();
        let e = format!("{:#}", ds.frames("empty").unwrap_err());
        assert!(e.contains("empty") && e.contains("no frame"), "{e}");

        // Label map of the wrong depth.
        imageio::write_png(&a2.labels, &Gray16Image::new(2, 2)).unwrap();
        let e = format!("{:#}", load_ground_truth(&a2).unwrap_err());
        assert!(
            e.contains("gtCoarse_labelIds.png") && e.contains("8-bit grey"),
            "{e}"
        );
        // Image of another size than its labels.
        imageio::write_png(&b.image, &RgbImage::new(3, 2)).unwrap();
        let e = format!("{:#}", load_frame(&b).unwrap_err());
        assert!(e.contains("leftImg8bit.png") && e.contains("3x2"), "{e}");
        // Instance map of another size.
        imageio::write_png(&b.instances, &Gray16Image::new(5, 5)).unwrap();
        let e = format!("{:#}", load_ground_truth(&b).unwrap_err());
        assert!(e.contains("instanceIds.png") && e.contains("5x5"), "{e}");
        // Corrupt and missing label maps.
        std::fs::write(&a1.labels, b"\x89PNG\r\n\x1a\ngarbage").unwrap();
        let e = format!("{:#}", load_ground_truth(&a1).unwrap_err());
        assert!(e.contains("labelIds.png") && e.contains("corrupt"), "{e}");
        std::fs::remove_file(&a1.labels).unwrap();
        let e = format!("{:#}", load_ground_truth(&a1).unwrap_err());
        assert!(e.contains("labelIds.png") && e.contains("not found"), "{e}");
        let _ = std::fs::remove_dir_all(&root);
    }

    #[test]
    fn split_by_scene_is_disjoint_and_deterministic() {
        let root = Path::new("/d");
        let mut frames = Vec::new();
        for s in 0..5 {
            for f in 0..3 {
                let scene = format!("{s:02}_S");
                frames.push(FramePaths::new(
                    root,
                    "train",
                    &scene,
                    &layout::frame_name(&scene, 0, f),
                ));
            }
        }
        let (train, val) = split_by_scene(&frames, 0.4, 7);
        assert_eq!((train.len(), val.len()), (9, 6));
        let ts: BTreeSet<_> = train.iter().map(|f| f.scene.clone()).collect();
        let vs: BTreeSet<_> = val.iter().map(|f| f.scene.clone()).collect();
        assert!(ts.is_disjoint(&vs));
        assert_eq!(split_by_scene(&frames, 0.4, 7), (train, val));
        // Tiny fractions still validate on one scene; a fraction of 1 keeps one for training.
        assert_eq!(split_by_scene(&frames, 0.01, 1).1.len(), 3);
        assert_eq!(split_by_scene(&frames, 1.0, 1).0.len(), 3);
        assert_eq!(split_by_scene(&frames, 0.0, 1).1.len(), 0);
    }
}
