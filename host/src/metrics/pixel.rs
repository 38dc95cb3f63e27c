//! Pixel-level metrics of 16-bit probability maps (ALGORITHM.md §8).
//!
//! Takes per frame the label map (0 ignore, 1 free space, >= 2 obstacle) and the probability
//! map (`u16`, value `v` means probability `v / 65535`); accumulates two exact histograms over
//! the 65536 levels, one for obstacle pixels and one for free-space pixels, ignored pixels left
//! out. Histograms add, so pooling over a set is a sum that does not depend on frame order or
//! thread count. From the pooled histograms:
//!
//! - the paper's ROC at thresholds `t_i = i / 200`, `i = 0..=200`, with a pixel positive when
//!   `P > t_i`. For a 16-bit value this is decided exactly in integers:
//!   `v / 65535 > i / 200  <=>  200 v > 65535 i`, i.e. `v >= floor(65535 i / 200) + 1`;
//! - TPR at FPR 0.5, 1, 1.5 and 2 % by linear interpolation on that ROC (see [`tpr_at_fpr`]);
//! - the SegmentMeIfYouCan metrics over all 65536 levels, a pixel positive when `v >= level`
//!   (scikit-learn's convention, one operating point per distinct value, ties kept together):
//!   average precision (step-wise, as `average_precision_score`), FPR at 95 % TPR, best F1.

/// Number of levels of a 16-bit probability map.
pub const LEVELS: usize = 65536;
/// The largest 16-bit value (probability 1).
pub const MAX_VALUE: u64 = 65535;
/// The ROC thresholds are `i / ROC_STEPS` for `i = 0..=ROC_STEPS` (0:0.005:1).
pub const ROC_STEPS: u64 = 200;
/// The false-positive rates the paper reports TPR at, as (JSON key, numerator over
/// [`ROC_STEPS`]): 0.5, 1, 1.5 and 2 %.
pub const FPR_POINTS: [(&str, u64); 4] = [("0.005", 1), ("0.01", 2), ("0.015", 3), ("0.02", 4)];
/// The TPR the modern FPR metric is read at, in percent.
pub const FPR_AT_TPR_PERCENT: u64 = 95;

/// Exact histograms of probability values of obstacle and free-space pixels.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct PixelHistogram {
    obstacle: Vec<u64>,
    free: Vec<u64>,
    ignored: u64,
}

impl Default for PixelHistogram {
    fn default() -> Self {
        Self::new()
    }
}

/// One point of the paper's ROC.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RocPoint {
    /// Threshold `t`; positive when `P > t`.
    pub threshold: f64,
    /// Obstacle pixels above the threshold.
    pub tp: u64,
    /// Free-space pixels above the threshold.
    pub fp: u64,
    /// `tp / obstacle pixels`.
    pub tpr: f64,
    /// `fp / free pixels`.
    pub fpr: f64,
}

/// All pixel metrics of a pooled histogram.
#[derive(Clone, Debug, PartialEq)]
pub struct PixelMetrics {
    /// Obstacle pixels (label >= 2).
    pub obstacle_pixels: u64,
    /// Free-space pixels (label 1).
    pub free_pixels: u64,
    /// Ignored pixels (label 0).
    pub ignored_pixels: u64,
    /// ROC at `t = 0, 0.005, ..., 1` (ascending threshold).
    pub roc: Vec<RocPoint>,
    /// TPR at the FPRs of [`FPR_POINTS`], same order.
    pub tpr_at_fpr: [f64; 4],
    /// Average precision.
    pub ap: f64,
    /// FPR at the highest level whose TPR is at least 95 %.
    pub fpr95: f64,
    /// Best F1 over all levels.
    pub best_f1: f64,
    /// Probability of the level giving the best F1 (positive when `P >= threshold`).
    pub best_f1_threshold: f64,
    /// Precision-recall points (recall, precision), one per level holding any pixel, from the
    /// highest level down.
    pub pr: Vec<(f64, f64)>,
}

impl PixelHistogram {
    /// Empty histograms.
    pub fn new() -> Self {
        Self {
            obstacle: vec![0; LEVELS],
            free: vec![0; LEVELS],
            ignored: 0,
        }
    }

