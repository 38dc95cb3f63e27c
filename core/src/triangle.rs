//! The triangle filter (spec §2.2, step 4): separable smoothing with the kernel
//! `[1 2 .. r+1 .. 2 1] / (r+1)^2` in each direction, border replicated.
//!
//! Used for the regular (r = 1) and self-similarity (r = 4) copies of the edge channels, the
//! gradient normalisation (r = 4) and the edge-map smoothing (r = 1). Integer radii only; the
//! reference's fractional-radius kernel (r < 1) is not needed by any stage.
//!
//! Input and output are `u16` planes in whatever Q format the caller uses (the filter is
//! linear, so the format carries through). The kernel weights are exact integers; the only
//! error against the real-valued filter is the final rounding to the nearest integer (at most
//! 0.5 LSB, half-up). Intermediate sums: a horizontal pass of at most (r+1)^2 · 65535 and a
//! vertical pass of at most (r+1)^4 · 65535, below 2^32 for r ≤ 14.
//!
//! Radii 1 and 4 (the edge channels') run unrolled tap loops; the others (the probability
//! map's radius 8) run sliding sums, a constant cost per pixel: the kernel is a box of r + 1
//! taps convolved with itself. Their largest intermediate, a window sum plus the next box sum
//! before the oldest leaves, is below (r+2)(r+1)^3 · 65535 < 2^32 for r ≤ 14. Every path
//! gives the same integers (tested against the tap-by-tap filter for every radius).

use crate::{Error, ImageView};

/// Largest radius the `u32` sums allow.
pub const MAX_RADIUS: usize = 14;

/// `u32` elements of scratch [`smooth`] needs for an image `width` pixels wide: a ring of
/// 2r + 1 filtered rows for the unrolled radii (1 and 4), 2r + 5 rows for the others (two
/// rings of running sums and two accumulator rows).
pub const fn scratch_len(width: usize, radius: usize) -> usize {
    match radius {
        1 | 4 => (2 * radius + 1) * width,
        _ => (2 * radius + 5) * width,
    }
}

/// Smooths `src` into `dst` (tightly packed, `width · height`), using `tmp` (at least
/// [`scratch_len`] elements) as a ring of horizontally filtered rows.
pub fn smooth(
    src: ImageView<'_, u16>,
    radius: usize,
    tmp: &mut [u32],
    dst: &mut [u16],
) -> Result<(), Error> {
    let (w, h) = (src.width(), src.height());
    if dst.len() < w * h {
        return Err(Error::BufferTooSmall {
            needed: w * h,
            got: dst.len(),
        });
    }
    if radius > MAX_RADIUS {
        return Err(Error::ParameterOutOfRange);
    }
    if radius == 0 {
        for (y, row) in src.rows().enumerate() {
            dst[y * w..(y + 1) * w].copy_from_slice(row);
        }
        return Ok(());
    }
    if tmp.len() < scratch_len(w, radius) {
        return Err(Error::BufferTooSmall {
            needed: scratch_len(w, radius),
            got: tmp.len(),
        });
    }
    // Constant radii let the compiler unroll the taps and turn the division into a multiply;
    // every path computes the same integer sums, so the output is identical.
    match radius {
        1 => passes::<1>(src, tmp, dst),
        4 => passes::<4>(src, tmp, dst),
        _ => passes_running(src, radius, tmp, dst),
    }
    Ok(())
}

/// Weight of tap `k` (0..=2r) of the radius-`r` kernel.
const fn weight(r: usize, k: usize) -> u32 {
    (if k <= r { k + 1 } else { 2 * r + 1 - k }) as u32
}

/// Horizontal pass of `row` into `out` for radius `R`: the clamped taps at the borders, the
/// unrolled kernel in between.
#[inline(always)]
fn horizontal_row<const R: usize>(row: &[u16], out: &mut [u32]) {
    let w = row.len().min(out.len());
    let (row, out) = (&row[..w], &mut out[..w]);
    let clamped = |x: usize| {
        let mut acc = 0u32;
        for k in 0..=2 * R {
            let xx = (x + k).saturating_sub(R).min(w - 1);
            acc += weight(R, k) * u32::from(row[xx]);
        }
        acc
    };
    if w <= 2 * R {
        for (x, o) in out.iter_mut().enumerate() {
            *o = clamped(x);
        }
        return;
    }
    // The R columns at each border: the unrolled kernel over a short copy of the row's end
    // with the border replicated (`edge[i]` is the row at `i − R` or `w − 2R + i`, clamped).
    let mut edge = [0u16; 3 * MAX_UNROLLED];
    let edge = &mut edge[..3 * R];
    for (i, e) in edge.iter_mut().enumerate() {
        *e = row[i.saturating_sub(R)];
    }
    interior::<R>(edge, &mut out[..R]);
    for (i, e) in edge.iter_mut().enumerate() {
        *e = row[(w - 2 * R + i).min(w - 1)];
    }
    interior::<R>(edge, &mut out[w - R..]);
    interior::<R>(row, &mut out[R..w - R]);
}

