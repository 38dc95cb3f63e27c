//! Reader of the BSDS500 layout (Arbelaez et al., TPAMI 2011), read in place:
//!
//! ```text
//! <root>/images/<split>/<id>.jpg           RGB photograph (481x321 or 321x481)
//! <root>/boundaries/<split>/<id>_<k>.png   8-bit, 255 = boundary pixel of annotator k
//! <root>/segmentation/<split>/<id>_<k>.png 16-bit segment ids of annotator k
//! ```
//!
//! Annotators are numbered k = 0, 1, ... without gaps; every map is checked against the size
//! of its image, and a missing, corrupt or mismatched file is an error that names it.

use crate::imageio::{self, Gray16Image};
use anyhow::{bail, Context, Result};
use image::RgbImage;
use std::path::{Path, PathBuf};

/// Folder of the photographs.
pub const IMAGE_DIR: &str = "images";
/// Folder of the per-annotator boundary maps.
pub const BOUNDARY_DIR: &str = "boundaries";
/// Folder of the per-annotator segmentations.
pub const SEGMENTATION_DIR: &str = "segmentation";

/// One annotator's boundary map: `true` = boundary pixel, row-major.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct BoolMap {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// `width * height` flags, row-major.
    pub data: Vec<bool>,
}

impl BoolMap {
    /// An all-false map.
    pub fn new(width: u32, height: u32) -> Self {
        Self {
            width,
            height,
            data: vec![false; width as usize * height as usize],
        }
    }

    /// Number of `true` pixels.
    pub fn count(&self) -> usize {
        self.data.iter().filter(|&&b| b).count()
    }
}

/// A BSDS500 folder.
#[derive(Clone, Debug)]
pub struct Bsds {
    root: PathBuf,
}

impl Bsds {
    /// Opens the dataset at `root`, which must hold `images/`, `boundaries/` and
    /// `segmentation/` (the splits are checked when listed).
    pub fn open(root: &Path) -> Result<Self> {
        for dir in [IMAGE_DIR, BOUNDARY_DIR, SEGMENTATION_DIR] {
            let p = root.join(dir);
            if !p.is_dir() {
                bail!(
                    "{}: not a folder (is {} a BSDS500 folder?)",
                    p.display(),
                    root.display()
                );
            }
        }
        Ok(Self {
            root: root.to_path_buf(),
        })
    }

    /// Root folder.
    pub fn root(&self) -> &Path {
        &self.root
    }

    /// Path of the photograph `id` of `split`.
    pub fn image_path(&self, split: &str, id: &str) -> PathBuf {
        self.root
            .join(IMAGE_DIR)
            .join(split)
            .join(format!("{id}.jpg"))
    }

    /// Path of annotator `k`'s boundary map.
    pub fn boundary_path(&self, split: &str, id: &str, k: usize) -> PathBuf {
        self.root
            .join(BOUNDARY_DIR)
            .join(split)
            .join(format!("{id}_{k}.png"))
    }

    /// Path of annotator `k`'s segmentation.
    pub fn segmentation_path(&self, split: &str, id: &str, k: usize) -> PathBuf {
        self.root
            .join(SEGMENTATION_DIR)
            .join(split)
            .join(format!("{id}_{k}.png"))
    }

    /// Image ids of `split` (file names of `images/<split>/*.jpg` without extension), sorted.
    /// An empty or missing split is an error naming the folder.
    pub fn ids(&self, split: &str) -> Result<Vec<String>> {
        let dir = self.root.join(IMAGE_DIR).join(split);
        let entries = std::fs::read_dir(&dir)
            .with_context(|| format!("{}: cannot list split folder", dir.display()))?;
        let mut ids = Vec::new();
        for e in entries {
            let e = e.with_context(|| format!("{}: cannot list split folder", dir.display()))?;
            let name = e.file_name();
            let name = name.to_string_lossy();
            if let Some(id) = name.strip_suffix(".jpg") {
                ids.push(id.to_string());
            }
        }
        if ids.is_empty() {
            bail!("{}: split has no images (*.jpg)", dir.display());
        }
        ids.sort();
        Ok(ids)
    }

    /// The photograph as 8-bit RGB.
    pub fn load_image(&self, split: &str, id: &str) -> Result<RgbImage> {
        imageio::read_rgb8(&self.image_path(split, id), None)
    }

    /// Size (width, height) of the photograph, read from its header only.
    pub fn image_size(&self, split: &str, id: &str) -> Result<(u32, u32)> {
        let p = self.image_path(split, id);
        image::image_dimensions(&p).with_context(|| {
            format!(
                "{}: not a readable image (corrupt or unsupported)",
                p.display()
            )
        })
    }

