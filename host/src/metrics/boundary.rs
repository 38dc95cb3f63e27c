//! The BSDS boundary benchmark (Martin et al., TPAMI 2004; Arbelaez et al., TPAMI 2011):
//! precision and recall of an edge map against several annotators' boundary maps, summarised
//! as ODS, OIS and AP.
//!
//! Input: an edge map of 8- or 16-bit grey values (brighter = stronger) normalised to [0, 1]
//! by its bit depth, and the binary boundary maps of all annotators of the image. For each of
//! `n` thresholds t_k = k / (n + 1), k = 1..n (the benchmark's
//! `linspace(1/(n+1), 1 - 1/(n+1), n)`, 99 by default), the pixels with value >= t_k are
//! thinned to one-pixel curves ([`super::thin`]) and matched one-to-one to each annotator's
//! boundary pixels within `max_dist` × image diagonal ([`super::matching`]). Per image and
//! threshold:
//!
//! - `cnt_r` = Σ over annotators of matched ground-truth pixels, `sum_r` = Σ of their pixels;
//! - `cnt_p` = detected pixels matched to at least one annotator, `sum_p` = detected pixels.
//!
//! Summaries (`collect_eval_bdry` of the benchmark): P = cnt_p / sum_p and R = cnt_r / sum_r,
//! with a zero denominator giving 0 (so an empty detection has P = 0, not undefined), and
//! F = 2PR / (P + R) (0 when P + R = 0).
//!
//! - ODS: counts summed over images per threshold; the best F along the PR curve, searched at
//!   100 evenly spaced points of each segment between consecutive thresholds (P, R and t
//!   linearly interpolated), as the benchmark's `maxF` does. The best F at the thresholds
//!   themselves is reported too.
//! - OIS: per image the threshold of best F (the lowest threshold among ties), its counts
//!   summed over images, F of the sums.
//! - AP: the dataset PR curve resampled at recall 0, 0.01, .., 1 by linear interpolation over
//!   the distinct recall values (precision of the first threshold having each), 0 outside the
//!   recalled range, summed and multiplied by 0.01; 0 if fewer than two distinct recalls.
//!
//! Everything per image is integer counts, so results do not depend on the order images are
//! processed in.

use super::matching::{disk_offsets, Matcher};
use super::thin::Thinner;
use crate::dataset::bsds::BoolMap;
use anyhow::{bail, Result};
use serde::Serialize;

/// Parameters of the benchmark, with the BSDS500 defaults.
#[derive(Clone, Debug, PartialEq)]
pub struct Config {
    /// Number of thresholds (benchmark: 99).
    pub thresholds: usize,
    /// Matching tolerance as a fraction of the image diagonal (benchmark: 0.0075).
    pub max_dist: f64,
    /// Thin thresholded maps before matching (benchmark: yes, `bwmorph(..., 'thin', inf)`).
    pub thin: bool,
    /// Maximum-cardinality matching (the default); `false` keeps only the greedy
    /// nearest-first assignment, to measure how sensitive the scores are to the assignment.
    pub maximum_matching: bool,
}

impl Default for Config {
    fn default() -> Self {
        Self {
            thresholds: 99,
            max_dist: 0.0075,
            thin: true,
            maximum_matching: true,
        }
    }
}

impl Config {
    /// The threshold values t_k = k / (n + 1), k = 1..n.
    pub fn threshold_values(&self) -> Vec<f64> {
        let n = self.thresholds;
        (1..=n).map(|k| k as f64 / (n + 1) as f64).collect()
    }
}

/// Match counts of one image (or a sum of images) at one threshold.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub struct Counts {
    /// Matched ground-truth pixels, summed over annotators.
    pub cnt_r: u64,
    /// Ground-truth pixels, summed over annotators.
    pub sum_r: u64,
    /// Detected pixels matched to at least one annotator.
    pub cnt_p: u64,
    /// Detected pixels.
    pub sum_p: u64,
}

impl Counts {
    /// Component-wise sum.
    pub fn add(&mut self, o: &Counts) {
        self.cnt_r += o.cnt_r;
        self.sum_r += o.sum_r;
        self.cnt_p += o.cnt_p;
        self.sum_p += o.sum_p;
    }

    /// cnt_p / sum_p, 0 when nothing was detected.
    pub fn precision(&self) -> f64 {
        ratio(self.cnt_p, self.sum_p)
    }

