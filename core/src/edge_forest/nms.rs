//! Non-maximum suppression of an edge map along its normals (spec §2.4; the reference's
//! `edgesNmsMex` with r = 1, s = 5, m = 1.01).
//!
//! A pixel with value `e` is zeroed when `e · m` is below the edge map sampled bilinearly at
//! `± d` pixels along its normal, `0 < d ≤ r`; then values within `s` pixels of the border are
//! scaled by (distance to the border) / `s`. Input and output: **u16 Q0.16** edge maps; the
//! orientation is **u16 in units of π/65536**.
//!
//! Fixed point: the normal (cos O, sin O) comes from a 1025-entry quarter-wave sine table in
//! Q0.16 (built at compile time in integers, error below 1e-5), sample positions are Q16.16,
//! bilinear weights Q0.16 each, and the comparison `e · m < sample` is exact in integers with
//! m as the fraction [`NmsConfig::margin`]. Border scaling rounds to nearest.

use crate::{Error, ImageView};

/// Suppression parameters (the reference's defaults).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct NmsConfig {
    /// Radius r: samples at 1..=r pixels on both sides (reference 1).
    pub radius: u8,
    /// Border width s scaled down (reference 5).
    pub border: u8,
    /// Margin m as numerator / denominator (reference 101 / 100 = 1.01): a pixel survives
    /// only when `e · m` is at least every sample.
    pub margin: (u16, u16),
}

impl Default for NmsConfig {
    fn default() -> Self {
        Self {
            radius: 1,
            border: 5,
            margin: (101, 100),
        }
    }
}

/// Entries of the quarter-wave sine table (plus one).
const SINE_STEPS: usize = 1024;

/// π · 2^60, rounded.
const PI_Q60: i128 = 3_622_009_729_038_561_421;

/// sin(k · π / (2 · SINE_STEPS)) in Q0.16 for k = 0..=SINE_STEPS, by a Taylor series in
/// Q60 integers (17 terms: error far below the Q0.16 rounding).
const fn sine_table() -> [u32; SINE_STEPS + 1] {
    let mut t = [0u32; SINE_STEPS + 1];
    let mut k = 0;
    while k <= SINE_STEPS {
        let x = PI_Q60 * k as i128 / (2 * SINE_STEPS as i128);
        let x2 = (x * x) >> 60;
        let mut term = x;
        let mut sum = x;
        let mut n = 1i128;
        while n < 17 {
            term = -((term * x2) >> 60) / ((2 * n) * (2 * n + 1));
            sum += term;
            n += 1;
        }
        t[k] = ((sum + (1i128 << 43)) >> 44) as u32;
        k += 1;
    }
    t
}

static SINE: [u32; SINE_STEPS + 1] = sine_table();

/// sin of a in [0, π/2] given in units of π/65536 (a ≤ 32768), Q0.16.
fn sin_quarter(a: u32) -> i64 {
    let a = a.min(32768);
    let i = (a >> 5) as usize;
    let f = i64::from(a & 31);
    let s0 = SINE.get(i).map_or(65536, |&v| i64::from(v));
    let s1 = SINE.get(i + 1).map_or(s0, |&v| i64::from(v));
    s0 + (((s1 - s0) * f + 16) >> 5)
}

/// (cos O, sin O) in Q0.16 for O in π/65536 units in [0, π).
pub fn cos_sin(o: u16) -> (i64, i64) {
    let o = u32::from(o);
    if o < 32768 {
        (sin_quarter(32768 - o), sin_quarter(o))
    } else {
        (-sin_quarter(o - 32768), sin_quarter(65536 - o))
    }
}

/// Bilinear sample of `e` at (`x`, `y`) in Q16.16, clamped as the reference does; the result
/// is Q0.16 · Q0.32 (value · 2^32).
fn sample(e: &ImageView<'_, u16>, x: i64, y: i64) -> u64 {
    let (w, h) = (e.width() as i64, e.height() as i64);
    // The reference clamps to [0, n − 1.001]; 0.001 ≈ 66 / 65536.
    let clamp = |v: i64, n: i64| v.min((n - 1) * 65536 - 66).max(0);
    let (x, y) = (clamp(x, w), clamp(y, h));
    let (x0, y0) = ((x >> 16) as usize, (y >> 16) as usize);
    let (fx, fy) = ((x & 0xFFFF) as u64, (y & 0xFFFF) as u64);
    let x1 = (x0 + 1).min(e.width() - 1);
    let y1 = (y0 + 1).min(e.height() - 1);
    let (r0, r1) = (e.row(y0), e.row(y1));
    let at = |r: Option<&[u16]>, x: usize| r.and_then(|r| r.get(x)).map_or(0, |&v| u64::from(v));
    // The four-term sum a·(1 − fx)(1 − fy) + b·fx(1 − fy) + c·(1 − fx)fy + d·fx·fy, factored
    // by rows: the same integer (each row term is below 2^32, the total below 2^48).
    let top = at(r0, x0) * (65536 - fx) + at(r0, x1) * fx;
    let bottom = at(r1, x0) * (65536 - fx) + at(r1, x1) * fx;
    top * (65536 - fy) + bottom * fy
}

