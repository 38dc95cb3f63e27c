//! Speed of the fixed-point superpixel and atomic-edge stages (`tod_core::superpixels::segment`,
//! `tod_core::atomic_edges::extract`), single thread, on a 1893x615 frame (the nearest Lost and
//! Found layer) with a synthetic edge map; throughput in pixels. Not a test: nothing asserts a
//! time.

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use std::hint::black_box;
use tod_core::atomic_edges::{self, AtomicEdge};
use tod_core::superpixels::{self, SuperpixelConfig};
use tod_core::ImageView;

fn frame(w: usize, h: usize) -> (Vec<[u8; 3]>, Vec<u16>) {
    let rgb: Vec<[u8; 3]> = (0..w * h)
        .map(|i| {
            let (x, y) = (i % w, i / w);
            let v = (60 + (y * 120) / h + if (x / 40 + y / 30) % 3 == 0 { 70 } else { 0 }) as u8;
            let n = ((i as u32).wrapping_mul(2_654_435_761) >> 28) as u8;
            [v.saturating_add(n), v, v / 2 + 40]
        })
        .collect();
    // Edges on the block borders of the picture, fading over 3 px.
    let e = (0..w * h)
        .map(|i| {
            let (x, y) = (i % w, i / w);
            let d = (x % 40).min(40 - x % 40).min((y % 30).min(30 - y % 30));
            (60000u32 >> (2 * d.min(8))) as u16
        })
        .collect();
    (rgb, e)
}

fn bench(c: &mut Criterion) {
    let (w, h) = (1893usize, 615usize);
    let (rgb, e) = frame(w, h);
    let cfg = SuperpixelConfig::default();
    let mut scratch = vec![0u8; superpixels::scratch_len(&cfg, w, h)];
    let mut labels = vec![0u16; w * h];
    let rv = ImageView::new(&rgb, w, h).unwrap();
    let ev = ImageView::new(&e, w, h).unwrap();
    let mut g = c.benchmark_group("superpixels");
    g.sample_size(10);
    g.throughput(Throughput::Elements((w * h) as u64));
    g.bench_function("segment/1893x615", |b| {
        b.iter(|| black_box(superpixels::segment(&cfg, rv, ev, &mut scratch, &mut labels).unwrap()))
    });
    let n = superpixels::segment(&cfg, rv, ev, &mut scratch, &mut labels).unwrap();
    println!("{n} regions");
    let lv = ImageView::new(&labels, w, h).unwrap();
    let mut s2 = vec![0u8; atomic_edges::scratch_len(w, h, n)];
    let mut ids = vec![0u16; w * h];
    let mut table = vec![AtomicEdge::default(); 8192];
    g.bench_function("atomic_edges/1893x615", |b| {
        b.iter(|| {
            black_box(atomic_edges::extract(lv, n, ev, &mut s2, &mut ids, &mut table).unwrap())
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
