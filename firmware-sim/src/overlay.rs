//! The display output: an RGB framebuffer drawn with embedded-graphics.
//!
//! Takes the camera frame (RGB `[u8; 3]`), a heat map (`u16` Q0.16, frame size: the
//! detector's obstacle probability map) and the [`DetectionMessage`]; gives the overlay in a
//! caller-owned framebuffer of `[u8; 3]` RGB888 pixels, frame size, row-major.
//!
//! Layers, in drawing order: the frame at half brightness in grey with the heat map's colour
//! (black → red → yellow → white ramp) laid over it as a per-channel maximum (so the low
//! background band of the map leaves the grey frame visible and in-box values light up), each
//! box of the message as a 1-px rectangle coloured by score (green at 0 → red at ≥ 1.0), then
//! a status line with the frame id and counts. Everything
//! drawn so far is integer work and identical on every target ([`draw`]); the latency line,
//! which differs per run, is drawn afterwards by [`draw_latency`].

#![forbid(unsafe_code)]

use crate::message::DetectionMessage;
use core::convert::Infallible;
use core::fmt::Write;
use embedded_graphics::mono_font::ascii::{FONT_10X20, FONT_6X10};
use embedded_graphics::mono_font::{MonoFont, MonoTextStyle};
use embedded_graphics::pixelcolor::{Rgb888, RgbColor};
use embedded_graphics::prelude::*;
use embedded_graphics::primitives::{PrimitiveStyle, Rectangle};
use embedded_graphics::text::{Baseline, Text};
use tod_core::{Error, ImageView};

/// An RGB888 framebuffer over caller memory.
#[derive(Debug)]
pub struct Framebuffer<'a> {
    pixels: &'a mut [[u8; 3]],
    width: usize,
    height: usize,
}

impl<'a> Framebuffer<'a> {
    /// A `width` x `height` framebuffer over the first `width · height` pixels of `pixels`.
    pub fn new(pixels: &'a mut [[u8; 3]], width: usize, height: usize) -> Result<Self, Error> {
        let n = width
            .checked_mul(height)
            .ok_or(Error::ParameterOutOfRange)?;
        if pixels.len() < n {
            return Err(Error::BufferTooSmall {
                needed: n,
                got: pixels.len(),
            });
        }
        Ok(Self {
            pixels: &mut pixels[..n],
            width,
            height,
        })
    }

    /// The pixels, row-major RGB.
    pub fn pixels(&self) -> &[[u8; 3]] {
        self.pixels
    }

    /// Width in pixels.
    pub fn width(&self) -> usize {
        self.width
    }

    /// Height in pixels.
    pub fn height(&self) -> usize {
        self.height
    }
}

impl OriginDimensions for Framebuffer<'_> {
    fn size(&self) -> Size {
        Size::new(self.width as u32, self.height as u32)
    }
}

impl DrawTarget for Framebuffer<'_> {
    type Color = Rgb888;
    type Error = Infallible;

    fn draw_iter<I>(&mut self, pixels: I) -> Result<(), Self::Error>
    where
        I: IntoIterator<Item = Pixel<Self::Color>>,
    {
        for Pixel(p, c) in pixels {
            if p.x >= 0 && p.y >= 0 && (p.x as usize) < self.width && (p.y as usize) < self.height {
                self.pixels[p.y as usize * self.width + p.x as usize] = [c.r(), c.g(), c.b()];
            }
        }
        Ok(())
    }
}

/// Heat colour of a Q0.16 value: black → red → yellow → white in three equal thirds.
pub fn heat(v: u16) -> [u8; 3] {
    let t = u32::from(v) * 765 / 65535; // 0..=765
    let c = |x: u32| x.min(255) as u8;
    [c(t), c(t.saturating_sub(255)), c(t.saturating_sub(510))]
}

/// Box colour of a Q16.16 score: green at 0 to red at 1.0 and above.
pub fn score_colour(score: u32) -> Rgb888 {
    let s = score.min(1 << 16);
    let r = (s * 255 + (1 << 15)) >> 16;
    Rgb888::new(r as u8, 255 - r as u8, 0)
}

fn font_for(width: usize) -> &'static MonoFont<'static> {
    if width >= 640 {
        &FONT_10X20
    } else {
        &FONT_6X10
    }
}

