//! Boundaries, region adjacency and atomic edges of a superpixel label map (spec §3).
//!
//! An **atomic edge** is the boundary fragment shared by two regions `a < b`. Its pixels are
//! the boundary pixels whose entry in the per-pixel edge-id map is `1 + its index` (0 = not a
//! boundary pixel), so a later stage gathers per-edge statistics in one scan of that map.

/// One atomic edge: the two regions it separates and summary counts.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, bytemuck::Pod, bytemuck::Zeroable)]
#[repr(C)]
pub struct AtomicEdge {
    /// The smaller region label.
    pub a: u16,
    /// The larger region label.
    pub b: u16,
    /// Boundary pixels of this edge.
    pub len: u32,
}

/// How many atomic edges a map produced, and how many did not fit the caller's table.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct AtomicEdgeCount {
    /// Edges written to the table.
    pub count: usize,
    /// Edges found beyond the table's capacity (their pixels keep id 0).
    pub overflow: usize,
}

use crate::arena::{bytes_for, Arena};
use crate::{Error, ImageView};

/// Largest region count [`extract`] accepts (labels are `u16`).
pub const MAX_REGIONS: usize = 65535;

/// Bytes of scratch [`extract`] needs for a `width` x `height` label map of `regions` regions
/// (a `u32` pair key per pixel and a sorted list of them; `regions` does not change it).
pub fn scratch_len(width: usize, height: usize, regions: usize) -> usize {
    let _ = regions;
    2 * bytes_for::<u32>(width * height)
}

/// `ParameterOutOfRange` when an id of `edge_id` (0 = none, else 1 + the edge's index) names
/// an edge beyond the `edges` a per-edge table holds: the check before painting per-edge
/// values onto the pixels.
pub fn check_ids(edge_id: ImageView<'_, u16>, edges: usize) -> Result<(), Error> {
    if edge_id
        .rows()
        .any(|r| r.iter().any(|&id| usize::from(id) > edges))
    {
        return Err(Error::ParameterOutOfRange);
    }
    Ok(())
}

/// The pair key of regions `l` and `m` (`a < b`): `a << 16 | b`.
fn key(l: u16, m: u16) -> u32 {
    let (a, b) = if l < m { (l, m) } else { (m, l) };
    (u32::from(a) << 16) | u32::from(b)
}

