//! Speed of the edge-box search (`tod_core::proposals::propose`) on realistic edge maps: the
//! shipped small forest's thinned edges (`models/edges-bsds-small.todm`) of the real road
//! frame (1024x512, upscaled to 2048x1024), cropped to a 2048x600 near layer and a 400x150 far layer. Not a test.

use criterion::{criterion_group, criterion_main, Criterion};
use std::hint::black_box;
use tod_core::bundle::Bundle;
use tod_core::edge_forest::{detect, detect_scratch_len, orient, EdgeConfig, EdgeForestModel};
use tod_core::layers::LayerFrame;
use tod_core::proposals::{propose, scratch_len, EdgeBoxConfig, Proposal};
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
    let cfg = EdgeBoxConfig::default();
    for r in [Rect::new(0, 300, 2048, 600), Rect::new(824, 400, 400, 150)] {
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
            None,
            &mut scratch,
            &mut out,
        )
        .expect("propose");
        eprintln!(
            "{}x{}: {} boxes, overflow {}, scratch {} bytes",
            w,
            h,
            n.count,
            n.overflow,
            scratch.len()
        );
        g.bench_function(format!("{w}x{h}"), |b| {
            b.iter(|| {
                propose(
                    &cfg,
                    ImageView::new(&e, w, h).unwrap(),
                    ImageView::new(&o, w, h).unwrap(),
                    &frame,
                    None,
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
