//! Golden vectors of the core: CRC-32 ([`tod_core::crc32`]) of every stage that
//! [`tod_core::detector::detect`] shows its observer, on fixed inputs, plus the edge stage
//! ([`tod_core::edge_forest::detect::detect`]) and the superpixel affinities
//! ([`tod_core::affinity`], the UCM's `1 − A_st`) on a fixed small image. `tod golden` and
//! `tests/tests/golden.rs` compare them with the checked-in `tests/golden/detector.txt`;
//! only `tod golden --update` rewrites that file.
//!
//! Inputs: the model bundle (default `models/tod-default.todm`); synthetic test frame 0 of
//! seed [`GOLDEN_SEED`] with the default scene config at the bundle's frame size; a
//! [`SMALL_SIZE`] image drawn by [`small_image`] (no randomness).
//!
//! What is hashed: images row by row, each element's bytes little-endian (RGB: 3 bytes);
//! tables element by element, fields in declaration order, little-endian; counts as u64 LE.
//! File format: one line per vector, `<name> 0x<crc32, 8 hex digits> <bytes hashed>`, in
//! the order the stages ran; lines starting with `#` are comments.

use crate::synth::{self, config::SynthConfig, FrameId, Split};
use anyhow::{anyhow, bail, Context, Result};
use std::fmt::Write as _;
use tod_core::affinity;
use tod_core::atomic_edges::AtomicEdge;
use tod_core::detector::{self, DetectorConfig, Models, Output, Stage};
use tod_core::edge_forest::detect::{detect as edge_detect, detect_scratch_len, EdgeConfig};
use tod_core::prob_map::ScoredBox;
use tod_core::{crc32::crc32, ImageView};

/// Seed of the synthetic golden frame.
pub const GOLDEN_SEED: u64 = 6;
/// Size of the fixed small image of the edge vector.
pub const SMALL_SIZE: (usize, usize) = (48, 32);
/// Default location of the checked-in vectors, relative to the repository root.
pub const DEFAULT_FILE: &str = "tests/golden/detector.txt";

/// One golden vector.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Vector {
    /// Stage name, e.g. `detect.fused.2`.
    pub name: String,
    /// CRC-32 of the stage's bytes.
    pub crc: u32,
    /// Bytes hashed.
    pub bytes: usize,
}

/// Bytes of a stage, accumulated before hashing.
#[derive(Default)]
struct Bytes(Vec<u8>);

impl Bytes {
    fn u16s(&mut self, v: impl IntoIterator<Item = u16>) -> &mut Self {
        for x in v {
            self.0.extend_from_slice(&x.to_le_bytes());
        }
        self
    }
    fn u32s(&mut self, v: impl IntoIterator<Item = u32>) -> &mut Self {
        for x in v {
            self.0.extend_from_slice(&x.to_le_bytes());
        }
        self
    }
    fn i32s(&mut self, v: impl IntoIterator<Item = i32>) -> &mut Self {
        for x in v {
            self.0.extend_from_slice(&x.to_le_bytes());
        }
        self
    }
    fn count(&mut self, n: usize) -> &mut Self {
        self.0.extend_from_slice(&(n as u64).to_le_bytes());
        self
    }
    fn map16(&mut self, m: &ImageView<'_, u16>) -> &mut Self {
        for r in m.rows() {
            self.u16s(r.iter().copied());
        }
        self
    }
    fn boxes(&mut self, b: &[ScoredBox]) -> &mut Self {
        for s in b {
            self.u32s([s.x, s.y, s.w, s.h]).u16s([s.score, s.reserved]);
        }
        self
    }
    fn vector(&self, name: String) -> Vector {
        Vector {
            name,
            crc: crc32(&self.0),
            bytes: self.0.len(),
        }
    }
}

