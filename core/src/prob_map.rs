//! Ranking of scored proposals and the per-pixel obstacle probability map (spec §7).
//!
//! [`rank`] takes the boxes of B^f ([`Proposal`], frame coordinates) with their forest scores
//! (**u16 Q0.16**) and keeps those scoring above `min_score`, sorted by descending score (ties:
//! the earlier box first), thinned by greedy non-maximum suppression at an exact integer IoU
//! ratio, at most `max_kept`, as [`ScoredBox`]es.
//!
//! [`probability_map`] gives **u16 Q0.16** per pixel (65535 = 1) in two bands:
//!
//! - **in-box** pixels, covered by at least one box of the kept top half (the first
//!   `⌈n/2⌉` of the `n` ranked boxes): `P = F + (65535 − F) · S / S_max`, with `S` the sum of
//!   the scores of the top-half boxes covering the pixel, `S_max` its maximum over the frame and
//!   `F` = [`ProbConfig::background_ceiling`]; this is the spec's normalised sum, mapped
//!   affinely onto `[F, 65535]` (order between in-box pixels is unchanged);
//! - **background** pixels, covered by no top-half box, with evidence `b > 0`:
//!   `P = T + (F − 1 − T) · b`, where `b ∈ [0, 1]` is the mean of (a) the sum of the scores of
//!   the other kept boxes (the lower half) covering the pixel, over its maximum, and (b) the
//!   caller's background image (u16 Q0.16, e.g. the triangle-smoothed occlusion edge map)
//!   when one is given, and `T` = [`ProbConfig::tie_band`];
//! - **tie-break** pixels, with no evidence (`b = 0`): `P = 1 + (T − 2) · d` (in LSB, `d`
//!   as a fraction, rounded) when the caller's dense image (u16 Q0.16, e.g. edge density at a coarse
//!   scale) is `d > 0` there, so that every such pixel is above 0; `P = 0` where `d = 0` or
//!   without a dense image (and for `T ≤ 1`).
//!
//! So every in-box value is at least `F`, every background value in `[T, F)` and every
//! tie-break value below `T` (rounding never crosses: see the code): the dense image only
//! orders the pixels the evidence leaves tied at 0, and changes no other order.
//!
//! Without a background the pixels outside every box would all be tied at 0, and a pixel
//! metric such as the FPR at 95 % TPR would have to take all of them at once (spec §7, last
//! bullet); the lower-half boxes and the edge map order many of them, the dense image the
//! rest.
//!
//! Scratch: [`rank_scratch_len`] (one `u32` index per box) and [`map_scratch_len`] (two rows
//! of `u32` coverage sums, built row by row from a difference array, so the map needs no
//! frame-sized temporary).

use crate::arena::{bytes_for, Arena};
use crate::proposals::Proposal;
use crate::{Error, ImageView, Rect};

/// A kept box with its score.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, bytemuck::Pod, bytemuck::Zeroable)]
#[repr(C)]
pub struct ScoredBox {
    /// Left column (frame pixels).
    pub x: u32,
    /// Top row.
    pub y: u32,
    /// Width.
    pub w: u32,
    /// Height.
    pub h: u32,
    /// Forest score, **u16 Q0.16**.
    pub score: u16,
    /// Zero; keeps the record 20 bytes with no implicit padding.
    pub reserved: u16,
}

impl ScoredBox {
    /// The box as a [`Rect`].
    pub const fn rect(&self) -> Rect {
        Rect::new(self.x, self.y, self.w, self.h)
    }
}

/// Parameters of ranking and of the probability map.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ProbConfig {
    /// Boxes must score strictly above this, Q0.16. Default 16384 (0.25, spec §7).
    pub min_score: u16,
    /// NMS drops a box whose IoU with a kept one is at least `num / den`. Default 7/10 (spec §7).
    pub nms_iou: (u64, u64),
    /// Most boxes kept. Default 1000 (spec §7).
    pub max_kept: usize,
    /// Band split between background and in-box values, Q0.16: in-box ≥ this, background
    /// below. Default 4096 (1/16): leaves 15/16 of the range to the in-box ranking, while the
    /// background still has 4096 levels to order its pixels.
    pub background_ceiling: u16,
    /// Levels below the background band for the pixels without evidence, ordered by the
    /// dense image (`T`, Q0.16; below `background_ceiling`; 0 = none, they stay at 0).
    /// Default 256: a sixteenth of the background band.
    pub tie_band: u16,
}

