//! The pseudo-distance size prior (spec §5, the release's box-size filter), parsed zero-copy
//! from a bundle's `SPRI` section (`docs/model-format.md`).
//!
//! Takes: the section bytes. Gives: a list of [`SizeBand`]s in **frame pixels** and the test
//! [`SizePrior::admits`]: a box is kept when some band contains its centre row
//! (`y + h / 2`, integer division) in `row_lo..row_hi` and its height, width and area
//! (`w · h`) in the band's closed ranges. Bands may overlap (the release's do, by one row);
//! any admitting band keeps the box.
//!
//! Version 2 adds one *layer limit* per pseudo-distance layer, a record of the band's shape:
//! the centre rows and sizes of that layer's own training obstacles, widened. The prior of
//! layer `k` ([`SizePrior::for_layer`]) admits a box only when the bands admit it **and**
//! limit `k` does, so each layer searches the distances and sizes it was made for instead of
//! every size its region could hold. Without a limit (version 1, or [`SizePrior::for_layer`]
//! not called) only the bands decide.
//!
//! [`SizePrior::parse`] validates once: the version, the band count (1..=[`MAX_BANDS`]), the
//! limit count (version 2: 0..=[`MAX_LAYERS`]), the exact length, every band's and limit's
//! `row_lo < row_hi`, `h_lo ≤ h_hi`, `w_lo ≤ w_hi`, `area_lo ≤ area_hi`, and bands sorted by
//! `row_lo`. Records are decoded on the fly (the section may sit at any alignment, e.g. an
//! `include_bytes!` bundle).

use super::SizeBand;
use crate::bundle::{read_u16, read_u32, Bundle};
use crate::error::ModelError;
use crate::layers::MAX_LAYERS;
use crate::Rect;

/// The section's tag.
pub const PRIOR_TAG: [u8; 4] = *b"SPRI";
/// Section version of a prior with bands only.
pub const PRIOR_VERSION: u32 = 1;
/// Section version of a prior with bands and per-layer limits.
pub const PRIOR_VERSION_LAYERS: u32 = 2;
/// Bytes of the section header: version u32, band count u32.
pub const PRIOR_HEADER_LEN: usize = 8;
/// Bytes of one band record (six u16, two u32, little-endian, in [`SizeBand`] field order).
pub const BAND_LEN: usize = 20;
/// Most bands a prior may hold: the window search keeps one bit per band.
pub const MAX_BANDS: usize = 32;

const fn bad(what: &'static str) -> ModelError {
    ModelError::Malformed {
        tag: PRIOR_TAG,
        what,
    }
}

/// A validated size prior over the bytes of its `SPRI` section.
#[derive(Clone, Copy, Debug)]
pub struct SizePrior<'a> {
    data: &'a [u8],
    count: usize,
    /// Number of layer limits (0 for version 1).
    limits: usize,
    /// The limit in force ([`SizePrior::for_layer`]), if any.
    limit: Option<SizeBand>,
}

/// Decodes band record `i` of `data` (zeros past the end; never reached on a parsed prior).
fn decode(data: &[u8], i: usize) -> SizeBand {
    decode_at(data, PRIOR_HEADER_LEN + i * BAND_LEN)
}

/// Byte offset of layer limit `k` in a version-2 section with `count` bands.
fn limit_at(count: usize, k: usize) -> usize {
    PRIOR_HEADER_LEN + count * BAND_LEN + 4 + k * BAND_LEN
}

/// Decodes the record at byte `at` of `data`.
fn decode_at(data: &[u8], at: usize) -> SizeBand {
    let r16 = |o: usize| read_u16(data, at + o).unwrap_or(0);
    let r32 = |o: usize| read_u32(data, at + o).unwrap_or(0);
    SizeBand {
        row_lo: r16(0),
        row_hi: r16(2),
        h_lo: r16(4),
        h_hi: r16(6),
        w_lo: r16(8),
        w_hi: r16(10),
        area_lo: r32(12),
        area_hi: r32(16),
    }
}

