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

use crate::{Error, ImageView};

/// Largest radius the `u32` sums allow.
pub const MAX_RADIUS: usize = 14;

/// `u32` elements of scratch [`smooth`] needs for an image `width` pixels wide.
pub const fn scratch_len(width: usize, radius: usize) -> usize {
    (2 * radius + 1) * width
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
    let ring = 2 * radius + 1;
    if tmp.len() < ring * w {
        return Err(Error::BufferTooSmall {
            needed: ring * w,
            got: tmp.len(),
        });
    }
    let r = radius as isize;
    let norm = ((radius + 1) * (radius + 1)) as u64;
    let norm = norm * norm;

    // Horizontal pass of source row `y` into ring slot `y mod ring`.
    let horizontal = |y: usize, tmp: &mut [u32]| {
        let Some(row) = src.row(y) else { return };
        let out = &mut tmp[(y % ring) * w..(y % ring + 1) * w];
        for (x, o) in out.iter_mut().enumerate() {
            let mut acc = 0u32;
            for k in -r..=r {
                let xx = (x as isize + k).clamp(0, w as isize - 1) as usize;
                acc += (r + 1 - k.abs()) as u32 * u32::from(row[xx]);
            }
            *o = acc;
        }
    };

    // Rows 0..=r are needed before the first output row; rows above 0 replicate row 0.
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
            for k in -r..=r {
                let yy = (y as isize + k).clamp(0, h as isize - 1) as usize;
                acc += (r + 1 - k.abs()) as u64 * u64::from(tmp[(yy % ring) * w + x]);
            }
            *o = ((acc + norm / 2) / norm) as u16;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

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
