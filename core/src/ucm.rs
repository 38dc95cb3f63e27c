//! The ultrametric contour map (UCM) of a layer's superpixels (spec §3 "Affinities and UCM",
//! §4 release fusion `E = O² + (1 − O)·U`).
//!
//! Greedy merging of the region adjacency graph: the atomic edges of [`crate::atomic_edges`]
//! are its edges, each with a boundary strength (u16 **Q0.16**) and a weight (its pixel
//! count, at least 1). The pair of current regions whose shared boundary has the smallest
//! mean strength (Σ strength·weight / Σ weight over every atomic edge now between them,
//! rounded to Q0.16) is merged, the boundaries of the merged region to each neighbour are
//! combined, and so on until every connected component is one region. Each atomic edge gets
//! the **level** of the merge that joined its two sides: `max(mean, level of the two merged
//! regions' own last merges)`, so levels never decrease up the merge tree and thresholding
//! the levels at any t gives closed contours (the map is ultrametric). Ties go to the pair
//! record with the smaller index (the first of its atomic edges in the table).
//!
//! Cost: O((R + E) log E) for R regions and E atomic edges — a binary min-heap of
//! `level << 32 | pair` keys with lazy invalidation (a popped key whose pair is gone or whose
//! mean changed is skipped), per-region singly linked incidence lists that are concatenated
//! in O(1) (only the shorter list of a merge is walked, so a list entry is walked O(log E)
//! times), and an open-addressing table from a region pair to its boundary record (tombstones,
//! rebuilt from the live records when 3/4 full). Integer only; all memory in the caller's
//! scratch ([`scratch_len`]).
//!
//! The boundary strength is the caller's: the detector uses the mean fused edge strength
//! along each atomic edge ([`mean_strength`]), or, with CONF flags bit 2, the release's
//! `1 − A_st` from the edge forest's leaf segmentations ([`crate::affinity`]).

use crate::arena::{bytes_for, Arena};
use crate::atomic_edges::{AtomicEdge, MAX_REGIONS};
use crate::{Error, ImageView};

/// Most atomic edges [`contours`] accepts (list slots are `u32`, two per edge).
pub const MAX_EDGES: usize = 1 << 28;

/// End of a list.
const NIL: u32 = u32::MAX;
/// An empty slot of the pair table (no pair key reaches it: keys are `lo << 16 | hi` with
/// `lo < hi ≤ 65534`).
const EMPTY: u32 = u32::MAX;
/// A deleted slot of the pair table.
const TOMB: u32 = u32::MAX - 1;
/// Fibonacci hashing multiplier (2^32 / golden ratio), spreads consecutive pair keys.
const HASH_MUL: u32 = 0x9E37_79B1;

/// Slots of the pair table for `edges` records: a power of two at least 4 · edges, so that a
/// rebuild at 3/4 load always leaves room (live records ≤ 1/4 of the slots).
fn table_slots(edges: usize) -> usize {
    (4 * edges.max(1)).next_power_of_two()
}

/// Bytes of scratch [`contours`] and [`mean_strength`] need for `regions` regions and `edges`
/// atomic edges (monotone in both, so capacities give a bound for every smaller layer).
pub fn scratch_len(regions: usize, edges: usize) -> usize {
    let h = table_slots(edges);
    let merging = bytes_for::<[u32; 2]>(edges) // pair record: current regions
        + 2 * bytes_for::<u64>(edges) // pair record: Σ strength·weight, Σ weight
        + bytes_for::<u8>(edges) // pair record alive
        + 3 * bytes_for::<u32>(edges) // pair record atomic-edge list head, tail; list links
        + bytes_for::<u32>(2 * edges) // incidence list links, two slots per record
        + 3 * bytes_for::<u32>(regions) // incidence list head, tail, length per region
        + bytes_for::<u16>(regions) // level of the region's last merge
        + bytes_for::<u64>(2 * edges) // heap
        + 2 * bytes_for::<u32>(h); // pair table keys and values
    let means = bytes_for::<u64>(edges) + bytes_for::<u32>(edges);
    merging.max(means)
}

