//! Label maps to polygons and back.
//!
//! Takes a per-pixel membership (e.g. "label == 1", "instance == 3"); gives the outer boundary
//! of every 4-connected region as a polygon with vertices on pixel corners (crack following),
//! simplified by Douglas-Peucker. Rasterising such a polygon by pixel centres (even-odd rule)
//! gives back the region without its holes, which is how Cityscapes-style polygon files are
//! read: free space first, obstacles drawn on top.

/// A polygon with vertices in pixel-corner coordinates.
pub type Polygon = Vec<[f64; 2]>;

/// Outer boundaries of the 4-connected regions of `inside` (row-major `w` x `h`), largest
/// first, each simplified with tolerance `eps` pixels; regions smaller than `min_px` pixels
/// are skipped.
pub fn trace_regions(inside: &[bool], w: usize, h: usize, eps: f64, min_px: usize) -> Vec<Polygon> {
    let mut comp = vec![0u32; w * h];
    let mut regions: Vec<(usize, Polygon)> = Vec::new();
    let mut next = 0u32;
    let mut stack = Vec::new();
    for start in 0..w * h {
        if !inside[start] || comp[start] != 0 {
            continue;
        }
        next += 1;
        comp[start] = next;
        stack.push(start);
        let mut count = 0usize;
        while let Some(p) = stack.pop() {
            count += 1;
            let (x, y) = (p % w, p / w);
            let mut visit = |q: usize| {
                if inside[q] && comp[q] == 0 {
                    comp[q] = next;
                    stack.push(q);
                }
            };
            if x > 0 {
                visit(p - 1);
            }
            if x + 1 < w {
                visit(p + 1);
            }
            if y > 0 {
                visit(p - w);
            }
            if y + 1 < h {
                visit(p + w);
            }
        }
        if count < min_px {
            continue;
        }
        let id = next;
        let member = |x: i64, y: i64| {
            x >= 0
                && y >= 0
                && (x as usize) < w
                && (y as usize) < h
                && comp[y as usize * w + x as usize] == id
        };
        let ring = trace_outer(&member, (start % w) as i64, (start / w) as i64);
        regions.push((count, simplify(&ring, eps)));
    }
    regions.sort_by_key(|r| std::cmp::Reverse(r.0));
    regions.into_iter().map(|r| r.1).collect()
}

/// Crack-following trace of the outer boundary of the region containing (x0, y0), its
/// top-left pixel; the region is kept on the right of the walk (image coordinates, y down).
fn trace_outer(member: &dyn Fn(i64, i64) -> bool, x0: i64, y0: i64) -> Vec<[i64; 2]> {
    const DIRS: [(i64, i64); 4] = [(1, 0), (0, 1), (-1, 0), (0, -1)]; // E S W N
    let start = (x0, y0);
    let mut p = start;
    let mut d = 0usize;
    let mut ring = Vec::new();
    // Pixel on the right / left of the edge leaving corner p in direction dir.
    let right = |p: (i64, i64), dir: usize| match dir {
        0 => (p.0, p.1),
        1 => (p.0 - 1, p.1),
        2 => (p.0 - 1, p.1 - 1),
        _ => (p.0, p.1 - 1),
    };
    loop {
        // Among right turn, straight, left turn take the first edge with the region on its
        // right and outside on its left (4-connectivity).
        let mut moved = false;
        for turn in [1usize, 0, 3] {
            let nd = (d + turn) % 4;
            let r = right(p, nd);
            let l = left_of(p, nd);
            if member(r.0, r.1) && !member(l.0, l.1) {
                if nd != d || ring.is_empty() {
                    ring.push([p.0, p.1]);
                }
                d = nd;
                p = (p.0 + DIRS[d].0, p.1 + DIRS[d].1);
                moved = true;
                break;
            }
        }
        if !moved {
            // A single isolated pixel with the walk in a corner: cannot happen for a traced
            // region, but never loop forever.
            break;
        }
        // Only the west edge of the first pixel leads back into the start corner.
        if p == start {
            break;
        }
    }
    ring
}

fn left_of(p: (i64, i64), dir: usize) -> (i64, i64) {
    match dir {
        0 => (p.0, p.1 - 1),
        1 => (p.0, p.1),
        2 => (p.0 - 1, p.1),
        _ => (p.0 - 1, p.1 - 1),
    }
}

