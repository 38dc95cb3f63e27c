//! Obstacle-aware occlusion edges (spec §4).
//!
//! Takes one layer's RGB crop (`[u8; 3]`), its edge map E (u16 Q0.16), the superpixel label map
//! (u16, values `0..regions`), the per-pixel edge-id map (u16, 0 = not a boundary pixel, else
//! `1 +` index into the atomic-edge table, spec §3) and the atomic-edge table; gives
//!
//! 1. [`features`]: one vector of [`FEATURES`] `i32` per atomic edge, in the fixed-point format
//!    each feature's constant documents (table below);
//! 2. [`score`]: the linear (ridge-regression) classifier's occlusion score per edge, u16 Q0.16
//!    clamped to [0, 1], from the `OCCL` section ([`OcclusionModel`]);
//! 3. [`occlusion_map`]: the layer's occlusion edge map O, u16 Q0.16: at a boundary pixel of
//!    edge k, `round(score_k · E / 65536)` (the paper's score-weighted edge), 0 elsewhere;
//! 4. [`fuse_with_ucm`]: the release's alternative `O² + (1 − O)·U` with an ultrametric contour
//!    map U, normalised by its maximum.
//!
//! Colour is read in an integer opponent space: `I = R + G + B` (0..=765),
//! `O1 = R − G + 255` (0..=510), `O2 = R + G − 2B + 510` (0..=1020), each histogrammed into 8
//! equal bins (`v · 8 / (max + 1)`). Texture is the integer gradient magnitude of I,
//! `T = |I(x+1,y) − I(x−1,y)| + |I(x,y+1) − I(x,y−1)|` (border pixels replicated, 0..=3060),
//! histogrammed into 8 octave bins: `[0,8)`, `[8,16)`, ..., `[256,512)`, `[512,∞)`.
//!
//! Per-edge statistics are over the edge's own pixels in the id map (its `len` in the table is
//! not used), n of them; region statistics over every pixel of the label map with that label.
//! Side statistics (features 9-19) are 0 when either region has no pixel. Every feature is an
//! exact integer quotient rounded to nearest once (halves away from zero), except the standard
//! deviation (floors of the variance and its root in 2^-8 and 2^-4 LSB, then a rounding) and
//! the chi-square distances (a floor per bin in units of 2^-20, then one rounding of the sum).
//!
//! | # | constant | meaning | format |
//! |---|---|---|---|
//! | 0 | [`F_E_MEAN`] | mean E over the edge's pixels | Q0.16 |
//! | 1 | [`F_E_MAX`] | max E | Q0.16 |
//! | 2 | [`F_E_STD`] | population standard deviation of E: `⌊(⌊√⌊256(nΣE² − (ΣE)²)/n²⌋⌋ + 8) / 16⌋` | Q0.16 |
//! | 3 | [`F_LENGTH`] | n, the edge's pixel count | integer |
//! | 4 | [`F_ORIENT_COS`] | `(Sxx − Syy)/(Sxx + Syy)`, S the central second moments of the pixels' (x, y); +1 horizontal, −1 vertical, 0 if the sum is 0 | signed Q0.16 |
//! | 5 | [`F_ORIENT_SIN`] | `abs(2 Sxy)/(Sxx + Syy)` (0 if the sum is 0) | Q0.16 |
//! | 6 | [`F_ROW`] | mean pixel row (0 = top) / height | Q0.16 |
//! | 7 | [`F_AREA_MIN`] | smaller side's pixel count / (width · height) | Q0.24 (fine: sides are small fractions of the image) |
//! | 8 | [`F_AREA_MAX`] | larger side's pixel count / (width · height) | Q0.24 |
//! | 9-11 | [`F_DMEAN_I`].. | `abs(mean_a − mean_b)` of I, O1, O2 | 1/256 of the channel's integer unit |
//! | 12 | [`F_DMEAN_T`] | `abs(mean_a − mean_b)` of T | 1/256 of T's unit |
//! | 13, 14 | [`F_MEAN_I_MIN`], [`F_MEAN_I_MAX`] | smaller / larger side mean of I | 1/256 |
//! | 15, 16 | [`F_MEAN_T_MIN`], [`F_MEAN_T_MAX`] | smaller / larger side mean of T | 1/256 |
//! | 17 | [`F_CHI2_COLOUR`] | `½ Σ (p − q)²/(p + q)` over the 24 colour bins of the normalised side histograms, / 3 | Q0.16, [0, 1] |
//! | 18 | [`F_L1_COLOUR`] | `½ Σ abs(p − q)` over the 24 colour bins, / 3 | Q0.16, [0, 1] |
//! | 19 | [`F_CHI2_TEXTURE`] | `½ Σ (p − q)²/(p + q)` over the 8 texture bins | Q0.16, [0, 1] |
//!
//! Limits: the image may hold at most 2^26 pixels and be at most 65535 wide and high (so
//! every sum fits its integer), `ParameterOutOfRange` otherwise, and also when a label is
//! `>= regions`, an edge id exceeds the table, or a table entry names a region `>= regions`.

