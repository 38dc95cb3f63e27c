//! RGB to CIE-LUV in fixed point (spec §2.2, step 1).
//!
//! Takes packed 8-bit RGB (`[u8; 3]`, value / 255 in [0, 1], no gamma removal, as the edge
//! detector's reference channels do) and gives three planes L, u, v in **u16 Q0.16**
//! (value / 65536), clamped to [0, 1). L covers [0, 100/270]; u and v carry the reference's
//! offsets (+88/270, +134/270) so that natural colours fall inside [0, 1).
//!
//! How it is computed, all in integers:
//! - XYZ by a 3x3 matrix with coefficients scaled by 2^20 (rows rounded so that white gives
//!   Y = 1 exactly): `X_q = Σ c·rgb`, so `X = X_q / Y_SCALE` with `Y_SCALE = 255·2^20`.
//! - L in Q0.24 from a 4097-entry table of the lightness curve over `Y_q >> 16`, built in f64
//!   at build time (`build.rs`), with linear interpolation on the low 16 bits.
//! - `u = L·52·X/D − L·13·0.197833 + 88/270` and `v = L·117·Y/D − L·13·0.468331 + 134/270`
//!   with `D = X + 15Y + 3Z`, one rounded integer division each (numerators below 2^58, so
//!   i64 holds them), in Q24; each result is rounded to Q16 once, at the end.
//!
//! Measured error against the f64 formula over all 2^24 colours (test
//! `luv_matches_float_over_all_colours` in the host's float reference): max 0.58 / 0.68 / 0.78
//! LSB of Q0.16 on L / u / v, mean 0.25 LSB on each (the rounding to Q0.16 alone gives 0.25).

use super::tables::L_TABLE;

/// Denominator of the integer XYZ values: `X = X_q / Y_SCALE`.
pub const Y_SCALE: u32 = 255 << 20;
const L_TABLE_SHIFT: u32 = 16;

/// RGB to XYZ rows, scaled by 2^20 (spec §2.2 coefficients; the Y row sums to exactly 2^20
/// so that white has Y = 1).
const M_X: [u32; 3] = [451_490, 358_141, 186_987];
const M_Y: [u32; 3] = [232_800, 740_981, 74_795];
const M_Z: [u32; 3] = [21_163, 135_846, 984_802];

/// `13 · 0.197833` and `13 · 0.468331` in Q24.
const U_WHITE: i64 = 43_148_131;
const V_WHITE: i64 = 102_144_775;
/// The offsets `88/270` and `134/270` in Q24.
const U_OFFSET: i64 = 5_468_130;
const V_OFFSET: i64 = 8_326_470;
/// Rounds a Q24 value to Q16.
const fn q24_to_q16(x: i64) -> i64 {
    (x + (1 << 7)) >> 8
}

/// One pixel: (L, u, v) in Q0.16.
#[inline]
pub fn rgb_to_luv(rgb: [u8; 3]) -> (u16, u16, u16) {
    let [r, g, b] = rgb.map(u32::from);
    let x = M_X[0] * r + M_X[1] * g + M_X[2] * b;
    let y = M_Y[0] * r + M_Y[1] * g + M_Y[2] * b;
    let z = M_Z[0] * r + M_Z[1] * g + M_Z[2] * b;

    // L in Q24, interpolated between table entries; y ≤ 255·2^20, so idx ≤ 4080 and
    // idx + 1 is inside the 4097-entry table.
    let idx = (y >> L_TABLE_SHIFT) as usize;
    let frac = i64::from(y & ((1 << L_TABLE_SHIFT) - 1));
    let (l0, l1) = match (L_TABLE.get(idx), L_TABLE.get(idx + 1)) {
        (Some(&a), Some(&b)) => (i64::from(a), i64::from(b)),
        _ => (0, 0),
    };
    let l = l0 + (((l1 - l0) * frac + (1 << (L_TABLE_SHIFT - 1))) >> L_TABLE_SHIFT);

    // u = L·52·X/D − L·13·0.197833 + 88/270 with D = X + 15Y + 3Z; the ratio is taken after
    // multiplying by L so that its rounding error is not amplified by 52 (or 117). With L
    // below 2^23 and X, Y below 2^28 the numerators stay below 2^58.
    let d = i64::from(x) + 15 * i64::from(y) + 3 * i64::from(z);
    let (ux, vy) = if d == 0 {
        (0, 0)
    } else {
        // Non-negative operands: an unsigned division (the same quotients).
        let (ud, h) = (d as u64, (d / 2) as u64);
        (
            (((l * 52 * i64::from(x)) as u64 + h) / ud) as i64,
            (((l * 117 * i64::from(y)) as u64 + h) / ud) as i64,
        )
    };
    let u = ux - ((l * U_WHITE + (1 << 23)) >> 24) + U_OFFSET;
    let v = vy - ((l * V_WHITE + (1 << 23)) >> 24) + V_OFFSET;
    (
        clamp_q16(q24_to_q16(l)),
        clamp_q16(q24_to_q16(u)),
        clamp_q16(q24_to_q16(v)),
    )
}

