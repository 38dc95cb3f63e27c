//! Float reference of the edge-box proposal stage (spec §5): the same steps as
//! `tod_core::proposals::edge_boxes` — chains, weak-group merging, affinities, windows, score
//! with border-connected weights and inner-box subtraction, coordinate-descent refinement,
//! prior, NMS — in f64, written for clarity: edges in [0, 1], orientation (the edge normal) in
//! radians, centroids, weights and scores unquantised, `(2(w+h))^κ` by `powf`. Magnitude sums
//! (integral images, subtracted groups) are exact integers of 2^-64, so two boxes holding the
//! same pixels tie exactly, as in the core, and ties are ordered as the core's (y, x, h, w).

use tod_core::layers::LayerFrame;
use tod_core::proposals::{EdgeBoxConfig, SizePrior};
use tod_core::Rect;

/// The search parameters in float.
#[derive(Clone, Copy, Debug)]
pub struct FloatConfig {
    /// α.
    pub alpha: f64,
    /// β.
    pub beta: f64,
    /// η.
    pub eta: f64,
    /// Smallest score kept.
    pub min_score: f64,
    /// Edge pixel threshold.
    pub edge_min_mag: f64,
    /// Summed orientation change ending a chain (radians).
    pub edge_merge_thr: f64,
    /// Weak-group magnitude.
    pub cluster_min_mag: f64,
    /// Largest aspect ratio.
    pub max_aspect_ratio: f64,
    /// Smallest window area.
    pub min_box_area: f64,
    /// γ.
    pub gamma: f64,
    /// κ.
    pub kappa: f64,
    /// Affinity and path-product cut.
    pub min_affinity: f64,
    /// Candidates kept for refinement.
    pub max_candidates: usize,
    /// Report boxes shrunk by one pixel all round (the inside of the outer ring).
    pub tight: bool,
}

impl From<&EdgeBoxConfig> for FloatConfig {
    fn from(c: &EdgeBoxConfig) -> Self {
        let q16 = |v: u32| f64::from(v) / 65536.0;
        Self {
            alpha: q16(c.alpha),
            beta: q16(c.beta),
            eta: q16(c.eta),
            min_score: q16(c.min_score),
            edge_min_mag: f64::from(c.edge_min_mag) / 65536.0,
            edge_merge_thr: f64::from(c.edge_merge_thr) * std::f64::consts::PI / 65536.0,
            cluster_min_mag: q16(c.cluster_min_mag),
            max_aspect_ratio: f64::from(c.max_aspect_ratio),
            min_box_area: f64::from(c.min_box_area),
            gamma: f64::from(c.gamma),
            kappa: f64::from(c.kappa_halves) / 2.0,
            min_affinity: f64::from(c.min_affinity) / 65536.0,
            max_candidates: c.max_candidates as usize,
            tight: c.tight,
        }
    }
}

/// One box: frame rectangle and score.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FloatBox {
    /// The box in frame pixels.
    pub rect: Rect,
    /// Its score.
    pub score: f64,
}

struct Group {
    m: f64,
    /// `m` as the exact sum of its pixels' [`exact`] magnitudes.
    mx: i128,
    cx: f64,
    cy: f64,
    px: usize,
    py: usize,
    o: f64,
    bb: (usize, usize, usize, usize),
    links: Vec<(usize, f64)>,
}

fn odiff(a: f64, b: f64) -> f64 {
    let d = (a - b).rem_euclid(std::f64::consts::PI);
    d.min(std::f64::consts::PI - d)
}

const N8: [(isize, isize); 8] = [
    (1, 0),
    (-1, 0),
    (0, 1),
    (0, -1),
    (1, 1),
    (-1, -1),
    (1, -1),
    (-1, 1),
];

struct Search<'a> {
    w: usize,
    h: usize,
    lab: Vec<usize>,
    groups: Vec<Group>,
    gi: Vec<i128>,
    pi: Vec<i128>,
    c: &'a FloatConfig,
}

