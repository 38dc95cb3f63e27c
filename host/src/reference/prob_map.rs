//! Float reference of ranking and of the probability map (`tod_core::prob_map`, spec §7).
//!
//! The same steps in f64: scores in [0, 1], keep score > `min_score`, sort by descending score
//! (ties: earlier box first), greedy NMS dropping IoU ≥ `nms_iou`, at most `max_kept`; then
//! `P = c + (1 − c) · S / S_max` on pixels covered by the top half, `P = t + (c − t) · b`
//! elsewhere when `b > 0` and `P = λ + (t − 2λ) · d` when `b = 0` and `d > 0` (0 when
//! `d = 0`; λ = 1/65535, the core's one level above 0), with `c` the background ceiling, `t`
//! the tie band, `b` the mean of the lower-half coverage over its maximum and the optional
//! background image, and `d` the optional dense image (as in the core, without its one-LSB
//! margins).

use tod_core::proposals::Proposal;
use tod_core::Rect;

/// A kept box with its float score.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RankedBox {
    /// The box.
    pub rect: Rect,
    /// Score in [0, 1].
    pub score: f64,
}

/// Ranking parameters in real units.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ProbParams {
    /// Keep scores above this (0.25).
    pub min_score: f64,
    /// NMS IoU (0.7).
    pub nms_iou: f64,
    /// Most kept (1000).
    pub max_kept: usize,
    /// Background ceiling c (4096 / 65535, the core's default).
    pub ceiling: f64,
    /// Tie band t (256 / 65535, the core's default).
    pub tie: f64,
}

impl Default for ProbParams {
    fn default() -> Self {
        Self {
            min_score: 0.25,
            nms_iou: 0.7,
            max_kept: 1000,
            ceiling: 4096.0 / 65535.0,
            tie: 256.0 / 65535.0,
        }
    }
}

/// The ranked, suppressed boxes.
pub fn rank(p: &ProbParams, boxes: &[Proposal], scores: &[f64]) -> Vec<RankedBox> {
    rank_counted(p, boxes, scores, f64::INFINITY).0
}

/// [`rank`] and the number of boxes scoring above `count_above` that the NMS would also have
/// kept with no `max_kept` limit.
pub fn rank_counted(
    p: &ProbParams,
    boxes: &[Proposal],
    scores: &[f64],
    count_above: f64,
) -> (Vec<RankedBox>, usize) {
    assert_eq!(boxes.len(), scores.len());
    let mut order: Vec<usize> = (0..boxes.len())
        .filter(|&i| scores[i] > p.min_score)
        .collect();
    order.sort_by(|&a, &b| scores[b].total_cmp(&scores[a]).then(a.cmp(&b)));
    let mut kept: Vec<RankedBox> = Vec::new();
    let mut extra = 0;
    for i in order {
        let full = kept.len() >= p.max_kept;
        if full && scores[i] <= count_above {
            break;
        }
        let r = boxes[i].rect();
        let iou = |k: &RankedBox| {
            let (i, u) = k.rect.iou_ratio(&r);
            i as f64 / u as f64
        };
        if kept.iter().all(|k| iou(k) < p.nms_iou) {
            kept.push(RankedBox {
                rect: r,
                score: scores[i],
            });
            if full {
                extra += 1;
            }
        }
    }
    kept.truncate(p.max_kept);
    (kept, extra)
}

fn coverage(boxes: &[RankedBox], width: usize, height: usize) -> Vec<f64> {
    let mut s = vec![0.0; width * height];
    for b in boxes {
        let r = b.rect;
        for y in r.y as usize..(r.bottom() as usize).min(height) {
            for x in r.x as usize..(r.right() as usize).min(width) {
                s[y * width + x] += b.score;
            }
        }
    }
    s
}

