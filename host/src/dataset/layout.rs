//! File naming of the Lost and Found layout (Cityscapes-like), shared by the synthetic writer
//! and the reader so the two can never disagree.
//!
//! ```text
//! <root>/leftImg8bit/<split>/<scene>/<scene>_<seq>_<frame>_leftImg8bit.png
//! <root>/gtCoarse/<split>/<scene>/<scene>_<seq>_<frame>_gtCoarse_labelIds.png
//! <root>/gtCoarse/<split>/<scene>/<scene>_<seq>_<frame>_gtCoarse_instanceIds.png
//! <root>/gtCoarse/<split>/<scene>/<scene>_<seq>_<frame>_gtCoarse_polygons.json
//! ```
//!
//! A frame's name (`<frame>` in prediction file names) is the image file name without
//! `_leftImg8bit.png`, e.g. `04_Maurener_Weg_8_000002_000140`.

use std::path::{Path, PathBuf};

/// Folder of the camera images.
pub const IMAGE_DIR: &str = "leftImg8bit";
/// Folder of the coarse annotations.
pub const GT_DIR: &str = "gtCoarse";
/// Suffix of a camera image file.
pub const IMAGE_SUFFIX: &str = "_leftImg8bit.png";
/// Suffix of a label-id map (8-bit: 0 ignore, 1 free space, >= 2 obstacle class).
pub const LABEL_SUFFIX: &str = "_gtCoarse_labelIds.png";
/// Suffix of an instance-id map (16-bit: 0 none, one id per obstacle instance).
pub const INSTANCE_SUFFIX: &str = "_gtCoarse_instanceIds.png";
/// Suffix of the polygon annotation file.
pub const POLYGON_SUFFIX: &str = "_gtCoarse_polygons.json";

/// Label id of pixels that are ignored by every metric.
pub const LABEL_IGNORE: u8 = 0;
/// Label id of free drivable space.
pub const LABEL_FREE: u8 = 1;
/// Smallest label id of an obstacle class.
pub const LABEL_FIRST_OBSTACLE: u8 = 2;

/// The test scenes of the real Lost and Found split; every other scene is training.
pub const LAF_TEST_SCENES: [&str; 5] = [
    "02_Hanns_Klemm_Str_44",
    "04_Maurener_Weg_8",
    "05_Schafgasse_1",
    "07_Festplatz_Flugfeld",
    "15_Rechbergstr_Deckenpfronn",
];

/// Where one frame's files live.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct FramePaths {
    /// Frame name: `<scene>_<seq>_<frame>`.
    pub name: String,
    /// Scene folder name.
    pub scene: String,
    /// Camera image.
    pub image: PathBuf,
    /// Label-id map.
    pub labels: PathBuf,
    /// Instance-id map.
    pub instances: PathBuf,
    /// Polygon annotations.
    pub polygons: PathBuf,
}

impl FramePaths {
    /// The paths of frame `name` of `scene` in `split` under `root`.
    pub fn new(root: &Path, split: &str, scene: &str, name: &str) -> Self {
        let gt = root.join(GT_DIR).join(split).join(scene);
        Self {
            name: name.to_string(),
            scene: scene.to_string(),
            image: root
                .join(IMAGE_DIR)
                .join(split)
                .join(scene)
                .join(format!("{name}{IMAGE_SUFFIX}")),
            labels: gt.join(format!("{name}{LABEL_SUFFIX}")),
            instances: gt.join(format!("{name}{INSTANCE_SUFFIX}")),
            polygons: gt.join(format!("{name}{POLYGON_SUFFIX}")),
        }
    }
}

/// The frame name `<scene>_<seq>_<frame>` with the sequence and frame numbers zero-padded to
/// six digits, as in Lost and Found.
pub fn frame_name(scene: &str, seq: u32, frame: u32) -> String {
    format!("{scene}_{seq:06}_{frame:06}")
}

/// The frame name of an image file name, or `None` if it is not a `_leftImg8bit.png` file.
pub fn frame_name_of_image(file_name: &str) -> Option<&str> {
    file_name
        .strip_suffix(IMAGE_SUFFIX)
        .filter(|s| !s.is_empty())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip() {
        let name = frame_name("04_Maurener_Weg_8", 2, 140);
        assert_eq!(name, "04_Maurener_Weg_8_000002_000140");
        let p = FramePaths::new(Path::new("/d"), "test", "04_Maurener_Weg_8", &name);
        assert_eq!(
            p.image,
            Path::new("/d/leftImg8bit/test/04_Maurener_Weg_8/04_Maurener_Weg_8_000002_000140_leftImg8bit.png")
        );
        assert!(p
            .labels
            .ends_with("04_Maurener_Weg_8_000002_000140_gtCoarse_labelIds.png"));
        let file = p.image.file_name().unwrap().to_str().unwrap();
        assert_eq!(frame_name_of_image(file), Some(name.as_str()));
        assert_eq!(frame_name_of_image("x.png"), None);
        assert_eq!(frame_name_of_image("_leftImg8bit.png"), None);
    }
}
