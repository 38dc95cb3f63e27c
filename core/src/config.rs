//! The bundle's configuration section (`CONF`): the frame size the models were trained for,
//! the camera model used to turn an image row into a distance, and the pseudo-distance layers
//! (spec §1) with the fusion mode (spec §0).
//!
//! Layout (little-endian, `docs/model-format.md`):
//!
//! | offset | type | field |
//! |---|---|---|
//! | 0 | u32 | section version (1) |
//! | 4 | u16, u16 | frame width, height (pixels) |
//! | 8 | u32 | focal length, pixels, **Q16.16** |
//! | 12 | u32 | camera height above the road, millimetres |
//! | 16 | i32 | horizon row, frame rows, **Q16.16** |
//! | 20 | u8 | layer count K (1..=4) |
//! | 21 | u8 | fusion mode: 0 far to near (paper), 1 crop of the fully fused map (release) |
//! | 22 | u8 | flags: bit 0 = plain edges (no occlusion classifier: O_k = Ê_k, the baseline); bit 1 = UCM contours (the release blend's U is the ultrametric contour map, `crate::ucm`); bit 2 = the UCM's boundary strength is `1 − A_st` from the edge forest's leaf segmentations (`crate::affinity`; only with bit 1); bit 3 = fused floor (each layer's occlusion map is at least its fused edge map, pixel by pixel; not with bit 0) |
//! | 23 | u8 | reserved, 0 |
//! | 24 + 20k | 4 x u32, i8, 3 x u8 | layer k (near to far): x, y, w, h, scale shift, reserved 0 |
//!
//! [`PipelineConfig::parse`] checks that every layer is non-empty, lies inside the frame, is
//! nested in the previous one (R_1 ⊃ R_2 ⊃ …) and has a shift in −1..=1.

use crate::bundle::{read_i32, read_u16, read_u32, Bundle};
use crate::edge_forest::detect::MAX_SIDE;
use crate::error::ModelError;
use crate::layers::{LayerFrame, MAX_LAYERS};
use crate::Rect;

/// The section's tag.
pub const TAG: [u8; 4] = *b"CONF";
/// Section version this build reads.
pub const SECTION_VERSION: u32 = 1;
/// Bytes before the layer records.
pub const HEADER_LEN: usize = 24;
/// Bytes of one layer record.
pub const LAYER_LEN: usize = 20;
/// Flags bit: the plain-edges baseline ([`PipelineConfig::plain_edges`]).
pub const FLAG_PLAIN_EDGES: u8 = 1;
/// Flags bit: UCM contours in the release blend ([`PipelineConfig::ucm_contours`]).
pub const FLAG_UCM_CONTOURS: u8 = 2;
/// Flags bit: the UCM's boundary strength from the forest's affinities
/// ([`PipelineConfig::ucm_affinity`]); only with [`FLAG_UCM_CONTOURS`].
pub const FLAG_UCM_AFFINITY: u8 = 4;
/// Flags bit: the occlusion map is floored by the fused edges
/// ([`PipelineConfig::fused_floor`]); not with [`FLAG_PLAIN_EDGES`].
pub const FLAG_FUSED_FLOOR: u8 = 8;

/// How the layers' edge maps are combined (spec §0).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FusionMode {
    /// The paper: layer k sees Ê_k = E_k + Ê_{k+1} on the overlap, built far to near.
    FarToNear,
    /// The release: every layer sees its crop of the fully fused map Ê_1.
    FullCrop,
}

/// A flat-road pinhole camera: distance from the row where an object touches the road.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Camera {
    /// Focal length in pixels, **Q16.16**.
    pub focal_q16: u32,
    /// Height of the camera above the road in millimetres.
    pub height_mm: u32,
    /// Row of the horizon, **Q16.16** frame rows.
    pub horizon_q16: i32,
}

impl Camera {
    /// Distance in millimetres along the road to a contact point at the bottom of pixel row
    /// `row` (the box's last row + 1), `None` at or above the horizon. Flat road:
    /// d = f · h / (row − horizon).
    pub fn distance_mm(&self, row: u32) -> Option<u32> {
        let below = ((row as i64) << 16) - self.horizon_q16 as i64;
        if below <= 0 {
            return None;
        }
        let d = (self.focal_q16 as i64 * self.height_mm as i64) / below;
        Some(d.min(u32::MAX as i64) as u32)
    }
}

