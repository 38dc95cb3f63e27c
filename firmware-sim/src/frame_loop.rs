//! One tick of the firmware: frame in, the full detector, detection message, overlay,
//! per-frame log.
//!
//! Takes a camera frame (RGB `[u8; 3]` view, the bundle's frame size), the caller's static
//! scratch (≥ [`FrameLoop::scratch_len`]: the detector's `tod_core::detector::scratch_len`
//! plus the probability map, u16 Q0.16, and the ranked-box list), a framebuffer's pixels
//! (frame size) and a message buffer of [`MAX_MESSAGE_LEN`] bytes; gives a [`FrameLog`] (stage
//! hashes and ticks, the detector's [`Report`], latency, message length and hash) and leaves
//! the encoded message and the overlay in the caller's buffers. Nothing here allocates; all
//! sizes are checked before the first stage.

#![forbid(unsafe_code)]

use crate::message::{
    distance_cm, Detection, DetectionMessage, FLAG_ATOMIC_EDGES_OVERFLOW, FLAG_DETECTIONS_OVERFLOW,
    FLAG_DETECTOR_ERROR, FLAG_PROPOSALS_OVERFLOW, MAX_DETECTIONS, MAX_MESSAGE_LEN,
};
use crate::overlay::{self, Framebuffer};
use crate::pipeline::{Clock, Recorder, StageRecords};
use core::fmt;
use tod_core::arena::{bytes_for, Arena};
use tod_core::crc32::crc32;
use tod_core::detector::{self, DetectorConfig, Models, Output, Report};
use tod_core::prob_map::ScoredBox;
use tod_core::{Error, ImageView, Rect};

/// What one frame did.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct FrameLog {
    /// Frame counter.
    pub frame_id: u32,
    /// Frame size.
    pub width: usize,
    /// Frame height.
    pub height: usize,
    /// Per-stage hash and ticks, in the order the detector ran them.
    pub stages: StageRecords,
    /// Stages that did not fit [`FrameLog::stages`] (0 with today's detector).
    pub stages_dropped: usize,
    /// The detector's counts and overflows.
    pub report: Report,
    /// Ticks from frame in to message and overlay done (hashing included).
    pub latency_ticks: u64,
    /// Ticks spent hashing the stages.
    pub hash_ticks: u64,
    /// Ticks of message encoding and overlay drawing.
    pub output_ticks: u64,
    /// Ticks per second of the clock used.
    pub ticks_per_second: u64,
    /// Scratch bytes the frame needs ([`FrameLoop::scratch_len`]).
    pub scratch_needed: usize,
    /// Encoded message length in bytes.
    pub message_len: usize,
    /// CRC-32 of the encoded message before its CRC field (the value of that field).
    pub message_crc: u32,
    /// CRC-32 of the overlay's deterministic layers (before the latency line).
    pub overlay_crc: u32,
    /// Detections in the message.
    pub detections: usize,
    /// Message flags.
    pub flags: u8,
}

impl FrameLog {
    fn us(&self, t: u64) -> u64 {
        ticks_us(t, self.ticks_per_second)
    }

    /// Latency in microseconds.
    pub fn latency_us(&self) -> u64 {
        self.us(self.latency_ticks)
    }

    /// Microseconds of stage `i` (in [`FrameLog::stages`] order).
    pub fn stage_us(&self, i: usize) -> u64 {
        self.stages.get(i).map_or(0, |s| self.us(s.ticks))
    }

