//! Speed of the whole fixed-point chain (`tod_core::detector::detect`) on one 2048x1024
//! synthetic road frame with the shipped bundle (`models/tod-default.todm`), single thread.
//! Per-stage times come from `tod bench`, which reads the detector's stage callbacks. Not a
//! test: nothing asserts a time.

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use std::hint::black_box;
use tod_core::detector::{detect, scratch_len, DetectorConfig, Models, Output};
use tod_core::prob_map::ScoredBox;
use tod_core::ImageView;
use tod_host::synth::{config::SynthConfig, render_frame, FrameId, Split};

const BUNDLE: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../models/tod-default.todm");

fn bench(c: &mut Criterion) {
    let bytes = std::fs::read(BUNDLE).expect("reads the shipped bundle");
    let models = Models::from_bundle(&bytes).expect("parses");
    let (w, h) = (models.config.width, models.config.height);
    let id = FrameId {
        split: Split::Test,
        index: 0,
    };
    let frame = render_frame(&SynthConfig::default(), w as u32, h as u32, 1, id);
    let rgb: Vec<[u8; 3]> = frame
        .rgb
        .chunks_exact(3)
        .map(|p| [p[0], p[1], p[2]])
        .collect();
    let view = ImageView::new(&rgb, w, h).expect("view");
    let cfg = DetectorConfig::default();
    let mut scratch = vec![0u8; scratch_len(&models, &cfg)];
    let mut prob = vec![0u16; w * h];
    let mut boxes = vec![ScoredBox::default(); cfg.prob.max_kept];
    let mut g = c.benchmark_group("pipeline");
    g.sample_size(10);
    g.throughput(Throughput::Elements((w * h) as u64));
    g.bench_function(format!("{w}x{h}"), |b| {
        b.iter(|| {
            detect(
                &models,
                &cfg,
                view,
                None,
                &mut scratch,
                Output {
                    prob: &mut prob,
                    boxes: &mut boxes,
                },
                &mut |_| {},
            )
            .expect("detects");
            black_box(&prob);
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
