//! Training samples (spec §2.5): patch locations, their class (near a boundary or not), their
//! features and their structured labels.
//!
//! A location is the top-left corner (`oy`, `ox`) of a 16x16 output window inside the image,
//! on the even grid. Detection sees it as the 32x32 input patch whose top-left corner is
//! (`oy + 8`, `ox + 8`) in the frame padded by [`PAD`] = 16 px ([`crate::edges::pad`]), i.e.
//! channel top-left (`(oy + 8) / 2`, `(ox + 8) / 2`). A location is positive when its window
//! centre (`oy + 8`, `ox + 8`) lies closer than the boundary radius (8 px) to a boundary pixel
//! of the annotator's segmentation, negative otherwise. Boundary pixels are those whose right
//! or lower neighbour has another segment id.

use super::labels::{relabel, Label, G, G2};
use crate::edges::pad::{pad_frame, PAD};
use crate::rng::Rng;
use anyhow::{anyhow, Result};
use image::RgbImage;
use tod_core::channels::{self, Channels};
use tod_core::edge_forest::features::{tap, Tap};
use tod_core::ImageView;

/// One annotator's segmentation of an image: a segment id per pixel, row-major.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Segmentation {
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// `width · height` segment ids.
    pub ids: Vec<u32>,
}

/// Offset of the output window's top-left from the input patch's, in image pixels.
const WINDOW_OFFSET: usize = 8;

/// Boundary pixels of a segmentation: the right or lower neighbour has another id.
pub fn boundary(seg: &Segmentation) -> Vec<bool> {
    let (w, h) = (seg.width, seg.height);
    let id = |y: usize, x: usize| seg.ids[y * w + x];
    let mut b = vec![false; w * h];
    for y in 0..h {
        for x in 0..w {
            let v = id(y, x);
            b[y * w + x] = (x + 1 < w && id(y, x + 1) != v) || (y + 1 < h && id(y + 1, x) != v);
        }
    }
    b
}

/// Pixels closer than `radius` (Euclidean) to a boundary pixel.
pub fn near_boundary(seg: &Segmentation, radius: usize) -> Vec<bool> {
    let (w, h) = (seg.width as isize, seg.height as isize);
    let r = radius as isize;
    let disc: Vec<(isize, isize)> = (-r..=r)
        .flat_map(|dy| (-r..=r).map(move |dx| (dy, dx)))
        .filter(|&(dy, dx)| dy * dy + dx * dx < r * r)
        .collect();
    let b = boundary(seg);
    let mut near = vec![false; b.len()];
    for y in 0..h {
        for x in 0..w {
            if !b[(y * w + x) as usize] {
                continue;
            }
            for &(dy, dx) in &disc {
                let (yy, xx) = (y + dy, x + dx);
                if yy >= 0 && xx >= 0 && yy < h && xx < w {
                    near[(yy * w + xx) as usize] = true;
                }
            }
        }
    }
    near
}

/// Window corners (`oy`, `ox`) in raster order.
pub type Corners = Vec<(u32, u32)>;

/// The even-grid window corners of a segmentation split into positives and negatives.
pub fn candidates(seg: &Segmentation, radius: usize) -> (Corners, Corners) {
    let (mut pos, mut neg) = (Vec::new(), Vec::new());
    if seg.width < G || seg.height < G {
        return (pos, neg);
    }
    let near = near_boundary(seg, radius);
    for oy in (0..=seg.height - G).step_by(2) {
        for ox in (0..=seg.width - G).step_by(2) {
            let c = (oy + G / 2) * seg.width + ox + G / 2;
            let list = if near[c] { &mut pos } else { &mut neg };
            list.push((oy as u32, ox as u32));
        }
    }
    (pos, neg)
}

/// `k` of `items` drawn without replacement (all of them when there are fewer), in the
/// order drawn.
fn draw<T: Copy>(items: &[T], k: usize, rng: &mut Rng) -> Vec<T> {
    let mut idx: Vec<usize> = (0..items.len()).collect();
    let k = k.min(items.len());
    for i in 0..k {
        let j = i + rng.below((idx.len() - i) as u64) as usize;
        idx.swap(i, j);
    }
    idx[..k].iter().map(|&i| items[i]).collect()
}