pub mod model;

use crate::arena::{bytes_for, Arena};
use crate::atomic_edges::AtomicEdge;
use crate::{Error, ImageView};
pub use model::{score, OcclusionModel, TAG};

/// Features per atomic edge.
pub const FEATURES: usize = 20;
/// Mean edge strength, Q0.16.
pub const F_E_MEAN: usize = 0;
/// Max edge strength, Q0.16.
pub const F_E_MAX: usize = 1;
/// Standard deviation of the edge strength, Q0.16.
pub const F_E_STD: usize = 2;
/// Pixel count.
pub const F_LENGTH: usize = 3;
/// Orientation cue `(Sxx − Syy)/(Sxx + Syy)`, signed Q0.16.
pub const F_ORIENT_COS: usize = 4;
/// Orientation cue `|2Sxy|/(Sxx + Syy)`, Q0.16.
pub const F_ORIENT_SIN: usize = 5;
/// Mean row / height, Q0.16.
pub const F_ROW: usize = 6;
/// Smaller side's area / image area, Q0.24.
pub const F_AREA_MIN: usize = 7;
/// Larger side's area / image area, Q0.24.
pub const F_AREA_MAX: usize = 8;
/// Side mean difference of I (then O1, O2 at +1, +2), 1/256 units.
pub const F_DMEAN_I: usize = 9;
/// Side mean difference of T, 1/256 units.
pub const F_DMEAN_T: usize = 12;
/// Smaller side mean of I, 1/256 units.
pub const F_MEAN_I_MIN: usize = 13;
/// Larger side mean of I, 1/256 units.
pub const F_MEAN_I_MAX: usize = 14;
/// Smaller side mean of T, 1/256 units.
pub const F_MEAN_T_MIN: usize = 15;
/// Larger side mean of T, 1/256 units.
pub const F_MEAN_T_MAX: usize = 16;
/// Chi-square distance of the colour histograms, Q0.16.
pub const F_CHI2_COLOUR: usize = 17;
/// L1 (total variation) distance of the colour histograms, Q0.16.
pub const F_L1_COLOUR: usize = 18;
/// Chi-square distance of the texture histograms, Q0.16.
pub const F_CHI2_TEXTURE: usize = 19;

/// Colour channels of the opponent space (I, O1, O2).
pub const COLOUR_CHANNELS: usize = 3;
/// Bins per histogram.
pub const BINS: usize = 8;
/// Histogram bins per region: 3 colour channels and texture.
pub const REGION_BINS: usize = (COLOUR_CHANNELS + 1) * BINS;
/// Largest image (pixels) the sums are sized for.
pub const MAX_PIXELS: usize = 1 << 26;

/// Per-region accumulators (scratch).
#[derive(Clone, Copy, Debug, Default, bytemuck::Pod, bytemuck::Zeroable)]
#[repr(C)]
struct RegionAcc {
    n: u64,
    /// Sums of I, O1, O2, T.
    sum: [u64; 4],
    /// Histograms: I, O1, O2, T, 8 bins each.
    hist: [u32; REGION_BINS],
}

/// Per-edge accumulators (scratch).
#[derive(Clone, Copy, Debug, Default, bytemuck::Pod, bytemuck::Zeroable)]
#[repr(C)]
struct EdgeAcc {
    n: u64,
    se: u64,
    se2: u64,
    max: u64,
    sx: u64,
    sy: u64,
    sxx: u64,
    syy: u64,
    sxy: u64,
}

/// Scratch bytes [`features`] needs for an image of `width` x `height` with `regions` labels
/// and `edges` atomic edges (independent of the image size).
pub fn scratch_len(width: usize, height: usize, regions: usize, edges: usize) -> usize {
    let _ = (width, height);
    bytes_for::<RegionAcc>(regions) + bytes_for::<EdgeAcc>(edges)
}

