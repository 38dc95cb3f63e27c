//! Hash-based value noise for textures: no tables, no allocation, the same values on every
//! thread and platform (integer hashing, f32 interpolation).
//!
//! Band-limiting: [`fbm`] takes the pixel footprint in texture units and fades out every octave
//! whose wavelength is shorter than about two footprints, so distant ground averages to its
//! mean colour instead of aliasing into speckle.

/// A 32-bit hash of a lattice point and a seed.
#[inline]
pub fn hash2(ix: i32, iy: i32, seed: u32) -> u32 {
    let mut h = (ix as u32).wrapping_mul(0x8da6_b343)
        ^ (iy as u32).wrapping_mul(0xd816_3841)
        ^ seed.wrapping_mul(0xcb1a_b31f);
    h ^= h >> 15;
    h = h.wrapping_mul(0x2c1b_3c6d);
    h ^= h >> 12;
    h = h.wrapping_mul(0x297a_2d39);
    h ^= h >> 15;
    h
}

/// A hash mapped to [-1, 1).
#[inline]
pub fn hash_unit(h: u32) -> f32 {
    (h >> 8) as f32 * (2.0 / 16_777_216.0) - 1.0
}

/// Smooth value noise in [-1, 1] with unit lattice spacing.
#[inline]
pub fn value(x: f32, y: f32, seed: u32) -> f32 {
    let xf = x.floor();
    let yf = y.floor();
    let ix = xf as i32;
    let iy = yf as i32;
    let fx = x - xf;
    let fy = y - yf;
    let sx = fx * fx * (3.0 - 2.0 * fx);
    let sy = fy * fy * (3.0 - 2.0 * fy);
    let a = hash_unit(hash2(ix, iy, seed));
    let b = hash_unit(hash2(ix + 1, iy, seed));
    let c = hash_unit(hash2(ix, iy + 1, seed));
    let d = hash_unit(hash2(ix + 1, iy + 1, seed));
    let top = a + (b - a) * sx;
    let bottom = c + (d - c) * sx;
    top + (bottom - top) * sy
}

/// Weight of a texture detail of wavelength `lambda` seen through a pixel footprint `fp`:
/// 1 when the detail spans three footprints or more, 0 at one footprint or less.
#[inline]
pub fn band_weight(lambda: f32, fp: f32) -> f32 {
    ((lambda / fp.max(1e-6) - 1.0) * 0.5).clamp(0.0, 1.0)
}

/// Fractal sum of `octaves` value-noise octaves, the first of wavelength `lambda`, each next
/// one half as long and `gain` times as strong; octaves finer than the footprint `fp` fade out.
/// The result has roughly unit amplitude when all octaves are present.
#[inline]
pub fn fbm(x: f32, y: f32, seed: u32, lambda: f32, octaves: u32, gain: f32, fp: f32) -> f32 {
    let mut sum = 0.0;
    let mut amp = 1.0;
    let mut norm = 0.0;
    let mut l = lambda;
    for o in 0..octaves {
        let w = band_weight(l, fp);
        norm += amp;
        if w > 0.0 {
            sum += amp * w * value(x / l, y / l, seed.wrapping_add(o * 0x9E37));
        }
        amp *= gain;
        l *= 0.5;
    }
    sum / norm
}

/// Anti-aliased coverage of a band of half-width `half` around `centre` at coordinate `x`,
/// seen through a footprint `fp` (box filter).
#[inline]
pub fn band(x: f32, centre: f32, half: f32, fp: f32) -> f32 {
    let d = (x - centre).abs();
    let fp = fp.max(1e-6);
    // Overlap of [x - fp/2, x + fp/2] with [centre - half, centre + half], divided by fp.
    let lo = (d - fp * 0.5).max(-half);
    let hi = (d + fp * 0.5).min(half);
    ((hi - lo).max(0.0) / fp).min(1.0)
}

/// Anti-aliased coverage of the "on" part of a square wave of `period` whose on-part has
/// length `on` starting at phase 0, seen through footprint `fp`; tends to `on / period` when
/// the footprint covers many periods.
#[inline]
pub fn square_wave(x: f32, period: f32, on: f32, fp: f32) -> f32 {
    let mean = on / period;
    // The exact box filter of a few periods is close to the mean; blend to it from half a
    // period of footprint on.
    let k = ((fp / period - 0.5) * 2.0).clamp(0.0, 1.0);
    if k >= 1.0 {
        return mean;
    }
    let p = x.rem_euclid(period);
    let sharp = band(p, on * 0.5, on * 0.5, fp)
        .max(band(p, period + on * 0.5, on * 0.5, fp))
        .max(band(p, on * 0.5 - period, on * 0.5, fp));
    sharp + (mean - sharp) * k
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn value_noise_is_bounded_and_continuous() {
        let mut prev = value(0.0, 0.3, 7);
        for i in 1..2000 {
            let x = i as f32 * 0.01;
            let v = value(x, 0.3, 7);
            assert!((-1.0..=1.0).contains(&v));
            assert!((v - prev).abs() < 0.1);
            prev = v;
        }
    }

    #[test]
    fn fbm_fades_to_zero_under_a_wide_footprint() {
        assert_eq!(fbm(3.3, 1.7, 1, 0.5, 4, 0.5, 10.0), 0.0);
        assert!(fbm(3.3, 1.7, 1, 0.5, 4, 0.5, 0.001).abs() > 0.0);
    }

    #[test]
    fn square_wave_averages_when_blurred() {
        assert!((square_wave(0.3, 1.0, 0.25, 5.0) - 0.25).abs() < 1e-6);
        assert!((square_wave(0.1, 1.0, 0.25, 0.01) - 1.0).abs() < 1e-6);
        assert!(square_wave(0.6, 1.0, 0.25, 0.01) < 1e-6);
        let n = 1000;
        let mean: f32 = (0..n)
            .map(|i| square_wave(i as f32 / n as f32, 1.0, 0.25, 0.05))
            .sum::<f32>()
            / n as f32;
        assert!((mean - 0.25).abs() < 0.01, "{mean}");
    }
}