    /// cnt_r / sum_r, 0 when there is no ground truth.
    pub fn recall(&self) -> f64 {
        ratio(self.cnt_r, self.sum_r)
    }

    /// F-measure of precision and recall.
    pub fn f(&self) -> f64 {
        fmeasure(self.precision(), self.recall())
    }
}

fn ratio(a: u64, b: u64) -> f64 {
    if b == 0 {
        0.0
    } else {
        a as f64 / b as f64
    }
}

/// 2PR / (P + R), 0 when P + R = 0.
pub fn fmeasure(p: f64, r: f64) -> f64 {
    if p + r == 0.0 {
        0.0
    } else {
        2.0 * p * r / (p + r)
    }
}

/// The ground truth of one image prepared for matching: per annotator a map from pixel to
/// boundary-pixel index, and per pixel the set of annotators with a boundary pixel in reach.
#[derive(Clone, Debug)]
pub struct GroundTruth {
    width: usize,
    height: usize,
    offsets: Vec<(i32, i32)>,
    /// Per annotator: pixel -> index among its boundary pixels, or `u32::MAX`.
    index: Vec<Vec<u32>>,
    /// Per annotator: number of boundary pixels.
    count: Vec<u64>,
    /// Per pixel: bit k set if annotator k has a boundary pixel within the tolerance.
    near: Vec<u64>,
}

impl GroundTruth {
    /// Prepares the annotators' maps (all of one size, at most 64 of them).
    pub fn new(maps: &[&BoolMap], max_dist: f64) -> Result<Self> {
        let Some(first) = maps.first() else {
            bail!("no annotator maps")
        };
        if maps.len() > 64 {
            bail!("{} annotators; at most 64 are supported", maps.len());
        }
        let (w, h) = (first.width as usize, first.height as usize);
        if maps
            .iter()
            .any(|m| (m.width, m.height) != (first.width, first.height))
        {
            bail!("annotator maps differ in size");
        }
        let radius = max_dist * ((w * w + h * h) as f64).sqrt();
        let offsets = disk_offsets(radius);
        let mut near = vec![0u64; w * h];
        let mut index = Vec::with_capacity(maps.len());
        let mut count = Vec::with_capacity(maps.len());
        for (k, m) in maps.iter().enumerate() {
            let mut idx = vec![u32::MAX; w * h];
            let mut n = 0u32;
            for (p, _) in m.data.iter().enumerate().filter(|(_, &b)| b) {
                idx[p] = n;
                n += 1;
                let (x, y) = ((p % w) as i32, (p / w) as i32);
                for &(dx, dy) in &offsets {
                    let (nx, ny) = (x + dx, y + dy);
                    if nx >= 0 && ny >= 0 && (nx as usize) < w && (ny as usize) < h {
                        near[ny as usize * w + nx as usize] |= 1 << k;
                    }
                }
            }
            index.push(idx);
            count.push(u64::from(n));
        }
        Ok(Self {
            width: w,
            height: h,
            offsets,
            index,
            count,
            near,
        })
    }

    /// (width, height).
    pub fn size(&self) -> (usize, usize) {
        (self.width, self.height)
    }

    /// Counts for a detection given as its list of (thinned) pixel indices.
    fn count_pixels(&self, det: &[u32], maximum: bool, s: &mut Scratch) -> Counts {
        let (w, h) = (self.width as i32, self.height as i32);
        s.matched.clear();
        s.matched.resize(det.len(), false);
        let mut c = Counts {
            sum_p: det.len() as u64,
            ..Counts::default()
        };
        for (k, idx) in self.index.iter().enumerate() {
            c.sum_r += self.count[k];
            s.matcher.clear(self.count[k] as usize);
            s.left.clear();
            for (i, &p) in det.iter().enumerate() {
                if self.near[p as usize] & (1 << k) == 0 {
                    continue;
                }
                let (x, y) = (p as i32 % w, p as i32 / w);
                s.matcher
                    .push_left(self.offsets.iter().filter_map(|&(dx, dy)| {
                        let (nx, ny) = (x + dx, y + dy);
                        if nx < 0 || ny < 0 || nx >= w || ny >= h {
                            return None;
                        }
                        let v = idx[(ny * w + nx) as usize];
                        (v != u32::MAX).then_some(v)
                    }));
                s.left.push(i as u32);
            }
            c.cnt_r += if maximum {
                s.matcher.solve()
            } else {
                s.matcher.solve_greedy()
            } as u64;
            for (j, &i) in s.left.iter().enumerate() {
                if s.matcher.is_matched(j) {
                    s.matched[i as usize] = true;
                }
            }
        }
        c.cnt_p = s.matched.iter().filter(|&&b| b).count() as u64;
        c
    }

