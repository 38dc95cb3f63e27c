//! `tod edges`: structured-forest edge maps of images with a model bundle's edge forest.
//!
//! Runs `tod_core::edge_forest::detect` (the fixed-point detector) on every image of a folder
//! (or one file) and writes `<file stem>.png`, a 16-bit grey edge map in the core's Q0.16
//! format (brighter = stronger; strengths ≥ 1 saturate at 65535), the input `tod eval-edges`
//! reads.

use crate::imageio::{self, Gray16Image};
use crate::output::prepare_dir;
use anyhow::{anyhow, bail, Context, Result};
use clap::Args as ClapArgs;
use rayon::prelude::*;
use std::path::{Path, PathBuf};
use std::time::Instant;
use tod_core::bundle::Bundle;
use tod_core::edge_forest::{detect, detect_scratch_len, EdgeConfig, EdgeForestModel};
use tod_core::ImageView;

/// Arguments of `tod edges`.
#[derive(ClapArgs, Debug)]
pub struct Args {
    /// Model bundle (.todm) holding an EDGF section.
    #[arg(long)]
    pub model: PathBuf,
    /// An image file, or a folder whose .png/.jpg/.jpeg/.bmp files are all processed.
    #[arg(long)]
    pub input: PathBuf,
    /// Output folder of `<image id>.png` edge maps.
    #[arg(long)]
    pub out: PathBuf,
    /// Thin the edges (non-maximum suppression, r = 1, s = 5, m = 1.01).
    #[arg(long)]
    pub thin: bool,
    /// Sharpening: 0 (plain votes), 1 or 2 (the reference default).
    #[arg(long, default_value_t = 2, value_parser = clap::value_parser!(u8).range(0..=2))]
    pub sharpen: u8,
    /// Average over the scales 1/2, 1 and 2 (about 5x slower).
    #[arg(long)]
    pub multiscale: bool,
    /// Write into a non-empty output folder, overwriting files of the same name.
    #[arg(long)]
    pub force: bool,
}

/// Image files of `input`: the file itself, or the images of a folder sorted by name.
pub fn image_files(input: &Path) -> Result<Vec<PathBuf>> {
    if input.is_file() {
        return Ok(vec![input.to_path_buf()]);
    }
    if !input.is_dir() {
        bail!("{}: no such file or folder", input.display());
    }
    let mut files: Vec<PathBuf> = std::fs::read_dir(input)
        .with_context(|| format!("{}: cannot list folder", input.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.is_file()
                && p.extension().and_then(|e| e.to_str()).is_some_and(|e| {
                    matches!(
                        e.to_ascii_lowercase().as_str(),
                        "png" | "jpg" | "jpeg" | "bmp"
                    )
                })
        })
        .collect();
    files.sort();
    if files.is_empty() {
        bail!(
            "{}: no .png, .jpg or .bmp images in this folder",
            input.display()
        );
    }
    Ok(files)
}

/// Reads and validates the model bundle's edge forest (the bytes are returned for the model to
/// borrow).
pub fn read_model(path: &Path) -> Result<Vec<u8>> {
    let bytes = std::fs::read(path)
        .with_context(|| format!("{}: cannot read model file", path.display()))?;
    let bundle = Bundle::parse(&bytes).map_err(|e| anyhow!("{}: {e}", path.display()))?;
    EdgeForestModel::from_bundle(&bundle).map_err(|e| anyhow!("{}: {e}", path.display()))?;
    Ok(bytes)
}

/// The edge map of one RGB image with `model` and `config`.
pub fn edge_map(
    model: &EdgeForestModel<'_>,
    config: &EdgeConfig,
    img: &image::RgbImage,
) -> Result<Gray16Image> {
    let (w, h) = (img.width() as usize, img.height() as usize);
    let px: Vec<[u8; 3]> = img.pixels().map(|p| p.0).collect();
    let mut scratch = vec![0u8; detect_scratch_len(config, w, h)];
    let mut out = vec![0u16; w * h];
    let view = ImageView::new(&px, w, h).map_err(|e| anyhow!("{e}"))?;
    detect(model, config, view, &mut scratch, &mut out).map_err(|e| anyhow!("{e}"))?;
    Gray16Image::from_raw(img.width(), img.height(), out).context("edge map size")
}

