//! Gradient magnitude, orientation, normalisation and orientation histograms (spec §2.2,
//! step 3), in integers.
//!
//! Formats:
//! - input: colour planes in **u16 Q0.16** (the [`super::luv`] output, or its half-resolution
//!   copy);
//! - gradient magnitude `M`: **u16 Q1.15** (at most √2 for three Q0.16 planes, so it fits);
//! - orientation `O`: **u16 in units of π/65536**, angle mod π in [0, π);
//! - normalised magnitude `M / (triangle(M, 4) + 0.01)`: **u16 Q5.11** (the triangle's centre
//!   weight is 1/25, so the ratio stays below 25 and never saturates);
//! - orientation histograms: **u16 Q5.11**, 4 planes.
//!
//! Gradients are central differences, one-sided at the border (as the reference does); per
//! pixel the colour plane with the largest squared magnitude gives both `M` and `O` (first
//! plane on ties). The magnitude is an exact integer square root; the orientation comes from a
//! 1025-entry arctangent table over [0, 1] built at build time, with octant reduction and
//! linear interpolation. Histograms bin the orientation softly (linearly between the two
//! nearest of 4 bins, wrapping at π) and space hard (`bin` x `bin` cells), each divided by
//! `bin²`.

use super::tables::ATAN_TABLE;
use crate::{Error, ImageView};

/// Number of orientation bins (spec §2.1: 4 orientations).
pub const ORIENTATIONS: usize = 4;
/// The normalisation constant 0.01 in Q1.15 (rounded).
const NORM_CONST_Q15: u32 = 328;

/// Integer square root: the largest `r` with `r² ≤ n`.
///
/// A table of √ over the top 9-10 bits gives an estimate within about 2⁻⁸ (relative); one
/// Newton step from any positive estimate lands at or above the root, and for the gradient's
/// range (below 2⁴⁰) within a few units of it; the last loop steps down to the exact root.
pub fn isqrt(n: u64) -> u64 {
    root(n)
}

/// [`isqrt`], inlined into the gradient loop.
#[inline(always)]
fn root(n: u64) -> u64 {
    if n < 2 {
        return n;
    }
    let bits = 64 - n.leading_zeros();
    // An even shift that leaves 9 or 10 bits: t in [256, 1024) (or n itself when small).
    let shift = bits.saturating_sub(9) & !1;
    let t = (n >> shift) as usize;
    let top = SQRT_TABLE.get(t).map_or(1 << 13, |&v| u64::from(v));
    // ⌈√(t + 1) · 2^(shift/2)⌉ or a little above; never 0.
    let x0 = ((top << (shift / 2)) + 255) >> 8;
    // floor((x + ⌊n / x⌋) / 2) ≥ ⌊√n⌋ for every x > 0 (AM-GM), so only steps down remain.
    let mut x = (x0 + n / x0) >> 1;
    while x.checked_mul(x).is_none_or(|s| s > n) {
        x -= 1;
    }
    x
}

/// `⌈√(t + 1) · 256⌉` for t in [0, 1024): the estimate table of [`isqrt`].
const SQRT_TABLE: [u16; 1024] = {
    let mut table = [0u16; 1024];
    let mut t = 0;
    while t < 1024 {
        let v = ((t as u64) + 1) << 16;
        let r = isqrt_bitwise(v);
        table[t] = if r * r < v { r + 1 } else { r } as u16;
        t += 1;
    }
    table
};

/// Integer square root, bit by bit (exact, slow): builds [`SQRT_TABLE`] and checks [`isqrt`].
const fn isqrt_bitwise(n: u64) -> u64 {
    if n < 2 {
        return n;
    }
    let mut rem = n;
    let mut root = 0u64;
    let mut bit = 1u64 << ((63 - n.leading_zeros()) & !1);
    while bit != 0 {
        if rem >= root + bit {
            rem -= root + bit;
            root = (root >> 1) + bit;
        } else {
            root >>= 1;
        }
        bit >>= 2;
    }
    root
}

/// The angle of (`dx`, `dy`) mod π, in units of π/65536, in [0, 65536).
pub fn orientation(dx: i32, dy: i32) -> u16 {
    angle(dx, dy)
}

