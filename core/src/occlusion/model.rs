//! The occlusion-edge classifier, parsed zero-copy from a bundle's `OCCL` section
//! (`docs/model-format.md`), and its integer scoring.
//!
//! The classifier is linear (ridge regression, spec §4) with the feature standardisation
//! folded into the weights, so a score is `b + Σ_j w_j · x_j` over the raw fixed-point
//! features of [`super::features`]. Each weight is stored as an `i32` mantissa `m_j` with its
//! own binary exponent `e_j` (real weight `m_j · 2^-e_j` score units per feature LSB), because
//! the features' scales differ by many orders of magnitude (a pixel count next to a Q0.16
//! fraction). The sum is formed exactly in `i128` in units of 2^-48 (each term shifted by
//! `48 - e_j`, flooring when it shifts right), then rounded once to Q0.16 and clamped to [0, 1].

use super::FEATURES;
use crate::bundle::{read_u16, read_u32, Bundle};
use crate::error::ModelError;
use crate::Error;

/// The section's tag.
pub const TAG: [u8; 4] = *b"OCCL";
/// Section version this build reads.
pub const SECTION_VERSION: u32 = 1;
/// Feature definition this build computes (the table in [`super`]); weights are only valid
/// for the features they were trained on.
pub const FEATURE_FORMAT: u16 = 1;
/// Bytes of the section header.
pub const HEADER_LEN: usize = 16;
/// Bytes of one weight record (`i32` mantissa, `u16` exponent, `u16` reserved 0).
pub const WEIGHT_LEN: usize = 8;
/// Exact section length.
pub const SECTION_LEN: usize = HEADER_LEN + WEIGHT_LEN * FEATURES;
/// Largest weight exponent accepted.
pub const MAX_EXPONENT: u16 = 96;
/// Fractional bits of the score accumulator.
pub const ACC_FRAC: u32 = 48;
/// Fractional bits of the stored bias (`i64`).
pub const BIAS_FRAC: u32 = 32;

const fn bad(what: &'static str) -> ModelError {
    ModelError::Malformed { tag: TAG, what }
}

/// A validated occlusion classifier over the bytes of its `OCCL` section.
#[derive(Clone, Copy, Debug)]
pub struct OcclusionModel<'a> {
    data: &'a [u8],
}

impl<'a> OcclusionModel<'a> {
    /// The classifier of a validated bundle (its `OCCL` section).
    pub fn from_bundle(b: &Bundle<'a>) -> Result<Self, ModelError> {
        Self::parse(b.section(TAG)?)
    }

    /// Validates `section`, the bytes of an `OCCL` section: exact length, version, feature
    /// format and count, exponents at most [`MAX_EXPONENT`], reserved fields zero.
    pub fn parse(section: &'a [u8]) -> Result<Self, ModelError> {
        if section.len() < HEADER_LEN {
            return Err(bad("shorter than its header"));
        }
        let r16 = |at| read_u16(section, at).unwrap_or(u16::MAX);
        let r32 = |at| read_u32(section, at).unwrap_or(u32::MAX);
        if r32(0) != SECTION_VERSION {
            return Err(bad("unsupported section version"));
        }
        if usize::from(r16(4)) != FEATURES {
            return Err(bad("feature count differs from this build"));
        }
        if r16(6) != FEATURE_FORMAT {
            return Err(bad("weights trained for another feature definition"));
        }
        if section.len() != SECTION_LEN {
            return Err(bad("section length differs from its feature count"));
        }
        for j in 0..FEATURES {
            let at = HEADER_LEN + j * WEIGHT_LEN;
            if r16(at + 4) > MAX_EXPONENT {
                return Err(bad("weight exponent out of range"));
            }
            if r16(at + 6) != 0 {
                return Err(bad("reserved field is not zero"));
            }
        }
        Ok(Self { data: section })
    }

    /// The bias in units of 2^-32 (score units; the score's range [0, 1] is 2^32).
    pub fn bias(&self) -> i64 {
        let lo = u64::from(read_u32(self.data, 8).unwrap_or(0));
        let hi = u64::from(read_u32(self.data, 12).unwrap_or(0));
        (lo | hi << 32) as i64
    }

    /// Weight `j` as (mantissa, exponent): real weight `mantissa · 2^-exponent` per feature LSB.
    /// `(0, 0)` for `j >= FEATURES`.
    pub fn weight(&self, j: usize) -> (i32, u16) {
        if j >= FEATURES {
            return (0, 0);
        }
        let at = HEADER_LEN + j * WEIGHT_LEN;
        let m = read_u32(self.data, at).unwrap_or(0) as i32;
        let e = read_u16(self.data, at + 4).unwrap_or(0);
        (m, e)
    }