/// The parsed configuration.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PipelineConfig {
    /// Frame width the bundle was trained for.
    pub width: usize,
    /// Frame height the bundle was trained for.
    pub height: usize,
    /// Camera model.
    pub camera: Camera,
    /// Fusion of the layers' edge maps.
    pub fusion: FusionMode,
    /// The baseline: proposals searched on the fused edges themselves, without superpixels
    /// and the occlusion classifier.
    pub plain_edges: bool,
    /// The release blend `O² + (1 − O)·U` takes U from the ultrametric contour map of the
    /// superpixels ([`crate::ucm`]) instead of the fused strength on boundary pixels.
    pub ucm_contours: bool,
    /// With `ucm_contours`: the UCM merges by the boundary strength `1 − A_st` of the
    /// superpixels' affinities under the edge forest's leaf segmentations
    /// ([`crate::affinity`]) instead of the mean fused strength along each atomic edge.
    pub ucm_affinity: bool,
    /// Each layer's occlusion map is raised to its fused edge map wherever that is
    /// stronger (`O_k = max(O_k, Ê_k)`), so an outline the superpixel boundaries miss (a
    /// low-contrast obstacle's top against the road) still reaches the proposal search.
    pub fused_floor: bool,
    layers: [LayerFrame; MAX_LAYERS],
    count: usize,
}

const fn bad(what: &'static str) -> ModelError {
    ModelError::Malformed { tag: TAG, what }
}

impl PipelineConfig {
    /// A configuration from its parts, validated as [`PipelineConfig::parse`] does.
    pub fn new(
        width: usize,
        height: usize,
        camera: Camera,
        fusion: FusionMode,
        layers: &[LayerFrame],
    ) -> Result<Self, ModelError> {
        if width == 0 || height == 0 || width > MAX_SIDE || height > MAX_SIDE {
            return Err(bad("frame size out of range"));
        }
        if layers.is_empty() || layers.len() > MAX_LAYERS {
            return Err(bad("layer count outside 1..=4"));
        }
        let mut stored = [LayerFrame::default(); MAX_LAYERS];
        let mut outer = Rect::new(0, 0, width as u32, height as u32);
        for (k, l) in layers.iter().enumerate() {
            if l.rect.is_empty() || !l.rect.fits_in(width, height) {
                return Err(bad("layer empty or outside the frame"));
            }
            if !(-1..=1).contains(&l.shift) {
                return Err(bad("layer scale shift outside -1..=1"));
            }
            if l.rect.intersection(&outer) != Some(l.rect) {
                return Err(bad("layers not nested"));
            }
            outer = l.rect;
            stored[k] = *l;
        }
        Ok(Self {
            width,
            height,
            camera,
            fusion,
            plain_edges: false,
            ucm_contours: false,
            ucm_affinity: false,
            fused_floor: false,
            layers: stored,
            count: layers.len(),
        })
    }

    /// The configuration of a validated bundle (its `CONF` section).
    pub fn from_bundle(bundle: &Bundle<'_>) -> Result<Self, ModelError> {
        Self::parse(bundle.section(TAG)?)
    }