    /// Adds one frame: `labels` and `prob` are the same pixels in the same order.
    ///
    /// # Panics
    /// When the two slices differ in length (the caller checks image sizes with file names).
    pub fn add(&mut self, labels: &[u8], prob: &[u16]) {
        assert_eq!(
            labels.len(),
            prob.len(),
            "label and probability maps differ"
        );
        for (&l, &p) in labels.iter().zip(prob) {
            match l {
                0 => self.ignored += 1,
                1 => self.free[p as usize] += 1,
                _ => self.obstacle[p as usize] += 1,
            }
        }
    }

    /// Adds another histogram (pooling).
    pub fn merge(&mut self, other: &Self) {
        for (a, b) in self.obstacle.iter_mut().zip(&other.obstacle) {
            *a += b;
        }
        for (a, b) in self.free.iter_mut().zip(&other.free) {
            *a += b;
        }
        self.ignored += other.ignored;
    }

    /// Obstacle pixels counted.
    pub fn obstacle_pixels(&self) -> u64 {
        self.obstacle.iter().sum()
    }

    /// Free-space pixels counted.
    pub fn free_pixels(&self) -> u64 {
        self.free.iter().sum()
    }

    /// Ignored pixels seen.
    pub fn ignored_pixels(&self) -> u64 {
        self.ignored
    }

    /// The paper's ROC: 201 points at `t = i / 200`, ascending `t`.
    pub fn roc(&self) -> Vec<RocPoint> {
        let (obs, free) = (self.obstacle_pixels(), self.free_pixels());
        let (so, sf) = (suffix_sums(&self.obstacle), suffix_sums(&self.free));
        (0..=ROC_STEPS)
            .map(|i| {
                // Smallest value with 200 v > 65535 i.
                let k = (MAX_VALUE * i / ROC_STEPS + 1) as usize;
                let (tp, fp) = (so[k], sf[k]);
                RocPoint {
                    threshold: i as f64 / ROC_STEPS as f64,
                    tp,
                    fp,
                    tpr: ratio(tp, obs),
                    fpr: ratio(fp, free),
                }
            })
            .collect()
    }

    /// All metrics. `None` when the set has no obstacle or no free-space pixel (rates are then
    /// undefined).
    pub fn metrics(&self) -> Option<PixelMetrics> {
        let (obs, free) = (self.obstacle_pixels(), self.free_pixels());
        if obs == 0 || free == 0 {
            return None;
        }
        let roc = self.roc();
        let tpr_at_fpr = FPR_POINTS.map(|(_, num)| tpr_at_fpr(&roc, obs, free, num, ROC_STEPS));
        let (mut tp, mut fp) = (0u64, 0u64);
        let mut ap = 0.0;
        let mut fpr95 = None;
        // Best F1 as the exact ratio 2 tp / (tp + fp + obs), with its level.
        let mut best: (u64, u64, usize) = (0, 1, 0);
        let mut pr = Vec::new();
        for v in (0..LEVELS).rev() {
            let (o, f) = (self.obstacle[v], self.free[v]);
            if o == 0 && f == 0 {
                continue;
            }
            tp += o;
            fp += f;
            let precision = tp as f64 / (tp + fp) as f64;
            // Step-wise area: recall gained at this level times the precision here.
            ap += o as f64 / obs as f64 * precision;
            if fpr95.is_none() && tp * 100 >= FPR_AT_TPR_PERCENT * obs {
                fpr95 = Some(ratio(fp, free));
            }
            let (num, den) = (2 * tp, tp + fp + obs);
            // Strictly better only: on a tie the higher level is kept.
            if (num as u128) * (best.1 as u128) > (best.0 as u128) * (den as u128) {
                best = (num, den, v);
            }
            pr.push((ratio(tp, obs), precision));
        }
        Some(PixelMetrics {
            obstacle_pixels: obs,
            free_pixels: free,
            ignored_pixels: self.ignored,
            roc,
            tpr_at_fpr,
            ap,
            fpr95: fpr95.unwrap_or(1.0),
            best_f1: best.0 as f64 / best.1 as f64,
            best_f1_threshold: best.2 as f64 / MAX_VALUE as f64,
            pr,
        })
    }
}

fn ratio(a: u64, b: u64) -> f64 {
    if b == 0 {
        0.0
    } else {
        a as f64 / b as f64
    }
}