/// The largest radius with an unrolled kernel.
const MAX_UNROLLED: usize = 4;

/// The unclamped taps of a row: `out[x]` (x < w − 2R) is the kernel at `row[x..=x + 2R]`;
/// for R = 1 and 4 as lock-step iterators over the shifted rows (no per-element bounds
/// checks, so they vectorise), the same sums as the tap loop.
#[inline(always)]
fn interior<const R: usize>(row: &[u16], out: &mut [u32]) {
    let at = |k: usize| row.get(k..).unwrap_or(&[]);
    let v = |x: &u16| u32::from(*x);
    match R {
        1 => {
            for (((o, a), b), c) in out.iter_mut().zip(at(0)).zip(at(1)).zip(at(2)) {
                *o = v(a) + 2 * v(b) + v(c);
            }
        }
        4 => {
            let it = out.iter_mut().zip(at(0)).zip(at(1)).zip(at(2)).zip(at(3));
            for (((((((((o, a), b), c), d), e), f), g), h), i) in
                it.zip(at(4)).zip(at(5)).zip(at(6)).zip(at(7)).zip(at(8))
            {
                *o = v(a)
                    + 2 * v(b)
                    + 3 * v(c)
                    + 4 * v(d)
                    + 5 * v(e)
                    + 4 * v(f)
                    + 3 * v(g)
                    + 2 * v(h)
                    + v(i);
            }
        }
        _ => {
            for (o, win) in out.iter_mut().zip(row.windows(2 * R + 1)) {
                let mut acc = 0u32;
                for (k, &x) in win.iter().enumerate() {
                    acc += weight(R, k) * u32::from(x);
                }
                *o = acc;
            }
        }
    }
}

/// Both passes for a compile-time radius `R` (sums below 2^32 for R ≤ [`MAX_RADIUS`]).
#[inline(always)]
fn passes<const R: usize>(src: ImageView<'_, u16>, tmp: &mut [u32], dst: &mut [u16]) {
    let (w, h) = (src.width(), src.height());
    let ring = 2 * R + 1;
    let norm = ((R + 1) * (R + 1) * (R + 1) * (R + 1)) as u32;
    let horizontal = |y: usize, tmp: &mut [u32]| {
        if let Some(row) = src.row(y) {
            horizontal_row::<R>(row, &mut tmp[(y % ring) * w..(y % ring + 1) * w]);
        }
    };
    for y in 0..=R.min(h - 1) {
        horizontal(y, tmp);
    }
    for y in 0..h {
        let ahead = y + R;
        if ahead < h && ahead > R.min(h - 1) {
            horizontal(ahead, tmp);
        }
        // The ring slots of rows y − R ..= y + R (clamped to the image), each exactly w long
        // (9 slots: enough for the radii dispatched here, 1 and 4).
        let rows: [&[u32]; 9] = core::array::from_fn(|k| {
            if k > 2 * R {
                return &[][..];
            }
            let yy = (y + k).saturating_sub(R).min(h - 1);
            &tmp[(yy % ring) * w..(yy % ring + 1) * w]
        });
        let out = &mut dst[y * w..(y + 1) * w];
        vertical::<R>(&rows, norm, out);
    }
}

/// The vertical pass of one output row for radius `R` from its 2R + 1 ring rows (each at
/// least `out.len()` long): the same sums as a tap-by-tap loop, written as lock-step column
/// iterators so that they have no per-element bounds checks and vectorise.
#[inline(always)]
fn vertical<const R: usize>(rows: &[&[u32]; 9], norm: u32, out: &mut [u16]) {
    let w = out.len();
    let [r0, r1, r2, r3, r4, r5, r6, r7, r8] = rows.map(|r| r.get(..w).unwrap_or(&[]));
    let round = |acc: u32| ((acc + norm / 2) / norm) as u16;
    match R {
        1 => {
            for (((o, &a), &b), &c) in out.iter_mut().zip(r0).zip(r1).zip(r2) {
                *o = round(a + 2 * b + c);
            }
        }
        4 => {
            let it = out.iter_mut().zip(r0).zip(r1).zip(r2).zip(r3);
            for (((((((((o, &a), &b), &c), &d), &e), &f), &g), &h), &i) in
                it.zip(r4).zip(r5).zip(r6).zip(r7).zip(r8)
            {
                *o = round(a + 2 * b + 3 * c + 4 * d + 5 * e + 4 * f + 3 * g + 2 * h + i);
            }
        }
        _ => {
            for (x, o) in out.iter_mut().enumerate() {
                let mut acc = 0u32;
                for (k, row) in rows.iter().enumerate().take(2 * R + 1) {
                    acc += weight(R, k) * row.get(x).copied().unwrap_or(0);
                }
                *o = round(acc);
            }
        }
    }
}

