//! The model bundle container (`.todm`), parsed zero-copy from `&[u8]`.
//!
//! A bundle is one little-endian file: a fixed header, a table of sections, then the sections,
//! each 8-byte aligned. `docs/model-format.md` specifies it byte by byte.
//!
//! [`Bundle::parse`] checks everything once: the magic, the format version, the flags, the
//! total length (a truncated file is caught before anything else is read), the header's
//! CRC-32, and for every section that it lies inside the file after the table, is aligned,
//! overlaps no other, has a unique tag and matches its CRC-32; padding must be zero, so every
//! byte of the file is checked. A section's contents are then
//! checked by the parser of that section (e.g. the edge forest), so inference never meets an
//! index it has not validated.

use crate::crc32::{crc32, crc32_parts};
use crate::error::ModelError;

/// The first eight bytes of every bundle. The high first byte catches 7-bit transfers, the
/// CR LF pair catches newline conversion, and 0x1A stops a text `type`.
pub const MAGIC: [u8; 8] = [0x89, b'T', b'O', b'D', b'M', b'\r', b'\n', 0x1A];
/// Major format version this parser reads; a different major version is rejected.
pub const FORMAT_MAJOR: u16 = 1;
/// Minor format version this parser writes; newer minor versions only add sections.
pub const FORMAT_MINOR: u16 = 0;
/// Bytes of the fixed header.
pub const HEADER_LEN: usize = 32;
/// Bytes of one section-table entry.
pub const ENTRY_LEN: usize = 16;
/// Most sections a bundle may have.
pub const MAX_SECTIONS: usize = 32;
/// Alignment of every section's offset.
pub const SECTION_ALIGN: usize = 8;

/// A four-byte section tag, e.g. `*b"EDGF"`.
pub type Tag = [u8; 4];

/// Reads a little-endian `u16` at `at`, or `None` past the end.
pub fn read_u16(data: &[u8], at: usize) -> Option<u16> {
    let b = data.get(at..at.checked_add(2)?)?;
    Some(u16::from_le_bytes([b[0], b[1]]))
}

/// Reads a little-endian `u32` at `at`, or `None` past the end.
pub fn read_u32(data: &[u8], at: usize) -> Option<u32> {
    let b = data.get(at..at.checked_add(4)?)?;
    Some(u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
}

/// Reads a little-endian `i32` at `at`, or `None` past the end.
pub fn read_i32(data: &[u8], at: usize) -> Option<i32> {
    read_u32(data, at).map(|v| v as i32)
}

/// A validated bundle: the file's bytes and its section table.
#[derive(Clone, Copy, Debug)]
pub struct Bundle<'a> {
    data: &'a [u8],
    sections: usize,
    minor: u16,
}

/// One section of a bundle.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Section<'a> {
    /// Its tag.
    pub tag: Tag,
    /// Its bytes.
    pub data: &'a [u8],
}

impl<'a> Bundle<'a> {
    /// Validates the container and its section table (not yet the sections' contents).
    pub fn parse(data: &'a [u8]) -> Result<Self, ModelError> {
        if data.len() < HEADER_LEN {
            return Err(ModelError::Truncated {
                needed: HEADER_LEN,
                got: data.len(),
            });
        }
        if data[..8] != MAGIC {
            return Err(ModelError::BadMagic);
        }
        let r16 = |at| read_u16(data, at).unwrap_or(0);
        let r32 = |at| read_u32(data, at).unwrap_or(0);
        let (major, minor) = (r16(8), r16(10));
        if major != FORMAT_MAJOR {
            return Err(ModelError::UnsupportedVersion { major, minor });
        }
        if r32(12) != 0 {
            return Err(ModelError::UnknownFlags(r32(12)));
        }
        let total = r32(16) as usize;
        if total != data.len() {
            return Err(if total > data.len() {
                ModelError::Truncated {
                    needed: total,
                    got: data.len(),
                }
            } else {
                ModelError::TrailingBytes {
                    expected: total,
                    got: data.len(),
                }
            });
        }
        let count = r32(20) as usize;
        if count > MAX_SECTIONS {
            return Err(ModelError::Malformed {
                tag: *b"TODM",
                what: "too many sections",
            });
        }
        let table_end = HEADER_LEN + count * ENTRY_LEN;
        if table_end > data.len() {
            return Err(ModelError::Truncated {
                needed: table_end,
                got: data.len(),
            });
        }
        if r32(28) != 0 {
            return Err(ModelError::Malformed {
                tag: *b"TODM",
                what: "reserved header field is not zero",
            });
        }
        if header_crc(data, count) != r32(24) {
            return Err(ModelError::HeaderChecksum);
        }
        let bundle = Self {
            data,
            sections: count,
            minor,
        };
        // Sections: inside the file, after the table, aligned, in offset order without
        // overlap, unique tags, matching checksums.
        let mut prev_end = table_end;
        for i in 0..count {
            let e = HEADER_LEN + i * ENTRY_LEN;
            let tag = [data[e], data[e + 1], data[e + 2], data[e + 3]];
            let (off, len, crc) = (r32(e + 4) as usize, r32(e + 8) as usize, r32(e + 12));
            let end = off
                .checked_add(len)
                .ok_or(ModelError::SectionOutOfBounds { tag })?;
            if off < prev_end || end > data.len() || off % SECTION_ALIGN != 0 {
                return Err(ModelError::SectionOutOfBounds { tag });
            }
            for j in 0..i {
                let f = HEADER_LEN + j * ENTRY_LEN;
                if data[f..f + 4] == tag {
                    return Err(ModelError::DuplicateSection { tag });
                }
            }
            if data[prev_end..off].iter().any(|&b| b != 0) {
                return Err(ModelError::Malformed {
                    tag,
                    what: "padding before the section is not zero",
                });
            }
            if crc32(&data[off..end]) != crc {
                return Err(ModelError::SectionChecksum { tag });
            }
            prev_end = end;
        }
        if data[prev_end..].iter().any(|&b| b != 0) || data.len() - prev_end >= SECTION_ALIGN {
            return Err(ModelError::Malformed {
                tag: *b"TODM",
                what: "bytes after the last section",
            });
        }
        Ok(bundle)
    }

