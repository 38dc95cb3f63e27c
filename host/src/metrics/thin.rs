//! Morphological thinning of binary maps to one-pixel-wide curves, the operation the BSDS
//! benchmark applies to every thresholded edge map (MATLAB `bwmorph(bw, 'thin', inf)`).
//!
//! Algorithm: the two-subiteration parallel thinning of Lam, Lee and Suen ("Thinning
//! methodologies — a comprehensive survey", TPAMI 14(9), 1992, p. 879), which is what MATLAB
//! documents for `'thin'`. With the neighbours of p numbered x1..x8 counter-clockwise from
//! east (x1 = E, x2 = NE, x3 = N, x4 = NW, x5 = W, x6 = SW, x7 = S, x8 = SE), an `on` pixel is
//! deleted in subiteration 1 when
//!
//! - G1: the Hilditch crossing number X_H(p) = #{i in 1..4 : x_{2i-1} = 0 and
//!   (x_{2i} = 1 or x_{2i+1} = 1)} is 1 (x9 = x1),
//! - G2: 2 <= min(n1, n2) <= 3 with n1 = Σ_k (x_{2k-1} or x_{2k}) and
//!   n2 = Σ_k (x_{2k} or x_{2k+1}),
//! - G3: (x2 or x3 or not x8) and x1 is false;
//!
//! subiteration 2 uses G3': (x6 or x7 or not x4) and x5 is false. Decisions within a
//! subiteration are taken in parallel on the map as it was at its start; the two are repeated
//! until nothing changes. Outside the image counts as off. Only pixels whose neighbourhood
//! changed since they were last examined are examined again, so the cost follows the number of
//! deleted pixels rather than image area times iterations.

/// Deletion tables of the two subiterations, indexed by the neighbour mask
/// (bit i-1 = x_i).
fn tables() -> &'static [[bool; 256]; 2] {
    static TABLES: std::sync::OnceLock<[[bool; 256]; 2]> = std::sync::OnceLock::new();
    TABLES.get_or_init(|| {
        let deletable = |sub: usize, m: usize| {
            let x = |i: usize| (m >> ((i - 1) % 8)) & 1 == 1; // x(9) = x(1)
            let xh = (1..=4)
                .filter(|&i| !x(2 * i - 1) && (x(2 * i) || x(2 * i + 1)))
                .count();
            let n1 = (1..=4).filter(|&k| x(2 * k - 1) || x(2 * k)).count();
            let n2 = (1..=4).filter(|&k| x(2 * k) || x(2 * k + 1)).count();
            let g3 = if sub == 0 {
                !((x(2) || x(3) || !x(8)) && x(1))
            } else {
                !((x(6) || x(7) || !x(4)) && x(5))
            };
            xh == 1 && (2..=3).contains(&n1.min(n2)) && g3
        };
        [0, 1].map(|sub| std::array::from_fn(|m| deletable(sub, m)))
    })
}

/// Reusable buffers for thinning maps of any size.
#[derive(Default, Debug)]
pub struct Thinner {
    /// Padded copy of the map (one off pixel around it).
    buf: Vec<u8>,
    /// Last round in which a padded pixel was put on a candidate list.
    stamp: Vec<u32>,
    round: u32,
    cand: Vec<u32>,
    next: Vec<u32>,
    del: Vec<u32>,
}

impl Thinner {
    /// Empty buffers; they grow to the largest map seen.
    pub fn new() -> Self {
        Self::default()
    }