/// Per atomic edge, the mean of `map` (u16 Q0.16) over its pixels, rounded (halves up), u16
/// Q0.16; 0 for an edge with no pixel. `edge_id`: 0 = no edge, else 1 + index into `out`
/// (an id beyond `out` is `ParameterOutOfRange`, checked before anything is written);
/// `scratch`: at least [`scratch_len`]`(0, out.len())` bytes.
pub fn mean_strength(
    map: ImageView<'_, u16>,
    edge_id: ImageView<'_, u16>,
    scratch: &mut [u8],
    out: &mut [u16],
) -> Result<(), Error> {
    if (map.width(), map.height()) != (edge_id.width(), edge_id.height()) {
        return Err(Error::SizeMismatch {
            expected: (map.width(), map.height()),
            got: (edge_id.width(), edge_id.height()),
        });
    }
    let e = out.len();
    crate::atomic_edges::check_ids(edge_id, e)?;
    let mut arena = Arena::new(scratch);
    let sum: &mut [u64] = arena.take(e)?;
    let cnt: &mut [u32] = arena.take(e)?;
    for (mrow, irow) in map.rows().zip(edge_id.rows()) {
        for (&v, &id) in mrow.iter().zip(irow) {
            if let Some(k) = usize::from(id).checked_sub(1) {
                if let (Some(s), Some(c)) = (sum.get_mut(k), cnt.get_mut(k)) {
                    *s += u64::from(v);
                    *c = c.saturating_add(1);
                }
            }
        }
    }
    for ((o, &s), &c) in out.iter_mut().zip(sum.iter()).zip(cnt.iter()) {
        let c = u64::from(c);
        *o = (s + c / 2)
            .checked_div(c)
            .map_or(0, |m| m.min(65535) as u16);
    }
    Ok(())
}

/// The pair key of regions `a != b`.
fn key(a: u32, b: u32) -> u32 {
    let (lo, hi) = if a < b { (a, b) } else { (b, a) };
    (lo << 16) | hi
}

/// Open-addressing map from a pair key to its record.
struct PairTable<'a> {
    keys: &'a mut [u32],
    vals: &'a mut [u32],
    /// Slots not EMPTY (live + tombstones).
    used: usize,
    shift: u32,
}

impl PairTable<'_> {
    fn home(&self, k: u32) -> usize {
        (k.wrapping_mul(HASH_MUL) >> self.shift) as usize
    }

    fn mask(&self) -> usize {
        self.keys.len() - 1
    }

    /// The slot holding `k`.
    fn slot(&self, k: u32) -> Option<usize> {
        let mut i = self.home(k);
        for _ in 0..self.keys.len() {
            match self.keys[i] {
                EMPTY => return None,
                x if x == k => return Some(i),
                _ => i = (i + 1) & self.mask(),
            }
        }
        None
    }

    fn get(&self, k: u32) -> Option<u32> {
        self.slot(k).map(|i| self.vals[i])
    }

    fn remove(&mut self, k: u32) {
        if let Some(i) = self.slot(k) {
            self.keys[i] = TOMB;
        }
    }

    /// Sets `k → v` (which must not be present); false when no slot is free.
    fn put(&mut self, k: u32, v: u32) -> bool {
        let mut i = self.home(k);
        for _ in 0..self.keys.len() {
            if self.keys[i] == EMPTY || self.keys[i] == TOMB {
                if self.keys[i] == EMPTY {
                    self.used += 1;
                }
                self.keys[i] = k;
                self.vals[i] = v;
                return true;
            }
            i = (i + 1) & self.mask();
        }
        false
    }

    fn full(&self) -> bool {
        4 * self.used >= 3 * self.keys.len()
    }

    fn clear(&mut self) {
        self.keys.fill(EMPTY);
        self.used = 0;
    }
}

/// A binary min-heap of u64 keys in a caller slice.
struct Heap<'a> {
    v: &'a mut [u64],
    len: usize,
}

