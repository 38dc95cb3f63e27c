//! Learning the pseudo-distance size prior from training boxes and its bundle section
//! (spec §5; the release's box-size filter).
//!
//! The training obstacles' centre rows (`y + h / 2`, as `SizePrior::admits` measures them)
//! span `[lo, hi]`; that span is cut into `bands` equal row bands (the release's three bands on
//! Lost and Found: rows 244-440, 439-636, 635-831). Each band takes the min and max height,
//! width and area of the obstacles whose centre row lies in it, widened by `margin · i` for
//! band `i` (1-based) at both ends of the height and width ranges and at the top of the area
//! range, as the release's filter does (`area_thresh = 20`, so `margin` 20 reproduces it).
//! The release compares with strict inequalities; the core's ranges are closed, which admits
//! one more pixel at each end. A band without obstacles is left out.

use tod_core::proposals::prior::{encode_with_limits_into, BAND_LEN, MAX_BANDS, PRIOR_HEADER_LEN};
use tod_core::proposals::SizeBand;
use tod_core::Rect;

/// The release's widening step per band (`area_thresh` in its filter).
pub const RELEASE_MARGIN: u32 = 20;

/// Size bands of `boxes` (each an obstacle's box in frame pixels and its frame's height):
/// `bands` row bands (at most 32), widened by `margin · i`. Rows end at the largest frame
/// height.
pub fn learn(boxes: &[(Rect, usize)], bands: usize, margin: u32) -> Vec<SizeBand> {
    let bands = bands.clamp(1, MAX_BANDS);
    let centre = |r: &Rect| u64::from(r.y) + u64::from(r.h / 2);
    let (Some(lo), Some(hi)) = (
        boxes.iter().map(|(r, _)| centre(r)).min(),
        boxes.iter().map(|(r, _)| centre(r)).max(),
    ) else {
        return Vec::new();
    };
    let frame_h = boxes
        .iter()
        .map(|&(_, h)| h as u64)
        .max()
        .unwrap_or(0)
        .max(hi + 1);
    let span = hi - lo + 1;
    let sat16 = |v: u64| v.min(u64::from(u16::MAX)) as u16;
    let mut out = Vec::new();
    for i in 0..bands as u64 {
        // Band i covers rows [a, b) with the last band ending after hi.
        let a = lo + span * i / bands as u64;
        let b = lo + span * (i + 1) / bands as u64;
        let inside: Vec<&Rect> = boxes
            .iter()
            .map(|(r, _)| r)
            .filter(|r| (a..b).contains(&centre(r)))
            .collect();
        if inside.is_empty() || a >= b {
            continue;
        }
        let widen = u64::from(margin) * (i + 1);
        let min_max = |f: &dyn Fn(&Rect) -> u64| {
            let lo = inside.iter().map(|r| f(r)).min().unwrap_or(0);
            let hi = inside.iter().map(|r| f(r)).max().unwrap_or(0);
            (lo, hi)
        };
        let (h_lo, h_hi) = min_max(&|r| u64::from(r.h));
        let (w_lo, w_hi) = min_max(&|r| u64::from(r.w));
        let (a_lo, a_hi) = min_max(&|r| r.area());
        out.push(SizeBand {
            row_lo: sat16(a),
            row_hi: sat16(b.min(frame_h)),
            h_lo: sat16(h_lo.saturating_sub(widen).max(1)),
            h_hi: sat16(h_hi + widen),
            w_lo: sat16(w_lo.saturating_sub(widen).max(1)),
            w_hi: sat16(w_hi + widen),
            area_lo: a_lo.min(u64::from(u32::MAX)) as u32,
            area_hi: (a_hi + widen).min(u64::from(u32::MAX)) as u32,
        });
    }
    out
}

/// How far a layer limit's size ranges reach beyond its cluster's obstacles: heights and
/// widths from half the smallest to twice the largest, areas from a quarter to four times.
/// A cluster holds few obstacles (a tenth of them, for the nearest); the factor leaves room
/// for the same distance's other objects.
pub const LIMIT_SIZE_FACTOR: u64 = 2;

/// One limit per layer (near to far; spec §5 with §1's clusters): layer `k`'s centre rows span
/// its cluster's obstacles' centre rows, `margin` rows more on either side, and its sizes
/// span theirs widened by [`LIMIT_SIZE_FACTOR`]. `assignment` gives each box's cluster
/// (0 = nearest), as `layers::learn` returns it. A layer whose cluster is empty gets no
/// restriction (never, for learned layers: empty clusters are dropped).
pub fn layer_limits(
    boxes: &[Rect],
    assignment: &[usize],
    layers: usize,
    margin: u32,
) -> Vec<SizeBand> {
    let f = LIMIT_SIZE_FACTOR;
    let sat16 = |v: u64| v.min(u64::from(u16::MAX)) as u16;
    let sat32 = |v: u64| v.min(u64::from(u32::MAX)) as u32;
    (0..layers)
        .map(|k| {
            let inside: Vec<&Rect> = boxes
                .iter()
                .zip(assignment)
                .filter(|(_, &a)| a == k)
                .map(|(r, _)| r)
                .collect();
            let range = |g: &dyn Fn(&Rect) -> u64| {
                let lo = inside.iter().map(|r| g(r)).min();
                let hi = inside.iter().map(|r| g(r)).max();
                lo.zip(hi)
            };
            let centre = |r: &Rect| u64::from(r.y) + u64::from(r.h / 2);
            match (
                range(&centre),
                range(&|r| u64::from(r.h)),
                range(&|r| u64::from(r.w)),
                range(&|r| r.area()),
            ) {
                (Some(rows), Some(hs), Some(ws), Some(areas)) => SizeBand {
                    row_lo: sat16(rows.0.saturating_sub(u64::from(margin))),
                    row_hi: sat16(rows.1 + u64::from(margin) + 1),
                    h_lo: sat16((hs.0 / f).max(1)),
                    h_hi: sat16(hs.1 * f),
                    w_lo: sat16((ws.0 / f).max(1)),
                    w_hi: sat16(ws.1 * f),
                    area_lo: sat32((areas.0 / (f * f)).max(1)),
                    area_hi: sat32(areas.1 * f * f),
                },
                _ => SizeBand {
                    row_lo: 0,
                    row_hi: u16::MAX,
                    h_lo: 1,
                    h_hi: u16::MAX,
                    w_lo: 1,
                    w_hi: u16::MAX,
                    area_lo: 1,
                    area_hi: u32::MAX,
                },
            }
        })
        .collect()
}

