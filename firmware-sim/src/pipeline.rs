//! The detector call of the frame loop, split into named stages so that every stage's output
//! can be hashed (the golden vectors) and timed.
//!
//! Takes an RGB frame (`[u8; 3]` per pixel, row-major), the parsed edge forest and the edge
//! configuration; gives the edge map before thinning and the thinned edge map (both **u16
//! Q0.16**, `width · height`), borrowed from the caller's scratch, plus one [`StageRecord`]
//! (CRC-32 of the output bytes, start and end time) per [`Stage`].
//!
//! Today the chain is the structured edge forest of spec §2.4, written out step by step with
//! the core's public stage functions, in the same order and with the same buffers as
//! [`tod_core::edge_forest::detect::detect`] (single scale; a test checks the thinned map equals
//! `detect`'s output bit for bit). When the whole detector lands in `tod_core::detector`, its
//! stages (layers, fusion, superpixels, occlusion edges, proposals, regressor, probability map)
//! join the [`Stage`] list here and [`run`] stays the one place that calls the core.

#![forbid(unsafe_code)]

use tod_core::arena::{bytes_for, Arena};
use tod_core::edge_forest::detect::{self as ed, EdgeConfig};
use tod_core::edge_forest::model::EdgeForestModel;
use tod_core::edge_forest::{nms, orient, pad};
use tod_core::{channels, crc32::crc32, triangle, Error, ImageView};

#[cfg(target_endian = "big")]
compile_error!("golden hashes are taken over little-endian buffers");

/// The stages of the frame, in order. Hashes are CRC-32 (`tod_core::crc32`) over the stage's
/// output buffer as little-endian bytes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Stage {
    /// Symmetric padding: RGB `[u8; 3]`, `padded_size` (hash over the padded frame).
    Pad,
    /// Colour smoothed for sharpening: 3 planes `u16` Q8.8 (empty when sharpen = 0).
    Colour,
    /// The 13 edge channels, regular then self-similarity copy, `u16` (formats in
    /// `tod_core::channels`).
    Channels,
    /// Edge votes: `u16` integer counts on the vote grid.
    Votes,
    /// Normalised and cropped edge strength: `u16` Q1.15.
    Normalised,
    /// Smoothed edge map: `u16` Q0.16 (the heat map of the overlay).
    EdgeMap,
    /// Edge orientation: `u16` in π/65536 units.
    Orientation,
    /// Thinned edge map (non-maximum suppression): `u16` Q0.16, `detect`'s output.
    Thinned,
}

/// Every pipeline stage, in execution order.
pub const STAGES: [Stage; 8] = [
    Stage::Pad,
    Stage::Colour,
    Stage::Channels,
    Stage::Votes,
    Stage::Normalised,
    Stage::EdgeMap,
    Stage::Orientation,
    Stage::Thinned,
];

impl Stage {
    /// Short name used in logs and golden-hash lines.
    pub const fn name(self) -> &'static str {
        match self {
            Stage::Pad => "pad",
            Stage::Colour => "colour",
            Stage::Channels => "channels",
            Stage::Votes => "votes",
            Stage::Normalised => "normalised",
            Stage::EdgeMap => "edge_map",
            Stage::Orientation => "orientation",
            Stage::Thinned => "thinned",
        }
    }
}

/// Hash and timing of one stage.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct StageRecord {
    /// CRC-32 of the stage's output bytes.
    pub crc: u32,
    /// Clock ticks spent in the stage (see [`Clock`]).
    pub ticks: u64,
}

/// A monotonic time source: host `Instant`, a target's timer, or a counter.
pub trait Clock {
    /// Current time in ticks.
    fn now(&mut self) -> u64;
    /// Ticks per second (for printing milliseconds).
    fn ticks_per_second(&self) -> u64;
}

/// A clock that always reads 0 (tests, or a target without a timer).
#[derive(Clone, Copy, Debug, Default)]
pub struct NoClock;

impl Clock for NoClock {
    fn now(&mut self) -> u64 {
        0
    }
    fn ticks_per_second(&self) -> u64 {
        1
    }
}

/// The maps a frame leaves in scratch (both **u16 Q0.16**, `width · height`, row-major).
#[derive(Debug)]
pub struct FrameMaps<'a> {
    /// Width of the maps (the frame's).
    pub width: usize,
    /// Height of the maps.
    pub height: usize,
    /// Edge map before thinning.
    pub edges: &'a [u16],
    /// Thinned edge map.
    pub thinned: &'a [u16],
    /// Bytes of scratch the arena handed out (the reserved high-water mark).
    pub scratch_used: usize,
}

/// Scratch bytes [`run`] needs for a `width` x `height` frame.
pub const fn scratch_len(config: &EdgeConfig, width: usize, height: usize) -> usize {
    let (pw, ph) = pad::padded_size(width, height);
    let (vw, vh) = ed::vote_size(pw, ph, tod_core::edge_forest::model::MAX_OUT);
    let n = width * height;
    let colour = if config.sharpen > 0 {
        bytes_for::<u16>(3 * pw * ph)
    } else {
        0
    };
    bytes_for::<[u8; 3]>(pw * ph)
        + channels::scratch_len(pw, ph)
        + colour
        + bytes_for::<u32>(triangle::scratch_len(pw, 1))
        + bytes_for::<u16>(vw * vh)
        + 4 * bytes_for::<u16>(n)
        + bytes_for::<u8>(orient::scratch_len(width, height))
}

