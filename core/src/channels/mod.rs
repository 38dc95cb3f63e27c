//! Edge channels (spec §2.2): the colour, gradient-magnitude and orientation-histogram planes
//! the structured edge forest reads its features from.
//!
//! Stages, each usable alone: [`luv`] (RGB to CIE-LUV), [`resample`] (2x2 area
//! downsampling), [`gradient`] (magnitude, orientation, normalisation, orientation
//! histograms) and the triangle filter [`crate::triangle`]. [`compute`] chains them into the
//! 13 channels at half resolution and their two smoothed copies, fusing passes where a plane
//! would otherwise be written and read back: the full-resolution LUV lives only in a ring of
//! three rows (converted, averaged and differentiated as each row arrives), and the gradient
//! normalisation runs together with the magnitude channel and the histograms. The results are
//! the stages' integers exactly (tested against them one by one).
//!
//! Channel order and formats (all `u16`, planes of `(width/2) x (height/2)` one after another):
//!
//! | index | channel | format |
//! |---|---|---|
//! | 0, 1, 2 | L, u, v, 2x2 area average | Q0.16 |
//! | 3 | normalised gradient magnitude at full resolution, 2x2 average | Q5.11 |
//! | 4..=7 | orientation histograms at full resolution, 2x2 cells | Q5.11 |
//! | 8 | normalised gradient magnitude of the half-resolution LUV | Q5.11 |
//! | 9..=12 | orientation histograms of the half-resolution LUV, 1x1 cells | Q5.11 |
//!
//! `reg` is every channel smoothed by the triangle filter of radius 1 (the pixel features),
//! `sim` by radius 4 (the self-similarity features).

pub mod gradient;
pub mod luv;
pub mod resample;

use crate::arena::{bytes_for, Arena};
use crate::{triangle, Error, ImageView};

/// Tables built by `build.rs` in f64 (lightness curve, arctangent).
mod tables {
    include!(concat!(env!("OUT_DIR"), "/tables.rs"));
}

/// Number of channels (spec §2.1: 3 colour + 2 scales × (1 magnitude + 4 orientations)).
pub const CHANNELS: usize = 13;
/// Radius of the gradient normalisation (spec: normRad 4).
pub const NORM_RADIUS: usize = 4;
/// Radius of the regular smoothing (spec: chnSmooth 2 / shrink 2).
pub const REG_RADIUS: usize = 1;
/// Radius of the self-similarity smoothing (spec: simSmooth 8 / shrink 2).
pub const SIM_RADIUS: usize = 4;

/// The 13 channels of a frame, smoothed twice, at half resolution.
#[derive(Debug)]
pub struct Channels<'a> {
    /// Width of each plane (input width / 2).
    pub width: usize,
    /// Height of each plane (input height / 2).
    pub height: usize,
    /// Regular copy, `CHANNELS` planes.
    pub reg: &'a [u16],
    /// Self-similarity copy, `CHANNELS` planes.
    pub sim: &'a [u16],
}

impl Channels<'_> {
    /// Plane `k` of the regular copy.
    pub fn reg_plane(&self, k: usize) -> Option<&[u16]> {
        let n = self.width * self.height;
        self.reg.get(k * n..(k + 1) * n)
    }

    /// Plane `k` of the self-similarity copy.
    pub fn sim_plane(&self, k: usize) -> Option<&[u16]> {
        let n = self.width * self.height;
        self.sim.get(k * n..(k + 1) * n)
    }
}

/// Bytes of the two smoothed copies [`compute`] returns, for a `width` x `height` frame.
pub const fn output_len(width: usize, height: usize) -> usize {
    let n2 = (width / 2) * (height / 2);
    2 * bytes_for::<u16>(CHANNELS * n2) // reg, sim
}

/// Bytes of the working planes [`compute_into`] needs besides its output; they are free again
/// once it returns.
pub const fn work_len(width: usize, height: usize) -> usize {
    let n = width * height;
    let n2 = (width / 2) * (height / 2);
    let ring = if height < LUV_RING { height } else { LUV_RING };
    bytes_for::<u16>(3 * ring * width) // the last rows of LUV
        + 2 * bytes_for::<u16>(n) // magnitude, orientation
        + bytes_for::<u32>(triangle::scratch_len(width, SIM_RADIUS))
        + bytes_for::<u16>(channels_len(n, n2)) // channels before smoothing
}

