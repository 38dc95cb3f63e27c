//! Float reference of the superpixel and atomic-edge stages (spec §3), mirroring
//! `tod_core::superpixels::segment` and `tod_core::atomic_edges::extract` stage for stage:
//! the same 2x2 downsampling, grid start, sticky sweeps in the same raster and candidate
//! order, x2 upsampling, full-resolution sweeps and relabelling, but with the spec's σ weights
//! in f64, positions in pixels, colour in [0, 1] and edges in [0, 1] (Q0.16 / 65536), and
//! means kept exactly. Written for clarity, not speed.
//!
//! Also here: measures that compare two segmentations (boundary agreement within a tolerance,
//! achievable segmentation accuracy) and [`draw_boundaries`], which paints region boundaries
//! over an image for pictures.

use std::collections::BTreeMap;
use tod_core::atomic_edges::{AtomicEdge, AtomicEdgeCount};
use tod_core::superpixels::{grid_dims, SuperpixelConfig, MAX_REGIONS};

/// The spec's σ weights of one level.
#[derive(Clone, Copy, Debug)]
pub struct Sigmas {
    /// σ_x, per px².
    pub x: f64,
    /// σ_c, per unit RGB distance squared.
    pub c: f64,
    /// σ_e, per unit edge.
    pub e: f64,
    /// σ_s (divided by the region's pixel count).
    pub s: f64,
}

impl Sigmas {
    /// Full-resolution σ of `config`: σ_s = kα/1e4, σ_x = α/1e4, σ_e = (1−α)β, σ_c = (1−α)(1−β).
    pub fn full(config: &SuperpixelConfig) -> Self {
        let a = f64::from(config.alpha) / 65536.0;
        let b = f64::from(config.beta) / 65536.0;
        Self {
            x: a / 1e4,
            c: (1.0 - a) * (1.0 - b),
            e: (1.0 - a) * b,
            s: f64::from(config.k) * a / 1e4,
        }
    }

    /// Half-resolution σ: 4σ_x and σ_s/4.
    pub fn half(config: &SuperpixelConfig) -> Self {
        let f = Self::full(config);
        Self {
            x: 4.0 * f.x,
            s: f.s / 4.0,
            ..f
        }
    }
}

#[derive(Clone, Copy, Default)]
struct Region {
    sx: f64,
    sy: f64,
    sc: [f64; 3],
    n: f64,
}

impl Region {
    fn mean(&self) -> (f64, f64, [f64; 3]) {
        (
            self.sx / self.n,
            self.sy / self.n,
            self.sc.map(|s| s / self.n),
        )
    }
}

/// One resolution level: colour in [0, 1], edges in [0, 1].
struct Level {
    w: usize,
    h: usize,
    rgb: Vec<[f64; 3]>,
    edge: Vec<f64>,
}

fn regions_of(level: &Level, lab: &[u16], count: usize) -> Vec<Region> {
    let mut r = vec![Region::default(); count];
    for (i, &l) in lab.iter().enumerate() {
        let g = &mut r[l as usize];
        g.sx += (i % level.w) as f64;
        g.sy += (i / level.w) as f64;
        for k in 0..3 {
            g.sc[k] += level.rgb[i][k];
        }
        g.n += 1.0;
    }
    r
}

