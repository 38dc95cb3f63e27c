//! Far-to-near fusion of the layers' edge maps (spec §0, §1).
//!
//! The layers are nested, R_1 ⊃ … ⊃ R_K, so the paper's recursion Ê_K = E_K,
//! Ê_{k−1} = E_{k−1} + Ê_k (on the overlap) is a running sum: an accumulator over the
//! nearest layer's rectangle R_1, in **frame** pixels, to which layer K, then K − 1, …, adds
//! its edge map; layer k reads Ê_k back right after adding E_k (or, in the release's mode,
//! after all layers have been added).
//!
//! Formats: a layer's edge map E_k is **u16 Q0.16** in its working coordinates
//! ([`crate::layers::LayerFrame`]); the accumulator is **u16 Q2.14** (a sum of at most four
//! Q0.16 maps, saturating at 4 − 2^−14); the fused map handed to a layer's later stages is
//! **u16 Q0.16 normalised so that its maximum is 65535** (the downstream thresholds are
//! relative to the strongest edge, as the release's normalisation by the maximum).
//! Resampling between working and frame pixels is the bilinear one of
//! [`crate::edge_forest::detect::resize`] (exactly the identity at shift 0).

use crate::edge_forest::detect::resize;
use crate::layers::LayerFrame;
use crate::{Error, ImageView, Rect};

/// Scratch `u16` elements [`accumulate`] and [`extract`] need for a layer: its rectangle in
/// frame pixels.
pub const fn scratch_elems(layer: &LayerFrame) -> usize {
    layer.rect.w as usize * layer.rect.h as usize
}

/// Offset of `inner` inside `base`, or `RectOutOfBounds`.
fn offset_in(base: Rect, inner: Rect) -> Result<(usize, usize), Error> {
    if base.intersection(&inner) != Some(inner) {
        return Err(Error::RectOutOfBounds);
    }
    Ok(((inner.x - base.x) as usize, (inner.y - base.y) as usize))
}

/// Adds `edges` (layer working coordinates, **Q0.16**) into `acc` (**Q2.14**, `base.w` x
/// `base.h` frame pixels over the rectangle `base`, which must contain the layer's
/// rectangle), saturating. `tmp` holds [`scratch_elems`] values.
pub fn accumulate(
    acc: &mut [u16],
    base: Rect,
    layer: &LayerFrame,
    edges: ImageView<'_, u16>,
    tmp: &mut [u16],
) -> Result<(), Error> {
    let (ox, oy) = offset_in(base, layer.rect)?;
    let (bw, bh) = (base.w as usize, base.h as usize);
    if acc.len() < bw * bh {
        return Err(Error::BufferTooSmall {
            needed: bw * bh,
            got: acc.len(),
        });
    }
    if (edges.width(), edges.height()) != layer.working_size() {
        return Err(Error::SizeMismatch {
            expected: layer.working_size(),
            got: (edges.width(), edges.height()),
        });
    }
    let (w, h) = (layer.rect.w as usize, layer.rect.h as usize);
    let n = w * h;
    let got = tmp.len();
    let tmp = tmp
        .get_mut(..n)
        .ok_or(Error::BufferTooSmall { needed: n, got })?;
    resize(edges, w, h, tmp)?;
    for y in 0..h {
        let row = &mut acc[(oy + y) * bw + ox..(oy + y) * bw + ox + w];
        for (a, &e) in row.iter_mut().zip(&tmp[y * w..(y + 1) * w]) {
            *a = a.saturating_add(((e as u32 + 2) >> 2) as u16);
        }
    }
    Ok(())
}

