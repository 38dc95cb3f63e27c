//! CRC-32 (IEEE 802.3, reflected polynomial 0xEDB88320, initial value and final XOR
//! 0xFFFFFFFF), the checksum of the model bundle's sections. The table is built at compile
//! time.

const fn make_table() -> [u32; 256] {
    let mut table = [0u32; 256];
    let mut i = 0;
    while i < 256 {
        let mut c = i as u32;
        let mut k = 0;
        while k < 8 {
            c = if c & 1 != 0 {
                0xEDB8_8320 ^ (c >> 1)
            } else {
                c >> 1
            };
            k += 1;
        }
        table[i] = c;
        i += 1;
    }
    table
}

static TABLE: [u32; 256] = make_table();

/// CRC-32 of `data`.
pub fn crc32(data: &[u8]) -> u32 {
    crc32_parts(&[data])
}

/// CRC-32 of the concatenation of `parts`, without joining them.
pub fn crc32_parts(parts: &[&[u8]]) -> u32 {
    parts
        .iter()
        .fold(Crc32::new(), |c, part| c.update(part))
        .finish()
}

/// A running CRC-32: [`Crc32::update`] with pieces in order, then [`Crc32::finish`] gives
/// [`crc32`] of their concatenation (for data that comes in pieces, e.g. image rows).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Crc32(u32);

impl Default for Crc32 {
    fn default() -> Self {
        Self::new()
    }
}

impl Crc32 {
    /// The CRC of nothing yet.
    pub const fn new() -> Self {
        Self(!0)
    }

    /// Feeds `data`.
    pub fn update(self, data: &[u8]) -> Self {
        Self(data.iter().fold(self.0, |c, &b| {
            TABLE[((c ^ u32::from(b)) & 0xFF) as usize] ^ (c >> 8)
        }))
    }

    /// The checksum of everything fed.
    pub const fn finish(self) -> u32 {
        !self.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn running_crc_equals_the_one_shot_over_any_split() {
        let data: [u8; 37] = core::array::from_fn(|i| (i * 37 + 11) as u8);
        for cut in 0..=data.len() {
            let (a, b) = data.split_at(cut);
            assert_eq!(Crc32::new().update(a).update(b).finish(), crc32(&data));
        }
        assert_eq!(Crc32::default().finish(), crc32(&[]));
    }

    #[test]
    fn check_values() {
        // The standard check value of CRC-32/ISO-HDLC.
        assert_eq!(crc32(b"123456789"), 0xCBF4_3926);
        assert_eq!(crc32(b""), 0);
        assert_eq!(crc32_parts(&[b"1234", b"", b"56789"]), 0xCBF4_3926);
    }
}