/// Where one feature reads, relative to the patch's top-left channel pixel.
#[derive(Clone, Copy, Debug)]
enum Offset {
    Reg(usize),
    Sim(usize, usize),
}

/// Feature offsets for channel planes of width `w` and `n` pixels.
fn offsets(fids: &[u32], w: usize, n: usize) -> Vec<Offset> {
    fids.iter()
        .map(|&f| match tap(f as usize) {
            Some(Tap::Pixel { z, r, c }) => {
                Offset::Reg(z as usize * n + r as usize * w + c as usize)
            }
            Some(Tap::Pair { z, a, b }) => Offset::Sim(
                z as usize * n + a.0 as usize * w + a.1 as usize,
                z as usize * n + b.0 as usize * w + b.1 as usize,
            ),
            None => Offset::Reg(usize::MAX),
        })
        .collect()
}

/// Feature values of the patch at channel top-left (`r0`, `c0`), the same values as
/// `tod_core::edge_forest::features::value` for each id, appended to `out`.
fn patch_features(ch: &Channels<'_>, offs: &[Offset], r0: usize, c0: usize, out: &mut Vec<i32>) {
    let base = r0 * ch.width + c0;
    out.extend(offs.iter().map(|o| {
        match *o {
            Offset::Reg(a) => ch
                .reg
                .get(base.wrapping_add(a))
                .map_or(0, |&v| i32::from(v)),
            Offset::Sim(a, b) => {
                let at = |k: usize| ch.sim.get(base + k).map_or(0, |&v| i32::from(v));
                at(a) - at(b)
            }
        }
    }));
}

/// What one tree asks of an image.
#[derive(Clone, Debug)]
pub struct TreeRequest {
    /// The tree's feature ids, ascending.
    pub fids: Vec<u32>,
    /// Seed of this (tree, image) pair's sampling stream.
    pub seed: u64,
}

/// One image's samples for one tree.
#[derive(Clone, Debug, Default)]
pub struct Chunk {
    /// Positive samples.
    pub positives: usize,
    /// Negative samples.
    pub negatives: usize,
    /// Feature values, sample-major (`fids.len()` per sample).
    pub values: Vec<i32>,
    /// Structured labels.
    pub labels: Vec<Label>,
}

/// Per-annotator sample quotas and the boundary radius.
#[derive(Clone, Copy, Debug)]
pub struct Quota {
    /// Positives per annotator.
    pub positives: usize,
    /// Negatives per annotator.
    pub negatives: usize,
    /// Positive when the window centre is closer than this to a boundary (pixels).
    pub radius: usize,
}

/// Samples one image for every tree: pads it, computes its channels once, and for each tree
/// and each annotator draws up to `quota` positives and negatives with the tree's stream.
pub fn sample_image(
    img: &RgbImage,
    segs: &[Segmentation],
    trees: &[TreeRequest],
    quota: Quota,
) -> Result<Vec<Chunk>> {
    let padded = pad_frame(img)?;
    let (pw, ph) = (padded.width() as usize, padded.height() as usize);
    let px: Vec<[u8; 3]> = padded.pixels().map(|p| p.0).collect();
    let view = ImageView::new(&px, pw, ph).map_err(|e| anyhow!("padded frame: {e}"))?;
    let mut scratch = vec![0u8; channels::scratch_len(pw, ph)];
    let ch = channels::compute(view, &mut scratch).map_err(|e| anyhow!("channels: {e}"))?;
    let cand: Vec<_> = segs.iter().map(|s| candidates(s, quota.radius)).collect();
    let n = ch.width * ch.height;
    // Window corner in the padded frame minus the window's offset in the patch, halved.
    let corner = |v: u32| (v as usize + PAD as usize - WINDOW_OFFSET) / 2;
    let mut chunks = Vec::with_capacity(trees.len());
    for t in trees {
        let offs = offsets(&t.fids, ch.width, n);
        let mut rng = Rng::new(t.seed);
        let mut chunk = Chunk::default();
        for (seg, (pos, neg)) in segs.iter().zip(&cand) {
            for (list, k, positive) in [(pos, quota.positives, true), (neg, quota.negatives, false)]
            {
                for (oy, ox) in draw(list, k, &mut rng) {
                    let mut raw = [0u32; G2];
                    for (r, row) in raw.chunks_exact_mut(G).enumerate() {
                        let s = (oy as usize + r) * seg.width + ox as usize;
                        row.copy_from_slice(&seg.ids[s..s + G]);
                    }
                    let Some((label, _)) = relabel(&raw) else {
                        continue;
                    };
                    patch_features(&ch, &offs, corner(oy), corner(ox), &mut chunk.values);
                    chunk.labels.push(label);
                    if positive {
                        chunk.positives += 1;
                    } else {
                        chunk.negatives += 1;
                    }
                }
            }
        }
        chunks.push(chunk);
    }
    Ok(chunks)
}