impl Heap<'_> {
    fn push(&mut self, x: u64) -> Result<(), Error> {
        let cap = self.v.len();
        let slot = self.v.get_mut(self.len).ok_or(Error::BufferTooSmall {
            needed: cap + 1,
            got: cap,
        })?;
        *slot = x;
        let mut i = self.len;
        self.len += 1;
        while i > 0 {
            let p = (i - 1) / 2;
            if self.v[p] <= self.v[i] {
                break;
            }
            self.v.swap(p, i);
            i = p;
        }
        Ok(())
    }

    fn pop(&mut self) -> Option<u64> {
        if self.len == 0 {
            return None;
        }
        let top = self.v[0];
        self.len -= 1;
        self.v[0] = self.v[self.len];
        let mut i = 0;
        loop {
            let (l, r) = (2 * i + 1, 2 * i + 2);
            let mut m = i;
            if l < self.len && self.v[l] < self.v[m] {
                m = l;
            }
            if r < self.len && self.v[r] < self.v[m] {
                m = r;
            }
            if m == i {
                break;
            }
            self.v.swap(m, i);
            i = m;
        }
        Some(top)
    }
}

/// What [`contours`] did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct UcmCount {
    /// Merges performed (regions − connected components of the edge graph).
    pub merges: usize,
    /// Pair records combined because two boundaries came to separate the same two regions.
    pub combined: usize,
    /// Rebuilds of the pair table (tombstones cleared).
    pub rebuilds: usize,
}

/// The ultrametric contour map of a region adjacency graph (module doc): `regions` regions
/// (1..=65535), `table` the atomic edges (`a != b`, both `< regions`; any order, repeated
/// pairs are combined), `strength` one u16 **Q0.16** boundary strength per edge, `levels`
/// (out) one u16 **Q0.16** merge level per edge; `scratch` at least
/// [`scratch_len`]`(regions, table.len())` bytes.
///
/// Errors: `ParameterOutOfRange` for a bad region count or edge, more than [`MAX_EDGES`]
/// edges or `strength` shorter than `table`; `BufferTooSmall` for a short `levels` or
/// `scratch`. Nothing is written to `levels` on an error found before the merging.
pub fn contours(
    regions: usize,
    table: &[AtomicEdge],
    strength: &[u16],
    scratch: &mut [u8],
    levels: &mut [u16],
) -> Result<UcmCount, Error> {
    contours_in(
        regions,
        table,
        strength,
        scratch,
        levels,
        table_slots(table.len()),
    )
}

