//! Reading and writing images with errors that name the file and the problem.
//!
//! Every reader checks the pixel format it expects (8-bit RGB, 8- or 16-bit grey) and, when
//! asked, the size; a corrupt or foreign file gives an error that says which file and why,
//! never a panic and never a silently converted image.

use anyhow::{bail, Context, Result};
use image::{DynamicImage, GrayImage, ImageBuffer, Luma, RgbImage};
use std::path::Path;

/// A 16-bit grey image (probability maps: 65535 = 1).
pub type Gray16Image = ImageBuffer<Luma<u16>, Vec<u16>>;

fn open(path: &Path) -> Result<DynamicImage> {
    let reader = image::ImageReader::open(path)
        .with_context(|| format!("{}: cannot open", path.display()))?
        .with_guessed_format()
        .with_context(|| format!("{}: cannot read", path.display()))?;
    reader.decode().with_context(|| {
        format!(
            "{}: not a readable image (corrupt or unsupported)",
            path.display()
        )
    })
}

fn check_size(path: &Path, got: (u32, u32), want: Option<(u32, u32)>) -> Result<()> {
    if let Some(w) = want {
        if got != w {
            bail!(
                "{}: image is {}x{}, expected {}x{}",
                path.display(),
                got.0,
                got.1,
                w.0,
                w.1
            );
        }
    }
    Ok(())
}

/// Reads a colour image as 8-bit RGB. Grey, RGBA and 16-bit colour images are accepted and
/// converted (a camera frame may be stored any of these ways); `size` checks width and height.
pub fn read_rgb8(path: &Path, size: Option<(u32, u32)>) -> Result<RgbImage> {
    let img = open(path)?;
    check_size(path, (img.width(), img.height()), size)?;
    Ok(img.into_rgb8())
}

/// Reads an 8-bit single-channel image (label maps, masks, boundary maps). Anything else is an
/// error, because a label map converted from colour would be silently wrong.
pub fn read_gray8(path: &Path, size: Option<(u32, u32)>) -> Result<GrayImage> {
    let img = open(path)?;
    check_size(path, (img.width(), img.height()), size)?;
    match img {
        DynamicImage::ImageLuma8(g) => Ok(g),
        other => bail!(
            "{}: expected an 8-bit grey image, found {:?}",
            path.display(),
            other.color()
        ),
    }
}

/// Reads a single-channel image of 8 or 16 bits as 16-bit values, keeping the bit depth it
/// came in: returns the image and the maximum value of its depth (255 or 65535).
pub fn read_gray_any(path: &Path, size: Option<(u32, u32)>) -> Result<(Gray16Image, u16)> {
    let img = open(path)?;
    check_size(path, (img.width(), img.height()), size)?;
    match img {
        DynamicImage::ImageLuma8(g) => {
            let (w, h) = g.dimensions();
            let data = g.into_raw().into_iter().map(u16::from).collect();
            Ok((Gray16Image::from_raw(w, h, data).expect("same size"), 255))
        }
        DynamicImage::ImageLuma16(g) => Ok((g, 65535)),
        other => bail!(
            "{}: expected an 8- or 16-bit grey image, found {:?}",
            path.display(),
            other.color()
        ),
    }
}

/// Reads a 16-bit single-channel image (instance ids, BSDS segmentations, probability maps).
pub fn read_gray16(path: &Path, size: Option<(u32, u32)>) -> Result<Gray16Image> {
    let img = open(path)?;
    check_size(path, (img.width(), img.height()), size)?;
    match img {
        DynamicImage::ImageLuma16(g) => Ok(g),
        other => bail!(
            "{}: expected a 16-bit grey image, found {:?}",
            path.display(),
            other.color()
        ),
    }
}

/// Writes an image as PNG, naming the file on failure.
pub fn write_png<P>(path: &Path, img: &ImageBuffer<P, Vec<P::Subpixel>>) -> Result<()>
where
    P: image::Pixel + image::PixelWithColorType,
    [P::Subpixel]: image::EncodableLayout,
{
    img.save_with_format(path, image::ImageFormat::Png)
        .with_context(|| format!("{}: cannot write PNG", path.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn corrupt_and_wrong_format_files_name_the_file() {
        let dir = std::env::temp_dir().join(format!("tod-imageio-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let bad = dir.join("bad.png");
        std::fs::write(&bad, b"\x89PNG\r\n\x1a\nthis is not a png").unwrap();
        let e = format!("{:#}", read_rgb8(&bad, None).unwrap_err());
        assert!(e.contains("bad.png"), "{e}");

        let rgb = dir.join("rgb.png");
        RgbImage::new(4, 3).save(&rgb).unwrap();
        let e = format!("{:#}", read_gray8(&rgb, None).unwrap_err());
        assert!(e.contains("rgb.png") && e.contains("8-bit grey"), "{e}");
        let e = format!("{:#}", read_rgb8(&rgb, Some((5, 3))).unwrap_err());
        assert!(e.contains("4x3") && e.contains("5x3"), "{e}");

        let g8 = dir.join("g8.png");
        GrayImage::from_pixel(2, 2, Luma([200])).save(&g8).unwrap();
        let (g, max) = read_gray_any(&g8, None).unwrap();
        assert_eq!((g.get_pixel(1, 1).0[0], max), (200, 255));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