    /// Counts for a binary detection map (thinned first if `cfg.thin`; the thresholds of
    /// `cfg` play no part).
    pub fn count_binary(&self, det: &BoolMap, cfg: &Config, s: &mut Scratch) -> Counts {
        assert_eq!(
            (det.width as usize, det.height as usize),
            self.size(),
            "map size"
        );
        s.map.clear();
        s.map.extend_from_slice(&det.data);
        self.count_map(cfg, s)
    }

    fn count_map(&self, cfg: &Config, s: &mut Scratch) -> Counts {
        if cfg.thin {
            s.thinner.thin(&mut s.map, self.width, self.height);
        }
        s.det.clear();
        s.det.extend(
            s.map
                .iter()
                .enumerate()
                .filter(|(_, &b)| b)
                .map(|(p, _)| p as u32),
        );
        let det = std::mem::take(&mut s.det);
        let c = self.count_pixels(&det, cfg.maximum_matching, s);
        s.det = det;
        c
    }

    /// The human figure of one image: each annotator's map scored as a binary detection
    /// against the other annotators, counts summed; with the number of maps scored (0 when
    /// the image has fewer than two annotators).
    pub fn human(maps: &[BoolMap], cfg: &Config, s: &mut Scratch) -> Result<(Counts, usize)> {
        let mut total = Counts::default();
        if maps.len() < 2 {
            return Ok((total, 0));
        }
        for (k, map) in maps.iter().enumerate() {
            let others: Vec<&BoolMap> = maps
                .iter()
                .enumerate()
                .filter(|&(j, _)| j != k)
                .map(|(_, m)| m)
                .collect();
            total.add(&GroundTruth::new(&others, cfg.max_dist)?.count_binary(map, cfg, s));
        }
        Ok((total, maps.len()))
    }

    /// Counts at every threshold of `cfg` for an edge map of values `0..=max_value`
    /// (row-major, the size of the ground truth).
    pub fn count_edges(
        &self,
        values: &[u16],
        max_value: u16,
        cfg: &Config,
        s: &mut Scratch,
    ) -> Vec<Counts> {
        assert_eq!(values.len(), self.width * self.height, "map size");
        let n = cfg.thresholds as u64;
        let mut out: Vec<Counts> = Vec::with_capacity(cfg.thresholds);
        let mut prev_on = usize::MAX;
        for k in 1..=n {
            // v / max >= k / (n + 1), in integers.
            let cut = k * u64::from(max_value);
            s.map.clear();
            s.map
                .extend(values.iter().map(|&v| u64::from(v) * (n + 1) >= cut));
            let on = s.map.iter().filter(|&&b| b).count();
            // The thresholded sets shrink as k grows, so the same size means the same set.
            if on == prev_on {
                let c = *out.last().expect("a previous threshold");
                out.push(c);
                continue;
            }
            prev_on = on;
            let c = self.count_map(cfg, s);
            out.push(c);
        }
        out
    }
}

/// Reusable per-thread buffers of the benchmark.
#[derive(Default, Debug)]
pub struct Scratch {
    thinner: Thinner,
    matcher: Matcher,
    map: Vec<bool>,
    det: Vec<u32>,
    left: Vec<u32>,
    matched: Vec<bool>,
}

impl Scratch {
    /// Empty buffers.
    pub fn new() -> Self {
        Self::default()
    }
}

/// One point of a PR curve.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct PrPoint {
    /// Threshold (normalised edge strength).
    pub threshold: f64,
    /// Precision.
    pub precision: f64,
    /// Recall.
    pub recall: f64,
    /// F-measure.
    pub f: f64,
}

/// Optimal-image-scale result: per-image best thresholds, counts summed.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Ois {
    /// Precision of the summed counts.
    pub precision: f64,
    /// Recall of the summed counts.
    pub recall: f64,
    /// F-measure.
    pub f: f64,
}