    /// Writes the golden-hash lines, one per stage then `message` and `overlay`:
    /// `hash frame=<id> stage=<name> crc=<8 hex digits>`.
    pub fn write_golden(&self, out: &mut impl fmt::Write) -> fmt::Result {
        for r in &self.stages {
            writeln!(
                out,
                "hash frame={} stage={} crc={:08x}",
                self.frame_id, r, r.crc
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

    /// Writes the one-line log: `frame=<id> size=WxH latency_us=.. scratch=.. counts..
    /// flags=.. <stage>_us=..`.
    pub fn write_log(&self, out: &mut impl fmt::Write) -> fmt::Result {
        let r = &self.report;
        write!(
            out,
            "frame={} size={}x{} latency_us={} hash_us={} output_us={} scratch_needed={} message_bytes={} boxes={} flags={} regions=",
            self.frame_id,
            self.width,
            self.height,
            self.latency_us(),
            self.us(self.hash_ticks),
            self.us(self.output_ticks),
            self.scratch_needed,
            self.message_len,
            self.detections,
            self.flags,
        )?;
        let layers = self
            .stages
            .iter()
            .filter_map(|s| s.layer)
            .max()
            .map_or(0, |k| usize::from(k) + 1);
        write_list(out, &r.regions[..layers])?;
        write!(out, " atomic_edges=")?;
        write_list(out, &r.atomic_edges[..layers])?;
        write!(
            out,
            " proposals={} ranked={} strong={} overflow_atomic={} overflow_layer_proposals={} overflow_proposals={} overflow_detections={}",
            r.proposals,
            r.detections,
            r.strong,
            r.atomic_edge_overflow,
            r.layer_proposal_overflow,
            r.proposal_overflow,
            r.detection_overflow
        )?;
        for (i, s) in self.stages.iter().enumerate() {
            write!(out, " {}_us={}", s, self.stage_us(i))?;
        }
        writeln!(out)
    }
}

fn write_list(out: &mut impl fmt::Write, v: &[usize]) -> fmt::Result {
    for (i, x) in v.iter().enumerate() {
        if i > 0 {
            out.write_char(',')?;
        }
        write!(out, "{x}")?;
    }
    Ok(())
}

fn ticks_us(t: u64, per_second: u64) -> u64 {
    if per_second == 0 {
        0
    } else {
        (u128::from(t) * 1_000_000 / u128::from(per_second)) as u64
    }
}

/// The frame loop's fixed state: the bundle's models, the detector settings, frame counter.
#[derive(Debug)]
pub struct FrameLoop<'m> {
    /// Every model of the bundle (parsed once at start-up), with its frame size and camera.
    pub models: Models<'m>,
    /// Detector settings and capacities.
    pub config: DetectorConfig,
    /// Id of the next frame.
    pub next_frame: u32,
}

impl<'m> FrameLoop<'m> {
    /// A loop over parsed models with the given detector settings.
    pub fn new(models: Models<'m>, config: DetectorConfig) -> Self {
        Self {
            models,
            config,
            next_frame: 0,
        }
    }

    /// The frame size the bundle was trained for (the only size [`FrameLoop::step`] takes).
    pub fn frame_size(&self) -> (usize, usize) {
        (self.models.config.width, self.models.config.height)
    }

    /// Scratch bytes one frame needs: the detector's scratch, the probability map and the
    /// ranked-box list.
    pub fn scratch_len(&self) -> usize {
        let (w, h) = self.frame_size();
        bytes_for::<u16>(w * h)
            + bytes_for::<ScoredBox>(self.config.prob.max_kept)
            + detector::scratch_len(&self.models, &self.config)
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
            scratch_needed: self.scratch_len(),
            ..Default::default()
        };
        let result = Framebuffer::new(framebuffer, w, h)
            .and_then(|fb| self.detect(frame, scratch, fb, clock, &mut log, &mut msg));
        if let Err(e) = result {
            // Publish an empty message that says so, then report the error.
            msg.detections.clear();
            msg.flags |= FLAG_DETECTOR_ERROR;
            let _ = msg.encode(message);
            return Err(e);
        }
        log.message_len = msg.encode(message).unwrap_or(0);
        // The message's own CRC field (a CRC over the bytes including it would be the
        // constant residue 0x2144DF1C).
        log.message_crc = crc32(
            message
                .get(..log.message_len.saturating_sub(4))
                .unwrap_or(&[]),
        );
        log.detections = msg.detections.len();
        log.flags = msg.flags;
        log.latency_ticks = clock.now().saturating_sub(start);
        if let Ok(mut fb) = Framebuffer::new(framebuffer, w, h) {
            overlay::draw_latency(&mut fb, log.latency_us());
        }
        Ok(log)
    }

    /// The detector with the stage recorder, then the message and the overlay.
    fn detect(
        &self,
        frame: ImageView<'_, [u8; 3]>,
        scratch: &mut [u8],
        mut fb: Framebuffer<'_>,
        clock: &mut impl Clock,
        log: &mut FrameLog,
        msg: &mut DetectionMessage,
    ) -> Result<(), Error> {
        let (w, h) = (frame.width(), frame.height());
        let needed = self.scratch_len();
        if scratch.len() < needed {
            return Err(Error::BufferTooSmall {
                needed,
                got: scratch.len(),
            });
        }
        let mut arena = Arena::new(scratch);
        let prob: &mut [u16] = arena.take(w * h)?;
        let boxes: &mut [ScoredBox] = arena.take(self.config.prob.max_kept)?;
        let rest = arena.take::<u8>(detector::scratch_len(&self.models, &self.config))?;
        let mut rec = Recorder::new(clock, &mut log.stages);
        let report = detector::detect(
            &self.models,
            &self.config,
            frame,
            None,
            rest,
            Output {
                prob: &mut *prob,
                boxes: &mut *boxes,
            },
            &mut |s| rec.observe(s),
        )?;
        log.stages_dropped = rec.dropped;
        log.hash_ticks = rec.hash_ticks;
        let t_out = rec.clock.now();
        log.report = report;
        fill_message(
            msg,
            &report,
            &boxes[..report.detections.min(boxes.len())],
            &self.models,
        );
        let heat = ImageView::new(&*prob, w, h)?;
        overlay::draw(&mut fb, frame, heat, msg)?;
        log.overlay_crc = crc32(bytemuck::cast_slice(fb.pixels()));
        log.output_ticks = rec.clock.now().saturating_sub(t_out);
        Ok(())
    }
}

/// The message of a frame from the detector's result: the ranked boxes scoring above
/// `ProbConfig::min_score` (the ones the probability map sums), best first, at most
/// [`MAX_DETECTIONS`]; each box's distance from the bundle's camera at its bottom edge; the
/// flags from the report's overflow counts.
pub fn fill_message(
    msg: &mut DetectionMessage,
    report: &Report,
    ranked: &[ScoredBox],
    models: &Models<'_>,
) {
    let strong = &ranked[..report.strong.min(ranked.len())];
    for b in strong.iter().take(MAX_DETECTIONS) {
        msg.push_ranked(Detection {
            rect: Rect::new(b.x, b.y, b.w, b.h),
            score: u32::from(b.score),
            distance_cm: distance_cm(&models.config.camera, b.y.saturating_add(b.h)),
        });
    }
    if strong.len() > MAX_DETECTIONS || report.detection_overflow > 0 {
        msg.flags |= FLAG_DETECTIONS_OVERFLOW;
    }
    if report.layer_proposal_overflow
        + report.proposal_overflow
        + report.edge_group_overflow
        + report.affinity_overflow
        > 0
    {
        msg.flags |= FLAG_PROPOSALS_OVERFLOW;
    }
    if report.atomic_edge_overflow > 0 {
        msg.flags |= FLAG_ATOMIC_EDGES_OVERFLOW;
    }
    msg.proposals = report.proposals.min(usize::from(u16::MAX)) as u16;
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
