//! The `RFRG` section under damage: truncated, bit-flipped and foreign bytes are rejected (or,
//! for a flip that leaves a consistent forest, give a forest that still predicts) and never
//! panic; inside a bundle the checksums reject every flip.

use proptest::prelude::*;
use tod_core::bundle::Bundle;
use tod_core::proposal_features::PROPOSAL_FEATURES;
use tod_core::regressor::{RegressionForest, TAG};
use tod_host::bundle::BundleWriter;
use tod_host::rng::Rng;
use tod_host::train::regressor::{encode, train, ForestParams};

fn section() -> Vec<u8> {
    let mut rng = Rng::new(4);
    let x: Vec<[i32; PROPOSAL_FEATURES]> = (0..300)
        .map(|_| std::array::from_fn(|_| rng.below(65536) as i32))
        .collect();
    let y: Vec<f64> = x.iter().map(|v| f64::from(v[2]) / 65536.0).collect();
    encode(&train(
        &x,
        &y,
        &ForestParams {
            trees: 3,
            ..ForestParams::default()
        },
    ))
}

fn exercise(bytes: &[u8], f: &[i32; PROPOSAL_FEATURES]) -> bool {
    match RegressionForest::parse(bytes) {
        Ok(forest) => {
            let _ = forest.predict(f);
            true
        }
        Err(_) => false,
    }
}

#[test]
fn trained_section_parses_and_every_truncation_is_rejected() {
    let s = section();
    assert!(RegressionForest::parse(&s).is_ok());
    for n in 0..s.len() {
        assert!(
            RegressionForest::parse(&s[..n]).is_err(),
            "truncated to {n}"
        );
    }
    let mut longer = s.clone();
    longer.extend_from_slice(&[0; 12]);
    assert!(RegressionForest::parse(&longer).is_err());
}

proptest! {
    #[test]
    fn bit_flips_never_panic(bit in 0usize..(1 << 16), f in prop::array::uniform20(any::<i32>())) {
        let mut s = section();
        let bit = bit % (s.len() * 8);
        s[bit / 8] ^= 1 << (bit % 8);
        // Either rejected or a consistent forest that predicts without panicking.
        let _ = exercise(&s, &f);
        // Header fields other than the node count are all checked exactly.
        if bit / 8 < 12 {
            prop_assert!(RegressionForest::parse(&s).is_err());
        }
    }

    #[test]
    fn foreign_bytes_never_panic(bytes in prop::collection::vec(any::<u8>(), 0..400)) {
        let _ = exercise(&bytes, &[0; PROPOSAL_FEATURES]);
    }

    #[test]
    fn foreign_bytes_under_a_valid_header_never_panic(
        trees in 1u16..4, nodes in 0u32..20, body in prop::collection::vec(any::<u8>(), 0..300)
    ) {
        let mut s = Vec::new();
        s.extend_from_slice(&1u32.to_le_bytes());
        s.extend_from_slice(&1u32.to_le_bytes());
        s.extend_from_slice(&(PROPOSAL_FEATURES as u16).to_le_bytes());
        s.extend_from_slice(&trees.to_le_bytes());
        s.extend_from_slice(&nodes.to_le_bytes());
        s.extend_from_slice(&body);
        let need = 16 + 4 * (usize::from(trees) + 1) + 12 * nodes as usize;
        s.resize(need, 0);
        let _ = exercise(&s, &[7; PROPOSAL_FEATURES]);
    }

    #[test]
    fn bundle_checksums_reject_every_flip(bit in 0usize..(1 << 16)) {
        let mut w = BundleWriter::new();
        w.section(TAG, section()).unwrap();
        let mut b = w.finish().unwrap();
        prop_assert!(Bundle::parse(&b).is_ok());
        let bit = bit % (b.len() * 8);
        b[bit / 8] ^= 1 << (bit % 8);
        let ok = Bundle::parse(&b).and_then(|bundle| RegressionForest::from_bundle(&bundle)).is_ok();
        // Header and table carry a CRC, the section its own, and padding must be zero.
        prop_assert!(!ok, "flip of bit {bit} accepted");
    }
}

#[test]
fn a_bundle_without_the_section_says_so() {
    let mut w = BundleWriter::new();
    w.section(*b"EDGF", vec![0; 8]).unwrap();
    let b = w.finish().unwrap();
    let bundle = Bundle::parse(&b).unwrap();
    assert_eq!(
        RegressionForest::from_bundle(&bundle).unwrap_err(),
        tod_core::ModelError::MissingSection { tag: TAG }
    );
}
