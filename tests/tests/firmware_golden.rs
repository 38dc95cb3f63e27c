//! Golden vectors of the firmware simulation: the bare-metal builds run under QEMU
//! (`bash scripts/firmware.sh` writes `target/firmware/*.log`) must print exactly the stage
//! hashes the host build computes for the same frame, model and frame count. A missing log is
//! a failure, not a skip.

use std::path::PathBuf;
use tod_core::bundle::Bundle;
use tod_core::edge_forest::detect::{detect, detect_scratch_len, EdgeConfig};
use tod_core::edge_forest::model::EdgeForestModel;
use tod_firmware_sim::firmware;
use tod_firmware_sim::frame_loop::{frame_from_raw, FrameLoop};
use tod_firmware_sim::pipeline::{self, NoClock, StageRecord, STAGES};
use tod_firmware_sim::{scene, DEFAULT_FRAME, M4_FRAME, SCENE_SEED};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn read(rel: &str) -> Vec<u8> {
    let p = root().join(rel);
    std::fs::read(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

fn hash_lines(text: &str) -> Vec<String> {
    text.lines()
        .filter(|l| l.starts_with("hash "))
        .map(str::to_owned)
        .collect()
}

fn qemu_log(name: &str) -> String {
    let p = root().join("target/firmware").join(format!("{name}.log"));
    std::fs::read_to_string(&p).unwrap_or_else(|e| {
        panic!(
            "{}: {e}\nthe QEMU output is missing: run `bash scripts/firmware.sh` (scripts/test.sh does)",
            p.display()
        )
    })
}

fn host_run(bundle: &[u8], frame: tod_core::ImageView<'_, [u8; 3]>, frames: u32) -> String {
    let cfg = EdgeConfig::default();
    let mut scratch = vec![0u8; FrameLoop::scratch_len(&cfg, frame.width(), frame.height())];
    let mut fb = vec![[0u8; 3]; frame.width() * frame.height()];
    let mut out = String::new();
    firmware::run(
        bundle,
        frame,
        frames,
        &mut scratch,
        &mut fb,
        &mut out,
        &mut NoClock,
    )
    .unwrap();
    out
}

fn compare(name: &str, host: &str, expected_lines: usize) {
    let qemu = qemu_log(name);
    assert!(
        qemu.contains("\ndone frames="),
        "{name}: run did not finish:\n{qemu}"
    );
    let (h, q) = (hash_lines(host), hash_lines(&qemu));
    assert_eq!(h.len(), expected_lines, "host hash lines");
    assert_eq!(q.len(), h.len(), "{name}: hash line count differs:\n{qemu}");
    for (a, b) in h.iter().zip(&q) {
        assert_eq!(a, b, "{name}: host and emulator differ");
    }
}

#[test]
fn cortex_m4_matches_the_host_bit_for_bit() {
    let raw = read("firmware-sim/frames/m4-160x120.rgb");
    let frame = frame_from_raw(&raw, M4_FRAME.0, M4_FRAME.1).unwrap();
    let host = host_run(&read("models/edges-bsds-small.todm"), frame, 2);
    compare("cortex-m4", &host, 2 * (STAGES.len() + 2));
}

#[test]
fn aarch64_matches_the_host_bit_for_bit() {
    let (w, h) = (DEFAULT_FRAME.0 as usize, DEFAULT_FRAME.1 as usize);
    let mut px = vec![[0u8; 3]; w * h];
    assert!(scene::draw(w, h, SCENE_SEED, &mut px));
    let frame = tod_core::ImageView::new(&px, w, h).unwrap();
    let host = host_run(&read("models/edges-bsds.todm"), frame, 1);
    compare("aarch64", &host, STAGES.len() + 2);
}

/// The staged pipeline is the core's `detect`, stage for stage: same thinned map.
#[test]
fn staged_pipeline_equals_core_detect() {
    let raw = read("firmware-sim/frames/m4-160x120.rgb");
    let (w, h) = M4_FRAME;
    let frame = frame_from_raw(&raw, w, h).unwrap();
    let data = read("models/edges-bsds-small.todm");
    let bundle = Bundle::parse(&data).unwrap();
    let model = EdgeForestModel::from_bundle(&bundle).unwrap();
    let cfg = EdgeConfig::default();
    let mut s1 = vec![0u8; detect_scratch_len(&cfg, w, h)];
    let mut want = vec![0u16; w * h];
    detect(&model, &cfg, frame, &mut s1, &mut want).unwrap();
    let mut s2 = vec![0u8; pipeline::scratch_len(&cfg, w, h)];
    let mut rec = [StageRecord::default(); STAGES.len()];
    let maps = pipeline::run(&model, &cfg, frame, &mut s2, &mut NoClock, &mut rec).unwrap();
    assert_eq!(maps.thinned, &want[..]);
    assert!(want.iter().any(|&v| v > 0), "the frame has edges");
    // A scratch one byte short is an error, not a panic.
    let mut short = vec![0u8; pipeline::scratch_len(&cfg, w, h) - 1];
    assert!(pipeline::run(&model, &cfg, frame, &mut short, &mut NoClock, &mut rec).is_err());
}