fn stage_vector(s: &Stage<'_>) -> Vector {
    let mut b = Bytes::default();
    let name = match s {
        Stage::LayerImage { layer, frame, rgb } => {
            let r = frame.rect;
            b.u32s([r.x, r.y, r.w, r.h]).i32s([i32::from(frame.shift)]);
            for row in rgb.rows() {
                for p in row {
                    b.0.extend_from_slice(p);
                }
            }
            format!("detect.layer_image.{layer}")
        }
        Stage::SharedEdges { edges } => {
            b.map16(edges);
            "detect.shared_edges".to_string()
        }
        Stage::LayerEdges { layer, edges } => {
            b.map16(edges);
            format!("detect.layer_edges.{layer}")
        }
        Stage::Fused { layer, edges } => {
            b.map16(edges);
            format!("detect.fused.{layer}")
        }
        Stage::Superpixels {
            layer,
            labels,
            regions,
        } => {
            b.count(*regions).map16(labels);
            format!("detect.superpixels.{layer}")
        }
        Stage::AtomicEdges {
            layer,
            edge_id,
            table,
        } => {
            b.map16(edge_id);
            for e in *table {
                b.u16s([e.a, e.b]).u32s([e.len]);
            }
            format!("detect.atomic_edges.{layer}")
        }
        Stage::OcclusionFeatures { layer, features } => {
            for f in *features {
                b.i32s(f.iter().copied());
            }
            format!("detect.occlusion_features.{layer}")
        }
        Stage::Occlusion { layer, map } => {
            b.map16(map);
            format!("detect.occlusion.{layer}")
        }
        Stage::LayerProposals { layer, boxes } => {
            for p in *boxes {
                b.u32s([p.x, p.y, p.w, p.h, p.score]);
            }
            format!("detect.layer_proposals.{layer}")
        }
        Stage::FrameOcclusion { map } => {
            b.map16(map);
            "detect.frame_occlusion".into()
        }
        Stage::Features { boxes, features } => {
            for p in *boxes {
                b.u32s([p.x, p.y, p.w, p.h, p.score]);
            }
            for f in *features {
                b.i32s(f.iter().copied());
            }
            "detect.features".into()
        }
        Stage::Scores { scores } => {
            b.u16s(scores.iter().copied());
            "detect.scores".into()
        }
        Stage::Ranked { boxes } => {
            b.boxes(boxes);
            "detect.ranked".into()
        }
        Stage::Probability { map } => {
            b.map16(map);
            "detect.probability".into()
        }
    };
    b.vector(name)
}

/// The fixed small image: a horizontal grey ramp with a bright square and a dark disc
/// (8-bit RGB, row-major, [`SMALL_SIZE`]).
pub fn small_image() -> Vec<[u8; 3]> {
    let (w, h) = SMALL_SIZE;
    let mut px = Vec::with_capacity(w * h);
    for y in 0..h {
        for x in 0..w {
            let ramp = (60 + x * 2) as u8;
            let square = (6..18).contains(&x) && (8..22).contains(&y);
            let (dx, dy) = (x as i64 - 33, y as i64 - 16);
            let disc = dx * dx + dy * dy <= 64;
            px.push(if square {
                [230, 220, 200]
            } else if disc {
                [20, 30, 45]
            } else {
                [ramp, ramp, ramp.saturating_add(10)]
            });
        }
    }
    px
}