/// The fused map of a layer: its rectangle cut from `acc` (as in [`accumulate`]), resampled
/// to working coordinates and normalised to a maximum of 65535 (**Q0.16**; an all-zero map
/// stays zero). Returns the maximum before normalisation (**Q2.14**).
pub fn extract(acc: &[u16], base: Rect, layer: &LayerFrame, out: &mut [u16]) -> Result<u16, Error> {
    let (ox, oy) = offset_in(base, layer.rect)?;
    let (bw, bh) = (base.w as usize, base.h as usize);
    if acc.len() < bw * bh {
        return Err(Error::BufferTooSmall {
            needed: bw * bh,
            got: acc.len(),
        });
    }
    let (ww, wh) = layer.working_size();
    if out.len() < ww * wh {
        return Err(Error::BufferTooSmall {
            needed: ww * wh,
            got: out.len(),
        });
    }
    let out = &mut out[..ww * wh];
    if layer.shift == 0 {
        cut(acc, base, layer.rect, out)?;
    } else {
        let view = ImageView::with_stride(
            &acc[oy * bw + ox..],
            layer.rect.w as usize,
            layer.rect.h as usize,
            bw,
        )?;
        resize(view, ww, wh, out)?;
    }
    Ok(normalise_max(out))
}

/// Copies the rectangle `rect` (frame pixels, inside `base`) out of `map` (`base.w` x
/// `base.h` values over the rectangle `base`) into `out` (tightly packed, `rect.w · rect.h`);
/// any format.
pub fn cut(map: &[u16], base: Rect, rect: Rect, out: &mut [u16]) -> Result<(), Error> {
    let (ox, oy) = offset_in(base, rect)?;
    let (bw, bh) = (base.w as usize, base.h as usize);
    let (w, h) = (rect.w as usize, rect.h as usize);
    if map.len() < bw * bh {
        return Err(Error::BufferTooSmall {
            needed: bw * bh,
            got: map.len(),
        });
    }
    if out.len() < w * h {
        return Err(Error::BufferTooSmall {
            needed: w * h,
            got: out.len(),
        });
    }
    let view = ImageView::with_stride(&map[oy * bw + ox..], w, h, bw)?;
    for (o, r) in out[..w * h].chunks_exact_mut(w.max(1)).zip(view.rows()) {
        o.copy_from_slice(r);
    }
    Ok(())
}