    /// Thins `map` (`width * height`, row-major, true = on) in place.
    pub fn thin(&mut self, map: &mut [bool], width: usize, height: usize) {
        assert_eq!(map.len(), width * height, "map size");
        let pw = width + 2;
        let n = pw * (height + 2);
        self.buf.clear();
        self.buf.resize(n, 0);
        self.stamp.clear();
        self.stamp.resize(n, 0);
        self.round = 0;
        self.cand.clear();
        for y in 0..height {
            for x in 0..width {
                if map[y * width + x] {
                    let p = (y + 1) * pw + x + 1;
                    self.buf[p] = 1;
                    self.cand.push(p as u32);
                }
            }
        }
        let nb: [isize; 8] = {
            let w = pw as isize;
            [1, 1 - w, -w, -w - 1, -1, w - 1, w, w + 1]
        };
        let tables = tables();
        while !self.cand.is_empty() {
            // Subiteration 1 on the candidates; subiteration 2 on those plus the neighbours
            // of what subiteration 1 deleted; the next round on the neighbours of everything
            // deleted in this one.
            self.round += 1;
            let r2 = self.round;
            for &p in &self.cand {
                self.stamp[p as usize] = r2;
            }
            self.next.clear();
            for (sub, table) in tables.iter().enumerate() {
                self.del.clear();
                for &p in &self.cand {
                    let p = p as usize;
                    if self.buf[p] == 0 {
                        continue;
                    }
                    let mut m = 0usize;
                    for (i, &o) in nb.iter().enumerate() {
                        m |= (self.buf[(p as isize + o) as usize] as usize) << i;
                    }
                    if table[m] {
                        self.del.push(p as u32);
                    }
                }
                for &p in &self.del {
                    self.buf[p as usize] = 0;
                }
                if sub == 0 {
                    // Candidates of subiteration 2: add the neighbours of the deleted pixels.
                    for i in 0..self.del.len() {
                        let p = self.del[i] as isize;
                        for &o in &nb {
                            let q = (p + o) as usize;
                            if self.buf[q] == 1 && self.stamp[q] != r2 {
                                self.stamp[q] = r2;
                                self.cand.push(q as u32);
                            }
                        }
                    }
                }
                self.next.extend_from_slice(&self.del);
            }
            // Next round: on neighbours of all pixels deleted in this round.
            self.round += 1;
            let r = self.round;
            self.cand.clear();
            for &p in &self.next {
                for &o in &nb {
                    let q = (p as isize + o) as usize;
                    if self.buf[q] == 1 && self.stamp[q] != r {
                        self.stamp[q] = r;
                        self.cand.push(q as u32);
                    }
                }
            }
        }
        for y in 0..height {
            for x in 0..width {
                map[y * width + x] = self.buf[(y + 1) * pw + x + 1] == 1;
            }
        }
    }
}