/// [`orientation`], inlined into the gradient loop.
#[inline(always)]
fn angle(dx: i32, dy: i32) -> u16 {
    let (dx, dy) = if dy < 0 {
        (-i64::from(dx), -i64::from(dy))
    } else {
        (i64::from(dx), i64::from(dy))
    };
    let (ax, ay) = (dx.unsigned_abs(), dy.unsigned_abs());
    if ax == 0 && ay == 0 {
        return 0;
    }
    let (lo, hi) = if ay <= ax { (ay, ax) } else { (ax, ay) };
    // t = lo / hi in Q16, in [0, 1].
    let t = (lo << 16) / hi;
    let idx = (t >> 6) as usize;
    let frac = (t & 63) as u32;
    let a0 = ATAN_TABLE.get(idx).map_or(16384, |&v| u32::from(v));
    let a1 = ATAN_TABLE.get(idx + 1).map_or(a0, |&v| u32::from(v));
    // The table is increasing, so a1 ≥ a0.
    let a = a0 + (((a1 - a0) * frac + 32) >> 6);
    let first_quadrant = if ay <= ax { a } else { 32768 - a };
    let theta = if dx < 0 {
        65536 - first_quadrant
    } else {
        first_quadrant
    };
    (theta & 0xFFFF) as u16
}

/// The best plane's gradient of one pixel from the three planes' doubled differences
/// (`dx`, `dy`): magnitude (Q1.15) and orientation (π/65536). The plane with the largest
/// `dx² + dy²` wins, the first one on ties.
#[inline(always)]
fn pixel(d: [(i32, i32); 3]) -> (u16, u16) {
    let mut best = (0u64, 0i32, 0i32);
    for (dx, dy) in d {
        let m2 = (i64::from(dx) * i64::from(dx) + i64::from(dy) * i64::from(dy)) as u64;
        if m2 > best.0 {
            best = (m2, dx, dy);
        }
    }
    // M = sqrt(dx² + dy²) / 2 / 65536 in Q1.15 = sqrt(m2) / 4, rounded.
    let m = (root(best.0 * 4) + 4) >> 3;
    (m as u16, angle(best.1, best.2))
}

/// Gradient magnitude (Q1.15) and orientation (π/65536) of three colour planes of the same
/// size; `mag` and `orient` are tightly packed `width · height`.
pub fn magnitude_orientation(
    planes: [ImageView<'_, u16>; 3],
    mag: &mut [u16],
    orient: &mut [u16],
) -> Result<(), Error> {
    let (w, h) = (planes[0].width(), planes[0].height());
    for p in &planes[1..] {
        if (p.width(), p.height()) != (w, h) {
            return Err(Error::SizeMismatch {
                expected: (w, h),
                got: (p.width(), p.height()),
            });
        }
    }
    for out in [&*mag, &*orient] {
        if out.len() < w * h {
            return Err(Error::BufferTooSmall {
                needed: w * h,
                got: out.len(),
            });
        }
    }
    for y in 0..h {
        let (ya, yb) = (y.saturating_sub(1), (y + 1).min(h - 1));
        let mut rows = [[&[][..]; 3]; 3];
        for (r, p) in rows.iter_mut().zip(&planes) {
            let (Some(a), Some(c), Some(b)) = (p.row(ya), p.row(y), p.row(yb)) else {
                return Err(Error::EmptyImage);
            };
            *r = [a, c, b];
        }
        let o = y * w;
        row(&rows, y, h, &mut mag[o..o + w], &mut orient[o..o + w]);
    }
    Ok(())
}

/// Row `y` of [`magnitude_orientation`] for an image `h` rows high: `rows[k]` holds plane `k`'s
/// rows `y − 1`, `y` and `y + 1` (clamped to the image), each `mag.len()` long.
pub(crate) fn row(
    rows: &[[&[u16]; 3]; 3],
    y: usize,
    h: usize,
    mag: &mut [u16],
    orient: &mut [u16],
) {
    // The factor that doubles a one-sided vertical difference (0 for a single row, where
    // there is none).
    if h == 1 {
        gradient_row::<0>(rows, mag, orient);
    } else if y == 0 || y == h - 1 {
        gradient_row::<2>(rows, mag, orient);
    } else {
        gradient_row::<1>(rows, mag, orient);
    }
}

/// The `n` interior columns of one plane's rows (above, at, below): the rows above and below
/// at x, the row at x − 1 and at x + 1, each exactly `n` long.
#[inline(always)]
fn interior<'a>(rows: &[&'a [u16]; 3], n: usize) -> Option<[&'a [u16]; 4]> {
    let [a, c, b] = *rows;
    Some([a.get(1..=n)?, c.get(..n)?, c.get(2..n + 2)?, b.get(1..=n)?])
}