impl SizeBand {
    /// True when a box of height `h` and width `w` (any row) fits the band's size ranges.
    pub fn admits_size(&self, w: u32, h: u32) -> bool {
        let area = u64::from(w) * u64::from(h);
        (u32::from(self.h_lo)..=u32::from(self.h_hi)).contains(&h)
            && (u32::from(self.w_lo)..=u32::from(self.w_hi)).contains(&w)
            && (u64::from(self.area_lo)..=u64::from(self.area_hi)).contains(&area)
    }

    /// True when the band contains centre row `row`.
    pub fn contains_row(&self, row: u64) -> bool {
        (u64::from(self.row_lo)..u64::from(self.row_hi)).contains(&row)
    }
}

impl<'a> SizePrior<'a> {
    /// The prior of a validated bundle (its `SPRI` section).
    pub fn from_bundle(b: &Bundle<'a>) -> Result<Self, ModelError> {
        Self::parse(b.section(PRIOR_TAG)?)
    }

    /// Validates `section`, the bytes of an `SPRI` section.
    pub fn parse(section: &'a [u8]) -> Result<Self, ModelError> {
        if section.len() < PRIOR_HEADER_LEN {
            return Err(bad("shorter than its header"));
        }
        let version = read_u32(section, 0).unwrap_or(0);
        if version != PRIOR_VERSION && version != PRIOR_VERSION_LAYERS {
            return Err(bad("unsupported section version"));
        }
        let count = read_u32(section, 4).map_or(0, |v| v as usize);
        if count == 0 || count > MAX_BANDS {
            return Err(bad("band count outside 1..=32"));
        }
        let bands_end = PRIOR_HEADER_LEN + count * BAND_LEN;
        let limits = if version == PRIOR_VERSION_LAYERS {
            let n = read_u32(section, bands_end).ok_or(bad("shorter than its layer limit count"))?
                as usize;
            if n > MAX_LAYERS {
                return Err(bad("layer limit count above 4"));
            }
            n
        } else {
            0
        };
        let len = if version == PRIOR_VERSION_LAYERS {
            limit_at(count, limits)
        } else {
            bands_end
        };
        if section.len() != len {
            return Err(bad("section length differs from its record counts"));
        }
        let valid = |b: &SizeBand| -> Result<(), ModelError> {
            if b.row_lo >= b.row_hi {
                return Err(bad("a band's rows are empty"));
            }
            if b.h_lo > b.h_hi || b.w_lo > b.w_hi || b.area_lo > b.area_hi {
                return Err(bad("a band's lower bound exceeds its upper bound"));
            }
            Ok(())
        };
        let mut prev = 0u16;
        for i in 0..count {
            let b = decode(section, i);
            valid(&b)?;
            if b.row_lo < prev {
                return Err(bad("bands not sorted by first row"));
            }
            prev = b.row_lo;
        }
        for k in 0..limits {
            valid(&decode_at(section, limit_at(count, k)))?;
        }
        Ok(Self {
            data: section,
            count,
            limits,
            limit: None,
        })
    }

    /// Number of layer limits (0 for a version-1 prior).
    pub fn layer_limits(&self) -> usize {
        self.limits
    }

    /// Limit of layer `k` (0 = nearest), or `None` past the last.
    pub fn layer_limit(&self, k: usize) -> Option<SizeBand> {
        (k < self.limits).then(|| decode_at(self.data, limit_at(self.count, k)))
    }

    /// The prior layer `k` searches with: these bands and limit `k` when the section has
    /// one, else the bands alone.
    pub fn for_layer(&self, k: usize) -> Self {
        Self {
            limit: self.layer_limit(k),
            ..*self
        }
    }

    /// Number of bands.
    pub fn len(&self) -> usize {
        self.count
    }

    /// True when the prior has no band (never, for a parsed prior).
    pub fn is_empty(&self) -> bool {
        self.count == 0
    }

    /// Band `i`, or `None` past the last.
    pub fn band(&self, i: usize) -> Option<SizeBand> {
        (i < self.count).then(|| decode(self.data, i))
    }