/// Scales a map so that its maximum is 65535 (rounded; an all-zero map stays zero) and
/// returns the maximum before scaling. The result is **Q0.16** whatever the input format.
///
/// Each value becomes `(v · 65535 + ⌊max/2⌋) / max`, divided by [`crate::divider::Divider`]:
/// the same integers as a division per pixel, which was a measurable part of the frame.
pub fn normalise_max(map: &mut [u16]) -> u16 {
    let max = map.iter().copied().max().unwrap_or(0);
    if max < 65535 {
        let m = u32::from(max);
        if let Some(d) = crate::divider::Divider::new(m) {
            for v in map.iter_mut() {
                *v = d.div(u32::from(*v) * 65535 + m / 2) as u16;
            }
        }
    }
    max
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn normalise_max_scales_to_the_full_range() {
        let mut a = [0u16, 1, 2, 3];
        assert_eq!(normalise_max(&mut a), 3);
        assert_eq!(a, [0, 21845, 43690, 65535]);
        let mut b = [0u16, 1, 0];
        assert_eq!(normalise_max(&mut b), 1);
        assert_eq!(b, [0, 65535, 0]);
        let mut c = [0u16; 3];
        assert_eq!(normalise_max(&mut c), 0);
        assert_eq!(c, [0; 3]);
        let mut e = [7u16, 65535];
        assert_eq!(normalise_max(&mut e), 65535);
        assert_eq!(e, [7, 65535]);
    }

    #[test]
    fn cut_copies_the_rectangle_and_refuses_one_outside() {
        let base = Rect::new(10, 20, 4, 3);
        let map: [u16; 12] = core::array::from_fn(|i| i as u16);
        let mut out = [0u16; 4];
        cut(&map, base, Rect::new(11, 21, 2, 2), &mut out).unwrap();
        assert_eq!(out, [5, 6, 9, 10]);
        assert_eq!(
            cut(&map, base, Rect::new(9, 21, 2, 2), &mut out),
            Err(Error::RectOutOfBounds)
        );
        assert!(cut(&map, base, Rect::new(10, 20, 4, 3), &mut out).is_err());
    }

    #[test]
    fn nested_layers_sum_far_to_near() {
        // Frame 8x4; R_1 = whole frame, R_2 = the 4x2 block at (2, 1).
        let base = Rect::new(0, 0, 8, 4);
        let l1 = LayerFrame {
            rect: base,
            shift: 0,
        };
        let l2 = LayerFrame {
            rect: Rect::new(2, 1, 4, 2),
            shift: 0,
        };
        let mut acc = [0u16; 32];
        let mut tmp = [0u16; 32];
        let e2 = [32768u16; 8]; // 0.5 everywhere in R_2
        accumulate(
            &mut acc,
            base,
            &l2,
            ImageView::new(&e2, 4, 2).unwrap(),
            &mut tmp,
        )
        .unwrap();
        let mut f2 = [0u16; 8];
        assert_eq!(extract(&acc, base, &l2, &mut f2).unwrap(), 8192);
        assert_eq!(f2, [65535; 8]);
        let mut e1 = [16384u16; 32]; // 0.25 everywhere
        e1[0] = 0;
        accumulate(
            &mut acc,
            base,
            &l1,
            ImageView::new(&e1, 8, 4).unwrap(),
            &mut tmp,
        )
        .unwrap();
        let mut f1 = [0u16; 32];
        // Inside R_2: 0.5 + 0.25 = 0.75 = the maximum; outside 0.25 → a third of it.
        assert_eq!(extract(&acc, base, &l1, &mut f1).unwrap(), 12288);
        assert_eq!(f1[0], 0);
        assert_eq!(f1[1], 21845);
        assert_eq!(f1[8 + 2], 65535);
        assert_eq!(f1[2 * 8 + 5], 65535);
        assert_eq!(f1[2 * 8 + 6], 21845);
    }

    #[test]
    fn a_half_scale_layer_maps_back_to_frame_pixels() {
        let base = Rect::new(0, 0, 4, 2);
        let l = LayerFrame {
            rect: base,
            shift: -1,
        };
        assert_eq!(l.working_size(), (2, 1));
        let mut acc = [0u16; 8];
        let mut tmp = [0u16; 8];
        let e = [65535u16, 0];
        accumulate(
            &mut acc,
            base,
            &l,
            ImageView::new(&e, 2, 1).unwrap(),
            &mut tmp,
        )
        .unwrap();
        // Bilinear upsampling of [1, 0] to 4 columns: 1, .75, .25, 0 (Q2.14).
        assert_eq!(&acc[..4], &[16384, 12288, 4096, 0]);
        assert_eq!(acc[..4], acc[4..]);
        let mut f = [0u16; 2];
        extract(&acc, base, &l, &mut f).unwrap();
        // Back to 2 columns: mean of columns 0-1 (0.875) and 2-3 (0.125): a ratio of 1/7.
        assert_eq!(f, [65535, 9362]);
    }

    #[test]
    fn bad_sizes_are_errors() {
        let base = Rect::new(0, 0, 4, 4);
        let outside = LayerFrame {
            rect: Rect::new(2, 2, 4, 4),
            shift: 0,
        };
        let mut acc = [0u16; 16];
        let mut tmp = [0u16; 16];
        let e = [0u16; 16];
        let v = ImageView::new(&e, 4, 4).unwrap();
        assert_eq!(
            accumulate(&mut acc, base, &outside, v, &mut tmp),
            Err(Error::RectOutOfBounds)
        );
        let l = LayerFrame {
            rect: base,
            shift: 0,
        };
        let v2 = ImageView::new(&e[..8], 4, 2).unwrap();
        assert!(matches!(
            accumulate(&mut acc, base, &l, v2, &mut tmp),
            Err(Error::SizeMismatch { .. })
        ));
        assert!(matches!(
            accumulate(&mut acc[..8], base, &l, v, &mut tmp),
            Err(Error::BufferTooSmall { .. })
        ));
    }
}
