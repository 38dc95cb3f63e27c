//! The detection message the frame loop publishes once per frame, and the flat-road distance
//! estimate it carries (from the bundle's camera, `tod_core::config::Camera`).
//!
//! Wire format (little-endian, `12 + 14 · count + 4` bytes; `docs/firmware.md` has the table):
//!
//! | offset | type | field |
//! |---|---|---|
//! | 0 | u32 | frame id |
//! | 4 | u16 | frame width (px) |
//! | 6 | u16 | frame height (px) |
//! | 8 | u8 | detection count `count` (≤ [`MAX_DETECTIONS`]) |
//! | 9 | u8 | flags: bit 0 detections overflowed, bit 1 proposals overflowed, bit 2 atomic edges overflowed, bit 3 detector error |
//! | 10 | u16 | proposals the regressor scored this frame (pooled over the layers), saturating |
//! | 12 + 14 i | u16 × 4 | box i: x, y, w, h (px, frame coordinates), ranked by score, best first |
//! | 20 + 14 i | u32 | box i: score, Q16.16 |
//! | 24 + 14 i | u16 | box i: distance in cm from the bottom row (0xFFFF: at or above the horizon) |
//! | end − 4 | u32 | CRC-32 of all bytes before it |

#![forbid(unsafe_code)]

use heapless::Vec;
use tod_core::config::Camera;
use tod_core::crc32::crc32;
use tod_core::Rect;

/// Most detections one message carries; more set [`FLAG_DETECTIONS_OVERFLOW`].
pub const MAX_DETECTIONS: usize = 16;
/// Bytes of the largest message.
pub const MAX_MESSAGE_LEN: usize = 12 + 14 * MAX_DETECTIONS + 4;
/// Flag: more detections than [`MAX_DETECTIONS`] were found; the best ones are kept.
pub const FLAG_DETECTIONS_OVERFLOW: u8 = 1;
/// Flag: a proposal capacity of the detector overflowed (proposals, or the edge groups and
/// affinity links of the box search).
pub const FLAG_PROPOSALS_OVERFLOW: u8 = 2;
/// Flag: the atomic-edge capacity of the detector overflowed.
pub const FLAG_ATOMIC_EDGES_OVERFLOW: u8 = 4;
/// Flag: the detector returned an error for this frame (no boxes).
pub const FLAG_DETECTOR_ERROR: u8 = 8;
/// Distance value of a box whose bottom row is at or above the horizon.
pub const DISTANCE_UNKNOWN: u16 = 0xFFFF;

/// Distance in centimetres of a box whose bottom edge is frame row `bottom` (its last row +
/// 1), from the bundle's flat-road camera ([`Camera::distance_mm`]): millimetres / 10 rounded
/// to nearest, saturating at 65534 cm; [`DISTANCE_UNKNOWN`] at or above the horizon.
pub fn distance_cm(camera: &Camera, bottom: u32) -> u16 {
    match camera.distance_mm(bottom) {
        None => DISTANCE_UNKNOWN,
        Some(mm) => ((u64::from(mm) + 5) / 10).min(u64::from(DISTANCE_UNKNOWN - 1)) as u16,
    }
}

/// One detected obstacle.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Detection {
    /// Box in frame pixels.
    pub rect: Rect,
    /// Score, Q16.16 (the regressor's Q0.16 score, same scale).
    pub score: u32,
    /// Distance estimate in cm ([`distance_cm`] of the box's bottom edge).
    pub distance_cm: u16,
}

/// The message of one frame.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct DetectionMessage {
    /// Frame counter of the loop.
    pub frame_id: u32,
    /// Frame width.
    pub width: u16,
    /// Frame height.
    pub height: u16,
    /// `FLAG_*` bits.
    pub flags: u8,
    /// Proposals the regressor scored (saturating).
    pub proposals: u16,
    /// Detections, best score first.
    pub detections: Vec<Detection, MAX_DETECTIONS>,
}

impl DetectionMessage {
    /// Adds a detection, keeping the list ranked by score (ties: earlier first) and at most
    /// [`MAX_DETECTIONS`] long; a dropped detection sets [`FLAG_DETECTIONS_OVERFLOW`].
    pub fn push_ranked(&mut self, d: Detection) {
        let at = self
            .detections
            .iter()
            .position(|e| e.score < d.score)
            .unwrap_or(self.detections.len());
        if self.detections.is_full() {
            self.flags |= FLAG_DETECTIONS_OVERFLOW;
            if at == self.detections.len() {
                return;
            }
            self.detections.pop();
        }
        // Cannot fail: there is room now.
        let _ = self.detections.insert(at, d);
    }