/// Runs `tod edges`.
pub fn run(args: Args) -> Result<()> {
    let bytes = read_model(&args.model)?;
    let bundle = Bundle::parse(&bytes).map_err(|e| anyhow!("{}: {e}", args.model.display()))?;
    let model = EdgeForestModel::from_bundle(&bundle)
        .map_err(|e| anyhow!("{}: {e}", args.model.display()))?;
    let files = image_files(&args.input)?;
    prepare_dir(&args.out, args.force)?;
    let config = EdgeConfig {
        sharpen: args.sharpen,
        multiscale: args.multiscale,
        thin: args.thin,
        ..EdgeConfig::default()
    };
    let start = Instant::now();
    let pb = crate::progress::bar(files.len() as u64, "edges");
    files.par_iter().try_for_each(|file| -> Result<()> {
        let img = imageio::read_rgb8(file, None)?;
        let edges =
            edge_map(&model, &config, &img).with_context(|| format!("{}", file.display()))?;
        let stem = file
            .file_stem()
            .and_then(|s| s.to_str())
            .with_context(|| format!("{}: file name is not UTF-8", file.display()))?;
        imageio::write_png(&args.out.join(format!("{stem}.png")), &edges)?;
        pb.inc(1);
        Ok(())
    })?;
    pb.finish_and_clear();
    println!(
        "wrote {} edge maps to {} in {:.1} s",
        files.len(),
        args.out.display(),
        start.elapsed().as_secs_f64()
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::edges::encode;
    use crate::reference::edges::synthetic_forest;

    fn temp(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("tod-edges-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    fn args(model: &Path, input: &Path, out: &Path) -> Args {
        Args {
            model: model.to_path_buf(),
            input: input.to_path_buf(),
            out: out.to_path_buf(),
            thin: true,
            sharpen: 2,
            multiscale: false,
            force: false,
        }
    }

    #[test]
    fn writes_one_map_per_image_and_names_bad_models() {
        let dir = temp("run");
        let img = image::RgbImage::from_fn(40, 30, |x, y| {
            image::Rgb([if x > 20 { 220 } else { 30 }, (y * 5) as u8, 90])
        });
        let input = dir.join("in");
        std::fs::create_dir_all(&input).unwrap();
        img.save(input.join("a.png")).unwrap();
        img.save(input.join("b.png")).unwrap();
        let px: Vec<[u8; 3]> = img.pixels().map(|p| p.0).collect();
        let forest = synthetic_forest(1, 2, 3, &px, 40, 30);
        let model = dir.join("m.todm");
        encode::write_bundle(&forest, &model).unwrap();
        let out = dir.join("out");
        run(args(&model, &input, &out)).unwrap();
        let a = imageio::read_gray16(&out.join("a.png"), Some((40, 30))).unwrap();
        assert!(out.join("b.png").exists());
        assert!(a.pixels().any(|p| p.0[0] > 0));
        // A second run needs --force.
        assert!(run(args(&model, &input, &out)).is_err());

        // Missing, corrupt and foreign model files: the error names the file and the cause.
        let missing = dir.join("none.todm");
        let e = format!(
            "{:#}",
            run(args(&missing, &input, &dir.join("o2"))).unwrap_err()
        );
        assert!(e.contains("none.todm"), "{e}");
        let corrupt = dir.join("corrupt.todm");
        let mut bytes = std::fs::read(&model).unwrap();
        let n = bytes.len();
        bytes[n - 20] ^= 4;
        std::fs::write(&corrupt, &bytes).unwrap();
        let e = format!(
            "{:#}",
            run(args(&corrupt, &input, &dir.join("o3"))).unwrap_err()
        );
        assert!(e.contains("corrupt.todm") && e.contains("checksum"), "{e}");
        let foreign = input.join("a.png");
        let e = format!(
            "{:#}",
            run(args(&foreign, &input, &dir.join("o4"))).unwrap_err()
        );
        assert!(e.contains("a.png") && e.contains("magic"), "{e}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
