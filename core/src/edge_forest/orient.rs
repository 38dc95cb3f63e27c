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
    if w == 0 || h == 0 {
        return Ok(());
    }
    // The same derivatives as [`d2`] pixel by pixel (`tests::d2`), a row at a time: Ox along each row
    // (then Oxx in its place), Oy from the two neighbouring rows.
    for (sr, oxr) in s.chunks_exact(w).zip(ox.chunks_exact_mut(w)) {
        for (o, &v) in oxr.iter_mut().zip(sr) {
            *o = i32::from(v);
        }
        along_in_place(oxr);
        along_in_place(oxr);
    }
    for (y, oyr) in oy.chunks_exact_mut(w).enumerate() {
        let (prev, next, scale) = neighbour_rows(y, h);
        let (a, b) = (s.get(prev * w..prev * w + w), s.get(next * w..next * w + w));
        if let (Some(a), Some(b)) = (a, b) {
            for ((o, &p), &q) in oyr.iter_mut().zip(a).zip(b) {
                *o = scale * (i32::from(q) - i32::from(p));
            }
        }
    }
    let (oxx, oy) = (&*ox, &*oy);
    let row = |p, y| tail(p, y * w, w);
    for (y, out_row) in out.chunks_exact_mut(w).enumerate().take(h) {
        let (prev, next, scale) = neighbour_rows(y, h);
        let (xx, oyr, oyp, oyn) = (row(oxx, y), row(oy, y), row(oy, prev), row(oy, next));
        // Oyy at x from Oy's neighbouring rows; Oxy from Oy's row.
        let pixel = |x: usize, oxy: i32| {
            let at = |r: &[i32]| r.get(x).copied().unwrap_or(0);
            angle(at(xx), scale * (at(oyn) - at(oyp)) * -oxy.signum())
        };
        let at = |x: usize| oyr.get(x).copied().unwrap_or(0);
        if w < 2 {
            if let Some(o) = out_row.first_mut() {
                *o = pixel(0, 0);
            }
            continue;
        }
        if let Some(o) = out_row.first_mut() {
            *o = pixel(0, 2 * (at(1) - at(0)));
        }
        if let Some(o) = out_row.last_mut() {
            *o = pixel(w - 1, 2 * (at(w - 1) - at(w - 2)));
        }
        let from = |r, k| tail(r, k, w);
        let inner = out_row.get_mut(1..w - 1).unwrap_or(&mut []).iter_mut();
        let columns = inner.zip(from(xx, 1)).zip(oyr).zip(from(oyr, 2));
        for ((((o, &oxx), &l), &r), (&p, &n)) in columns.zip(from(oyp, 1).iter().zip(from(oyn, 1)))
        {
            *o = angle(oxx, scale * (n - p) * -(r - l).signum());
        }
    }
    Ok(())
}

/// `len` elements of `p` from `at` (fewer at the end, empty if none).
fn tail(p: &[i32], at: usize, len: usize) -> &[i32] {
    let p = p.get(at..).unwrap_or(&[]);
    p.get(..len).unwrap_or(p)
}

/// Replaces a row by twice its derivative (as `tests::d2` at every position).
fn along_in_place(row: &mut [i32]) {
    let n = row.len();
    if n < 2 {
        row.fill(0);
        return;
    }
    let (first, last) = (2 * (row[1] - row[0]), 2 * (row[n - 1] - row[n - 2]));
    let mut prev = row[0];
    for x in 1..n - 1 {
        let here = row[x];
        row[x] = row[x + 1] - prev;
        prev = here;
    }
    row[0] = first;
    row[n - 1] = last;
}

/// The rows whose difference is twice the vertical derivative at row `y` of `h`, and the
/// factor: (y − 1, y + 1, 1) inside, the one-sided pair doubled at the ends, a zero factor
/// for a single row (as `tests::d2`).
fn neighbour_rows(y: usize, h: usize) -> (usize, usize, i32) {
    if h < 2 {
        (y, y, 0)
    } else if y == 0 {
        (0, 1, 2)
    } else if y == h - 1 {
        (h - 2, h - 1, 2)
    } else {
        (y - 1, y + 1, 1)
    }
}

#[cfg(test)]
mod tests {
    extern crate std;
    use super::*;
    use std::{vec, vec::Vec};

    /// Twice the derivative of a line sampled by `at(i)`, `n` long, at `i`: `v[i+1] − v[i−1]`
    /// inside, `2 (v[1] − v[0])` at the ends (0 for a single sample).
    #[inline]
    pub(super) fn d2(at: impl Fn(usize) -> i32, i: usize, n: usize) -> i32 {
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

    /// The orientation pixel by pixel from [`d2`] (the formulation the row passes replace).
    fn per_pixel(edges: &[u16], w: usize, h: usize, out: &mut [u16]) {
        let mut s = [0u16; 40 * 40];
        let mut tmp = [0u32; 9 * 40];
        triangle::smooth(
            ImageView::new(edges, w, h).unwrap(),
            SMOOTH_RADIUS,
            &mut tmp,
            &mut s,
        )
        .unwrap();
        let sv = |i: usize| i32::from(s[i]);
        let (mut ox, mut oy) = ([0i32; 40 * 40], [0i32; 40 * 40]);
        for y in 0..h {
            for x in 0..w {
                ox[y * w + x] = d2(|i| sv(y * w + i), x, w);
                oy[y * w + x] = d2(|i| sv(i * w + x), y, h);
            }
        }
        for y in 0..h {
            for x in 0..w {
                let oxx = d2(|i| ox[y * w + i], x, w);
                let oxy = d2(|i| oy[y * w + i], x, w);
                let oyy = d2(|i| oy[i * w + x], y, h);
                out[y * w + x] = angle(oxx, oyy * -oxy.signum());
            }
        }
    }

    #[test]
    fn row_passes_match_the_per_pixel_derivatives() {
        let mut seed = 99u32;
        for (w, h) in [
            (1, 1),
            (1, 7),
            (9, 1),
            (2, 2),
            (3, 5),
            (17, 13),
            (40, 31),
            (6, 40),
        ] {
            let edges: Vec<u16> = (0..w * h)
                .map(|i| {
                    seed = seed.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
                    let ridge = if (i % w + i / w) % 9 < 2 { 50_000 } else { 0 };
                    ridge + (seed >> 20) as u16
                })
                .collect();
            let (mut want, mut got) = ([0u16; 40 * 40], [0u16; 40 * 40]);
            per_pixel(&edges, w, h, &mut want);
            let mut scratch = vec![0u8; scratch_len(w, h)];
            orientation(
                ImageView::new(&edges, w, h).unwrap(),
                &mut scratch,
                &mut got,
            )
            .unwrap();
            assert_eq!(got[..w * h], want[..w * h], "{w}x{h}");
        }
    }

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