impl Default for ProbConfig {
    fn default() -> Self {
        Self {
            min_score: 16384,
            nms_iou: (7, 10),
            max_kept: 1000,
            background_ceiling: 4096,
            tie_band: 256,
        }
    }
}

/// Bytes of scratch [`rank`] needs for `boxes` input boxes.
pub fn rank_scratch_len(boxes: usize) -> usize {
    bytes_for::<u32>(boxes)
}

/// Keeps the boxes scoring above `min_score`, sorted by descending score (stable: ties by
/// position in `boxes`), greedy NMS, at most `max_kept`, into `out`; returns the count.
/// `scores[i]` is the score of `boxes[i]`; `out` must hold `min(max_kept, boxes.len())`.
pub fn rank(
    config: &ProbConfig,
    boxes: &[Proposal],
    scores: &[u16],
    scratch: &mut [u8],
    out: &mut [ScoredBox],
) -> Result<usize, Error> {
    rank_counted(config, boxes, scores, u16::MAX, scratch, out).map(|r| r.kept)
}

/// What [`rank_counted`] kept and what it had no room for.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct RankCount {
    /// Boxes written to `out`.
    pub kept: usize,
    /// Boxes scoring above the count's floor that the NMS would have kept too (against the
    /// kept boxes and each other) but that came after the list was full.
    pub overflow: usize,
}

/// [`rank`], also counting the boxes scoring above `count_above` that the NMS would have
/// kept had `max_kept` been larger: the search goes on past the full list, as far as those
/// scores reach, remembering the extra survivors only by index.
pub fn rank_counted(
    config: &ProbConfig,
    boxes: &[Proposal],
    scores: &[u16],
    count_above: u16,
    scratch: &mut [u8],
    out: &mut [ScoredBox],
) -> Result<RankCount, Error> {
    if scores.len() != boxes.len() {
        return Err(Error::SizeMismatch {
            expected: (boxes.len(), 1),
            got: (scores.len(), 1),
        });
    }
    let (num, den) = config.nms_iou;
    if den == 0 || num > den || boxes.len() > u32::MAX as usize {
        return Err(Error::ParameterOutOfRange);
    }
    let cap = config.max_kept.min(boxes.len());
    if out.len() < cap {
        return Err(Error::BufferTooSmall {
            needed: cap,
            got: out.len(),
        });
    }
    let mut arena = Arena::new(scratch);
    let order: &mut [u32] = arena.take(boxes.len())?;
    let mut n = 0;
    for (i, &s) in scores.iter().enumerate() {
        if s > config.min_score {
            if let Some(o) = order.get_mut(n) {
                *o = i as u32;
                n += 1;
            }
        }
    }
    let order = order.get_mut(..n).unwrap_or(&mut []);
    let score_of = |i: u32| scores.get(i as usize).copied().unwrap_or(0);
    // (score descending, index ascending) is a total order, so the unstable sort is stable.
    order.sort_unstable_by(|&a, &b| score_of(b).cmp(&score_of(a)).then(a.cmp(&b)));
    let mut kept = 0;
    // Survivors past the full list, by index, in the positions of `order` already read.
    let mut over = 0;
    for p in 0..order.len() {
        let Some(i) = order.get(p).copied() else {
            break;
        };
        let Some(b) = boxes.get(i as usize) else {
            continue;
        };
        if kept == cap && score_of(i) <= count_above {
            break;
        }
        let r = b.rect();
        let suppressed = out
            .get(..kept)
            .unwrap_or(&[])
            .iter()
            .any(|k| k.rect().iou_at_least(&r, num, den));
        if kept == cap {
            let by_extra = order.get(..over).unwrap_or(&[]).iter().any(|&e| {
                boxes
                    .get(e as usize)
                    .is_some_and(|x| x.rect().iou_at_least(&r, num, den))
            });
            if !suppressed && !by_extra {
                if let Some(slot) = order.get_mut(over) {
                    *slot = i;
                }
                over += 1;
            }
            continue;
        }
        if !suppressed {
            if let Some(o) = out.get_mut(kept) {
                *o = ScoredBox {
                    x: b.x,
                    y: b.y,
                    w: b.w,
                    h: b.h,
                    score: score_of(i),
                    reserved: 0,
                };
                kept += 1;
            }
        }
    }
    Ok(RankCount {
        kept,
        overflow: over,
    })
}