/// ODS, OIS, AP and the dataset PR curve.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Summary {
    /// Best F on the interpolated dataset PR curve (the benchmark's ODS).
    pub ods: PrPoint,
    /// Best F at the thresholds themselves.
    pub ods_at_thresholds: PrPoint,
    /// Optimal image scale.
    pub ois: Ois,
    /// Area under the dataset PR curve (recall grid 0:0.01:1).
    pub ap: f64,
    /// Dataset P/R/F per threshold.
    pub per_threshold: Vec<PrPoint>,
}

/// Summarises per-image counts (`per_image[i][k]` = image i at threshold k).
pub fn summarize(thresholds: &[f64], per_image: &[Vec<Counts>]) -> Summary {
    let n = thresholds.len();
    assert!(n > 0, "no thresholds");
    assert!(
        per_image.iter().all(|c| c.len() == n),
        "counts per threshold"
    );
    let mut total = vec![Counts::default(); n];
    let mut best_sum = Counts::default();
    for img in per_image {
        let mut best = 0;
        for (k, c) in img.iter().enumerate() {
            total[k].add(c);
            if c.f() > img[best].f() {
                best = k;
            }
        }
        best_sum.add(&img[best]);
    }
    let per_threshold: Vec<PrPoint> = total
        .iter()
        .zip(thresholds)
        .map(|(c, &t)| PrPoint {
            threshold: t,
            precision: c.precision(),
            recall: c.recall(),
            f: c.f(),
        })
        .collect();
    let mut ods_at = per_threshold[0];
    for p in &per_threshold[1..] {
        if p.f > ods_at.f {
            ods_at = *p;
        }
    }
    Summary {
        ods: max_f_interpolated(&per_threshold),
        ods_at_thresholds: ods_at,
        ois: Ois {
            precision: best_sum.precision(),
            recall: best_sum.recall(),
            f: best_sum.f(),
        },
        ap: average_precision(&per_threshold),
        per_threshold,
    }
}

/// Best F along the PR curve with P, R and t linearly interpolated at 100 evenly spaced
/// points (ends included) of each segment between consecutive thresholds.
pub fn max_f_interpolated(curve: &[PrPoint]) -> PrPoint {
    const STEPS: usize = 100;
    let mut best = curve[0];
    for seg in curve.windows(2) {
        let (a, b) = (seg[0], seg[1]);
        for j in 0..STEPS {
            let d = j as f64 / (STEPS - 1) as f64;
            let lerp = |x: f64, y: f64| y * d + x * (1.0 - d);
            let (p, r) = (lerp(a.precision, b.precision), lerp(a.recall, b.recall));
            let f = fmeasure(p, r);
            if f > best.f {
                best = PrPoint {
                    threshold: lerp(a.threshold, b.threshold),
                    precision: p,
                    recall: r,
                    f,
                };
            }
        }
    }
    best
}

/// Area under the PR curve as the benchmark computes it: precision linearly interpolated over
/// the distinct recall values at recall 0, 0.01, .., 1 (0 outside the range of recalls),
/// summed, times 0.01.
pub fn average_precision(curve: &[PrPoint]) -> f64 {
    // Distinct recalls ascending, each with the precision of its first threshold.
    let mut pts: Vec<(f64, f64, usize)> = curve
        .iter()
        .enumerate()
        .map(|(i, p)| (p.recall, p.precision, i))
        .collect();
    pts.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.2.cmp(&b.2)));
    pts.dedup_by(|b, a| a.0 == b.0);
    if pts.len() < 2 {
        return 0.0;
    }
    let mut sum = 0.0;
    let mut seg = 0;
    for j in 0..=100 {
        let x = j as f64 / 100.0;
        if x < pts[0].0 || x > pts[pts.len() - 1].0 {
            continue;
        }
        while seg + 2 < pts.len() && x > pts[seg + 1].0 {
            seg += 1;
        }
        let ((r0, p0, _), (r1, p1, _)) = (pts[seg], pts[seg + 1]);
        sum += p0 + (p1 - p0) * (x - r0) / (r1 - r0);
    }
    sum * 0.01
}

#[cfg(test)]
mod tests {
    use super::*;

    fn map(rows: &[&str]) -> BoolMap {
        BoolMap {
            width: rows[0].len() as u32,
            height: rows.len() as u32,
            data: rows
                .iter()
                .flat_map(|r| r.bytes().map(|b| b == b'#'))
                .collect(),
        }
    }

