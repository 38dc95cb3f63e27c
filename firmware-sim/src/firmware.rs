//! The bare-metal program, target-independent: parse the embedded bundle, run the frame loop
//! on the embedded camera frame `frames` times, print each frame's log line and golden hashes.
//!
//! The targets (`firmware-sim/cortex-m4`, `firmware-sim/aarch64`) supply the static buffers, a
//! [`Clock`] and a `core::fmt::Write` over semihosting; the golden test in `tests/` calls
//! [`run`] on the host with the same inputs and compares the `hash` lines bit for bit.

#![forbid(unsafe_code)]

use crate::frame_loop::FrameLoop;
use crate::message::{MAX_MESSAGE_LEN, SYNTH_CAMERA};
use crate::pipeline::Clock;
use core::fmt::Write;
use tod_core::bundle::Bundle;
use tod_core::edge_forest::model::EdgeForestModel;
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

/// Runs `frames` frames of `frame` through the loop with the model in `bundle`, writing
/// `log ...` and `hash ...` lines to `out`. `scratch` needs
/// [`FrameLoop::scratch_len`] bytes for the frame, `framebuffer` the frame's pixel count.
pub fn run(
    bundle: &[u8],
    frame: ImageView<'_, [u8; 3]>,
    frames: u32,
    scratch: &mut [u8],
    framebuffer: &mut [[u8; 3]],
    out: &mut impl Write,
    clock: &mut impl Clock,
) -> Result<(), RunError> {
    let t0 = clock.now();
    let bundle = Bundle::parse(bundle).map_err(Error::from)?;
    let model = EdgeForestModel::from_bundle(&bundle).map_err(Error::from)?;
    let mut fl = FrameLoop::new(model, SYNTH_CAMERA);
    let parse_ticks = clock.now().saturating_sub(t0);
    writeln!(
        out,
        "start frame={}x{} trees={} nodes={} scratch_len={} scratch_given={} parse_us={}",
        frame.width(),
        frame.height(),
        model.trees(),
        model.nodes(),
        FrameLoop::scratch_len(&fl.config, frame.width(), frame.height()),
        scratch.len(),
        (u128::from(parse_ticks) * 1_000_000 / u128::from(clock.ticks_per_second().max(1))) as u64
    )?;
    let mut message = [0u8; MAX_MESSAGE_LEN];
    for _ in 0..frames {
        let log = fl.step(frame, scratch, framebuffer, &mut message, clock)?;
        write!(out, "log ")?;
        log.write_log(out)?;
        log.write_golden(out)?;
    }
    writeln!(out, "done frames={frames}")?;
    Ok(())
}
