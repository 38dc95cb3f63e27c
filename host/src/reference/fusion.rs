//! Float reference of the far-to-near fusion (`tod_core::fusion`, spec §0, §1).
//!
//! The same running sum over the nearest layer's rectangle R_1 in **frame** pixels: a layer's
//! edge map (working coordinates, real strengths, 1 = the core's 65536) is resampled to its
//! rectangle with the bilinear [`super::edges::resize`] and added; a layer reads its fused map
//! back as the rectangle cut from the sum, resampled to working coordinates (as is at shift 0)
//! and divided by its maximum (an all-zero map stays zero), so the fused map's maximum is 1
//! (the core's 65535). In f64 with no rounding and no saturation (the core's Q2.14 sum
//! saturates at 4 − 2^−14, which four maps of at most 1 never reach).

use super::edges::{resize, Plane};
use anyhow::{ensure, Result};
use tod_core::layers::LayerFrame;
use tod_core::Rect;

/// The running fusion sum over a base rectangle (R_1), frame pixels, real units.
#[derive(Clone, Debug)]
pub struct FloatFusion {
    base: Rect,
    acc: Vec<f64>,
}

impl FloatFusion {
    /// An all-zero sum over `base` (frame pixels).
    pub fn new(base: Rect) -> Self {
        Self {
            base,
            acc: vec![0.0; base.w as usize * base.h as usize],
        }
    }

    /// The base rectangle.
    pub fn base(&self) -> Rect {
        self.base
    }

    /// The sum, `base.w · base.h` values row-major (real units: a sum of edge strengths).
    pub fn sum(&self) -> &[f64] {
        &self.acc
    }

    /// Offset of the layer's rectangle inside the base, or an error when it is not inside.
    fn offset(&self, layer: &LayerFrame) -> Result<(usize, usize)> {
        ensure!(
            self.base.intersection(&layer.rect) == Some(layer.rect),
            "layer rectangle {:?} is not inside the fusion base {:?}",
            layer.rect,
            self.base
        );
        Ok((
            (layer.rect.x - self.base.x) as usize,
            (layer.rect.y - self.base.y) as usize,
        ))
    }

    /// Adds a layer's edge map (its working size, real strengths) to the sum.
    pub fn accumulate(&mut self, layer: &LayerFrame, edges: &Plane) -> Result<()> {
        let (ox, oy) = self.offset(layer)?;
        ensure!(
            (edges.w, edges.h) == layer.working_size() && edges.v.len() == edges.w * edges.h,
            "edge map is {}x{}, the layer works at {:?}",
            edges.w,
            edges.h,
            layer.working_size()
        );
        let (w, h) = (layer.rect.w as usize, layer.rect.h as usize);
        let r = resize(edges, w, h);
        let bw = self.base.w as usize;
        for y in 0..h {
            let row = &mut self.acc[(oy + y) * bw + ox..(oy + y) * bw + ox + w];
            for (a, e) in row.iter_mut().zip(&r.v[y * w..(y + 1) * w]) {
                *a += e;
            }
        }
        Ok(())
    }

    /// The layer's fused map Ê_k in working coordinates, normalised to a maximum of 1, and the
    /// maximum before normalisation.
    pub fn extract(&self, layer: &LayerFrame) -> Result<(Plane, f64)> {
        let (ox, oy) = self.offset(layer)?;
        let (w, h) = (layer.rect.w as usize, layer.rect.h as usize);
        let bw = self.base.w as usize;
        let mut v = Vec::with_capacity(w * h);
        for y in 0..h {
            v.extend_from_slice(&self.acc[(oy + y) * bw + ox..(oy + y) * bw + ox + w]);
        }
        let crop = Plane { w, h, v };
        let (ww, wh) = layer.working_size();
        let mut out = if layer.shift == 0 {
            crop
        } else {
            resize(&crop, ww, wh)
        };
        let max = out.v.iter().copied().fold(0.0, f64::max);
        if max > 0.0 {
            for x in out.v.iter_mut() {
                *x /= max;
            }
        }
        Ok((out, max))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;
    use tod_core::{fusion, ImageView};

    /// Three nested layers of a 40x24 frame (shifts 0, −1, +1), random Q0.16 edge maps, far to
    /// near as the detector runs them: the core's fused maps against the float ones.
    #[test]
    fn matches_the_core_far_to_near() {
        let layers = [
            LayerFrame {
                rect: Rect::new(0, 0, 40, 24),
                shift: 0,
            },
            LayerFrame {
                rect: Rect::new(4, 6, 30, 15),
                shift: -1,
            },
            LayerFrame {
                rect: Rect::new(10, 8, 13, 7),
                shift: 1,
            },
        ];
        let base = layers[0].rect;
        let mut rng = Rng::new(7);
        let maps: Vec<Vec<u16>> = layers
            .iter()
            .map(|l| {
                let (w, h) = l.working_size();
                (0..w * h).map(|_| rng.below(65536) as u16).collect()
            })
            .collect();
        let mut acc = vec![0u16; base.w as usize * base.h as usize];
        let mut tmp = vec![0u16; acc.len()];
        let mut float = FloatFusion::new(base);
        let mut worst = 0.0f64;
        for k in (0..layers.len()).rev() {
            let l = &layers[k];
            let (w, h) = l.working_size();
            let view = ImageView::new(&maps[k], w, h).unwrap();
            fusion::accumulate(&mut acc, base, l, view, &mut tmp).unwrap();
            let plane = Plane {
                w,
                h,
                v: maps[k].iter().map(|&e| f64::from(e) / 65536.0).collect(),
            };
            float.accumulate(l, &plane).unwrap();
            let mut out = vec![0u16; w * h];
            let cmax = fusion::extract(&acc, base, l, &mut out).unwrap();
            let (fused, fmax) = float.extract(l).unwrap();
            // The maximum before normalisation: Q2.14 against real units.
            assert!(
                (f64::from(cmax) / 16384.0 - fmax).abs() <= 2.0 / 16384.0,
                "layer {k}: max {cmax} vs {fmax}"
            );
            for (a, b) in out.iter().zip(&fused.v) {
                worst = worst.max((f64::from(*a) / 65535.0 - b).abs());
            }
        }
        eprintln!("fused maps, fixed vs float: max abs error {worst:.2e}");
        // Each add rounds to Q2.14 (0.5 · 2^−14) after a Q0.16 resampling (0.5 · 2^−16), the
        // read-back resampling rounds again, and the division by a maximum of at least 1/2
        // doubles that; measured 8.7e-5 here.
        assert!(worst <= 1.5e-4, "{worst}");
    }

    #[test]
    fn a_layer_outside_the_base_is_an_error() {
        let mut f = FloatFusion::new(Rect::new(0, 0, 8, 8));
        let l = LayerFrame {
            rect: Rect::new(4, 4, 8, 8),
            shift: 0,
        };
        let p = Plane {
            w: 8,
            h: 8,
            v: vec![0.0; 64],
        };
        assert!(f.accumulate(&l, &p).is_err());
        assert!(f.extract(&l).is_err());
    }
}