/// [`contours`] with a pair table of `slots` slots (a power of two, at least 2 and above the
/// edge count; tests use small ones to exercise the rebuild).
fn contours_in(
    regions: usize,
    table: &[AtomicEdge],
    strength: &[u16],
    scratch: &mut [u8],
    levels: &mut [u16],
    slots: usize,
) -> Result<UcmCount, Error> {
    let e = table.len();
    if !slots.is_power_of_two() || slots < 2 || slots <= e || slots > table_slots(e) {
        return Err(Error::ParameterOutOfRange);
    }
    if regions == 0 || regions > MAX_REGIONS || e > MAX_EDGES || strength.len() < e {
        return Err(Error::ParameterOutOfRange);
    }
    if table
        .iter()
        .any(|t| t.a == t.b || usize::from(t.a) >= regions || usize::from(t.b) >= regions)
    {
        return Err(Error::ParameterOutOfRange);
    }
    if levels.len() < e {
        return Err(Error::BufferTooSmall {
            needed: e,
            got: levels.len(),
        });
    }
    let needed = scratch_len(regions, e);
    if scratch.len() < needed {
        return Err(Error::BufferTooSmall {
            needed,
            got: scratch.len(),
        });
    }
    let levels = &mut levels[..e];
    let mut arena = Arena::new(scratch);
    // Pair records (one per atomic edge at the start; a record absorbs others).
    let end: &mut [[u32; 2]] = arena.take(e)?;
    let sum: &mut [u64] = arena.take(e)?;
    let weight: &mut [u64] = arena.take(e)?;
    let alive: &mut [u8] = arena.take(e)?;
    let first: &mut [u32] = arena.take(e)?;
    let last: &mut [u32] = arena.take(e)?;
    let atom_next: &mut [u32] = arena.take(e)?;
    // Incidence lists: slot 2p + s is record p seen from its end s.
    let slot_next: &mut [u32] = arena.take(2 * e)?;
    let head: &mut [u32] = arena.take(regions)?;
    let tail: &mut [u32] = arena.take(regions)?;
    let count: &mut [u32] = arena.take(regions)?;
    let height: &mut [u16] = arena.take(regions)?;
    let mut heap = Heap {
        v: arena.take(2 * e)?,
        len: 0,
    };
    let mut pairs = PairTable {
        keys: arena.take(slots)?,
        vals: arena.take(slots)?,
        used: 0,
        shift: 32 - slots.trailing_zeros(),
    };
    pairs.clear();
    head.fill(NIL);
    tail.fill(NIL);
    atom_next.fill(NIL);
    slot_next.fill(NIL);
    levels.fill(0);

    let mean = |s: u64, w: u64| -> u64 { (s.saturating_add(w / 2) / w.max(1)).min(65535) };
    let mut link = |head: &mut [u32], tail: &mut [u32], count: &mut [u32], r: usize, s: u32| {
        match tail[r] {
            NIL => head[r] = s,
            t => slot_next[t as usize] = s,
        }
        tail[r] = s;
        count[r] = count[r].saturating_add(1);
    };
    let mut out = UcmCount::default();
    for (p, (t, &st)) in table.iter().zip(strength).enumerate() {
        let (a, b) = (u32::from(t.a), u32::from(t.b));
        let w = u64::from(t.len.max(1));
        let k = key(a, b);
        if let Some(q) = pairs.get(k) {
            let q = q as usize;
            sum[q] = sum[q].saturating_add(u64::from(st) * w);
            weight[q] = weight[q].saturating_add(w);
            atom_next[last[q] as usize] = p as u32;
            last[q] = p as u32;
            out.combined += 1;
            continue;
        }
        pairs.put(k, p as u32);
        end[p] = [a, b];
        sum[p] = u64::from(st) * w;
        weight[p] = w;
        alive[p] = 1;
        first[p] = p as u32;
        last[p] = p as u32;
        link(head, tail, count, a as usize, 2 * p as u32);
        link(head, tail, count, b as usize, 2 * p as u32 + 1);
    }
    for p in 0..e {
        if alive[p] != 0 {
            heap.push((mean(sum[p], weight[p]) << 32) | p as u64)?;
        }
    }

    while let Some(top) = heap.pop() {
        let p = (top & u64::from(u32::MAX)) as usize;
        let lv = top >> 32;
        if alive.get(p) != Some(&1) || mean(sum[p], weight[p]) != lv {
            continue;
        }
        let [x0, y0] = end[p];
        let (x0, y0) = (x0 as usize, y0 as usize);
        let m = (lv as u16).max(height[x0]).max(height[y0]);
        // Every atomic edge of the boundary between the two regions.
        let mut i = first[p];
        while let Some(l) = levels.get_mut(i as usize) {
            *l = m;
            i = atom_next[i as usize];
        }
        alive[p] = 0;
        pairs.remove(key(x0 as u32, y0 as u32));
        out.merges += 1;
        // x survives; the shorter list (y's) is walked.
        let (x, y) = if count[x0] >= count[y0] {
            (x0, y0)
        } else {
            (y0, x0)
        };
        height[x] = m;
        let mut s = head[y];
        while s != NIL {
            let next = slot_next[s as usize];
            let q = (s / 2) as usize;
            let side = (s % 2) as usize;
            if alive[q] != 0 {
                let z = end[q][1 - side] as usize;
                pairs.remove(key(y as u32, z as u32));
                if z == x {
                    // A second record between the merged regions cannot exist (records of
                    // one pair are combined), but if it did its edges merge here too.
                    let mut i = first[q];
                    while let Some(l) = levels.get_mut(i as usize) {
                        *l = m;
                        i = atom_next[i as usize];
                    }
                    alive[q] = 0;
                } else if let Some(t) = pairs.get(key(x as u32, z as u32)) {
                    // x already borders z: one boundary record from now on.
                    let t = t as usize;
                    sum[t] = sum[t].saturating_add(sum[q]);
                    weight[t] = weight[t].saturating_add(weight[q]);
                    atom_next[last[t] as usize] = first[q];
                    last[t] = last[q];
                    alive[q] = 0;
                    out.combined += 1;
                    heap.push((mean(sum[t], weight[t]) << 32) | t as u64)?;
                } else {
                    end[q][side] = x as u32;
                    if pairs.full() {
                        out.rebuilds += 1;
                        pairs.clear();
                        for (r, (&[a, b], &al)) in end.iter().zip(alive.iter()).enumerate() {
                            if al != 0 {
                                pairs.put(key(a, b), r as u32);
                            }
                        }
                    } else {
                        pairs.put(key(x as u32, z as u32), q as u32);
                    }
                }
            }
            s = next;
        }
        // Concatenate y's list onto x's.
        if head[y] != NIL {
            match tail[x] {
                NIL => head[x] = head[y],
                t => slot_next[t as usize] = head[y],
            }
            tail[x] = tail[y];
        }
        count[x] = count[x].saturating_add(count[y]);
        head[y] = NIL;
        tail[y] = NIL;
        count[y] = 0;
    }
    Ok(out)
}

