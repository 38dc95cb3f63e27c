//! Instance-level metrics: recall of ranked boxes against ground-truth instance bounding
//! boxes (ALGORITHM.md §8, proposal recall).
//!
//! Takes per frame the ground-truth boxes, the frame height and the ranked predicted boxes;
//! gives, per ground-truth instance, the first rank at which some box reaches each IoU
//! threshold, from which every recall figure follows by counting:
//!
//! - `recall(n, τ)` = fraction of ground-truth instances whose best box-to-box IoU among the
//!   first `n` ranked boxes is **at least** τ (`IoU >= τ`, decided exactly in integers with
//!   [`Rect::iou_at_least`]; the spec's "exceeds" is read as the usual `>=`, so a box at IoU
//!   exactly 0.5 counts at τ = 0.5);
//! - τ runs over 0.5, 0.55, ..., 0.95 ([`IOU_PERCENT`]); n over 1, 2, 5, ..., 1000
//!   ([`N_POINTS`]); boxes ranked beyond 1000 are not looked at;
//! - average recall at `n` = mean of `recall(n, τ)` over the ten τ.
//!
//! Distance bands split the instances by ground-truth box height scaled to a 1024-row frame,
//! `h' = h · 1024 / frame height`: far `h' < 24`, mid `24 <= h' <= 64`, near `h' > 64`
//! (compared exactly as `h · 1024` against `24 · frame height`). For scale: with Lost and
//! Found's camera (focal length about 2260 px at 2048x1024) a 30 cm object at 50 m is about
//! 14 px tall (far), at 20 m about 34 px (mid), at 8 m about 85 px (near).

use tod_core::Rect;

/// IoU thresholds in percent: 0.5, 0.55, ..., 0.95.
pub const IOU_PERCENT: [u64; 10] = [50, 55, 60, 65, 70, 75, 80, 85, 90, 95];
/// Numbers of ranked boxes the recall is reported at.
pub const N_POINTS: [u32; 10] = [1, 2, 5, 10, 20, 50, 100, 200, 500, 1000];
/// Most boxes looked at per frame.
pub const MAX_BOXES: u32 = 1000;
/// The IoU of the recall-vs-n curve, in percent (the paper's 0.7).
pub const RECALL_VS_N_IOU_PERCENT: u64 = 70;
/// Frame height the band limits are stated at.
pub const BAND_REFERENCE_ROWS: u64 = 1024;
/// Boxes lower than this at 1024 rows are far.
pub const FAR_BELOW_PX: u64 = 24;
/// Boxes taller than this at 1024 rows are near.
pub const NEAR_ABOVE_PX: u64 = 64;

/// Distance band of an instance, by its box height.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Band {
    /// Taller than 64 px at 1024 rows.
    Near,
    /// 24 to 64 px at 1024 rows.
    Mid,
    /// Lower than 24 px at 1024 rows.
    Far,
}

impl Band {
    /// All bands, near to far.
    pub const ALL: [Band; 3] = [Band::Near, Band::Mid, Band::Far];

    /// The band of a box `height` px tall in a frame of `frame_height` rows.
    pub fn of(height: u32, frame_height: u32) -> Band {
        let h = height as u64 * BAND_REFERENCE_ROWS;
        let rows = frame_height as u64;
        if h < FAR_BELOW_PX * rows {
            Band::Far
        } else if h > NEAR_ABOVE_PX * rows {
            Band::Near
        } else {
            Band::Mid
        }
    }

    /// Lower-case name (`near`, `mid`, `far`).
    pub fn name(self) -> &'static str {
        match self {
            Band::Near => "near",
            Band::Mid => "mid",
            Band::Far => "far",
        }
    }
}

/// How one ground-truth instance was found by the ranked boxes of its frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct InstanceMatch {
    /// Distance band of the instance.
    pub band: Band,
    /// Per τ of [`IOU_PERCENT`], the first rank (1-based) of a box with IoU >= τ, if any
    /// among the first [`MAX_BOXES`].
    pub first_rank: [Option<u32>; 10],
    /// Best IoU among the first [`MAX_BOXES`] boxes, as (intersection, union) areas.
    pub best_iou: (u64, u64),
}

