//! f64 reference of the ultrametric contour map (`tod_core::ucm`): the same greedy merging
//! of the region adjacency graph by mean boundary strength, in floating point and with
//! ordinary collections.
//!
//! Strengths are in [0, 1]; a pair's mean is Σ strength·weight / Σ weight over the atomic
//! edges between the two current regions (weight = pixel count, at least 1), unrounded; ties
//! go to the smaller record index; a merge's level is `max(mean, levels of the two regions'
//! last merges)`.

use std::cmp::Reverse;
use std::collections::{BinaryHeap, HashMap};
use tod_core::atomic_edges::AtomicEdge;

/// Per atomic edge, the mean of `map` (u16 Q0.16 values, read as value / 65536) over its
/// pixels (`edge_id`: 0 none, else 1 + index); 0 for an edge without pixels.
pub fn mean_strength(map: &[u16], edge_id: &[u16], edges: usize) -> Vec<f64> {
    let mut sum = vec![0.0f64; edges];
    let mut cnt = vec![0usize; edges];
    for (&v, &id) in map.iter().zip(edge_id) {
        if let Some(k) = usize::from(id).checked_sub(1).filter(|&k| k < edges) {
            sum[k] += f64::from(v) / 65536.0;
            cnt[k] += 1;
        }
    }
    sum.iter()
        .zip(&cnt)
        .map(|(&s, &c)| if c == 0 { 0.0 } else { s / c as f64 })
        .collect()
}

/// The merge level of every atomic edge, in [0, 1] (module doc). Edges must join two
/// different regions below `regions`; repeated pairs are combined.
pub fn contours(regions: usize, table: &[AtomicEdge], strength: &[f64]) -> Vec<f64> {
    let e = table.len();
    let mut levels = vec![0.0f64; e];
    // Records: Σ s·w, Σ w, the atomic edges, the two current regions.
    let mut sum = vec![0.0f64; e];
    let mut weight = vec![0.0f64; e];
    let mut atoms: Vec<Vec<usize>> = vec![Vec::new(); e];
    let mut ends = vec![(0usize, 0usize); e];
    let mut alive = vec![false; e];
    let mut version = vec![0u64; e];
    // Per region: neighbour → record.
    let mut adj: Vec<HashMap<usize, usize>> = vec![HashMap::new(); regions];
    let mut height = vec![0.0f64; regions];
    for (p, (t, &s)) in table.iter().zip(strength).enumerate() {
        let (a, b) = (usize::from(t.a), usize::from(t.b));
        let w = f64::from(t.len.max(1));
        if let Some(&q) = adj[a].get(&b) {
            sum[q] += s * w;
            weight[q] += w;
            atoms[q].push(p);
            continue;
        }
        sum[p] = s * w;
        weight[p] = w;
        atoms[p].push(p);
        ends[p] = (a, b);
        alive[p] = true;
        adj[a].insert(b, p);
        adj[b].insert(a, p);
    }
    let key = |s: f64, w: f64| (s / w).to_bits();
    let mut heap = BinaryHeap::new();
    for p in 0..e {
        if alive[p] {
            heap.push(Reverse((key(sum[p], weight[p]), p, 0u64)));
        }
    }
    while let Some(Reverse((_, p, v))) = heap.pop() {
        if !alive[p] || version[p] != v {
            continue;
        }
        alive[p] = false;
        let (a, b) = ends[p];
        let m = (sum[p] / weight[p]).max(height[a]).max(height[b]);
        for &i in &atoms[p] {
            levels[i] = m;
        }
        // The smaller neighbour map goes into the larger.
        let (x, y) = if adj[a].len() >= adj[b].len() {
            (a, b)
        } else {
            (b, a)
        };
        height[x] = m;
        adj[x].remove(&y);
        let moved: Vec<(usize, usize)> = adj[y].drain().filter(|&(z, _)| z != x).collect();
        for (z, q) in moved {
            adj[z].remove(&y);
            if let Some(&t) = adj[x].get(&z) {
                sum[t] += sum[q];
                weight[t] += weight[q];
                let mv = std::mem::take(&mut atoms[q]);
                atoms[t].extend(mv);
                alive[q] = false;
                version[t] += 1;
                heap.push(Reverse((key(sum[t], weight[t]), t, version[t])));
            } else {
                ends[q] = (x, z);
                adj[x].insert(z, q);
                adj[z].insert(x, q);
            }
        }
    }
    levels
}

/// The per-pixel map: the level of the pixel's atomic edge, 0 off the edges.
pub fn paint(edge_id: &[u16], levels: &[f64]) -> Vec<f64> {
    edge_id
        .iter()
        .map(|&id| {
            usize::from(id)
                .checked_sub(1)
                .and_then(|k| levels.get(k))
                .copied()
                .unwrap_or(0.0)
        })
        .collect()
}

/// The layer's UCM on its pixels from the fused map (u16 Q0.16), as the detector forms it:
/// the mean fused strength along each atomic edge, merged.
pub fn ucm_map(regions: usize, table: &[AtomicEdge], fused: &[u16], edge_id: &[u16]) -> Vec<f64> {
    let strength = mean_strength(fused, edge_id, table.len());
    paint(edge_id, &contours(regions, table, &strength))
}
