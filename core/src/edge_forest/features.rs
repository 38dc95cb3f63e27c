//! Features of a channel patch (spec §2.3).
//!
//! A patch is the 16x16 window (32x32 image pixels at shrink 2) of the channels whose top-left
//! corner is (`r0`, `c0`) in channel coordinates. Feature ids:
//!
//! - `f < PIXEL_FEATURES` (3328): pixel feature, channel `z = f / 256`, column `c = (f mod 256)
//!   / 16`, row `r = f mod 16` (column-major inside the channel, as in the reference); the
//!   value is `reg[z][r0 + r][c0 + c]`, in the channel's own format (`u16`, see
//!   [`crate::channels`]).
//! - otherwise pairwise feature `g = f − 3328`: channel `z = g / 300`, pair `p = g mod 300` of
//!   the 25 cells of a 5x5 grid at coordinates [`CELL_AT`] (cell `q` at row `CELL_AT[q mod 5]`,
//!   column `CELL_AT[q / 5]`), pairs `(i < j)` in lexicographic order; the value is
//!   `sim[z][cell i] − sim[z][cell j]`, an `i32` in [−65535, 65535].
//!
//! Every value is an integer, so a tree threshold is an integer in the same domain and the
//! split test `value < threshold` is exact.

use crate::channels::{Channels, CHANNELS};

/// Side of a patch in channel pixels (32 image pixels at shrink 2).
pub const PATCH: usize = 16;
/// Cells per side of the self-similarity grid.
pub const CELLS: usize = 5;
/// Coordinates of the cell centres inside the patch.
pub const CELL_AT: [usize; CELLS] = [1, 4, 8, 11, 14];
/// Pairs of distinct cells.
pub const PAIRS: usize = CELLS * CELLS * (CELLS * CELLS - 1) / 2;
/// Pixel features (16 · 16 · 13).
pub const PIXEL_FEATURES: usize = PATCH * PATCH * CHANNELS;
/// All features (3328 + 300 · 13 = 7228).
pub const FEATURES: usize = PIXEL_FEATURES + PAIRS * CHANNELS;

/// Where a feature reads: precomputed once per feature id so that the per-pixel work is two
/// loads at most.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Tap {
    /// `reg[plane offset + row · width + col]` relative to the patch corner.
    Pixel {
        /// Channel.
        z: u8,
        /// Row inside the patch.
        r: u8,
        /// Column inside the patch.
        c: u8,
    },
    /// `sim[a] − sim[b]` relative to the patch corner.
    Pair {
        /// Channel.
        z: u8,
        /// Row and column of the first cell.
        a: (u8, u8),
        /// Row and column of the second cell.
        b: (u8, u8),
    },
}

/// The cell pair number `p` (lexicographic over `i < j`), or `None` past the last.
const fn pair(p: usize) -> Option<(usize, usize)> {
    let n = CELLS * CELLS;
    let mut i = 0;
    let mut rest = p;
    while i < n {
        let row = n - 1 - i;
        if rest < row {
            return Some((i, i + 1 + rest));
        }
        rest -= row;
        i += 1;
    }
    None
}

/// Row and column of cell `q` of the 5x5 grid.
const fn cell(q: usize) -> (u8, u8) {
    (CELL_AT[q % CELLS] as u8, CELL_AT[q / CELLS] as u8)
}

/// Decodes feature id `f`, or `None` when `f ≥ FEATURES`.
pub const fn tap(f: usize) -> Option<Tap> {
    if f < PIXEL_FEATURES {
        let z = f / (PATCH * PATCH);
        let c = (f % (PATCH * PATCH)) / PATCH;
        let r = f % PATCH;
        return Some(Tap::Pixel {
            z: z as u8,
            r: r as u8,
            c: c as u8,
        });
    }
    if f >= FEATURES {
        return None;
    }
    let g = f - PIXEL_FEATURES;
    let z = g / PAIRS;
    let Some((i, j)) = pair(g % PAIRS) else {
        return None;
    };
    Some(Tap::Pair {
        z: z as u8,
        a: cell(i),
        b: cell(j),
    })
}

/// The value of feature `f` for the patch at (`r0`, `c0`); 0 for an unknown id or a patch
/// outside the channels (callers validate both once, so this never happens in detection).
pub fn value(ch: &Channels<'_>, f: usize, r0: usize, c0: usize) -> i32 {
    let (w, n) = (ch.width, ch.width * ch.height);
    let at = |buf: &[u16], z: u8, r: u8, c: u8| {
        buf.get(z as usize * n + (r0 + r as usize) * w + c0 + c as usize)
            .map_or(0, |&v| i32::from(v))
    };
    match tap(f) {
        Some(Tap::Pixel { z, r, c }) => at(ch.reg, z, r, c),
        Some(Tap::Pair { z, a, b }) => at(ch.sim, z, a.0, a.1) - at(ch.sim, z, b.0, b.1),
        None => 0,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ids_decode_as_the_spec_says() {
        assert_eq!(FEATURES, 7228);
        assert_eq!(tap(0), Some(Tap::Pixel { z: 0, r: 0, c: 0 }));
        assert_eq!(tap(1), Some(Tap::Pixel { z: 0, r: 1, c: 0 }));
        assert_eq!(tap(16), Some(Tap::Pixel { z: 0, r: 0, c: 1 }));
        assert_eq!(
            tap(256 * 12 + 255),
            Some(Tap::Pixel {
                z: 12,
                r: 15,
                c: 15
            })
        );
        // First pair: cells 0 and 1 = (row 1, col 1) and (row 4, col 1).
        assert_eq!(
            tap(3328),
            Some(Tap::Pair {
                z: 0,
                a: (1, 1),
                b: (4, 1)
            })
        );
        // Cell 0 pairs with 24 others; pair 24 is cells (1, 2).
        assert_eq!(
            tap(3328 + 24),
            Some(Tap::Pair {
                z: 0,
                a: (4, 1),
                b: (8, 1)
            })
        );
        // Last pair of the last channel: cells 23 and 24 = (11, 14) and (14, 14).
        assert_eq!(
            tap(FEATURES - 1),
            Some(Tap::Pair {
                z: 12,
                a: (11, 14),
                b: (14, 14)
            })
        );
        assert_eq!(tap(FEATURES), None);
    }

    #[test]
    fn values_read_reg_and_sim() {
        // Two channels' worth is enough to address channel 0; planes are 20x18.
        let (w, h) = (20usize, 18usize);
        let mut reg = [0u16; 13 * 20 * 18];
        let mut sim = [0u16; 13 * 20 * 18];
        reg[(2 + 3) * w + 1 + 5] = 900; // channel 0, patch (2, 1), r = 3, c = 5
        sim[(2 + 1) * w + 1 + 1] = 50; // cell 0
        sim[(2 + 4) * w + 1 + 1] = 80; // cell 1
        let ch = Channels {
            width: w,
            height: h,
            reg: &reg,
            sim: &sim,
        };
        assert_eq!(value(&ch, 5 * 16 + 3, 2, 1), 900);
        assert_eq!(value(&ch, 3328, 2, 1), 50 - 80);
        assert_eq!(value(&ch, FEATURES, 2, 1), 0);
    }
}