/// Boundary pixels and atomic edges of a label map (spec §3, "Boundaries").
///
/// `labels`: region labels `0..regions`; `edges`: u16 Q0.16 edge map of the same size;
/// `scratch`: at least [`scratch_len`] bytes; `edge_id` (out): `w·h` entries, row-major
/// without padding, `1 +` the index of the pixel's atomic edge in `table`, 0 for a non-boundary
/// pixel; `table` (out): the atomic edges sorted by `(a, b)`, one per region pair that keeps
/// boundary pixels, `len` its pixel count. Edges beyond `table.len()` (or beyond 65535, the
/// id range) are counted in `overflow` and their pixels keep id 0.
///
/// Boundary: for every pair of differently labelled right or down neighbours, the pixel with
/// the larger edge value (the left or upper one on a tie) is marked, with the pair that marked
/// it first in raster order. Thinning: in every 2x2 block (raster order) whose four pixels are
/// all marked, the pixel with the smallest edge value (first in the order top-left, top-right,
/// bottom-left, bottom-right on a tie) among those whose pair another pixel of the block also
/// carries is unmarked, so thinning never removes a pair from a block. A boundary pixel's
/// edge therefore always joins its own region and a 4-neighbour's.
///
/// Errors: `SizeMismatch` when the maps differ in size, `ParameterOutOfRange` when `regions`
/// is 0 or above 65535 or a label is `≥ regions`, `BufferTooSmall` for a short `edge_id` or
/// `scratch`.
pub fn extract(
    labels: ImageView<'_, u16>,
    regions: usize,
    edges: ImageView<'_, u16>,
    scratch: &mut [u8],
    edge_id: &mut [u16],
    table: &mut [AtomicEdge],
) -> Result<AtomicEdgeCount, Error> {
    let (w, h) = (labels.width(), labels.height());
    if (edges.width(), edges.height()) != (w, h) {
        return Err(Error::SizeMismatch {
            expected: (w, h),
            got: (edges.width(), edges.height()),
        });
    }
    if regions == 0 || regions > MAX_REGIONS {
        return Err(Error::ParameterOutOfRange);
    }
    if labels
        .rows()
        .any(|r| r.iter().any(|&l| usize::from(l) >= regions))
    {
        return Err(Error::ParameterOutOfRange);
    }
    let n = w * h;
    if edge_id.len() < n {
        return Err(Error::BufferTooSmall {
            needed: n,
            got: edge_id.len(),
        });
    }
    let needed = scratch_len(w, h, regions);
    if scratch.len() < needed {
        return Err(Error::BufferTooSmall {
            needed,
            got: scratch.len(),
        });
    }
    let edge_id = &mut edge_id[..n];
    let mut arena = Arena::new(scratch);
    // Per-pixel pair key; NONE = not a boundary pixel.
    const NONE: u32 = u32::MAX;
    let keys: &mut [u32] = arena.take(n)?;
    let list: &mut [u32] = arena.take(n)?;
    keys.fill(NONE);

    // Marking.
    for y in 0..h {
        let (Some(lr), Some(er)) = (labels.row(y), edges.row(y)) else {
            return Err(Error::EmptyImage);
        };
        for x in 0..w {
            let i = y * w + x;
            let l = lr[x];
            if x + 1 < w && lr[x + 1] != l {
                let k = key(l, lr[x + 1]);
                let j = if er[x + 1] > er[x] { i + 1 } else { i };
                if keys[j] == NONE {
                    keys[j] = k;
                }
            }
            if let (Some(ld), Some(ed)) = (labels.row(y + 1), edges.row(y + 1)) {
                if ld[x] != l {
                    let k = key(l, ld[x]);
                    let j = if ed[x] > er[x] { i + w } else { i };
                    if keys[j] == NONE {
                        keys[j] = k;
                    }
                }
            }
        }
    }

    // Thinning.
    for y in 0..h.saturating_sub(1) {
        let (Some(e0), Some(e1)) = (edges.row(y), edges.row(y + 1)) else {
            return Err(Error::EmptyImage);
        };
        for x in 0..w.saturating_sub(1) {
            let idx = [
                y * w + x,
                y * w + x + 1,
                (y + 1) * w + x,
                (y + 1) * w + x + 1,
            ];
            let ev = [e0[x], e0[x + 1], e1[x], e1[x + 1]];
            let ks = idx.map(|i| keys[i]);
            if ks.contains(&NONE) {
                continue;
            }
            let mut drop: Option<usize> = None;
            for c in 0..4 {
                let shared = (0..4).any(|d| d != c && ks[d] == ks[c]);
                if shared && drop.is_none_or(|b| ev[c] < ev[b]) {
                    drop = Some(c);
                }
            }
            if let Some(c) = drop {
                keys[idx[c]] = NONE;
            }
        }
    }

    // Distinct pairs, sorted by (a, b).
    let mut m = 0usize;
    for (slot, &k) in list.iter_mut().zip(keys.iter().filter(|&&k| k != NONE)) {
        *slot = k;
        m += 1;
    }
    let list = &mut list[..m];
    list.sort_unstable();
    let mut distinct = 0usize;
    for i in 0..m {
        if distinct == 0 || list[i] != list[distinct - 1] {
            list[distinct] = list[i];
            distinct += 1;
        }
    }
    let pairs = &list[..distinct];
    let cap = table.len().min(MAX_REGIONS).min(distinct);
    for (t, &k) in table.iter_mut().zip(pairs.iter()).take(cap) {
        *t = AtomicEdge {
            a: (k >> 16) as u16,
            b: (k & 0xFFFF) as u16,
            len: 0,
        };
    }
    for (id, &k) in edge_id.iter_mut().zip(keys.iter()) {
        *id = 0;
        if k == NONE {
            continue;
        }
        if let Ok(e) = pairs.binary_search(&k) {
            if let Some(t) = table.get_mut(e).filter(|_| e < cap) {
                t.len += 1;
                *id = (e + 1) as u16;
            }
        }
    }
    Ok(AtomicEdgeCount {
        count: cap,
        overflow: distinct - cap,
    })
}

#[cfg(test)]
mod tests {
    extern crate std;
    use super::*;
    use std::{vec, vec::Vec};

    /// Labels from ASCII art: 'A' = 0, 'B' = 1, ...
    fn art(rows: &[&str]) -> (Vec<u16>, usize, usize) {
        let w = rows[0].len();
        let l = rows
            .iter()
            .flat_map(|r| r.bytes().map(|b| u16::from(b - b'A')))
            .collect();
        (l, w, rows.len())
    }

    /// Edge ids as ASCII art: '.' = 0, digits 1..9.
    fn ids_art(ids: &[u16], w: usize) -> Vec<std::string::String> {
        ids.chunks(w)
            .map(|r| {
                r.iter()
                    .map(|&i| {
                        if i == 0 {
                            '.'
                        } else {
                            char::from(b'0' + i as u8)
                        }
                    })
                    .collect()
            })
            .collect()
    }

