//! Speed of the edge-box search (`tod_core::proposals::propose`) on realistic edge maps: the
//! shipped small forest's thinned edges (`models/edges-bsds-small.todm`) of the real road
//! frame (1024x512, upscaled to 2048x1024), cropped to a 2048x600 near layer and a 400x150 far
//! layer without a prior, and to a 1300x600 layer (frame rows 360..960) with a realistic size
//! prior (one band: centre rows 360..950, H 6..=250, W 6..=500). Not a test.

use criterion::{criterion_group, criterion_main, Criterion};
use std::hint::black_box;
use tod_core::bundle::Bundle;
use tod_core::edge_forest::{detect, detect_scratch_len, orient, EdgeConfig, EdgeForestModel};
use tod_core::layers::LayerFrame;
use tod_core::proposals::prior::encode_into;
use tod_core::proposals::{propose, scratch_len, EdgeBoxConfig, Proposal, SizeBand, SizePrior};
use tod_core::{ImageView, Rect};

const MODEL: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../models/edges-bsds-small.todm"
);
const FRAME: &str =
    "/work/shared/data/road-frames/01_Hanns_Klemm_Str_45_000000_000270_leftImg8bit.jpg";

fn layer(img: &image::RgbImage, r: Rect) -> (Vec<u16>, Vec<u16>) {
    let bytes = std::fs::read(MODEL).expect("model");
    let bundle = Bundle::parse(&bytes).expect("bundle");
    let model = EdgeForestModel::from_bundle(&bundle).expect("forest");
    let (w, h) = (r.w as usize, r.h as usize);
    let px: Vec<[u8; 3]> = (0..h)
        .flat_map(|y| (0..w).map(move |x| (x, y)))
        .map(|(x, y)| img.get_pixel(r.x + x as u32, r.y + y as u32).0)
        .collect();
    let cfg = EdgeConfig::default();
    let mut s = vec![0u8; detect_scratch_len(&cfg, w, h)];
    let mut e = vec![0u16; w * h];
    detect(
        &model,
        &cfg,
        ImageView::new(&px, w, h).unwrap(),
        &mut s,
        &mut e,
    )
    .expect("edges");
    let mut s = vec![0u8; orient::scratch_len(w, h)];
    let mut o = vec![0u16; w * h];
    orient::orientation(ImageView::new(&e, w, h).unwrap(), &mut s, &mut o).expect("orient");
    (e, o)
}

fn bench(c: &mut Criterion) {
    // The stored frame is 1024x512; upscale to Lost and Found size before cropping.
    let img = image::open(FRAME).expect("frame").to_rgb8();
    let img = image::imageops::resize(&img, 2048, 1024, image::imageops::FilterType::Triangle);
    let mut g = c.benchmark_group("proposals");
    g.sample_size(10);
    let mut cfg = EdgeBoxConfig::default();
    if std::env::var("TOD_BENCH_SETUP").is_ok() {
        cfg.min_box_area = 1 << 30;
    }
    let band = SizeBand {
        row_lo: 360,
        row_hi: 950,
        h_lo: 6,
        h_hi: 250,
        w_lo: 6,
        w_hi: 500,
        area_lo: 36,
        area_hi: 125_000,
    };
    let mut prior_bytes = vec![0u8; 28];
    encode_into(&[band], &mut prior_bytes).expect("prior");
    let road_prior = SizePrior::parse(&prior_bytes).expect("prior");
    let only = std::env::var("TOD_BENCH_ONLY").ok();
    for (r, prior, tag) in [
        (Rect::new(374, 360, 1300, 600), Some(&road_prior), "prior"),
        (Rect::new(0, 300, 2048, 600), None, "noprior"),
        (Rect::new(824, 400, 400, 150), None, "noprior"),
    ] {
        if only.as_deref().is_some_and(|o| o != tag) {
            continue;
        }
        let (e, o) = layer(&img, r);
        let (w, h) = (r.w as usize, r.h as usize);
        let frame = LayerFrame { rect: r, shift: 0 };
        let mut scratch = vec![0u8; scratch_len(&cfg, w, h, 1000)];
        let mut out = vec![Proposal::default(); 1000];
        let n = propose(
            &cfg,
            ImageView::new(&e, w, h).unwrap(),
            ImageView::new(&o, w, h).unwrap(),
            &frame,
            prior,
            &mut scratch,
            &mut out,
        )
        .expect("propose");
        if let Ok(d) = std::env::var("TOD_BENCH_DUMP") {
            let txt: String = out[..n.count]
                .iter()
                .map(|p| format!("{} {} {} {} {}\n", p.x, p.y, p.w, p.h, p.score))
                .collect();
            std::fs::write(format!("{d}-{w}x{h}-{tag}.txt"), txt).expect("dump");
        }
        eprintln!(
            "{}x{} {tag}: {} boxes, overflow {}, scratch {} bytes",
            w,
            h,
            n.count,
            n.overflow,
            scratch.len()
        );
        // TOD_BENCH_MIN=n: the fastest of n runs (robust on a loaded machine), no criterion.
        if let Some(runs) = std::env::var("TOD_BENCH_MIN")
            .ok()
            .and_then(|v| v.parse::<u32>().ok())
        {
            // CPU time of this thread (user + system, clock ticks of 10 ms), not wall time.
            let cpu = || -> f64 {
                let st = std::fs::read_to_string("/proc/thread-self/stat").unwrap_or_default();
                let f: Vec<&str> = st
                    .rsplit(')')
                    .next()
                    .unwrap_or("")
                    .split_whitespace()
                    .collect();
                // Fields 14 (utime) and 15 (stime) of stat are 11 and 12 after the name.
                let tick = |i: usize| f.get(i).and_then(|v| v.parse::<f64>().ok()).unwrap_or(0.0);
                (tick(11) + tick(12)) / 100.0
            };
            let c0 = cpu();
            let mut best = f64::MAX;
            for _ in 0..runs {
                let t = std::time::Instant::now();
                let c = propose(
                    &cfg,
                    ImageView::new(&e, w, h).unwrap(),
                    ImageView::new(&o, w, h).unwrap(),
                    &frame,
                    prior,
                    &mut scratch,
                    &mut out,
                );
                best = best.min(t.elapsed().as_secs_f64());
                black_box(c.ok());
            }
            let per = (cpu() - c0) / f64::from(runs) * 1e3;
            eprintln!(
                "{w}x{h}-{tag}: fastest of {runs} runs {:.2} ms wall, mean CPU {per:.1} ms",
                best * 1e3
            );
            continue;
        }
        g.bench_function(format!("{w}x{h}-{tag}"), |b| {
            b.iter(|| {
                propose(
                    &cfg,
                    ImageView::new(&e, w, h).unwrap(),
                    ImageView::new(&o, w, h).unwrap(),
                    &frame,
                    prior,
                    &mut scratch,
                    &mut out,
                )
                .map(|c| black_box(c.count))
            })
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
