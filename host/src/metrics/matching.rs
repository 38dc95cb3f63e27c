//! One-to-one matching of detected boundary pixels to one annotator's boundary pixels within
//! a distance tolerance: a maximum-cardinality bipartite matching (Hopcroft–Karp) over the
//! candidate pairs at Euclidean distance <= the tolerance.
//!
//! The BSDS benchmark (`correspondPixels`) solves a min-cost assignment with outlier costs
//! instead; both count matched pixels, and a maximum matching has at least as many matches as
//! any other one-to-one matching, so the counts here are an upper bound of the original's and
//! equal to them whenever its assignment is of maximum cardinality (see
//! `docs/edges-benchmark.md`). Among maximum matchings the greedy start prefers the nearest
//! candidate of each pixel, which only affects which pixels are paired, never the count.

/// Pixel offsets (dx, dy) within `radius` (Euclidean, inclusive), nearest first.
pub fn disk_offsets(radius: f64) -> Vec<(i32, i32)> {
    let r = radius.floor() as i32;
    let mut v: Vec<(i32, i32)> = (-r..=r)
        .flat_map(|dy| (-r..=r).map(move |dx| (dx, dy)))
        .filter(|&(dx, dy)| f64::from(dx * dx + dy * dy) <= radius * radius)
        .collect();
    v.sort_by_key(|&(dx, dy)| (dx * dx + dy * dy, dy, dx));
    v
}

const NONE: u32 = u32::MAX;

/// Reusable buffers of a bipartite matching between "left" (detected) and "right" (ground
/// truth) nodes given as an adjacency list.
#[derive(Default, Debug)]
pub struct Matcher {
    /// Adjacency in compressed rows: left node i has `adj[start[i]..start[i + 1]]`.
    start: Vec<u32>,
    adj: Vec<u32>,
    match_l: Vec<u32>,
    match_r: Vec<u32>,
    dist: Vec<u32>,
    it: Vec<u32>,
    queue: Vec<u32>,
    stack: Vec<u32>,
    vstack: Vec<u32>,
}

impl Matcher {
    /// Empty buffers.
    pub fn new() -> Self {
        Self::default()
    }

    /// Starts a new graph with `n_right` right nodes.
    pub fn clear(&mut self, n_right: usize) {
        self.start.clear();
        self.start.push(0);
        self.adj.clear();
        self.match_r.clear();
        self.match_r.resize(n_right, NONE);
    }

    /// Adds a left node with neighbours `right` (preferred first) and returns its index.
    pub fn push_left(&mut self, right: impl IntoIterator<Item = u32>) -> usize {
        self.adj.extend(right);
        self.start.push(self.adj.len() as u32);
        self.start.len() - 2
    }

    /// Number of left nodes.
    pub fn n_left(&self) -> usize {
        self.start.len() - 1
    }

    /// Whether left node `i` is matched (after [`Matcher::solve`]).
    pub fn is_matched(&self, i: usize) -> bool {
        self.match_l[i] != NONE
    }

    /// Only the greedy start of [`Matcher::solve`]: left nodes in order each take their first
    /// free neighbour (the nearest). Not maximum; kept to measure how much the choice of
    /// assignment moves the benchmark.
    pub fn solve_greedy(&mut self) -> usize {
        let n = self.n_left();
        self.match_l.clear();
        self.match_l.resize(n, NONE);
        let mut size = 0;
        for u in 0..n {
            for k in self.start[u]..self.start[u + 1] {
                let v = self.adj[k as usize] as usize;
                if self.match_r[v] == NONE {
                    self.match_r[v] = u as u32;
                    self.match_l[u] = v as u32;
                    size += 1;
                    break;
                }
            }
        }
        size
    }

    /// Computes a maximum matching and returns its size.
    pub fn solve(&mut self) -> usize {
        let n = self.n_left();
        let mut size = self.solve_greedy();
        self.dist.resize(n, 0);
        self.it.resize(n, 0);
        while self.bfs() {
            for u in 0..n {
                self.it[u] = self.start[u];
            }
            for u in 0..n {
                if self.match_l[u] == NONE && self.augment(u as u32) {
                    size += 1;
                }
            }
        }
        size
    }

    /// Layers the left nodes by alternating-path distance from the free ones; true if some
    /// free right node is reachable.
    fn bfs(&mut self) -> bool {
        self.queue.clear();
        for u in 0..self.n_left() {
            if self.match_l[u] == NONE {
                self.dist[u] = 0;
                self.queue.push(u as u32);
            } else {
                self.dist[u] = NONE;
            }
        }
        let mut found = false;
        let mut head = 0;
        while head < self.queue.len() {
            let u = self.queue[head] as usize;
            head += 1;
            for k in self.start[u]..self.start[u + 1] {
                let w = self.match_r[self.adj[k as usize] as usize];
                if w == NONE {
                    found = true;
                } else if self.dist[w as usize] == NONE {
                    self.dist[w as usize] = self.dist[u] + 1;
                    self.queue.push(w);
                }
            }
        }
        found
    }

