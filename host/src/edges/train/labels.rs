//! Structured labels (spec §2.5): a training sample's label is the 16x16 ground-truth
//! segmentation under its output window, relabelled `0..k` in raster order of first
//! appearance. This module turns a node's structured labels into two classes for the Gini
//! split (pixel-pair codes, centring, first principal component, sign of the projection),
//! picks the node's representative segmentation, and computes a leaf's edge bands.

use crate::rng::Rng;

/// Output patch side g.
pub const G: usize = 16;
/// Pixels of an output patch.
pub const G2: usize = G * G;
/// A structured label: a row-major g x g segmentation with labels `0..k`.
pub type Label = [u8; G2];

/// Power-iteration steps at most (the sign of the projection settles long before).
const PCA_MAX_ITERATIONS: usize = 100;
/// Power iteration stops when no component of the unit vector moves more than this.
const PCA_TOLERANCE: f64 = 1e-10;

/// Relabels a segmentation patch `0..k` in raster order of first appearance; returns the
/// label and k, or `None` when it has more than 255 segments (k must fit the leaf's `u8`).
pub fn relabel(patch: &[u32; G2]) -> Option<(Label, u8)> {
    let mut seen: Vec<u32> = Vec::new();
    let mut out = [0u8; G2];
    for (o, &v) in out.iter_mut().zip(patch) {
        let k = match seen.iter().position(|&s| s == v) {
            Some(k) => k,
            None => {
                seen.push(v);
                seen.len() - 1
            }
        };
        *o = u8::try_from(k).ok()?;
    }
    Some((out, u8::try_from(seen.len()).ok()?))
}

/// Number of segments of a relabelled patch (its largest label + 1).
pub fn segments(label: &Label) -> u8 {
    label.iter().copied().max().unwrap_or(0) + 1
}

/// `n` distinct random pixel pairs `(p, q)`, `p < q`, of the g x g window (all 32640 pairs
/// when `n` is larger).
pub fn random_pairs(n: usize, rng: &mut Rng) -> Vec<(u8, u8)> {
    let n = n.min(G2 * (G2 - 1) / 2);
    let mut taken = vec![false; G2 * G2];
    let mut pairs = Vec::with_capacity(n);
    while pairs.len() < n {
        let a = rng.below(G2 as u64) as usize;
        let b = rng.below(G2 as u64) as usize;
        let (p, q) = (a.min(b), a.max(b));
        if p != q && !taken[p * G2 + q] {
            taken[p * G2 + q] = true;
            pairs.push((p as u8, q as u8));
        }
    }
    pairs
}

/// The result of discretising a node's labels.
#[derive(Clone, Debug, PartialEq)]
pub struct Discrete {
    /// Class 0 or 1 of each sample, in the order given.
    pub classes: Vec<u8>,
    /// Position (in the order given) of the representative sample: the one whose pair code
    /// is closest to the mean code (the first such sample on ties).
    pub representative: usize,
    /// Whether every sample has the same code (the node is pure in label space).
    pub uniform: bool,
}

