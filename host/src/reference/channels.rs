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

/// Gradient magnitude and orientation (mod π, radians) of three colour planes (values in
/// [0, 1]): central differences, one-sided at the border; per pixel the plane with the
/// largest magnitude (first on ties).
pub fn magnitude_orientation(planes: [&[f64]; 3], w: usize, h: usize) -> (Vec<f64>, Vec<f64>) {
    let mut mag = vec![0.0; w * h];
    let mut ori = vec![0.0; w * h];
    let d = |a: f64, b: f64, one_sided: bool| if one_sided { b - a } else { (b - a) / 2.0 };
    for y in 0..h {
        for x in 0..w {
            let mut best = (0.0f64, 0.0f64, 0.0f64);
            for p in planes {
                let gx = if w > 1 {
                    let (a, b) = (x.saturating_sub(1), (x + 1).min(w - 1));
                    d(p[y * w + a], p[y * w + b], x == 0 || x == w - 1)
                } else {
                    0.0
                };
                let gy = if h > 1 {
                    let (a, b) = (y.saturating_sub(1), (y + 1).min(h - 1));
                    d(p[a * w + x], p[b * w + x], y == 0 || y == h - 1)
                } else {
                    0.0
                };
                let m2 = gx * gx + gy * gy;
                if m2 > best.0 {
                    best = (m2, gx, gy);
                }
            }
            mag[y * w + x] = best.0.sqrt();
            let mut o = best.2.atan2(best.1);
            if o < 0.0 {
                o += std::f64::consts::PI;
            }
            if o >= std::f64::consts::PI {
                o -= std::f64::consts::PI;
            }
            ori[y * w + x] = o;
        }
    }
    (mag, ori)
}

/// `M / (triangle(M, 4) + 0.01)`.
pub fn normalise(mag: &[f64], w: usize, h: usize) -> Vec<f64> {
    let s = triangle(mag, w, h, 4);
    mag.iter().zip(&s).map(|(m, s)| m / (s + 0.01)).collect()
}

/// Four orientation histograms of `bin` x `bin` cells: soft (linear) in angle between the
/// two nearest bins of width π/4, wrapping at π; hard in space; divided by `bin²`.
pub fn histogram(mag: &[f64], ori: &[f64], w: usize, h: usize, bin: usize) -> Vec<Vec<f64>> {
    let (wb, hb) = (w / bin, h / bin);
    let mut out = vec![vec![0.0; wb * hb]; 4];
    for y in 0..hb * bin {
        for x in 0..wb * bin {
            let pos = ori[y * w + x] / std::f64::consts::PI * 4.0;
            let b0 = (pos.floor() as usize).min(3);
            let frac = pos - b0 as f64;
            let m = mag[y * w + x] / (bin * bin) as f64;
            let cell = (y / bin) * wb + x / bin;
            out[b0][cell] += m * (1.0 - frac);
            out[(b0 + 1) % 4][cell] += m * frac;
        }
    }
    out
}

/// 2x2 area average (odd last row or column dropped).
pub fn half(src: &[f64], w: usize, h: usize) -> Vec<f64> {
    let (w2, h2) = (w / 2, h / 2);
    let mut out = vec![0.0; w2 * h2];
    for y in 0..h2 {
        for x in 0..w2 {
            let at = |dx: usize, dy: usize| src[(2 * y + dy) * w + 2 * x + dx];
            out[y * w2 + x] = (at(0, 0) + at(1, 0) + at(0, 1) + at(1, 1)) / 4.0;
        }
    }
    out
}

