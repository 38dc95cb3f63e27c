//! Single-thread time of the fixed-point edge detector over a folder of images, decoding done
//! first so only `tod_core::edge_forest::detect` is timed (the per-image figure beside
//! OpenCV's in `docs/edges.md`, "Against OpenCV").
//!
//! `cargo run --release --example edges_timing -- MODEL.todm[,MODEL2.todm...] FOLDER SHARPEN thin|unthinned [RUNS]`
//!
//! Each image is detected RUNS times (default 3) per model and its fastest run kept; prints
//! the mean and the median of those over the folder's .jpg/.png files, a line per model.
//! With several models the runs alternate between them image by image, so that the VM's
//! drifts in speed (10-20 % from minute to minute here) fall on every model alike.

use anyhow::{bail, Context, Result};
use std::time::Instant;
use tod_core::bundle::Bundle;
use tod_core::edge_forest::{detect, detect_scratch_len, EdgeConfig, EdgeForestModel};
use tod_core::ImageView;

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.len() < 4 {
        bail!(
            "usage: edges_timing MODEL.todm[,MODEL2.todm...] FOLDER SHARPEN thin|unthinned [RUNS]"
        );
    }
    let names: Vec<&str> = args[0].split(',').collect();
    let files = names
        .iter()
        .map(|n| std::fs::read(n).with_context(|| format!("{n}: cannot read")))
        .collect::<Result<Vec<_>>>()?;
    let mut models = Vec::with_capacity(files.len());
    for (bytes, name) in files.iter().zip(&names) {
        let bundle = Bundle::parse(bytes).map_err(|e| anyhow::anyhow!("{name}: {e}"))?;
        let model =
            EdgeForestModel::from_bundle(&bundle).map_err(|e| anyhow::anyhow!("{name}: {e}"))?;
        models.push(model);
    }
    let sharpen: u8 = args[2].parse().context("SHARPEN")?;
    let thin = match args[3].as_str() {
        "thin" => true,
        "unthinned" => false,
        other => bail!("{other}: expected `thin` or `unthinned`"),
    };
    let runs: usize = args.get(4).map_or(Ok(3), |s| s.parse()).context("RUNS")?;
    let cfg = EdgeConfig {
        sharpen,
        thin,
        ..EdgeConfig::default()
    };
    let mut paths: Vec<_> = std::fs::read_dir(&args[1])
        .with_context(|| format!("{}: cannot list", args[1]))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.extension()
                .is_some_and(|x| x.eq_ignore_ascii_case("jpg") || x.eq_ignore_ascii_case("png"))
        })
        .collect();
    paths.sort();
    if paths.is_empty() {
        bail!("{}: no .jpg or .png images", args[1]);
    }
    let mut times = vec![Vec::with_capacity(paths.len()); models.len()];
    for p in &paths {
        let img = tod_host::imageio::read_rgb8(p, None)?;
        let (w, h) = (img.width() as usize, img.height() as usize);
        let rgb: Vec<[u8; 3]> = img.pixels().map(|px| px.0).collect();
        let view = ImageView::new(&rgb, w, h).map_err(|e| anyhow::anyhow!("{e}"))?;
        let mut scratch = vec![0u8; detect_scratch_len(&cfg, w, h)];
        let mut out = vec![0u16; w * h];
        let mut run = |model: &EdgeForestModel<'_>| -> Result<f64> {
            let t = Instant::now();
            detect(model, &cfg, view, &mut scratch, &mut out)
                .map_err(|e| anyhow::anyhow!("{}: {e}", p.display()))?;
            Ok(t.elapsed().as_secs_f64())
        };
        // A warm-up run of each model, then the fastest of `runs`, the models in turn.
        for model in &models {
            run(model)?;
        }
        let mut best = vec![f64::INFINITY; models.len()];
        for _ in 0..runs.max(1) {
            for (b, model) in best.iter_mut().zip(&models) {
                *b = b.min(run(model)?);
            }
        }
        for (t, b) in times.iter_mut().zip(best) {
            t.push(b * 1e3);
        }
    }
    for (name, mut t) in names.iter().zip(times) {
        let mean = t.iter().sum::<f64>() / t.len() as f64;
        t.sort_by(f64::total_cmp);
        let median = t[t.len() / 2];
        println!(
            "{name}: {} images, sharpen {sharpen}, {}: fastest of {runs} per image, mean {mean:.1} ms \
             ({:.1} frames/s), median {median:.1} ms",
            t.len(),
            if thin { "thinned" } else { "unthinned" },
            1e3 / mean
        );
    }
    Ok(())
}