/// Discretises `labels` with the pixel `pairs`: z = [seg(p) == seg(q)] per pair, centred
/// over the samples; the first principal component `v` of the centred codes (power
/// iteration, sign fixed so that its largest-magnitude entry is positive, as MATLAB's `pca`
/// does); class 1 where the projection `z·v` is negative, else 0 (the reference's
/// `hs = zs(:,1) < 0`).
pub fn discretise(labels: &[&Label], pairs: &[(u8, u8)]) -> Discrete {
    let n = labels.len();
    let d = pairs.len();
    // Codes as rows of bits.
    let words = d.div_ceil(64);
    let mut z = vec![0u64; n * words];
    let mut count = vec![0usize; d];
    for (i, l) in labels.iter().enumerate() {
        for (j, &(p, q)) in pairs.iter().enumerate() {
            if l[p as usize] == l[q as usize] {
                z[i * words + j / 64] |= 1 << (j % 64);
                count[j] += 1;
            }
        }
    }
    let mean: Vec<f64> = count.iter().map(|&c| c as f64 / n.max(1) as f64).collect();
    let uniform = count.iter().all(|&c| c == 0 || c == n);
    let row = |i: usize| &z[i * words..(i + 1) * words];
    // |zc_i|² - Σ m² = Σ_{z_ij = 1} (1 - 2 m_j): the distance to the mean up to a constant.
    let score: Vec<f64> = (0..n)
        .map(|i| sum_bits(row(i), |j| 1.0 - 2.0 * mean[j]))
        .collect();
    let argmin = (0..n).fold(0, |b, i| if score[i] < score[b] { i } else { b });
    if uniform || n < 2 {
        return Discrete {
            classes: vec![0; n],
            representative: argmin,
            uniform: true,
        };
    }
    // Power iteration on Zcᵀ Zc, started from the code farthest from the mean.
    let far = (0..n).fold(0, |b, i| if score[i] > score[b] { i } else { b });
    let mut v: Vec<f64> = (0..d)
        .map(|j| f64::from(u8::from(row(far)[j / 64] >> (j % 64) & 1 == 1)) - mean[j])
        .collect();
    normalise(&mut v);
    let project = |v: &[f64]| -> Vec<f64> {
        let mv: f64 = mean.iter().zip(v).map(|(m, x)| m * x).sum();
        (0..n).map(|i| sum_bits(row(i), |j| v[j]) - mv).collect()
    };
    for _ in 0..PCA_MAX_ITERATIONS {
        let u = project(&v);
        let su: f64 = u.iter().sum();
        let mut w: Vec<f64> = mean.iter().map(|m| -m * su).collect();
        for (i, ui) in u.iter().enumerate() {
            for_bits(row(i), |j| w[j] += ui);
        }
        if !normalise(&mut w) {
            break;
        }
        let moved = w
            .iter()
            .zip(&v)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        v = w;
        if moved < PCA_TOLERANCE {
            break;
        }
    }
    let big = (0..d).fold(0, |b, j| if v[j].abs() > v[b].abs() { j } else { b });
    if v[big] < 0.0 {
        v.iter_mut().for_each(|x| *x = -*x);
    }
    let classes = project(&v).iter().map(|&p| u8::from(p < 0.0)).collect();
    Discrete {
        classes,
        representative: argmin,
        uniform: false,
    }
}

/// Calls `f` with the index of every set bit of `row`, ascending.
fn for_bits(row: &[u64], mut f: impl FnMut(usize)) {
    for (k, &word) in row.iter().enumerate() {
        let mut b = word;
        while b != 0 {
            f(k * 64 + b.trailing_zeros() as usize);
            b &= b - 1;
        }
    }
}

/// Σ `f(j)` over the set bits `j` of `row`, summed in ascending order.
fn sum_bits(row: &[u64], f: impl Fn(usize) -> f64) -> f64 {
    let mut s = -0.0;
    for_bits(row, |j| s += f(j));
    s
}

/// Scales `v` to unit length; false (and `v` unchanged) when it is zero.
fn normalise(v: &mut [f64]) -> bool {
    let norm = v.iter().map(|x| x * x).sum::<f64>().sqrt();
    if norm == 0.0 {
        return false;
    }
    v.iter_mut().for_each(|x| *x /= norm);
    true
}

/// The three edge bands of a leaf segmentation (spec §2.4), each a sorted list of row-major
/// pixel indices: band 0 = pixels with a 4-neighbour of another label inside the window (a
/// boundary 2 px wide), bands 1 and 2 = successive rings of a 3x3 dilation of band 0 (the
/// reference's `convTri(E, 1) > .01`), each excluding the earlier bands.
pub fn edge_bands(seg: &Label) -> [Vec<u8>; 3] {
    let at = |r: usize, c: usize| seg[r * G + c];
    let mut mask = [false; G2];
    for r in 0..G {
        for c in 0..G {
            let v = at(r, c);
            mask[r * G + c] = (r > 0 && at(r - 1, c) != v)
                || (r + 1 < G && at(r + 1, c) != v)
                || (c > 0 && at(r, c - 1) != v)
                || (c + 1 < G && at(r, c + 1) != v);
        }
    }
    let mut bands: [Vec<u8>; 3] = Default::default();
    let mut done = [false; G2];
    for band in &mut bands {
        for (i, (&m, d)) in mask.iter().zip(done.iter_mut()).enumerate() {
            if m && !*d {
                band.push(i as u8);
                *d = true;
            }
        }
        mask = dilate(&done);
    }
    bands
}

