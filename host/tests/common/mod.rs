//! Helpers of the integration tests that put bundles together by hand.
// Each test crate uses its own subset.
#![allow(dead_code)]

use std::path::PathBuf;
use tod_core::bundle::Bundle;
use tod_core::config::PipelineConfig;
use tod_core::proposals::SizeBand;
use tod_host::synth::{self, config::SynthConfig, FrameId, Split};

/// The workspace root.
pub fn root() -> PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// The bytes of `conf`'s CONF section.
pub fn conf_section(conf: &PipelineConfig) -> Vec<u8> {
    let mut cb = vec![0u8; 128];
    let n = conf.encode(&mut cb).unwrap();
    cb.truncate(n);
    cb
}

/// Section `tag` of the bundle `models/<file>`.
pub fn model_section(file: &str, tag: [u8; 4]) -> Vec<u8> {
    let bytes = std::fs::read(root().join("models").join(file)).unwrap();
    Bundle::parse(&bytes)
        .unwrap()
        .section(tag)
        .unwrap()
        .to_vec()
}

/// One size band admitting every box of a `w` x `h` frame.
pub fn open_band(w: usize, h: usize) -> SizeBand {
    SizeBand {
        row_lo: 0,
        row_hi: h as u16,
        h_lo: 1,
        h_hi: h as u16,
        w_lo: 1,
        w_hi: w as u16,
        area_lo: 1,
        area_hi: (w * h) as u32,
    }
}

/// Test frame `index` of `tod synth` seed `seed` (default scene config) at `w` x `h`, as RGB
/// pixels.
pub fn synth_test_frame(w: u32, h: u32, seed: u64, index: u64) -> Vec<[u8; 3]> {
    let id = FrameId {
        split: Split::Test,
        index,
    };
    let f = synth::render_frame(&SynthConfig::default(), w, h, seed, id);
    f.rgb.chunks(3).map(|p| [p[0], p[1], p[2]]).collect()
}
