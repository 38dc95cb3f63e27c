//! Golden vectors of the firmware simulation: the bare-metal builds run under QEMU
//! (`bash scripts/firmware.sh` writes `target/firmware/*.log`) must print exactly the stage
//! hashes the host build computes for the same frame, bundle, settings and frame count: every
//! stage of the full detector (per layer: image, edges, fused, superpixels, atomic edges,
//! occlusion features, occlusion map, proposals; then frame occlusion, proposal features,
//! scores, ranked boxes, probability map), the message and the overlay. A missing log is a
//! failure, not a skip.

use std::path::PathBuf;
use tod_core::detector::{detect, scratch_len, DetectorConfig, Models, Output};
use tod_core::prob_map::ScoredBox;
use tod_firmware_sim::firmware;
use tod_firmware_sim::frame_loop::{frame_from_raw, FrameLoop};
use tod_firmware_sim::message::MAX_MESSAGE_LEN;
use tod_firmware_sim::pipeline::{NoClock, MAX_STAGES};
use tod_firmware_sim::{scene, AARCH64_SCRATCH, DEFAULT_FRAME, M4_FRAME, M4_SCRATCH, SCENE_SEED};

const M4_BUNDLE: &str = "firmware-sim/models/m4-160x120.todm";
const M4_FRAME_FILE: &str = "firmware-sim/frames/m4-160x120.rgb";
const A64_BUNDLE: &str = "models/tod-default.todm";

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

fn host_run(
    bundle: &[u8],
    config: DetectorConfig,
    frame: tod_core::ImageView<'_, [u8; 3]>,
    frames: u32,
    target_scratch: usize,
) -> String {
    let fl = FrameLoop::new(Models::from_bundle(bundle).unwrap(), config);
    let need = fl.scratch_len();
    assert!(
        need <= target_scratch,
        "the target's static scratch ({target_scratch} B) is smaller than scratch_len ({need} B)"
    );
    let mut scratch = vec![0u8; need];
    let mut fb = vec![[0u8; 3]; frame.width() * frame.height()];
    let mut out = String::new();
    firmware::run(
        bundle,
        config,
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
    assert_eq!(h.len(), expected_lines, "host hash lines:\n{host}");
    assert_eq!(q.len(), h.len(), "{name}: hash line count differs:\n{qemu}");
    for (a, b) in h.iter().zip(&q) {
        assert_eq!(a, b, "{name}: host and emulator differ");
    }
    // The message boxes printed by both runs agree too.
    let boxes = |t: &str| -> Vec<String> {
        t.lines()
            .filter(|l| l.starts_with("box "))
            .map(str::to_owned)
            .collect()
    };
    assert_eq!(boxes(host), boxes(&qemu), "{name}: message boxes differ");
}

fn m4_frame(raw: &[u8]) -> tod_core::ImageView<'_, [u8; 3]> {
    frame_from_raw(raw, M4_FRAME.0, M4_FRAME.1).unwrap()
}

#[test]
fn cortex_m4_matches_the_host_bit_for_bit() {
    let raw = read(M4_FRAME_FILE);
    let host = host_run(
        &read(M4_BUNDLE),
        firmware::m4_config(),
        m4_frame(&raw),
        2,
        M4_SCRATCH,
    );
    // One layer: 8 layer stages + 5 frame stages + message + overlay, per frame.
    compare("cortex-m4", &host, 2 * (8 + 5 + 2));
    assert!(
        host.contains("box 0 "),
        "the M4 frame has detections:\n{host}"
    );
}

#[test]
fn aarch64_matches_the_host_bit_for_bit() {
    let (w, h) = (DEFAULT_FRAME.0 as usize, DEFAULT_FRAME.1 as usize);
    let mut px = vec![[0u8; 3]; w * h];
    assert!(scene::draw(w, h, SCENE_SEED, &mut px));
    let frame = tod_core::ImageView::new(&px, w, h).unwrap();
    let host = host_run(
        &read(A64_BUNDLE),
        firmware::aarch64_config(),
        frame,
        1,
        AARCH64_SCRATCH,
    );
    // Four layers.
    compare("aarch64", &host, MAX_STAGES + 2);
}

/// The frame loop runs the core's `detect` unchanged: its probability map and ranked boxes
/// equal a direct call's, and the M4's reduced capacities give the same hashes as the
/// defaults on the M4 frame.
#[test]
fn frame_loop_equals_core_detect() {
    let raw = read(M4_FRAME_FILE);
    let frame = m4_frame(&raw);
    let data = read(M4_BUNDLE);
    let models = Models::from_bundle(&data).unwrap();
    let (w, h) = M4_FRAME;
    let cfg = DetectorConfig::default();
    let mut s = vec![0u8; scratch_len(&models, &cfg)];
    let mut prob = vec![0u16; w * h];
    let mut boxes = vec![ScoredBox::default(); cfg.prob.max_kept];
    let report = detect(
        &models,
        &cfg,
        frame,
        None,
        &mut s,
        Output {
            prob: &mut prob,
            boxes: &mut boxes,
        },
        &mut |_| {},
    )
    .unwrap();
    assert!(report.strong > 0, "{report:?}");

    for config in [firmware::m4_config(), cfg] {
        let mut fl = FrameLoop::new(models, config);
        let mut scratch = vec![0u8; fl.scratch_len()];
        let mut fb = vec![[0u8; 3]; w * h];
        let mut msg = [0u8; MAX_MESSAGE_LEN];
        let log = fl
            .step(frame, &mut scratch, &mut fb, &mut msg, &mut NoClock)
            .unwrap();
        assert_eq!(log.report, report);
        let le: Vec<u8> = prob.iter().flat_map(|v| v.to_le_bytes()).collect();
        let want = tod_core::crc32::crc32(&le);
        let got = log.stages.iter().find(|r| r.to_string() == "probability");
        assert_eq!(got.map(|r| r.crc), Some(want));
        let le: Vec<u8> = boxes[..report.detections]
            .iter()
            .flat_map(|b| {
                [b.x, b.y, b.w, b.h]
                    .into_iter()
                    .flat_map(u32::to_le_bytes)
                    .chain(b.score.to_le_bytes())
                    .chain(b.reserved.to_le_bytes())
            })
            .collect();
        let ranked = tod_core::crc32::crc32(&le);
        let got = log.stages.iter().find(|r| r.to_string() == "ranked");
        assert_eq!(got.map(|r| r.crc), Some(ranked));
        // The message: the strong boxes, best first, with the bundle camera's distance.
        assert_eq!(usize::from(msg[8]), report.strong.min(16));
        let b = &boxes[0];
        let u16at = |o: usize| u16::from_le_bytes([msg[o], msg[o + 1]]);
        assert_eq!(
            [u16at(12), u16at(14), u16at(16), u16at(18)],
            [b.x as u16, b.y as u16, b.w as u16, b.h as u16]
        );
        let d_mm = models.config.camera.distance_mm(b.y + b.h).unwrap();
        assert_eq!(u32::from(u16at(24)), (d_mm + 5) / 10);
        // A scratch one byte short is an error, not a panic.
        let mut short = vec![0u8; fl.scratch_len() - 1];
        assert!(fl
            .step(frame, &mut short, &mut fb, &mut msg, &mut NoClock)
            .is_err());
        assert_eq!(msg[9] & tod_firmware_sim::message::FLAG_DETECTOR_ERROR, 8);
    }
}
