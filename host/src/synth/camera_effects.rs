//! Sensor and lens effects applied to a rendered frame: slight blur (optics, demosaicing),
//! exposure and white-balance changes, vignetting and signal-dependent sensor noise, then
//! quantisation to 8-bit RGB.
//!
//! Takes the linear-in-display-space float image (0..1 nominal); gives the 8-bit image. Noise
//! comes from a per-pixel hash of the frame seed, so it is identical on every thread.

use super::config::EffectsConfig;
use super::noise::hash2;
use crate::rng::Rng;

/// Per-frame draws of the effects.
#[derive(Clone, Copy, Debug)]
pub struct Exposure {
    /// Gain per channel (exposure times white balance).
    pub gain: [f32; 3],
    /// Noise seed.
    pub seed: u32,
}

impl Exposure {
    /// Draws a frame's exposure and white balance.
    pub fn draw(cfg: &EffectsConfig, rng: &mut Rng) -> Self {
        let ev = (rng.normal() * cfg.exposure_jitter_stops).clamp(
            -3.0 * cfg.exposure_jitter_stops,
            3.0 * cfg.exposure_jitter_stops,
        );
        let g = 2f64.powf(ev);
        let mut gain = [0.0f32; 3];
        for c in &mut gain {
            *c = (g * (1.0 + rng.normal() * cfg.white_balance_jitter).clamp(0.7, 1.3)) as f32;
        }
        for (c, cast) in gain.iter_mut().zip(cfg.colour_cast) {
            *c *= cast as f32;
        }
        Self {
            gain,
            seed: rng.next_u64() as u32,
        }
    }
}

/// Applies blur, exposure, vignetting and noise to `img` (RGB f32, row-major, `w` x `h`) and
/// returns 8-bit RGB bytes.
pub fn apply(
    img: &mut [[f32; 3]],
    w: usize,
    h: usize,
    cfg: &EffectsConfig,
    exp: &Exposure,
) -> Vec<u8> {
    let b = (cfg.blur * 0.25) as f32;
    if b > 0.0 && w >= 3 && h >= 3 {
        let c = 1.0 - 2.0 * b;
        let mut row = vec![[0.0f32; 3]; w];
        for y in 0..h {
            let line = &mut img[y * w..(y + 1) * w];
            row.copy_from_slice(line);
            for x in 1..w - 1 {
                for k in 0..3 {
                    line[x][k] = b * (row[x - 1][k] + row[x + 1][k]) + c * row[x][k];
                }
            }
        }
        let mut prev = img[0..w].to_vec();
        for y in 1..h - 1 {
            let (above, rest) = img.split_at_mut(y * w);
            let _ = above;
            let (cur, below) = rest.split_at_mut(w);
            for x in 0..w {
                let keep = cur[x];
                for k in 0..3 {
                    cur[x][k] = b * (prev[x][k] + below[x][k]) + c * keep[k];
                }
                prev[x] = keep;
            }
        }
    }
    let mut out = vec![0u8; w * h * 3];
    let cx = w as f32 * 0.5;
    let cy = h as f32 * 0.5;
    let inv_r2 = 1.0 / (cx * cx + cy * cy);
    let vig = cfg.vignetting as f32;
    let nd = cfg.noise_dark as f32;
    let ns = cfg.noise_signal as f32;
    let sat = cfg.saturation as f32;
    let black = cfg.black_level as f32;
    for y in 0..h {
        let dy = y as f32 + 0.5 - cy;
        for x in 0..w {
            let dx = x as f32 + 0.5 - cx;
            let r2 = (dx * dx + dy * dy) * inv_r2;
            let v = 1.0 - vig * r2 * (1.0 - 0.3 * r2);
            let mut p = img[y * w + x];
            let luma = 0.3 * p[0] + 0.55 * p[1] + 0.15 * p[2];
            for c in &mut p {
                *c = black + (luma + (*c - luma) * sat) * (1.0 - black);
            }
            let hsh = hash2(x as i32, y as i32, exp.seed);
            for k in 0..3 {
                let s = (p[k] * exp.gain[k] * v).max(0.0);
                // Two 8-bit uniforms per channel give a triangular deviate of unit variance.
                let bits = hsh.rotate_left(k as u32 * 11);
                let u = ((bits & 0xFF) as f32 + ((bits >> 8) & 0xFF) as f32) * (1.0 / 255.0) - 1.0;
                let n = u * 2.449 * (nd + ns * s.sqrt()) * if k == 1 { 0.8 } else { 1.0 };
                let q = ((s + n) * 255.0 + 0.5).clamp(0.0, 255.0);
                out[(y * w + x) * 3 + k] = q as u8;
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn flat_grey_stays_grey_on_average() {
        let cfg = EffectsConfig::default();
        let exp = Exposure {
            gain: [1.0; 3],
            seed: 9,
        };
        let (w, h) = (64, 32);
        let mut img = vec![[0.5f32; 3]; w * h];
        let out = apply(&mut img, w, h, &cfg, &exp);
        let centre: f64 = (8..24)
            .flat_map(|y| (24..40).map(move |x| (y, x)))
            .map(|(y, x)| f64::from(out[(y * w + x) * 3]))
            .sum::<f64>()
            / 256.0;
        assert!((centre - 127.5).abs() < 4.0, "{centre}");
        // Corners are darker (vignetting), and the noise is not zero.
        assert!(out[0] < out[(16 * w + 32) * 3] + 5);
        assert!(out.chunks(3).any(|p| p[0] != out[(16 * w + 32) * 3]));
    }
}
