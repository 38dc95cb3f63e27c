//! Per-frame statistics of an evaluation run (the `per_frame` and `unlabeled` sections that
//! `tod eval` adds to `metrics.json`), the quarter-size probability thumbnails it writes to
//! `thumbs/`, and the side-by-side overlays (baseline left, this run right) of the frames
//! that changed most.
//!
//! Formats: probability maps are **u16 Q0.16** (65535 = 1); thumbnails are 8-bit grey PNGs,
//! each pixel the mean of a [`THUMB_FACTOR`]² block of the map scaled to 0..255; boxes are
//! `[x, y, w, h, score]` in frame pixels with the score in [0, 1].

use crate::metrics::instance::InstanceMatch;
use crate::overlay;
use anyhow::{Context, Result};
use image::{GrayImage, Luma, Rgb, RgbImage};
use serde::{Deserialize, Serialize};
use std::path::Path;
use tod_core::crc32::crc32;
use tod_core::Rect;

/// A free-space pixel with a probability at or above this (Q0.16, 0.5) is a false positive.
pub const FP_THRESHOLD: u16 = 32768;
/// Thumbnails are this many times smaller than the frame in each direction.
pub const THUMB_FACTOR: u32 = 4;
/// Boxes kept per frame in the statistics (and drawn on the side-by-side overlays).
pub const TOP_BOXES: usize = 20;
/// IoU (percent) at which a frame's recall and the box agreement of unlabeled frames count.
pub const FRAME_IOU_PERCENT: u64 = 50;
/// Folder of the thumbnails inside an eval report folder.
pub const THUMBS_DIR: &str = "thumbs";
/// Folder of the side-by-side overlays inside an eval report folder.
pub const FRAMES_DIR: &str = "frames";

/// Statistics of one labelled frame.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FrameStats {
    /// Frame name.
    pub frame: String,
    /// CRC-32 of the camera image file's bytes, `0x%08x`.
    pub image_crc: String,
    /// CRC-32 of the decoded label map (one byte per pixel), `0x%08x`.
    pub labels_crc: String,
    /// Obstacle pixels (label >= 2).
    pub obstacle_pixels: u64,
    /// Free-space pixels (label 1).
    pub free_pixels: u64,
    /// Mean probability on obstacle pixels, in [0, 1]; none without obstacle pixels.
    pub mean_prob_obstacle: Option<f64>,
    /// Free-space pixels with probability >= [`FP_THRESHOLD`].
    pub fp_pixels: u64,
    /// Obstacle instances.
    pub instances: usize,
    /// Instances hit by a box among the first 1000 at IoU >= [`FRAME_IOU_PERCENT`] %.
    pub found: usize,
    /// `found / instances`; none without instances.
    pub recall: Option<f64>,
    /// The first [`TOP_BOXES`] ranked boxes.
    pub top_boxes: Vec<[f64; 5]>,
}

/// Statistics of one frame without ground truth (the real frame of the CI benchmark).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct UnlabeledStats {
    /// Frame name.
    pub frame: String,
    /// CRC-32 of the image file's bytes, `0x%08x`.
    pub image_crc: String,
    /// Mean probability over the frame, in [0, 1].
    pub mean_prob: f64,
    /// Largest probability, in [0, 1].
    pub max_prob: f64,
    /// Fraction of pixels with probability >= [`FP_THRESHOLD`].
    pub above_half_fraction: f64,
    /// Ranked boxes in the box file.
    pub boxes: usize,
    /// Score of the best box (0 without boxes).
    pub top1_score: f64,
    /// Mean score of the first 10 boxes (0 without boxes).
    pub top10_mean_score: f64,
    /// The first [`TOP_BOXES`] ranked boxes.
    pub top_boxes: Vec<[f64; 5]>,
}

/// `0x%08x` of a CRC.
pub fn crc_hex(c: u32) -> String {
    format!("0x{c:08x}")
}

/// CRC-32 of a file's bytes.
pub fn file_crc(path: &Path) -> Result<String> {
    let bytes = std::fs::read(path).with_context(|| format!("{}: cannot read", path.display()))?;
    Ok(crc_hex(crc32(&bytes)))
}

/// Reads a box file (JSON `[[x, y, w, h, score], ...]`) keeping the scores.
pub fn read_scored_boxes(path: &Path) -> Result<Vec<[f64; 5]>> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("{}: cannot read", path.display()))?;
    let rows: Vec<Vec<f64>> = serde_json::from_str(&text).with_context(|| {
        format!(
            "{}: not a JSON array of [x, y, w, h, score]",
            path.display()
        )
    })?;
    rows.iter()
        .enumerate()
        .map(|(i, r)| match r.as_slice() {
            &[x, y, w, h, s] => Ok([x, y, w, h, s]),
            _ => anyhow::bail!("{}: box {} does not have 5 numbers", path.display(), i + 1),
        })
        .collect()
}