/// Computes every golden vector for `bundle` (the bytes of a complete `.todm`).
pub fn compute(bundle: &[u8]) -> Result<Vec<Vector>> {
    let models = Models::from_bundle(bundle).map_err(|e| anyhow!("model bundle: {e}"))?;
    let (w, h) = (models.config.width, models.config.height);
    let mut out = vec![Vector {
        name: "input.bundle".into(),
        crc: crc32(bundle),
        bytes: bundle.len(),
    }];
    let frame = synth::render_frame(
        &SynthConfig::default(),
        w as u32,
        h as u32,
        GOLDEN_SEED,
        FrameId {
            split: Split::Test,
            index: 0,
        },
    );
    out.push(Vector {
        name: "input.frame".into(),
        crc: crc32(&frame.rgb),
        bytes: frame.rgb.len(),
    });
    let px: Vec<[u8; 3]> = frame
        .rgb
        .chunks_exact(3)
        .map(|c| [c[0], c[1], c[2]])
        .collect();
    let view = ImageView::new(&px, w, h).map_err(|e| anyhow!("golden frame: {e}"))?;
    let cfg = DetectorConfig::default();
    let mut scratch = vec![0u8; detector::scratch_len(&models, &cfg)];
    let mut prob = vec![0u16; w * h];
    let mut boxes = vec![ScoredBox::default(); cfg.prob.max_kept];
    let report = detector::detect(
        &models,
        &cfg,
        view,
        None,
        &mut scratch,
        Output {
            prob: &mut prob,
            boxes: &mut boxes,
        },
        &mut |s| out.push(stage_vector(s)),
    )
    .map_err(|e| anyhow!("detect on the golden frame: {e}"))?;
    let mut b = Bytes::default();
    b.u16s(prob.iter().copied());
    out.push(b.vector("detect.output.prob".into()));
    let mut b = Bytes::default();
    b.boxes(&boxes[..report.detections.min(boxes.len())]);
    out.push(b.vector("detect.output.boxes".into()));
    let mut b = Bytes::default();
    for n in report.regions.iter().chain(&report.atomic_edges) {
        b.count(*n);
    }
    for n in [
        report.atomic_edge_overflow,
        report.layer_proposal_overflow,
        report.proposal_overflow,
        report.proposals,
        report.detections,
        report.strong,
        report.detection_overflow,
    ] {
        b.count(n);
    }
    out.push(b.vector("detect.report".into()));

    // The edge stage alone on the small image.
    let small = small_image();
    let mut b = Bytes::default();
    for p in &small {
        b.0.extend_from_slice(p);
    }
    out.push(b.vector("input.small".into()));
    let (sw, sh) = SMALL_SIZE;
    let sv = ImageView::new(&small, sw, sh).map_err(|e| anyhow!("small image: {e}"))?;
    for (name, ecfg) in [
        ("edges.small.thin", EdgeConfig::default()),
        (
            "edges.small.soft",
            EdgeConfig {
                thin: false,
                ..EdgeConfig::default()
            },
        ),
    ] {
        let mut s = vec![0u8; detect_scratch_len(&ecfg, sw, sh)];
        let mut map = vec![0u16; sw * sh];
        edge_detect(&models.edges, &ecfg, sv, &mut s, &mut map)
            .map_err(|e| anyhow!("edges on the small image: {e}"))?;
        let mut b = Bytes::default();
        b.u16s(map.iter().copied());
        out.push(b.vector(name.into()));
    }
    out.push(small_affinities(&models, sv)?);
    Ok(out)
}

/// The affinity stage on the small image: its three drawn regions (background, square,
/// disc) as the labels, their two atomic edges, the strengths `1 − A_st`.
fn small_affinities(models: &Models<'_>, sv: ImageView<'_, [u8; 3]>) -> Result<Vector> {
    let (sw, sh) = (sv.width(), sv.height());
    let labels: Vec<u16> = small_image()
        .iter()
        .map(|p| match p {
            [230, 220, 200] => 1,
            [20, 30, 45] => 2,
            _ => 0,
        })
        .collect();
    let table = [
        AtomicEdge { a: 0, b: 1, len: 1 },
        AtomicEdge { a: 0, b: 2, len: 1 },
    ];
    let mut s = vec![0u8; affinity::scratch_len(sw, sh, table.len())];
    let mut strength = [0u16; 2];
    let lv = ImageView::new(&labels, sw, sh).map_err(|e| anyhow!("small labels: {e}"))?;
    affinity::boundary_strength(&models.edges, sv, lv, &table, &mut s, &mut strength)
        .map_err(|e| anyhow!("affinities on the small image: {e}"))?;
    let mut b = Bytes::default();
    b.u16s(strength);
    Ok(b.vector("affinity.small".into()))
}

