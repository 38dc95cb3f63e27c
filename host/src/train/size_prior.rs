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

use tod_core::proposals::prior::{encode_into, BAND_LEN, MAX_BANDS, PRIOR_HEADER_LEN};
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

/// The `SPRI` section bytes of `bands` (`docs/model-format.md`).
pub fn encode(bands: &[SizeBand]) -> Vec<u8> {
    let mut v = vec![0u8; PRIOR_HEADER_LEN + bands.len() * BAND_LEN];
    let n = encode_into(bands, &mut v).unwrap_or(0);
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
}
