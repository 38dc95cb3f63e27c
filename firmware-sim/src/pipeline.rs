//! The golden hashes and times of the detector's stages: an observer for
//! [`tod_core::detector::detect`] that hashes every intermediate result it is shown.
//!
//! Takes each [`Stage`] the detector reports (layer images RGB `[u8; 3]`; edge, fused,
//! occlusion and probability maps **u16 Q0.16**; superpixel labels and atomic-edge ids `u16`;
//! the atomic-edge table; occlusion features `[i32; 20]`; proposals with **Q16.16** scores;
//! proposal features `[i32; 20]`; regressor scores **u16 Q0.16**; ranked boxes) and gives one
//! [`StageRecord`] per stage: which stage, which layer, the CRC-32 (IEEE, as
//! `tod_core::crc32`) of its bytes in little-endian order, and the clock ticks since the
//! previous stage was shown (the stage's compute time, hashing excluded). What each hash
//! covers is listed at [`StageKind`].

#![forbid(unsafe_code)]

use core::fmt;
use heapless::Vec;
use tod_core::crc32::Crc32;
use tod_core::detector::Stage;
use tod_core::layers::MAX_LAYERS;
use tod_core::ImageView;

#[cfg(target_endian = "big")]
compile_error!("golden hashes are taken over little-endian buffers");

/// Stages a frame can report: 8 per layer and 6 frame-level ones.
pub const MAX_STAGES: usize = 8 * MAX_LAYERS + 6;

/// Which intermediate result a record hashes (in the order the detector shows them).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum StageKind {
    /// A layer's working image: its rectangle (x, y, w, h as u32, shift as i8), then the RGB
    /// pixels row by row.
    #[default]
    LayerImage,
    /// R_1's edge map when the other layers' are cut from it, u16 Q0.16.
    SharedEdges,
    /// A layer's own edge map E_k, u16 Q0.16.
    LayerEdges,
    /// A layer's fused edge map Ê_k, u16 Q0.16.
    Fused,
    /// A layer's superpixels: region count (u32), then the u16 labels.
    Superpixels,
    /// A layer's atomic edges: the u16 per-pixel ids, then the `AtomicEdge` table.
    AtomicEdges,
    /// A layer's occlusion features, `[i32; 20]` per atomic edge.
    OcclusionFeatures,
    /// A layer's occlusion edge map O_k, u16 Q0.16.
    Occlusion,
    /// A layer's proposals (`Proposal`: x, y, w, h u32, score Q16.16), frame coordinates.
    LayerProposals,
    /// The frame's occlusion map (maximum over the layers), u16 Q0.16.
    FrameOcclusion,
    /// The pooled proposals, then their `[i32; 20]` features.
    Features,
    /// The regressor's score per pooled proposal, u16 Q0.16.
    Scores,
    /// The ranked boxes (`ScoredBox`: x, y, w, h u32, score u16 Q0.16, reserved u16).
    Ranked,
    /// The probability map, u16 Q0.16.
    Probability,
}

impl StageKind {
    /// Short name used in logs and golden-hash lines (layer stages get an `l<k>_` prefix).
    pub const fn name(self) -> &'static str {
        match self {
            StageKind::LayerImage => "image",
            StageKind::SharedEdges => "shared_edges",
            StageKind::LayerEdges => "edges",
            StageKind::Fused => "fused",
            StageKind::Superpixels => "superpixels",
            StageKind::AtomicEdges => "atomic_edges",
            StageKind::OcclusionFeatures => "occlusion_features",
            StageKind::Occlusion => "occlusion",
            StageKind::LayerProposals => "proposals",
            StageKind::FrameOcclusion => "frame_occlusion",
            StageKind::Features => "features",
            StageKind::Scores => "scores",
            StageKind::Ranked => "ranked",
            StageKind::Probability => "probability",
        }
    }
}

/// Hash and timing of one stage.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct StageRecord {
    /// Which result.
    pub kind: StageKind,
    /// Layer index (0 = nearest) of a layer stage.
    pub layer: Option<u8>,
    /// CRC-32 of the result's bytes.
    pub crc: u32,
    /// Clock ticks from the previous stage's report to this one (see [`Clock`]).
    pub ticks: u64,
}

/// The stage's name, e.g. `l0_edges` or `probability`.
impl fmt::Display for StageRecord {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.layer {
            Some(k) => write!(f, "l{k}_{}", self.kind.name()),
            None => f.write_str(self.kind.name()),
        }
    }
}

/// The records of one frame, in the order the stages ran.
pub type StageRecords = Vec<StageRecord, MAX_STAGES>;

/// A monotonic time source: host `Instant`, a target's timer, or a counter.
pub trait Clock {
    /// Current time in ticks.
    fn now(&mut self) -> u64;
    /// Ticks per second (for printing microseconds).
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

/// Streaming CRC-32 (`tod_core::crc32::Crc32`) with feeders for plain values and strided
/// images.
#[derive(Clone, Copy, Debug, Default)]
pub struct Crc(Crc32);

impl Crc {
    /// Feeds bytes.
    pub fn bytes(self, data: &[u8]) -> Self {
        Self(self.0.update(data))
    }