/// Scale of the exact magnitudes: 2^64 per unit of edge strength.
const EXACT_ONE: f64 = 18_446_744_073_709_551_616.0;

/// An edge magnitude (or a weighted group magnitude) in units of 2^-64, for sums that are
/// exact: the core's integer sums do not depend on the order of their terms, so two boxes
/// holding the same pixels score the same there and ties are broken by position; f64 sums
/// taken in box-dependent order (integral-image corners, a group set) would break such ties
/// by their rounding instead.
fn exact(v: f64) -> i128 {
    (v * EXACT_ONE).round() as i128
}

impl Search<'_> {
    fn sum(ii: &[i128], w1: usize, x0: usize, y0: usize, x1: usize, y1: usize) -> i128 {
        ii[y1 * w1 + x1] - ii[y0 * w1 + x1] - ii[y1 * w1 + x0] + ii[y0 * w1 + x0]
    }

    /// Anchored group magnitude minus the inner-box magnitude, exact.
    fn bound(&self, b: (usize, usize, usize, usize)) -> i128 {
        let (x0, y0, x1, y1) = b;
        let (bw, bh) = (x1 - x0, y1 - y0);
        let (iw, ih) = (bw / 2, bh / 2);
        let (ix, iy) = (x0 + (bw - iw) / 2, y0 + (bh - ih) / 2);
        let w1 = self.w + 1;
        Self::sum(&self.gi, w1, x0, y0, x1, y1) - Self::sum(&self.pi, w1, ix, iy, ix + iw, iy + ih)
    }

    fn norm(&self, b: (usize, usize, usize, usize)) -> f64 {
        (2.0 * (b.2 - b.0 + b.3 - b.1) as f64).powf(self.c.kappa)
    }

    fn score(&self, b: (usize, usize, usize, usize)) -> f64 {
        let ub = self.bound(b);
        if ub <= 0 {
            return 0.0;
        }
        let (x0, y0, x1, y1) = (b.0, b.1, b.2 - 1, b.3 - 1);
        let mut q: std::collections::HashMap<usize, f64> = Default::default();
        let mut queue = std::collections::VecDeque::new();
        let mut ring = Vec::new();
        for x in x0..=x1 {
            ring.push((x, y0));
            ring.push((x, y1));
        }
        for y in y0 + 1..y1 {
            ring.push((x0, y));
            ring.push((x1, y));
        }
        for (x, y) in ring {
            let g = self.lab[y * self.w + x];
            if g != 0 && q.insert(g, 1.0).is_none() {
                queue.push_back(g);
            }
        }
        while let Some(i) = queue.pop_front() {
            let qi = q[&i];
            for &(j, a) in &self.groups[i].links {
                let gj = &self.groups[j];
                let inside = gj.bb.0 > x0 && gj.bb.2 < x1 && gj.bb.1 > y0 && gj.bb.3 < y1;
                let nq = qi * a;
                if !inside || nq < self.c.min_affinity {
                    continue;
                }
                if q.get(&j).is_none_or(|&v| nq > v) {
                    q.insert(j, nq);
                    queue.push_back(j);
                }
            }
        }
        // Weight 1 (groups on the ring) subtracts the group's exact magnitude, so that it
        // cancels its share of `ub` exactly.
        let sub: i128 = q
            .iter()
            .filter(|(&g, _)| {
                let gr = &self.groups[g];
                gr.px >= b.0 && gr.px < b.2 && gr.py >= b.1 && gr.py < b.3
            })
            .map(|(&g, &v)| {
                let mx = self.groups[g].mx;
                if v == 1.0 {
                    mx
                } else {
                    (v * mx as f64).round() as i128
                }
            })
            .sum();
        (ub - sub).max(0) as f64 / EXACT_ONE / self.norm(b)
    }

    fn refine(
        &self,
        mut b: (usize, usize, usize, usize),
        mut s: f64,
        rs: usize,
        cs: usize,
    ) -> ((usize, usize, usize, usize), f64) {
        let (mut sr, mut sc) = (rs / 2, cs / 2);
        while sr > 0 || sc > 0 {
            for side in 0..4 {
                let step = if side % 2 == 0 { sr } else { sc };
                if step == 0 {
                    continue;
                }
                for up in [false, true] {
                    let mut t = [b.0, b.1, b.2, b.3];
                    let k = [1, 0, 3, 2][side];
                    if up {
                        t[k] += step;
                    } else if t[k] >= step {
                        t[k] -= step;
                    } else {
                        continue;
                    }
                    if t[2] > self.w || t[3] > self.h || t[2] < t[0] + 2 || t[3] < t[1] + 2 {
                        continue;
                    }
                    let tb = (t[0], t[1], t[2], t[3]);
                    let v = self.score(tb);
                    if v > s {
                        s = v;
                        b = tb;
                    }
                }
            }
            sr /= 2;
            sc /= 2;
        }
        (b, s)
    }
}