    /// Iterative depth-first search for an augmenting path from free left node `root` along
    /// the BFS layers; flips it if found.
    fn augment(&mut self, root: u32) -> bool {
        self.stack.clear();
        self.vstack.clear();
        self.stack.push(root);
        while let Some(&u) = self.stack.last() {
            let u = u as usize;
            if self.it[u] == self.start[u + 1] {
                self.dist[u] = NONE; // dead end for the rest of this phase
                self.stack.pop();
                self.vstack.pop();
                continue;
            }
            let v = self.adj[self.it[u] as usize];
            self.it[u] += 1;
            let w = self.match_r[v as usize];
            if w == NONE {
                // stack = [u0, .., uk], vstack = [v0, .., v(k-1)]: pair u_i with v_i.
                self.vstack.push(v);
                for (&u, &v) in self.stack.iter().zip(&self.vstack) {
                    self.match_l[u as usize] = v;
                    self.match_r[v as usize] = u;
                }
                return true;
            }
            if self.dist[w as usize] == self.dist[u] + 1 {
                self.stack.push(w);
                self.vstack.push(v);
            }
        }
        false
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn disk_offsets_are_inclusive_and_nearest_first() {
        let d = disk_offsets(1.0);
        assert_eq!(d, [(0, 0), (0, -1), (-1, 0), (1, 0), (0, 1)]);
        assert_eq!(disk_offsets(2.0_f64.sqrt()).len(), 9);
        // 0.0075 * diagonal of a 481x321 image = 4.337: 61 offsets.
        assert_eq!(disk_offsets(4.337).len(), 61);
    }

    #[test]
    fn maximum_matching_beats_greedy() {
        // Left 0 prefers right 0, left 1 can only take right 0: greedy gives 1, maximum 2.
        let mut m = Matcher::new();
        m.clear(2);
        m.push_left([0, 1]);
        m.push_left([0]);
        assert_eq!(m.solve(), 2);
        assert!(m.is_matched(0) && m.is_matched(1));
    }

    #[test]
    fn long_augmenting_chain_and_unmatched_nodes() {
        // Chain: left i -> {i, i+1}, greedy takes i for every i but the last wants right 0.
        let n = 2000u32;
        let mut m = Matcher::new();
        m.clear(n as usize);
        for i in 0..n - 1 {
            m.push_left([i, i + 1]);
        }
        m.push_left([0]);
        m.push_left([]); // no candidate: stays unmatched
        assert_eq!(m.solve(), n as usize);
        assert!(!m.is_matched(n as usize));
    }

    /// Kuhn's augmenting-path algorithm: the textbook maximum matching to compare with.
    fn kuhn(adj: &[Vec<u32>], n_right: usize) -> usize {
        fn try_kuhn(u: usize, adj: &[Vec<u32>], seen: &mut [bool], mr: &mut [usize]) -> bool {
            for &v in &adj[u] {
                let v = v as usize;
                if !seen[v] {
                    seen[v] = true;
                    if mr[v] == usize::MAX || try_kuhn(mr[v], adj, seen, mr) {
                        mr[v] = u;
                        return true;
                    }
                }
            }
            false
        }
        let mut mr = vec![usize::MAX; n_right];
        (0..adj.len())
            .filter(|&u| try_kuhn(u, adj, &mut vec![false; n_right], &mut mr))
            .count()
    }

    #[test]
    fn hopcroft_karp_agrees_with_kuhn_on_random_graphs() {
        let mut state = 99u64;
        let mut next = || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (state >> 33) as u32
        };
        let mut m = Matcher::new();
        for _ in 0..300 {
            let (nl, nr) = (1 + next() as usize % 40, 1 + next() as usize % 40);
            let deg = next() % 5;
            let adj: Vec<Vec<u32>> = (0..nl)
                .map(|_| {
                    (0..next() % (deg + 1))
                        .map(|_| next() % nr as u32)
                        .collect()
                })
                .collect();
            m.clear(nr);
            for a in &adj {
                m.push_left(a.iter().copied());
            }
            let size = m.solve();
            assert_eq!(size, kuhn(&adj, nr));
            assert_eq!((0..nl).filter(|&i| m.is_matched(i)).count(), size);
        }
    }
}