fn hash_u16(v: &[u16]) -> u32 {
    crc32(bytemuck::cast_slice(v))
}

/// Runs every [`Stage`] on `rgb` in `scratch` (at least [`scratch_len`] bytes), recording each
/// stage's hash and ticks into `records` (indexed like [`STAGES`]).
///
/// Errors: `ParameterOutOfRange` for the multiscale mode (not staged here) or sharpen > 2,
/// `BufferTooSmall` for a short scratch, and whatever the core's stages return.
pub fn run<'a>(
    model: &EdgeForestModel<'_>,
    config: &EdgeConfig,
    rgb: ImageView<'_, [u8; 3]>,
    scratch: &'a mut [u8],
    clock: &mut impl Clock,
    records: &mut [StageRecord; STAGES.len()],
) -> Result<FrameMaps<'a>, Error> {
    let (w, h) = (rgb.width(), rgb.height());
    if config.multiscale || config.sharpen > 2 || ed::too_large(w, h) {
        return Err(Error::ParameterOutOfRange);
    }
    let needed = scratch_len(config, w, h);
    if scratch.len() < needed {
        return Err(Error::BufferTooSmall {
            needed,
            got: scratch.len(),
        });
    }
    let n = w * h;
    let (pw, ph) = pad::padded_size(w, h);
    let (vw, vh) = ed::vote_size(pw, ph, model.out());
    let mut arena = Arena::new(scratch);
    let padded: &mut [[u8; 3]] = arena.take(pw * ph)?;
    let chn_bytes: &'a mut [u8] = arena.take(channels::scratch_len(pw, ph))?;
    let colour: &mut [u16] = if config.sharpen > 0 {
        arena.take(3 * pw * ph)?
    } else {
        &mut []
    };
    let tmp: &mut [u32] = arena.take(triangle::scratch_len(pw, 1))?;
    let votes: &mut [u16] = arena.take(vw * vh)?;
    let norm: &mut [u16] = arena.take(n)?;
    let edges: &'a mut [u16] = arena.take(n)?;
    let ori: &mut [u16] = arena.take(n)?;
    let ori_scratch: &mut [u8] = arena.take(orient::scratch_len(w, h))?;
    let thinned: &'a mut [u16] = arena.take(n)?;
    let scratch_used = arena.used();

    let mut t = clock.now();
    let mut mark = |clock: &mut dyn FnMut() -> u64, i: usize, crc: u32| {
        let now = clock();
        records[i] = StageRecord {
            crc,
            ticks: now.saturating_sub(t),
        };
        t = now;
    };
    let mut now = || clock.now();

    pad::pad(rgb, padded)?;
    mark(&mut now, 0, crc32(bytemuck::cast_slice(&*padded)));
    let padded = ImageView::new(&*padded, pw, ph)?;

    if config.sharpen > 0 {
        // As in the core: the channels' scratch is free until the channels run.
        let plane: &mut [u16] = Arena::new(&mut *chn_bytes).take(pw * ph)?;
        ed::smooth_rgb(padded, tmp, plane, colour)?;
    }
    mark(&mut now, 1, hash_u16(colour));

    let ch = channels::compute(padded, chn_bytes)?;
    let cn = channels::CHANNELS * ch.width * ch.height;
    let reg = ch.reg.get(..cn).unwrap_or(ch.reg);
    let sim = ch.sim.get(..cn).unwrap_or(ch.sim);
    mark(
        &mut now,
        2,
        tod_core::crc32::crc32_parts(&[bytemuck::cast_slice(reg), bytemuck::cast_slice(sim)]),
    );

    ed::votes(model, &ch, colour, config.sharpen, votes)?;
    mark(&mut now, 3, hash_u16(votes));

    let vote_view = ImageView::new(&*votes, vw, vh)?;
    ed::normalise(model, vote_view, config.sharpen, w, h, norm)?;
    mark(&mut now, 4, hash_u16(norm));

    ed::finish(ImageView::new(&*norm, w, h)?, tmp, edges)?;
    mark(&mut now, 5, hash_u16(edges));

    let ev = ImageView::new(&*edges, w, h)?;
    if config.thin {
        orient::orientation(ev, ori_scratch, ori)?;
        mark(&mut now, 6, hash_u16(ori));
        nms::suppress(ev, ImageView::new(&*ori, w, h)?, &config.nms, thinned)?;
    } else {
        mark(&mut now, 6, hash_u16(&[]));
        thinned.copy_from_slice(edges);
    }
    mark(&mut now, 7, hash_u16(thinned));

    Ok(FrameMaps {
        width: w,
        height: h,
        edges,
        thinned,
        scratch_used,
    })
}