/// Draws the deterministic layers (frame, heat map, boxes, status line) into `fb`.
pub fn draw(
    fb: &mut Framebuffer<'_>,
    frame: ImageView<'_, [u8; 3]>,
    heat_map: ImageView<'_, u16>,
    msg: &DetectionMessage,
) -> Result<(), Error> {
    let (w, h) = (fb.width, fb.height);
    if (frame.width(), frame.height()) != (w, h) || (heat_map.width(), heat_map.height()) != (w, h)
    {
        return Err(Error::SizeMismatch {
            expected: (w, h),
            got: (heat_map.width(), heat_map.height()),
        });
    }
    for (y, (frow, hrow)) in frame.rows().zip(heat_map.rows()).enumerate() {
        let out = &mut fb.pixels[y * w..(y + 1) * w];
        for ((o, p), &e) in out.iter_mut().zip(frow).zip(hrow) {
            // Rec. 601 luma in integers, halved.
            let l =
                ((77 * u32::from(p[0]) + 150 * u32::from(p[1]) + 29 * u32::from(p[2])) >> 9) as u8;
            let c = heat(e);
            *o = [c[0].max(l), c[1].max(l), c[2].max(l)];
        }
    }
    for d in &msg.detections {
        let r = Rectangle::new(
            Point::new(d.rect.x as i32, d.rect.y as i32),
            Size::new(d.rect.w, d.rect.h),
        );
        let _ = r
            .into_styled(PrimitiveStyle::with_stroke(score_colour(d.score), 1))
            .draw(fb);
    }
    let mut line: heapless::String<64> = heapless::String::new();
    let _ = write!(
        line,
        "#{} boxes {} props {}{}",
        msg.frame_id,
        msg.detections.len(),
        msg.proposals,
        if msg.flags != 0 { " !" } else { "" }
    );
    let style = MonoTextStyle::new(font_for(w), Rgb888::WHITE);
    let _ = Text::with_baseline(&line, Point::new(2, 1), style, Baseline::Top).draw(fb);
    Ok(())
}

/// Draws the latency line (milliseconds with one decimal) under the status line.
pub fn draw_latency(fb: &mut Framebuffer<'_>, latency_us: u64) {
    let font = font_for(fb.width);
    let mut line: heapless::String<32> = heapless::String::new();
    let _ = write!(
        line,
        "{}.{} ms",
        latency_us / 1000,
        (latency_us % 1000) / 100
    );
    let style = MonoTextStyle::new(font, Rgb888::CYAN);
    let y = 2 + font.character_size.height as i32;
    let _ = Text::with_baseline(&line, Point::new(2, y), style, Baseline::Top).draw(fb);
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::message::Detection;
    use tod_core::Rect;

    #[test]
    fn heat_ramp_ends() {
        assert_eq!(heat(0), [0, 0, 0]);
        assert_eq!(heat(65535), [255, 255, 255]);
        assert_eq!(heat(32768), [255, 127, 0]);
        assert_eq!(score_colour(0), Rgb888::new(0, 255, 0));
        assert_eq!(score_colour(1 << 20), Rgb888::new(255, 0, 0));
    }

    #[test]
    fn box_outline_is_drawn_exactly() {
        let frame = [[0u8; 3]; 12 * 24];
        let heat_map = [0u16; 12 * 24];
        let mut px = [[9u8; 3]; 12 * 24];
        let mut fb = Framebuffer::new(&mut px, 12, 24).unwrap();
        let mut msg = DetectionMessage::default();
        msg.push_ranked(Detection {
            rect: Rect::new(6, 14, 4, 3),
            score: 0,
            distance_cm: 0,
        });
        // The status line covers rows 1..=10; the box sits below it.
        let fv = ImageView::new(&frame, 12, 24).unwrap();
        let hv = ImageView::new(&heat_map, 12, 24).unwrap();
        draw(&mut fb, fv, hv, &msg).unwrap();
        let art: [&str; 5] = [
            "......####..",
            "......#..#..",
            "......####..",
            "............",
            "............",
        ];
        for (dy, row) in art.iter().enumerate() {
            for (x, c) in row.chars().enumerate() {
                let p = fb.pixels()[(dy + 14) * 12 + x];
                if c == '#' {
                    assert_eq!(p, [0, 255, 0], "({x}, {})", dy + 14);
                } else {
                    assert_ne!(p, [0, 255, 0], "({x}, {})", dy + 14);
                }
            }
        }
    }
}