    /// Encodes the message into `out` (at least [`MAX_MESSAGE_LEN`] bytes suffice); returns
    /// the length, or `None` when `out` is too short.
    pub fn encode(&self, out: &mut [u8]) -> Option<usize> {
        let len = 12 + 14 * self.detections.len() + 4;
        let buf = out.get_mut(..len)?;
        buf[0..4].copy_from_slice(&self.frame_id.to_le_bytes());
        buf[4..6].copy_from_slice(&self.width.to_le_bytes());
        buf[6..8].copy_from_slice(&self.height.to_le_bytes());
        buf[8] = self.detections.len() as u8;
        buf[9] = self.flags;
        buf[10..12].copy_from_slice(&self.proposals.to_le_bytes());
        for (i, d) in self.detections.iter().enumerate() {
            let b = &mut buf[12 + 14 * i..26 + 14 * i];
            let clamp = |v: u32| v.min(u32::from(u16::MAX)) as u16;
            b[0..2].copy_from_slice(&clamp(d.rect.x).to_le_bytes());
            b[2..4].copy_from_slice(&clamp(d.rect.y).to_le_bytes());
            b[4..6].copy_from_slice(&clamp(d.rect.w).to_le_bytes());
            b[6..8].copy_from_slice(&clamp(d.rect.h).to_le_bytes());
            b[8..12].copy_from_slice(&d.score.to_le_bytes());
            b[12..14].copy_from_slice(&d.distance_cm.to_le_bytes());
        }
        let crc = crc32(&buf[..len - 4]);
        buf[len - 4..].copy_from_slice(&crc.to_le_bytes());
        Some(len)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn distance_from_the_bundle_camera() {
        // f = 2260 px, h = 1.2 m, horizon at row 400: bottom edge at row 600 is 200 rows
        // below, 2260 · 1.2 / 200 = 13.56 m.
        let c = Camera {
            focal_q16: 2260 << 16,
            height_mm: 1200,
            horizon_q16: 400 << 16,
        };
        assert_eq!(distance_cm(&c, 600), 1356);
        // Row 401, one row below: 2712 m, saturated.
        assert_eq!(distance_cm(&c, 401), 65534);
        assert_eq!(distance_cm(&c, 400), DISTANCE_UNKNOWN);
        assert_eq!(distance_cm(&c, 0), DISTANCE_UNKNOWN);
        // Rounding: 2712000 / 7 = 387428.57 mm → 38743 cm.
        assert_eq!(distance_cm(&c, 407), 38743);
    }

    #[test]
    fn ranking_keeps_the_best_and_flags_overflow() {
        let mut m = DetectionMessage::default();
        for s in 0..(MAX_DETECTIONS as u32 + 3) {
            m.push_ranked(Detection {
                rect: Rect::new(s, 0, 1, 1),
                score: s * 100,
                distance_cm: 0,
            });
        }
        assert_eq!(m.detections.len(), MAX_DETECTIONS);
        assert_eq!(m.flags & FLAG_DETECTIONS_OVERFLOW, FLAG_DETECTIONS_OVERFLOW);
        assert_eq!(m.detections[0].score, (MAX_DETECTIONS as u32 + 2) * 100);
        assert!(m.detections.windows(2).all(|w| w[0].score >= w[1].score));
        assert_eq!(m.detections[MAX_DETECTIONS - 1].score, 300);
    }

    #[test]
    fn encoding_layout() {
        let mut m = DetectionMessage {
            frame_id: 0x0102_0304,
            width: 160,
            height: 120,
            flags: FLAG_PROPOSALS_OVERFLOW,
            proposals: 7,
            ..Default::default()
        };
        m.push_ranked(Detection {
            rect: Rect::new(10, 20, 30, 40),
            score: 0x0001_8000,
            distance_cm: 1234,
        });
        let mut buf = [0u8; MAX_MESSAGE_LEN];
        let n = m.encode(&mut buf).unwrap();
        assert_eq!(n, 30);
        assert_eq!(
            &buf[..26],
            &[
                4, 3, 2, 1, 160, 0, 120, 0, 1, 2, 7, 0, 10, 0, 20, 0, 30, 0, 40, 0, 0, 0x80, 1, 0,
                0xD2, 4
            ]
        );
        assert_eq!(
            u32::from_le_bytes(buf[26..30].try_into().unwrap()),
            crc32(&buf[..26])
        );
        assert_eq!(m.encode(&mut buf[..29]), None);
    }
}
