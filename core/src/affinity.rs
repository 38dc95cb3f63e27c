//! Superpixel affinities from the edge forest's leaf segmentations (spec §3 "Affinities and
//! UCM"): the release's boundary strength `1 − A_st` for the ultrametric contour map of
//! [`crate::ucm`].
//!
//! Every grid location of the edge forest (stride 2) predicts, per tree, a g x g segmentation
//! of the window around it (the leaf's segmentation, g = 16). Where that window covers two
//! superpixels `s` and `t` that share an atomic edge, the prediction says how often a pixel of
//! `s` and a pixel of `t` lie in the same segment: `same = Σ_k n_sk · n_tk` out of
//! `pairs = n_s · n_t` pixel pairs (`n_sk` the pixels of `s` in segment `k`). The affinity of
//! the atomic edge is the pooled ratio over the windows and trees,
//! `A_st = Σ same / Σ pairs`, and its boundary strength `1 − A_st` in **Q0.16** (rounded,
//! halves up; 65535 for an edge no window sees). Sums are exact integers (`u64`), so the
//! result depends only on the leaves reached, not on any order of accumulation.
//!
//! Sampling, for speed: the windows of every [`ROW_STEP`]-th grid row (all columns), and in
//! each window the pixels of every [`PIXEL_STEP`]-th row and column. A pixel is still seen by
//! 16 windows of each of the 4 trees of its location parity, which is plenty for a ratio.
//!
//! The trees of a location are those of the edge map ([`crate::edge_forest::detect::votes`]: the
//! location's parity picks the half of the forest). A window's pixels outside the layer
//! (the forest's padding) are not counted; a window holds at most [`MAX_LOCAL`] distinct
//! superpixels, pixels of any further ones are not counted (a window is 16 x 16 pixels, and
//! superpixels are tens of pixels wide, so this does not happen in practice).
//!
//! The channels are computed again from the layer's working image (the edge map's stage has
//! given its memory away by the time the superpixels exist); all memory is the caller's
//! ([`scratch_len`]).

use crate::arena::{bytes_for, Arena};
use crate::atomic_edges::AtomicEdge;
use crate::channels::{self, Channels};
use crate::edge_forest::detect::{grid_size, too_large, Taps, WALK_LANES};
use crate::edge_forest::model::{EdgeForestModel, IMAGE_PATCH, STRIDE};
use crate::edge_forest::pad;
use crate::{Error, ImageView};

/// Most distinct superpixels counted in one window.
pub const MAX_LOCAL: usize = 16;

/// Local index of a pixel that is not counted.
const SKIP: u8 = u8::MAX;

/// Window pixels sampled: every `PIXEL_STEP`-th row and column of the g x g window, from
/// the first (64 of 256 for g = 16).
pub const PIXEL_STEP: usize = 2;

/// Grid rows sampled: every `ROW_STEP`-th row of locations, from the first, all columns (so
/// both halves of the forest take part).
pub const ROW_STEP: usize = 2;

/// Bytes of scratch [`boundary_strength`] needs for a `width` x `height` layer with `edges`
/// atomic edges (monotone in all three).
pub const fn scratch_len(width: usize, height: usize, edges: usize) -> usize {
    let (pw, ph) = pad::padded_size(width, height);
    let work = channels::work_len(pw, ph);
    let sums = 2 * bytes_for::<u64>(edges);
    bytes_for::<[u8; 3]>(pw * ph)
        + channels::output_len(pw, ph)
        + if work > sums { work } else { sums }
}

/// The atomic edge of regions `a < b` in `table` (sorted by `(a, b)`).
fn find(table: &[AtomicEdge], a: u16, b: u16) -> Option<usize> {
    table.binary_search_by(|e| (e.a, e.b).cmp(&(a, b))).ok()
}

