//! Contact sheet of frames with their labels drawn on top: free space tinted green, each
//! obstacle instance filled and outlined in its own colour; downscaled by box averaging.

use image::RgbImage;

/// Most frames on a sheet.
pub const MAX_FRAMES: usize = 8;
/// Width of one thumbnail on the sheet.
pub const THUMB_WIDTH: u32 = 448;
/// Gap between thumbnails.
const GAP: u32 = 6;

fn instance_colour(k: u16) -> [f32; 3] {
    const C: [[f32; 3]; 6] = [
        [255.0, 40.0, 40.0],
        [255.0, 200.0, 0.0],
        [255.0, 0.0, 255.0],
        [0.0, 200.0, 255.0],
        [255.0, 128.0, 0.0],
        [160.0, 80.0, 255.0],
    ];
    C[(k as usize - 1) % C.len()]
}

/// A thumbnail of `THUMB_WIDTH` px width (or the frame's width if smaller) with the label
/// overlay. `rgb` is 8-bit RGB, `labels` and `instances` the maps of the same size.
pub fn thumbnail(rgb: &[u8], labels: &[u8], instances: &[u16], w: usize, h: usize) -> RgbImage {
    let f = (w as u32).div_ceil(THUMB_WIDTH).max(1) as usize;
    let (tw, th) = (w / f, h / f);
    let mut out = RgbImage::new(tw as u32, th as u32);
    let mut inst_t = vec![0u16; tw * th];
    for ty in 0..th {
        for tx in 0..tw {
            let mut acc = [0.0f32; 3];
            let (mut free, mut inst) = (0usize, 0u16);
            for y in ty * f..ty * f + f {
                for x in tx * f..tx * f + f {
                    let i = y * w + x;
                    for k in 0..3 {
                        acc[k] += f32::from(rgb[i * 3 + k]);
                    }
                    free += usize::from(labels[i] == 1);
                    if instances[i] != 0 {
                        inst = instances[i];
                    }
                }
            }
            let n = (f * f) as f32;
            let mut c = [acc[0] / n, acc[1] / n, acc[2] / n];
            if inst != 0 {
                let ic = instance_colour(inst);
                for k in 0..3 {
                    c[k] = 0.45 * c[k] + 0.55 * ic[k];
                }
            } else if free * 2 > f * f {
                c = [0.8 * c[0], 0.8 * c[1] + 0.2 * 255.0, 0.8 * c[2]];
            }
            inst_t[ty * tw + tx] = inst;
            out.put_pixel(
                tx as u32,
                ty as u32,
                image::Rgb(c.map(|v| v.clamp(0.0, 255.0) as u8)),
            );
        }
    }
    // Outlines: thumbnail pixels of an instance next to other pixels.
    for ty in 0..th {
        for tx in 0..tw {
            let k = inst_t[ty * tw + tx];
            if k == 0 {
                continue;
            }
            let edge = [(-1i64, 0i64), (1, 0), (0, -1), (0, 1)]
                .iter()
                .any(|(dx, dy)| {
                    let (x, y) = (tx as i64 + dx, ty as i64 + dy);
                    x < 0
                        || y < 0
                        || x >= tw as i64
                        || y >= th as i64
                        || inst_t[y as usize * tw + x as usize] != k
                });
            if edge {
                out.put_pixel(
                    tx as u32,
                    ty as u32,
                    image::Rgb(instance_colour(k).map(|v| v as u8)),
                );
            }
        }
    }
    out
}

/// Lays thumbnails out two per row on a dark background.
pub fn sheet(thumbs: &[RgbImage]) -> RgbImage {
    if thumbs.is_empty() {
        return RgbImage::new(1, 1);
    }
    let cols = thumbs.len().min(2) as u32;
    let rows = (thumbs.len() as u32).div_ceil(cols);
    let tw = thumbs.iter().map(|t| t.width()).max().unwrap_or(1);
    let th = thumbs.iter().map(|t| t.height()).max().unwrap_or(1);
    let mut out = RgbImage::from_pixel(
        cols * (tw + GAP) + GAP,
        rows * (th + GAP) + GAP,
        image::Rgb([24, 24, 24]),
    );
    for (i, t) in thumbs.iter().enumerate() {
        let (c, r) = (i as u32 % cols, i as u32 / cols);
        image::imageops::replace(
            &mut out,
            t,
            i64::from(GAP + c * (tw + GAP)),
            i64::from(GAP + r * (th + GAP)),
        );
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sheet_holds_all_thumbnails() {
        let (w, h) = (64, 32);
        let rgb = vec![100u8; w * h * 3];
        let mut labels = vec![1u8; w * h];
        let mut inst = vec![0u16; w * h];
        labels[5 * w + 5] = 2;
        inst[5 * w + 5] = 1;
        let t = thumbnail(&rgb, &labels, &inst, w, h);
        assert_eq!((t.width(), t.height()), (64, 32));
        assert_eq!(t.get_pixel(5, 5).0, [255, 40, 40]);
        let s = sheet(&[t.clone(), t.clone(), t]);
        assert_eq!((s.width(), s.height()), (2 * 70 + 6, 2 * 38 + 6));
    }
}