fn clamp_q16(x: i64) -> u16 {
    x.clamp(0, 65535) as u16
}

/// Converts a whole image: `rgb` row by row into the three planes, each `width · height`
/// elements, tightly packed. Returns `BufferTooSmall` if any plane or the input is short.
pub fn convert(
    rgb: crate::ImageView<'_, [u8; 3]>,
    l: &mut [u16],
    u: &mut [u16],
    v: &mut [u16],
) -> Result<(), crate::Error> {
    let n = rgb.width() * rgb.height();
    for plane in [&*l, &*u, &*v] {
        if plane.len() < n {
            return Err(crate::Error::BufferTooSmall {
                needed: n,
                got: plane.len(),
            });
        }
    }
    let w = rgb.width();
    for (y, row) in rgb.rows().enumerate() {
        let o = y * w;
        convert_row(row, &mut l[o..o + w], &mut u[o..o + w], &mut v[o..o + w]);
    }
    Ok(())
}

/// One row of [`convert`] (the output rows at least as long as `row`).
pub(crate) fn convert_row(row: &[[u8; 3]], l: &mut [u16], u: &mut [u16], v: &mut [u16]) {
    for (((&px, l), u), v) in row.iter().zip(l).zip(u).zip(v) {
        (*l, *u, *v) = rgb_to_luv(px);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn black_and_white() {
        // Black: L = 0, and u, v are their offsets.
        assert_eq!(
            rgb_to_luv([0, 0, 0]),
            (0, q24_to_q16(U_OFFSET) as u16, q24_to_q16(V_OFFSET) as u16)
        );
        // White: Y = 1 so L = 100/270.
        let (l, _, _) = rgb_to_luv([255, 255, 255]);
        assert_eq!(l, 24_273); // round(100/270 · 65536)
    }

    /// Pins the conversion bit for bit (golden vector): FNV-1a over every 4th colour level.
    #[test]
    fn golden_hash() {
        let mut h: u64 = 0xcbf2_9ce4_8422_2325;
        for r in (0..=255u8).step_by(4) {
            for g in (0..=255u8).step_by(4) {
                for b in (0..=255u8).step_by(4) {
                    let (l, u, v) = rgb_to_luv([r, g, b]);
                    for byte in [l, u, v].iter().flat_map(|x| x.to_le_bytes()) {
                        h = (h ^ u64::from(byte)).wrapping_mul(0x0000_0100_0000_01b3);
                    }
                }
            }
        }
        assert_eq!(h, 6_792_801_178_285_689_291);
    }

    #[test]
    fn convert_checks_buffers() {
        let px = [[10u8, 20, 30]; 6];
        let img = crate::ImageView::new(&px, 3, 2).unwrap();
        let (mut l, mut u, mut v) = ([0u16; 6], [0u16; 6], [0u16; 5]);
        assert!(convert(img, &mut l, &mut u, &mut v).is_err());
        let mut v = [0u16; 6];
        convert(img, &mut l, &mut u, &mut v).unwrap();
        assert_eq!((l[5], u[5], v[5]), rgb_to_luv([10, 20, 30]));
    }
}
