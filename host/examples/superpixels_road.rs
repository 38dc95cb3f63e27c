//! Draws the core's sticky superpixels over a road frame for the docs:
//! `cargo run --release -p tod-host --example superpixels_road -- [frame] [model] [out]`.
//!
//! Crops rows 300..700 (of 1024, scaled to the frame's height) of the frame (default: the Hanns-Klemm-Straße frame in
//! /work/shared/data/road-frames), computes the edge map with the core's edge forest
//! (default `models/edges-bsds-small.todm`), segments with the default `SuperpixelConfig`
//! (k = 1024) and writes the boundaries in red over the crop (default
//! `docs/superpixels-road.png`).

use anyhow::{anyhow, Context, Result};
use std::path::PathBuf;
use tod_core::superpixels::{scratch_len, segment, SuperpixelConfig};
use tod_core::ImageView;
use tod_host::cmd::edges::{edge_map, read_model};
use tod_host::imageio::read_rgb8;
use tod_host::reference::superpixels::draw_boundaries;

fn main() -> Result<()> {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..");
    let mut args = std::env::args().skip(1);
    let frame = args.next().map(PathBuf::from).unwrap_or_else(|| {
        PathBuf::from(
            "/work/shared/data/road-frames/01_Hanns_Klemm_Str_45_000000_000270_leftImg8bit.jpg",
        )
    });
    let model_path = args
        .next()
        .map(PathBuf::from)
        .unwrap_or_else(|| root.join("models/edges-bsds-small.todm"));
    let out = args
        .next()
        .map(PathBuf::from)
        .unwrap_or_else(|| root.join("docs/superpixels-road.png"));
    let img = read_rgb8(&frame, None)?;
    // Rows 300..700 of a 2048x1024 frame, scaled to the frame's height.
    let (y0, y1) = (img.height() * 300 / 1024, img.height() * 700 / 1024);
    let crop = image::imageops::crop_imm(&img, 0, y0, img.width(), y1 - y0).to_image();
    let bytes = read_model(&model_path)?;
    let bundle = tod_core::bundle::Bundle::parse(&bytes).map_err(|e| anyhow!("{e}"))?;
    let model = tod_core::edge_forest::EdgeForestModel::from_bundle(&bundle)
        .map_err(|e| anyhow!("{}: {e}", model_path.display()))?;
    let edges = edge_map(&model, &Default::default(), &crop)?;
    let (w, h) = (crop.width() as usize, crop.height() as usize);
    let px: Vec<[u8; 3]> = crop.pixels().map(|p| p.0).collect();
    let cfg = SuperpixelConfig::default();
    let mut scratch = vec![0u8; scratch_len(&cfg, w, h)];
    let mut labels = vec![0u16; w * h];
    let t = std::time::Instant::now();
    let n = segment(
        &cfg,
        ImageView::new(&px, w, h).map_err(|e| anyhow!("{e}"))?,
        ImageView::new(edges.as_raw(), w, h).map_err(|e| anyhow!("{e}"))?,
        &mut scratch,
        &mut labels,
    )
    .map_err(|e| anyhow!("{e}"))?;
    println!(
        "{w}x{h}: {n} superpixels in {:.1} ms",
        t.elapsed().as_secs_f64() * 1e3
    );
    let drawn = draw_boundaries(&px, &labels, w, h, [255, 0, 0]);
    let rgb: Vec<u8> = drawn.into_iter().flatten().collect();
    let out_img = image::RgbImage::from_raw(w as u32, h as u32, rgb).context("image size")?;
    out_img
        .save(&out)
        .with_context(|| format!("{}: cannot write", out.display()))?;
    println!("wrote {}", out.display());
    Ok(())
}