/// The colour histogram bins of a pixel (I, O1, O2) and its I value.
#[inline]
fn opponent(p: [u8; 3]) -> [u32; 3] {
    let (r, g, b) = (u32::from(p[0]), u32::from(p[1]), u32::from(p[2]));
    [r + g + b, r + 255 - g, r + g + 510 - 2 * b]
}

/// Largest value + 1 of I, O1, O2.
const COLOUR_RANGE: [u32; 3] = [766, 511, 1021];

/// Texture bin of a gradient magnitude: `[0,8)` → 0, `[8,16)` → 1, ..., `[512,∞)` → 7.
#[inline]
pub fn texture_bin(t: u32) -> usize {
    if t < 8 {
        0
    } else {
        ((31 - t.leading_zeros()) as usize - 2).min(BINS - 1)
    }
}

/// Colour bin of channel `c` value `v`.
#[inline]
pub fn colour_bin(c: usize, v: u32) -> usize {
    let range = COLOUR_RANGE.get(c).copied().unwrap_or(1);
    ((v * BINS as u32) / range) as usize
}

#[inline]
fn intensity(p: [u8; 3]) -> i32 {
    i32::from(p[0]) + i32::from(p[1]) + i32::from(p[2])
}

fn same_size<A: Copy, B: Copy>(a: &ImageView<'_, A>, b: &ImageView<'_, B>) -> Result<(), Error> {
    if a.width() != b.width() || a.height() != b.height() {
        return Err(Error::SizeMismatch {
            expected: (a.width(), a.height()),
            got: (b.width(), b.height()),
        });
    }
    Ok(())
}

/// `num / den` rounded to nearest (halves up), for non-negative `num`; 0 when `den` is 0.
#[inline]
fn div(num: u128, den: u128) -> i32 {
    (num + den / 2)
        .checked_div(den)
        .map_or(0, |q| q.min(i32::MAX as u128) as i32)
}

/// `num / den` rounded to nearest (halves away from zero), for positive `den`.
#[inline]
fn div_signed(num: i128, den: i128) -> i32 {
    let r = div(num.unsigned_abs(), den.unsigned_abs());
    if num < 0 {
        -r
    } else {
        r
    }
}