    /// The bands in row order.
    pub fn bands(&self) -> impl Iterator<Item = SizeBand> + 'a {
        let data = self.data;
        (0..self.count).map(move |i| decode(data, i))
    }

    /// True when some band admits `r` (frame pixels): its centre row `y + h / 2` in the band's
    /// rows, its height, width and area in the band's ranges; and the layer limit in force,
    /// if any, admits it the same way.
    pub fn admits(&self, r: Rect) -> bool {
        let row = u64::from(r.y) + u64::from(r.h / 2);
        self.limit
            .is_none_or(|l| l.contains_row(row) && l.admits_size(r.w, r.h))
            && self
                .bands()
                .any(|b| b.contains_row(row) && b.admits_size(r.w, r.h))
    }

    /// Bit `i` set when band `i` admits a `w` x `h` box at some row (frame pixels); 0 when the
    /// layer limit in force rejects the size.
    pub fn size_mask(&self, w: u32, h: u32) -> u32 {
        if self.limit.is_some_and(|l| !l.admits_size(w, h)) {
            return 0;
        }
        self.bands()
            .enumerate()
            .filter(|(_, b)| b.admits_size(w, h))
            .fold(0, |m, (i, _)| m | (1 << i))
    }

    /// True when a band of `mask` contains centre row `row` (frame pixels) and so does the
    /// layer limit in force, if any.
    pub fn mask_has_row(&self, mask: u32, row: u64) -> bool {
        self.limit.is_none_or(|l| l.contains_row(row))
            && self
                .bands()
                .enumerate()
                .any(|(i, b)| mask & (1 << i) != 0 && b.contains_row(row))
    }
}

/// Writes one band or limit record into `rec` (at least [`BAND_LEN`] bytes).
fn put_record(rec: &mut [u8], b: &SizeBand) -> Option<()> {
    for (k, v) in [b.row_lo, b.row_hi, b.h_lo, b.h_hi, b.w_lo, b.w_hi]
        .iter()
        .enumerate()
    {
        rec.get_mut(2 * k..2 * k + 2)?
            .copy_from_slice(&v.to_le_bytes());
    }
    rec.get_mut(12..16)?
        .copy_from_slice(&b.area_lo.to_le_bytes());
    rec.get_mut(16..20)?
        .copy_from_slice(&b.area_hi.to_le_bytes());
    Some(())
}

/// The section bytes of `bands` (the format [`SizePrior::parse`] reads, version 1); the
/// host's writer uses the same layout. Returns the bytes written, or `None` when `out` is too
/// short.
pub fn encode_into(bands: &[SizeBand], out: &mut [u8]) -> Option<usize> {
    encode_with_limits_into(bands, None, out)
}

/// As [`encode_into`], with `limits` one per layer (near to far): version 2 when given.
pub fn encode_with_limits_into(
    bands: &[SizeBand],
    limits: Option<&[SizeBand]>,
    out: &mut [u8],
) -> Option<usize> {
    let bands_end = PRIOR_HEADER_LEN + bands.len() * BAND_LEN;
    let len = match limits {
        Some(l) => limit_at(bands.len(), l.len()),
        None => bands_end,
    };
    let out = out.get_mut(..len)?;
    let version = if limits.is_some() {
        PRIOR_VERSION_LAYERS
    } else {
        PRIOR_VERSION
    };
    out.get_mut(0..4)?.copy_from_slice(&version.to_le_bytes());
    out.get_mut(4..8)?
        .copy_from_slice(&(bands.len() as u32).to_le_bytes());
    for (i, b) in bands.iter().enumerate() {
        let at = PRIOR_HEADER_LEN + i * BAND_LEN;
        put_record(out.get_mut(at..at + BAND_LEN)?, b)?;
    }
    if let Some(limits) = limits {
        out.get_mut(bands_end..bands_end + 4)?
            .copy_from_slice(&(limits.len() as u32).to_le_bytes());
        for (k, b) in limits.iter().enumerate() {
            let at = limit_at(bands.len(), k);
            put_record(out.get_mut(at..at + BAND_LEN)?, b)?;
        }
    }
    Some(len)
}

