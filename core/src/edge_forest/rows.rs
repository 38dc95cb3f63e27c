//! Bit-row sets of window pixels, for the two-segment leaves of sharpening
//! ([`super::detect`](mod@super::detect)) and for the check at parse ([`super::model`]).
//!
//! A set of pixels of the g x g output window (g ≤ [`MAX_OUT`]) is [`BitRows`]: bit j + 1 of
//! entry i + 1 is pixel (i, j). Entries 0 and g + 1, bit 0 and bits above g are a border that
//! no function here sets, so that the neighbours of every window pixel are plain shifts.

use super::model::MAX_OUT;

/// Entries of a [`BitRows`]: a power of two above g + 2, so that an index masked with
/// `ROWS − 1` needs no bounds check.
pub const ROWS: usize = (MAX_OUT + 2).next_power_of_two();
/// The mask of [`ROWS`].
pub const ROW_MASK: usize = ROWS - 1;

/// A set of window pixels (see the module documentation).
pub type BitRows = [u32; ROWS];

/// Bit j of the result is bit 0 of byte j of `bytes` (little-endian).
#[inline]
pub fn byte_bits(bytes: u64) -> u32 {
    // Byte k's bit 0 (bit 8k) times 2^(56 − 7k) lands at bit 56 + k; no two products overlap
    // at or above bit 56 and no carry reaches it (the other products sit at distinct bits).
    const GATHER: u64 = 0x0102_0408_1020_4080;
    const LOW_BITS: u64 = 0x0101_0101_0101_0101;
    ((bytes & LOW_BITS).wrapping_mul(GATHER) >> 56) as u32
}

/// Bits 1..=g: the window's columns.
#[inline]
pub const fn width_mask(g: usize) -> u32 {
    ((1u32 << g) - 1) << 1
}

/// The pixels labelled 1 of a g x g segmentation (`g · g` bytes, row-major) whose labels are
/// 0 and 1 (of any other label only bit 0 counts).
#[inline]
pub fn label_rows(seg: &[u8], g: usize) -> BitRows {
    let mut rows = [0u32; ROWS];
    for (i, row) in seg.chunks_exact(g).enumerate().take(g) {
        let v = match row.first_chunk::<16>() {
            Some(&b) => u128::from_le_bytes(b),
            None => {
                let mut bytes = [0u8; 16];
                for (b, &s) in bytes.iter_mut().zip(row) {
                    *b = s;
                }
                u128::from_le_bytes(bytes)
            }
        };
        let bits = byte_bits(v as u64) | byte_bits((v >> 64) as u64) << 8;
        rows[(i + 1) & ROW_MASK] = (bits << 1) & width_mask(g);
    }
    rows
}

/// The pixels of a two-label set `rows` with a 4-neighbour inside the window of the other
/// label (a neighbour outside the window never differs).
#[inline]
pub fn edge_rows(rows: &BitRows, g: usize) -> BitRows {
    let width = width_mask(g);
    let right = width & (width >> 1);
    let left = width & (width << 1);
    let mut edges = [0u32; ROWS];
    for r in 1..=g {
        let x = rows[r & ROW_MASK];
        let mut d = ((x ^ (x >> 1)) & right) | ((x ^ (x << 1)) & left);
        if r > 1 {
            d |= x ^ rows[(r - 1) & ROW_MASK];
        }
        if r < g {
            d |= x ^ rows[(r + 1) & ROW_MASK];
        }
        edges[r & ROW_MASK] = d & width;
    }
    edges
}

/// `set` and every window pixel with a 4-neighbour in `set`.
pub fn grow(set: &BitRows, g: usize) -> BitRows {
    let width = width_mask(g);
    let mut out = [0u32; ROWS];
    for r in 1..=g {
        let x = set[r & ROW_MASK];
        // Rows 0 and g + 1 of `set` are empty, so up and down need no test.
        out[r & ROW_MASK] =
            (x | x << 1 | x >> 1 | set[(r - 1) & ROW_MASK] | set[(r + 1) & ROW_MASK]) & width;
    }
    out
}

/// The pixels of a pool list (entries `i · g + j`), and whether no pixel is listed twice.
/// Entries at or above g² are ignored (a parsed model has none).
pub fn pixel_rows(pool: &[u8], g: usize) -> (BitRows, bool) {
    let mut rows = [0u32; ROWS];
    let mut once = true;
    for &p in pool {
        let p = usize::from(p);
        if p >= g * g {
            continue;
        }
        let (r, bit) = ((p / g + 1) & ROW_MASK, 2u32 << (p % g));
        once &= rows[r] & bit == 0;
        rows[r] |= bit;
    }
    (rows, once)
}

/// True when every pixel of `a` is in `b`.
pub fn within(a: &BitRows, b: &BitRows) -> bool {
    a.iter().zip(b).all(|(&x, &y)| x & !y == 0)
}

/// The union of two sets.
pub fn union(a: &BitRows, b: &BitRows) -> BitRows {
    let mut out = *a;
    for (o, &y) in out.iter_mut().zip(b) {
        *o |= y;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn byte_bits_gathers_bit_zero_of_every_byte() {
        for k in 0u32..256 {
            let mut bytes = [0u8; 8];
            for (j, b) in bytes.iter_mut().enumerate() {
                // Bit 0 from k, other bits noise that must not leak.
                *b = ((k >> j) & 1) as u8 | (0xA4u8.rotate_left(j as u32) & 0xFE);
            }
            assert_eq!(byte_bits(u64::from_le_bytes(bytes)), k);
        }
    }

    #[test]
    fn rows_of_a_hand_built_segmentation() {
        // 4 x 4: label 1 in the right half of rows 0-1 and the whole of row 3.
        let seg = [0, 0, 1, 1, 0, 0, 1, 1, 0, 0, 0, 0, 1, 1, 1, 1];
        let rows = label_rows(&seg, 4);
        assert_eq!(rows[..6], [0, 0b11000, 0b11000, 0, 0b11110, 0]);
        let edges = edge_rows(&rows, 4);
        // Row 0: columns 1 and 2 (left-right pair); row 1: the same pair and columns 2, 3
        // (row 2 below is 0); rows 2 and 3: every column (they differ everywhere).
        assert_eq!(edges[1], 0b01100);
        assert_eq!(edges[2], 0b11100);
        assert_eq!(edges[3], 0b11110);
        assert_eq!(edges[4], 0b11110);
        assert_eq!(edges[0] | edges[5], 0);
        let (set, once) = pixel_rows(&[0, 5, 15, 5], 4);
        assert!(!once);
        assert_eq!(set[..6], [0, 0b10, 0b100, 0, 0b10000, 0]);
        assert_eq!(grow(&set, 4)[..6], [0, 0b110, 0b1110, 0b10100, 0b11000, 0]);
        assert!(within(&set, &grow(&set, 4)));
        assert!(!within(&grow(&set, 4), &set));
    }
}