/// Elements of the channels' working area: the 13 planes, and room for the smoothed magnitude
/// of scale 1 in planes 8-12 (free until scale 2), more only where `n` exceeds them (odd
/// sizes).
const fn channels_len(n: usize, n2: usize) -> usize {
    let tail = (CHANNELS - SCALE2_FIRST) * n2;
    SCALE2_FIRST * n2 + if n > tail { n } else { tail }
}

/// The first channel of scale 2 (its magnitude).
const SCALE2_FIRST: usize = 8;

/// Rows of each LUV plane kept at full resolution (a ring): the gradient of a row needs the
/// rows above and below it, so the full-resolution LUV planes are never stored whole.
const LUV_RING: usize = 3;

/// Scratch bytes [`compute`] needs for a `width` x `height` frame (outputs included).
pub const fn scratch_len(width: usize, height: usize) -> usize {
    output_len(width, height) + work_len(width, height)
}

/// Computes the channels of `rgb` (at least 2x2) in `scratch`; the result borrows it.
pub fn compute<'a>(
    rgb: ImageView<'_, [u8; 3]>,
    scratch: &'a mut [u8],
) -> Result<Channels<'a>, Error> {
    let (w, h) = (rgb.width(), rgb.height());
    let (w2, h2) = resample::half_size(w, h);
    if w2 == 0 || h2 == 0 {
        return Err(Error::EmptyImage);
    }
    let needed = scratch_len(w, h);
    if scratch.len() < needed {
        return Err(Error::BufferTooSmall {
            needed,
            got: scratch.len(),
        });
    }
    let (out, work) = scratch.split_at_mut(output_len(w, h));
    compute_into(rgb, work, out)
}