/// Matches the ground-truth boxes of one frame against its ranked boxes (best first).
pub fn match_frame(gt: &[Rect], frame_height: u32, ranked: &[Rect]) -> Vec<InstanceMatch> {
    gt.iter()
        .map(|g| {
            let mut first_rank = [None; 10];
            let mut best_iou = (0u64, 1u64);
            for (r, b) in ranked.iter().take(MAX_BOXES as usize).enumerate() {
                let (i, u) = g.iou_ratio(b);
                if u > 0 && (i as u128) * (best_iou.1 as u128) > (best_iou.0 as u128) * (u as u128)
                {
                    best_iou = (i, u);
                }
                for (slot, &pct) in first_rank.iter_mut().zip(&IOU_PERCENT) {
                    if slot.is_none() && g.iou_at_least(b, pct, 100) {
                        *slot = Some(r as u32 + 1);
                    }
                }
            }
            InstanceMatch {
                band: Band::of(g.h, frame_height),
                first_rank,
                best_iou,
            }
        })
        .collect()
}

/// Instances found at rank `n` and IoU index `k` (into [`IOU_PERCENT`]).
fn found(matches: &[&InstanceMatch], n: u32, k: usize) -> u64 {
    matches
        .iter()
        .filter(|m| m.first_rank[k].is_some_and(|r| r <= n))
        .count() as u64
}

/// `recall(n, τ_k)`; `None` without instances.
pub fn recall(matches: &[&InstanceMatch], n: u32, k: usize) -> Option<f64> {
    if matches.is_empty() {
        return None;
    }
    Some(found(matches, n, k) as f64 / matches.len() as f64)
}

/// Average recall at `n` over the ten τ; `None` without instances.
pub fn average_recall(matches: &[&InstanceMatch], n: u32) -> Option<f64> {
    if matches.is_empty() {
        return None;
    }
    let hits: u64 = (0..IOU_PERCENT.len()).map(|k| found(matches, n, k)).sum();
    Some(hits as f64 / (IOU_PERCENT.len() * matches.len()) as f64)
}

/// Index of τ = `pct` / 100 in [`IOU_PERCENT`].
pub fn iou_index(pct: u64) -> Option<usize> {
    IOU_PERCENT.iter().position(|&p| p == pct)
}

/// Recall figures of a set of instances.
#[derive(Clone, Debug, PartialEq)]
pub struct RecallSummary {
    /// Instances.
    pub instances: usize,
    /// `recall(1000, τ)` per τ of [`IOU_PERCENT`].
    pub recall_at_max: [Option<f64>; 10],
    /// Average recall at 1000.
    pub average_recall: Option<f64>,
    /// `recall(n, 0.7)` per n of [`N_POINTS`].
    pub recall_vs_n: [Option<f64>; 10],
    /// Average recall per n of [`N_POINTS`].
    pub average_recall_vs_n: [Option<f64>; 10],
}