    /// Validates `data`, the bytes of a `CONF` section.
    pub fn parse(data: &[u8]) -> Result<Self, ModelError> {
        let short = bad("section shorter than its header");
        if read_u32(data, 0).ok_or(short)? != SECTION_VERSION {
            return Err(bad("unsupported section version"));
        }
        let width = read_u16(data, 4).ok_or(short)? as usize;
        let height = read_u16(data, 6).ok_or(short)? as usize;
        let camera = Camera {
            focal_q16: read_u32(data, 8).ok_or(short)?,
            height_mm: read_u32(data, 12).ok_or(short)?,
            horizon_q16: read_i32(data, 16).ok_or(short)?,
        };
        let count = *data.get(20).ok_or(short)? as usize;
        let fusion = match data.get(21).ok_or(short)? {
            0 => FusionMode::FarToNear,
            1 => FusionMode::FullCrop,
            _ => return Err(bad("unknown fusion mode")),
        };
        let flags = *data.get(22).ok_or(short)?;
        if flags & !(FLAG_PLAIN_EDGES | FLAG_UCM_CONTOURS | FLAG_UCM_AFFINITY | FLAG_FUSED_FLOOR)
            != 0
            || *data.get(23).ok_or(short)? != 0
        {
            return Err(bad("unknown flags or reserved bytes not zero"));
        }
        if flags & FLAG_UCM_AFFINITY != 0 && flags & FLAG_UCM_CONTOURS == 0 {
            return Err(bad("UCM affinity flag without the UCM contours flag"));
        }
        if flags & FLAG_FUSED_FLOOR != 0 && flags & FLAG_PLAIN_EDGES != 0 {
            return Err(bad("fused floor flag with the plain edges flag"));
        }
        if count == 0 || count > MAX_LAYERS {
            return Err(bad("layer count outside 1..=4"));
        }
        if data.len() != HEADER_LEN + count * LAYER_LEN {
            return Err(bad("section length does not match the layer count"));
        }
        let mut layers = [LayerFrame::default(); MAX_LAYERS];
        for (k, l) in layers.iter_mut().take(count).enumerate() {
            let at = HEADER_LEN + k * LAYER_LEN;
            let f = |i: usize| read_u32(data, at + 4 * i).ok_or(short);
            l.rect = Rect::new(f(0)?, f(1)?, f(2)?, f(3)?);
            l.shift = *data.get(at + 16).ok_or(short)? as i8;
            if data.get(at + 17..at + 20) != Some(&[0, 0, 0][..]) {
                return Err(bad("reserved bytes not zero"));
            }
        }
        let mut c = Self::new(width, height, camera, fusion, &layers[..count])?;
        c.plain_edges = flags & FLAG_PLAIN_EDGES != 0;
        c.ucm_contours = flags & FLAG_UCM_CONTOURS != 0;
        c.ucm_affinity = flags & FLAG_UCM_AFFINITY != 0;
        c.fused_floor = flags & FLAG_FUSED_FLOOR != 0;
        Ok(c)
    }

    /// The layers, near to far.
    pub fn layers(&self) -> &[LayerFrame] {
        &self.layers[..self.count]
    }