/// Thins `edges` along the normals `orient` into `out` (tightly packed `width · height`).
pub fn suppress(
    edges: ImageView<'_, u16>,
    orient: ImageView<'_, u16>,
    config: &NmsConfig,
    out: &mut [u16],
) -> Result<(), Error> {
    let (w, h) = (edges.width(), edges.height());
    if (orient.width(), orient.height()) != (w, h) {
        return Err(Error::SizeMismatch {
            expected: (w, h),
            got: (orient.width(), orient.height()),
        });
    }
    if out.len() < w * h {
        return Err(Error::BufferTooSmall {
            needed: w * h,
            got: out.len(),
        });
    }
    let (mn, md) = (u64::from(config.margin.0), u64::from(config.margin.1));
    if md == 0 {
        return Err(Error::ParameterOutOfRange);
    }
    let r = i64::from(config.radius);
    for y in 0..h {
        let (Some(erow), Some(orow)) = (edges.row(y), orient.row(y)) else {
            return Err(Error::EmptyImage);
        };
        let out_row = out.get_mut(y * w..(y + 1) * w).unwrap_or(&mut []);
        for (x, ((o, &ev), &ov)) in out_row.iter_mut().zip(erow).zip(orow).enumerate() {
            let e = u64::from(ev);
            let mut keep = e;
            if e != 0 {
                let (c, s) = cos_sin(ov);
                let (px, py) = ((x as i64) << 16, (y as i64) << 16);
                for d in -r..=r {
                    if d == 0 {
                        continue;
                    }
                    let v = sample(&edges, px + d * c, py + d * s);
                    // e · mn / md < v / 2^32
                    if u128::from(e * mn) << 32 < u128::from(v) * u128::from(md) {
                        keep = 0;
                        break;
                    }
                }
            }
            *o = keep as u16;
        }
    }
    // Border scaling, columns then rows (corners scaled twice, as the reference).
    let s = usize::from(config.border).min(w / 2).min(h / 2);
    let scale = |v: &mut u16, k: usize| {
        *v = ((u32::from(*v) * k as u32 + s as u32 / 2) / s as u32) as u16;
    };
    for k in 0..s {
        for y in 0..h {
            scale(&mut out[y * w + k], k);
            scale(&mut out[y * w + w - 1 - k], k);
        }
    }
    for k in 0..s {
        for x in 0..w {
            scale(&mut out[k * w + x], k);
            scale(&mut out[(h - 1 - k) * w + x], k);
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sine_table_is_accurate() {
        assert_eq!(SINE[0], 0);
        assert_eq!(SINE[SINE_STEPS], 65536);
        assert_eq!(cos_sin(0), (65536, 0));
        assert_eq!(cos_sin(32768), (0, 65536));
        // sin(π/6) = 0.5, cos(π/6) = 0.866025 · 65536 = 56755.8
        let (c, s) = cos_sin(10923);
        assert!((s - 32768).abs() <= 4, "{s}");
        assert!((c - 56756).abs() <= 4, "{c}");
        let (c, _) = cos_sin(49152);
        assert!((c + 46341).abs() <= 2, "{c}");
    }

    #[test]
    fn keeps_the_ridge_and_scales_the_border() {
        // A vertical ridge 3 px wide peaking at column 6, normal along x (O = 0).
        let (w, h) = (13usize, 12usize);
        let mut e = [0u16; 13 * 12];
        for y in 0..h {
            e[y * w + 5] = 30000;
            e[y * w + 6] = 50000;
            e[y * w + 7] = 30000;
        }
        let o = [0u16; 13 * 12];
        let mut out = [0u16; 13 * 12];
        let cfg = NmsConfig::default();
        let (ev, ov) = (
            ImageView::new(&e, w, h).unwrap(),
            ImageView::new(&o, w, h).unwrap(),
        );
        suppress(ev, ov, &cfg, &mut out).unwrap();
        for y in 0..h {
            let want = match y {
                0 | 11 => 0,
                1 | 10 => 10000,
                2 | 9 => 20000,
                3 | 8 => 30000,
                4 | 7 => 40000,
                _ => 50000,
            };
            for x in 0..w {
                assert_eq!(out[y * w + x], if x == 6 { want } else { 0 }, "({x}, {y})");
            }
        }
        assert!(suppress(ev, ov, &cfg, &mut out[..5]).is_err());
    }
}
