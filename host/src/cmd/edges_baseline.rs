//! `tod edges-baseline`: a trivial edge detector to exercise the boundary benchmark.
//!
//! Per image: grey = 0.299 R + 0.587 G + 0.114 B; Gaussian smoothing (separable, σ = `sigma`,
//! kernel radius ⌈3σ⌉, borders replicated); central-difference gradient; magnitude; simple
//! non-maximum suppression (a pixel is kept if its magnitude is >= both neighbours along the
//! gradient direction quantised to 0°, 45°, 90° or 135°); scaled so the image's largest kept
//! magnitude is 65535, written as a 16-bit `<id>.png` for `tod eval-edges`.

use crate::dataset::bsds::Bsds;
use crate::imageio::{self, Gray16Image};
use crate::output::prepare_dir;
use anyhow::Result;
use clap::Args as ClapArgs;
use image::RgbImage;
use rayon::prelude::*;
use std::path::PathBuf;
use std::time::Instant;

/// Arguments of `tod edges-baseline`.
#[derive(ClapArgs, Debug)]
pub struct Args {
    /// BSDS500 folder (images/, boundaries/, segmentation/).
    #[arg(long)]
    pub bsds: PathBuf,
    /// Split whose images get edge maps.
    #[arg(long, default_value = "test")]
    pub split: String,
    /// Output folder of `<image id>.png` edge maps.
    #[arg(long)]
    pub out: PathBuf,
    /// Gaussian smoothing in pixels before differentiation.
    #[arg(long, default_value_t = 2.0)]
    pub sigma: f32,
    /// Write into a non-empty output folder, overwriting files of the same name.
    #[arg(long)]
    pub force: bool,
}

/// Runs `tod edges-baseline`.
pub fn run(args: Args) -> Result<()> {
    anyhow::ensure!(args.sigma > 0.0, "--sigma must be positive");
    let bsds = Bsds::open(&args.bsds)?;
    let ids = bsds.ids(&args.split)?;
    prepare_dir(&args.out, args.force)?;
    let start = Instant::now();
    let pb = crate::progress::bar(ids.len() as u64, "edges");
    ids.par_iter().try_for_each(|id| -> Result<()> {
        let img = bsds.load_image(&args.split, id)?;
        let edges = gradient_edges(&img, args.sigma);
        imageio::write_png(&args.out.join(format!("{id}.png")), &edges)?;
        pb.inc(1);
        Ok(())
    })?;
    pb.finish_and_clear();
    println!(
        "wrote {} edge maps to {} in {:.1} s",
        ids.len(),
        args.out.display(),
        start.elapsed().as_secs_f64()
    );
    Ok(())
}

/// Gradient-magnitude edge map with non-maximum suppression (see the module comment).
pub fn gradient_edges(img: &RgbImage, sigma: f32) -> Gray16Image {
    let (w, h) = (img.width() as usize, img.height() as usize);
    let grey: Vec<f32> = img
        .pixels()
        .map(|p| 0.299 * f32::from(p[0]) + 0.587 * f32::from(p[1]) + 0.114 * f32::from(p[2]))
        .collect();
    let smooth = gaussian(&grey, w, h, sigma);
    let at = |x: isize, y: isize| {
        smooth[y.clamp(0, h as isize - 1) as usize * w + x.clamp(0, w as isize - 1) as usize]
    };
    let mut gx = vec![0f32; w * h];
    let mut gy = vec![0f32; w * h];
    let mut mag = vec![0f32; w * h];
    for y in 0..h as isize {
        for x in 0..w as isize {
            let i = y as usize * w + x as usize;
            gx[i] = 0.5 * (at(x + 1, y) - at(x - 1, y));
            gy[i] = 0.5 * (at(x, y + 1) - at(x, y - 1));
            mag[i] = gx[i].hypot(gy[i]);
        }
    }
    let m = |x: isize, y: isize| {
        if x < 0 || y < 0 || x >= w as isize || y >= h as isize {
            0.0
        } else {
            mag[y as usize * w + x as usize]
        }
    };
    let mut kept = vec![0f32; w * h];
    for y in 0..h as isize {
        for x in 0..w as isize {
            let i = y as usize * w + x as usize;
            // Direction of the gradient, folded to [0, 180) and quantised to 45° steps.
            let a = gy[i].atan2(gx[i]).to_degrees().rem_euclid(180.0);
            let (dx, dy) = match ((a + 22.5) / 45.0) as usize % 4 {
                0 => (1, 0),
                1 => (1, 1),
                2 => (0, 1),
                _ => (-1, 1),
            };
            let v = mag[i];
            if v > 0.0 && v >= m(x + dx, y + dy) && v >= m(x - dx, y - dy) {
                kept[i] = v;
            }
        }
    }
    let max = kept.iter().copied().fold(0.0f32, f32::max);
    let scale = if max > 0.0 { 65535.0 / max } else { 0.0 };
    let data = kept
        .iter()
        .map(|&v| (v * scale).round().min(65535.0) as u16)
        .collect();
    Gray16Image::from_raw(w as u32, h as u32, data).expect("sized buffer")
}

/// Separable Gaussian blur with replicated borders.
fn gaussian(src: &[f32], w: usize, h: usize, sigma: f32) -> Vec<f32> {
    let r = (3.0 * sigma).ceil() as isize;
    let mut k: Vec<f32> = (-r..=r)
        .map(|i| (-((i * i) as f32) / (2.0 * sigma * sigma)).exp())
        .collect();
    let s: f32 = k.iter().sum();
    k.iter_mut().for_each(|v| *v /= s);
    let mut tmp = vec![0f32; w * h];
    for y in 0..h {
        for x in 0..w {
            tmp[y * w + x] = (-r..=r)
                .map(|i| {
                    k[(i + r) as usize]
                        * src[y * w + (x as isize + i).clamp(0, w as isize - 1) as usize]
                })
                .sum();
        }
    }
    let mut out = vec![0f32; w * h];
    for y in 0..h {
        for x in 0..w {
            out[y * w + x] = (-r..=r)
                .map(|i| {
                    k[(i + r) as usize]
                        * tmp[(y as isize + i).clamp(0, h as isize - 1) as usize * w + x]
                })
                .sum();
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn step_edge_gives_one_strong_column() {
        // Left half black, right half white: the edge is between columns 9 and 10.
        let img = RgbImage::from_fn(20, 8, |x, _| {
            image::Rgb(if x < 10 { [0; 3] } else { [255; 3] })
        });
        let e = gradient_edges(&img, 1.0);
        for y in 0..8 {
            let row: Vec<u16> = (0..20).map(|x| e.get_pixel(x, y).0[0]).collect();
            let strong: Vec<usize> = (0..20).filter(|&x| row[x] > 30000).collect();
            assert!(
                !strong.is_empty() && strong.iter().all(|&x| x == 9 || x == 10),
                "{row:?}"
            );
            assert_eq!(row[0], 0);
        }
    }
}