    fn c(cnt_r: u64, sum_r: u64, cnt_p: u64, sum_p: u64) -> Counts {
        Counts {
            cnt_r,
            sum_r,
            cnt_p,
            sum_p,
        }
    }

    /// A 40x30 image: diagonal 50, so the default tolerance is 0.375 px and only exact
    /// positions match; a tolerance of 0.05 gives 2.5 px.
    fn line_at(y: usize, x0: usize, x1: usize) -> BoolMap {
        let mut m = BoolMap::new(40, 30);
        for x in x0..x1 {
            m.data[y * 40 + x] = true;
        }
        m
    }

    #[test]
    fn shifted_line_matches_within_tolerance_only() {
        let gt = line_at(10, 5, 35);
        let mut s = Scratch::new();
        let g = GroundTruth::new(&[&gt], 0.05).unwrap(); // 2.5 px
        for (dy, want) in [(0, 30), (2, 30), (3, 0)] {
            let got = g.count_binary(&line_at(10 + dy, 5, 35), &Config::default(), &mut s);
            assert_eq!(got, c(want, 30, want, 30), "shift {dy}");
        }
    }

    #[test]
    fn many_detections_near_one_gt_pixel_count_once() {
        // One GT pixel; a thick blob of detections around it (not thinned): one match.
        let gt = map(&["......", "......", "..#...", "......", "......"]);
        let det = map(&["......", ".###..", ".###..", ".###..", "......"]);
        let g = GroundTruth::new(&[&gt], 0.5).unwrap(); // diagonal 7.8: 3.9 px
        let mut s = Scratch::new();
        assert_eq!(
            g.count_binary(
                &det,
                &Config {
                    thin: false,
                    ..Config::default()
                },
                &mut s
            ),
            c(1, 1, 1, 9)
        );
    }

    #[test]
    fn precision_counts_a_pixel_matched_by_any_annotator_once() {
        // Annotator 0 has the upper line, annotator 1 the lower; the detection has both.
        let (a, b) = (line_at(5, 0, 10), line_at(20, 0, 10));
        let mut det = line_at(5, 0, 10);
        for x in 0..10 {
            det.data[20 * 40 + x] = true;
        }
        let mut both = a.clone();
        both.data
            .iter_mut()
            .zip(&b.data)
            .for_each(|(x, &y)| *x |= y);
        let g = GroundTruth::new(&[&a, &b, &both], 0.05).unwrap();
        let mut s = Scratch::new();
        // Recall: 10 + 10 + 20 of 40 GT pixels; precision: all 20 detections matched.
        assert_eq!(
            g.count_binary(&det, &Config::default(), &mut s),
            c(40, 40, 20, 20)
        );
    }

    #[test]
    fn edge_map_thresholds_and_empty_detection() {
        // A 16-bit map: the line at value 0.5 is detected for t_k = k/100 <= 0.5 only.
        let gt = line_at(10, 5, 35);
        let g = GroundTruth::new(&[&gt], 0.05).unwrap();
        let mut values = vec![0u16; 40 * 30];
        for x in 5..35 {
            values[10 * 40 + x] = 32768;
        }
        let cfg = Config::default();
        let mut s = Scratch::new();
        let counts = g.count_edges(&values, 65535, &cfg, &mut s);
        assert_eq!(counts.len(), 99);
        assert_eq!(counts[49], c(30, 30, 30, 30)); // t = 0.50
        assert_eq!(counts[50], c(0, 30, 0, 0)); // t = 0.51: nothing detected
        assert_eq!((counts[50].precision(), counts[50].f()), (0.0, 0.0));
        // 8-bit: 128/255 = 0.502 is on at t = 0.50 and off at 0.51.
        let v8: Vec<u16> = values
            .iter()
            .map(|&v| if v > 0 { 128 } else { 0 })
            .collect();
        assert_eq!(g.count_edges(&v8, 255, &cfg, &mut s), counts);
    }

