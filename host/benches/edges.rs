//! Speed of the fixed-point edge detector (`tod_core::edge_forest::detect`): frames per second
//! at BSDS size (481x321) and Mpixel/s at Lost and Found size (2048x1024), with the shipped
//! trained forest (`models/edges-bsds.todm`, 8 trees, 4 evaluated per location) and a
//! synthetic forest of 8 full trees of depth 12. Not a test: nothing asserts a time.
//!
//! The `bsds-100007` group runs the trained forest on a real BSDS500 test image (read from
//! `../shared/data/bsds500`, skipped with a note when that folder is absent), unthinned too:
//! the case `scripts/opencv-edges.sh` times in OpenCV with the same trees; and at the default
//! settings with 1, 2 and 3 trees per location instead of 4.

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use std::hint::black_box;
use tod_core::bundle::Bundle;
use tod_core::edge_forest::{detect, detect_scratch_len, EdgeConfig, EdgeForestModel};
use tod_core::ImageView;
use tod_host::edges::encode;
use tod_host::reference::edges::synthetic_forest;

/// The shipped model, read at bench start.
const TRAINED: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../models/edges-bsds.todm");

fn frame(w: usize, h: usize) -> Vec<[u8; 3]> {
    (0..w * h)
        .map(|i| {
            let (x, y) = (i % w, i / w);
            let v = (60 + (y * 120) / h + if (x / 40 + y / 30) % 3 == 0 { 70 } else { 0 }) as u8;
            let n = ((i as u32).wrapping_mul(2_654_435_761) >> 28) as u8;
            [v.saturating_add(n), v, v / 2 + 40]
        })
        .collect()
}

fn bench(c: &mut Criterion) {
    let sample = frame(160, 120);
    let forest = synthetic_forest(5, 8, 12, &sample, 160, 120);
    let synthetic = encode::encode(&forest).expect("encodes");
    let trained = std::fs::read(TRAINED).expect("reads the shipped model");
    let bundle = Bundle::parse(&trained).expect("bundle");
    let models = [
        (
            "synthetic",
            EdgeForestModel::parse(&synthetic).expect("parses"),
        ),
        (
            "trained",
            EdgeForestModel::from_bundle(&bundle).expect("parses"),
        ),
    ];
    let mut g = c.benchmark_group("edges");
    g.sample_size(10);
    for (model_name, model) in &models {
        for &(w, h, name) in &[(481usize, 321usize, "481x321"), (2048, 1024, "2048x1024")] {
            let rgb = frame(w, h);
            let view = ImageView::new(&rgb, w, h).expect("view");
            for (tag, cfg) in [
                ("sharpen2", EdgeConfig::default()),
                (
                    "sharpen0",
                    EdgeConfig {
                        sharpen: 0,
                        ..EdgeConfig::default()
                    },
                ),
                (
                    "sharpen2-unthinned",
                    EdgeConfig {
                        thin: false,
                        ..EdgeConfig::default()
                    },
                ),
            ] {
                if w > 1000 && !cfg.thin {
                    continue;
                }
                let mut scratch = vec![0u8; detect_scratch_len(&cfg, w, h)];
                let mut out = vec![0u16; w * h];
                g.throughput(if w > 1000 {
                    Throughput::Elements((w * h) as u64)
                } else {
                    Throughput::Elements(1)
                });
                g.bench_function(format!("{model_name}/{name}/{tag}"), |b| {
                    b.iter(|| {
                        detect(model, &cfg, view, &mut scratch, &mut out).expect("detects");
                        black_box(&out);
                    })
                });
            }
        }
    }
    // The channel stage alone on the padded BSDS-size frame, for the split of the time.
    let (pw, ph) = tod_core::edge_forest::pad::padded_size(481, 321);
    let rgb = frame(pw, ph);
    let view = ImageView::new(&rgb, pw, ph).expect("view");
    let mut scratch = vec![0u8; tod_core::channels::scratch_len(pw, ph)];
    g.throughput(Throughput::Elements(1));
    g.bench_function("481x321/channels-only", |b| {
        b.iter(|| {
            let c = tod_core::channels::compute(view, &mut scratch).expect("channels");
            black_box(c.reg.len());
        })
    });
    g.finish();
    real_image(c, &models[1].1);
}

/// A BSDS500 test image, read when the shared data folder is present.
const BSDS_IMAGE: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../../shared/data/bsds500/images/test/100007.jpg"
);

/// The trained forest on a real image, thinned and unthinned, at sharpening 0, 1 and 2.
fn real_image(c: &mut Criterion, model: &EdgeForestModel<'_>) {
    let img = match image::open(BSDS_IMAGE) {
        Ok(img) => img.to_rgb8(),
        Err(e) => {
            eprintln!("{BSDS_IMAGE}: {e}; the bsds-100007 group is skipped");
            return;
        }
    };
    let (w, h) = (img.width() as usize, img.height() as usize);
    let rgb: Vec<[u8; 3]> = img.pixels().map(|p| p.0).collect();
    let view = ImageView::new(&rgb, w, h).expect("view");
    let mut g = c.benchmark_group("edges");
    g.sample_size(10);
    g.throughput(Throughput::Elements(1));
    for sharpen in [0u8, 1, 2] {
        for thin in [true, false] {
            let cfg = EdgeConfig {
                sharpen,
                thin,
                ..EdgeConfig::default()
            };
            let mut scratch = vec![0u8; detect_scratch_len(&cfg, w, h)];
            let mut out = vec![0u16; w * h];
            let tag = if thin { "" } else { "-unthinned" };
            g.bench_function(format!("trained/bsds-100007/sharpen{sharpen}{tag}"), |b| {
                b.iter(|| {
                    detect(model, &cfg, view, &mut scratch, &mut out).expect("detects");
                    black_box(&out);
                })
            });
        }
    }
    // Fewer trees per location than the bundle's 4, at the default settings (sharpen 2,
    // thinned): the speed side of `docs/edges.md`, "Trees per location".
    let cfg = EdgeConfig::default();
    let mut scratch = vec![0u8; detect_scratch_len(&cfg, w, h)];
    let mut out = vec![0u16; w * h];
    for n in 1..model.trees_per_location() {
        let fewer = model.with_trees_per_location(n).expect("fewer trees");
        g.bench_function(format!("trained/bsds-100007/sharpen2/trees{n}"), |b| {
            b.iter(|| {
                detect(&fewer, &cfg, view, &mut scratch, &mut out).expect("detects");
                black_box(&out);
            })
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
