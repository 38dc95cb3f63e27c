//! One tick of the firmware: frame in, detector, detection message, overlay, per-frame log.
//!
//! Takes a camera frame (RGB `[u8; 3]` view), the caller's static scratch (≥
//! [`FrameLoop::scratch_len`]), a framebuffer's pixels (frame size) and a message buffer of
//! [`MAX_MESSAGE_LEN`] bytes; gives a [`FrameLog`] (stage hashes and ticks, latency, scratch
//! reserved, message length and hashes) and leaves the encoded message and the overlay in the
//! caller's buffers. Nothing here allocates; all sizes are checked before the first stage.

#![forbid(unsafe_code)]

use crate::message::{
    CameraModel, DetectionMessage, EDGE_COUNT_THRESHOLD, FLAG_DETECTOR_ERROR, MAX_MESSAGE_LEN,
};
use crate::overlay::{self, Framebuffer};
use crate::pipeline::{self, Clock, FrameMaps, StageRecord, STAGES};
use core::fmt;
use tod_core::crc32::crc32;
use tod_core::edge_forest::detect::EdgeConfig;
use tod_core::edge_forest::model::EdgeForestModel;
use tod_core::{Error, ImageView};

/// What one frame did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct FrameLog {
    /// Frame counter.
    pub frame_id: u32,
    /// Frame size.
    pub width: usize,
    /// Frame height.
    pub height: usize,
    /// Per-stage hash and ticks, indexed like [`STAGES`].
    pub stages: [StageRecord; STAGES.len()],
    /// Ticks from frame in to message and overlay done.
    pub latency_ticks: u64,
    /// Ticks per second of the clock used.
    pub ticks_per_second: u64,
    /// Scratch bytes the stages reserved (arena high-water mark).
    pub scratch_reserved: usize,
    /// Encoded message length in bytes.
    pub message_len: usize,
    /// CRC-32 of the encoded message.
    pub message_crc: u32,
    /// CRC-32 of the overlay's deterministic layers (before the latency line).
    pub overlay_crc: u32,
    /// Detections in the message.
    pub detections: usize,
    /// Message flags.
    pub flags: u8,
}

impl FrameLog {
    /// Latency in microseconds.
    pub fn latency_us(&self) -> u64 {
        ticks_us(self.latency_ticks, self.ticks_per_second)
    }

    /// Microseconds of stage `i`.
    pub fn stage_us(&self, i: usize) -> u64 {
        self.stages
            .get(i)
            .map_or(0, |s| ticks_us(s.ticks, self.ticks_per_second))
    }

    /// Writes the golden-hash lines, one per stage then `message` and `overlay`:
    /// `hash frame=<id> stage=<name> crc=<8 hex digits>`.
    pub fn write_golden(&self, out: &mut impl fmt::Write) -> fmt::Result {
        for (s, r) in STAGES.iter().zip(&self.stages) {
            writeln!(
                out,
                "hash frame={} stage={} crc={:08x}",
                self.frame_id,
                s.name(),
                r.crc
            )?;
        }
        writeln!(
            out,
            "hash frame={} stage=message crc={:08x}",
            self.frame_id, self.message_crc
        )?;
        writeln!(
            out,
            "hash frame={} stage=overlay crc={:08x}",
            self.frame_id, self.overlay_crc
        )
    }

    /// Writes the one-line log: `frame=<id> WxH latency_us=.. scratch=.. msg=.. boxes=..
    /// flags=.. <stage>_us=..`.
    pub fn write_log(&self, out: &mut impl fmt::Write) -> fmt::Result {
        write!(
            out,
            "frame={} size={}x{} latency_us={} scratch_reserved={} message_bytes={} boxes={} flags={}",
            self.frame_id,
            self.width,
            self.height,
            self.latency_us(),
            self.scratch_reserved,
            self.message_len,
            self.detections,
            self.flags
        )?;
        for (i, s) in STAGES.iter().enumerate() {
            write!(out, " {}_us={}", s.name(), self.stage_us(i))?;
        }
        writeln!(out)
    }
}

fn ticks_us(t: u64, per_second: u64) -> u64 {
    if per_second == 0 {
        0
    } else {
        (u128::from(t) * 1_000_000 / u128::from(per_second)) as u64
    }
}

/// The frame loop's fixed state: model, settings, camera geometry, frame counter.
#[derive(Debug)]
pub struct FrameLoop<'m> {
    /// The edge forest (parsed once at start-up from the bundle).
    pub model: EdgeForestModel<'m>,
    /// Edge detection settings.
    pub config: EdgeConfig,
    /// Camera geometry for the distance estimate.
    pub camera: CameraModel,
    /// Id of the next frame.
    pub next_frame: u32,
}