fn sweeps(level: &Level, lab: &mut [u16], regions: &mut [Region], s: &Sigmas, max: u8) {
    let (w, h) = (level.w, level.h);
    for _ in 0..max {
        let mut moved = 0;
        for y in 0..h {
            for x in 0..w {
                let i = y * w + x;
                let cur = lab[i];
                let mut nb: Vec<(u16, f64)> = Vec::with_capacity(4);
                if y > 0 {
                    nb.push((lab[i - w], level.edge[i - w]));
                }
                if x > 0 {
                    nb.push((lab[i - 1], level.edge[i - 1]));
                }
                if x + 1 < w {
                    nb.push((lab[i + 1], level.edge[i + 1]));
                }
                if y + 1 < h {
                    nb.push((lab[i + w], level.edge[i + w]));
                }
                if nb.iter().all(|&(l, _)| l == cur) {
                    continue;
                }
                let c = level.rgb[i];
                let cost = |t: u16| {
                    let r = &regions[t as usize];
                    let (mx, my, mc) = r.mean();
                    let e = nb
                        .iter()
                        .filter(|&&(l, _)| l != t)
                        .map(|&(_, e)| e)
                        .fold(1.0f64, f64::min);
                    let dc: f64 = (0..3).map(|k| (mc[k] - c[k]).powi(2)).sum();
                    s.x * ((mx - x as f64).powi(2) + (my - y as f64).powi(2)) + s.c * dc - s.e * e
                        + s.s / r.n
                };
                let mut best = (cur, cost(cur));
                let mut tried = vec![cur];
                for &(t, _) in &nb {
                    if tried.contains(&t) {
                        continue;
                    }
                    tried.push(t);
                    let ct = cost(t);
                    if ct < best.1 {
                        best = (t, ct);
                    }
                }
                if best.0 != cur {
                    let (xf, yf) = (x as f64, y as f64);
                    let from = &mut regions[cur as usize];
                    from.sx -= xf;
                    from.sy -= yf;
                    from.n -= 1.0;
                    for (acc, v) in from.sc.iter_mut().zip(c) {
                        *acc -= v;
                    }
                    let to = &mut regions[best.0 as usize];
                    to.sx += xf;
                    to.sy += yf;
                    to.n += 1.0;
                    for (acc, v) in to.sc.iter_mut().zip(c) {
                        *acc += v;
                    }
                    lab[i] = best.0;
                    moved += 1;
                }
            }
        }
        if moved == 0 {
            break;
        }
    }
}

/// Relabels 4-connected components in raster order; components under `min_area` pixels (and
/// past the 65535th) join the region left of (or above) their first pixel. Returns the count.
pub fn relabel(lab: &mut [u16], w: usize, h: usize, min_area: usize) -> usize {
    let mut seen = vec![false; w * h];
    let mut count = 0;
    for seed in 0..w * h {
        if seen[seed] {
            continue;
        }
        let old = lab[seed];
        seen[seed] = true;
        let mut comp = vec![seed];
        let mut head = 0;
        while head < comp.len() {
            let p = comp[head];
            head += 1;
            let (x, y) = (p % w, p / w);
            let mut nbrs = Vec::new();
            if y > 0 {
                nbrs.push(p - w);
            }
            if x > 0 {
                nbrs.push(p - 1);
            }
            if x + 1 < w {
                nbrs.push(p + 1);
            }
            if y + 1 < h {
                nbrs.push(p + w);
            }
            for q in nbrs {
                if !seen[q] && lab[q] == old {
                    seen[q] = true;
                    comp.push(q);
                }
            }
        }
        let (x, y) = (seed % w, seed / w);
        let neighbour = if x > 0 {
            Some(lab[seed - 1])
        } else if y > 0 {
            Some(lab[seed - w])
        } else {
            None
        };
        let label = match neighbour {
            Some(l) if comp.len() < min_area || count >= MAX_REGIONS => l,
            _ => {
                count += 1;
                (count - 1) as u16
            }
        };
        for q in comp {
            lab[q] = label;
        }
    }
    count
}