#[cfg(test)]
mod tests {
    use super::*;
    use tod_core::edge_forest::features::{self, FEATURES};

    fn split_at_column(w: usize, h: usize, x0: usize) -> Segmentation {
        Segmentation {
            width: w,
            height: h,
            ids: (0..w * h).map(|i| u32::from(i % w >= x0)).collect(),
        }
    }

    #[test]
    fn windows_near_the_boundary_are_positive() {
        // Segment 0 left of column 20, segment 1 from it on: boundary pixels at column 19.
        // Window centres are at ox + 8 for ox = 0, 2, .., 24; positive iff |ox + 8 - 19| < 8.
        let seg = split_at_column(40, 20, 20);
        let (pos, neg) = candidates(&seg, 8);
        let cols = |l: &[(u32, u32)], oy: u32| -> Vec<u32> {
            l.iter().filter(|p| p.0 == oy).map(|p| p.1).collect()
        };
        assert_eq!(cols(&pos, 0), [4, 6, 8, 10, 12, 14, 16, 18]);
        assert_eq!(cols(&neg, 0), [0, 2, 20, 22, 24]);
        // Rows oy = 0, 2, 4 (20 - 16 = 4).
        assert_eq!((pos.len(), neg.len()), (3 * 8, 3 * 5));
        let b = boundary(&seg);
        assert!(b[19] && !b[18] && !b[20]);
        let flat = split_at_column(40, 20, 40);
        assert!(candidates(&flat, 8).0.is_empty());
        assert_eq!(candidates(&split_at_column(15, 20, 5), 8), (vec![], vec![]));
    }

    #[test]
    fn samples_carry_core_features_and_relabelled_windows() {
        let (w, h) = (40u32, 20u32);
        let img = RgbImage::from_fn(w, h, |x, y| {
            image::Rgb([(x * 6) as u8, (y * 11) as u8, if x < 20 { 30 } else { 220 }])
        });
        let seg = split_at_column(w as usize, h as usize, 20);
        let fids: Vec<u32> = (0..FEATURES as u32).step_by(37).collect();
        let req = [TreeRequest {
            fids: fids.clone(),
            seed: 9,
        }];
        let quota = Quota {
            positives: 2,
            negatives: 100,
            radius: 8,
        };
        let chunks = sample_image(&img, std::slice::from_ref(&seg), &req, quota).unwrap();
        let c = &chunks[0];
        assert_eq!((c.positives, c.negatives), (2, 15));
        assert_eq!(c.values.len(), 17 * fids.len());
        // Every negative lies wholly on one side: one segment, label 0 everywhere.
        for l in &c.labels[2..] {
            assert!(l.iter().all(|&v| v == 0));
        }
        // Positives hold the split; the left part (if any) is 0.
        assert!(c.labels[..2].iter().all(|l| l[0] == 0 && l[G - 1] <= 1));
        // Features equal the core's `value` at the documented channel corner.
        let padded = pad_frame(&img).unwrap();
        let px: Vec<[u8; 3]> = padded.pixels().map(|p| p.0).collect();
        let view = ImageView::new(&px, padded.width() as usize, padded.height() as usize).unwrap();
        let mut scratch = vec![0u8; channels::scratch_len(view.width(), view.height())];
        let ch = channels::compute(view, &mut scratch).unwrap();
        let (pos, _) = candidates(&seg, 8);
        let mut rng = Rng::new(9);
        let first = draw(&pos, 2, &mut rng)[0];
        let (r0, c0) = ((first.0 as usize + 8) / 2, (first.1 as usize + 8) / 2);
        let want: Vec<i32> = fids
            .iter()
            .map(|&f| features::value(&ch, f as usize, r0, c0))
            .collect();
        assert_eq!(&c.values[..fids.len()], &want[..]);
    }
}