/// The 13 channels of an 8-bit RGB frame (row-major `[r, g, b]`), in real units, as
/// `(reg, sim)`, each a list of 13 planes of `(w/2) x (h/2)`; order and meaning as in
/// `tod_core::channels`.
pub fn channels(rgb: &[[u8; 3]], w: usize, h: usize) -> (Vec<Vec<f64>>, Vec<Vec<f64>>) {
    let (w2, h2) = (w / 2, h / 2);
    let mut luv = [vec![0.0; w * h], vec![0.0; w * h], vec![0.0; w * h]];
    for (i, px) in rgb.iter().enumerate() {
        let [r, g, b] = px.map(|c| f64::from(c) / 255.0);
        let (l, u, v) = rgb_to_luv(r, g, b);
        luv[0][i] = l;
        luv[1][i] = u;
        luv[2][i] = v;
    }
    let mut chns: Vec<Vec<f64>> = luv.iter().map(|p| half(p, w, h)).collect();
    let (m1, o1) = magnitude_orientation([&luv[0], &luv[1], &luv[2]], w, h);
    let m1 = normalise(&m1, w, h);
    chns.push(half(&m1, w, h));
    chns.extend(histogram(&m1, &o1, w, h, 2));
    let (m2, o2) = magnitude_orientation([&chns[0], &chns[1], &chns[2]], w2, h2);
    let m2 = normalise(&m2, w2, h2);
    chns.push(m2.clone());
    chns.extend(histogram(&m2, &o2, w2, h2, 1));
    let reg = chns.iter().map(|c| triangle(c, w2, h2, 1)).collect();
    let sim = chns.iter().map(|c| triangle(c, w2, h2, 4)).collect();
    (reg, sim)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;

    /// A random test image: smooth ramps and blobs plus noise, as three Q0.16 planes.
    fn test_planes(w: usize, h: usize, seed: u64) -> [Vec<u16>; 3] {
        let mut rng = Rng::new(seed);
        std::array::from_fn(|_| {
            let (fx, fy, ph) = (
                rng.uniform(0.02, 0.4),
                rng.uniform(0.02, 0.4),
                rng.uniform(0.0, 6.0),
            );
            (0..w * h)
                .map(|i| {
                    let (x, y) = ((i % w) as f64, (i / w) as f64);
                    let v = 0.5 + 0.3 * (fx * x + ph).sin() * (fy * y).cos() + 0.05 * rng.normal();
                    (v.clamp(0.0, 0.9999) * 65536.0) as u16
                })
                .collect()
        })
    }

    /// Gradient stage against the float reference on the same Q0.16 input: magnitude within
    /// half an LSB of Q1.15, orientation within 1.5 units of π/65536 wherever the gradient is not tiny,
    /// normalised magnitude and histograms within the bounds measured (docs/fixed-point.md).
    #[test]
    fn gradient_stage_matches_float() {
        use tod_core::channels::gradient as g;
        let (w, h) = (67, 45);
        let planes = test_planes(w, h, 11);
        let views = [0, 1, 2].map(|k| tod_core::ImageView::new(&planes[k], w, h).unwrap());
        let (mut m, mut o) = (vec![0u16; w * h], vec![0u16; w * h]);
        g::magnitude_orientation(views, &mut m, &mut o).unwrap();
        let pf: Vec<Vec<f64>> = planes
            .iter()
            .map(|p| p.iter().map(|&v| f64::from(v) / 65536.0).collect())
            .collect();
        let (mf, of) = magnitude_orientation([&pf[0], &pf[1], &pf[2]], w, h);
        let mut max_m = 0f64;
        let mut max_o = 0f64;
        for i in 0..w * h {
            max_m = max_m.max((f64::from(m[i]) - mf[i] * 32768.0).abs());
            if mf[i] > 1e-3 {
                let d = (f64::from(o[i]) - of[i] / std::f64::consts::PI * 65536.0).abs();
                max_o = max_o.max(d.min(65536.0 - d));
            }
        }
        assert!(max_m <= 0.5 + 1e-9, "magnitude error {max_m} LSB");
        assert!(max_o <= 1.5, "orientation error {max_o} units");

        let mut tmp = vec![0u32; tod_core::triangle::scratch_len(w, 4)];
        let mut s = vec![0u16; w * h];
        tod_core::triangle::smooth(
            tod_core::ImageView::new(&m, w, h).unwrap(),
            4,
            &mut tmp,
            &mut s,
        )
        .unwrap();
        let mut n = m.clone();
        g::normalise(&mut n, &s).unwrap();
        let nf = normalise(&mf, w, h);
        let max_n = n
            .iter()
            .zip(&nf)
            .map(|(&q, &f)| (f64::from(q) - f * 2048.0).abs())
            .fold(0.0, f64::max);
        assert!(
            max_n <= 1.5,
            "normalised magnitude error {max_n} LSB of Q5.11"
        );

        for bin in [1usize, 2] {
            let mut hist = vec![0u16; 4 * (w / bin) * (h / bin)];
            g::histogram(
                tod_core::ImageView::new(&n, w, h).unwrap(),
                tod_core::ImageView::new(&o, w, h).unwrap(),
                bin,
                &mut hist,
            )
            .unwrap();
            let hf = histogram(&nf, &of, w, h, bin);
            let plane = (w / bin) * (h / bin);
            let max_h = (0..4 * plane)
                .map(|i| (f64::from(hist[i]) - hf[i / plane][i % plane] * 2048.0).abs())
                .fold(0.0, f64::max);
            assert!(
                max_h <= 1.5,
                "histogram (bin {bin}) error {max_h} LSB of Q5.11"
            );
            eprintln!("gradient stage: |M| {max_m:.2} LSB, O {max_o:.2} units, Mn {max_n:.2} LSB, H(bin {bin}) {max_h:.2} LSB");
        }
    }

    /// A test frame: a road-like scene of ramps, a bright box and noise.
    fn test_frame(w: usize, h: usize, seed: u64) -> Vec<[u8; 3]> {
        let mut rng = Rng::new(seed);
        (0..w * h)
            .map(|i| {
                let (x, y) = (i % w, i / w);
                let base = 60.0 + 80.0 * y as f64 / h as f64;
                let in_box = (w / 3..w / 2).contains(&x) && (h / 2..3 * h / 4).contains(&y);
                let v = if in_box { base + 60.0 } else { base } + 6.0 * rng.normal();
                let c = |k: f64| (v * k).clamp(0.0, 255.0) as u8;
                [c(1.0), c(0.95), c(0.9 + 0.1 * (x as f64 / w as f64))]
            })
            .collect()
    }

    /// All 13 channels, fixed point from RGB against f64 from RGB: the accumulated error of
    /// the whole channel chain, per channel in LSB of its format (docs/fixed-point.md). Bounds
    /// are the measured values rounded up: max 11.8 LSB, mean ≤ 0.57 LSB per channel, 2.4 %
    /// (reg) and 0.5 % (sim) of values more than 1 LSB off.
    #[test]
    fn channels_match_float() {
        let (w, h) = (96, 64);
        let rgb = test_frame(w, h, 3);
        let mut scratch = vec![0u8; tod_core::channels::scratch_len(w, h)];
        let view = tod_core::ImageView::new(&rgb, w, h).unwrap();
        let c = tod_core::channels::compute(view, &mut scratch).unwrap();
        let (reg, sim) = channels(&rgb, w, h);
        let mut worst = [0f64; 2];
        let mut over = [0usize; 2];
        let mut total = 0usize;
        for k in 0..tod_core::channels::CHANNELS {
            let scale = if k < 3 { 65536.0 } else { 2048.0 };
            let pairs = [
                (c.reg_plane(k).unwrap(), &reg[k]),
                (c.sim_plane(k).unwrap(), &sim[k]),
            ];
            for (copy, (fixed, float)) in pairs.into_iter().enumerate() {
                let errs: Vec<f64> = fixed
                    .iter()
                    .zip(float)
                    .map(|(&q, &f)| (f64::from(q) - f * scale).abs())
                    .collect();
                let max = errs.iter().copied().fold(0.0, f64::max);
                let mean = errs.iter().sum::<f64>() / errs.len() as f64;
                let n_over = errs.iter().filter(|&&e| e > 1.0).count();
                let name = ["reg", "sim"][copy];
                eprintln!(
                    "channel {k:2} {name}: max {max:.2} LSB, mean {mean:.3}, >1 LSB {n_over}"
                );
                assert!(max <= 12.0, "channel {k} {name}: max error {max} LSB");
                assert!(mean <= 0.6, "channel {k} {name}: mean error {mean} LSB");
                worst[copy] = worst[copy].max(max);
                over[copy] += n_over;
                if copy == 0 {
                    total += errs.len();
                }
            }
        }
        eprintln!(
            "channels: max error reg {:.2} LSB, sim {:.2} LSB; over 1 LSB: {over:?} of {total}",
            worst[0], worst[1]
        );
        // Pixels off by more than 1 LSB: where two colour planes have almost the same gradient
        // magnitude (the arg-max flips) or the gradient is a few LSB (its angle is ill-defined).
        assert!(
            over[0] * 100 <= 3 * total,
            "reg: {} of {total} over 1 LSB",
            over[0]
        );
        assert!(
            over[1] * 100 <= total,
            "sim: {} of {total} over 1 LSB",
            over[1]
        );
    }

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