/// Thins `map` in place with fresh buffers (see [`Thinner`] to reuse them).
pub fn thin(map: &mut [bool], width: usize, height: usize) {
    Thinner::new().thin(map, width, height);
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(rows: &[&str]) -> (Vec<bool>, usize, usize) {
        let w = rows[0].len();
        let map = rows
            .iter()
            .flat_map(|r| r.bytes().map(|b| b == b'#'))
            .collect();
        (map, w, rows.len())
    }

    fn show(map: &[bool], w: usize) -> Vec<String> {
        map.chunks(w)
            .map(|r| r.iter().map(|&b| if b { '#' } else { '.' }).collect())
            .collect()
    }

    fn thinned(rows: &[&str]) -> Vec<String> {
        let (mut m, w, h) = parse(rows);
        thin(&mut m, w, h);
        show(&m, w)
    }

    /// 8-connected components of on pixels, and 4-connected components of off pixels
    /// (background plus holes) with the outside as one component.
    fn topology(map: &[bool], w: usize, h: usize) -> (usize, usize) {
        let (pw, ph) = (w + 2, h + 2);
        let mut pad = vec![false; pw * ph];
        for y in 0..h {
            for x in 0..w {
                pad[(y + 1) * pw + x + 1] = map[y * w + x];
            }
        }
        let count = |val: bool, eight: bool| {
            let mut seen = vec![false; pw * ph];
            let mut n = 0;
            for s in 0..pw * ph {
                if pad[s] != val || seen[s] {
                    continue;
                }
                n += 1;
                seen[s] = true;
                let mut stack = vec![s];
                while let Some(p) = stack.pop() {
                    let (x, y) = ((p % pw) as isize, (p / pw) as isize);
                    for dy in -1..=1isize {
                        for dx in -1..=1isize {
                            if (dx == 0 && dy == 0) || (!eight && dx != 0 && dy != 0) {
                                continue;
                            }
                            let (nx, ny) = (x + dx, y + dy);
                            if nx < 0 || ny < 0 || nx >= pw as isize || ny >= ph as isize {
                                continue;
                            }
                            let q = ny as usize * pw + nx as usize;
                            if pad[q] == val && !seen[q] {
                                seen[q] = true;
                                stack.push(q);
                            }
                        }
                    }
                }
            }
            n
        };
        (count(true, true), count(false, false))
    }

    #[test]
    fn two_by_two_block_becomes_its_lower_left_pixel() {
        // Subiteration 1 (derived by hand from G1-G3): top-left, top-right and bottom-right
        // each have X_H = 1 and min(n1, n2) = 2; G3 holds for all three (x1 = 0, or x8 = 1
        // with x2 = x3 = 0), but not for the lower-left (x1 = x2 = x3 = 1).
        assert_eq!(
            thinned(&["....", ".##.", ".##.", "...."]),
            ["....", "....", ".#..", "...."]
        );
    }

    #[test]
    fn one_pixel_curves_and_points_are_kept() {
        let rows = [
            "#.........",
            "..####....",
            ".......#..",
            "......#.#.",
            ".....#...#",
        ];
        assert_eq!(thinned(&rows), rows);
    }

    #[test]
    fn thick_bar_becomes_a_single_connected_line() {
        let rows = [
            "..............",
            ".############.",
            ".############.",
            ".############.",
            ".############.",
            "..............",
        ];
        let (mut m, w, h) = parse(&rows);
        let before = m.clone();
        thin(&mut m, w, h);
        let out = show(&m, w);
        // Inner columns keep exactly one pixel each, inside the bar.
        for x in 3..w - 3 {
            let n = (0..h).filter(|&y| m[y * w + x]).count();
            assert_eq!(n, 1, "column {x}:\n{}", out.join("\n"));
        }
        assert!(
            m.iter().zip(&before).all(|(&a, &b)| !a || b),
            "not a subset"
        );
        assert_eq!(topology(&m, w, h), (1, 1), "{}", out.join("\n"));
    }

    #[test]
    fn ring_keeps_its_hole_and_disk_shrinks_to_connected_curve() {
        let ring = [
            "............",
            ".##########.",
            ".##########.",
            ".###....###.",
            ".###....###.",
            ".##########.",
            ".##########.",
            "............",
        ];
        let (mut m, w, h) = parse(&ring);
        thin(&mut m, w, h);
        let out = show(&m, w).join("\n");
        assert_eq!(topology(&m, w, h), (1, 2), "{out}");
        // One pixel wide: no 2x2 block of on pixels remains.
        for y in 0..h - 1 {
            for x in 0..w - 1 {
                let b = [
                    m[y * w + x],
                    m[y * w + x + 1],
                    m[(y + 1) * w + x],
                    m[(y + 1) * w + x + 1],
                ];
                assert!(!b.iter().all(|&v| v), "2x2 block at ({x},{y}):\n{out}");
            }
        }
        // Idempotent: thinning a thinned map changes nothing.
        let again = m.clone();
        thin(&mut m, w, h);
        assert_eq!(m, again);

        let (mut d, w, h) = parse(&[
            "...........",
            "...#####...",
            "..#######..",
            ".#########.",
            ".#########.",
            ".#########.",
            "..#######..",
            "...#####...",
            "...........",
        ]);
        thin(&mut d, w, h);
        assert_eq!(topology(&d, w, h), (1, 1));
        assert!(
            d.iter().filter(|&&b| b).count() <= 9,
            "{}",
            show(&d, w).join("\n")
        );
    }

    #[test]
    fn full_image_touching_the_border_is_thinned() {
        let (mut m, w, h) = (vec![true; 7 * 5], 7, 5);
        thin(&mut m, w, h);
        let out = show(&m, w).join("\n");
        assert_eq!(topology(&m, w, h).0, 1, "{out}");
        assert!(m.iter().filter(|&&b| b).count() <= 7, "{out}");
    }

    /// The same two subiterations applied to every pixel until nothing changes: the
    /// definition, without the candidate lists.
    fn thin_by_definition(map: &mut [bool], w: usize, h: usize) {
        let get = |m: &[bool], x: isize, y: isize| {
            x >= 0 && y >= 0 && x < w as isize && y < h as isize && m[y as usize * w + x as usize]
        };
        let nb = [
            (1, 0),
            (1, -1),
            (0, -1),
            (-1, -1),
            (-1, 0),
            (-1, 1),
            (0, 1),
            (1, 1),
        ];
        loop {
            let mut changed = false;
            for table in tables() {
                let before = map.to_vec();
                for y in 0..h as isize {
                    for x in 0..w as isize {
                        if !get(&before, x, y) {
                            continue;
                        }
                        let mut m = 0;
                        for (i, &(dx, dy)) in nb.iter().enumerate() {
                            m |= usize::from(get(&before, x + dx, y + dy)) << i;
                        }
                        if table[m] {
                            map[y as usize * w + x as usize] = false;
                            changed = true;
                        }
                    }
                }
            }
            if !changed {
                return;
            }
        }
    }

    #[test]
    fn candidate_lists_give_the_same_result_as_the_definition() {
        let mut state = 12345u64;
        let mut next = || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (state >> 33) as u32
        };
        let mut thinner = Thinner::new();
        for case in 0..200 {
            let (w, h) = (3 + next() as usize % 30, 3 + next() as usize % 30);
            // Blobs of varying density, thresholded smooth-ish noise.
            let density = next() % 100;
            let mut m: Vec<bool> = (0..w * h).map(|_| next() % 100 < density).collect();
            let mut want = m.clone();
            thin_by_definition(&mut want, w, h);
            thinner.thin(&mut m, w, h);
            assert_eq!(m, want, "case {case} ({w}x{h})");
        }
    }
}