    /// Feeds a slice of plain values as their little-endian bytes.
    pub fn slice<T: bytemuck::Pod>(self, data: &[T]) -> Self {
        self.bytes(bytemuck::cast_slice(data))
    }

    /// Feeds an image row by row (the stride's gaps are not hashed).
    pub fn image<T: bytemuck::Pod>(self, img: ImageView<'_, T>) -> Self {
        img.rows().fold(self, |c, r| c.slice(r))
    }

    /// The checksum.
    pub fn finish(self) -> u32 {
        self.0.finish()
    }
}

/// The record of one stage, without its time.
pub fn record(stage: &Stage<'_>) -> StageRecord {
    let c = Crc::default();
    let (kind, layer, crc) = match *stage {
        Stage::LayerImage { layer, frame, rgb } => {
            let r = frame.rect;
            let c = c
                .slice(&[r.x, r.y, r.w, r.h])
                .bytes(&frame.shift.to_le_bytes());
            (StageKind::LayerImage, Some(layer), c.image(rgb))
        }
        Stage::SharedEdges { edges } => (StageKind::SharedEdges, None, c.image(edges)),
        Stage::LayerEdges { layer, edges } => (StageKind::LayerEdges, Some(layer), c.image(edges)),
        Stage::Fused { layer, edges } => (StageKind::Fused, Some(layer), c.image(edges)),
        Stage::Superpixels {
            layer,
            labels,
            regions,
        } => {
            let c = c.bytes(&(regions as u32).to_le_bytes()).image(labels);
            (StageKind::Superpixels, Some(layer), c)
        }
        Stage::AtomicEdges {
            layer,
            edge_id,
            table,
        } => (
            StageKind::AtomicEdges,
            Some(layer),
            c.image(edge_id).slice(table),
        ),
        Stage::OcclusionFeatures { layer, features } => {
            (StageKind::OcclusionFeatures, Some(layer), c.slice(features))
        }
        Stage::Occlusion { layer, map } => (StageKind::Occlusion, Some(layer), c.image(map)),
        Stage::LayerProposals { layer, boxes } => {
            (StageKind::LayerProposals, Some(layer), c.slice(boxes))
        }
        Stage::FrameOcclusion { map } => (StageKind::FrameOcclusion, None, c.image(map)),
        Stage::Features { boxes, features } => {
            (StageKind::Features, None, c.slice(boxes).slice(features))
        }
        Stage::Scores { scores } => (StageKind::Scores, None, c.slice(scores)),
        Stage::Ranked { boxes } => (StageKind::Ranked, None, c.slice(boxes)),
        Stage::Probability { map } => (StageKind::Probability, None, c.image(map)),
    };
    StageRecord {
        kind,
        layer: layer.map(|k| k.min(usize::from(u8::MAX)) as u8),
        crc: crc.finish(),
        ticks: 0,
    }
}

/// The observer state of one frame: records every stage into `records` with its ticks.
#[derive(Debug)]
pub struct Recorder<'r, C: Clock> {
    /// The frame's clock.
    pub clock: &'r mut C,
    /// Where the records go (a stage beyond [`MAX_STAGES`] is counted in `dropped`).
    pub records: &'r mut StageRecords,
    /// Stages that did not fit `records` (0 unless the detector grows new stages).
    pub dropped: usize,
    /// Ticks spent hashing (included in the frame's latency, not in the stages').
    pub hash_ticks: u64,
    last: u64,
}

impl<'r, C: Clock> Recorder<'r, C> {
    /// A recorder whose first stage's time counts from now.
    pub fn new(clock: &'r mut C, records: &'r mut StageRecords) -> Self {
        records.clear();
        let last = clock.now();
        Self {
            clock,
            records,
            dropped: 0,
            hash_ticks: 0,
            last,
        }
    }

    /// Records one stage (the detector's observer calls this).
    pub fn observe(&mut self, stage: &Stage<'_>) {
        let t = self.clock.now();
        let mut r = record(stage);
        r.ticks = t.saturating_sub(self.last);
        if self.records.push(r).is_err() {
            self.dropped += 1;
        }
        self.last = self.clock.now();
        self.hash_ticks += self.last.saturating_sub(t);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn streaming_crc_equals_the_core() {
        let data: [u8; 9] = *b"123456789";
        assert_eq!(Crc::default().bytes(&data).finish(), 0xCBF4_3926);
        assert_eq!(
            Crc::default().bytes(&data[..4]).bytes(&data[4..]).finish(),
            tod_core::crc32::crc32(&data)
        );
        // A strided view hashes only its pixels.
        let px: [u16; 6] = [1, 2, 99, 3, 4, 99];
        let v = ImageView::with_stride(&px, 2, 2, 3).unwrap();
        assert_eq!(
            Crc::default().image(v).finish(),
            tod_core::crc32::crc32(bytemuck::cast_slice(&[1u16, 2, 3, 4]))
        );
    }

    #[test]
    fn names_carry_the_layer() {
        let mut s = heapless::String::<32>::new();
        let r = StageRecord {
            kind: StageKind::LayerEdges,
            layer: Some(2),
            ..Default::default()
        };
        core::fmt::write(&mut s, format_args!("{r}")).unwrap();
        assert_eq!(s.as_str(), "l2_edges");
    }
}
