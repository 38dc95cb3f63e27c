//! Padding of a frame before the edge channels are computed (spec §2.4: "pad 16 px"), for the
//! host's `RgbImage`s.
//!
//! Training and detection must see the same border pixels, so this is only an adapter around
//! the core's [`tod_core::edge_forest::pad`]: [`PAD`] pixels of symmetric reflection (edge
//! pixel repeated) on every side, the right and bottom pads enlarged so both sides are
//! multiples of 4.

use anyhow::{anyhow, Result};
use image::RgbImage;
use tod_core::edge_forest::pad as core_pad;
use tod_core::ImageView;

/// Pixels of padding on the left and top: half the 32-pixel input patch.
pub const PAD: u32 = core_pad::PAD as u32;

/// The image padded as detection pads it. Pixel (x, y) of the image is pixel
/// (x + PAD, y + PAD) of the result.
pub fn pad_frame(img: &RgbImage) -> Result<RgbImage> {
    let (w, h) = (img.width() as usize, img.height() as usize);
    let px: Vec<[u8; 3]> = img.pixels().map(|p| p.0).collect();
    let view = ImageView::new(&px, w, h).map_err(|e| anyhow!("frame to pad: {e}"))?;
    let (pw, ph) = core_pad::padded_size(w, h);
    let mut out = vec![[0u8; 3]; pw * ph];
    core_pad::pad(view, &mut out).map_err(|e| anyhow!("padding: {e}"))?;
    let raw = out.into_iter().flatten().collect();
    RgbImage::from_raw(pw as u32, ph as u32, raw).ok_or_else(|| anyhow!("padded frame size"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn padded_frame_has_the_image_in_the_middle() {
        let img = RgbImage::from_fn(5, 3, |x, y| image::Rgb([x as u8, y as u8, 7]));
        let p = pad_frame(&img).unwrap();
        // 5 + 32 = 37 → 40, 3 + 32 = 35 → 36 (multiples of 4).
        assert_eq!(p.dimensions(), (40, 36));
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
        assert!(pad_frame(&RgbImage::new(0, 4)).is_err());
    }
}