/// 3x3 dilation inside the window.
fn dilate(m: &[bool; G2]) -> [bool; G2] {
    let mut out = [false; G2];
    for r in 0..G {
        for c in 0..G {
            out[r * G + c] = (r.saturating_sub(1)..(r + 2).min(G))
                .any(|rr| (c.saturating_sub(1)..(c + 2).min(G)).any(|cc| m[rr * G + cc]));
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A segmentation from 16 rows of 16 characters, one label per distinct character.
    fn seg(rows: &[&str; G]) -> Label {
        let mut raw = [0u32; G2];
        for (r, row) in rows.iter().enumerate() {
            for (c, ch) in row.chars().enumerate() {
                raw[r * G + c] = ch as u32;
            }
        }
        relabel(&raw).unwrap().0
    }

    /// The bands as ASCII art: `0`, `1`, `2` for band pixels, `.` elsewhere.
    fn art(bands: &[Vec<u8>; 3]) -> Vec<String> {
        let mut px = [b'.'; G2];
        for (b, band) in bands.iter().enumerate() {
            for &i in band {
                px[i as usize] = b'0' + b as u8;
            }
        }
        px.chunks(G)
            .map(|r| String::from_utf8(r.to_vec()).unwrap())
            .collect()
    }

    #[test]
    fn relabel_numbers_segments_in_raster_order() {
        let mut raw = [9u32; G2];
        raw[5] = 3;
        raw[200] = 70000;
        let (l, k) = relabel(&raw).unwrap();
        assert_eq!((l[0], l[5], l[200], k), (0, 1, 2, 3));
        assert_eq!(segments(&l), 3);
        let all: [u32; G2] = core::array::from_fn(|i| i as u32);
        assert!(
            relabel(&all).is_none(),
            "256 segments do not fit a u8 count"
        );
    }

    #[test]
    fn bands_of_a_square_on_a_background() {
        let s = seg(&[
            "aaaaaaaaaaaaaaaa",
            "aaaaaaaaaaaaaaaa",
            "aaaaaaaaaaaaaaaa",
            "aaaaaaaaaaaaaaaa",
            "aaaaaaaaaaaaaaaa",
            "aaaaaaabbbbbaaaa",
            "aaaaaaabbbbbaaaa",
            "aaaaaaabbbbbaaaa",
            "aaaaaaabbbbbaaaa",
            "aaaaaaabbbbbaaaa",
            "aaaaaaaaaaaaaaaa",
            "aaaaaaaaaaaaaaaa",
            "aaaaaaaaaaaaaaaa",
            "aaaaaaaaaaaaaaaa",
            "aaaaaaaaaaaaaaaa",
            "cccccccccccccccc",
        ]);
        let bands = edge_bands(&s);
        let expected = [
            "................",
            "................",
            ".....222222222..",
            "....22111111122.",
            "....21100000112.",
            "....21000000012.",
            "....21001110012.",
            "....21001210012.",
            "....21001110012.",
            "....21000000012.",
            "....21100000112.",
            "....22111111122.",
            "2222222222222222",
            "1111111111111111",
            "0000000000000000",
            "0000000000000000",
        ];
        assert_eq!(art(&bands), expected);
    }

    #[test]
    fn one_segment_has_no_bands() {
        let s = [0u8; G2];
        assert!(edge_bands(&s).iter().all(Vec::is_empty));
    }

    #[test]
    fn random_pairs_are_distinct_and_ordered() {
        let mut rng = Rng::new(5);
        let p = random_pairs(256, &mut rng);
        assert_eq!(p.len(), 256);
        let mut q = p.clone();
        q.sort();
        q.dedup();
        assert_eq!(q.len(), 256);
        assert!(p.iter().all(|&(a, b)| a < b));
    }

    #[test]
    fn pca_separates_two_structures_with_a_fixed_sign() {
        // Three vertical splits and two horizontal splits plus one flat patch.
        let vertical: Label = core::array::from_fn(|i| u8::from(i % G >= 8));
        let horizontal: Label = core::array::from_fn(|i| u8::from(i / G >= 8));
        let flat = [0u8; G2];
        let labels = [
            &vertical,
            &horizontal,
            &vertical,
            &flat,
            &horizontal,
            &vertical,
        ];
        // Pair 0: left/right across the vertical split; pair 1: top/bottom across the
        // horizontal one; pair 2: same pixel row and side (always equal, a constant code).
        let pairs = [(3u8, 12u8), (3, 12 * G as u8 + 3), (0, 1)];
        let d = discretise(&labels, &pairs);
        assert!(!d.uniform);
        // Codes: vertical (0,1,1), horizontal (1,0,1), flat (1,1,1); mean (1/2, 2/3, 1).
        // Scatter of the centred codes [[3/2, -1], [-1, 4/3]]: first component
        // (0.736, -0.677, 0) with its largest entry positive. Projections: vertical -0.59
        // (class 1), horizontal +0.82, flat +0.14 (class 0).
        assert_eq!(d.classes, [1, 0, 1, 0, 0, 1]);
        // Vertical and flat codes tie as closest to the mean (1/4 + 1/9): the first wins.
        assert_eq!(d.representative, 0);
        let same = [&vertical, &vertical];
        let u = discretise(&same, &pairs);
        assert!(u.uniform && u.classes == [0, 0]);
    }
}