/// `s[v] = Σ_{u >= v} h[u]`, with `s[LEVELS] = 0`.
fn suffix_sums(h: &[u64]) -> Vec<u64> {
    let mut s = vec![0u64; h.len() + 1];
    for v in (0..h.len()).rev() {
        s[v] = s[v + 1] + h[v];
    }
    s
}

/// TPR at FPR `num / den` by linear interpolation on the ROC `roc` of a set with `obs`
/// obstacle and `free` free-space pixels.
///
/// The curve is the ROC points plus the end point (1, 1) (every pixel positive, a threshold
/// below all values). When points lie exactly at the requested FPR (decided in integers), the
/// highest TPR among them is returned (the top of a vertical step). Otherwise the answer is
/// on the straight segment between the last point left of it and the first point right of it.
/// On a curve that is two points (0, 0) and (1, 1), e.g. a constant map, this is the diagonal:
/// TPR = FPR.
pub fn tpr_at_fpr(roc: &[RocPoint], obs: u64, free: u64, num: u64, den: u64) -> f64 {
    let mut pts: Vec<(u64, u64)> = roc.iter().map(|p| (p.fp, p.tp)).collect();
    pts.push((free, obs));
    pts.sort_unstable();
    // Compare fp / free with num / den exactly: fp * den vs num * free.
    let target = num as u128 * free as u128;
    let at = |fp: u64| fp as u128 * den as u128;
    if let Some(&(_, tp)) = pts.iter().rev().find(|&&(fp, _)| at(fp) == target) {
        return ratio(tp, obs);
    }
    let left = pts.iter().rev().find(|&&(fp, _)| at(fp) < target);
    let right = pts.iter().find(|&&(fp, _)| at(fp) > target);
    match (left, right) {
        (Some(&(fa, ta)), Some(&(fb, tb))) => {
            let s = (target - at(fa)) as f64 / (at(fb) - at(fa)) as f64;
            (ta as f64 + s * (tb as f64 - ta as f64)) / obs as f64
        }
        (Some(&(_, ta)), None) => ratio(ta, obs),
        (None, _) => 0.0,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A histogram from (label, value, count) triples.
    fn hist(entries: &[(u8, u16, usize)]) -> PixelHistogram {
        let mut h = PixelHistogram::new();
        for &(l, v, n) in entries {
            h.add(&vec![l; n], &vec![v; n]);
        }
        h
    }

    #[test]
    fn threshold_is_strict_and_exact() {
        // 39321 / 65535 = 0.6 exactly: not above t = 0.6 (i = 120), above t = 0.595.
        let h = hist(&[(2, 39321, 1), (1, 0, 1)]);
        let roc = h.roc();
        assert_eq!(roc[120].tp, 0);
        assert_eq!(roc[119].tp, 1);
        // 65535 is above every t < 1 and not above t = 1; 0 is above no threshold.
        let h = hist(&[(2, 65535, 1), (1, 0, 1)]);
        let roc = h.roc();
        assert_eq!((roc[199].tp, roc[200].tp, roc[0].fp), (1, 0, 0));
        assert_eq!(roc.len(), 201);
        assert_eq!(roc[1].threshold, 0.005);
    }

    #[test]
    fn perfect_map() {
        // Obstacles at 1, free space at 0: ROC points (0, 1) for t < 1 and (0, 0) at t = 1.
        // TPR at every FPR: 1. AP: one level with obstacles, precision 1 → 1. FPR95: at level
        // 65535 TPR = 1, FPR = 0. Best F1 = 1 at threshold 1.
        let h = hist(&[(2, 65535, 4), (1, 0, 6), (0, 123, 5)]);
        let m = h.metrics().unwrap();
        assert_eq!(m.tpr_at_fpr, [1.0; 4]);
        assert_eq!(
            (m.ap, m.fpr95, m.best_f1, m.best_f1_threshold),
            (1.0, 0.0, 1.0, 1.0)
        );
        assert_eq!(
            (m.obstacle_pixels, m.free_pixels, m.ignored_pixels),
            (4, 6, 5)
        );
    }

    #[test]
    fn constant_map() {
        // Every pixel 0.5: ROC has (1, 1) for t < 0.5 and (0, 0) for t >= 0.5, so the curve
        // is the diagonal and TPR at FPR f is f. One level holds everything: AP = precision at
        // recall 1 = 1 / (1 + 3) = 0.25; TPR 95 % only at FPR 1; F1 = 2·1/(1 + 3 + 1) = 0.4.
        let h = hist(&[(2, 32768, 1), (1, 32768, 3)]);
        let m = h.metrics().unwrap();
        for (got, (_, num)) in m.tpr_at_fpr.iter().zip(FPR_POINTS) {
            assert!((got - num as f64 / 200.0).abs() < 1e-15, "{got}");
        }
        assert_eq!((m.ap, m.fpr95, m.best_f1), (0.25, 1.0, 0.4));
    }

    #[test]
    fn interpolation_between_roc_points() {
        // 400 obstacle pixels at 0.6; of 30000 free pixels 150 at 0.9 (v 58982), 300 at v 39300
        // (between 0.595 and 0.6), the rest 0. ROC: (0, 0) for t >= 0.905; (150, 0) for
        // t in 0.6..0.9; (450, 400) for t <= 0.595.
        // FPR 0.005 = 150/30000 exactly: TPR 0. FPR 0.01: halfway from 150 to 450 → 0.5.
        // FPR 0.015 = 450/30000: 1. FPR 0.02: between (450, 400) and (30000, 400): 1.
        // AP: level 58982 adds no recall; level 39321 adds recall 1 at precision 400/550 = 8/11.
        // FPR95 at level 39321: 150/30000 = 0.005. Best F1 there: 800/(400 + 150 + 400) = 16/19.
        let h = hist(&[
            (2, 39321, 400),
            (1, 58982, 150),
            (1, 39300, 300),
            (1, 0, 29550),
        ]);
        let m = h.metrics().unwrap();
        assert_eq!(m.tpr_at_fpr, [0.0, 0.5, 1.0, 1.0]);
        assert!((m.ap - 8.0 / 11.0).abs() < 1e-15);
        assert_eq!(m.fpr95, 0.005);
        assert!((m.best_f1 - 16.0 / 19.0).abs() < 1e-15);
        assert!((m.best_f1_threshold - 0.6).abs() < 1e-15);
    }

    #[test]
    fn average_precision_matches_sklearn_by_hand() {
        // Scores (label): 0.9 (obs), 0.8 (free), 0.7 (obs), 0.7 (free), 0.1 (obs).
        // sklearn: thresholds 0.9 → P 1, R 1/3; 0.8 → P 1/2, R 1/3; 0.7 → P 2/4, R 2/3;
        // 0.1 → P 3/5, R 1. AP = 1/3·1 + 1/3·1/2 + 1/3·3/5 = (10 + 5 + 6)/30 = 0.7.
        let v = |p: f64| (p * 65535.0).round() as u16;
        let h = hist(&[
            (2, v(0.9), 1),
            (1, v(0.8), 1),
            (2, v(0.7), 1),
            (1, v(0.7), 1),
            (2, v(0.1), 1),
        ]);
        let m = h.metrics().unwrap();
        assert!((m.ap - 0.7).abs() < 1e-15, "{}", m.ap);
        // TPR >= 95 % first at 0.1 with both free pixels above: FPR95 = 1.
        assert_eq!(m.fpr95, 1.0);
        // F1: at 0.9: 2/(1+0+3) = 0.5; 0.7: 4/(2+2+3) = 4/7; 0.1: 6/(3+2+3) = 0.75 (best).
        assert_eq!(m.best_f1, 0.75);
        assert_eq!(m.pr.len(), 4);
    }

    #[test]
    fn pooling_is_a_sum() {
        let a = hist(&[(2, 10, 2), (1, 5, 3)]);
        let b = hist(&[(2, 7, 1), (0, 0, 4)]);
        let mut ab = a.clone();
        ab.merge(&b);
        let mut ba = b.clone();
        ba.merge(&a);
        assert_eq!(ab, ba);
        assert_eq!(
            (ab.obstacle_pixels(), ab.free_pixels(), ab.ignored_pixels()),
            (3, 3, 4)
        );
        assert!(PixelHistogram::new().metrics().is_none());
    }
}
