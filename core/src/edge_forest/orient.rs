//! Edge orientation from the edge map (spec §2.4): the second derivatives of
//! `triangle(E, 4)` give `O = atan(Oyy · sign(−Oxy) / Oxx) mod π`, the direction of the
//! edge's normal.
//!
//! Input: edge map `E`, **u16 Q0.16**. Output: orientation, **u16 in units of π/65536** in
//! [0, π), as [`crate::channels::gradient::orientation`] (whose table arctangent this reuses).
//! Derivatives are central differences, one-sided at the border (MATLAB's `gradient`), kept
//! as exact integers scaled by 2 per derivative so that no division rounds; the ratio, and so
//! the angle, is unchanged. The reference's `+ 1e-5` guard against a zero `Oxx` is not needed:
//! the integer arctangent of (0, y) is π/2, the float limit.

use crate::arena::{bytes_for, Arena};
use crate::channels::gradient::orientation as angle;
use crate::{triangle, Error, ImageView};

/// Radius of the smoothing before differentiation (spec: triangle(E, 4)).
pub const SMOOTH_RADIUS: usize = 4;

/// Scratch bytes [`orientation`] needs for a `width` x `height` map.
pub const fn scratch_len(width: usize, height: usize) -> usize {
    bytes_for::<u16>(width * height)
        + 2 * bytes_for::<i32>(width * height)
        + bytes_for::<u32>(triangle::scratch_len(width, SMOOTH_RADIUS))
}

/// Twice the derivative of a line sampled by `at(i)`, `n` long, at `i`: `v[i+1] − v[i−1]`
/// inside, `2 (v[1] − v[0])` at the ends (0 for a single sample).
#[inline]
fn d2(at: impl Fn(usize) -> i32, i: usize, n: usize) -> i32 {
    if n < 2 {
        0
    } else if i == 0 {
        2 * (at(1) - at(0))
    } else if i == n - 1 {
        2 * (at(n - 1) - at(n - 2))
    } else {
        at(i + 1) - at(i - 1)
    }
}

/// Orientation of the edges of `edges` (Q0.16) into `out` (tightly packed, π/65536 units).
pub fn orientation(
    edges: ImageView<'_, u16>,
    scratch: &mut [u8],
    out: &mut [u16],
) -> Result<(), Error> {
    let (w, h) = (edges.width(), edges.height());
    let n = w * h;
    if out.len() < n {
        return Err(Error::BufferTooSmall {
            needed: n,
            got: out.len(),
        });
    }
    let mut arena = Arena::new(scratch);
    let s: &mut [u16] = arena.take(n)?;
    let ox: &mut [i32] = arena.take(n)?;
    let oy: &mut [i32] = arena.take(n)?;
    let tmp: &mut [u32] = arena.take(triangle::scratch_len(w, SMOOTH_RADIUS))?;
    triangle::smooth(edges, SMOOTH_RADIUS, tmp, s)?;
    let sv = |i: usize| s.get(i).map_or(0, |&v| i32::from(v));
    for y in 0..h {
        for x in 0..w {
            ox[y * w + x] = d2(|i| sv(y * w + i), x, w);
            oy[y * w + x] = d2(|i| sv(i * w + x), y, h);
        }
    }
    let (ox, oy) = (&*ox, &*oy);
    let gx = |p: &[i32], y: usize, x: usize| d2(|i| p.get(y * w + i).map_or(0, |&v| v), x, w);
    let gy = |p: &[i32], y: usize, x: usize| d2(|i| p.get(i * w + x).map_or(0, |&v| v), y, h);
    for y in 0..h {
        for x in 0..w {
            let oxx = gx(ox, y, x);
            let oxy = gx(oy, y, x);
            let oyy = gy(oy, y, x);
            out[y * w + x] = angle(oxx, oyy * -oxy.signum());
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn straight_edges_give_their_normal() {
        // A vertical ridge (edge along y): normal along x, angle 0. A diagonal ridge along
        // x = y: normal (1, −1), angle 3π/4. A horizontal ridge has Oxy = 0 exactly, so the
        // reference formula's sign(−Oxy) makes it 0 too (a quirk kept for fidelity).
        let (w, h) = (21usize, 21usize);
        let ridge = |d: i32| (40000 - 6000 * (d - 10).abs()).max(0) as u16;
        let mut v = [0u16; 21 * 21];
        let mut hz = [0u16; 21 * 21];
        let mut dg = [0u16; 21 * 21];
        for y in 0..h {
            for x in 0..w {
                v[y * w + x] = ridge(x as i32);
                hz[y * w + x] = ridge(y as i32);
                dg[y * w + x] = ridge(x as i32 - y as i32 + 10);
            }
        }
        let mut scratch = [0u8; 8192];
        let mut o = [0u16; 21 * 21];
        let mut at_centre = |img: &[u16]| {
            orientation(ImageView::new(img, w, h).unwrap(), &mut scratch, &mut o).unwrap();
            o[10 * w + 10]
        };
        assert_eq!(at_centre(&v), 0);
        assert_eq!(at_centre(&hz), 0);
        assert!(at_centre(&dg).abs_diff(49152) <= 2);
        assert!(orientation(
            ImageView::new(&v, w, h).unwrap(),
            &mut scratch[..100],
            &mut o
        )
        .is_err());
    }
}