/// [`compute`] with the working planes in `work` (at least [`work_len`] bytes, free again on
/// return) and the result in `out` (at least [`output_len`] bytes), which it borrows.
pub fn compute_into<'a>(
    rgb: ImageView<'_, [u8; 3]>,
    work: &mut [u8],
    out: &'a mut [u8],
) -> Result<Channels<'a>, Error> {
    let (w, h) = (rgb.width(), rgb.height());
    let (w2, h2) = resample::half_size(w, h);
    if w2 == 0 || h2 == 0 {
        return Err(Error::EmptyImage);
    }
    let (n, n2) = (w * h, w2 * h2);
    let mut arena = Arena::new(work);
    // Rows per plane in the LUV ring (all of them below LUV_RING; row y is in slot y % LUV_RING).
    let ring_rows = h.min(LUV_RING);
    let ring: &mut [u16] = arena.take(3 * ring_rows * w)?;
    let mag: &mut [u16] = arena.take(n)?;
    let ori: &mut [u16] = arena.take(n)?;
    let tmp: &mut [u32] = arena.take(triangle::scratch_len(w, SIM_RADIUS))?;
    let area: &mut [u16] = arena.take(channels_len(n, n2))?;
    let chns_len = CHANNELS * n2;
    let mut outputs = Arena::new(out);
    let reg: &mut [u16] = outputs.take(CHANNELS * n2)?;
    let sim: &mut [u16] = outputs.take(CHANNELS * n2)?;

    // Colour and scale-1 gradients in one pass: each row goes to LUV in a ring of the last
    // three rows; a row pair gives a row of channels 0-2 (2x2 averages), and a row gives the
    // gradient of the row above it once its lower neighbour is there.
    {
        let (colour, _) = area.split_at_mut(3 * n2);
        let gradient_row = |ring: &[u16], y: usize, mag: &mut [u16], ori: &mut [u16]| {
            let slot = |plane: usize, yy: usize| {
                let s = (plane * ring_rows + yy % LUV_RING) * w;
                ring.get(s..s + w).unwrap_or(&[])
            };
            let (ya, yb) = (y.saturating_sub(1), (y + 1).min(h - 1));
            let rows = [0, 1, 2].map(|k| [slot(k, ya), slot(k, y), slot(k, yb)]);
            let o = y * w;
            gradient::row(&rows, y, h, &mut mag[o..o + w], &mut ori[o..o + w]);
        };
        for (y, px) in rgb.rows().enumerate() {
            let s = y % LUV_RING;
            let (l, rest) = ring.split_at_mut(ring_rows * w);
            let (u, v) = rest.split_at_mut(ring_rows * w);
            let at = s * w..(s + 1) * w;
            luv::convert_row(px, &mut l[at.clone()], &mut u[at.clone()], &mut v[at]);
            // The second row of a pair: average it with the first (an odd last row has none).
            if y % 2 == 1 && y / 2 < h2 {
                let (first, second) = ((y - 1) % LUV_RING * w, s * w);
                for (k, plane) in [&*l, &*u, &*v].into_iter().enumerate() {
                    let out = (k * n2 + (y / 2) * w2)..(k * n2 + (y / 2 + 1) * w2);
                    resample::half_row(
                        &plane[first..first + w],
                        &plane[second..second + w],
                        &mut colour[out],
                    );
                }
            }
            if y >= 1 {
                gradient_row(ring, y - 1, mag, ori);
            }
        }
        gradient_row(ring, h - 1, mag, ori);
    }

    // Scale 1: the normalisation, the magnitude channel and the histograms (2x2 cells) in one
    // pass.
    // The smoothed magnitude lives where scale 2's channels go later.
    {
        let (scale1, rest) = area.split_at_mut(SCALE2_FIRST * n2);
        let sm = &mut rest[..n];
        triangle::smooth(ImageView::new(mag, w, h)?, NORM_RADIUS, tmp, sm)?;
        let (_, rest) = scale1.split_at_mut(3 * n2);
        let (m1, rest) = rest.split_at_mut(n2);
        gradient::normalised_channels(
            ImageView::new(mag, w, h)?,
            ImageView::new(sm, w, h)?,
            ImageView::new(ori, w, h)?,
            2,
            m1,
            &mut rest[..4 * n2],
        )?;
    }

    // Scale 2: gradients of the half-resolution LUV (channels 0-2), 1x1 cells.
    // Its magnitude and smoothed magnitude share the magnitude plane (n ≥ 4 · n2).
    {
        let (colour, rest) = area.split_at_mut(3 * n2);
        let planes = [0, 1, 2].map(|k| ImageView::new(&colour[k * n2..(k + 1) * n2], w2, h2));
        let [p0, p1, p2] = planes;
        let (mag2, rest_of_mag) = mag.split_at_mut(n2);
        let (ori2, sm2) = (&mut ori[..n2], &mut rest_of_mag[..n2]);
        gradient::magnitude_orientation([p0?, p1?, p2?], mag2, ori2)?;
        triangle::smooth(ImageView::new(mag2, w2, h2)?, NORM_RADIUS, tmp, sm2)?;
        let (_, rest) = rest.split_at_mut(5 * n2);
        let (m2, hist2) = rest.split_at_mut(n2);
        gradient::normalised_channels(
            ImageView::new(mag2, w2, h2)?,
            ImageView::new(sm2, w2, h2)?,
            ImageView::new(ori2, w2, h2)?,
            1,
            m2,
            &mut hist2[..4 * n2],
        )?;
    }

    // The two smoothed copies.
    let chns = &area[..chns_len];
    for k in 0..CHANNELS {
        let plane = ImageView::new(&chns[k * n2..(k + 1) * n2], w2, h2)?;
        triangle::smooth(plane, REG_RADIUS, tmp, &mut reg[k * n2..(k + 1) * n2])?;
        triangle::smooth(plane, SIM_RADIUS, tmp, &mut sim[k * n2..(k + 1) * n2])?;
    }
    Ok(Channels {
        width: w2,
        height: h2,
        reg,
        sim,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn flat_grey_has_no_gradient() {
        let px = [[128u8, 128, 128]; 8 * 6];
        let img = ImageView::new(&px, 8, 6).unwrap();
        let mut scratch = [0u8; 4096];
        assert!(scratch_len(8, 6) <= scratch.len());
        let c = compute(img, &mut scratch).unwrap();
        assert_eq!((c.width, c.height), (4, 3));
        let (l, _, _) = luv::rgb_to_luv([128, 128, 128]);
        assert!(c.reg_plane(0).unwrap().iter().all(|&v| v == l));
        for k in 3..CHANNELS {
            assert!(
                c.reg_plane(k).unwrap().iter().all(|&v| v == 0),
                "channel {k}"
            );
            assert!(
                c.sim_plane(k).unwrap().iter().all(|&v| v == 0),
                "channel {k}"
            );
        }
        assert!(c.reg_plane(CHANNELS).is_none());
    }

    fn fnv(h: u64, data: &[u16]) -> u64 {
        data.iter().flat_map(|v| v.to_le_bytes()).fold(h, |h, b| {
            (h ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01b3)
        })
    }

    /// Golden vector of the whole channel stage on a fixed 32x24 pattern (a bright square on
    /// a ramp, with pseudo-random texture), pinned bit for bit.
    #[test]
    fn golden_hash() {
        let (w, h) = (32usize, 24usize);
        let mut px = [[0u8; 3]; 32 * 24];
        let mut s = 12345u32;
        for (i, p) in px.iter_mut().enumerate() {
            s = s.wrapping_mul(1_103_515_245).wrapping_add(12345);
            let (x, y) = (i % w, i / w);
            let square = (10..20).contains(&x) && (8..16).contains(&y);
            let v = (40 + 4 * y as u32 + if square { 90 } else { 0 } + (s >> 28)) as u8;
            *p = [v, v.saturating_sub(10), v / 2 + 60];
        }
        let img = ImageView::new(&px, w, h).unwrap();
        let mut scratch = [0u8; 26 * 1024];
        let c = compute(img, &mut scratch).unwrap();
        let hash = fnv(fnv(0xcbf2_9ce4_8422_2325, c.reg), c.sim);
        assert_eq!(hash, 8_019_042_366_653_367_120);
    }

    #[test]
    fn rejects_tiny_images_and_short_scratch() {
        let px = [[1u8, 2, 3]; 4];
        let mut scratch = [0u8; 16];
        assert_eq!(
            compute(ImageView::new(&px, 4, 1).unwrap(), &mut scratch).unwrap_err(),
            Error::EmptyImage
        );
        assert!(matches!(
            compute(ImageView::new(&px, 2, 2).unwrap(), &mut scratch).unwrap_err(),
            Error::BufferTooSmall { .. }
        ));
        let mut out = [0u8; 64];
        assert!(matches!(
            compute_into(ImageView::new(&px, 2, 2).unwrap(), &mut scratch, &mut out).unwrap_err(),
            Error::BufferTooSmall { .. }
        ));
    }

    /// The stages one after another, as they were first chained (full-resolution LUV planes,
    /// separate averaging, normalisation in place, histograms from the stored planes): the
    /// oracle of the fused passes of [`compute_into`].
    fn compute_by_stages(rgb: ImageView<'_, [u8; 3]>, reg: &mut [u16], sim: &mut [u16]) {
        const N: usize = STAGE_MAX;
        let (w, h) = (rgb.width(), rgb.height());
        let (w2, h2) = (w / 2, h / 2);
        let (n, n2) = (w * h, w2 * h2);
        let (mut l, mut u, mut v) = ([0u16; N], [0u16; N], [0u16; N]);
        luv::convert(rgb, &mut l, &mut u, &mut v).unwrap();
        let mut chns = [0u16; CHANNELS * N / 4];
        for (k, p) in [&l, &u, &v].into_iter().enumerate() {
            let plane = ImageView::new(&p[..n], w, h).unwrap();
            resample::half(plane, &mut chns[k * n2..(k + 1) * n2]).unwrap();
        }
        let mut tmp = [0u32; 13 * 64];
        let (mut mag, mut ori, mut sm) = ([0u16; N], [0u16; N], [0u16; N]);
        let planes = [&l, &u, &v].map(|p| ImageView::new(&p[..n], w, h).unwrap());
        gradient::magnitude_orientation(planes, &mut mag, &mut ori).unwrap();
        triangle::smooth(
            ImageView::new(&mag[..n], w, h).unwrap(),
            4,
            &mut tmp,
            &mut sm,
        )
        .unwrap();
        gradient::normalise(&mut mag[..n], &sm[..n]).unwrap();
        let magv = ImageView::new(&mag[..n], w, h).unwrap();
        resample::half(magv, &mut chns[3 * n2..4 * n2]).unwrap();
        let oriv = ImageView::new(&ori[..n], w, h).unwrap();
        gradient::histogram(magv, oriv, 2, &mut chns[4 * n2..8 * n2]).unwrap();
        let (colour, rest) = chns.split_at_mut(3 * n2);
        let planes =
            [0, 1, 2].map(|k| ImageView::new(&colour[k * n2..(k + 1) * n2], w2, h2).unwrap());
        let (mut mag2, mut ori2, mut sm2) = ([0u16; N], [0u16; N], [0u16; N]);
        gradient::magnitude_orientation(planes, &mut mag2, &mut ori2).unwrap();
        let m2v = ImageView::new(&mag2[..n2], w2, h2).unwrap();
        triangle::smooth(m2v, 4, &mut tmp, &mut sm2).unwrap();
        gradient::normalise(&mut mag2[..n2], &sm2[..n2]).unwrap();
        rest[5 * n2..6 * n2].copy_from_slice(&mag2[..n2]);
        let m2v = ImageView::new(&mag2[..n2], w2, h2).unwrap();
        let o2v = ImageView::new(&ori2[..n2], w2, h2).unwrap();
        gradient::histogram(m2v, o2v, 1, &mut rest[6 * n2..10 * n2]).unwrap();
        for k in 0..CHANNELS {
            let plane = ImageView::new(&chns[k * n2..(k + 1) * n2], w2, h2).unwrap();
            triangle::smooth(plane, 1, &mut tmp, &mut reg[k * n2..(k + 1) * n2]).unwrap();
            triangle::smooth(plane, 4, &mut tmp, &mut sim[k * n2..(k + 1) * n2]).unwrap();
        }
    }

    /// Largest image of [`fused_passes_match_the_stages`].
    const STAGE_MAX: usize = 64 * 12;

    /// [`compute_into`]'s fused passes (LUV rows in a ring, averaging and gradients as rows
    /// arrive, normalisation with the histograms) against the stages one by one, on random
    /// images of odd sizes (2x2, 3x5, widths around the vector widths) and textures (noise,
    /// a few grey levels with ties and flat areas, saturated colours).
    #[test]
    fn fused_passes_match_the_stages() {
        let mut s = 77u32;
        let shapes = [
            (2, 2),
            (3, 5),
            (5, 3),
            (2, 7),
            (9, 2),
            (4, 4),
            (17, 9),
            (33, 6),
            (31, 11),
            (64, 12),
            (63, 3),
        ];
        for (w, h) in shapes {
            for texture in 0..3 {
                let mut px = [[0u8; 3]; STAGE_MAX];
                for p in px.iter_mut().take(w * h) {
                    s = s.wrapping_mul(1_103_515_245).wrapping_add(12345);
                    let b = s.to_le_bytes();
                    *p = match texture {
                        0 => [b[1], b[2], b[3]],
                        1 => [b[3] & 0xC0; 3],
                        _ => [255 * (b[3] >> 7), 0, 255 * (b[2] >> 7)],
                    };
                }
                let img = ImageView::new(&px[..w * h], w, h).unwrap();
                let mut work = [0u8; 64 * 1024];
                let mut out = [0u8; 16 * 1024];
                assert!(work_len(w, h) <= work.len() && output_len(w, h) <= out.len());
                let c = compute_into(img, &mut work, &mut out).unwrap();
                let n2 = (w / 2) * (h / 2);
                let mut reg = [0u16; CHANNELS * STAGE_MAX / 4];
                let mut sim = [0u16; CHANNELS * STAGE_MAX / 4];
                compute_by_stages(img, &mut reg, &mut sim);
                assert_eq!(c.reg, &reg[..CHANNELS * n2], "{w}x{h} texture {texture}");
                assert_eq!(c.sim, &sim[..CHANNELS * n2], "{w}x{h} texture {texture}");
            }
        }
    }
}
