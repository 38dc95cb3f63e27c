//! Symmetric padding of an RGB frame (spec §2.4: "pad 16 px"), shared by detection and the
//! trainer so that both see the same border pixels.
//!
//! The padding mirrors the image with the border pixel repeated (MATLAB's `symmetric`:
//! `… b a | a b c … y z | z y …`), folding again for pads wider than the image, so any
//! size works. As in the reference detector, the bottom and right pads are enlarged so that
//! the padded size is a multiple of 4 (the channels are at half resolution, and their planes
//! then have even sizes).

use crate::{Error, ImageView};

/// Padding on each side before the multiple-of-4 enlargement (half the image patch).
pub const PAD: usize = 16;

/// Source index of padded index `i` (may be negative or ≥ `n`) under symmetric padding of a
/// line of `n ≥ 1` samples.
pub const fn symmetric(i: isize, n: usize) -> usize {
    let n = n as isize;
    let period = 2 * n;
    let m = i.rem_euclid(period);
    (if m < n { m } else { period - 1 - m }) as usize
}

/// Padded width and height of a `width` x `height` frame: `PAD` on each side, then the right
/// and bottom pads enlarged to make both a multiple of 4.
pub const fn padded_size(width: usize, height: usize) -> (usize, usize) {
    let w = width + 2 * PAD;
    let h = height + 2 * PAD;
    (w.next_multiple_of(4), h.next_multiple_of(4))
}

/// Writes `src` padded by `PAD` on the left and top and to [`padded_size`] into `dst`
/// (tightly packed).
pub fn pad(src: ImageView<'_, [u8; 3]>, dst: &mut [[u8; 3]]) -> Result<(), Error> {
    let (w, h) = (src.width(), src.height());
    let (pw, ph) = padded_size(w, h);
    if dst.len() < pw * ph {
        return Err(Error::BufferTooSmall {
            needed: pw * ph,
            got: dst.len(),
        });
    }
    for (y, out) in dst.chunks_exact_mut(pw).take(ph).enumerate() {
        let sy = symmetric(y as isize - PAD as isize, h);
        let Some(row) = src.row(sy) else {
            return Err(Error::EmptyImage);
        };
        for (x, o) in out.iter_mut().enumerate() {
            *o = row[symmetric(x as isize - PAD as isize, w)];
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mirrors_with_the_border_repeated_and_folds_again() {
        // n = 3, indices −4..6: 2 2 1 0 | 0 1 2 | 2 1 0
        let got: [usize; 10] = core::array::from_fn(|i| symmetric(i as isize - 4, 3));
        assert_eq!(got, [2, 2, 1, 0, 0, 1, 2, 2, 1, 0]);
        assert_eq!(symmetric(-1, 1), 0);
        assert_eq!(padded_size(481, 321), (516, 356));
        assert_eq!(padded_size(1, 1), (36, 36));
    }

    #[test]
    fn pads_a_tiny_frame() {
        let px = [[1u8, 0, 0], [2, 0, 0]];
        let img = ImageView::new(&px, 2, 1).unwrap();
        let (pw, ph) = padded_size(2, 1);
        let mut out = [[0u8; 3]; 36 * 36];
        pad(img, &mut out).unwrap();
        // Row PAD, columns PAD-2 .. PAD+4: 2 1 | 1 2 | 2 1
        let row = &out[PAD * pw..];
        let r: [u8; 6] = core::array::from_fn(|i| row[PAD - 2 + i][0]);
        assert_eq!(r, [2, 1, 1, 2, 2, 1]);
        assert!(out[..pw * ph].iter().all(|p| p[0] == 1 || p[0] == 2));
        assert!(pad(img, &mut out[..10]).is_err());
    }
}