impl RecallSummary {
    /// The figures of `matches`.
    pub fn of(matches: &[&InstanceMatch]) -> Self {
        let k70 = iou_index(RECALL_VS_N_IOU_PERCENT).expect("0.7 is a listed IoU");
        RecallSummary {
            instances: matches.len(),
            recall_at_max: std::array::from_fn(|k| recall(matches, MAX_BOXES, k)),
            average_recall: average_recall(matches, MAX_BOXES),
            recall_vs_n: N_POINTS.map(|n| recall(matches, n, k70)),
            average_recall_vs_n: N_POINTS.map(|n| average_recall(matches, n)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bands_by_scaled_height() {
        // At 1024 rows: 23 far, 24 and 64 mid, 65 near. At 256 rows the limits are 6 and 16.
        assert_eq!(Band::of(23, 1024), Band::Far);
        assert_eq!(Band::of(24, 1024), Band::Mid);
        assert_eq!(Band::of(64, 1024), Band::Mid);
        assert_eq!(Band::of(65, 1024), Band::Near);
        assert_eq!(Band::of(5, 256), Band::Far);
        assert_eq!(Band::of(6, 256), Band::Mid);
        assert_eq!(Band::of(17, 256), Band::Near);
        // 14 px at 1024 rows (30 cm at 50 m): far.
        assert_eq!(Band::of(14, 1024), Band::Far);
    }

    #[test]
    fn recall_by_hand() {
        // Frame height 256. GT: near 10x20 (area 200), mid 10x10 (100), far 20x5 (100).
        let near = Rect::new(8, 100, 10, 20);
        let mid = Rect::new(30, 150, 10, 10);
        let far = Rect::new(20, 200, 20, 5);
        // Ranked boxes: a decoy, then IoU 160/200 = 0.8 with near, then 60/100 = 0.6 with mid;
        // the far instance is in another frame with one box of IoU 50/100 = 0.5.
        let a = [
            Rect::new(0, 40, 5, 5),
            Rect::new(8, 100, 10, 16),
            Rect::new(30, 150, 6, 10),
        ];
        let b = [Rect::new(20, 200, 10, 5)];
        let mut m = match_frame(&[near, mid], 256, &a);
        m.extend(match_frame(&[far], 256, &b));
        assert_eq!(m[0].best_iou, (160, 200));
        assert_eq!(m[0].first_rank[6], Some(2)); // 0.8 reached at rank 2
        assert_eq!(m[0].first_rank[7], None); // 0.85 never
        let all: Vec<&InstanceMatch> = m.iter().collect();
        let s = RecallSummary::of(&all);
        // Best IoUs 0.8, 0.6, 0.5 → found per τ 0.5..0.95: 3 2 2 1 1 1 1 0 0 0.
        let third = |k: u32| Some(k as f64 / 3.0);
        assert_eq!(
            s.recall_at_max,
            [
                third(3),
                third(2),
                third(2),
                third(1),
                third(1),
                third(1),
                third(1),
                third(0),
                third(0),
                third(0)
            ]
        );
        // AR = (3+2+2+1+1+1+1)/(10·3) = 11/30.
        assert_eq!(s.average_recall, Some(11.0 / 30.0));
        // At τ 0.7: n = 1 sees only the decoy and the 0.5 box → 0; from n = 2 the near one.
        assert_eq!(s.recall_vs_n[0], Some(0.0));
        assert!(s.recall_vs_n[1..].iter().all(|&r| r == third(1)));
        // AR vs n: n = 1: only far at τ 0.5 → 1/30; n = 2: near (7 τ) + far (1) → 8/30;
        // n >= 5: 11/30.
        assert_eq!(s.average_recall_vs_n[0], Some(1.0 / 30.0));
        assert_eq!(s.average_recall_vs_n[1], Some(8.0 / 30.0));
        assert_eq!(s.average_recall_vs_n[2], Some(11.0 / 30.0));
        // Bands: near 0.8 → AR 7/10; mid 0.6 → 3/10; far 0.5 → 1/10.
        let bands: Vec<_> = m.iter().map(|x| x.band).collect();
        assert_eq!(bands, [Band::Near, Band::Mid, Band::Far]);
        assert_eq!(average_recall(&[&m[0]], 1000), Some(0.7));
        assert_eq!(average_recall(&[&m[1]], 1000), Some(0.3));
        assert_eq!(average_recall(&[&m[2]], 1000), Some(0.1));
        assert_eq!(average_recall(&[], 1000), None);
    }

    #[test]
    fn boxes_beyond_the_limit_are_not_seen() {
        let g = Rect::new(0, 0, 4, 4);
        let mut ranked = vec![Rect::new(100, 100, 1, 1); MAX_BOXES as usize];
        ranked.push(g);
        assert_eq!(match_frame(&[g], 1024, &ranked)[0].first_rank, [None; 10]);
        ranked.insert(999, g);
        assert_eq!(
            match_frame(&[g], 1024, &ranked)[0].first_rank[9],
            Some(1000)
        );
    }
}