/// Statistics of a labelled frame. `labels`: label ids (0 ignore, 1 free, >= 2 obstacle);
/// `prob`: Q0.16, same length; `matches`: the frame's instance matches; `boxes`: ranked.
pub fn labelled(
    frame: &str,
    image_crc: String,
    labels: &[u8],
    prob: &[u16],
    matches: &[InstanceMatch],
    boxes: &[[f64; 5]],
) -> FrameStats {
    let (mut obstacle, mut free, mut sum, mut fp) = (0u64, 0u64, 0u64, 0u64);
    for (&l, &p) in labels.iter().zip(prob) {
        match l {
            0 => {}
            1 => {
                free += 1;
                fp += u64::from(p >= FP_THRESHOLD);
            }
            _ => {
                obstacle += 1;
                sum += u64::from(p);
            }
        }
    }
    let k = crate::metrics::instance::IOU_PERCENT
        .iter()
        .position(|&p| p == FRAME_IOU_PERCENT)
        .unwrap_or(0);
    let found = matches.iter().filter(|m| m.first_rank[k].is_some()).count();
    FrameStats {
        frame: frame.to_string(),
        image_crc,
        labels_crc: crc_hex(crc32(labels)),
        obstacle_pixels: obstacle,
        free_pixels: free,
        mean_prob_obstacle: (obstacle > 0).then(|| sum as f64 / obstacle as f64 / 65535.0),
        fp_pixels: fp,
        instances: matches.len(),
        found,
        recall: (!matches.is_empty()).then(|| found as f64 / matches.len() as f64),
        top_boxes: boxes.iter().take(TOP_BOXES).copied().collect(),
    }
}

/// Statistics of a frame without ground truth.
pub fn unlabelled(
    frame: &str,
    image_crc: String,
    prob: &[u16],
    boxes: &[[f64; 5]],
) -> UnlabeledStats {
    let n = prob.len().max(1) as f64;
    let sum: u64 = prob.iter().map(|&p| u64::from(p)).sum();
    let above = prob.iter().filter(|&&p| p >= FP_THRESHOLD).count();
    let top10: Vec<f64> = boxes.iter().take(10).map(|b| b[4]).collect();
    UnlabeledStats {
        frame: frame.to_string(),
        image_crc,
        mean_prob: sum as f64 / n / 65535.0,
        max_prob: prob.iter().copied().max().unwrap_or(0) as f64 / 65535.0,
        above_half_fraction: above as f64 / n,
        boxes: boxes.len(),
        top1_score: boxes.first().map_or(0.0, |b| b[4]),
        top10_mean_score: if top10.is_empty() {
            0.0
        } else {
            top10.iter().sum::<f64>() / top10.len() as f64
        },
        top_boxes: boxes.iter().take(TOP_BOXES).copied().collect(),
    }
}

/// The thumbnail of a `w`×`h` Q0.16 map: block means over [`THUMB_FACTOR`]², 8 bit.
pub fn thumbnail(prob: &[u16], w: u32, h: u32) -> GrayImage {
    let f = THUMB_FACTOR;
    let (tw, th) = ((w / f).max(1), (h / f).max(1));
    GrayImage::from_fn(tw, th, |tx, ty| {
        let (mut s, mut n) = (0u64, 0u64);
        for y in ty * f..((ty + 1) * f).min(h) {
            for x in tx * f..((tx + 1) * f).min(w) {
                if let Some(&p) = prob.get((y * w + x) as usize) {
                    s += u64::from(p);
                    n += 1;
                }
            }
        }
        // The block mean scaled to 0..255, rounded to nearest (half up), in one division.
        let v = (2 * 255 * s + n * 65535)
            .checked_div(2 * 65535 * n)
            .unwrap_or(0);
        Luma([v.min(255) as u8])
    })
}

/// Fraction of `base` boxes that some `now` box overlaps at IoU >= [`FRAME_IOU_PERCENT`] %
/// (1 when `base` is empty and `now` is too, 0 when only `base` is empty).
pub fn box_agreement(base: &[[f64; 5]], now: &[[f64; 5]]) -> f64 {
    let rect = |b: &[f64; 5]| {
        let (x, y) = (b[0].max(0.0).round() as u32, b[1].max(0.0).round() as u32);
        Rect::new(
            x,
            y,
            b[2].max(0.0).round() as u32,
            b[3].max(0.0).round() as u32,
        )
    };
    if base.is_empty() {
        return if now.is_empty() { 1.0 } else { 0.0 };
    }
    let now: Vec<Rect> = now.iter().map(rect).collect();
    let hit = base
        .iter()
        .filter(|b| {
            let r = rect(b);
            now.iter()
                .any(|n| r.iou_at_least(n, FRAME_IOU_PERCENT, 100))
        })
        .count();
    hit as f64 / base.len() as f64
}