/// The float reference of `tod_core::superpixels::segment`: `rgb` and `edges` (Q0.16) are
/// `w·h` row-major; returns the region count and the labels.
pub fn segment_float(
    config: &SuperpixelConfig,
    rgb: &[[u8; 3]],
    edges: &[u16],
    w: usize,
    h: usize,
) -> (usize, Vec<u16>) {
    assert_eq!(rgb.len(), w * h, "rgb size");
    assert_eq!(edges.len(), w * h, "edge size");
    let full = Level {
        w,
        h,
        rgb: rgb
            .iter()
            .map(|p| p.map(|v| f64::from(v) / 255.0))
            .collect(),
        edge: edges.iter().map(|&e| f64::from(e) / 65536.0).collect(),
    };
    let (hw, hh) = (w.div_ceil(2), h.div_ceil(2));
    let mut half = Level {
        w: hw,
        h: hh,
        rgb: Vec::with_capacity(hw * hh),
        edge: Vec::with_capacity(hw * hh),
    };
    for hy in 0..hh {
        for hx in 0..hw {
            let mut c = [0.0; 3];
            let (mut e, mut n) = (0.0, 0.0);
            for y in 2 * hy..(2 * hy + 2).min(h) {
                for x in 2 * hx..(2 * hx + 2).min(w) {
                    for (s, v) in c.iter_mut().zip(full.rgb[y * w + x]) {
                        *s += v;
                    }
                    e += full.edge[y * w + x];
                    n += 1.0;
                }
            }
            half.rgb.push(c.map(|v| v / n));
            half.edge.push(e / n);
        }
    }
    let (nx, ny) = grid_dims(config.k, hw, hh);
    let mut hlab: Vec<u16> = (0..hw * hh)
        .map(|i| {
            let (x, y) = (i % hw, i / hw);
            ((y * ny / hh) * nx + x * nx / hw) as u16
        })
        .collect();
    let mut regions = regions_of(&half, &hlab, nx * ny);
    sweeps(
        &half,
        &mut hlab,
        &mut regions,
        &Sigmas::half(config),
        config.sweeps_half,
    );
    let mut lab: Vec<u16> = (0..w * h)
        .map(|i| hlab[(i / w / 2) * hw + (i % w) / 2])
        .collect();
    let mut regions = regions_of(&full, &lab, nx * ny);
    sweeps(
        &full,
        &mut lab,
        &mut regions,
        &Sigmas::full(config),
        config.sweeps_full,
    );
    let n = relabel(&mut lab, w, h, usize::from(config.min_area));
    (n, lab)
}

/// Reference of `tod_core::atomic_edges::extract` (same marking, thinning and ordering rules,
/// written with a map): returns the count, the per-pixel ids and the table (at most `cap`).
pub fn extract_float(
    labels: &[u16],
    edges: &[u16],
    w: usize,
    h: usize,
    cap: usize,
) -> (AtomicEdgeCount, Vec<u16>, Vec<AtomicEdge>) {
    let key = |a: u16, b: u16| (a.min(b), a.max(b));
    let mut mark: Vec<Option<(u16, u16)>> = vec![None; w * h];
    for y in 0..h {
        for x in 0..w {
            let i = y * w + x;
            let mut pairs = Vec::new();
            if x + 1 < w {
                pairs.push(i + 1);
            }
            if y + 1 < h {
                pairs.push(i + w);
            }
            for j in pairs {
                if labels[j] != labels[i] {
                    let m = if edges[j] > edges[i] { j } else { i };
                    mark[m].get_or_insert(key(labels[i], labels[j]));
                }
            }
        }
    }
    for y in 0..h.saturating_sub(1) {
        for x in 0..w.saturating_sub(1) {
            let idx = [
                y * w + x,
                y * w + x + 1,
                (y + 1) * w + x,
                (y + 1) * w + x + 1,
            ];
            if idx.iter().any(|&i| mark[i].is_none()) {
                continue;
            }
            let shared: Vec<usize> = (0..4)
                .filter(|&c| (0..4).any(|d| d != c && mark[idx[d]] == mark[idx[c]]))
                .collect();
            if let Some(&c) = shared.iter().min_by_key(|&&c| (edges[idx[c]], c)) {
                mark[idx[c]] = None;
            }
        }
    }
    let mut pairs: BTreeMap<(u16, u16), u32> = BTreeMap::new();
    for k in mark.iter().flatten() {
        *pairs.entry(*k).or_insert(0) += 1;
    }
    let cap = cap.min(MAX_REGIONS);
    let index: BTreeMap<(u16, u16), usize> =
        pairs.keys().enumerate().map(|(i, &k)| (k, i)).collect();
    let table: Vec<AtomicEdge> = pairs
        .iter()
        .take(cap)
        .map(|(&(a, b), &len)| AtomicEdge { a, b, len })
        .collect();
    let ids = mark
        .iter()
        .map(|m| match m.map(|k| index[&k]) {
            Some(i) if i < cap => (i + 1) as u16,
            _ => 0,
        })
        .collect();
    let count = AtomicEdgeCount {
        count: table.len(),
        overflow: pairs.len() - table.len(),
    };
    (count, ids, table)
}