/// Feature vectors of every atomic edge, `out[k]` for `table[k]`, in the formats of the
/// module's table. `out` must hold at least `table.len()` vectors; `scratch` at least
/// [`scratch_len`] bytes. All four images must have the same size.
#[allow(clippy::too_many_arguments)]
pub fn features(
    rgb: ImageView<'_, [u8; 3]>,
    edges: ImageView<'_, u16>,
    labels: ImageView<'_, u16>,
    regions: usize,
    edge_id: ImageView<'_, u16>,
    table: &[AtomicEdge],
    scratch: &mut [u8],
    out: &mut [[i32; FEATURES]],
) -> Result<(), Error> {
    same_size(&rgb, &edges)?;
    same_size(&rgb, &labels)?;
    same_size(&rgb, &edge_id)?;
    let (w, h) = (rgb.width(), rgb.height());
    if w > 65535 || h > 65535 || w * h > MAX_PIXELS {
        return Err(Error::ParameterOutOfRange);
    }
    if out.len() < table.len() {
        return Err(Error::BufferTooSmall {
            needed: table.len(),
            got: out.len(),
        });
    }
    if table
        .iter()
        .any(|e| usize::from(e.a) >= regions || usize::from(e.b) >= regions)
    {
        return Err(Error::ParameterOutOfRange);
    }
    let needed = scratch_len(w, h, regions, table.len());
    if scratch.len() < needed {
        return Err(Error::BufferTooSmall {
            needed,
            got: scratch.len(),
        });
    }
    let mut arena = Arena::new(scratch);
    let reg: &mut [RegionAcc] = arena.take(regions)?;
    let acc: &mut [EdgeAcc] = arena.take(table.len())?;

    for y in 0..h {
        let (Some(row), Some(up), Some(down)) = (
            rgb.row(y),
            rgb.row(y.saturating_sub(1)),
            rgb.row((y + 1).min(h - 1)),
        ) else {
            return Err(Error::EmptyImage);
        };
        let (Some(lrow), Some(erow), Some(idrow)) = (labels.row(y), edges.row(y), edge_id.row(y))
        else {
            return Err(Error::EmptyImage);
        };
        for x in 0..w {
            let l = usize::from(lrow[x]);
            let r = reg.get_mut(l).ok_or(Error::ParameterOutOfRange)?;
            let p = row[x];
            let col = opponent(p);
            let left = row[x.saturating_sub(1)];
            let right = row[(x + 1).min(w - 1)];
            let t = (intensity(right) - intensity(left)).unsigned_abs()
                + (intensity(down[x]) - intensity(up[x])).unsigned_abs();
            r.n += 1;
            for (c, &v) in col.iter().enumerate() {
                r.sum[c] += u64::from(v);
                r.hist[c * BINS + colour_bin(c, v)] += 1;
            }
            r.sum[3] += u64::from(t);
            r.hist[3 * BINS + texture_bin(t)] += 1;

            let id = usize::from(idrow[x]);
            if id != 0 {
                let a = acc.get_mut(id - 1).ok_or(Error::ParameterOutOfRange)?;
                let e = u64::from(erow[x]);
                let (xu, yu) = (x as u64, y as u64);
                a.n += 1;
                a.se += e;
                a.se2 += e * e;
                a.max = a.max.max(e);
                a.sx += xu;
                a.sy += yu;
                a.sxx += xu * xu;
                a.syy += yu * yu;
                a.sxy += xu * yu;
            }
        }
    }

    let area = (w * h) as u128;
    for ((f, e), a) in out.iter_mut().zip(table).zip(acc.iter()) {
        *f = [0; FEATURES];
        let n = u128::from(a.n);
        if n > 0 {
            f[F_E_MEAN] = div(a.se.into(), n);
            f[F_E_MAX] = a.max as i32;
            // Variance in units of 2^-8 LSB², its root in 2^-4 LSB, rounded to LSB.
            let var =
                ((n * u128::from(a.se2) - u128::from(a.se) * u128::from(a.se)) << 8) / (n * n);
            let root = crate::channels::gradient::isqrt(var as u64);
            f[F_E_STD] = ((root + 8) >> 4) as i32;
            f[F_LENGTH] = a.n as i32;
            let (sx, sy) = (i128::from(a.sx), i128::from(a.sy));
            let ni = n as i128;
            let sxx = ni * i128::from(a.sxx) - sx * sx;
            let syy = ni * i128::from(a.syy) - sy * sy;
            let sxy = ni * i128::from(a.sxy) - sx * sy;
            let tr = sxx + syy;
            if tr > 0 {
                f[F_ORIENT_COS] = div_signed((sxx - syy) * 65536, tr);
                f[F_ORIENT_SIN] = div(((2 * sxy).unsigned_abs()) << 16, tr as u128);
            }
            f[F_ROW] = div(u128::from(a.sy) << 16, n * h as u128);
        }
        let (Some(ra), Some(rb)) = (reg.get(usize::from(e.a)), reg.get(usize::from(e.b))) else {
            return Err(Error::ParameterOutOfRange);
        };
        let (na, nb) = (u128::from(ra.n), u128::from(rb.n));
        f[F_AREA_MIN] = div(na.min(nb) << 24, area);
        f[F_AREA_MAX] = div(na.max(nb) << 24, area);
        if na == 0 || nb == 0 {
            continue;
        }
        side_features(ra, rb, f);
    }
    Ok(())
}