/// Bytes of scratch [`probability_map`] needs for a `width` x `height` frame.
pub fn map_scratch_len(width: usize, _height: usize) -> usize {
    2 * bytes_for::<u32>(width + 1)
}

/// Coverage sums of row `y`: `row[x]` = Σ scores of `boxes` covering (x, y), via a difference
/// array over `row` (`width + 1` entries; the last is scratch).
fn coverage_row(boxes: &[ScoredBox], y: u32, row: &mut [u32]) {
    row.fill(0);
    let width = row.len().saturating_sub(1) as u64;
    for b in boxes {
        if y < b.y || u64::from(y) >= b.rect().bottom() || b.w == 0 {
            continue;
        }
        let x0 = u64::from(b.x).min(width) as usize;
        let x1 = b.rect().right().min(width) as usize;
        let s = u32::from(b.score);
        if let Some(v) = row.get_mut(x0) {
            *v = v.wrapping_add(s);
        }
        if let Some(v) = row.get_mut(x1) {
            *v = v.wrapping_sub(s);
        }
    }
    let mut run = 0u32;
    for v in row.iter_mut() {
        run = run.wrapping_add(*v);
        *v = run;
    }
}

/// The probability map of `ranked` (as returned by [`rank`]) into `out` (`width · height`,
/// row-major, u16 Q0.16), with the optional `background` and `dense` images (u16 Q0.16, same
/// size); see the module doc for the formula.
#[allow(clippy::too_many_arguments)]
pub fn probability_map(
    config: &ProbConfig,
    ranked: &[ScoredBox],
    background: Option<ImageView<'_, u16>>,
    dense: Option<ImageView<'_, u16>>,
    width: usize,
    height: usize,
    scratch: &mut [u8],
    out: &mut [u16],
) -> Result<(), Error> {
    if width == 0 || height == 0 || height > u32::MAX as usize {
        return Err(Error::EmptyImage);
    }
    let px = width.checked_mul(height).ok_or(Error::EmptyImage)?;
    if out.len() < px {
        return Err(Error::BufferTooSmall {
            needed: px,
            got: out.len(),
        });
    }
    for bg in [background, dense].into_iter().flatten() {
        if (bg.width(), bg.height()) != (width, height) {
            return Err(Error::SizeMismatch {
                expected: (width, height),
                got: (bg.width(), bg.height()),
            });
        }
    }
    // Sums stay below 2^32: at most 65535 boxes of at most 65535 each.
    if ranked.len() > 65535
        || config.background_ceiling == 0
        || config.tie_band >= config.background_ceiling
    {
        return Err(Error::ParameterOutOfRange);
    }
    let mut arena = Arena::new(scratch);
    let top_row: &mut [u32] = arena.take(width + 1)?;
    let low_row: &mut [u32] = arena.take(width + 1)?;
    let (top, low) = ranked.split_at(ranked.len().div_ceil(2));

    // Pass 1: the maxima. Every box covering a pixel (x, y) also covers (x, y'), y' the
    // lowest top row among them (y' ≤ y < its bottom for each), so the coverage at (x, y')
    // is at least that at (x, y): each maximum is reached on a row where one of its boxes
    // starts, and only those rows are summed.
    let max_over_top_rows = |half: &[ScoredBox], row: &mut [u32]| {
        let mut m = 0u32;
        for y in 0..height as u32 {
            if half.iter().any(|b| b.y == y && b.w > 0 && b.h > 0) {
                coverage_row(half, y, row);
                m = m.max(row.iter().take(width).copied().max().unwrap_or(0));
            }
        }
        m
    };
    let top_max = max_over_top_rows(top, top_row);
    let low_max = max_over_top_rows(low, low_row);

    // Pass 2: the values.
    let f = u64::from(config.background_ceiling);
    let tie = u64::from(config.tie_band);
    let span = 65535 - f;
    // The tie band's level of a dense value d (see below).
    let tie_level = |d: u16| -> u16 {
        if d > 0 && tie > 1 {
            (1 + ((tie - 2) * u64::from(d) + 32767) / 65535) as u16
        } else {
            0
        }
    };
    for y in 0..height {
        let bg_row = background.and_then(|b| b.row(y));
        let dense_row = dense.and_then(|d| d.row(y));
        let Some(out_row) = out.get_mut(y * width..(y + 1) * width) else {
            continue;
        };
        let yy = y as u32;
        let boxed = ranked
            .iter()
            .any(|b| b.w > 0 && yy >= b.y && u64::from(yy) < b.rect().bottom());
        if !boxed && bg_row.is_none_or(|r| r.iter().all(|&e| e == 0)) {
            // No box and no background on the row: every pixel has b = 0, and the loop
            // below would give each its tie level.
            match dense_row {
                Some(r) => {
                    for (o, &d) in out_row.iter_mut().zip(r) {
                        *o = tie_level(d);
                    }
                }
                None => out_row.fill(0),
            }
            continue;
        }
        coverage_row(top, yy, top_row);
        coverage_row(low, yy, low_row);
        // Coverage sums are constant along runs of a row: each quotient is worked out once
        // per distinct sum (the same integers as per pixel, without a division per pixel).
        let (mut last_t, mut in_box) = (u64::MAX, 0u16);
        let (mut last_l, mut from_boxes) = (u64::MAX, 0u64);
        for (x, o) in out_row.iter_mut().enumerate() {
            let t = u64::from(top_row.get(x).copied().unwrap_or(0));
            *o = if t > 0 {
                if t != last_t {
                    // t ≤ top_max, so the value is in [F, 65535].
                    in_box = (f + (span * t + u64::from(top_max) / 2) / u64::from(top_max)) as u16;
                    last_t = t;
                }
                in_box
            } else {
                let l = u64::from(low_row.get(x).copied().unwrap_or(0));
                if l != last_l {
                    // b in Q0.32 as a fraction of 2^32 (mean of two Q0.32 terms, or the one
                    // term).
                    from_boxes = if low_max > 0 {
                        (l << 32) / u64::from(low_max)
                    } else {
                        0
                    };
                    last_l = l;
                }
                let b = match bg_row.and_then(|r| r.get(x)) {
                    Some(&e) => (from_boxes + ((u64::from(e) << 32) / 65535)) / 2,
                    None => from_boxes,
                };
                if b > 0 {
                    // b ≤ 2^32, so T + (F − 1 − T) · b / 2^32 ≤ F − 1 (floor).
                    (tie + (((f - 1 - tie) * b) >> 32)) as u16
                } else {
                    // 0 < d ≤ 65535, so 1 + (T − 2) · d / 65535 ≤ T − 1 (rounded): every
                    // pixel with a dense value gets a level above 0. 0 when T ≤ 1. Rounded,
                    // not floored: the band has few levels (the contrast floor uses about
                    // 16), and a floor would sit half a level below the real value, enough
                    // to move a tenth of the road across a threshold there.
                    tie_level(dense_row.and_then(|r| r.get(x)).map_or(0, |&d| d))
                }
            };
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    extern crate std;
    use super::*;
    use std::{string::String, vec, vec::Vec};

    fn p(x: u32, y: u32, w: u32, h: u32) -> Proposal {
        Proposal {
            x,
            y,
            w,
            h,
            score: 0,
        }
    }

    fn run_rank(config: &ProbConfig, boxes: &[Proposal], scores: &[u16]) -> Vec<ScoredBox> {
        let mut scratch = vec![0u8; rank_scratch_len(boxes.len())];
        let mut out = vec![ScoredBox::default(); boxes.len()];
        let n = rank(config, boxes, scores, &mut scratch, &mut out).unwrap();
        out.truncate(n);
        out
    }

    #[test]
    fn overflow_counts_the_survivors_past_a_full_list() {
        let c = ProbConfig {
            max_kept: 2,
            ..ProbConfig::default()
        };
        // Scores falling with x. Box 2 overlaps 0 and box 4 overlaps 3 (IoU 0.82 each),
        // so past the two kept boxes (0, 1) the NMS would keep 3 and 5: two strong ones above
        // 0.5, and box 6 (0.4) above the lower floor only.
        let boxes = [
            p(0, 0, 10, 10),
            p(20, 0, 10, 10),
            p(1, 0, 10, 10),
            p(40, 0, 10, 10),
            p(41, 0, 10, 10),
            p(60, 0, 10, 10),
            p(80, 0, 10, 10),
        ];
        let s = [60000, 55000, 50000, 45000, 40000, 35000, 26000];
        let mut scratch = vec![0u8; rank_scratch_len(boxes.len())];
        let mut out = vec![ScoredBox::default(); 2];
        let at = |floor: u16, scratch: &mut [u8], out: &mut [ScoredBox]| {
            rank_counted(&c, &boxes, &s, floor, scratch, out).unwrap()
        };
        let r = at(32768, &mut scratch, &mut out);
        assert_eq!(
            r,
            RankCount {
                kept: 2,
                overflow: 2
            }
        );
        assert_eq!((out[0].x, out[1].x), (0, 20));
        assert_eq!(at(16384, &mut scratch, &mut out).overflow, 3);
        assert_eq!(at(u16::MAX, &mut scratch, &mut out).overflow, 0);
        // Room for every survivor: nothing overflows, and `rank` agrees on what is kept.
        let wide = ProbConfig { max_kept: 7, ..c };
        let mut out = vec![ScoredBox::default(); 7];
        let r = rank_counted(&wide, &boxes, &s, 0, &mut scratch, &mut out).unwrap();
        assert_eq!(
            r,
            RankCount {
                kept: 5,
                overflow: 0
            }
        );
        assert_eq!(rank(&wide, &boxes, &s, &mut scratch, &mut out), Ok(5));
    }

    #[test]
    fn rank_filters_sorts_and_suppresses() {
        let c = ProbConfig::default();
        let boxes = [
            p(0, 0, 10, 10),  // 0: 0.5
            p(1, 0, 10, 10),  // 1: 0.9, IoU with 0 = 90/110 > 0.7
            p(20, 0, 10, 10), // 2: 0.25 exactly: dropped (not above)
            p(40, 0, 10, 10), // 3: 0.5, ties with 0: 0 first
            p(3, 0, 10, 10),  // 4: 0.6, IoU with 1 = 80/120 < 0.7: kept
            p(0, 0, 10, 10),  // 5: 0.3, same as 0
        ];
        let s = [32768, 58982, 16384, 32768, 39322, 19661];
        let r = run_rank(&c, &boxes, &s);
        let got: Vec<(u32, u16)> = r.iter().map(|b| (b.x, b.score)).collect();
        // 1 (0.9), 4 (0.6), 0 (0.5: IoU with 1 = 0.818 -> suppressed), 3 (0.5), 5 suppressed.
        assert_eq!(got, vec![(1, 58982), (3, 39322), (40, 32768)]);
        // IoU exactly 0.7 suppresses: 10x10 vs 10x7 inside it.
        let r = run_rank(&c, &[p(0, 0, 10, 10), p(0, 0, 10, 7)], &[40000, 30000]);
        assert_eq!(r.len(), 1);
        let r = run_rank(&c, &[p(0, 0, 10, 10), p(0, 0, 10, 8)], &[30000, 40000]);
        assert_eq!(r.len(), 1, "0.8 suppresses");
        let r = run_rank(&c, &[p(0, 0, 10, 10), p(0, 0, 10, 6)], &[30000, 40000]);
        assert_eq!(r.len(), 2, "0.6 does not");
        // max_kept caps.
        let c2 = ProbConfig { max_kept: 2, ..c };
        let many: Vec<Proposal> = (0..5).map(|i| p(20 * i, 0, 10, 10)).collect();
        let r = run_rank(&c2, &many, &[20000, 30000, 40000, 50000, 60000]);
        assert_eq!(r.iter().map(|b| b.x).collect::<Vec<_>>(), vec![80, 60]);
    }

    #[test]
    fn rank_rejects_bad_sizes() {
        let c = ProbConfig::default();
        let mut scratch = vec![0u8; rank_scratch_len(2)];
        let mut out = [ScoredBox::default(); 1];
        let b = [p(0, 0, 1, 1); 2];
        assert!(rank(&c, &b, &[1], &mut scratch, &mut out).is_err());
        assert!(matches!(
            rank(&c, &b, &[1, 2], &mut scratch, &mut out),
            Err(Error::BufferTooSmall { .. })
        ));
        let mut out = [ScoredBox::default(); 2];
        assert!(rank(&c, &b, &[1, 2], &mut [], &mut out).is_err());
    }

    fn sb(x: u32, y: u32, w: u32, h: u32, score: u16) -> ScoredBox {
        ScoredBox {
            x,
            y,
            w,
            h,
            score,
            reserved: 0,
        }
    }

    /// Renders a map as ASCII: '#' at 65535, '+' in-box below it, '-' non-zero background, '.' 0.
    fn art(map: &[u16], w: usize, f: u16) -> Vec<String> {
        map.chunks(w)
            .map(|r| {
                r.iter()
                    .map(|&v| match v {
                        65535 => '#',
                        v if v >= f => '+',
                        0 => '.',
                        _ => '-',
                    })
                    .collect()
            })
            .collect()
    }

    #[test]
    fn two_boxes_as_ascii_art() {
        let c = ProbConfig {
            tie_band: 0,
            ..ProbConfig::default()
        };
        let (w, h) = (8, 5);
        // Two top-half boxes overlapping in two columns (ranked has 4 entries: top half = 2).
        let ranked = [
            sb(1, 1, 4, 3, 40000),
            sb(3, 0, 4, 2, 30000),
            sb(0, 4, 8, 1, 20000), // lower half: background only
            sb(7, 2, 1, 3, 20000),
        ];
        let mut scratch = vec![0u8; map_scratch_len(w, h)];
        let mut out = vec![0u16; w * h];
        probability_map(&c, &ranked, None, None, w, h, &mut scratch, &mut out).unwrap();
        assert_eq!(
            art(&out, w, c.background_ceiling),
            [
                "...++++.", //
                ".++##++.", //
                ".++++..-", //
                ".++++..-", //
                "--------",
            ]
        );
        // Exact values: F + round(61439 · 30000 / 70000) = 4096 + 26331; the lower half over
        // its maximum: row 4 has 20000 of 40000 -> 4095 / 2 (floor), the corner 40000 -> 4095.
        assert_eq!(out[3], 30427);
        assert_eq!(out[w + 3], 65535);
        assert_eq!(out[w + 1], 4096 + 35108);
        assert_eq!(out[4 * w], 2047);
        assert_eq!(out[4 * w + 7], 4095);
        // A background image: mean of the two terms.
        let bg = vec![65535u16; w * h];
        let view = ImageView::new(&bg, w, h).unwrap();
        probability_map(&c, &ranked, Some(view), None, w, h, &mut scratch, &mut out).unwrap();
        assert_eq!(out[4 * w + 7], 4095, "both terms 1");
        assert_eq!(out[0], 2047, "no box, edge 1");
        assert_eq!(out[w + 3], 65535, "in-box values ignore the background");
        let small = vec![0u16; w];
        let bad = ImageView::new(&small, w, 1).unwrap();
        assert!(
            probability_map(&c, &ranked, Some(bad), None, w, h, &mut scratch, &mut out).is_err()
        );
        assert!(
            probability_map(&c, &ranked, None, Some(bad), w, h, &mut scratch, &mut out).is_err()
        );
        assert!(probability_map(&c, &ranked, None, None, w, h, &mut [], &mut out).is_err());
        assert!(
            probability_map(&c, &ranked, None, None, w, h + 1, &mut scratch, &mut out).is_err()
        );
        let tied = ProbConfig {
            tie_band: c.background_ceiling,
            ..c
        };
        assert!(probability_map(&tied, &ranked, None, None, w, h, &mut scratch, &mut out).is_err());
    }

    #[test]
    fn the_dense_image_orders_only_the_pixels_without_evidence() {
        let c = ProbConfig::default();
        let (w, h) = (6, 3);
        // One top-half box at the left; one lower-half box in row 2.
        let ranked = [sb(0, 0, 2, 2, 40000), sb(3, 2, 2, 1, 20000)];
        let mut bg = vec![0u16; w * h];
        bg[5] = 65535; // evidence at (5, 0)
        let dense: Vec<u16> = (0..w * h).map(|i| (i * 3000) as u16).collect();
        let mut scratch = vec![0u8; map_scratch_len(w, h)];
        let mut out = vec![0u16; w * h];
        let (bgv, dv) = (
            ImageView::new(&bg, w, h).unwrap(),
            ImageView::new(&dense, w, h).unwrap(),
        );
        probability_map(
            &c,
            &ranked,
            Some(bgv),
            Some(dv),
            w,
            h,
            &mut scratch,
            &mut out,
        )
        .unwrap();
        let (f, t) = (c.background_ceiling, c.tie_band);
        assert_eq!(out[0], 65535, "in the top box");
        // Evidence from the background image alone: b = 1/2 -> T + floor(3839 / 2).
        assert_eq!(out[5], t + 1919);
        // The lower box with the background at 0: b = (1 + 0) / 2 as well.
        assert_eq!(out[2 * w + 3], t + 1919);
        // No evidence: 1 + (T - 2) * d / 65535, rounded, increasing with d and below T; 0
        // only where d = 0 (pixel 0 is in the box; the smallest dense value here is 3000).
        // 254 * 6000 / 65535 = 23.25 and 254 * 51000 / 65535 = 197.7.
        assert_eq!(out[2], 1 + 23);
        assert_eq!(out[2 * w + 5], 1 + 198);
        let mut one = dense.clone();
        one[2] = 1;
        one[3] = 0;
        let ov = ImageView::new(&one, w, h).unwrap();
        probability_map(
            &c,
            &ranked,
            Some(bgv),
            Some(ov),
            w,
            h,
            &mut scratch,
            &mut out,
        )
        .unwrap();
        assert_eq!(
            (out[2], out[3]),
            (1, 0),
            "the smallest dense value is above 0"
        );
        let full = vec![65535u16; w * h];
        let fv = ImageView::new(&full, w, h).unwrap();
        probability_map(
            &c,
            &ranked,
            Some(bgv),
            Some(fv),
            w,
            h,
            &mut scratch,
            &mut out,
        )
        .unwrap();
        assert_eq!(
            out[2],
            t - 1,
            "the largest dense value is just below the tie band"
        );
        probability_map(
            &c,
            &ranked,
            Some(bgv),
            Some(dv),
            w,
            h,
            &mut scratch,
            &mut out,
        )
        .unwrap();
        for (i, &v) in out.iter().enumerate() {
            let (x, y) = (i % w, i / w);
            let in_box = x < 2 && y < 2;
            let evidence = i == 5 || (y == 2 && (3..5).contains(&x));
            match (in_box, evidence) {
                (true, _) => assert!(v >= f),
                (false, true) => assert!((t..f).contains(&v), "pixel {i}: {v}"),
                (false, false) => assert!(v < t, "pixel {i}: {v}"),
            }
        }
        // Without the dense image the same pixels stay at 0.
        probability_map(&c, &ranked, Some(bgv), None, w, h, &mut scratch, &mut out).unwrap();
        assert_eq!((out[2], out[2 * w + 5], out[5]), (0, 0, t + 1919));
    }

    /// The module doc's formula, pixel by pixel, with the coverage sums and their maxima
    /// summed box by box (no difference arrays, no row skipping).
    fn brute_map(
        c: &ProbConfig,
        ranked: &[ScoredBox],
        bg: Option<&[u16]>,
        dense: Option<&[u16]>,
        w: usize,
        h: usize,
    ) -> Vec<u16> {
        let (top, low) = ranked.split_at(ranked.len().div_ceil(2));
        let cover = |half: &[ScoredBox], x: usize, y: usize| -> u64 {
            half.iter()
                .filter(|b| {
                    let (x, y) = (x as u64, y as u64);
                    (u64::from(b.x)..u64::from(b.x) + u64::from(b.w)).contains(&x)
                        && (u64::from(b.y)..u64::from(b.y) + u64::from(b.h)).contains(&y)
                })
                .map(|b| u64::from(b.score))
                .sum()
        };
        let px: Vec<(usize, usize)> = (0..h).flat_map(|y| (0..w).map(move |x| (x, y))).collect();
        let top_max = px.iter().map(|&(x, y)| cover(top, x, y)).max().unwrap_or(0);
        let low_max = px.iter().map(|&(x, y)| cover(low, x, y)).max().unwrap_or(0);
        let (f, t) = (u64::from(c.background_ceiling), u64::from(c.tie_band));
        px.iter()
            .map(|&(x, y)| {
                let i = y * w + x;
                let s = cover(top, x, y);
                if s > 0 {
                    return (f + ((65535 - f) * s + top_max / 2) / top_max) as u16;
                }
                let l = cover(low, x, y);
                let from_boxes = (l << 32).checked_div(low_max).unwrap_or(0);
                let b = match bg {
                    Some(g) => (from_boxes + ((u64::from(g[i]) << 32) / 65535)) / 2,
                    None => from_boxes,
                };
                if b > 0 {
                    return (t + (((f - 1 - t) * b) >> 32)) as u16;
                }
                let d = dense.map_or(0, |d| u64::from(d[i]));
                if d > 0 && t > 1 {
                    (1 + ((t - 2) * d + 32767) / 65535) as u16
                } else {
                    0
                }
            })
            .collect()
    }

    #[test]
    fn the_map_equals_the_formula_pixel_by_pixel() {
        let mut seed = 0x2545_F491_4F6C_DD1Du64;
        let mut next = |n: u64| {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            seed % n.max(1)
        };
        for case in 0..60 {
            let (w, h) = (1 + next(40) as usize, 1 + next(30) as usize);
            let n = next(12) as usize;
            let mut ranked: Vec<ScoredBox> = (0..n)
                .map(|_| {
                    // Some boxes reach past the frame, a few are empty.
                    let (x, y) = (next(w as u64 + 3) as u32, next(h as u64 + 3) as u32);
                    let (bw, bh) = (next(w as u64 / 2 + 2) as u32, next(h as u64 / 2 + 2) as u32);
                    sb(x, y, bw, bh, 1 + next(65535) as u16)
                })
                .collect();
            ranked.sort_by_key(|b| core::cmp::Reverse(b.score));
            // Background only on some rows, dense values with zeros and extremes.
            let bg: Vec<u16> = (0..w * h)
                .map(|i| {
                    if (i / w) % 3 == 0 && next(2) == 0 {
                        next(65536) as u16
                    } else {
                        0
                    }
                })
                .collect();
            let dense: Vec<u16> = (0..w * h)
                .map(|_| [0, 1, 65535, next(65536) as u16][next(4) as usize])
                .collect();
            let c = ProbConfig {
                tie_band: [0, 1, 2, 256][case % 4],
                ..ProbConfig::default()
            };
            let mut scratch = vec![0u8; map_scratch_len(w, h)];
            let mut out = vec![0u16; w * h];
            for (b, d) in [(true, true), (true, false), (false, true), (false, false)] {
                let bgv = b.then(|| ImageView::new(&bg, w, h).unwrap());
                let dv = d.then(|| ImageView::new(&dense, w, h).unwrap());
                probability_map(&c, &ranked, bgv, dv, w, h, &mut scratch, &mut out).unwrap();
                let want = brute_map(
                    &c,
                    &ranked,
                    b.then_some(&bg[..]),
                    d.then_some(&dense[..]),
                    w,
                    h,
                );
                assert_eq!(
                    out, want,
                    "case {case}, {w}x{h}, {n} boxes, bg {b}, dense {d}"
                );
            }
        }
    }
}