    /// Number of annotators of `id`: files `<id>_0.png`, `<id>_1.png`, ... in `dir`, counted
    /// up to the first gap. None at all is an error naming the first file looked for.
    fn annotators(&self, dir: &str, split: &str, id: &str) -> Result<usize> {
        let path = |k: usize| {
            self.root
                .join(dir)
                .join(split)
                .join(format!("{id}_{k}.png"))
        };
        let mut n = 0;
        while path(n).is_file() {
            n += 1;
        }
        if n == 0 {
            bail!(
                "{}: missing (no annotation of image {id})",
                path(0).display()
            );
        }
        Ok(n)
    }

    /// All annotators' boundary maps of `id`, k ascending, each checked against the image
    /// size (`255` and any other non-zero value = boundary).
    pub fn boundaries(&self, split: &str, id: &str) -> Result<Vec<BoolMap>> {
        let size = self.image_size(split, id)?;
        let n = self.annotators(BOUNDARY_DIR, split, id)?;
        (0..n)
            .map(|k| {
                let g = imageio::read_gray8(&self.boundary_path(split, id, k), Some(size))?;
                Ok(BoolMap {
                    width: size.0,
                    height: size.1,
                    data: g.as_raw().iter().map(|&v| v != 0).collect(),
                })
            })
            .collect()
    }

    /// All annotators' segmentations of `id` (16-bit segment ids), k ascending, each checked
    /// against the image size.
    pub fn segmentations(&self, split: &str, id: &str) -> Result<Vec<Gray16Image>> {
        let size = self.image_size(split, id)?;
        let n = self.annotators(SEGMENTATION_DIR, split, id)?;
        (0..n)
            .map(|k| imageio::read_gray16(&self.segmentation_path(split, id, k), Some(size)))
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use image::{GrayImage, Luma};

    fn tiny(dir: &Path) -> Bsds {
        for d in [IMAGE_DIR, BOUNDARY_DIR, SEGMENTATION_DIR] {
            std::fs::create_dir_all(dir.join(d).join("test")).unwrap();
        }
        for id in ["2", "1"] {
            RgbImage::new(6, 4)
                .save(dir.join(IMAGE_DIR).join("test").join(format!("{id}.jpg")))
                .unwrap();
            for k in 0..2 {
                let mut b = GrayImage::new(6, 4);
                b.put_pixel(k, 1, Luma([255]));
                b.save(
                    dir.join(BOUNDARY_DIR)
                        .join("test")
                        .join(format!("{id}_{k}.png")),
                )
                .unwrap();
                Gray16Image::from_pixel(6, 4, Luma([1]))
                    .save(
                        dir.join(SEGMENTATION_DIR)
                            .join("test")
                            .join(format!("{id}_{k}.png")),
                    )
                    .unwrap();
            }
        }
        Bsds::open(dir).unwrap()
    }

    #[test]
    fn reads_ids_boundaries_segmentations_and_names_bad_files() {
        let dir = std::env::temp_dir().join(format!("tod-bsds-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let b = tiny(&dir);
        assert_eq!(b.ids("test").unwrap(), ["1", "2"]);
        let bd = b.boundaries("test", "1").unwrap();
        assert_eq!(bd.len(), 2);
        assert!(bd[1].data[6 + 1] && bd[1].count() == 1);
        assert_eq!(b.segmentations("test", "2").unwrap().len(), 2);
        assert_eq!(b.load_image("test", "1").unwrap().dimensions(), (6, 4));

        GrayImage::new(5, 4)
            .save(b.boundary_path("test", "2", 1))
            .unwrap();
        let e = format!("{:#}", b.boundaries("test", "2").unwrap_err());
        assert!(e.contains("2_1.png") && e.contains("5x4"), "{e}");
        std::fs::write(b.boundary_path("test", "2", 0), b"not a png").unwrap();
        let e = format!("{:#}", b.boundaries("test", "2").unwrap_err());
        assert!(e.contains("2_0.png"), "{e}");
        std::fs::remove_file(b.segmentation_path("test", "1", 0)).unwrap();
        let e = format!("{:#}", b.segmentations("test", "1").unwrap_err());
        assert!(e.contains("1_0.png") && e.contains("missing"), "{e}");

        std::fs::create_dir_all(dir.join(IMAGE_DIR).join("val")).unwrap();
        let e = format!("{:#}", b.ids("val").unwrap_err());
        assert!(e.contains("val") && e.contains("no images"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
