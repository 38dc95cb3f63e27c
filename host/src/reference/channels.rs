//! Float reference of the edge channels (spec §2.2).

/// RGB (each in [0, 1]) to (L, u, v) by the spec's formula, without clamping.
pub fn rgb_to_luv(r: f64, g: f64, b: f64) -> (f64, f64, f64) {
    let x = 0.430574 * r + 0.341550 * g + 0.178325 * b;
    let y = 0.222015 * r + 0.706655 * g + 0.071330 * b;
    let z = 0.020183 * r + 0.129553 * g + 0.939180 * b;
    let y0 = (6.0f64 / 29.0).powi(3);
    let l = if y > y0 {
        116.0 * y.cbrt() - 16.0
    } else {
        y * (29.0f64 / 3.0).powi(3)
    } / 270.0;
    let n = 1.0 / (x + 15.0 * y + 3.0 * z + 1e-35);
    let u = l * (52.0 * x * n - 13.0 * 0.197833) + 88.0 / 270.0;
    let v = l * (117.0 * y * n - 13.0 * 0.468331) + 134.0 / 270.0;
    (l, u, v)
}

/// The triangle filter of radius `r` (integer, ≥ 1) on a `w` x `h` plane, border replicated:
/// separable kernel `(r + 1 - |k|) / (r + 1)^2` for `|k| ≤ r`.
pub fn triangle(src: &[f64], w: usize, h: usize, r: usize) -> Vec<f64> {
    let weight = |k: isize| (r as isize + 1 - k.abs()) as f64 / ((r + 1) * (r + 1)) as f64;
    let r = r as isize;
    let at = |i: isize, n: usize| i.clamp(0, n as isize - 1) as usize;
    let mut tmp = vec![0.0; w * h];
    for y in 0..h {
        for x in 0..w {
            tmp[y * w + x] = (-r..=r)
                .map(|k| weight(k) * src[y * w + at(x as isize + k, w)])
                .sum();
        }
    }
    let mut out = vec![0.0; w * h];
    for y in 0..h {
        for x in 0..w {
            out[y * w + x] = (-r..=r)
                .map(|k| weight(k) * tmp[at(y as isize + k, h) * w + x])
                .sum();
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;

    /// The core's triangle filter has exact integer weights: it differs from the real-valued
    /// filter only by its final rounding, at most half an LSB.
    #[test]
    fn triangle_matches_float_within_rounding() {
        let mut rng = Rng::new(5);
        for &(w, h, r) in &[
            (37usize, 23usize, 1usize),
            (40, 31, 4),
            (3, 2, 4),
            (1, 9, 2),
        ] {
            let src: Vec<u16> = (0..w * h).map(|_| rng.below(65536) as u16).collect();
            let view = tod_core::ImageView::new(&src, w, h).unwrap();
            let mut tmp = vec![0u32; tod_core::triangle::scratch_len(w, r)];
            let mut dst = vec![0u16; w * h];
            tod_core::triangle::smooth(view, r, &mut tmp, &mut dst).unwrap();
            let f = triangle(
                &src.iter().map(|&v| f64::from(v)).collect::<Vec<_>>(),
                w,
                h,
                r,
            );
            let max = dst
                .iter()
                .zip(&f)
                .map(|(&q, &x)| (f64::from(q) - x).abs())
                .fold(0.0, f64::max);
            assert!(max <= 0.5 + 1e-9, "{w}x{h} r={r}: max error {max}");
        }
    }

    /// Error of the core's Q0.16 LUV against this reference over every 8-bit colour.
    #[test]
    fn luv_matches_float_over_all_colours() {
        let mut max_err = [0f64; 3];
        let mut sum_err = [0f64; 3];
        for r in 0..=255u8 {
            for g in 0..=255u8 {
                for b in 0..=255u8 {
                    let (lq, uq, vq) = tod_core::channels::luv::rgb_to_luv([r, g, b]);
                    let (lf, uf, vf) = rgb_to_luv(
                        f64::from(r) / 255.0,
                        f64::from(g) / 255.0,
                        f64::from(b) / 255.0,
                    );
                    for (k, (q, f)) in [(lq, lf), (uq, uf), (vq, vf)].into_iter().enumerate() {
                        let want = (f * 65536.0).clamp(0.0, 65535.0);
                        let e = (f64::from(q) - want).abs();
                        max_err[k] = max_err[k].max(e);
                        sum_err[k] += e;
                    }
                }
            }
        }
        let n = f64::from(1u32 << 24);
        let mean = sum_err.map(|s| s / n);
        // Bounds are the measured values rounded up (see docs/fixed-point.md).
        assert!(
            max_err.iter().all(|&e| e <= 0.8),
            "max error {max_err:?} LSB, mean {mean:?}"
        );
        assert!(mean.iter().all(|&e| e <= 0.26), "mean error {mean:?} LSB");
        eprintln!("LUV Q0.16 vs f64: max {max_err:?} LSB, mean {mean:?} LSB");
    }
}