/// The `SPRI` section bytes of `bands` (`docs/model-format.md`), version 1.
pub fn encode(bands: &[SizeBand]) -> Vec<u8> {
    encode_with_limits(bands, None)
}

/// The `SPRI` section bytes of `bands` and, when given, the per-layer `limits` (version 2).
pub fn encode_with_limits(bands: &[SizeBand], limits: Option<&[SizeBand]>) -> Vec<u8> {
    let n = limits.map_or(0, |l| 4 + l.len() * BAND_LEN);
    let mut v = vec![0u8; PRIOR_HEADER_LEN + bands.len() * BAND_LEN + n];
    let n = encode_with_limits_into(bands, limits, &mut v).unwrap_or(0);
    v.truncate(n);
    v
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bundle::BundleWriter;
    use tod_core::bundle::Bundle;
    use tod_core::proposals::{SizePrior, PRIOR_TAG};

    #[test]
    fn learns_bands_by_centre_row_and_widens_them() {
        // Centre rows 100 (h 10), 150 (h 20), 199 (h 30, w 40): span 100..=199, two bands of 50.
        let boxes = [
            (Rect::new(0, 95, 8, 10), 400),
            (Rect::new(0, 140, 12, 20), 400),
            (Rect::new(0, 184, 40, 30), 400),
        ];
        let b = learn(&boxes, 2, 5);
        assert_eq!(
            b,
            vec![
                SizeBand {
                    row_lo: 100,
                    row_hi: 150,
                    h_lo: 5,
                    h_hi: 15,
                    w_lo: 3,
                    w_hi: 13,
                    area_lo: 80,
                    area_hi: 85,
                },
                SizeBand {
                    row_lo: 150,
                    row_hi: 200,
                    h_lo: 10,
                    h_hi: 40,
                    w_lo: 2,
                    w_hi: 50,
                    area_lo: 240,
                    area_hi: 1210,
                },
            ]
        );
        // Every training box is admitted by its own prior, through the bundle.
        let mut w = BundleWriter::new();
        w.section(PRIOR_TAG, encode(&b)).unwrap();
        let bytes = w.finish().unwrap();
        let bundle = Bundle::parse(&bytes).unwrap();
        let prior = SizePrior::from_bundle(&bundle).unwrap();
        for (r, _) in &boxes {
            assert!(prior.admits(*r), "{r:?}");
        }
        assert!(!prior.admits(Rect::new(0, 95, 100, 10)));
        assert!(learn(&[], 3, 20).is_empty());
    }

    #[test]
    fn layer_limits_follow_each_cluster() {
        // Cluster 0 (near): centre rows 300 and 340; cluster 1 (far): rows 110 and 130.
        let boxes = [
            Rect::new(0, 280, 30, 40),
            Rect::new(0, 110, 6, 4),
            Rect::new(0, 320, 50, 40),
            Rect::new(0, 126, 10, 8),
        ];
        let assignment = [0, 1, 0, 1];
        let limits = layer_limits(&boxes, &assignment, 2, 10);
        assert_eq!(
            limits,
            vec![
                SizeBand {
                    row_lo: 290,
                    row_hi: 351,
                    h_lo: 20,
                    h_hi: 80,
                    w_lo: 15,
                    w_hi: 100,
                    area_lo: 300,
                    area_hi: 8000,
                },
                SizeBand {
                    row_lo: 102,
                    row_hi: 141,
                    h_lo: 2,
                    h_hi: 16,
                    w_lo: 3,
                    w_hi: 20,
                    area_lo: 6,
                    area_hi: 320,
                },
            ]
        );
        // Through a version-2 section: every training box is admitted by its own layer, and
        // the near layer no longer searches the far boxes' rows.
        let bands = learn(&boxes.iter().map(|&b| (b, 400)).collect::<Vec<_>>(), 1, 0);
        let mut w = BundleWriter::new();
        w.section(PRIOR_TAG, encode_with_limits(&bands, Some(&limits)))
            .unwrap();
        let bytes = w.finish().unwrap();
        let bundle = Bundle::parse(&bytes).unwrap();
        let prior = SizePrior::from_bundle(&bundle).unwrap();
        assert_eq!(prior.layer_limits(), 2);
        for (r, &k) in boxes.iter().zip(&assignment) {
            assert!(prior.for_layer(k).admits(*r), "{r:?}");
            assert!(!prior.for_layer(1 - k).admits(*r), "{r:?}");
        }
        // An empty cluster restricts nothing.
        let open = layer_limits(&boxes, &assignment, 3, 10)[2];
        assert!((open.row_lo, open.h_lo, open.area_hi) == (0, 1, u32::MAX));
    }
}