/// The probability map in [0, 1], row-major.
pub fn probability_map(
    p: &ProbParams,
    ranked: &[RankedBox],
    background: Option<&[f64]>,
    dense: Option<&[f64]>,
    width: usize,
    height: usize,
) -> Vec<f64> {
    let (top, low) = ranked.split_at(ranked.len().div_ceil(2));
    let s = coverage(top, width, height);
    let l = coverage(low, width, height);
    let smax = s.iter().copied().fold(0.0, f64::max);
    let lmax = l.iter().copied().fold(0.0, f64::max);
    (0..width * height)
        .map(|i| {
            if s[i] > 0.0 {
                p.ceiling + (1.0 - p.ceiling) * s[i] / smax
            } else {
                let from_boxes = if lmax > 0.0 { l[i] / lmax } else { 0.0 };
                let b = match background {
                    Some(bg) => (from_boxes + bg[i]) / 2.0,
                    None => from_boxes,
                };
                if b > 0.0 {
                    p.tie + (p.ceiling - p.tie) * b
                } else {
                    // One LSB above 0 for any dense value, as the core's.
                    let d = dense.map_or(0.0, |d| d[i]);
                    let lsb = 1.0 / 65535.0;
                    if d > 0.0 && p.tie > lsb {
                        lsb + (p.tie - 2.0 * lsb) * d
                    } else {
                        0.0
                    }
                }
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::reference::regressor::tests::{boxes, frame};
    use tod_core::prob_map as pm;
    use tod_core::ImageView;

    #[test]
    fn ranking_overflow_matches_float() {
        let (w, h) = (192, 128);
        let b = boxes(w, h, 400, 35);
        let mut rng = crate::rng::Rng::new(36);
        let scores: Vec<u16> = (0..b.len()).map(|_| rng.below(65536) as u16).collect();
        let fs: Vec<f64> = scores.iter().map(|&s| f64::from(s) / 65536.0).collect();
        let mut scratch = vec![0u8; pm::rank_scratch_len(b.len())];
        let mut out = vec![pm::ScoredBox::default(); b.len()];
        let mut seen = 0;
        for max_kept in [1, 5, 20, 1000] {
            for floor in [0u16, 16384, 40000] {
                let c = pm::ProbConfig {
                    max_kept,
                    ..pm::ProbConfig::default()
                };
                let r = pm::rank_counted(&c, &b, &scores, floor, &mut scratch, &mut out).unwrap();
                let p = ProbParams {
                    max_kept,
                    ..ProbParams::default()
                };
                let (fr, extra) = rank_counted(&p, &b, &fs, f64::from(floor) / 65536.0);
                assert_eq!(
                    (r.kept, r.overflow),
                    (fr.len(), extra),
                    "{max_kept} {floor}"
                );
                seen += r.overflow;
            }
        }
        assert!(seen > 0, "some list overflowed");
    }

    #[test]
    fn map_matches_float() {
        let (w, h) = (192, 128);
        let b = boxes(w, h, 400, 31);
        let mut rng = crate::rng::Rng::new(32);
        let scores: Vec<u16> = (0..b.len()).map(|_| rng.below(65536) as u16).collect();
        let c = pm::ProbConfig::default();
        let mut scratch = vec![0u8; pm::rank_scratch_len(b.len())];
        let mut out = vec![pm::ScoredBox::default(); b.len()];
        let n = pm::rank(&c, &b, &scores, &mut scratch, &mut out).unwrap();
        let fs: Vec<f64> = scores.iter().map(|&s| f64::from(s) / 65536.0).collect();
        let p = ProbParams::default();
        let fr = rank(&p, &b, &fs);
        let same: Vec<(Rect, f64)> = out[..n]
            .iter()
            .map(|k| (k.rect(), f64::from(k.score) / 65536.0))
            .collect();
        let fl: Vec<(Rect, f64)> = fr.iter().map(|k| (k.rect, k.score)).collect();
        assert_eq!(same, fl, "same boxes kept in the same order");
        assert!(n > 10, "{n}");

        let (_, edges) = frame(w, h, 33);
        let ef: Vec<f64> = edges.iter().map(|&e| f64::from(e) / 65535.0).collect();
        let mut ms = vec![0u8; pm::map_scratch_len(w, h)];
        let mut map = vec![0u16; w * h];
        let dense: Vec<u16> = (0..w * h).map(|i| (i * 7919 % 65536) as u16).collect();
        let df: Vec<f64> = dense.iter().map(|&d| f64::from(d) / 65535.0).collect();
        for bg in [false, true] {
            let view = ImageView::new(&edges, w, h).unwrap();
            let dv = ImageView::new(&dense, w, h).unwrap();
            pm::probability_map(
                &c,
                &out[..n],
                bg.then_some(view),
                Some(dv),
                w,
                h,
                &mut ms,
                &mut map,
            )
            .unwrap();
            let fm = probability_map(&p, &fr, bg.then_some(&ef[..]), Some(&df), w, h);
            let errs: Vec<f64> = map
                .iter()
                .zip(&fm)
                .map(|(&a, f)| (f64::from(a) / 65535.0 - f).abs())
                .collect();
            let max = errs.iter().copied().fold(0.0, f64::max);
            let mean = errs.iter().sum::<f64>() / errs.len() as f64;
            eprintln!("prob map (background image: {bg}): max {max:.3e} mean {mean:.3e}");
            // Bound 2 LSB: in-box values are rounded (0.5 LSB); background and tie-break
            // values are floored and carry the core's one-LSB margins below the ceiling and
            // the tie band (b · 1 LSB, d · 1 LSB).
            assert!(
                max <= 2.0 / 65535.0 && mean <= 1e-5,
                "max {max} mean {mean}"
            );
            // Bands: every in-box value above every background value.
            let inside = map
                .iter()
                .zip(&fm)
                .filter(|p| *p.1 > p_ceiling())
                .map(|p| *p.0);
            let min_in = inside.min().unwrap();
            let max_out = map
                .iter()
                .zip(&fm)
                .filter(|p| *p.1 <= p_ceiling())
                .map(|p| *p.0)
                .max()
                .unwrap();
            assert!(min_in > max_out, "{min_in} {max_out}");
        }
    }

    fn p_ceiling() -> f64 {
        ProbParams::default().ceiling
    }
}