/// Per atomic edge of `table` (sorted by `(a, b)`, as [`crate::atomic_edges::extract`] writes
/// it), the boundary strength `1 − A_st` (u16 Q0.16) into `out`.
///
/// `rgb`: the layer's working image; `labels`: its superpixel labels (same size); `scratch`:
/// at least [`scratch_len`]`(width, height, table.len())` bytes.
///
/// Errors: `SizeMismatch` when the two maps differ in size; `BufferTooSmall` for a short
/// `out` or `scratch`; `ParameterOutOfRange` for a layer too large for the forest; the
/// channels' errors for a layer below 2x2.
pub fn boundary_strength(
    model: &EdgeForestModel<'_>,
    rgb: ImageView<'_, [u8; 3]>,
    labels: ImageView<'_, u16>,
    table: &[AtomicEdge],
    scratch: &mut [u8],
    out: &mut [u16],
) -> Result<(), Error> {
    let (w, h) = (rgb.width(), rgb.height());
    if (labels.width(), labels.height()) != (w, h) {
        return Err(Error::SizeMismatch {
            expected: (w, h),
            got: (labels.width(), labels.height()),
        });
    }
    if too_large(w, h) {
        return Err(Error::ParameterOutOfRange);
    }
    let e = table.len();
    if out.len() < e {
        return Err(Error::BufferTooSmall {
            needed: e,
            got: out.len(),
        });
    }
    let needed = scratch_len(w, h, e);
    if scratch.len() < needed {
        return Err(Error::BufferTooSmall {
            needed,
            got: scratch.len(),
        });
    }
    let (pw, ph) = pad::padded_size(w, h);
    let mut arena = Arena::new(scratch);
    let padded: &mut [[u8; 3]] = arena.take_uncleared(pw * ph)?;
    let chn_out: &mut [u8] = arena.take_uncleared(channels::output_len(pw, ph))?;
    let work = arena.rest();
    pad::pad(rgb, padded)?;
    let ch = channels::compute_into(ImageView::new(&*padded, pw, ph)?, &mut *work, chn_out)?;
    // The channels' working planes are free again: the sums live there.
    let mut arena = Arena::new(work);
    let same: &mut [u64] = arena.take(e)?;
    let pairs: &mut [u64] = arena.take(e)?;
    accumulate(model, &ch, (pw, ph), labels, table, same, pairs)?;
    for ((o, &s), &p) in out[..e].iter_mut().zip(same.iter()).zip(pairs.iter()) {
        *o = strength(s, p);
    }
    Ok(())
}

/// `1 − same / pairs` in Q0.16, rounded (halves up); 65535 when `pairs` is 0.
pub fn strength(same: u64, pairs: u64) -> u16 {
    if pairs == 0 {
        return u16::MAX;
    }
    // same ≤ pairs, so the ratio is at most 1; u128 keeps `same << 16` exact for any count.
    let a = ((u128::from(same) << 16) + u128::from(pairs) / 2) / u128::from(pairs);
    (65536u128.saturating_sub(a)).min(65535) as u16
}

