//! Single-thread time of the fixed-point edge detector over a folder of images, decoding done
//! first so only `tod_core::edge_forest::detect` is timed (the per-image figure beside
//! OpenCV's in `docs/edges.md`, "Against OpenCV").
//!
//! `cargo run --release --example edges_timing -- MODEL.todm FOLDER SHARPEN thin|unthinned [RUNS]`
//!
//! Each image is detected RUNS times (default 3) and its fastest run kept; prints the mean and
//! the median of those over the folder's .jpg/.png files.

use anyhow::{bail, Context, Result};
use std::time::Instant;
use tod_core::bundle::Bundle;
use tod_core::edge_forest::{detect, detect_scratch_len, EdgeConfig, EdgeForestModel};
use tod_core::ImageView;

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.len() < 4 {
        bail!("usage: edges_timing MODEL.todm FOLDER SHARPEN thin|unthinned [RUNS]");
    }
    let bytes = std::fs::read(&args[0]).with_context(|| format!("{}: cannot read", args[0]))?;
    let bundle = Bundle::parse(&bytes).map_err(|e| anyhow::anyhow!("{}: {e}", args[0]))?;
    let model =
        EdgeForestModel::from_bundle(&bundle).map_err(|e| anyhow::anyhow!("{}: {e}", args[0]))?;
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
    let mut times = Vec::with_capacity(paths.len());
    for p in &paths {
        let img = tod_host::imageio::read_rgb8(p, None)?;
        let (w, h) = (img.width() as usize, img.height() as usize);
        let rgb: Vec<[u8; 3]> = img.pixels().map(|px| px.0).collect();
        let view = ImageView::new(&rgb, w, h).map_err(|e| anyhow::anyhow!("{e}"))?;
        let mut scratch = vec![0u8; detect_scratch_len(&cfg, w, h)];
        let mut out = vec![0u16; w * h];
        // A warm-up run, then the fastest of `runs`.
        detect(&model, &cfg, view, &mut scratch, &mut out)
            .map_err(|e| anyhow::anyhow!("{}: {e}", p.display()))?;
        let mut best = f64::INFINITY;
        for _ in 0..runs.max(1) {
            let t = Instant::now();
            detect(&model, &cfg, view, &mut scratch, &mut out)
                .map_err(|e| anyhow::anyhow!("{}: {e}", p.display()))?;
            best = best.min(t.elapsed().as_secs_f64());
        }
        times.push(best * 1e3);
    }
    let mean = times.iter().sum::<f64>() / times.len() as f64;
    times.sort_by(f64::total_cmp);
    let median = times[times.len() / 2];
    println!(
        "{} images, sharpen {sharpen}, {}: fastest of {runs} per image, mean {mean:.1} ms \
         ({:.1} frames/s), median {median:.1} ms",
        times.len(),
        if thin { "thinned" } else { "unthinned" },
        1e3 / mean
    );
    Ok(())
}