#[cfg(test)]
mod tests {
    use super::*;
    extern crate std;
    use std::{vec, vec::Vec};

    fn band(row_lo: u16, row_hi: u16, h: (u16, u16), w: (u16, u16), a: (u32, u32)) -> SizeBand {
        SizeBand {
            row_lo,
            row_hi,
            h_lo: h.0,
            h_hi: h.1,
            w_lo: w.0,
            w_hi: w.1,
            area_lo: a.0,
            area_hi: a.1,
        }
    }

    fn bytes(bands: &[SizeBand]) -> Vec<u8> {
        let mut v = vec![0u8; PRIOR_HEADER_LEN + bands.len() * BAND_LEN];
        assert_eq!(encode_into(bands, &mut v), Some(v.len()));
        v
    }

    #[test]
    fn admits_by_centre_row_and_size() {
        let bands = [
            band(100, 200, (5, 50), (5, 80), (25, 2000)),
            band(200, 300, (20, 100), (20, 200), (400, 20000)),
        ];
        let b = bytes(&bands);
        let p = SizePrior::parse(&b).unwrap();
        assert_eq!(p.len(), 2);
        assert_eq!(p.bands().collect::<Vec<_>>(), bands);
        // Centre row 110 + 10 / 2 = 115: band 0, size fits.
        assert!(p.admits(Rect::new(0, 110, 20, 10)));
        // Too wide for band 0.
        assert!(!p.admits(Rect::new(0, 110, 81, 10)));
        // Area 50 · 50 = 2500 > 2000.
        assert!(!p.admits(Rect::new(0, 100, 50, 50)));
        // Centre row 199 + 30 / 2 = 214: band 1 (30 x 30 fits there, not in band 0's rows).
        assert!(p.admits(Rect::new(0, 199, 30, 30)));
        // Centre row above every band.
        assert!(!p.admits(Rect::new(0, 0, 20, 10)));
        // Centre row 300 is past the last band (half-open rows).
        assert!(!p.admits(Rect::new(0, 290, 20, 20)));
        assert_eq!(p.size_mask(30, 30), 0b11);
        assert_eq!(p.size_mask(150, 30), 0b10);
        assert!(p.mask_has_row(0b10, 250) && !p.mask_has_row(0b10, 150));
    }

    #[test]
    fn rejects_bad_sections() {
        let good = bytes(&[band(0, 10, (1, 2), (1, 2), (1, 4))]);
        assert!(SizePrior::parse(&good).is_ok());
        let mut v = good.clone();
        v[0] = 2;
        assert!(SizePrior::parse(&v).is_err());
        assert!(SizePrior::parse(&good[..good.len() - 1]).is_err());
        assert!(SizePrior::parse(&good[..4]).is_err());
        assert!(SizePrior::parse(&bytes(&[])).is_err());
        for b in [
            band(10, 10, (1, 2), (1, 2), (1, 4)),
            band(0, 10, (3, 2), (1, 2), (1, 4)),
            band(0, 10, (1, 2), (3, 2), (1, 4)),
            band(0, 10, (1, 2), (1, 2), (5, 4)),
        ] {
            assert!(matches!(
                SizePrior::parse(&bytes(&[b])),
                Err(ModelError::Malformed { tag: PRIOR_TAG, .. })
            ));
        }
        let unsorted = [
            band(50, 60, (1, 2), (1, 2), (1, 4)),
            band(0, 10, (1, 2), (1, 2), (1, 4)),
        ];
        assert!(SizePrior::parse(&bytes(&unsorted)).is_err());
        let many = vec![band(0, 10, (1, 2), (1, 2), (1, 4)); MAX_BANDS + 1];
        assert!(SizePrior::parse(&bytes(&many)).is_err());
    }