    /// The score of one feature vector, u16 Q0.16, clamped to [0, 1] (65535 stands for 1).
    pub fn score_one(&self, x: &[i32; FEATURES]) -> u16 {
        let mut acc: i128 = i128::from(self.bias()) << (ACC_FRAC - BIAS_FRAC);
        for (j, &xj) in x.iter().enumerate() {
            let (m, e) = self.weight(j);
            let p = i128::from(m) * i128::from(xj);
            let e = u32::from(e);
            acc += if e <= ACC_FRAC {
                p << (ACC_FRAC - e)
            } else {
                p >> (e - ACC_FRAC)
            };
        }
        // Round to Q0.16 once.
        let q = (acc + (1i128 << (ACC_FRAC - 17))) >> (ACC_FRAC - 16);
        q.clamp(0, 65535) as u16
    }
}

/// Classifier score per edge, u16 Q0.16 clamped to [0, 1], into `out[..feats.len()]`.
///
/// `out` must hold at least `feats.len()` values (`BufferTooSmall` otherwise).
pub fn score(
    model: &OcclusionModel<'_>,
    feats: &[[i32; FEATURES]],
    out: &mut [u16],
) -> Result<(), Error> {
    if out.len() < feats.len() {
        return Err(Error::BufferTooSmall {
            needed: feats.len(),
            got: out.len(),
        });
    }
    for (o, x) in out.iter_mut().zip(feats) {
        *o = model.score_one(x);
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A section with bias `b` (units 2^-32) and the given (feature, mantissa, exponent).
    fn section(b: i64, w: &[(usize, i32, u16)]) -> [u8; SECTION_LEN] {
        let mut s = [0u8; SECTION_LEN];
        s[0..4].copy_from_slice(&SECTION_VERSION.to_le_bytes());
        s[4..6].copy_from_slice(&(FEATURES as u16).to_le_bytes());
        s[6..8].copy_from_slice(&FEATURE_FORMAT.to_le_bytes());
        s[8..16].copy_from_slice(&b.to_le_bytes());
        for &(j, m, e) in w {
            let at = HEADER_LEN + j * WEIGHT_LEN;
            s[at..at + 4].copy_from_slice(&m.to_le_bytes());
            s[at + 4..at + 6].copy_from_slice(&e.to_le_bytes());
        }
        s
    }

    #[test]
    fn scores_by_hand() {
        // 0.25 + x0 / 65536: x0 = 16384 gives 0.5.
        let s = section(1 << 30, &[(0, 1, 16)]);
        let m = OcclusionModel::parse(&s).unwrap();
        let mut x = [0i32; FEATURES];
        x[0] = 16384;
        assert_eq!(m.score_one(&x), 32768);
        x[0] = 1 << 20; // clamps at 1
        assert_eq!(m.score_one(&x), 65535);
        x[0] = -(1 << 20); // clamps at 0
        assert_eq!(m.score_one(&x), 0);
        // Right shifts floor: 3 · 2^-50 is 0 in units of 2^-48, −3 · 2^-50 is −1; with a bias
        // of exactly half an output LSB (2^-17 = 2^15 units of 2^-32) the rounding tips.
        let s = section(1 << 15, &[(1, -3, 50)]);
        let m = OcclusionModel::parse(&s).unwrap();
        let mut x = [0i32; FEATURES];
        assert_eq!(m.score_one(&x), 1);
        x[1] = 1;
        assert_eq!(m.score_one(&x), 0);
        assert_eq!(m.weight(1), (-3, 50));
        assert_eq!(m.bias(), 1 << 15);
    }

    #[test]
    fn bad_sections_are_typed_errors() {
        let good = section(0, &[(2, 5, 96)]);
        assert!(OcclusionModel::parse(&good).is_ok());
        let bad = |s: &[u8]| {
            matches!(
                OcclusionModel::parse(s),
                Err(ModelError::Malformed { tag: TAG, .. })
            )
        };
        for cut in 0..SECTION_LEN {
            assert!(bad(&good[..cut]), "{cut}");
        }
        let mut s = good;
        s[0] = 2;
        assert!(bad(&s));
        let mut s = good;
        s[4] = 19;
        assert!(bad(&s));
        let mut s = good;
        s[6] = 2;
        assert!(bad(&s));
        let mut s = good;
        s[HEADER_LEN + 2 * WEIGHT_LEN + 4] = 97;
        assert!(bad(&s));
        let mut s = good;
        s[HEADER_LEN + 7] = 1;
        assert!(bad(&s));
        let mut out = [0u16; 1];
        let m = OcclusionModel::parse(&good).unwrap();
        assert!(matches!(
            score(&m, &[[0; FEATURES]; 2], &mut out),
            Err(Error::BufferTooSmall { needed: 2, got: 1 })
        ));
    }
}
