//! Overlays for people: the probability map as a heat map over the camera image, and the
//! ranked boxes outlined in a colour that runs from blue (low score) to red (high score).

use image::{Rgb, RgbImage};
use tod_core::Rect;

/// Colour of a value in [0, 1] on a blue–cyan–yellow–red ramp.
pub fn ramp(v: f64) -> [u8; 3] {
    let v = v.clamp(0.0, 1.0);
    let stops = [
        [0.0, 0.0, 255.0],
        [0.0, 255.0, 255.0],
        [255.0, 255.0, 0.0],
        [255.0, 0.0, 0.0],
    ];
    let t = v * 3.0;
    let i = (t.floor() as usize).min(2);
    let f = t - i as f64;
    let (a, b) = (stops[i], stops[i + 1]);
    [0, 1, 2].map(|k| (a[k] * (1.0 - f) + b[k] * f).round() as u8)
}

/// The image with `prob` (Q0.16, one value per pixel) blended in: opacity grows with the
/// probability, so background stays visible and obstacles glow.
pub fn heat(img: &RgbImage, prob: &[u16]) -> RgbImage {
    let mut out = img.clone();
    for (px, &p) in out.pixels_mut().zip(prob) {
        let v = p as f64 / 65535.0;
        let a = 0.65 * v.sqrt();
        let c = ramp(v);
        for (p, c) in px.0.iter_mut().zip(c) {
            *p = (*p as f64 * (1.0 - a) + c as f64 * a).round() as u8;
        }
    }
    out
}

/// Outlines `r` in `colour`, `thickness` pixels inwards, clipped to the image.
pub fn outline(img: &mut RgbImage, r: Rect, colour: [u8; 3], thickness: u32) {
    let (w, h) = img.dimensions();
    let x1 = (r.right() as u32).min(w);
    let y1 = (r.bottom() as u32).min(h);
    for y in r.y.min(h)..y1 {
        for x in r.x.min(w)..x1 {
            let edge = x < r.x + thickness
                || y < r.y + thickness
                || x + thickness >= x1
                || y + thickness >= y1;
            if edge {
                img.put_pixel(x, y, Rgb(colour));
            }
        }
    }
}

/// Heat map plus the first `top` boxes (score in [0, 1] each), best drawn last (on top).
pub fn overlay(img: &RgbImage, prob: &[u16], boxes: &[(Rect, f64)], top: usize) -> RgbImage {
    let mut out = heat(img, prob);
    let thick = (img.height() / 512).max(1);
    for (r, s) in boxes.iter().take(top).rev() {
        outline(&mut out, *r, ramp(*s), thick);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ramp_ends_and_outline_pixels() {
        assert_eq!(ramp(0.0), [0, 0, 255]);
        assert_eq!(ramp(1.0), [255, 0, 0]);
        let mut img = RgbImage::new(6, 5);
        outline(&mut img, Rect::new(1, 1, 4, 3), [9, 9, 9], 1);
        let drawn: Vec<String> = (0..5)
            .map(|y| {
                (0..6)
                    .map(|x| {
                        if img.get_pixel(x, y).0[0] == 9 {
                            '#'
                        } else {
                            '.'
                        }
                    })
                    .collect()
            })
            .collect();
        assert_eq!(drawn, ["......", ".####.", ".#..#.", ".####.", "......"]);
    }
}