    #[test]
    fn summaries_of_hand_built_counts() {
        let t = [0.25, 0.5, 0.75];
        // Image A: (R, P, F) = (.9, .3, .45), (.6, .6, .6), (.2, 1, .333).
        let a = vec![c(9, 10, 3, 10), c(6, 10, 6, 10), c(2, 10, 2, 2)];
        // Image B: (1, .5, .667), (.4, .8, .533), (0, 0 [nothing detected], 0).
        let b = vec![c(10, 10, 5, 10), c(4, 10, 4, 5), c(0, 10, 0, 0)];
        let s = summarize(&t, &[a, b]);
        // Sums: t0: R = 19/20 = .95, P = 8/20 = .4, F = .76/1.35 = .56296;
        //       t1: R = .5, P = 10/15, F = 4/7 = .57143; t2: R = .1, P = 1, F = .2/1.1.
        let close = |x: f64, y: f64| (x - y).abs() < 1e-9;
        assert!(close(s.per_threshold[0].f, 0.76 / 1.35));
        assert!(close(s.ods_at_thresholds.f, 4.0 / 7.0) && s.ods_at_thresholds.threshold == 0.5);
        // Interpolated: between t0 and t1 at d = 53/99, R = .95 - .45 d = .709091,
        // P = .4 + (2/3 - .4) d = .542761, F = .614876, t = .25 + .25 d = .383838.
        assert!((s.ods.f - 0.614876).abs() < 1e-6, "{:?}", s.ods);
        assert!((s.ods.threshold - 0.383838).abs() < 1e-6);
        // OIS: A at t1 (F .6), B at t0 (F .667): R = 16/20 = .8, P = 11/20 = .55,
        // F = .88/1.35 = .651852.
        assert!(close(s.ois.f, 0.88 / 1.35) && close(s.ois.recall, 0.8));
        // AP: recalls (.1, .5, .95) with precisions (1, 2/3, .4). Grid points .10...50 (41
        // points, linear from 1 to 2/3): 41 * 5/6 = 34.1667; .51...95 (45 points,
        // 2/3 - (x - .5) * (2/3 - .4) / .45): 45 * 2/3 - 10.35 * .592593 = 23.8667; below .1
        // and above .95 count 0. AP = 0.01 * 58.0333 = .580333.
        assert!((s.ap - 0.580333).abs() < 1e-6, "{}", s.ap);
    }

    #[test]
    fn ap_of_a_single_recall_is_zero() {
        let t = [0.5];
        let s = summarize(&t, &[vec![c(5, 10, 5, 10)]]);
        assert_eq!(s.ap, 0.0);
        assert_eq!(s.ods.f, 0.5);
    }

    /// How much the assignment matters: maximum matching against greedy nearest-first on the
    /// BSDS500 test split, for the human figure and the gradient baseline. Slow (about a
    /// minute in release on 2 cores) and needs the data, so run by hand:
    /// `cargo test --release -p tod-host -- --ignored --nocapture assignment_sensitivity`.
    #[test]
    #[ignore]
    fn assignment_sensitivity() {
        use crate::dataset::bsds::Bsds;
        use rayon::prelude::*;
        let data = std::env::var("TOD_DATA").unwrap_or_else(|_| {
            concat!(env!("CARGO_MANIFEST_DIR"), "/../../shared/data").to_string()
        });
        let bsds = Bsds::open(&std::path::Path::new(&data).join("bsds500")).unwrap();
        let ids = bsds.ids("test").unwrap();
        for maximum_matching in [true, false] {
            let cfg = Config {
                maximum_matching,
                ..Config::default()
            };
            let (human, grad): (Vec<Counts>, Vec<Vec<Counts>>) = ids
                .par_iter()
                .map_init(Scratch::new, |s, id| {
                    let maps = bsds.boundaries("test", id).unwrap();
                    let (h, _) = GroundTruth::human(&maps, &cfg, s).unwrap();
                    let img = bsds.load_image("test", id).unwrap();
                    let e = crate::cmd::edges_baseline::gradient_edges(&img, 2.0);
                    let refs: Vec<&BoolMap> = maps.iter().collect();
                    let gt = GroundTruth::new(&refs, cfg.max_dist).unwrap();
                    (h, gt.count_edges(e.as_raw(), 65535, &cfg, s))
                })
                .unzip();
            let mut ht = Counts::default();
            human.iter().for_each(|c| ht.add(c));
            let g = summarize(&cfg.threshold_values(), &grad);
            println!(
                "maximum_matching={maximum_matching}: human F {:.4} (P {:.4} R {:.4}); \
                 gradient ODS {:.4} OIS {:.4} AP {:.4}",
                ht.f(),
                ht.precision(),
                ht.recall(),
                g.ods.f,
                g.ois.f,
                g.ap
            );
        }
    }
}
