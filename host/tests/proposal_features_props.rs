//! Proposal features and the probability map on arbitrary inputs: errors, never panics, and
//! every feature in its documented range.

use proptest::prelude::*;
use tod_core::prob_map as pm;
use tod_core::proposal_features as pf;
use tod_core::proposals::Proposal;
use tod_core::ImageView;

fn arb_frame() -> impl Strategy<Value = (usize, usize, Vec<[u8; 3]>, Vec<u16>)> {
    (1usize..24, 1usize..24).prop_flat_map(|(w, h)| {
        (
            Just(w),
            Just(h),
            prop::collection::vec(any::<[u8; 3]>(), w * h),
            prop::collection::vec(prop_oneof![Just(0u16), any::<u16>()], w * h),
        )
    })
}

fn arb_box() -> impl Strategy<Value = Proposal> {
    (0u32..30, 0u32..30, 0u32..30, 0u32..30, any::<u32>())
        .prop_map(|(x, y, w, h, score)| Proposal { x, y, w, h, score })
}

proptest! {
    #[test]
    fn features_are_in_range_or_an_error(
        (w, h, rgb, edges) in arb_frame(),
        boxes in prop::collection::vec(arb_box(), 0..8),
    ) {
        let mut scratch = vec![0u8; pf::scratch_len(w, h)];
        let maps = pf::prepare(
            ImageView::new(&rgb, w, h).unwrap(),
            ImageView::new(&edges, w, h).unwrap(),
            &mut scratch,
        ).unwrap();
        let mut out = vec![[0; pf::PROPOSAL_FEATURES]; boxes.len()];
        let valid = boxes.iter().all(|b| !b.rect().is_empty() && b.rect().fits_in(w, h));
        let r = pf::features(&maps, &boxes, &mut out);
        prop_assert_eq!(r.is_ok(), valid);
        if valid {
            for (f, b) in out.iter().zip(&boxes) {
                for (k, &v) in f.iter().enumerate() {
                    let hi = match k {
                        8 => 65536 * w as i32,
                        9 => i32::MAX,
                        0 | 1 | 3 | 5 => 65535,
                        _ => 65536,
                    };
                    prop_assert!((0..=hi).contains(&v), "feature {} = {} for {:?}", k, v, b);
                }
            }
        }
    }

    #[test]
    fn map_bands_hold_for_any_ranking(
        boxes in prop::collection::vec(arb_box(), 0..12),
        scores in prop::collection::vec(any::<u16>(), 12),
        (w, h) in (1usize..30, 1usize..30),
    ) {
        let c = pm::ProbConfig::default();
        let scores = &scores[..boxes.len()];
        let mut scratch = vec![0u8; pm::rank_scratch_len(boxes.len())];
        let mut ranked = vec![pm::ScoredBox::default(); boxes.len()];
        let n = pm::rank(&c, &boxes, scores, &mut scratch, &mut ranked).unwrap();
        let ranked = &ranked[..n];
        for k in ranked.windows(2) {
            prop_assert!(k[0].score >= k[1].score);
        }
        let mut ms = vec![0u8; pm::map_scratch_len(w, h)];
        let mut map = vec![0u16; w * h];
        pm::probability_map(&c, ranked, None, None, w, h, &mut ms, &mut map).unwrap();
        let top = &ranked[..n.div_ceil(2)];
        for y in 0..h {
            for x in 0..w {
                let covered = top.iter().any(|b| {
                    (b.x as usize..b.x as usize + b.w as usize).contains(&x)
                        && (b.y as usize..b.y as usize + b.h as usize).contains(&y)
                });
                let v = map[y * w + x];
                prop_assert_eq!(covered, v >= c.background_ceiling, "({}, {}) = {}", x, y, v);
            }
        }
        if map.iter().any(|&v| v >= c.background_ceiling) {
            prop_assert_eq!(map.iter().copied().max(), Some(65535));
        }
    }
}