/// Adds the sampled windows' and their trees' pixel-pair counts to `same` and `pairs` (per
/// atomic edge); `ParameterOutOfRange` for channel planes too large for the feature table.
fn accumulate(
    model: &EdgeForestModel<'_>,
    ch: &Channels<'_>,
    (pw, ph): (usize, usize),
    labels: ImageView<'_, u16>,
    table: &[AtomicEdge],
    same: &mut [u64],
    pairs: &mut [u64],
) -> Result<(), Error> {
    let (w, h) = (labels.width(), labels.height());
    let g = model.out();
    let (gw, gh) = grid_size(pw, ph);
    let (trees, per_loc) = (model.trees(), model.trees_per_location());
    let Some(taps) = Taps::new(ch) else {
        return Err(Error::ParameterOutOfRange);
    };
    // Vote-map position of the window's first pixel, minus the layer's offset in the padded
    // frame: window pixel (i, j) of location (r, c) is layer pixel
    // (STRIDE·r + i − off, STRIDE·c + j − off).
    let off = pad::PAD - (IMAGE_PATCH - g) / 2;
    // The window's sampled pixels inside the layer whose superpixel is counted: their index
    // in the leaf's segmentation and the superpixel's local index; the window's superpixels;
    // per (segment, local superpixel) the pixel count.
    let mut samples = [(0u8, 0u8); 256];
    let mut ids = [0u16; MAX_LOCAL];
    let mut hist = [[0u32; MAX_LOCAL]; 256];
    let mut used = [false; 256];
    let mut segs_seen = [0u8; 256];
    for r in (0..gh).step_by(ROW_STEP) {
        for c in 0..gw {
            let mut count = 0usize;
            let mut n = 0usize;
            // The last label seen and its slot: runs of one label are the common case.
            let mut last: Option<(u16, u8)> = None;
            for i in (0..g).step_by(PIXEL_STEP) {
                let Some(row) = (STRIDE * r + i)
                    .checked_sub(off)
                    .filter(|&y| y < h)
                    .and_then(|y| labels.row(y))
                else {
                    continue;
                };
                for j in (0..g).step_by(PIXEL_STEP) {
                    let Some(&l) = (STRIDE * c + j)
                        .checked_sub(off)
                        .filter(|&x| x < w)
                        .and_then(|x| row.get(x))
                    else {
                        continue;
                    };
                    let k = match last {
                        Some((m, k)) if m == l => k,
                        _ => {
                            let k = match ids[..count].iter().position(|&m| m == l) {
                                Some(k) => k as u8,
                                None if count < MAX_LOCAL => {
                                    ids[count] = l;
                                    count += 1;
                                    (count - 1) as u8
                                }
                                None => SKIP,
                            };
                            last = Some((l, k));
                            k
                        }
                    };
                    if k != SKIP {
                        if let Some(slot) = samples.get_mut(n) {
                            *slot = ((i * g + j) as u8, k);
                            n += 1;
                        }
                    }
                }
            }
            if count < 2 {
                continue;
            }
            // The window's superpixel pairs that are atomic edges (sorted labels a < b).
            let mut edges = [(0u8, 0u8, 0usize); MAX_LOCAL * (MAX_LOCAL - 1) / 2];
            let mut n_edges = 0;
            for s in 0..count {
                for t in s + 1..count {
                    let (a, b, sa, tb) = if ids[s] < ids[t] {
                        (ids[s], ids[t], s, t)
                    } else {
                        (ids[t], ids[s], t, s)
                    };
                    if let Some(k) = find(table, a, b) {
                        edges[n_edges] = (sa as u8, tb as u8, k);
                        n_edges += 1;
                    }
                }
            }
            if n_edges == 0 {
                continue;
            }
            // Sampled pixels per local superpixel: the same for every tree of the window.
            let mut size = [0u64; MAX_LOCAL];
            for &(_, k) in &samples[..n] {
                if let Some(v) = size.get_mut(usize::from(k)) {
                    *v += 1;
                }
            }
            let parity = (r + c) % 2;
            let base = r * ch.width + c;
            // The location's trees, walked [`WALK_LANES`] at a time in lock-step.
            for first in (0..per_loc).step_by(WALK_LANES) {
                let lanes: [usize; WALK_LANES] = core::array::from_fn(|l| {
                    (parity * per_loc + (first + l).min(per_loc - 1)) % trees
                });
                let leaves = model.walk_lanes(lanes, |_, f| taps.value(ch, base, f));
                for &leaf in leaves.iter().take(per_loc - first) {
                    let seg = model.segmentation(leaf);
                    // Per segment seen, the pixels of each local superpixel.
                    let mut n_segs = 0;
                    for &(p, k) in &samples[..n] {
                        let sgm = usize::from(seg.get(usize::from(p)).copied().unwrap_or(0));
                        if !used[sgm] {
                            used[sgm] = true;
                            hist[sgm] = [0; MAX_LOCAL];
                            segs_seen[n_segs] = sgm as u8;
                            n_segs += 1;
                        }
                        hist[sgm][usize::from(k)] += 1;
                    }
                    for &(s, t, k) in &edges[..n_edges] {
                        let (s, t) = (usize::from(s), usize::from(t));
                        let st: u64 = segs_seen[..n_segs]
                            .iter()
                            .map(|&sg| {
                                let row = &hist[usize::from(sg)];
                                u64::from(row[s]) * u64::from(row[t])
                            })
                            .sum();
                        if let (Some(sm), Some(pr)) = (same.get_mut(k), pairs.get_mut(k)) {
                            *sm += st;
                            *pr += size[s] * size[t];
                        }
                    }
                    for &sg in &segs_seen[..n_segs] {
                        used[usize::from(sg)] = false;
                    }
                }
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    extern crate std;
    use super::*;
    use crate::edge_forest::detect::tests::one_leaf_section;
    use std::{vec, vec::Vec};

    const G: usize = 16;

    /// A forest of one leaf with segmentation `seg` (g = 16), and its strengths on a layer
    /// whose labels are `label(x, y)`, with the table of every adjacent pair.
    fn strengths(
        seg: &[u8],
        segments: u8,
        (w, h): (usize, usize),
        label: impl Fn(usize, usize) -> u16,
        table: &[AtomicEdge],
    ) -> Vec<u16> {
        let bands = [vec![0u8], Vec::new(), Vec::new()];
        let section = one_leaf_section(G, segments, seg, &bands);
        let model = EdgeForestModel::parse(&section).expect("hand-built section parses");
        let rgb: Vec<[u8; 3]> = (0..w * h).map(|i| [(i * 7) as u8, 90, 200]).collect();
        let labels: Vec<u16> = (0..w * h).map(|i| label(i % w, i / w)).collect();
        let mut scratch = vec![0u8; scratch_len(w, h, table.len())];
        let mut out = vec![0u16; table.len()];
        boundary_strength(
            &model,
            ImageView::new(&rgb, w, h).unwrap(),
            ImageView::new(&labels, w, h).unwrap(),
            table,
            &mut scratch,
            &mut out,
        )
        .unwrap();
        out
    }

    fn edge(a: u16, b: u16) -> AtomicEdge {
        AtomicEdge { a, b, len: 1 }
    }

    #[test]
    fn one_segment_leaves_join_every_pair() {
        let seg = [0u8; G * G];
        let s = strengths(&seg, 1, (40, 30), |x, _| u16::from(x >= 20), &[edge(0, 1)]);
        assert_eq!(s, [0]);
    }

    /// A leaf split into left and right halves (columns < 8 and ≥ 8). Regions split at the
    /// layer's column 20: a window's segment boundary lies on the region boundary only in the
    /// windows centred on it, so pairs across it are mostly in different segments, not all.
    /// A checkerboard leaf of 2x2 squares (the sampled pixels alternate) puts about half of
    /// any pair set in one segment.
    #[test]
    fn split_leaves_separate_pairs() {
        let halves: Vec<u8> = (0..G * G).map(|p| u8::from(p % G >= 8)).collect();
        let chess: Vec<u8> = (0..G * G)
            .map(|p| ((p / G / 2 + p % G / 2) % 2) as u8)
            .collect();
        let (w, h) = (40, 30);
        let lr = |x: usize, _: usize| u16::from(x >= 20);
        let split = strengths(&halves, 2, (w, h), lr, &[edge(0, 1)]);
        let board = strengths(&chess, 2, (w, h), lr, &[edge(0, 1)]);
        assert!(split[0] > 40000, "{split:?}");
        assert!((30000..35000).contains(&board[0]), "{board:?}");
        // Only the listed pairs are counted; an edge no window sees is at full strength.
        let far = strengths(&halves, 2, (w, h), lr, &[edge(0, 1), edge(1, 7)]);
        assert_eq!(far, [split[0], u16::MAX]);
    }

    #[test]
    fn ratio_rounds_and_saturates() {
        assert_eq!(strength(0, 0), u16::MAX);
        assert_eq!(strength(0, 10), u16::MAX);
        assert_eq!(strength(10, 10), 0);
        assert_eq!(strength(1, 2), 32768);
        assert_eq!(strength(u64::MAX, u64::MAX), 0);
    }

    #[test]
    fn bad_sizes_are_errors() {
        let section = one_leaf_section(G, 1, &[0u8; G * G], &[vec![0u8], Vec::new(), Vec::new()]);
        let model = EdgeForestModel::parse(&section).unwrap();
        let rgb = vec![[0u8; 3]; 20 * 10];
        let labels = vec![0u16; 20 * 10];
        let table = [edge(0, 1)];
        let mut out = [0u16; 1];
        let mut scratch = vec![0u8; scratch_len(20, 10, 1)];
        let img = ImageView::new(&rgb, 20, 10).unwrap();
        let wrong = ImageView::new(&labels[..19 * 10], 19, 10).unwrap();
        assert!(matches!(
            boundary_strength(&model, img, wrong, &table, &mut scratch, &mut out),
            Err(Error::SizeMismatch { .. })
        ));
        let lab = ImageView::new(&labels, 20, 10).unwrap();
        let short = scratch.len() - 1;
        assert!(matches!(
            boundary_strength(&model, img, lab, &table, &mut scratch[..short], &mut out),
            Err(Error::BufferTooSmall { .. })
        ));
        assert!(matches!(
            boundary_strength(&model, img, lab, &table, &mut scratch, &mut []),
            Err(Error::BufferTooSmall { .. })
        ));
        assert!(boundary_strength(&model, img, lab, &table, &mut scratch, &mut out).is_ok());
    }
}
