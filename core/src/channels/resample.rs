//! 2x2 area downsampling (spec §2.2: channels at half resolution).
//!
//! A `w` x `h` plane becomes `w/2` x `h/2` (floor: an odd last column or row is dropped; the
//! detector pads frames to even sizes). Each output is the mean of its 2x2 block, rounded
//! half-up; the format of the input carries through.

use crate::{Error, ImageView};

/// Output size of [`half`] for an input of `width` x `height`.
pub const fn half_size(width: usize, height: usize) -> (usize, usize) {
    (width / 2, height / 2)
}

/// Downsamples `src` into `dst` (tightly packed, `half_size` elements).
pub fn half(src: ImageView<'_, u16>, dst: &mut [u16]) -> Result<(), Error> {
    let (w2, h2) = half_size(src.width(), src.height());
    if w2 == 0 || h2 == 0 {
        return Err(Error::EmptyImage);
    }
    if dst.len() < w2 * h2 {
        return Err(Error::BufferTooSmall {
            needed: w2 * h2,
            got: dst.len(),
        });
    }
    for y in 0..h2 {
        let (Some(a), Some(b)) = (src.row(2 * y), src.row(2 * y + 1)) else {
            return Err(Error::EmptyImage);
        };
        half_row(a, b, &mut dst[y * w2..(y + 1) * w2]);
    }
    Ok(())
}

/// One output row of [`half`] from the input rows `a` and `b`: `out[x]` is the rounded mean of
/// `a[2x]`, `a[2x + 1]`, `b[2x]`, `b[2x + 1]` (as many outputs as all three allow).
pub(crate) fn half_row(a: &[u16], b: &[u16], out: &mut [u16]) {
    for ((o, a), b) in out.iter_mut().zip(a.chunks_exact(2)).zip(b.chunks_exact(2)) {
        let s = u32::from(a[0]) + u32::from(a[1]) + u32::from(b[0]) + u32::from(b[1]);
        *o = ((s + 2) >> 2) as u16;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn averages_blocks_and_drops_odd_edges() {
        #[rustfmt::skip]
        let src = [
            0, 4, 8, 8, 9,
            0, 4, 0, 1, 9,
            7, 7, 7, 7, 7,
        ];
        let img = ImageView::new(&src, 5, 3).unwrap();
        let mut dst = [0u16; 2];
        half(img, &mut dst).unwrap();
        assert_eq!(dst, [2, 4]); // (0+4+0+4)/4 = 2, (8+8+0+1)/4 = 4.25 -> 4
        let one = ImageView::new(&src[..1], 1, 1).unwrap();
        assert_eq!(half(one, &mut dst), Err(Error::EmptyImage));
    }
}