/// The file text of `vectors`.
pub fn to_text(vectors: &[Vector], bundle_name: &str) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "# Golden vectors of tod-core: CRC-32 per stage of detector::detect on synthetic test frame 0\n\
         # of seed {GOLDEN_SEED} (default scene config) with {bundle_name}, and the edge stage on a fixed\n\
         # {}x{} image. Regenerate ONLY with `tod golden --update` (docs/regression.md).\n\
         # <name> <crc32> <bytes hashed>",
        SMALL_SIZE.0, SMALL_SIZE.1
    );
    for v in vectors {
        let _ = writeln!(s, "{} 0x{:08x} {}", v.name, v.crc, v.bytes);
    }
    s
}

/// Parses the file text.
pub fn parse(text: &str) -> Result<Vec<Vector>> {
    text.lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty() && !l.starts_with('#'))
        .map(|(i, l)| {
            let f: Vec<&str> = l.split_whitespace().collect();
            let [name, crc, bytes] = f.as_slice() else {
                bail!(
                    "line {}: expected `<name> 0x<crc32> <bytes>`, got {l:?}",
                    i + 1
                );
            };
            let crc = crc
                .strip_prefix("0x")
                .and_then(|c| u32::from_str_radix(c, 16).ok())
                .with_context(|| format!("line {}: bad CRC {crc:?}", i + 1))?;
            let bytes = bytes
                .parse()
                .with_context(|| format!("line {}: bad byte count {bytes:?}", i + 1))?;
            Ok(Vector {
                name: name.to_string(),
                crc,
                bytes,
            })
        })
        .collect()
}

/// Names of the vectors that differ, were added or went away, in stage order, each with a
/// short reason.
pub fn differences(expected: &[Vector], got: &[Vector]) -> Vec<String> {
    let mut out = Vec::new();
    for g in got {
        match expected.iter().find(|e| e.name == g.name) {
            None => out.push(format!("{} (new stage)", g.name)),
            Some(e) if e != g => out.push(format!(
                "{} (0x{:08x} {} B → 0x{:08x} {} B)",
                g.name, e.crc, e.bytes, g.crc, g.bytes
            )),
            Some(_) => {}
        }
    }
    for e in expected {
        if !got.iter().any(|g| g.name == e.name) {
            out.push(format!("{} (no longer produced)", e.name));
        }
    }
    out
}

/// The check: `Ok` when `got` equals `expected`, else an error naming the first stage that
/// differs (and whether only the inputs changed) and how many differ.
pub fn check(expected: &[Vector], got: &[Vector]) -> Result<()> {
    let d = differences(expected, got);
    let Some(first) = d.first() else {
        return Ok(());
    };
    let hint = if first.starts_with("input.") {
        " — an input changed (the bundle or the synthetic generator), not necessarily the core"
    } else {
        ""
    };
    bail!(
        "golden vectors differ: first stage that differs: {first}{hint}; {} of {} vectors differ: {}; \
         if the change is intended, run `tod golden --update` and commit tests/golden/detector.txt",
        d.len(),
        expected.len().max(got.len()),
        d.join(", ")
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn text_round_trip_and_first_difference() {
        let v = vec![
            Vector {
                name: "a".into(),
                crc: 1,
                bytes: 4,
            },
            Vector {
                name: "b".into(),
                crc: 0xdead_beef,
                bytes: 8,
            },
        ];
        let t = to_text(&v, "x.todm");
        assert_eq!(parse(&t).unwrap(), v);
        assert!(check(&v, &v).is_ok());
        let mut w = v.clone();
        w[1].crc = 2;
        let e = format!("{}", check(&v, &w).unwrap_err());
        assert!(
            e.contains("first stage that differs: b (0xdeadbeef 8 B → 0x00000002 8 B)"),
            "{e}"
        );
        assert!(parse("a 12 4").is_err());
        assert!(parse("a 0x1").is_err());
    }

    #[test]
    fn small_image_is_fixed() {
        let px = small_image();
        assert_eq!(px.len(), SMALL_SIZE.0 * SMALL_SIZE.1);
        assert_eq!(px[0], [60, 60, 70]);
        assert_eq!(px[10 * SMALL_SIZE.0 + 10], [230, 220, 200]);
        assert_eq!(px[16 * SMALL_SIZE.0 + 33], [20, 30, 45]);
    }
}
