use super::*;
use tod_core::regressor::RegressionForest;

/// A 6x4 instance map as ASCII art: '.' 0, digits are instance ids.
fn ids(art: &[&str]) -> (Vec<u16>, usize) {
    let w = art[0].len();
    let v = art
        .iter()
        .flat_map(|r| r.bytes())
        .map(|c| if c == b'.' { 0 } else { u16::from(c - b'0') })
        .collect();
    (v, w)
}

#[test]
fn iou_with_instances_by_hand() {
    let (m, w) = ids(&["11....", "11..22", "....22", "....22"]);
    // Box over instance 1 exactly: 4 / 4.
    assert_eq!(box_iou_with_instances(Rect::new(0, 0, 2, 2), &m, w), 1.0);
    // 3x2 box at (0, 0): meets 4 of instance 1, |B| 6 -> 4 / 6.
    assert!((box_iou_with_instances(Rect::new(0, 0, 3, 2), &m, w) - 4.0 / 6.0).abs() < 1e-12);
    // 2x2 box at (4, 2): 4 of instance 2's 6 -> 4 / 6; meets no 1.
    let masks = InstanceMasks::new(&m, w);
    assert_eq!(masks.ious(Rect::new(4, 2, 2, 2)), vec![(2, 4.0 / 6.0)]);
    // A box over both: (0,0,6,2): 1 -> 4/12, 2 -> 2/(6+12-2) = 1/8: max 1/3.
    assert!((masks.max_iou(Rect::new(0, 0, 6, 2)) - 1.0 / 3.0).abs() < 1e-12);
    assert_eq!(masks.max_iou(Rect::new(2, 2, 2, 2)), 0.0);
    // A box partly outside the map: |B| counts its full area.
    assert!((masks.max_iou(Rect::new(4, 1, 4, 3)) - 6.0 / 12.0).abs() < 1e-12);
}

#[test]
fn samples_take_top_two_per_instance_negatives_on_road_and_ground_truth() {
    let (m, w) = ids(&["11......", "11......", "........", "........"]);
    let masks = InstanceMasks::new(&m, w);
    let boxes = [
        Rect::new(0, 0, 2, 2), // 0: IoU 1
        Rect::new(0, 0, 3, 2), // 1: 4/6
        Rect::new(0, 0, 4, 4), // 2: 4/16
        Rect::new(5, 0, 2, 2), // 3: 0, on road
        Rect::new(5, 2, 2, 2), // 4: 0, off road
        Rect::new(0, 0, 2, 3), // 5: 4/6, ties with 1: 1 wins
    ];
    let road = |r: Rect| r.y < 2;
    let mut rng = Rng::new(1);
    let s = select_samples(&boxes, &masks, &road, &SampleParams::default(), &mut rng);
    let src: Vec<SampleSource> = s.iter().map(|s| s.source).collect();
    assert_eq!(
        src,
        vec![
            SampleSource::Proposal(0),
            SampleSource::Proposal(1),
            SampleSource::Proposal(3),
            SampleSource::GroundTruth(1)
        ]
    );
    assert_eq!(s[3].rect, Rect::new(0, 0, 2, 2));
    assert_eq!(s[3].target, 1.0);
    assert!((s[1].target - 4.0 / 6.0).abs() < 1e-12);
    // Centre of (0, 0, 2, 1) is (1, 0).
    assert!(!centre_on_road(&[1, 0, 1, 1], 2, Rect::new(0, 0, 2, 1)));
    assert!(centre_on_road(&[1, 0, 1, 1], 2, Rect::new(0, 0, 1, 1)));
}

/// A learnable target over random features: a step on feature 3, a ramp on feature 7 and
/// an interaction, plus a little noise; the other features are distractors.
fn synthetic(n: usize, seed: u64) -> (Vec<[i32; PROPOSAL_FEATURES]>, Vec<f64>) {
    let mut rng = Rng::new(seed);
    let mut xs = Vec::new();
    let mut ys = Vec::new();
    for _ in 0..n {
        let x: [i32; PROPOSAL_FEATURES] = std::array::from_fn(|_| rng.below(65536) as i32);
        let (a, b, c) = (
            x[3] as f64 / 65536.0,
            x[7] as f64 / 65536.0,
            x[12] as f64 / 65536.0,
        );
        let y = 0.4 * f64::from(u8::from(a > 0.5))
            + 0.4 * b
            + 0.2 * f64::from(u8::from(c > 0.3 && a < 0.5))
            + 0.02 * rng.normal();
        xs.push(x);
        ys.push(y.clamp(0.0, 1.0));
    }
    (xs, ys)
}

fn small_params() -> ForestParams {
    ForestParams {
        trees: 12,
        ..ForestParams::default()
    }
}

#[test]
fn forest_learns_a_synthetic_target() {
    let (x, y) = synthetic(3000, 5);
    let (tx, ty) = synthetic(1000, 6);
    let f = train(&x, &y, &small_params());
    let mae = tx
        .iter()
        .zip(&ty)
        .map(|(x, y)| (f.predict(x) - y).abs())
        .sum::<f64>()
        / ty.len() as f64;
    let mean = ty.iter().sum::<f64>() / ty.len() as f64;
    let base = ty.iter().map(|y| (y - mean).abs()).sum::<f64>() / ty.len() as f64;
    eprintln!("held-out MAE {mae:.4} (predicting the mean: {base:.4})");
    assert!(mae < 0.05, "held-out MAE {mae}");
    // The encoded forest parses and predicts the quantised mean.
    let bytes = encode(&f);
    let core = RegressionForest::parse(&bytes).unwrap();
    assert_eq!(core.trees(), 12);
    let mut worst = 0.0f64;
    for x in &tx {
        let q = f64::from(core.predict(x)) / 65536.0;
        worst = worst.max((q - f.predict(x)).abs());
    }
    eprintln!("core vs float leaves, same integer features: max {worst:.2e}");
    assert!(worst <= 1.0 / 65536.0, "{worst}");
}

#[test]
fn forest_is_the_same_for_one_and_two_threads() {
    let (x, y) = synthetic(800, 9);
    let p = ForestParams {
        trees: 6,
        ..ForestParams::default()
    };
    let one = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap()
        .install(|| train(&x, &y, &p));
    let two = rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .unwrap()
        .install(|| train(&x, &y, &p));
    assert_eq!(encode(&one), encode(&two));
    assert_eq!(one, two);
    // Structure: children after their node, thresholds split the integer domain.
    for t in &one.trees {
        for (i, n) in t.iter().enumerate() {
            if let Node::Split { left, feature, .. } = *n {
                assert!(left as usize > i && (left as usize) + 1 < t.len());
                assert!((feature as usize) < PROPOSAL_FEATURES);
            }
        }
    }
}

#[test]
fn leaves_hold_at_least_min_leaf_bootstrap_samples() {
    // A tree on 40 distinct samples with min_leaf 5 can have at most 8 leaves.
    let (x, y) = synthetic(40, 2);
    let p = ForestParams {
        trees: 3,
        ..ForestParams::default()
    };
    let f = train(&x, &y, &p);
    for t in &f.trees {
        let leaves = t.iter().filter(|n| matches!(n, Node::Leaf(_))).count();
        assert!(leaves <= 8, "{leaves}");
    }
}