/// One output row of [`magnitude_orientation`]: `rows[k]` holds plane `k`'s rows above, at
/// and below (each `mag.len()` long), `SY` the vertical difference's factor (1 inside, 2 on
/// the first and last rows, 0 for a single row).
#[inline(always)]
fn gradient_row<const SY: i32>(rows: &[[&[u16]; 3]; 3], mag: &mut [u16], orient: &mut [u16]) {
    let w = mag.len().min(orient.len());
    if w == 0 {
        return;
    }
    // A border column: one-sided horizontal difference, doubled (none if w = 1).
    let border = |x: usize| -> (u16, u16) {
        let (xa, xb) = (x.saturating_sub(1), (x + 1).min(w - 1));
        let sx = if w == 1 { 0 } else { 2 };
        let at = |r: &[u16], i: usize| i32::from(r.get(i).copied().unwrap_or(0));
        pixel(rows.map(|[a, c, b]| (sx * (at(c, xb) - at(c, xa)), SY * (at(b, x) - at(a, x)))))
    };
    (mag[0], orient[0]) = border(0);
    if w == 1 {
        return;
    }
    (mag[w - 1], orient[w - 1]) = border(w - 1);
    // Interior columns: central differences, every slice exactly n long (no bounds checks).
    let n = w.saturating_sub(2);
    let (Some([a0, p0, n0, b0]), Some([a1, p1, n1, b1]), Some([a2, p2, n2, b2])) = (
        interior(&rows[0], n),
        interior(&rows[1], n),
        interior(&rows[2], n),
    ) else {
        return;
    };
    let (Some(mo), Some(oo)) = (mag.get_mut(1..=n), orient.get_mut(1..=n)) else {
        return;
    };
    let v = |s: &[u16], i: usize| i32::from(s[i]);
    for i in 0..n {
        let d = [
            (v(n0, i) - v(p0, i), SY * (v(b0, i) - v(a0, i))),
            (v(n1, i) - v(p1, i), SY * (v(b1, i) - v(a1, i))),
            (v(n2, i) - v(p2, i), SY * (v(b2, i) - v(a2, i))),
        ];
        (mo[i], oo[i]) = pixel(d);
    }
}

/// Normalises the magnitude in place: `M / (S + 0.01)` with `S` the triangle-smoothed
/// magnitude (radius 4), both Q1.15; the result is Q5.11.
pub fn normalise(mag: &mut [u16], smoothed: &[u16]) -> Result<(), Error> {
    if smoothed.len() < mag.len() {
        return Err(Error::BufferTooSmall {
            needed: mag.len(),
            got: smoothed.len(),
        });
    }
    for (m, &s) in mag.iter_mut().zip(smoothed) {
        *m = normalised(*m, s);
    }
    Ok(())
}

/// One pixel of [`normalise`]: `m / (s + 0.01)` rounded, Q1.15 in, Q5.11 out.
#[inline(always)]
fn normalised(m: u16, s: u16) -> u16 {
    let den = u32::from(s) + NORM_CONST_Q15;
    let q = ((u32::from(m) << 11) + den / 2) / den;
    q.min(u32::from(u16::MAX)) as u16
}

/// The four histogram weights of one pixel (normalised magnitude `m`, orientation `o`), in
/// Q14 of `m`: `m · (1 − frac)` in bin `o >> 14`, `m · frac` in the next (mod 4), 0 elsewhere.
/// Each is below 2^30.
#[inline(always)]
fn bin_weights(m: u16, o: u16) -> [u32; ORIENTATIONS] {
    let mut acc = [0u32; ORIENTATIONS];
    add_weights(&mut acc, m, o);
    acc
}