/// Both passes for a run-time radius (any radius up to [`MAX_RADIUS`]) by running sums, a
/// constant cost per pixel whatever the radius.
///
/// The kernel `[1 2 .. r+1 .. 2 1]` is a box of r + 1 taps convolved with itself: with the
/// border-replicated signal `s`, `A(i) = s(i) + .. + s(i + r)` and the output at `x` is
/// `A(x − r) + .. + A(x)`. Both sums slide by one add and one subtract; they are the same
/// integers the taps would give, so the output is identical to a tap-by-tap filter.
fn passes_running(src: ImageView<'_, u16>, r: usize, tmp: &mut [u32], dst: &mut [u16]) {
    let (w, h) = (src.width(), src.height());
    let norm = ((r + 1) * (r + 1) * (r + 1) * (r + 1)) as u32;
    // A sum is at most 65535 · norm, and norm ≤ (MAX_RADIUS + 1)^4, so sum + norm/2 < 2^32.
    let Some(div) = crate::divider::Divider::new(norm) else {
        return;
    };
    // Horizontally filtered rows (ring of r + 2, rows y − 1 ..= y + r), box sums of them
    // (ring of r + 1), and the two running sums per column.
    let (hring, rest) = tmp.split_at_mut((r + 2) * w);
    let (aring, rest) = rest.split_at_mut((r + 1) * w);
    let (acc_a, rest) = rest.split_at_mut(w);
    let acc_t = &mut rest[..w];
    let horizontal = |y: usize, hring: &mut [u32]| {
        let slot = y % (r + 2);
        if let Some(row) = src.row(y) {
            running_row(row, r, &mut hring[slot * w..(slot + 1) * w]);
        }
    };
    let last = h - 1;
    // Row 0 filtered; A(−r − 1) = (r + 1)·H(0) by replication, and no earlier A to slide out.
    horizontal(0, hring);
    acc_a.copy_from_slice(&hring[..w]);
    for a in acc_a.iter_mut() {
        *a *= (r + 1) as u32;
    }
    aring.fill(0);
    acc_t.fill(0);
    let mut computed = 0;
    // i runs over A's index + r + 1, from A(−r) (i = 1) to A(h − 1).
    for i in 1..=h + r {
        // A(i − r − 1) = A(i − r − 2) + H(clamp(i − 1)) − H(clamp(i − r − 2)).
        let (add, sub) = ((i - 1).min(last), i.saturating_sub(r + 2).min(last));
        while computed < add {
            computed += 1;
            horizontal(computed, hring);
        }
        let (sa, ss) = (add % (r + 2), sub % (r + 2));
        let slot = i % (r + 1);
        let hadd = &hring[sa * w..(sa + 1) * w];
        let hsub = &hring[ss * w..(ss + 1) * w];
        let old = &mut aring[slot * w..(slot + 1) * w];
        for ((((a, t), o), &p), &m) in acc_a
            .iter_mut()
            .zip(acc_t.iter_mut())
            .zip(old.iter_mut())
            .zip(hadd)
            .zip(hsub)
        {
            *a = *a + p - m;
            *t = *t + *a - *o;
            *o = *a;
        }
        // Output row y = i − r − 1 once the window A(y − r) ..= A(y) is summed.
        if let Some(y) = i.checked_sub(r + 1) {
            if let Some(out) = dst.get_mut(y * w..(y + 1) * w) {
                for (o, &t) in out.iter_mut().zip(acc_t.iter()) {
                    *o = div.div(t + norm / 2) as u16;
                }
            }
        }
    }
}