/// Paints per-edge values onto the edge pixels: `out[i] = levels[edge_id[i] − 1]`, 0 where
/// the id is 0 (u16, `width · height` values, tightly packed). An id beyond `levels` is
/// `ParameterOutOfRange` (checked before anything is written).
pub fn paint(edge_id: ImageView<'_, u16>, levels: &[u16], out: &mut [u16]) -> Result<(), Error> {
    let (w, h) = (edge_id.width(), edge_id.height());
    if out.len() < w * h {
        return Err(Error::BufferTooSmall {
            needed: w * h,
            got: out.len(),
        });
    }
    crate::atomic_edges::check_ids(edge_id, levels.len())?;
    for (orow, irow) in out.chunks_mut(w.max(1)).zip(edge_id.rows()) {
        for (o, &id) in orow.iter_mut().zip(irow) {
            *o = usize::from(id)
                .checked_sub(1)
                .and_then(|k| levels.get(k))
                .map_or(0, |&l| l);
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    extern crate std;
    use super::*;
    use std::vec;
    use std::vec::Vec;

    fn e(a: u16, b: u16, len: u32) -> AtomicEdge {
        AtomicEdge { a, b, len }
    }

    fn run(regions: usize, table: &[AtomicEdge], strength: &[u16]) -> (UcmCount, Vec<u16>) {
        let mut scratch = vec![0u8; scratch_len(regions, table.len())];
        let mut levels = vec![7u16; table.len()];
        let c = contours(regions, table, strength, &mut scratch, &mut levels).unwrap();
        (c, levels)
    }

    #[test]
    fn three_regions_by_hand() {
        // A | B on top, C below both: A-B strength 100 (len 2), A-C 300 (len 2), B-C 600
        // (len 3). First merge A+B at 100; then AB-C combines 300·2 + 600·3 = 2400 over 5
        // → 480.
        let t = [e(0, 1, 2), e(0, 2, 2), e(1, 2, 3)];
        let (c, l) = run(3, &t, &[100, 300, 600]);
        assert_eq!(l, [100, 480, 480]);
        assert_eq!(
            c,
            UcmCount {
                merges: 2,
                combined: 1,
                rebuilds: 0
            }
        );
    }

    #[test]
    fn merged_boundaries_combine() {
        // A chain A-B-C-D: A-B 500, B-C 100, C-D 50 (length 1) and A-C 0 (length 9). A+C at
        // 0; AC-D at 50; ACD-B through A-B and B-C: (500 + 100) / 2 = 300.
        let t = [e(0, 1, 1), e(1, 2, 1), e(2, 3, 1), e(0, 2, 9)];
        let (_, l) = run(4, &t, &[500, 100, 50, 0]);
        assert_eq!(l, [300, 300, 50, 0]);
        // A-B 600, B-C 400 (length 3), C-D 500, B-D 200: B+D at 200; BD-C = (400·3 + 500)/4
        // = 425; A last at 600.
        let t = [e(0, 1, 1), e(1, 2, 3), e(2, 3, 1), e(1, 3, 1)];
        let (_, l) = run(4, &t, &[600, 400, 500, 200]);
        assert_eq!(l, [600, 425, 425, 200]);
        // Rounding halves up: (1 + 2) / 2 = 1.5 → 2.
        let t = [e(0, 1, 1), e(1, 2, 1), e(0, 2, 1)];
        let (_, l) = run(3, &t, &[1, 0, 2]);
        assert_eq!(l, [2, 0, 2]);
    }

    #[test]
    fn components_repeats_and_isolated_regions() {
        // Two components {0,1}, {2,3} and an isolated region 4; a repeated pair (1, 0).
        let t = [e(0, 1, 1), e(2, 3, 2), e(1, 0, 3)];
        let (c, l) = run(5, &t, &[100, 7, 500]);
        // (100·1 + 500·3)/4 = 400.
        assert_eq!(l, [400, 7, 400]);
        assert_eq!(
            c,
            UcmCount {
                merges: 2,
                combined: 1,
                rebuilds: 0
            }
        );
        let (c, l) = run(1, &[], &[]);
        assert_eq!((c.merges, l.len()), (0, 0));
    }

    #[test]
    fn bad_input_is_an_error() {
        let mut s = vec![0u8; scratch_len(4, 2)];
        let mut l = [0u16; 2];
        let bad = [
            (4, vec![e(0, 0, 1)]),
            (4, vec![e(0, 4, 1)]),
            (0, vec![]),
            (70000, vec![]),
        ];
        for (r, t) in bad {
            assert_eq!(
                contours(r, &t, &[0, 0], &mut s, &mut l),
                Err(Error::ParameterOutOfRange)
            );
        }
        let t = [e(0, 1, 1), e(1, 2, 1)];
        assert_eq!(
            contours(4, &t, &[0], &mut s, &mut l),
            Err(Error::ParameterOutOfRange)
        );
        assert!(matches!(
            contours(4, &t, &[0, 0], &mut s, &mut l[..1]),
            Err(Error::BufferTooSmall { .. })
        ));
        let short = s.len() - 1;
        assert!(matches!(
            contours(4, &t, &[0, 0], &mut s[..short], &mut l),
            Err(Error::BufferTooSmall { .. })
        ));
        // Pair tables that cannot hold the records, or are not a power of two.
        for slots in [1, 2, 3, 16] {
            assert_eq!(
                contours_in(4, &t, &[0, 0], &mut s, &mut l, slots),
                Err(Error::ParameterOutOfRange),
                "{slots}"
            );
        }
        assert_eq!(
            contours_in(1, &[], &[], &mut s, &mut [], 1),
            Err(Error::ParameterOutOfRange)
        );
        assert!(contours_in(4, &t, &[0, 0], &mut s, &mut l, 4).is_ok());
    }

    #[test]
    fn mean_strength_and_paint() {
        let map = [10u16, 20, 30, 40, 50, 60];
        let ids = [1u16, 1, 0, 2, 2, 2];
        let mv = ImageView::new(&map[..], 3, 2).unwrap();
        let iv = ImageView::new(&ids[..], 3, 2).unwrap();
        let mut s = vec![0u8; scratch_len(0, 3)];
        let mut out = [9u16; 3];
        mean_strength(mv, iv, &mut s, &mut out).unwrap();
        assert_eq!(out, [15, 50, 0]);
        assert_eq!(
            mean_strength(mv, iv, &mut s, &mut out[..1]),
            Err(Error::ParameterOutOfRange)
        );
        let mut px = [9u16; 6];
        paint(iv, &[5, 6], &mut px).unwrap();
        assert_eq!(px, [5, 5, 0, 6, 6, 6]);
        assert_eq!(paint(iv, &[5], &mut px), Err(Error::ParameterOutOfRange));
    }

    /// A small deterministic generator (tests only).
    struct Lcg(u64);
    impl Lcg {
        fn next(&mut self) -> u32 {
            self.0 = self
                .0
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (self.0 >> 33) as u32
        }
    }

    fn find(p: &mut [usize], mut i: usize) -> usize {
        while p[i] != i {
            p[i] = p[p[i]];
            i = p[i];
        }
        i
    }

    fn assert_ultrametric(regions: usize, t: &[AtomicEdge], l: &[u16], what: &str) {
        let mut levels: Vec<u16> = l.to_vec();
        levels.sort_unstable();
        levels.dedup();
        for &th in &levels {
            let mut p: Vec<usize> = (0..regions).collect();
            for (x, &lv) in t.iter().zip(l) {
                if lv <= th {
                    let (ra, rb) = (find(&mut p, x.a.into()), find(&mut p, x.b.into()));
                    p[ra] = rb;
                }
            }
            for (x, &lv) in t.iter().zip(l) {
                if lv > th {
                    let (ra, rb) = (find(&mut p, x.a.into()), find(&mut p, x.b.into()));
                    assert_ne!(ra, rb, "{what}: edge {x:?} at {lv} inside t={th}");
                }
            }
        }
    }

    /// A 4-connected 64 x 64 grid of regions whose boundaries are stronger the coarser the
    /// quadtree level they cut (plus noise): the merging is balanced, so half the incidence
    /// entries are relabelled at every level and the pair table is rebuilt.
    #[test]
    fn large_grid_rebuilds_the_pair_table_and_stays_ultrametric() {
        let side = 64u16;
        let mut g = Lcg(3);
        let cut = |v: u16| 15 - (v ^ (v + 1)).leading_zeros() as u16;
        let mut t = Vec::new();
        let mut st = Vec::new();
        for y in 0..side {
            for x in 0..side {
                let r = y * side + x;
                if x + 1 < side {
                    t.push(e(r, r + 1, 1 + g.next() % 20));
                    st.push(8000 * cut(x) + (g.next() % 1000) as u16);
                }
                if y + 1 < side {
                    t.push(e(r, r + side, 1 + g.next() % 20));
                    st.push(8000 * cut(y) + (g.next() % 1000) as u16);
                }
            }
        }
        let regions = usize::from(side) * usize::from(side);
        let (c, l) = run(regions, &t, &st);
        assert_eq!(c.merges, regions - 1);
        assert_ultrametric(regions, &t, &l, "grid");
        // The smallest pair table (live records up to 8064 of 8192 slots) is rebuilt often
        // and gives the same levels.
        let mut scratch = vec![0u8; scratch_len(regions, t.len())];
        let mut small = vec![0u16; t.len()];
        let slots = (t.len() + 1).next_power_of_two();
        let c = contours_in(regions, &t, &st, &mut scratch, &mut small, slots).unwrap();
        assert!(c.rebuilds > 0, "{c:?}");
        assert_eq!(small, l);
    }

    /// Thresholding at every level gives closed contours: an edge above t never joins two
    /// regions already connected by edges at or below t (the map is ultrametric).
    #[test]
    fn random_graphs_are_ultrametric_and_never_panic() {
        let mut g = Lcg(7);
        for round in 0..300 {
            let regions = 1 + (g.next() % 40) as usize;
            let edges = (g.next() % 120) as usize;
            let mut t = Vec::new();
            let mut st = Vec::new();
            for _ in 0..edges {
                let a = (g.next() as usize % regions) as u16;
                let b = (g.next() as usize % regions) as u16;
                if a != b {
                    t.push(e(a, b, g.next() % 5));
                    st.push((g.next() % 65536) as u16);
                }
            }
            let (_, l) = run(regions, &t, &st);
            assert_ultrametric(regions, &t, &l, &std::format!("round {round}"));
            // Levels are means of strengths: within their range.
            if let (Some(&lo), Some(&hi)) = (st.iter().min(), st.iter().max()) {
                assert!(l.iter().all(|&v| (lo..=hi).contains(&v)), "round {round}");
            }
        }
    }
}
