//! Puts a synthetic frame beside a real road frame of the same size, for docs/synth-vs-real.png.
//!
//! `cargo run --release --example synth_vs_real -- REAL.jpg OUT.png [SEED] [FRAME]`
//!
//! Uses the first training frame from FRAME on that shows a crate taller than 20 cm nearer than 25 m, so the
//! comparison has something on the road like the real frame.

use anyhow::{bail, Context, Result};
use tod_host::synth::config::SynthConfig;
use tod_host::synth::obstacles::Class;
use tod_host::synth::{render_frame, FrameId, Split};

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.len() < 2 {
        bail!("usage: synth_vs_real REAL_IMAGE OUT.png [SEED] [FRAME]");
    }
    let real = tod_host::imageio::read_rgb8(std::path::Path::new(&args[0]), None)?;
    let seed: u64 = args.get(2).map_or(Ok(1), |s| s.parse()).context("SEED")?;
    let index: u64 = args.get(3).map_or(Ok(0), |s| s.parse()).context("FRAME")?;
    let (w, h) = real.dimensions();
    let cfg = SynthConfig::default();
    let near = |f: &tod_host::synth::Frame| {
        f.objects
            .iter()
            .any(|o| o.class == Class::Crate && o.distance_m < 25.0 && o.height_m > 0.2)
    };
    let frame = (index..index + 200)
        .map(|i| {
            let id = FrameId {
                split: Split::Train,
                index: i,
            };
            render_frame(&cfg, w, h, seed, id)
        })
        .find(near)
        .context("no frame with a near obstacle")?;
    let synth = image::RgbImage::from_raw(w, h, frame.rgb).context("frame size")?;
    let mut out = image::RgbImage::new(2 * w + 8, h);
    image::imageops::replace(&mut out, &synth, 0, 0);
    image::imageops::replace(&mut out, &real, i64::from(w + 8), 0);
    tod_host::imageio::write_png(std::path::Path::new(&args[1]), &out)
}
