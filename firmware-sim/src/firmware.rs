//! The bare-metal program, target-independent: parse the embedded bundle, run the frame loop
//! on the embedded camera frame `frames` times, print each frame's log line and golden hashes.
//!
//! The targets (`firmware-sim/cortex-m4`, `firmware-sim/aarch64`) supply the bundle, the
//! static buffers, a [`Clock`] and a `core::fmt::Write` over semihosting; the golden test in
//! `tests/` calls [`run`] on the host with the same inputs and compares the `hash` lines bit
//! for bit. [`m4_config`] and [`aarch64_config`] are the detector settings of the two builds.

#![forbid(unsafe_code)]

use crate::frame_loop::FrameLoop;
use crate::message::MAX_MESSAGE_LEN;
use crate::pipeline::Clock;
use core::fmt::Write;
use tod_core::detector::{DetectorConfig, Models};
use tod_core::{Error, ImageView};

/// Errors of a bare-metal run: the detector's, or the output's.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RunError {
    /// A core error (model parse, sizes).
    Core(Error),
    /// The output writer failed.
    Output,
}

impl From<Error> for RunError {
    fn from(e: Error) -> Self {
        RunError::Core(e)
    }
}

impl From<core::fmt::Error> for RunError {
    fn from(_: core::fmt::Error) -> Self {
        RunError::Output
    }
}

/// The Cortex-M4 build's detector settings: the defaults with capacities cut to what a
/// 160 x 120 frame uses, so that the scratch fits the board's 4 MiB data SSRAM next to the
/// framebuffer (`docs/firmware.md` has the numbers). A 19,200-pixel layer asks for 75
/// superpixels (`superpixel_area` 256), so 512 regions and 2048 atomic edges leave a wide
/// margin; 500 proposals per layer and in the pool, 200 ranked boxes. The edge-box search's
/// group and affinity tables (defaults 65536 and 2^19, 6.8 MB of scratch: sized for 2 Mpixel
/// layers) shrink to 4096 groups, 32768 links and 2000 candidates; running out of either
/// table is a detector error (`BufferTooSmall`), not a silent cut.
pub fn m4_config() -> DetectorConfig {
    let d = DetectorConfig::default();
    DetectorConfig {
        edge_boxes: tod_core::proposals::edge_boxes::EdgeBoxConfig {
            max_groups: 4096,
            max_affinities: 32768,
            max_candidates: 2000,
            ..d.edge_boxes
        },
        max_regions: 512,
        max_atomic_edges: 2048,
        proposals_per_layer: 500,
        max_proposals: 500,
        prob: tod_core::prob_map::ProbConfig {
            max_kept: 200,
            ..d.prob
        },
        ..d
    }
}

/// The aarch64 build's detector settings: the defaults (RAM is plentiful on the virt board).
pub fn aarch64_config() -> DetectorConfig {
    DetectorConfig::default()
}

/// Runs `frames` frames of `frame` through the loop with the models of `bundle` and the
/// settings `config`, writing `start ...`, `log ...`, `hash ...` and `done ...` lines to
/// `out`. `scratch` needs [`FrameLoop::scratch_len`] bytes, `framebuffer` the frame's pixel
/// count; the frame must have the bundle's size.
#[allow(clippy::too_many_arguments)]
pub fn run(
    bundle: &[u8],
    config: DetectorConfig,
    frame: ImageView<'_, [u8; 3]>,
    frames: u32,
    scratch: &mut [u8],
    framebuffer: &mut [[u8; 3]],
    out: &mut impl Write,
    clock: &mut impl Clock,
) -> Result<(), RunError> {
    let t0 = clock.now();
    let models = Models::from_bundle(bundle).map_err(Error::from)?;
    let mut fl = FrameLoop::new(models, config);
    let parse_ticks = clock.now().saturating_sub(t0);
    let (w, h) = fl.frame_size();
    writeln!(
        out,
        "start frame={}x{} bundle_frame={w}x{h} layers={} edge_trees={} regressor_trees={} scratch_len={} scratch_given={} parse_us={}",
        frame.width(),
        frame.height(),
        models.config.layers().len(),
        models.edges.trees(),
        models.regressor.map_or(0, |r| r.trees()),
        fl.scratch_len(),
        scratch.len(),
        (u128::from(parse_ticks) * 1_000_000 / u128::from(clock.ticks_per_second().max(1))) as u64
    )?;
    let mut message = [0u8; MAX_MESSAGE_LEN];
    for _ in 0..frames {
        let log = fl.step(frame, scratch, framebuffer, &mut message, clock)?;
        write!(out, "log ")?;
        log.write_log(out)?;
        for d in message_boxes(&message, log.message_len) {
            writeln!(out, "{d}")?;
        }
        log.write_golden(out)?;
    }
    writeln!(out, "done frames={frames}")?;
    Ok(())
}

/// The boxes of an encoded message as printable lines (`box i x y w h score distance`).
fn message_boxes(msg: &[u8], len: usize) -> impl Iterator<Item = BoxLine> + '_ {
    let count = if len >= 16 { usize::from(msg[8]) } else { 0 };
    (0..count).filter_map(move |i| {
        let b = msg.get(12 + 14 * i..26 + 14 * i)?;
        let u16at = |o: usize| u16::from_le_bytes([b[o], b[o + 1]]);
        Some(BoxLine {
            i,
            rect: [u16at(0), u16at(2), u16at(4), u16at(6)],
            score: u32::from_le_bytes([b[8], b[9], b[10], b[11]]),
            distance_cm: u16at(12),
        })
    })
}

struct BoxLine {
    i: usize,
    rect: [u16; 4],
    score: u32,
    distance_cm: u16,
}

impl core::fmt::Display for BoxLine {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        let [x, y, w, h] = self.rect;
        write!(
            f,
            "box {} x={x} y={y} w={w} h={h} score_q16={} distance_cm={}",
            self.i, self.score, self.distance_cm
        )
    }
}