impl<'m> FrameLoop<'m> {
    /// A loop over a parsed model with the default settings and the given camera.
    pub fn new(model: EdgeForestModel<'m>, camera: CameraModel) -> Self {
        Self {
            model,
            config: EdgeConfig::default(),
            camera,
            next_frame: 0,
        }
    }

    /// Scratch bytes one `width` x `height` frame needs.
    pub const fn scratch_len(config: &EdgeConfig, width: usize, height: usize) -> usize {
        pipeline::scratch_len(config, width, height)
    }

    /// The detector call: every stage of [`pipeline::run`], then the detections into `msg`.
    /// Boxes: none until the obstacle stages land (the message format is already complete;
    /// each future box goes through [`DetectionMessage::push_ranked`] with its distance from
    /// [`CameraModel::distance_cm`] of its bottom row).
    fn detect<'s>(
        &self,
        frame: ImageView<'_, [u8; 3]>,
        scratch: &'s mut [u8],
        clock: &mut impl Clock,
        records: &mut [StageRecord; STAGES.len()],
        msg: &mut DetectionMessage,
    ) -> Result<FrameMaps<'s>, Error> {
        let maps = pipeline::run(&self.model, &self.config, frame, scratch, clock, records)?;
        let edges = maps
            .thinned
            .iter()
            .filter(|&&e| e >= EDGE_COUNT_THRESHOLD)
            .count();
        msg.edge_pixels = edges.min(usize::from(u16::MAX)) as u16;
        Ok(maps)
    }

    /// Runs one frame. `framebuffer` must hold `width · height` pixels and `message` is
    /// overwritten with the encoded [`DetectionMessage`] (on a detector error: an empty one
    /// with [`FLAG_DETECTOR_ERROR`], and the error is returned).
    pub fn step(
        &mut self,
        frame: ImageView<'_, [u8; 3]>,
        scratch: &mut [u8],
        framebuffer: &mut [[u8; 3]],
        message: &mut [u8; MAX_MESSAGE_LEN],
        clock: &mut impl Clock,
    ) -> Result<FrameLog, Error> {
        let (w, h) = (frame.width(), frame.height());
        let mut fb = Framebuffer::new(framebuffer, w, h)?;
        let start = clock.now();
        let id = self.next_frame;
        self.next_frame = self.next_frame.wrapping_add(1);
        let mut msg = DetectionMessage {
            frame_id: id,
            width: w.min(usize::from(u16::MAX)) as u16,
            height: h.min(usize::from(u16::MAX)) as u16,
            ..Default::default()
        };
        let mut log = FrameLog {
            frame_id: id,
            width: w,
            height: h,
            ticks_per_second: clock.ticks_per_second(),
            ..Default::default()
        };
        let mut records = [StageRecord::default(); STAGES.len()];
        match self.detect(frame, scratch, clock, &mut records, &mut msg) {
            Ok(maps) => {
                log.scratch_reserved = maps.scratch_used;
                let heat = ImageView::new(maps.edges, w, h)?;
                overlay::draw(&mut fb, frame, heat, &msg)?;
            }
            Err(e) => {
                // Publish an empty message that says so, then report the error.
                msg.flags |= FLAG_DETECTOR_ERROR;
                let _ = msg.encode(message);
                return Err(e);
            }
        }
        log.stages = records;
        log.message_len = msg.encode(message).unwrap_or(0);
        log.message_crc = crc32(message.get(..log.message_len).unwrap_or(&[]));
        log.overlay_crc = crc32(bytemuck::cast_slice(fb.pixels()));
        log.detections = msg.detections.len();
        log.flags = msg.flags;
        log.latency_ticks = clock.now().saturating_sub(start);
        overlay::draw_latency(&mut fb, log.latency_us());
        Ok(log)
    }
}

/// An RGB frame over raw bytes (`3 · width · height`, R G B per pixel, row-major), as the
/// embedded camera frames are stored.
pub fn frame_from_raw(
    bytes: &[u8],
    width: usize,
    height: usize,
) -> Result<ImageView<'_, [u8; 3]>, Error> {
    let n = width
        .checked_mul(height)
        .ok_or(Error::ParameterOutOfRange)?;
    let px: &[[u8; 3]] = bytemuck::cast_slice(bytes.get(..3 * n).ok_or(Error::BufferTooSmall {
        needed: 3 * n,
        got: bytes.len(),
    })?);
    ImageView::new(px, width, height)
}