    /// The minor format version the file was written with.
    pub fn minor_version(&self) -> u16 {
        self.minor
    }

    /// Number of sections.
    pub fn len(&self) -> usize {
        self.sections
    }

    /// True when the bundle has no section.
    pub fn is_empty(&self) -> bool {
        self.sections == 0
    }

    /// Section number `i` of the table.
    pub fn section_at(&self, i: usize) -> Option<Section<'a>> {
        if i >= self.sections {
            return None;
        }
        let e = HEADER_LEN + i * ENTRY_LEN;
        let tag = [
            self.data[e],
            self.data[e + 1],
            self.data[e + 2],
            self.data[e + 3],
        ];
        let off = read_u32(self.data, e + 4)? as usize;
        let len = read_u32(self.data, e + 8)? as usize;
        Some(Section {
            tag,
            data: self.data.get(off..off + len)?,
        })
    }

    /// The section tagged `tag`, or `MissingSection`.
    pub fn section(&self, tag: Tag) -> Result<&'a [u8], ModelError> {
        (0..self.sections)
            .filter_map(|i| self.section_at(i))
            .find(|s| s.tag == tag)
            .map(|s| s.data)
            .ok_or(ModelError::MissingSection { tag })
    }
}

/// CRC-32 over the header (with the CRC field read as zero) and the section table; a file
/// shorter than the header is hashed as if zero-padded.
pub fn header_crc(data: &[u8], sections: usize) -> u32 {
    let mut head = [0u8; HEADER_LEN];
    let n = data.len().min(HEADER_LEN);
    head[..n].copy_from_slice(&data[..n]);
    head[24..28].fill(0);
    let table_end = (HEADER_LEN + sections.min(MAX_SECTIONS) * ENTRY_LEN).min(data.len());
    crc32_parts(&[&head, data.get(HEADER_LEN..table_end).unwrap_or(&[])])
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A bundle with the given sections, built by hand as the host writer would.
    fn build(sections: &[(Tag, &[u8])], out: &mut [u8]) -> usize {
        let table_end = HEADER_LEN + sections.len() * ENTRY_LEN;
        let mut off = table_end.next_multiple_of(SECTION_ALIGN);
        out[..8].copy_from_slice(&MAGIC);
        out[8..10].copy_from_slice(&FORMAT_MAJOR.to_le_bytes());
        out[10..12].copy_from_slice(&FORMAT_MINOR.to_le_bytes());
        out[20..24].copy_from_slice(&(sections.len() as u32).to_le_bytes());
        for (i, (tag, bytes)) in sections.iter().enumerate() {
            let e = HEADER_LEN + i * ENTRY_LEN;
            out[e..e + 4].copy_from_slice(tag);
            out[e + 4..e + 8].copy_from_slice(&(off as u32).to_le_bytes());
            out[e + 8..e + 12].copy_from_slice(&(bytes.len() as u32).to_le_bytes());
            out[e + 12..e + 16].copy_from_slice(&crc32(bytes).to_le_bytes());
            out[off..off + bytes.len()].copy_from_slice(bytes);
            off = (off + bytes.len()).next_multiple_of(SECTION_ALIGN);
        }
        out[16..20].copy_from_slice(&(off as u32).to_le_bytes());
        let crc = header_crc(out, sections.len());
        out[24..28].copy_from_slice(&crc.to_le_bytes());
        off
    }

    #[test]
    fn round_trip_and_every_corruption_is_typed() {
        let mut buf = [0u8; 256];
        let n = build(
            &[
                (*b"CONF", b"hello"),
                (*b"EDGF", &[1, 2, 3, 4, 5, 6, 7, 8, 9]),
            ],
            &mut buf,
        );
        let file = &buf[..n];
        let b = Bundle::parse(file).unwrap();
        assert_eq!(b.len(), 2);
        assert_eq!(b.section(*b"CONF").unwrap(), b"hello");
        assert_eq!(b.section(*b"EDGF").unwrap().len(), 9);
        assert_eq!(
            b.section(*b"REGF").unwrap_err(),
            ModelError::MissingSection { tag: *b"REGF" }
        );

        // Truncation anywhere is caught.
        for cut in 0..n {
            assert!(Bundle::parse(&file[..cut]).is_err(), "cut at {cut}");
        }
        // Any single flipped bit is caught: checksums cover header, table and sections, and
        // padding must be zero.
        let mut copy = [0u8; 256];
        for byte in 0..n {
            for bit in 0..8 {
                copy[..n].copy_from_slice(file);
                copy[byte] ^= 1 << bit;
                assert!(Bundle::parse(&copy[..n]).is_err(), "byte {byte} bit {bit}");
            }
        }
        let mut foreign = [0u8; 64];
        foreign[..8].copy_from_slice(b"\x89PNG\r\n\x1a\n");
        assert_eq!(Bundle::parse(&foreign).unwrap_err(), ModelError::BadMagic);
    }
}
