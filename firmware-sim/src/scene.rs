//! A procedural road frame for cameras that have no stored frame (the aarch64 build's full
//! 2048 x 1024 frame would be 6 MB as a file).
//!
//! Gives RGB `[u8; 3]` pixels, integer arithmetic only, so every target draws the same bytes:
//! a sky gradient above the horizon (row 400 of 1024, scaled), grass with noise beside a road
//! that narrows to the vanishing point, asphalt with per-pixel noise, a dashed centre line and
//! a few small dark and light boxes on the road 20–60 m ahead (the kind of obstacle the
//! detector is for).

#![forbid(unsafe_code)]

/// Deterministic 32-bit hash of a pixel position and seed (integer noise).
pub const fn noise(x: u32, y: u32, seed: u32) -> u32 {
    let mut h =
        x.wrapping_mul(0x9E37_79B1) ^ y.wrapping_mul(0x85EB_CA77) ^ seed.wrapping_mul(0xC2B2_AE3D);
    h ^= h >> 15;
    h = h.wrapping_mul(0x2C1B_3C6D);
    h ^= h >> 12;
    h = h.wrapping_mul(0x297A_2D39);
    h ^ (h >> 15)
}

/// Draws the scene into `out` (at least `width · height` pixels; extra pixels untouched).
/// Returns false (and draws nothing) when `out` is too short.
pub fn draw(width: usize, height: usize, seed: u32, out: &mut [[u8; 3]]) -> bool {
    let Some(n) = width.checked_mul(height) else {
        return false;
    };
    if out.len() < n || width == 0 || height == 0 {
        return false;
    }
    let (w, h) = (width as i64, height as i64);
    let horizon = 400 * h / 1024;
    let cx = w / 2;
    // Obstacles: (lateral offset as a fraction of the road half-width /16, distance row /1024,
    // size px at 2048, colour).
    let obstacles: [(i64, i64, i64, [u8; 3]); 4] = [
        (-5, 470, 14, [40, 36, 30]),
        (4, 520, 22, [150, 140, 120]),
        (-9, 600, 30, [70, 30, 20]),
        (8, 445, 10, [200, 200, 190]),
    ];
    for y in 0..h {
        for x in 0..w {
            let z = noise(x as u32, y as u32, seed);
            let jitter = (z & 15) as i64 - 8;
            let px = if y < horizon {
                let t = 255 * y / horizon.max(1);
                let b = (230 - t / 4 + jitter / 2).clamp(0, 255);
                [(120 + t / 4) as u8, (160 + t / 6) as u8, b as u8]
            } else {
                let dy = y - horizon; // rows below the horizon
                let half = dy * w / (h - horizon).max(1) * 6 / 10; // road half-width, px
                let dx = x - cx;
                if dx.abs() <= half {
                    let grey = (110 + jitter).clamp(0, 255) as u8;
                    // Dashed centre line: width grows with dy, dashes by 1/dy (distance).
                    let line = (dy / 48).max(1);
                    let dash = (8192 / (dy + 8)) % 4 < 2;
                    if dx.abs() <= line && dash {
                        [225, 225, 215]
                    } else {
                        [grey, grey, (i64::from(grey) + 4).min(255) as u8]
                    }
                } else {
                    let g = (90 + 2 * jitter).clamp(0, 255) as u8;
                    [g / 2, g, g / 3]
                }
            };
            out[(y * w + x) as usize] = px;
        }
    }
    for (lat, row1024, size2048, colour) in obstacles {
        let bottom = row1024 * h / 1024;
        let dy = bottom - horizon;
        let half = dy * w / (h - horizon).max(1) * 6 / 10;
        let s = (size2048 * w / 2048).max(2);
        let x0 = cx + lat * half / 16 - s / 2;
        for y in (bottom - s).max(0)..bottom.min(h) {
            for x in x0.max(0)..(x0 + s).min(w) {
                out[(y * w + x) as usize] = colour;
            }
        }
    }
    true
}