/// The horizontal pass of one row by the same running sums as [`passes_running`].
fn running_row(row: &[u16], r: usize, out: &mut [u32]) {
    let w = row.len().min(out.len());
    if w == 0 {
        return;
    }
    let at = |x: usize| u32::from(row[x.min(w - 1)]);
    // Box sums A of the last r + 1 positions (r ≤ MAX_RADIUS), oldest overwritten first.
    let mut ring = [0u32; MAX_RADIUS + 1];
    let (mut a, mut t) = ((r as u32 + 1) * at(0), 0u32);
    for i in 1..=w + r {
        // A(i − r − 1) from A(i − r − 2): the tap at i − 1 enters, the one at i − r − 2 leaves.
        a = a + at(i - 1) - at(i.saturating_sub(r + 2));
        let slot = i % (r + 1);
        t = t + a - ring[slot];
        ring[slot] = a;
        if let Some(x) = i.checked_sub(r + 1) {
            out[x] = t;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Both passes tap by tap, straight from the kernel: the oracle of the faster paths.
    fn passes_taps(src: ImageView<'_, u16>, radius: usize, tmp: &mut [u32], dst: &mut [u16]) {
        let (w, h) = (src.width(), src.height());
        let ring = 2 * radius + 1;
        let norm = ((radius + 1) * (radius + 1)) as u64;
        let norm = norm * norm;
        let horizontal = |y: usize, tmp: &mut [u32]| {
            let Some(row) = src.row(y) else { return };
            let out = &mut tmp[(y % ring) * w..(y % ring + 1) * w];
            for (x, o) in out.iter_mut().enumerate() {
                let mut acc = 0u32;
                for k in 0..ring {
                    let xx = (x + k).saturating_sub(radius).min(w - 1);
                    acc += weight(radius, k) * u32::from(row[xx]);
                }
                *o = acc;
            }
        };
        for y in 0..=radius.min(h - 1) {
            horizontal(y, tmp);
        }
        for y in 0..h {
            let ahead = y + radius;
            if ahead < h && ahead > radius.min(h - 1) {
                horizontal(ahead, tmp);
            }
            let out = &mut dst[y * w..(y + 1) * w];
            for (x, o) in out.iter_mut().enumerate() {
                let mut acc = 0u64;
                for k in 0..ring {
                    let yy = (y + k).saturating_sub(radius).min(h - 1);
                    acc += u64::from(weight(radius, k)) * u64::from(tmp[(yy % ring) * w + x]);
                }
                *o = ((acc + norm / 2) / norm) as u16;
            }
        }
    }

    #[test]
    fn impulse_gives_the_kernel() {
        // A single 1600 at the centre of a 7x7 image, r = 1: kernel [1 2 1]⊗[1 2 1] / 16.
        let mut src = [0u16; 49];
        src[24] = 1600;
        let img = ImageView::new(&src, 7, 7).unwrap();
        let mut tmp = [0u32; 21];
        let mut dst = [0u16; 49];
        smooth(img, 1, &mut tmp, &mut dst).unwrap();
        assert_eq!(&dst[16..19], &[100, 200, 100]);
        assert_eq!(&dst[23..26], &[200, 400, 200]);
        assert_eq!(&dst[30..33], &[100, 200, 100]);
        assert_eq!(dst.iter().map(|&v| u32::from(v)).sum::<u32>(), 1600);
    }

    #[test]
    fn constant_stays_constant_with_replicated_border() {
        let src = [777u16; 5 * 3];
        let img = ImageView::new(&src, 5, 3).unwrap();
        let mut tmp = [0u32; 9 * 5];
        let mut dst = [0u16; 15];
        smooth(img, 4, &mut tmp, &mut dst).unwrap();
        assert!(dst.iter().all(|&v| v == 777));
    }

    /// Every radius's path (lock-step iterators for 1 and 4, running sums for the others)
    /// against the tap-by-tap filter, on pseudo-random planes of every small shape (borders,
    /// w ≤ 2r, one row), a wide one, and a saturated one (the largest sums).
    #[test]
    fn every_path_matches_the_tap_by_tap_filter() {
        let mut s = 7u32;
        let mut shapes: [(usize, usize); 50] = [(0, 0); 50];
        for (i, shape) in shapes.iter_mut().enumerate().take(49) {
            *shape = (1 + i % 7 * 3, 1 + i / 7 * 2);
        }
        shapes[49] = (203, 11);
        for (w, h) in shapes {
            let mut src = [0u16; 203 * 13];
            for v in src.iter_mut().take(w * h) {
                s = s.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
                *v = (s >> 16) as u16;
            }
            if (w, h) == (19, 13) {
                src.fill(u16::MAX);
            }
            let img = ImageView::new(&src[..w * h], w, h).unwrap();
            for r in 1..=MAX_RADIUS {
                let mut tmp = [0u32; (2 * MAX_RADIUS + 5) * 203];
                let (mut fast, mut slow) = ([0u16; 203 * 13], [0u16; 203 * 13]);
                smooth(img, r, &mut tmp, &mut fast).unwrap();
                passes_taps(img, r, &mut tmp, &mut slow);
                assert_eq!(fast[..w * h], slow[..w * h], "{w}x{h}, r = {r}");
            }
        }
    }

    #[test]
    fn rejects_small_buffers_and_large_radius() {
        let src = [0u16; 4];
        let img = ImageView::new(&src, 2, 2).unwrap();
        let mut dst = [0u16; 4];
        assert!(smooth(img, 1, &mut [0u32; 5], &mut dst).is_err());
        assert!(smooth(img, 1, &mut [0u32; 6], &mut [0u16; 3]).is_err());
        assert!(smooth(img, 15, &mut [0u32; 200], &mut dst).is_err());
    }
}
