//! Pseudo-distance layers (spec §1): nested regions R_1 ⊃ R_2 ⊃ … ⊃ R_K of the frame, near
//! to far, each processed at its own integer scale.
//!
//! A layer's **working image** is its rectangle cropped from the frame and resampled by
//! `2^shift` (shift −1 = half size, 0 = as is, +1 = doubled, the "far layers upscaled x2"
//! option). Every per-layer stage (edges, superpixels, occlusion edges, proposals) runs in
//! working coordinates; [`LayerFrame`] maps them back to frame coordinates.

use crate::Rect;

/// Most layers a bundle may hold (the paper uses K = 1..4).
pub const MAX_LAYERS: usize = 4;

/// Where a layer's working image sits in the frame: origin of its rectangle in frame pixels
/// and the power-of-two scale from frame to working pixels.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct LayerFrame {
    /// The layer's rectangle in frame pixels.
    pub rect: Rect,
    /// Working pixels per frame pixel as a power of two: −1, 0 or +1.
    pub shift: i8,
}

impl LayerFrame {
    /// Width and height of the working image.
    pub const fn working_size(&self) -> (usize, usize) {
        (
            scale_len(self.rect.w as usize, self.shift),
            scale_len(self.rect.h as usize, self.shift),
        )
    }

    /// A rectangle in working coordinates mapped to frame coordinates (rounded outwards,
    /// clipped to the layer's rectangle).
    pub fn to_frame(&self, r: Rect) -> Rect {
        let (x0, y0, x1, y1) = match self.shift {
            s if s < 0 => (
                r.x << 1,
                r.y << 1,
                (r.right() as u32) << 1,
                (r.bottom() as u32) << 1,
            ),
            s if s > 0 => (
                r.x >> 1,
                r.y >> 1,
                (r.right() as u32).div_ceil(2),
                (r.bottom() as u32).div_ceil(2),
            ),
            _ => (r.x, r.y, r.right() as u32, r.bottom() as u32),
        };
        let x1 = x1.min(self.rect.w);
        let y1 = y1.min(self.rect.h);
        let x0 = x0.min(x1);
        let y0 = y0.min(y1);
        Rect::new(self.rect.x + x0, self.rect.y + y0, x1 - x0, y1 - y0)
    }
}

/// A length in frame pixels scaled by `2^shift` (at least 1).
pub const fn scale_len(n: usize, shift: i8) -> usize {
    let s = if shift < 0 {
        n.div_ceil(2)
    } else if shift > 0 {
        n * 2
    } else {
        n
    };
    if s == 0 {
        1
    } else {
        s
    }
}