/// Region boundary pixels of a label map: pixels with a differently labelled right or down
/// neighbour.
pub fn boundary_mask(labels: &[u16], w: usize, h: usize) -> Vec<bool> {
    (0..w * h)
        .map(|i| {
            let (x, y) = (i % w, i / w);
            (x + 1 < w && labels[i + 1] != labels[i]) || (y + 1 < h && labels[i + w] != labels[i])
        })
        .collect()
}

/// Share of `a`'s boundary pixels that have a boundary pixel of `b` within `tol` pixels
/// (Chebyshev distance); 1 when `a` has none.
pub fn boundary_recall(a: &[u16], b: &[u16], w: usize, h: usize, tol: usize) -> f64 {
    let (ma, mb) = (boundary_mask(a, w, h), boundary_mask(b, w, h));
    let (mut hit, mut total) = (0usize, 0usize);
    for y in 0..h {
        for x in 0..w {
            if !ma[y * w + x] {
                continue;
            }
            total += 1;
            let near = (y.saturating_sub(tol)..(y + tol + 1).min(h))
                .any(|yy| (x.saturating_sub(tol)..(x + tol + 1).min(w)).any(|xx| mb[yy * w + xx]));
            hit += usize::from(near);
        }
    }
    if total == 0 {
        1.0
    } else {
        hit as f64 / total as f64
    }
}

/// Achievable segmentation accuracy of `a` against `b`: the share of pixels that lie in the
/// `b` region overlapping most with their `a` region.
pub fn asa(a: &[u16], b: &[u16]) -> f64 {
    let mut overlap: BTreeMap<(u16, u16), usize> = BTreeMap::new();
    for (&x, &y) in a.iter().zip(b) {
        *overlap.entry((x, y)).or_insert(0) += 1;
    }
    let mut best: BTreeMap<u16, usize> = BTreeMap::new();
    for (&(x, _), &n) in &overlap {
        let e = best.entry(x).or_insert(0);
        *e = (*e).max(n);
    }
    best.values().sum::<usize>() as f64 / a.len().max(1) as f64
}

/// `img` (`w·h` RGB) with every region boundary pixel (see [`boundary_mask`]) painted
/// `colour`.
pub fn draw_boundaries(
    img: &[[u8; 3]],
    labels: &[u16],
    w: usize,
    h: usize,
    colour: [u8; 3],
) -> Vec<[u8; 3]> {
    boundary_mask(labels, w, h)
        .iter()
        .zip(img)
        .map(|(&b, &p)| if b { colour } else { p })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn asa_and_boundary_recall_of_simple_maps() {
        let a = [0u16, 0, 1, 1];
        let b = [0u16, 0, 0, 1];
        assert_eq!(asa(&a, &a), 1.0);
        assert_eq!(asa(&a, &b), 0.75);
        assert_eq!(boundary_recall(&a, &b, 4, 1, 1), 1.0);
        assert_eq!(boundary_recall(&a, &b, 4, 1, 0), 0.0);
    }
}