fn side(img: &RgbImage, thumb: Option<&GrayImage>, boxes: &[[f64; 5]]) -> RgbImage {
    let (w, h) = img.dimensions();
    let prob: Vec<u16> = match thumb {
        Some(t) if t.dimensions() == (w, h) => {
            t.as_raw().iter().map(|&v| u16::from(v) * 257).collect()
        }
        _ => vec![0; (w * h) as usize],
    };
    let f = THUMB_FACTOR as f64;
    let drawn: Vec<(Rect, f64)> = boxes
        .iter()
        .map(|b| {
            let r = Rect::new(
                (b[0] / f).max(0.0).round() as u32,
                (b[1] / f).max(0.0).round() as u32,
                (b[2] / f).max(1.0).round() as u32,
                (b[3] / f).max(1.0).round() as u32,
            );
            (r, b[4])
        })
        .collect();
    let mut out = overlay::overlay(img, &prob, &drawn, TOP_BOXES);
    if thumb.is_none() && w > 0 && h > 0 {
        // No baseline map: cross the half out so nobody reads it as "all zero".
        for x in 0..w {
            let y = (u64::from(x) * u64::from(h - 1) / u64::from((w - 1).max(1))) as u32;
            out.put_pixel(x, y, Rgb([255, 0, 255]));
            out.put_pixel(x, h - 1 - y, Rgb([255, 0, 255]));
        }
    }
    out
}

/// The side-by-side overlay: the frame at thumbnail size with the baseline's map and boxes on
/// the left and this run's on the right, separated by a white bar; the left half is crossed
/// out in magenta when the baseline has no thumbnail. `image` is the full-size frame.
pub fn side_by_side(
    image: &RgbImage,
    base_thumb: Option<&GrayImage>,
    base_boxes: &[[f64; 5]],
    now_thumb: &GrayImage,
    now_boxes: &[[f64; 5]],
) -> RgbImage {
    let (tw, th) = now_thumb.dimensions();
    let small = image::imageops::resize(image, tw, th, image::imageops::FilterType::Triangle);
    let left = side(&small, base_thumb, base_boxes);
    let right = side(&small, Some(now_thumb), now_boxes);
    const GAP: u32 = 6;
    let mut out = RgbImage::from_pixel(2 * tw + GAP, th, Rgb([255, 255, 255]));
    image::imageops::replace(&mut out, &left, 0, 0);
    image::imageops::replace(&mut out, &right, i64::from(tw + GAP), 0);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn thumbnail_block_means() {
        // 8x4 map: left 4x4 block all 65535, right block half 0 half 65535 → 255, 128.
        let mut prob = vec![0u16; 32];
        for y in 0..4 {
            for x in 0..4 {
                prob[y * 8 + x] = 65535;
            }
            for x in 4..6 {
                prob[y * 8 + x] = 65535;
            }
        }
        let t = thumbnail(&prob, 8, 4);
        assert_eq!(t.dimensions(), (2, 1));
        assert_eq!(t.as_raw(), &vec![255, 128]);
    }

    #[test]
    fn labelled_counts() {
        // labels: ignore, free, free, obstacle; probabilities 1, 0.5, 0.25, 0.75.
        let labels = [0u8, 1, 1, 2];
        let prob = [65535u16, 32768, 16384, 49151];
        let s = labelled("f", "0x0".into(), &labels, &prob, &[], &[]);
        assert_eq!((s.obstacle_pixels, s.free_pixels, s.fp_pixels), (1, 2, 1));
        assert!((s.mean_prob_obstacle.unwrap() - 49151.0 / 65535.0).abs() < 1e-12);
        assert_eq!(s.recall, None);
    }

    #[test]
    fn agreement_of_boxes() {
        let a = [[0.0, 0.0, 10.0, 10.0, 0.9], [50.0, 50.0, 10.0, 10.0, 0.8]];
        let b = [[1.0, 0.0, 10.0, 10.0, 0.5]];
        assert_eq!(box_agreement(&a, &b), 0.5);
        assert_eq!(box_agreement(&a, &a), 1.0);
        assert_eq!(box_agreement(&[], &[]), 1.0);
        assert_eq!(box_agreement(&a, &[]), 0.0);
    }
}