    /// The section's bytes (the host writes bundles with this; 24 + 20·K bytes into `out`,
    /// which must hold them). Returns the length written.
    pub fn encode(&self, out: &mut [u8]) -> Option<usize> {
        let len = HEADER_LEN + self.count * LAYER_LEN;
        let out = out.get_mut(..len)?;
        out.fill(0);
        out[0..4].copy_from_slice(&SECTION_VERSION.to_le_bytes());
        out[4..6].copy_from_slice(&(self.width as u16).to_le_bytes());
        out[6..8].copy_from_slice(&(self.height as u16).to_le_bytes());
        out[8..12].copy_from_slice(&self.camera.focal_q16.to_le_bytes());
        out[12..16].copy_from_slice(&self.camera.height_mm.to_le_bytes());
        out[16..20].copy_from_slice(&self.camera.horizon_q16.to_le_bytes());
        out[20] = self.count as u8;
        out[21] = match self.fusion {
            FusionMode::FarToNear => 0,
            FusionMode::FullCrop => 1,
        };
        out[22] = (if self.plain_edges {
            FLAG_PLAIN_EDGES
        } else {
            0
        }) | (if self.ucm_contours {
            FLAG_UCM_CONTOURS
        } else {
            0
        }) | (if self.ucm_contours && self.ucm_affinity {
            FLAG_UCM_AFFINITY
        } else {
            0
        }) | (if self.fused_floor && !self.plain_edges {
            FLAG_FUSED_FLOOR
        } else {
            0
        });
        for (k, l) in self.layers().iter().enumerate() {
            let at = HEADER_LEN + k * LAYER_LEN;
            for (i, v) in [l.rect.x, l.rect.y, l.rect.w, l.rect.h].iter().enumerate() {
                out[at + 4 * i..at + 4 * i + 4].copy_from_slice(&v.to_le_bytes());
            }
            out[at + 16] = l.shift as u8;
        }
        Some(len)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> PipelineConfig {
        let cam = Camera {
            focal_q16: 2260 << 16,
            height_mm: 1200,
            horizon_q16: 400 << 16,
        };
        let layers = [
            LayerFrame {
                rect: Rect::new(0, 225, 1893, 615),
                shift: -1,
            },
            LayerFrame {
                rect: Rect::new(582, 308, 949, 404),
                shift: 0,
            },
            LayerFrame {
                rect: Rect::new(904, 373, 341, 141),
                shift: 1,
            },
        ];
        PipelineConfig::new(2048, 1024, cam, FusionMode::FarToNear, &layers).unwrap()
    }

    #[test]
    fn round_trips_and_rejects_every_corruption() {
        let c = sample();
        let mut buf = [0u8; 128];
        let n = c.encode(&mut buf).unwrap();
        assert_eq!(n, HEADER_LEN + 3 * LAYER_LEN);
        assert_eq!(PipelineConfig::parse(&buf[..n]), Ok(c));
        // Truncated at every length, and one byte too long.
        for k in 0..n {
            assert!(PipelineConfig::parse(&buf[..k]).is_err(), "length {k}");
        }
        assert!(PipelineConfig::parse(&buf[..n + 1]).is_err());
        // Every single-bit flip either is rejected or gives a config that re-encodes to the
        // flipped bytes (a different but valid configuration), never a panic.
        for bit in 0..n * 8 {
            let mut b = buf;
            b[bit / 8] ^= 1 << (bit % 8);
            if let Ok(p) = PipelineConfig::parse(&b[..n]) {
                let mut again = [0u8; 128];
                let m = p.encode(&mut again).unwrap();
                assert_eq!(&again[..m], &b[..n], "bit {bit}");
            }
        }
    }

    #[test]
    fn flags_round_trip() {
        let mut buf = [0u8; 128];
        for (plain, ucm, affinity, floor) in [
            (false, true, false, false),
            (true, false, false, false),
            (true, true, false, false),
            (false, true, true, false),
            (false, true, false, true),
            (false, false, false, true),
        ] {
            let mut c = sample();
            c.plain_edges = plain;
            c.ucm_contours = ucm;
            c.ucm_affinity = affinity;
            c.fused_floor = floor;
            let n = c.encode(&mut buf).unwrap();
            assert_eq!(
                buf[22],
                u8::from(plain)
                    | (u8::from(ucm) << 1)
                    | (u8::from(affinity) << 2)
                    | (u8::from(floor) << 3)
            );
            assert_eq!(PipelineConfig::parse(&buf[..n]), Ok(c));
        }
        let n = sample().encode(&mut buf).unwrap();
        // The affinity bit alone, the floor with plain edges, and an unknown bit.
        for flags in [4, 9, 16] {
            buf[22] = flags;
            assert!(PipelineConfig::parse(&buf[..n]).is_err(), "flags {flags}");
        }
    }

    #[test]
    fn layers_must_nest_and_fit() {
        let cam = sample().camera;
        let a = LayerFrame {
            rect: Rect::new(0, 0, 100, 100),
            shift: 0,
        };
        let outside = LayerFrame {
            rect: Rect::new(50, 50, 100, 10),
            shift: 0,
        };
        assert!(PipelineConfig::new(200, 200, cam, FusionMode::FarToNear, &[a, outside]).is_err());
        assert!(PipelineConfig::new(90, 200, cam, FusionMode::FarToNear, &[a]).is_err());
        let shifted = LayerFrame { shift: 2, ..a };
        assert!(PipelineConfig::new(200, 200, cam, FusionMode::FarToNear, &[shifted]).is_err());
        assert!(PipelineConfig::new(200, 200, cam, FusionMode::FarToNear, &[]).is_err());
    }

    #[test]
    fn distance_follows_the_flat_road_model() {
        let cam = sample().camera;
        // 2260 px · 1.2 m / 113 rows below the horizon = 24 m.
        assert_eq!(cam.distance_mm(513), Some(24_000));
        assert_eq!(cam.distance_mm(400), None);
        assert_eq!(cam.distance_mm(10), None);
    }
}