/// Features 9-19 of two non-empty regions.
fn side_features(ra: &RegionAcc, rb: &RegionAcc, f: &mut [i32; FEATURES]) {
    let (na, nb) = (i128::from(ra.n), i128::from(rb.n));
    let nab = na * nb;
    for c in 0..4 {
        // |Σa/na − Σb/nb| · 256 = |Σa·nb − Σb·na| · 256 / (na·nb), exact before the division.
        let d = (i128::from(ra.sum[c]) * nb - i128::from(rb.sum[c]) * na).unsigned_abs();
        f[F_DMEAN_I + c] = div(d << 8, nab as u128);
    }
    let mean = |r: &RegionAcc, c: usize| div(u128::from(r.sum[c]) << 8, u128::from(r.n));
    let (ia, ib) = (mean(ra, 0), mean(rb, 0));
    f[F_MEAN_I_MIN] = ia.min(ib);
    f[F_MEAN_I_MAX] = ia.max(ib);
    let (ta, tb) = (mean(ra, 3), mean(rb, 3));
    f[F_MEAN_T_MIN] = ta.min(tb);
    f[F_MEAN_T_MAX] = ta.max(tb);
    // Chi-square terms in units of 2^-20: (ha·nb − hb·na)² / (na·nb·(ha·nb + hb·na)), which is
    // (p − q)²/(p + q) for p = ha/na, q = hb/nb.
    let mut chi_c: u128 = 0;
    let mut l1_c: u128 = 0;
    let mut chi_t: u128 = 0;
    for i in 0..REGION_BINS {
        let (ha, hb) = (i128::from(ra.hist[i]), i128::from(rb.hist[i]));
        let s = (ha * nb + hb * na) as u128;
        if s == 0 {
            continue;
        }
        let d = (ha * nb - hb * na).unsigned_abs();
        let term = ((d * d) << 20) / (nab as u128 * s);
        if i < COLOUR_CHANNELS * BINS {
            chi_c += term;
            l1_c += d;
        } else {
            chi_t += term;
        }
    }
    // ½ · Σ / 3 for colour, ½ · Σ for texture, 2^-20 → 2^-16, rounded.
    f[F_CHI2_COLOUR] = ((chi_c + 48) / 96) as i32;
    f[F_CHI2_TEXTURE] = ((chi_t + 16) / 32) as i32;
    f[F_L1_COLOUR] = div(l1_c << 16, 6 * nab as u128);
}

/// The layer's occlusion edge map, u16 Q0.16, same size as `edges` (`out` tightly packed,
/// `width · height` values): at a pixel with edge id k + 1, `round(scores[k] · E / 65536)`,
/// 0 where the id is 0. An id beyond `scores` is `ParameterOutOfRange` (checked before
/// anything is written).
pub fn occlusion_map(
    edges: ImageView<'_, u16>,
    edge_id: ImageView<'_, u16>,
    scores: &[u16],
    out: &mut [u16],
) -> Result<(), Error> {
    same_size(&edges, &edge_id)?;
    let (w, h) = (edges.width(), edges.height());
    if out.len() < w * h {
        return Err(Error::BufferTooSmall {
            needed: w * h,
            got: out.len(),
        });
    }
    crate::atomic_edges::check_ids(edge_id, scores.len())?;
    for ((orow, erow), idrow) in out.chunks_mut(w).zip(edges.rows()).zip(edge_id.rows()) {
        for ((o, &e), &id) in orow.iter_mut().zip(erow).zip(idrow) {
            *o = match usize::from(id).checked_sub(1).and_then(|k| scores.get(k)) {
                Some(&s) => ((u32::from(s) * u32::from(e) + 32768) >> 16) as u16,
                None => 0,
            };
        }
    }
    Ok(())
}