/// Edge-box proposals of one layer in float: `edges` in [0, 1] and `orient` (normal,
/// radians), `w` x `h` working pixels given as `(w, h)`; boxes in frame pixels, best first, after NMS; at most
/// `capacity`.
pub fn propose_float(
    c: &FloatConfig,
    edges: &[f64],
    orient: &[f64],
    (w, h): (usize, usize),
    frame: &LayerFrame,
    prior: Option<&SizePrior<'_>>,
    capacity: usize,
) -> Vec<FloatBox> {
    let n = w * h;
    // Chains.
    let mut lab = vec![0usize; n];
    let unseen = usize::MAX;
    for i in 0..n {
        if edges[i] > c.edge_min_mag {
            lab[i] = unseen;
        }
    }
    let mut mass = vec![0.0f64];
    for seed in 0..n {
        if lab[seed] != unseen {
            continue;
        }
        let id = mass.len();
        lab[seed] = id;
        let mut m = edges[seed];
        let mut sum = 0.0;
        let mut stack = vec![seed];
        'grow: while let Some(p) = stack.pop() {
            let (px, py) = ((p % w) as isize, (p / w) as isize);
            for (dx, dy) in N8 {
                let (x, y) = (px + dx, py + dy);
                if x < 0 || y < 0 || x >= w as isize || y >= h as isize {
                    continue;
                }
                let q = y as usize * w + x as usize;
                if lab[q] != unseen {
                    continue;
                }
                let d = odiff(orient[q], orient[p]);
                if sum + d > c.edge_merge_thr {
                    break 'grow;
                }
                sum += d;
                lab[q] = id;
                m += edges[q];
                stack.push(q);
            }
        }
        mass.push(m);
    }
    let strong = |g: usize, mass: &[f64]| g != 0 && mass[g] > c.cluster_min_mag;
    let mut weak: Vec<usize> = (0..n)
        .filter(|&p| lab[p] != 0 && !strong(lab[p], &mass))
        .collect();
    loop {
        let mut changed = false;
        let mut keep = Vec::new();
        for &p in &weak {
            let (px, py) = ((p % w) as isize, (p / w) as isize);
            let mut best: Option<(f64, usize)> = None;
            for (dx, dy) in N8 {
                let (x, y) = (px + dx, py + dy);
                if x < 0 || y < 0 || x >= w as isize || y >= h as isize {
                    continue;
                }
                let q = y as usize * w + x as usize;
                if !strong(lab[q], &mass) {
                    continue;
                }
                let d = odiff(orient[q], orient[p]);
                if best.is_none_or(|(bd, _)| d < bd) {
                    best = Some((d, lab[q]));
                }
            }
            match best {
                Some((_, g)) => {
                    lab[p] = g;
                    changed = true;
                }
                None => keep.push(p),
            }
        }
        weak = keep;
        if !changed {
            break;
        }
    }
    for p in weak {
        lab[p] = 0;
    }
    // Compact ids, statistics.
    let mut map = vec![0usize; mass.len()];
    let mut groups: Vec<Group> = vec![Group {
        m: 0.0,
        mx: 0,
        cx: 0.0,
        cy: 0.0,
        px: 0,
        py: 0,
        o: 0.0,
        bb: (0, 0, 0, 0),
        links: vec![],
    }];
    let mut acc: Vec<[f64; 4]> = vec![[0.0; 4]];
    let mut pixels: Vec<Vec<usize>> = vec![vec![]];
    for p in 0..n {
        let r = lab[p];
        if r == 0 {
            continue;
        }
        if map[r] == 0 {
            map[r] = groups.len();
            groups.push(Group {
                m: 0.0,
                mx: 0,
                cx: 0.0,
                cy: 0.0,
                px: 0,
                py: 0,
                o: 0.0,
                bb: (usize::MAX, usize::MAX, 0, 0),
                links: vec![],
            });
            acc.push([0.0; 4]);
            pixels.push(vec![]);
        }
        let g = map[r];
        lab[p] = g;
        let (x, y, e) = (p % w, p / w, edges[p]);
        let gr = &mut groups[g];
        gr.m += e;
        gr.mx += exact(e);
        gr.bb = (
            gr.bb.0.min(x),
            gr.bb.1.min(y),
            gr.bb.2.max(x),
            gr.bb.3.max(y),
        );
        let a = &mut acc[g];
        a[0] += x as f64 * e;
        a[1] += y as f64 * e;
        a[2] += (2.0 * orient[p]).cos() * e;
        a[3] += (2.0 * orient[p]).sin() * e;
        pixels[g].push(p);
    }
    for g in 1..groups.len() {
        let a = acc[g];
        let gr = &mut groups[g];
        gr.cx = a[0] / gr.m;
        gr.cy = a[1] / gr.m;
        // The anchor: the group's first pixel in raster order.
        let first = pixels[g][0];
        gr.px = first % w;
        gr.py = first / w;
        gr.o = a[3].atan2(a[2]).rem_euclid(2.0 * std::f64::consts::PI) / 2.0;
    }
    // Affinities.
    for i in 1..groups.len() {
        let mut seen = std::collections::BTreeSet::new();
        for &p in &pixels[i] {
            let (px, py) = ((p % w) as isize, (p / w) as isize);
            for dy in -2..=2isize {
                for dx in -2..=2isize {
                    let (x, y) = (px + dx, py + dy);
                    if x < 0 || y < 0 || x >= w as isize || y >= h as isize {
                        continue;
                    }
                    let j = lab[y as usize * w + x as usize];
                    if j != 0 && j != i && seen.insert(j) {
                        let (gi, gj) = (&groups[i], &groups[j]);
                        let (dx, dy) = (gj.cx - gi.cx, gj.cy - gi.cy);
                        let d = (dx * dx + dy * dy).sqrt();
                        let a = if d == 0.0 {
                            0.0
                        } else {
                            let t = |o: f64| ((-o.sin() * dx + o.cos() * dy) / d).abs();
                            (t(gi.o) * t(gj.o)).min(1.0).powf(c.gamma)
                        };
                        if a >= c.min_affinity {
                            groups[i].links.push((j, a));
                        }
                    }
                }
            }
        }
    }
    // Integral images.
    let w1 = w + 1;
    let mut gi = vec![0i128; w1 * (h + 1)];
    let mut pi = vec![0i128; w1 * (h + 1)];
    for g in &groups[1..] {
        gi[(g.py + 1) * w1 + g.px + 1] += g.mx;
    }
    for y in 0..h {
        let (mut rg, mut rp) = (0i128, 0i128);
        for x in 0..w {
            let at = (y + 1) * w1 + x + 1;
            rg += gi[at];
            if lab[y * w + x] != 0 {
                rp += exact(edges[y * w + x]);
            }
            gi[at] = gi[at - w1] + rg;
            pi[at] = pi[at - w1] + rp;
        }
    }
    let s = Search {
        w,
        h,
        lab,
        groups,
        gi,
        pi,
        c,
    };
    // Windows.
    let to_frame_len = |v: usize| -> u32 {
        (match frame.shift {
            sh if sh < 0 => v * 2,
            sh if sh > 0 => v.div_ceil(2),
            _ => v,
        }) as u32
    };
    let ar_step = (1.0 + c.alpha) / (2.0 * c.alpha);
    let imax = (c.max_aspect_ratio.ln() / ar_step.ln() + 1e-9).floor() as i32;
    let pos_step =
        |b: usize| ((b as f64 * (1.0 - c.alpha) / (1.0 + c.alpha)).floor() as usize).max(2);
    let mut cands: Vec<(f64, (usize, usize, usize, usize))> = Vec::new();
    for i in -imax..=imax {
        let ar = ar_step.powi(i);
        let mut s2 = c.min_box_area;
        loop {
            let bw = (s2 * ar).sqrt().round() as usize;
            let bh = (s2 / ar).sqrt().round() as usize;
            s2 /= c.alpha;
            if bw > w || bh > h {
                break;
            }
            if bw < 2 || bh < 2 {
                continue;
            }
            if let Some(pr) = prior {
                if pr.size_mask(to_frame_len(bw), to_frame_len(bh)) == 0 {
                    continue;
                }
            }
            let (rs, cs) = (pos_step(bh), pos_step(bw));
            for y0 in (0..=h - bh).step_by(rs) {
                if let Some(pr) = prior {
                    let m = pr.size_mask(to_frame_len(bw), to_frame_len(bh));
                    let fr = frame.to_frame(Rect::new(0, y0 as u32, bw as u32, bh as u32));
                    if !pr.mask_has_row(m, u64::from(fr.y) + u64::from(fr.h / 2)) {
                        continue;
                    }
                }
                for x0 in (0..=w - bw).step_by(cs) {
                    let b = (x0, y0, x0 + bw, y0 + bh);
                    if s.bound(b) as f64 / EXACT_ONE / s.norm(b) <= c.min_score {
                        continue;
                    }
                    let v = s.score(b);
                    if v > c.min_score {
                        cands.push((v, b));
                    }
                }
            }
        }
    }
    cands.sort_by(|a, b| b.0.total_cmp(&a.0));
    cands.truncate(c.max_candidates.max(capacity));
    let mut boxes: Vec<FloatBox> = cands
        .iter()
        .filter_map(|&(v, b)| {
            let (mut b, v) = s.refine(b, v, pos_step(b.3 - b.1), pos_step(b.2 - b.0));
            if c.tight && b.2 >= b.0 + 3 && b.3 >= b.1 + 3 {
                b = (b.0 + 1, b.1 + 1, b.2 - 1, b.3 - 1);
            }
            let r = frame.to_frame(Rect::new(
                b.0 as u32,
                b.1 as u32,
                (b.2 - b.0) as u32,
                (b.3 - b.1) as u32,
            ));
            (v > c.min_score && !r.is_empty() && prior.is_none_or(|p| p.admits(r)))
                .then_some(FloatBox { rect: r, score: v })
        })
        .collect();
    boxes.sort_by(|a, b| {
        b.score
            .total_cmp(&a.score)
            .then(a.rect.y.cmp(&b.rect.y))
            .then(a.rect.x.cmp(&b.rect.x))
            .then(a.rect.h.cmp(&b.rect.h))
            .then(a.rect.w.cmp(&b.rect.w))
    });
    let mut beta = c.beta;
    let mut kept: Vec<FloatBox> = Vec::new();
    for b in boxes {
        let iou = |k: &FloatBox| {
            let (i, u) = k.rect.iou_ratio(&b.rect);
            i as f64 / u.max(1) as f64
        };
        if kept.iter().any(|k| iou(k) >= beta) {
            continue;
        }
        kept.push(b);
        if c.eta < 1.0 && beta > 0.5 {
            beta *= c.eta;
        }
    }
    kept.truncate(capacity);
    kept
}