/// Adds the [`bin_weights`] of one pixel to `acc`: two additions at the pixel's two bins.
#[inline(always)]
fn add_weights(acc: &mut [u32; ORIENTATIONS], m: u16, o: u16) {
    let (m, o) = (u32::from(m), u32::from(o));
    let b0 = (o >> 14) as usize % ORIENTATIONS;
    let frac = o & 16383;
    acc[b0] += m * (16384 - frac);
    acc[(b0 + 1) % ORIENTATIONS] += m * frac;
}

/// The pixel pairs of three rows, side by side.
fn pairs<'a>(
    m: &'a [u16],
    s: &'a [u16],
    o: &'a [u16],
) -> impl Iterator<Item = ((&'a [u16], &'a [u16]), &'a [u16])> {
    m.chunks_exact(2)
        .zip(s.chunks_exact(2))
        .zip(o.chunks_exact(2))
}

/// [`normalise`], then the magnitude channel and the [`histogram`] of the result, in one pass
/// (the normalised magnitude is not stored): with `bin` 2 the magnitude channel is the 2x2
/// average ([`super::resample::half`]) and the histograms have 2x2 cells, with `bin` 1 it is
/// the normalised magnitude itself and the cells are pixels. `mag`, `smoothed` and `orient`
/// are `width · height` (Q1.15, Q1.15, π/65536); `mag_out` takes `(width/bin) · (height/bin)`
/// (Q5.11) and `hist_out` four such planes (Q5.11). The same integers as the three stages.
pub fn normalised_channels(
    mag: ImageView<'_, u16>,
    smoothed: ImageView<'_, u16>,
    orient: ImageView<'_, u16>,
    bin: usize,
    mag_out: &mut [u16],
    hist_out: &mut [u16],
) -> Result<(), Error> {
    let (w, h) = (mag.width(), mag.height());
    for p in [smoothed, orient] {
        if (p.width(), p.height()) != (w, h) {
            return Err(Error::SizeMismatch {
                expected: (w, h),
                got: (p.width(), p.height()),
            });
        }
    }
    if bin != 1 && bin != 2 {
        return Err(Error::ParameterOutOfRange);
    }
    let (wb, hb) = (w / bin, h / bin);
    let plane = wb * hb;
    if plane == 0 {
        return Err(Error::EmptyImage);
    }
    for (len, needed) in [
        (mag_out.len(), plane),
        (hist_out.len(), ORIENTATIONS * plane),
    ] {
        if len < needed {
            return Err(Error::BufferTooSmall { needed, got: len });
        }
    }
    let (h0, rest) = hist_out.split_at_mut(plane);
    let (h1, rest) = rest.split_at_mut(plane);
    let (h2, h3) = rest.split_at_mut(plane);
    let rows = |y: usize| match (mag.row(y), smoothed.row(y), orient.row(y)) {
        (Some(m), Some(s), Some(o)) => Ok((m, s, o)),
        _ => Err(Error::EmptyImage),
    };
    for cy in 0..hb {
        let c = cy * wb..(cy + 1) * wb;
        let out = (
            &mut mag_out[c.clone()],
            &mut h0[c.clone()],
            &mut h1[c.clone()],
        );
        let (mo, o0, o1) = out;
        let (o2, o3) = (&mut h2[c.clone()], &mut h3[c]);
        if bin == 1 {
            let (m, s, o) = rows(cy)?;
            let it = mo.iter_mut().zip(o0.iter_mut()).zip(o1.iter_mut());
            let it = it.zip(o2.iter_mut()).zip(o3.iter_mut());
            for (((((mo, o0), o1), o2), o3), ((&m, &s), &o)) in it.zip(m.iter().zip(s).zip(o)) {
                let n = normalised(m, s);
                *mo = n;
                let acc = bin_weights(n, o);
                // (acc + den/2) / den with den = 2^14.
                let q = |a: u32| ((a + (1 << 13)) >> 14) as u16;
                (*o0, *o1, *o2, *o3) = (q(acc[0]), q(acc[1]), q(acc[2]), q(acc[3]));
            }
        } else {
            let (ma, sa, oa) = rows(2 * cy)?;
            let (mb, sb, ob) = rows(2 * cy + 1)?;
            let it = mo.iter_mut().zip(o0.iter_mut()).zip(o1.iter_mut());
            let it = it.zip(o2.iter_mut()).zip(o3.iter_mut());
            let cells = pairs(ma, sa, oa).zip(pairs(mb, sb, ob));
            for (((((mo, o0), o1), o2), o3), (((m0, s0), q0), ((m1, s1), q1))) in it.zip(cells) {
                let mut sum = 0u32;
                let mut acc = [0u32; ORIENTATIONS];
                for (m, s, o) in [(m0, s0, q0), (m1, s1, q1)] {
                    for ((&m, &s), &o) in m.iter().zip(s).zip(o) {
                        let n = normalised(m, s);
                        sum += u32::from(n);
                        // Four weights below 2^30 and the rounding below stay under 2^32.
                        add_weights(&mut acc, n, o);
                    }
                }
                *mo = ((sum + 2) >> 2) as u16;
                // (acc + den/2) / den with den = 4 · 2^14.
                let q = |a: u32| ((a + (1 << 15)) >> 16) as u16;
                (*o0, *o1, *o2, *o3) = (q(acc[0]), q(acc[1]), q(acc[2]), q(acc[3]));
            }
        }
    }
    Ok(())
}