/// The release's alternative edge map (spec §4), `F = O² + (1 − O)·U` normalised by its
/// maximum: `O` an occlusion map and `U` an ultrametric contour map, both u16 Q0.16 and of the
/// same size; `out` (tightly packed, `width · height`) u16 Q0.16 with the maximum at 65535
/// (all 0 when F is 0 everywhere). F is formed exactly in Q0.32 (`o² + (65536 − o)·u`) and
/// rounded once: `round(F · 65535 / max F)`. In the release O is the per-edge score on the
/// edge's pixels (unverified); [`occlusion_map`] with an all-65535 edge map gives that.
pub fn fuse_with_ucm(
    occ: ImageView<'_, u16>,
    ucm: ImageView<'_, u16>,
    out: &mut [u16],
) -> Result<(), Error> {
    same_size(&occ, &ucm)?;
    let (w, h) = (occ.width(), occ.height());
    if out.len() < w * h {
        return Err(Error::BufferTooSmall {
            needed: w * h,
            got: out.len(),
        });
    }
    let fused = |o: u16, u: u16| {
        let (o, u) = (u64::from(o), u64::from(u));
        o * o + (65536 - o) * u
    };
    let mut max = 0u64;
    for (orow, urow) in occ.rows().zip(ucm.rows()) {
        for (&o, &u) in orow.iter().zip(urow) {
            max = max.max(fused(o, u));
        }
    }
    for ((dst, orow), urow) in out.chunks_mut(w).zip(occ.rows()).zip(ucm.rows()) {
        for ((d, &o), &u) in dst.iter_mut().zip(orow).zip(urow) {
            *d = (u128::from(fused(o, u)) * 65535 + u128::from(max / 2))
                .checked_div(u128::from(max))
                .map_or(0, |v| v.min(65535) as u16);
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    extern crate std;
    use super::*;
    use std::vec;
    use std::vec::Vec;

    /// Labels (A, B, C = 0, 1, 2) and edge ids ('0' none, '1'.. edge index + 1).
    const LABELS: [&str; 5] = ["AAAABBBB", "AAAABBBB", "AAAABBBB", "CCCCCCCC", "CCCCCCCC"];
    const IDS: [&str; 5] = ["00010000", "00010000", "22213333", "00000000", "00000000"];
    const TABLE: [AtomicEdge; 3] = [
        AtomicEdge { a: 0, b: 1, len: 3 },
        AtomicEdge { a: 0, b: 2, len: 3 },
        AtomicEdge { a: 1, b: 2, len: 4 },
    ];
    const COLOURS: [[u8; 3]; 3] = [[200, 0, 0], [0, 100, 0], [50, 50, 50]];

    fn scene() -> (Vec<[u8; 3]>, Vec<u16>, Vec<u16>, Vec<u16>) {
        let mut rgb = Vec::new();
        let mut lab = Vec::new();
        let mut ids = Vec::new();
        for (lr, ir) in LABELS.iter().zip(IDS) {
            for (l, i) in lr.bytes().zip(ir.bytes()) {
                let l = usize::from(l - b'A');
                lab.push(l as u16);
                rgb.push(COLOURS[l]);
                ids.push(u16::from(i - b'0'));
            }
        }
        let mut e = vec![0u16; 40];
        e[3] = 1000;
        e[8 + 3] = 2000;
        e[16 + 3] = 6000;
        for x in [0, 1, 2] {
            e[16 + x] = 500;
        }
        for x in 4..8 {
            e[16 + x] = 40000;
        }
        (rgb, e, lab, ids)
    }

    fn run(
        rgb: &[[u8; 3]],
        e: &[u16],
        lab: &[u16],
        ids: &[u16],
    ) -> Result<Vec<[i32; FEATURES]>, Error> {
        let mut scratch = vec![0u8; scratch_len(8, 5, 3, 3)];
        let mut out = vec![[0; FEATURES]; 3];
        features(
            ImageView::new(rgb, 8, 5)?,
            ImageView::new(e, 8, 5)?,
            ImageView::new(lab, 8, 5)?,
            3,
            ImageView::new(ids, 8, 5)?,
            &TABLE,
            &mut scratch,
            &mut out,
        )?;
        Ok(out)
    }

    fn v(d: &[u16]) -> ImageView<'_, u16> {
        ImageView::new(d, 8, 5).unwrap()
    }

    #[test]
    fn three_regions_give_the_hand_computed_features() {
        let (rgb, e, lab, ids) = scene();
        let f = run(&rgb, &e, &lab, &ids).unwrap();
        // Edge 0: vertical, x = 3, rows 0..3, E = 1000, 2000, 6000.
        assert_eq!(f[0][F_E_MEAN], 3000);
        assert_eq!(f[0][F_E_MAX], 6000);
        assert_eq!(f[0][F_E_STD], 2160); // √4666666 = 2160.2
        assert_eq!(f[0][F_LENGTH], 3);
        assert_eq!(f[0][F_ORIENT_COS], -65536);
        assert_eq!(f[0][F_ORIENT_SIN], 0);
        assert_eq!(f[0][F_ROW], 13107); // 1/5
        assert_eq!(f[0][F_AREA_MIN], 5033165); // 12/40 · 2^24 = 5033164.8
        assert_eq!(f[0][F_AREA_MAX], 5033165);
        assert_eq!(&f[0][F_DMEAN_I..F_DMEAN_I + 3], &[25600, 76800, 25600]);
        assert_eq!(f[0][F_MEAN_I_MIN], 25600);
        assert_eq!(f[0][F_MEAN_I_MAX], 51200);
        assert_eq!(f[0][F_CHI2_COLOUR], 65536);
        assert_eq!(f[0][F_L1_COLOUR], 65536);
        // Edge 1: horizontal, row 2, E = 500.
        assert_eq!(f[1][F_E_MEAN], 500);
        assert_eq!(f[1][F_E_STD], 0);
        assert_eq!(f[1][F_ORIENT_COS], 65536);
        assert_eq!(f[1][F_ROW], 26214);
        assert_eq!(f[1][F_AREA_MAX], 6710886); // 16/40 · 2^24 = 6710886.4
        assert_eq!(&f[1][F_DMEAN_I..F_DMEAN_I + 3], &[12800, 51200, 51200]);
        assert_eq!(f[1][F_CHI2_COLOUR], 65536);
        // Edge 2: B over C, 4 px; I falls in the same bin, O1 and O2 differ: 2/3.
        assert_eq!(f[2][F_LENGTH], 4);
        assert_eq!(f[2][F_E_MEAN], 40000);
        assert_eq!(&f[2][F_DMEAN_I..F_DMEAN_I + 3], &[12800, 25600, 25600]);
        assert_eq!(f[2][F_CHI2_COLOUR], 43691);
        assert_eq!(f[2][F_L1_COLOUR], 43691);
        assert_eq!(f[2][F_MEAN_I_MIN], 25600);
        assert_eq!(f[2][F_MEAN_I_MAX], 38400);
    }

    #[test]
    fn texture_and_colour_bins() {
        let want = [
            (0, 0),
            (7, 0),
            (8, 1),
            (15, 1),
            (16, 2),
            (511, 6),
            (512, 7),
            (3060, 7),
        ];
        for (t, b) in want {
            assert_eq!(texture_bin(t), b, "{t}");
        }
        assert_eq!(colour_bin(0, 765), 7);
        assert_eq!(colour_bin(1, 510), 7);
        assert_eq!(colour_bin(2, 1020), 7);
        assert_eq!(colour_bin(2, 0), 0);
    }

    #[test]
    fn bad_inputs_are_errors() {
        let (rgb, e, mut lab, mut ids) = scene();
        ids[5] = 4; // beyond the table
        assert_eq!(run(&rgb, &e, &lab, &ids), Err(Error::ParameterOutOfRange));
        ids[5] = 0;
        lab[7] = 3; // label >= regions
        assert_eq!(run(&rgb, &e, &lab, &ids), Err(Error::ParameterOutOfRange));
        lab[7] = 1;
        let mut scratch = vec![0u8; 10];
        let mut out = vec![[0; FEATURES]; 3];
        let r = features(
            ImageView::new(&rgb, 8, 5).unwrap(),
            v(&e),
            v(&lab),
            3,
            v(&ids),
            &TABLE,
            &mut scratch,
            &mut out,
        );
        assert!(matches!(r, Err(Error::BufferTooSmall { .. })));
        let r = features(
            ImageView::new(&rgb, 8, 5).unwrap(),
            ImageView::new(&e, 4, 5).unwrap(),
            v(&lab),
            3,
            v(&ids),
            &TABLE,
            &mut scratch,
            &mut out,
        );
        assert!(matches!(r, Err(Error::SizeMismatch { .. })));
    }

    #[test]
    fn ucm_fusion_by_hand() {
        // O = 1/2, U = 1/2: 1/4 + 1/4 = 1/2; O = 0, U = 1/4: 1/4; O = 1 (65535): ≈ 1, the max.
        let o = [32768u16, 0, 65535, 0];
        let u = [32768u16, 16384, 0, 0];
        let mut out = [9u16; 4];
        fn v(d: &[u16]) -> ImageView<'_, u16> {
            ImageView::new(d, 2, 2).unwrap()
        }
        fuse_with_ucm(v(&o), v(&u), &mut out).unwrap();
        // max = 65535² (Q0.32); 2^31·65535/65535² = 32768.5 → 32769 (halves up).
        assert_eq!(out, [32769, 16384, 65535, 0]);
        let z = [0u16; 4];
        fuse_with_ucm(v(&z), v(&z), &mut out).unwrap();
        assert_eq!(out, [0; 4]);
        assert!(matches!(
            fuse_with_ucm(v(&z), v(&z), &mut out[..3]),
            Err(Error::BufferTooSmall { .. })
        ));
    }

    #[test]
    fn occlusion_map_weights_edges_by_score() {
        let (_, e, _, ids) = scene();
        let mut out = vec![7u16; 40];
        occlusion_map(v(&e), v(&ids), &[65535, 32768, 0], &mut out).unwrap();
        assert_eq!(out[3], 1000); // 1000 · 65535/65536 rounds to 1000
        assert_eq!(out[16 + 3], 6000);
        assert_eq!(out[16], 250);
        assert_eq!(out[16 + 5], 0);
        assert_eq!(out[0], 0);
        assert_eq!(
            occlusion_map(v(&e), v(&ids), &[1, 2], &mut out),
            Err(Error::ParameterOutOfRange)
        );
    }
}