    fn bytes_with_limits(bands: &[SizeBand], limits: &[SizeBand]) -> Vec<u8> {
        let mut v = vec![0u8; limit_at(bands.len(), limits.len())];
        assert_eq!(
            encode_with_limits_into(bands, Some(limits), &mut v),
            Some(v.len())
        );
        v
    }

    #[test]
    fn a_layer_limit_narrows_the_bands() {
        let bands = [band(100, 300, (5, 100), (5, 200), (25, 20000))];
        let limits = [
            band(200, 300, (20, 100), (20, 200), (400, 20000)),
            band(100, 160, (5, 30), (5, 60), (25, 1000)),
        ];
        let b = bytes_with_limits(&bands, &limits);
        assert_eq!(read_u32(&b, 0), Some(PRIOR_VERSION_LAYERS));
        let p = SizePrior::parse(&b).unwrap();
        assert_eq!(p.layer_limits(), 2);
        assert_eq!(p.layer_limit(1), Some(limits[1]));
        assert_eq!(p.layer_limit(2), None);
        // Without a limit in force the bands alone decide.
        let (near, far) = (Rect::new(0, 230, 40, 40), Rect::new(0, 120, 10, 10));
        assert!(p.admits(near) && p.admits(far));
        let (l0, l1) = (p.for_layer(0), p.for_layer(1));
        assert!(l0.admits(near) && !l0.admits(far));
        assert!(!l1.admits(near) && l1.admits(far));
        // A size the limit rejects has an empty mask; a row it rejects is not searched.
        assert_eq!(l1.size_mask(40, 40), 0);
        assert_eq!(l1.size_mask(10, 10), 1);
        assert!(l1.mask_has_row(1, 150) && !l1.mask_has_row(1, 250));
        assert!(p.mask_has_row(1, 250));
        // A limit never widens the bands: a box outside every band stays out.
        assert!(!l0.admits(Rect::new(0, 290, 40, 40)));
        // A layer past the limits searches with the bands alone.
        assert!(p.for_layer(3).admits(far) && p.for_layer(3).admits(near));
        // Version 1 bytes are unchanged by the version-2 writer's existence.
        assert_eq!(read_u32(&bytes(&bands), 0), Some(PRIOR_VERSION));
        assert_eq!(SizePrior::parse(&bytes(&bands)).unwrap().layer_limits(), 0);
    }

    #[test]
    fn rejects_bad_layer_limits() {
        let bands = [band(0, 10, (1, 2), (1, 2), (1, 4))];
        let ok = band(0, 10, (1, 2), (1, 2), (1, 4));
        assert!(SizePrior::parse(&bytes_with_limits(&bands, &[ok; 4])).is_ok());
        assert!(SizePrior::parse(&bytes_with_limits(&bands, &[])).is_ok());
        let good = bytes_with_limits(&bands, &[ok, ok]);
        // Truncated anywhere, or one byte too long.
        for n in 0..good.len() {
            assert!(SizePrior::parse(&good[..n]).is_err(), "length {n}");
        }
        let mut long = good.clone();
        long.push(0);
        assert!(SizePrior::parse(&long).is_err());
        // Too many limits (the count alone decides, before any record is read).
        let mut many = bytes_with_limits(&bands, &[ok; 5]);
        assert!(SizePrior::parse(&many).is_err());
        many.truncate(limit_at(1, 4));
        assert!(SizePrior::parse(&many).is_err());
        // A malformed limit.
        for b in [
            band(10, 10, (1, 2), (1, 2), (1, 4)),
            band(0, 10, (3, 2), (1, 2), (1, 4)),
            band(0, 10, (1, 2), (1, 2), (5, 4)),
        ] {
            assert!(matches!(
                SizePrior::parse(&bytes_with_limits(&bands, &[ok, b])),
                Err(ModelError::Malformed { tag: PRIOR_TAG, .. })
            ));
        }
        // Version 3 is foreign.
        let mut v3 = good.clone();
        v3[0] = 3;
        assert!(SizePrior::parse(&v3).is_err());
    }
}