/// Orientation histograms: `ORIENTATIONS` planes of `(width/bin) x (height/bin)` written one
/// after another into `out`, from the normalised magnitude (Q5.11) and the orientation.
pub fn histogram(
    mag: ImageView<'_, u16>,
    orient: ImageView<'_, u16>,
    bin: usize,
    out: &mut [u16],
) -> Result<(), Error> {
    let (w, h) = (mag.width(), mag.height());
    if (orient.width(), orient.height()) != (w, h) {
        return Err(Error::SizeMismatch {
            expected: (w, h),
            got: (orient.width(), orient.height()),
        });
    }
    if bin == 0 || bin > 8 {
        return Err(Error::ParameterOutOfRange);
    }
    let (wb, hb) = (w / bin, h / bin);
    let plane = wb * hb;
    if out.len() < ORIENTATIONS * plane {
        return Err(Error::BufferTooSmall {
            needed: ORIENTATIONS * plane,
            got: out.len(),
        });
    }
    // Sum of weights per cell: magnitude · (1 − frac or frac) in Q14, over bin² pixels.
    let den = 16384u64 * (bin * bin) as u64;
    for cy in 0..hb {
        for cx in 0..wb {
            let mut acc = [0u64; ORIENTATIONS];
            for y in cy * bin..(cy + 1) * bin {
                let (Some(mr), Some(or)) = (mag.row(y), orient.row(y)) else {
                    return Err(Error::EmptyImage);
                };
                for x in cx * bin..(cx + 1) * bin {
                    let (m, o) = (u64::from(mr[x]), u32::from(or[x]));
                    let b0 = (o >> 14) as usize;
                    let frac = u64::from(o & 16383);
                    acc[b0] += m * (16384 - frac);
                    acc[(b0 + 1) % ORIENTATIONS] += m * frac;
                }
            }
            for (k, a) in acc.iter().enumerate() {
                out[k * plane + cy * wb + cx] = ((a + den / 2) / den) as u16;
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn isqrt_is_exact() {
        for n in [0u64, 1, 2, 3, 4, 15, 16, 17, 1 << 40, u64::MAX] {
            let r = isqrt(n);
            assert!(r * r <= n, "{n}");
            assert!((r + 1).checked_mul(r + 1).is_none_or(|s| s > n), "{n}");
        }
    }

    #[test]
    fn isqrt_matches_the_bitwise_root() {
        let check = |n: u64| assert_eq!(isqrt(n), isqrt_bitwise(n), "{n}");
        for n in 0..1 << 20 {
            check(n);
        }
        // Squares and their neighbours up to 2^40 and beyond, every 2^k ± 1, a sampled range.
        let mut r = 1u64;
        while r < 1 << 21 {
            for d in [-2i64, -1, 0, 1, 2] {
                check((r * r).wrapping_add_signed(d));
            }
            r += 1 + r / 1024;
        }
        for r in [(1u64 << 32) - 1, 1 << 31, 3_037_000_499] {
            for d in [-1i64, 0, 1] {
                check((r * r).wrapping_add_signed(d));
            }
        }
        for k in 1..64 {
            for d in [-1i64, 0, 1] {
                check((1u64 << k).wrapping_add_signed(d));
            }
        }
        check(u64::MAX);
        let mut x = 0x9E37_79B9_7F4A_7C15u64;
        for _ in 0..200_000 {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            check(x >> (x % 40));
        }
    }

    #[test]
    fn orientation_quadrants() {
        assert_eq!(orientation(5, 0), 0);
        assert_eq!(orientation(-5, 0), 0); // π ≡ 0
        assert_eq!(orientation(0, 5), 32768); // π/2
        assert_eq!(orientation(0, -5), 32768);
        assert_eq!(orientation(5, 5), 16384); // π/4
        assert_eq!(orientation(-5, 5), 49152); // 3π/4
        assert_eq!(orientation(5, -5), 49152); // −π/4 ≡ 3π/4
        assert_eq!(orientation(0, 0), 0);
    }

    #[test]
    fn vertical_step_edge() {
        // Columns 0-1 dark, 2-3 bright in the first plane: the gradient points along +x.
        let a: [u16; 8] = [0, 0, 65535, 65535, 0, 0, 65535, 65535];
        let z = [0u16; 8];
        let (pa, pz) = (
            ImageView::new(&a, 4, 2).unwrap(),
            ImageView::new(&z, 4, 2).unwrap(),
        );
        let (mut m, mut o) = ([0u16; 8], [0u16; 8]);
        magnitude_orientation([pa, pz, pz], &mut m, &mut o).unwrap();
        // x = 1: (65535 − 0) / 2 per pixel = 0.49999 → Q1.15 16384.
        assert_eq!(m[1], 16384);
        assert_eq!(m[2], 16384);
        assert_eq!(m[0], 0);
        assert!(o.iter().all(|&v| v == 0));
    }

    /// Odd and small shapes (2x2, 3x5, widths around the vector widths, single rows and
    /// columns) for the fused and row-sliced paths against their stage-by-stage oracles.
    const SHAPES: [(usize, usize); 14] = [
        (1, 1),
        (2, 2),
        (3, 5),
        (5, 3),
        (1, 7),
        (7, 1),
        (2, 9),
        (9, 2),
        (17, 9),
        (31, 4),
        (33, 7),
        (64, 3),
        (65, 11),
        (8, 40),
    ];
    const MAX: usize = 65 * 40;

    fn fill(buf: &mut [u16], seed: &mut u32, mask: u16) {
        for v in buf.iter_mut() {
            *seed = seed.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
            *v = ((*seed >> 16) as u16) & mask;
        }
    }

    /// The gradient stage pixel by pixel, as it was first written: per pixel and plane the
    /// clamped neighbours, the doubled one-sided difference at the borders.
    fn magnitude_orientation_oracle(
        planes: [ImageView<'_, u16>; 3],
        mag: &mut [u16],
        ori: &mut [u16],
    ) {
        let (w, h) = (planes[0].width(), planes[0].height());
        let diff = |prev: u16, next: u16, one_sided: bool| {
            let d = i32::from(next) - i32::from(prev);
            if one_sided {
                2 * d
            } else {
                d
            }
        };
        for y in 0..h {
            let (ya, yb) = (y.saturating_sub(1), (y + 1).min(h - 1));
            for x in 0..w {
                let (xa, xb) = (x.saturating_sub(1), (x + 1).min(w - 1));
                let mut best = (0u64, 0i32, 0i32);
                for p in &planes {
                    let at = |x, y| p.get(x, y).unwrap();
                    let dx = if w > 1 {
                        diff(at(xa, y), at(xb, y), x == 0 || x == w - 1)
                    } else {
                        0
                    };
                    let dy = if h > 1 {
                        diff(at(x, ya), at(x, yb), y == 0 || y == h - 1)
                    } else {
                        0
                    };
                    let m2 = (i64::from(dx) * i64::from(dx) + i64::from(dy) * i64::from(dy)) as u64;
                    if m2 > best.0 {
                        best = (m2, dx, dy);
                    }
                }
                mag[y * w + x] = ((isqrt(best.0 * 4) + 4) >> 3) as u16;
                ori[y * w + x] = orientation(best.1, best.2);
            }
        }
    }

    #[test]
    fn row_sliced_gradient_matches_the_pixel_oracle() {
        let mut seed = 3u32;
        for (w, h) in SHAPES {
            // Full-range noise, small values (many ties and zero gradients), saturated steps.
            for mask in [0xFFFF, 0x0003, 0x8000] {
                let mut planes = [[0u16; MAX]; 3];
                for p in planes.iter_mut() {
                    fill(&mut p[..w * h], &mut seed, mask);
                }
                let views = planes
                    .each_ref()
                    .map(|p| ImageView::new(&p[..w * h], w, h).unwrap());
                let (mut m, mut o) = ([0u16; MAX], [0u16; MAX]);
                let (mut m_ref, mut o_ref) = ([0u16; MAX], [0u16; MAX]);
                magnitude_orientation(views, &mut m, &mut o).unwrap();
                magnitude_orientation_oracle(views, &mut m_ref, &mut o_ref);
                assert_eq!(m[..w * h], m_ref[..w * h], "{w}x{h} mask {mask:#x}");
                assert_eq!(o[..w * h], o_ref[..w * h], "{w}x{h} mask {mask:#x}");
            }
        }
    }

    fn view_of(p: &[u16; MAX], w: usize, h: usize) -> ImageView<'_, u16> {
        ImageView::new(&p[..w * h], w, h).unwrap()
    }

    #[test]
    fn fused_normalisation_matches_the_three_stages() {
        let mut seed = 5u32;
        for (w, h) in SHAPES {
            for bin in [1usize, 2] {
                let (wb, hb) = (w / bin, h / bin);
                if wb == 0 || hb == 0 {
                    continue;
                }
                for (mmask, smask) in [(0xFFFF, 0xFFFF), (0xFFFF, 0x00FF), (0x0FFF, 0x0000)] {
                    let (mut m, mut s, mut o) = ([0u16; MAX], [0u16; MAX], [0u16; MAX]);
                    fill(&mut m[..w * h], &mut seed, mmask);
                    fill(&mut s[..w * h], &mut seed, smask);
                    fill(&mut o[..w * h], &mut seed, 0xFFFF);
                    let view = |p| view_of(p, w, h);
                    let plane = wb * hb;
                    let (mut mo, mut ho) = ([0u16; MAX], [0u16; 4 * MAX]);
                    normalised_channels(view(&m), view(&s), view(&o), bin, &mut mo, &mut ho)
                        .unwrap();
                    // The stages: normalise in place, then the magnitude channel, the histogram.
                    let mut n = m;
                    normalise(&mut n[..w * h], &s[..w * h]).unwrap();
                    let mut mo_ref = [0u16; MAX];
                    if bin == 2 {
                        crate::channels::resample::half(view(&n), &mut mo_ref).unwrap();
                    } else {
                        mo_ref[..plane].copy_from_slice(&n[..plane]);
                    }
                    let mut ho_ref = [0u16; 4 * MAX];
                    histogram(view(&n), view(&o), bin, &mut ho_ref).unwrap();
                    assert_eq!(mo[..plane], mo_ref[..plane], "{w}x{h} bin {bin}");
                    assert_eq!(ho[..4 * plane], ho_ref[..4 * plane], "{w}x{h} bin {bin}");
                }
            }
        }
        // Bad input is refused, never a panic.
        let z = [0u16; 12];
        let v = ImageView::new(&z, 4, 3).unwrap();
        let v2 = ImageView::new(&z, 3, 4).unwrap();
        let (mut a, mut b) = ([0u16; 12], [0u16; 48]);
        assert!(normalised_channels(v, v, v, 3, &mut a, &mut b).is_err());
        assert!(normalised_channels(v, v2, v, 1, &mut a, &mut b).is_err());
        assert!(normalised_channels(v, v, v, 1, &mut a[..11], &mut b).is_err());
        assert!(normalised_channels(v, v, v, 2, &mut a, &mut b[..7]).is_err());
        let one = ImageView::new(&z[..3], 3, 1).unwrap();
        assert!(normalised_channels(one, one, one, 2, &mut a, &mut b).is_err());
    }
}
