//! `tod edges`: structured-forest edge maps of images with a model bundle's edge forest.
//!
//! Runs `tod_core::edge_forest::detect` (the fixed-point detector) on every image of a folder
//! (or one file) and writes `<file stem>.png`, a 16-bit grey edge map in the core's Q0.16
//! format (brighter = stronger; strengths ≥ 1 saturate at 65535), the input `tod eval-edges`
//! reads.
//!
//! With `--float` the host's f64 reference (`reference::edges::detect_float`) runs instead of
//! the core, with the same options, and its maps are written in the same format (rounded to
//! Q0.16, saturating at 65535), so the two can be scored side by side.

use crate::edges::model::EdgeForest;
use crate::imageio::{self, Gray16Image};
use crate::output::prepare_dir;
use crate::reference::edges as reference;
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
    /// Trees evaluated per location, 1 up to the bundle's tree count, instead of the count
    /// stored in the bundle: fewer trees are faster and less accurate (`docs/edges.md`, "Trees
    /// per location"). Applies to `--float` too.
    #[arg(long)]
    pub trees_per_location: Option<usize>,
    /// Run the f64 float reference of every stage (host `reference::edges`) instead of the
    /// fixed-point core, with the same options and output format (slower; for measuring the
    /// core against it).
    #[arg(long)]
    pub float: bool,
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

/// The float reference's edge map of one RGB image, in the core's output format: Q0.16,
/// rounded, saturating at 65535.
pub fn float_edge_map(
    forest: &EdgeForest,
    config: &EdgeConfig,
    img: &image::RgbImage,
) -> Result<Gray16Image> {
    let (w, h) = (img.width() as usize, img.height() as usize);
    let px: Vec<[u8; 3]> = img.pixels().map(|p| p.0).collect();
    let e = reference::detect_float(
        forest,
        &px,
        w,
        h,
        config.sharpen,
        config.multiscale,
        config.thin,
    );
    let out =
        e.v.iter()
            .map(|&v| (v * 65536.0).round().clamp(0.0, 65535.0) as u16)
            .collect();
    Gray16Image::from_raw(img.width(), img.height(), out).context("edge map size")
}

/// Runs `tod edges`.
pub fn run(args: Args) -> Result<()> {
    let bytes = read_model(&args.model)?;
    let bundle = Bundle::parse(&bytes).map_err(|e| anyhow!("{}: {e}", args.model.display()))?;
    let mut model = EdgeForestModel::from_bundle(&bundle)
        .map_err(|e| anyhow!("{}: {e}", args.model.display()))?;
    if let Some(n) = args.trees_per_location {
        model = model.with_trees_per_location(n).map_err(|_| {
            anyhow!(
                "--trees-per-location {n}: {} has {} trees, so 1 to {} per location",
                args.model.display(),
                model.trees(),
                model
                    .trees()
                    .min(tod_core::edge_forest::MAX_TREES_PER_LOCATION)
            )
        })?;
    }
    let files = image_files(&args.input)?;
    prepare_dir(&args.out, args.force)?;
    let config = EdgeConfig {
        sharpen: args.sharpen,
        multiscale: args.multiscale,
        thin: args.thin,
        ..EdgeConfig::default()
    };
    let forest = args.float.then(|| reference::forest_of_model(&model));
    let start = Instant::now();
    let pb = crate::progress::bar(files.len() as u64, "edges");
    files.par_iter().try_for_each(|file| -> Result<()> {
        let img = imageio::read_rgb8(file, None)?;
        let edges = match &forest {
            Some(forest) => float_edge_map(forest, &config, &img),
            None => edge_map(&model, &config, &img),
        }
        .with_context(|| format!("{}", file.display()))?;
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
        "wrote {} {} edge maps to {} in {:.1} s",
        files.len(),
        if args.float {
            "float reference"
        } else {
            "fixed-point"
        },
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
            trees_per_location: None,
            float: false,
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

        // --trees-per-location: within the bundle's 2 trees it runs, and one tree gives a
        // map of its own; beyond them the error names the option, the file and the range.
        let mut one = args(&model, &input, &dir.join("one"));
        one.trees_per_location = Some(1);
        run(one).unwrap();
        let a1 = imageio::read_gray16(&dir.join("one").join("a.png"), Some((40, 30))).unwrap();
        assert_ne!(a1, a);
        let mut three = args(&model, &input, &dir.join("three"));
        three.trees_per_location = Some(3);
        let e = format!("{:#}", run(three).unwrap_err());
        assert!(
            e.contains("--trees-per-location 3") && e.contains("m.todm") && e.contains("1 to 2"),
            "{e}"
        );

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

    /// `--float` writes maps of the image's size, close to the core's on a small frame with a
    /// small synthetic forest (which, with thresholds drawn from the frame's own features, is a
    /// worst case for split flips); the forest read back from the model is the encoded one.
    #[test]
    fn float_reference_writes_maps_close_to_the_core() {
        let dir = temp("float");
        let (w, h) = (48u32, 40u32);
        let img = image::RgbImage::from_fn(w, h, |x, y| {
            let d = (x as i32 - 30).pow(2) + (y as i32 - 18).pow(2) < 80;
            let v = if x > 16 { 200 } else { 40 } - if d { 90 } else { 0 };
            image::Rgb([v as u8, (y * 4) as u8, 100])
        });
        let input = dir.join("in");
        std::fs::create_dir_all(&input).unwrap();
        img.save(input.join("a.png")).unwrap();
        let px: Vec<[u8; 3]> = img.pixels().map(|p| p.0).collect();
        let forest = synthetic_forest(5, 4, 4, &px, w as usize, h as usize);
        let model = dir.join("m.todm");
        encode::write_bundle(&forest, &model).unwrap();
        let bytes = read_model(&model).unwrap();
        let bundle = Bundle::parse(&bytes).unwrap();
        let parsed = EdgeForestModel::from_bundle(&bundle).unwrap();
        assert_eq!(reference::forest_of_model(&parsed), forest);
        for thin in [false, true] {
            let run_with = |float: bool| {
                let out = dir.join(format!("out-{thin}-{float}"));
                run(Args {
                    float,
                    thin,
                    ..args(&model, &input, &out)
                })
                .unwrap();
                imageio::read_gray16(&out.join("a.png"), Some((w, h))).unwrap()
            };
            let (fixed, float) = (run_with(false), run_with(true));
            assert_eq!(float.dimensions(), (w, h));
            let n = (w * h) as f64;
            let diff: Vec<f64> = fixed
                .pixels()
                .zip(float.pixels())
                .map(|(a, b)| (f64::from(a.0[0]) - f64::from(b.0[0])).abs() / 65536.0)
                .collect();
            let mean = diff.iter().sum::<f64>() / n;
            assert!(float.pixels().any(|p| p.0[0] > 0));
            if thin {
                let flips = fixed
                    .pixels()
                    .zip(float.pixels())
                    .filter(|(a, b)| (a.0[0] > 0) != (b.0[0] > 0))
                    .count();
                assert!(
                    flips as f64 <= 0.1 * n,
                    "thin: {flips} of {n} pixels differ"
                );
            } else {
                let max = diff.iter().copied().fold(0.0, f64::max);
                assert!(mean <= 5e-3 && max <= 0.06, "mean {mean}, max {max}");
            }
        }
        let _ = std::fs::remove_dir_all(&dir);
    }
}