fn seg_dist(p: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let l2 = dx * dx + dy * dy;
    let t = if l2 > 0.0 {
        (((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / l2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let (ex, ey) = (p[0] - a[0] - t * dx, p[1] - a[1] - t * dy);
    (ex * ex + ey * ey).sqrt()
}

fn dp(pts: &[[f64; 2]], eps: f64, out: &mut Vec<[f64; 2]>) {
    let n = pts.len();
    if n < 3 {
        out.push(pts[0]);
        return;
    }
    let (a, b) = (pts[0], pts[n - 1]);
    let (mut best, mut idx) = (0.0, 0);
    for (i, p) in pts.iter().enumerate().take(n - 1).skip(1) {
        let d = seg_dist(*p, a, b);
        if d > best {
            best = d;
            idx = i;
        }
    }
    if best > eps {
        dp(&pts[..=idx], eps, out);
        dp(&pts[idx..], eps, out);
    } else {
        out.push(a);
    }
}

/// Douglas-Peucker simplification of a closed ring.
pub fn simplify(ring: &[[i64; 2]], eps: f64) -> Polygon {
    let pts: Vec<[f64; 2]> = ring.iter().map(|p| [p[0] as f64, p[1] as f64]).collect();
    if pts.len() <= 4 || eps <= 0.0 {
        return pts;
    }
    // Split the ring at the vertex farthest from the first one.
    let far = (1..pts.len())
        .max_by(|&i, &j| {
            let di = (pts[i][0] - pts[0][0]).hypot(pts[i][1] - pts[0][1]);
            let dj = (pts[j][0] - pts[0][0]).hypot(pts[j][1] - pts[0][1]);
            di.total_cmp(&dj)
        })
        .unwrap_or(1);
    let mut out = Vec::new();
    dp(&pts[..=far], eps, &mut out);
    let mut second: Vec<[f64; 2]> = pts[far..].to_vec();
    second.push(pts[0]);
    dp(&second, eps, &mut out);
    out
}

/// Marks the pixels whose centres lie inside `poly` (even-odd rule) by calling `set`.
pub fn rasterise(poly: &[[f64; 2]], w: usize, h: usize, mut set: impl FnMut(usize, usize)) {
    if poly.len() < 3 {
        return;
    }
    let ymin = poly
        .iter()
        .map(|p| p[1])
        .fold(f64::INFINITY, f64::min)
        .floor()
        .max(0.0) as usize;
    let ymax = (poly
        .iter()
        .map(|p| p[1])
        .fold(f64::NEG_INFINITY, f64::max)
        .ceil() as usize)
        .min(h);
    let mut xs = Vec::new();
    for y in ymin..ymax {
        let yc = y as f64 + 0.5;
        xs.clear();
        for i in 0..poly.len() {
            let a = poly[i];
            let b = poly[(i + 1) % poly.len()];
            if (a[1] <= yc) != (b[1] <= yc) {
                xs.push(a[0] + (yc - a[1]) / (b[1] - a[1]) * (b[0] - a[0]));
            }
        }
        xs.sort_by(f64::total_cmp);
        for pair in xs.chunks(2) {
            if pair.len() < 2 {
                break;
            }
            let x0 = (pair[0] - 0.5).ceil().max(0.0) as usize;
            let x1 = ((pair[1] - 0.5).ceil().max(0.0) as usize).min(w);
            for x in x0..x1 {
                set(x, y);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn mask(rows: &[&str]) -> (Vec<bool>, usize, usize) {
        let w = rows[0].len();
        (
            rows.iter()
                .flat_map(|r| r.bytes().map(|b| b == b'#'))
                .collect(),
            w,
            rows.len(),
        )
    }

    fn round_trip(rows: &[&str]) -> Vec<bool> {
        let (m, w, h) = mask(rows);
        let mut back = vec![false; w * h];
        for poly in trace_regions(&m, w, h, 0.0, 1) {
            rasterise(&poly, w, h, |x, y| back[y * w + x] = true);
        }
        back
    }

    #[test]
    fn traced_outlines_rasterise_back_exactly() {
        let rows = [
            "..........",
            ".###...#..",
            ".####.###.",
            "..##...#..",
            "......##..",
            "#.........",
        ];
        let (m, _, _) = mask(&rows);
        assert_eq!(round_trip(&rows), m);
        let (m2, w, h) = mask(&rows);
        assert_eq!(trace_regions(&m2, w, h, 0.0, 1).len(), 3);
    }

    #[test]
    fn square_has_four_corners() {
        let (m, w, h) = mask(&["....", ".##.", ".##.", "...."]);
        let polys = trace_regions(&m, w, h, 0.5, 1);
        assert_eq!(
            polys,
            vec![vec![[1.0, 1.0], [3.0, 1.0], [3.0, 3.0], [1.0, 3.0]]]
        );
    }

    #[test]
    fn diagonal_touch_is_two_regions_and_concave_shapes_work() {
        let rows = ["##..", "##..", "..##", "..##"];
        let (m, w, h) = mask(&rows);
        assert_eq!(trace_regions(&m, w, h, 0.0, 1).len(), 2);
        assert_eq!(round_trip(&rows), m);
        let u = ["#.#", "#.#", "###"];
        assert_eq!(round_trip(&u), mask(&u).0);
    }

    #[test]
    fn simplified_disc_stays_close() {
        let (w, h) = (60, 50);
        let m: Vec<bool> = (0..w * h)
            .map(|i| {
                let (x, y) = ((i % w) as f64 - 30.0, (i / w) as f64 - 25.0);
                x * x + y * y < 400.0
            })
            .collect();
        let polys = trace_regions(&m, w, h, 0.75, 1);
        assert!(polys[0].len() < 80);
        let mut back = vec![false; w * h];
        rasterise(&polys[0], w, h, |x, y| back[y * w + x] = true);
        let diff = m.iter().zip(&back).filter(|(a, b)| a != b).count();
        let area = m.iter().filter(|a| **a).count();
        assert!((diff as f64) < 0.05 * area as f64, "{diff} of {area}");
    }
}
