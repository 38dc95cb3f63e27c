//! Padding of a frame before the edge channels are computed (spec §2.4: "pad 16 px").
//!
//! Training and detection both pad, so a patch at the image border sees the same reflected
//! content in both. The padding mirrors the image with its edge pixel repeated (MATLAB's
//! `imPad(·, 'symmetric')`, as the SED toolbox uses), [`PAD`] pixels on every side, plus one
//! extra column or row on the right or bottom when needed to make both sides even, so that the
//! channels (at half resolution) cover the padded frame exactly.

use image::RgbImage;

/// Pixels of padding on each side: half the 32-pixel input patch.
pub const PAD: u32 = 16;

/// Index into `0..n` of coordinate `i` of a symmetrically extended axis of length `n` (> 0):
/// `-1 → 0`, `-2 → 1`, `n → n - 1`, periodic with period `2n` for paddings wider than the axis.
pub fn reflect(i: i64, n: u32) -> u32 {
    let n = i64::from(n);
    let m = i.rem_euclid(2 * n);
    (if m < n { m } else { 2 * n - 1 - m }) as u32
}

/// Size (width, height) of the padded frame of a `width` x `height` image.
pub fn padded_size(width: u32, height: u32) -> (u32, u32) {
    let even = |v: u32| v + 2 * PAD + (v % 2);
    (even(width), even(height))
}

/// The image padded by [`PAD`] pixels per side by symmetric reflection, with an extra right
/// column / bottom row (also reflected) when the width / height is odd. Pixel (x, y) of the
/// image is pixel (x + PAD, y + PAD) of the result. An empty image gives an empty image.
pub fn pad_frame(img: &RgbImage) -> RgbImage {
    let (w, h) = img.dimensions();
    if w == 0 || h == 0 {
        return RgbImage::new(0, 0);
    }
    let (pw, ph) = padded_size(w, h);
    let off = i64::from(PAD);
    RgbImage::from_fn(pw, ph, |x, y| {
        *img.get_pixel(
            reflect(i64::from(x) - off, w),
            reflect(i64::from(y) - off, h),
        )
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reflection_repeats_the_edge_pixel() {
        let got: Vec<u32> = (-4..7).map(|i| reflect(i, 3)).collect();
        assert_eq!(got, [2, 2, 1, 0, 0, 1, 2, 2, 1, 0, 0]);
        assert_eq!(reflect(0, 1), 0);
        assert_eq!(reflect(-17, 1), 0);
    }

    #[test]
    fn padded_frame_has_the_image_in_the_middle() {
        let img = RgbImage::from_fn(5, 3, |x, y| image::Rgb([x as u8, y as u8, 7]));
        let p = pad_frame(&img);
        assert_eq!(p.dimensions(), (5 + 32 + 1, 3 + 32 + 1));
        for y in 0..3 {
            for x in 0..5 {
                assert_eq!(p.get_pixel(x + PAD, y + PAD), img.get_pixel(x, y));
            }
        }
        // Left of column 0 comes column 0 again, then 1; above row 0, row 0 then row 1.
        assert_eq!(p.get_pixel(PAD - 1, PAD).0[0], 0);
        assert_eq!(p.get_pixel(PAD - 2, PAD).0[0], 1);
        assert_eq!(p.get_pixel(PAD, PAD - 2).0[1], 1);
        assert_eq!(p.get_pixel(PAD + 5, PAD).0[0], 4);
        assert_eq!(pad_frame(&RgbImage::new(0, 4)).dimensions(), (0, 0));
    }
}
