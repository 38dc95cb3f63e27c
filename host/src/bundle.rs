//! Writing model bundles (`.todm`): the host side of `tod_core::bundle`.
//!
//! The writer lays sections out in the order given, each 8-byte aligned with zero padding,
//! fills in lengths and CRC-32s, and the result parses with `tod_core::bundle::Bundle`.

use anyhow::{bail, Result};
use tod_core::bundle::{
    header_crc, Tag, ENTRY_LEN, FORMAT_MAJOR, FORMAT_MINOR, HEADER_LEN, MAGIC, MAX_SECTIONS,
    SECTION_ALIGN,
};
use tod_core::crc32::crc32;

/// Sections collected for one bundle.
#[derive(Default, Debug)]
pub struct BundleWriter {
    sections: Vec<(Tag, Vec<u8>)>,
}

impl BundleWriter {
    /// An empty bundle.
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds a section; tags must be unique.
    pub fn section(&mut self, tag: Tag, bytes: Vec<u8>) -> Result<&mut Self> {
        if self.sections.iter().any(|(t, _)| *t == tag) {
            bail!("section {} added twice", String::from_utf8_lossy(&tag));
        }
        if self.sections.len() == MAX_SECTIONS {
            bail!("a bundle holds at most {MAX_SECTIONS} sections");
        }
        self.sections.push((tag, bytes));
        Ok(self)
    }

    /// The bundle's bytes.
    pub fn finish(&self) -> Result<Vec<u8>> {
        let table_end = HEADER_LEN + self.sections.len() * ENTRY_LEN;
        let mut out = vec![0u8; table_end.next_multiple_of(SECTION_ALIGN)];
        out[..8].copy_from_slice(&MAGIC);
        out[8..10].copy_from_slice(&FORMAT_MAJOR.to_le_bytes());
        out[10..12].copy_from_slice(&FORMAT_MINOR.to_le_bytes());
        out[20..24].copy_from_slice(&(self.sections.len() as u32).to_le_bytes());
        for (i, (tag, bytes)) in self.sections.iter().enumerate() {
            let off = out.len();
            let e = HEADER_LEN + i * ENTRY_LEN;
            out[e..e + 4].copy_from_slice(tag);
            out[e + 4..e + 8].copy_from_slice(&u32::try_from(off)?.to_le_bytes());
            out[e + 8..e + 12].copy_from_slice(&u32::try_from(bytes.len())?.to_le_bytes());
            out[e + 12..e + 16].copy_from_slice(&crc32(bytes).to_le_bytes());
            out.extend_from_slice(bytes);
            out.resize(out.len().next_multiple_of(SECTION_ALIGN), 0);
        }
        let total = u32::try_from(out.len())?;
        out[16..20].copy_from_slice(&total.to_le_bytes());
        let crc = header_crc(&out, self.sections.len());
        out[24..28].copy_from_slice(&crc.to_le_bytes());
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use tod_core::bundle::Bundle;

    #[test]
    fn written_bundles_parse() {
        let mut w = BundleWriter::new();
        w.section(*b"CONF", b"abc".to_vec()).unwrap();
        w.section(*b"EDGF", vec![7; 100]).unwrap();
        assert!(w.section(*b"CONF", vec![]).is_err());
        let bytes = w.finish().unwrap();
        let b = Bundle::parse(&bytes).unwrap();
        assert_eq!(b.section(*b"CONF").unwrap(), b"abc");
        assert_eq!(b.section(*b"EDGF").unwrap(), &[7; 100][..]);
    }

    proptest! {
        /// Random bytes, truncations and bit flips of a valid bundle never panic the parser,
        /// and a damaged valid bundle is always rejected.
        #[test]
        fn parser_never_panics(data in proptest::collection::vec(any::<u8>(), 0..400),
                               cut in 0usize..200, flip in 0usize..2000) {
            let _ = Bundle::parse(&data);
            let mut w = BundleWriter::new();
            w.section(*b"AAAA", data.clone()).unwrap();
            w.section(*b"BBBB", data.iter().rev().copied().collect()).unwrap();
            let good = w.finish().unwrap();
            prop_assert!(Bundle::parse(&good).is_ok());
            let cut = cut.min(good.len() - 1);
            prop_assert!(Bundle::parse(&good[..cut]).is_err());
            let mut bad = good.clone();
            let bit = flip % (bad.len() * 8);
            bad[bit / 8] ^= 1 << (bit % 8);
            prop_assert!(Bundle::parse(&bad).is_err());
        }
    }
}