    fn run(
        labels: &[u16],
        w: usize,
        h: usize,
        edges: &[u16],
        regions: usize,
        cap: usize,
    ) -> (AtomicEdgeCount, Vec<u16>, Vec<AtomicEdge>) {
        let mut scratch = vec![0u8; scratch_len(w, h, regions)];
        let mut ids = vec![9u16; w * h];
        let mut table = vec![AtomicEdge::default(); cap];
        let c = extract(
            ImageView::new(labels, w, h).unwrap(),
            regions,
            ImageView::new(edges, w, h).unwrap(),
            &mut scratch,
            &mut ids,
            &mut table,
        )
        .unwrap();
        (c, ids, table)
    }

    fn e(a: u16, b: u16, len: u32) -> AtomicEdge {
        AtomicEdge { a, b, len }
    }

    #[test]
    fn three_regions_flat_edges_mark_the_left_and_upper_pixel() {
        let (l, w, h) = art(&["AAABBB", "AAABBB", "AAACCC", "AAACCC"]);
        let (c, ids, table) = run(&l, w, h, &vec![0; w * h], 3, 8);
        assert_eq!(
            c,
            AtomicEdgeCount {
                count: 3,
                overflow: 0
            }
        );
        assert_eq!(&table[..3], &[e(0, 1, 2), e(0, 2, 2), e(1, 2, 3)]);
        assert_eq!(ids_art(&ids, w), ["..1...", "..1333", "..2...", "..2..."]);
    }

    #[test]
    fn three_regions_boundary_follows_the_stronger_edge() {
        let (l, w, h) = art(&["AAABBB", "AAABBB", "AAACCC", "AAACCC"]);
        let edges: Vec<u16> = (0..w * h)
            .map(|i| if i % w == 3 { 1000 } else { 0 })
            .collect();
        let (c, ids, table) = run(&l, w, h, &edges, 3, 8);
        assert_eq!(
            c,
            AtomicEdgeCount {
                count: 3,
                overflow: 0
            }
        );
        assert_eq!(&table[..3], &[e(0, 1, 2), e(0, 2, 2), e(1, 2, 2)]);
        assert_eq!(ids_art(&ids, w), ["...1..", "...133", "...2..", "...2.."]);
    }

    #[test]
    fn thinning_drops_the_weakest_repeated_pair_and_overflow_is_counted() {
        let (l, w, h) = art(&["AABB", "CCDD", "EEFF"]);
        let zeros = vec![0; w * h];
        let (c, ids, table) = run(&l, w, h, &zeros, 6, 8);
        assert_eq!(
            c,
            AtomicEdgeCount {
                count: 7,
                overflow: 0
            }
        );
        assert_eq!(
            &table[..7],
            &[
                e(0, 1, 1),
                e(0, 2, 1),
                e(1, 3, 1),
                e(2, 3, 1),
                e(2, 4, 1),
                e(3, 5, 2),
                e(4, 5, 1)
            ]
        );
        assert_eq!(ids_art(&ids, w), ["21.3", "5466", ".7.."]);
        let (c, ids, table) = run(&l, w, h, &zeros, 6, 3);
        assert_eq!(
            c,
            AtomicEdgeCount {
                count: 3,
                overflow: 4
            }
        );
        assert_eq!(table, [e(0, 1, 1), e(0, 2, 1), e(1, 3, 1)]);
        assert_eq!(ids_art(&ids, w), ["21.3", "....", "...."]);
    }

    #[test]
    fn bad_input_is_an_error() {
        let l = [0u16, 1, 2, 3];
        let ed = [0u16; 4];
        let mut s = vec![0u8; scratch_len(2, 2, 4)];
        let mut ids = [0u16; 4];
        let mut t = [AtomicEdge::default(); 4];
        let lv = ImageView::new(&l, 2, 2).unwrap();
        let ev = ImageView::new(&ed, 2, 2).unwrap();
        assert_eq!(
            extract(lv, 3, ev, &mut s, &mut ids, &mut t),
            Err(Error::ParameterOutOfRange)
        );
        assert_eq!(
            extract(lv, 0, ev, &mut s, &mut ids, &mut t),
            Err(Error::ParameterOutOfRange)
        );
        assert!(matches!(
            extract(
                lv,
                4,
                ImageView::new(&ed, 4, 1).unwrap(),
                &mut s,
                &mut ids,
                &mut t
            ),
            Err(Error::SizeMismatch { .. })
        ));
        assert!(matches!(
            extract(lv, 4, ev, &mut s, &mut ids[..3], &mut t),
            Err(Error::BufferTooSmall { needed: 4, got: 3 })
        ));
        let short = s.len() - 1;
        assert!(matches!(
            extract(lv, 4, ev, &mut s[..short], &mut ids, &mut t),
            Err(Error::BufferTooSmall { .. })
        ));
        assert!(extract(lv, 4, ev, &mut s, &mut ids, &mut []).is_ok());
    }
}
