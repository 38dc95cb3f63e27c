//! The 20 proposal features of spec §6, in the release's order, one vector per box.
//!
//! Takes the frame (`[u8; 3]` RGB), the frame's occlusion edge map (**u16 Q0.16**, same size)
//! and boxes in frame coordinates ([`Proposal`]); gives one `[i32; 20]` per box, every feature
//! in **Q16.16** (value · 65536, rounded to nearest unless stated):
//!
//! | # | feature | range |
//! |---|---|---|
//! | 0 | max of the non-zero edge values (sampled) | [0, 1) |
//! | 1 | mode of the non-zero edge values quantised to 256 levels (level `e >> 8`; the smallest level on ties), as the level's centre `(level · 256 + 128) / 65536` | [0, 1) |
//! | 2 | fraction of the sampled non-zero edge pixels whose level is the mode | [0, 1] |
//! | 3 | Σ edge / area over the central half-size box (exact) | [0, 1) |
//! | 4 | #(edge > 0) / area over the central half-size box (exact) | [0, 1] |
//! | 5 | Σ edge / (w·h) over the box (exact) | [0, 1) |
//! | 6 | #(edge > 0) / (w·h) over the box (exact) | [0, 1] |
//! | 7 | w·h / (W·H) | (0, 1] |
//! | 8 | aspect w / h | (0, W] |
//! | 9 | objectness: the proposal's edge-box score, copied (saturated to `i32::MAX`) | ≥ 0 |
//! | 10, 11 | centre x / W, centre y / H (centre = x + w/2) | (0, 1) |
//! | 12, 13 | w / W, h / H | (0, 1] |
//! | 14-16 | sample standard deviation (n − 1) of H (as a fraction of the full circle), S, V (sampled) | [0, 1] |
//! | 17-19 | per channel H, S, V: cosine distance 1 − a·b/(‖a‖‖b‖) between the box's and the ring's 16-bin histograms (sampled); 1 when either is empty | [0, 1] |
//!
//! Every feature is 0 (apart from the geometry) when its pixel set is empty.
//!
//! **Sums** (features 3-6) come from one integral image of `u64` holding, per pixel,
//! `(edge > 0) << 40 | edge`: both box sums are exact for frames below 2^24 pixels, and the
//! central box is `cw = max(1, w/2)`, `ch = max(1, h/2)` placed at `x + (w − cw)/2`,
//! `y + (h − ch)/2` (integer halves), its features divided by its own area `cw·ch` (the
//! release divides by w·h/4, the same up to rounding of the half sizes).
//!
//! **Sampled** features (0-2, 14-19) scan the box on a grid: stride `s` is the smallest integer
//! with `⌈w/s⌉·⌈h/s⌉ ≤` [`MAX_SAMPLES`], samples at `x + i·s`, `y + j·s` ([`sample_stride`]).
//! Integral histograms would need 16 bins × 3 channels × 4 bytes per pixel, far above the memory
//! budget. The ring (box grown by `w/2` and `h/2` per side, clipped to the frame, see
//! [`ring_rect`]) is sampled on its own grid with the stride of its own size, skipping samples
//! inside the box. The float reference (`host/src/reference/regressor.rs`) reads the same
//! samples.
//!
//! **HSV** is integer: V = max(r, g, b), S = (max − min)/max, H by the hexcone formula as the
//! exact ratio `(sextant · Δ + n) / (6Δ)` of the full circle; histogram bins of H are decided by
//! exact integer comparisons of that ratio against the degree boundaries of spec §6
//! ([`H_BIN_EDGES`]), S and V by `⌊16·S⌋`, `⌊16·V⌋` (capped at 15), also exact. The standard
//! deviations use H, S, V rounded to Q0.16 and an exact integer square root (floor).
//!
//! Scratch ([`scratch_len`]): the integral image, 8 · (W + 1) · (H + 1) bytes plus alignment
//! (16.8 MB at 2048x1024, 6.1 MB over the shipped bundle's R_1). HSV is worked out per sampled
//! pixel from the frame ([`hsv`], divisions by reciprocal tables), not kept per pixel. The
//! histograms live on the stack (1 KiB for the mode, 384 B for HSV).

use crate::arena::{bytes_for, Arena};
use crate::proposals::Proposal;
use crate::{Error, ImageView, Rect};

/// Features per box.
pub const PROPOSAL_FEATURES: usize = 20;

/// Most pixels read from one box (and from one ring) for the sampled features: keeps the cost
/// per box bounded (about 2 k reads) whatever its size, while a box of up to 45x45 is read whole.
pub const MAX_SAMPLES: usize = 2048;

/// Edge-map quantisation for the mode: levels `e >> MODE_SHIFT` (256 levels of Q0.16).
pub const MODE_SHIFT: u32 = 8;

/// Bins of each HSV histogram.
pub const HSV_BINS: usize = 16;

/// H bin boundaries in degrees (spec §6); the last interval `[345, 361)` merges into bin 0.
pub const H_BIN_EDGES: [u32; 18] = [
    0, 15, 25, 45, 55, 80, 108, 140, 165, 190, 220, 255, 275, 290, 316, 330, 345, 361,
];

/// Frames must have fewer pixels than this so the packed integral sums stay exact.
pub const MAX_PIXELS: usize = 1 << 24;

/// Bit where the non-zero count starts in a packed integral value.
const COUNT_SHIFT: u32 = 40;
/// Mask of the edge sum in a packed integral value.
const SUM_MASK: u64 = (1 << COUNT_SHIFT) - 1;
/// One in Q16.16.
const ONE: i64 = 1 << 16;

/// Bytes of scratch [`prepare`] needs for a `width` x `height` frame.
pub fn scratch_len(width: usize, height: usize) -> usize {
    scratch_len_within(width, height, Rect::new(0, 0, width as u32, height as u32))
}

/// Bytes of scratch [`prepare_within`] needs for a `width` x `height` frame whose edges are
/// zero outside `support`: the integral image covers only `support`.
pub fn scratch_len_within(width: usize, height: usize, support: Rect) -> usize {
    let (sw, sh) = (support.w as usize, support.h as usize);
    // The frame's size no longer matters (colours are read from the frame itself); the
    // parameters stay for callers.
    let _ = (width, height);
    bytes_for::<u64>((sw + 1).saturating_mul(sh + 1))
}

/// The frame, its edge map and the packed integral image of the edge map, ready for
/// [`features`].
#[derive(Clone, Copy, Debug)]
pub struct FeatureMaps<'a> {
    edges: ImageView<'a, u16>,
    /// The rectangle outside of which every edge is 0; the integral image covers it.
    support: Rect,
    /// (support.w + 1) x (support.h + 1), row-major; entry (x, y) sums the support's pixels
    /// `0..x`, `0..y` (support coordinates).
    integral: &'a [u64],
    /// The frame, whose pixels' [`hsv`] the colour features sample.
    rgb: ImageView<'a, [u8; 3]>,
    width: usize,
    height: usize,
}

/// Checks sizes and builds the integral image in `scratch`. The returned maps borrow the frame
/// and the edge map (no copy is made).
pub fn prepare<'a>(
    rgb: ImageView<'a, [u8; 3]>,
    edges: ImageView<'a, u16>,
    scratch: &'a mut [u8],
) -> Result<FeatureMaps<'a>, Error> {
    let all = Rect::new(0, 0, rgb.width() as u32, rgb.height() as u32);
    prepare_within(rgb, edges, all, scratch)
}

/// [`prepare`] for an edge map that is zero outside `support` (e.g. the frame occlusion map,
/// zero outside the nearest layer's rectangle): the integral image covers `support` only
/// ([`scratch_len_within`] bytes), and every feature is the same as [`prepare`]'s. A nonzero
/// edge outside `support`, or a `support` outside the frame, is `ParameterOutOfRange`.
pub fn prepare_within<'a>(
    rgb: ImageView<'a, [u8; 3]>,
    edges: ImageView<'a, u16>,
    support: Rect,
    scratch: &'a mut [u8],
) -> Result<FeatureMaps<'a>, Error> {
    let (width, height) = (rgb.width(), rgb.height());
    if (edges.width(), edges.height()) != (width, height) {
        return Err(Error::SizeMismatch {
            expected: (width, height),
            got: (edges.width(), edges.height()),
        });
    }
    if width.saturating_mul(height) >= MAX_PIXELS || !support.fits_in(width, height) {
        return Err(Error::ParameterOutOfRange);
    }
    let (x0, y0) = (support.x as usize, support.y as usize);
    let (sw, sh) = (support.w as usize, support.h as usize);
    for (y, row) in edges.rows().enumerate() {
        let inside = y >= y0 && y < y0 + sh;
        let (left, rest) = row.split_at(if inside { x0 } else { row.len() });
        let right = rest.get(sw..).unwrap_or(&[]);
        if left.iter().chain(right).any(|&e| e != 0) {
            return Err(Error::ParameterOutOfRange);
        }
    }
    let stride = sw + 1;
    let mut arena = Arena::new(scratch);
    // Row 0 and column 0 are zeroed here, every other entry is written below.
    let integral: &mut [u64] = arena.take_uncleared(stride * (sh + 1))?;
    integral.iter_mut().step_by(stride).for_each(|v| *v = 0);
    if let Some(top) = integral.get_mut(..stride) {
        top.fill(0);
    }
    for y in 0..sh {
        let row = edges
            .row(y0 + y)
            .and_then(|r| r.get(x0..x0 + sw))
            .ok_or(Error::RectOutOfBounds)?;
        let (above, below) = integral.split_at_mut((y + 1) * stride);
        let prev = &above[y * stride..];
        let cur = &mut below[..stride];
        let mut run = 0u64;
        for (x, &e) in row.iter().enumerate() {
            run += u64::from(e) | (u64::from(e > 0) << COUNT_SHIFT);
            cur[x + 1] = prev[x + 1] + run;
        }
    }
    Ok(FeatureMaps {
        edges,
        support,
        integral,
        rgb,
        width,
        height,
    })
}

impl FeatureMaps<'_> {
    /// Frame width.
    pub fn width(&self) -> usize {
        self.width
    }

    /// Frame height.
    pub fn height(&self) -> usize {
        self.height
    }

    /// Row `y` of the frame.
    fn rgb_row(&self, y: usize) -> Option<&[[u8; 3]]> {
        self.rgb.row(y)
    }

    fn at(&self, x: usize, y: usize) -> u64 {
        self.integral
            .get(y * (self.support.w as usize + 1) + x)
            .copied()
            .unwrap_or(0)
    }

    /// (Σ edge in Q0.16 units, #(edge > 0)) over `r`, which must lie inside the frame: the
    /// sums over its part inside the support (edges are 0 elsewhere).
    pub fn edge_sums(&self, r: Rect) -> (u64, u64) {
        let Some(c) = r.intersection(&self.support) else {
            return (0, 0);
        };
        let (x0, y0) = (
            (c.x - self.support.x) as usize,
            (c.y - self.support.y) as usize,
        );
        let (x1, y1) = (x0 + c.w as usize, y0 + c.h as usize);
        // Packed fields never borrow from each other: each field's box sum is non-negative.
        let v = self
            .at(x1, y1)
            .wrapping_sub(self.at(x0, y1))
            .wrapping_sub(self.at(x1, y0))
            .wrapping_add(self.at(x0, y0));
        (v & SUM_MASK, v >> COUNT_SHIFT)
    }
}

/// The sampling stride of a `w` x `h` region: the smallest `s ≥ 1` with
/// `⌈w/s⌉ · ⌈h/s⌉ ≤ MAX_SAMPLES`.
pub fn sample_stride(w: usize, h: usize) -> usize {
    let mut s = 1;
    while w.div_ceil(s).saturating_mul(h.div_ceil(s)) > MAX_SAMPLES {
        s += 1;
    }
    s
}

/// The central half-size box of `r` (spec §6): `max(1, w/2)` x `max(1, h/2)`, centred with
/// integer halves.
pub fn central_rect(r: Rect) -> Rect {
    let cw = (r.w / 2).max(1);
    let ch = (r.h / 2).max(1);
    Rect::new(r.x + (r.w - cw) / 2, r.y + (r.h - ch) / 2, cw, ch)
}

/// The rectangle around `r` whose part outside `r` is the contrast ring: `r` grown by `w/2` and
/// `h/2` (integer halves) on every side, clipped to the `width` x `height` frame.
pub fn ring_rect(r: Rect, width: usize, height: usize) -> Rect {
    let (gx, gy) = (u64::from(r.w / 2), u64::from(r.h / 2));
    let x0 = u64::from(r.x).saturating_sub(gx);
    let y0 = u64::from(r.y).saturating_sub(gy);
    let x1 = (r.right() + gx).min(width as u64);
    let y1 = (r.bottom() + gy).min(height as u64);
    Rect::new(
        x0 as u32,
        y0 as u32,
        x1.saturating_sub(x0) as u32,
        y1.saturating_sub(y0) as u32,
    )
}

/// Integer HSV of one pixel.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Hsv {
    /// Hue as a fraction of the full circle, Q0.16 (rounded, saturating at 65535).
    pub h: u32,
    /// Saturation, Q0.16 in [0, 65536] (rounded).
    pub s: u32,
    /// Value, Q0.16 in [0, 65536] (rounded).
    pub v: u32,
    /// H bin of spec §6, exact.
    pub h_bin: u8,
    /// S bin `min(15, ⌊16 S⌋)`, exact.
    pub s_bin: u8,
    /// V bin `min(15, ⌊16 V⌋)`, exact.
    pub v_bin: u8,
}

/// `n / d` rounded to nearest, for `d > 0`.
const fn div_round(n: u64, d: u64) -> u64 {
    (n + d / 2) / d
}

/// H bin of each whole degree 0..360: bin `i` when `H_BIN_EDGES[i] ≤ deg < H_BIN_EDGES[i + 1]`
/// (the last interval merging into bin 0). As the edges are whole degrees, the bin of `H` is
/// the bin of `⌊H⌋`. Entries 360.. are 0 and never read; the power-of-two length lets [`hsv`]
/// index by a mask.
const H_BIN_OF_DEGREE: [u8; 512] = {
    let mut t = [0u8; 512];
    let mut d = 0;
    while d < 360 {
        let mut i = 0;
        while H_BIN_EDGES[i + 1] <= d as u32 {
            i += 1;
        }
        t[d] = (i % HSV_BINS) as u8;
        d += 1;
    }
    t
};

/// Shift of the reciprocal tables: `⌊x / d⌋ = (x · RECIP[d]) >> RECIP_SHIFT` with
/// `RECIP[d] = ⌊2^39 / d⌋ + 1` holds whenever `x · d < 2^39` (the error term `x · ε / 2^39`,
/// `ε ≤ 1`, stays below `1 / d`), and `x · RECIP[d]` fits `u64` for `x < 2^27`. Every quotient
/// [`hsv`] takes meets both (checked on every colour by a test).
const RECIP_SHIFT: u32 = 39;

/// `⌊2^39 / d⌋ + 1` for `d = 0..256`, the divisions by `max`; entry 0 is 0, so a black pixel
/// (`max = 0`) gets S = 0 from the same formula.
const RECIP_MAX: [u64; 256] = {
    let mut t = [0u64; 256];
    let mut d = 1;
    while d < 256 {
        t[d] = (1u64 << RECIP_SHIFT) / d as u64 + 1;
        d += 1;
    }
    t
};

/// `⌊2^39 / (6·Δ)⌋ + 1` for `Δ = 0..256`, the divisions of the hue ratio; entry 0 is 0, so a
/// grey pixel (`Δ = 0`) gets H = 0 and the bin of 0° from the same formula.
const RECIP_6DELTA: [u64; 256] = {
    let mut t = [0u64; 256];
    let mut d = 1;
    while d < 256 {
        t[d] = (1u64 << RECIP_SHIFT) / (6 * d as u64) + 1;
        d += 1;
    }
    t
};

/// V of each `max = 0..256`: `round(max · 65536 / 255)`.
const V_OF_MAX: [u32; 256] = {
    let mut t = [0u32; 256];
    let mut m = 0;
    while m < 256 {
        t[m] = (((m as u32) << 16) + 127) / 255;
        m += 1;
    }
    t
};

/// `⌊x / d⌋` by the reciprocal `r` of `d` (see [`RECIP_SHIFT`]).
#[inline(always)]
fn div_by(x: u32, r: u64) -> u32 {
    ((u64::from(x) * r) >> RECIP_SHIFT) as u32
}

/// `min(15, ⌊16·n/d⌋)` from `q = round(65536·n/d)`, for `d ≤ 255`: `q >> 12`. When `16·n/d`
/// is a whole `k`, `q = 4096·k`; otherwise it is at least `1/d` below the next whole `k`, so
/// `65536·n/d ≤ 4096·k − 16` and the rounding stays below `4096·k`.
#[inline(always)]
fn bin_of_q16(q: u32) -> u8 {
    (q >> 12).min(15) as u8
}

/// Integer HSV of an RGB pixel (see the module doc). Divisions are multiplications by the
/// reciprocal tables above, with the same quotients: boxes and rings read about 2 k pixels
/// each, so this runs a few million times a frame.
#[inline]
pub fn hsv(p: [u8; 3]) -> Hsv {
    let [r, g, b] = p.map(u32::from);
    let max = r.max(g).max(b);
    let min = r.min(g).min(b);
    let delta = max - min;
    // Hue as the ratio num / (6·delta) of the full circle, num in [0, 6·delta) (0 for grey,
    // where max = r and g = b).
    let num = if max == r {
        if g >= b {
            g - b
        } else {
            6 * delta - (b - g)
        }
    } else if max == g {
        2 * delta + b - r
    } else {
        4 * delta + r - g
    };
    // delta ≤ 255, max ≤ 255 and degree < 360: the masks only spare the bounds checks.
    let rd = RECIP_6DELTA[delta as usize & 255];
    // num < 6·delta ≤ 1530: 360·num < 2^20 and (num << 16) + 3·delta < 2^27.
    let degree = div_by(360 * num, rd) as usize;
    let h_bin = H_BIN_OF_DEGREE[degree & 511];
    // Saturate rather than wrap: a hue just below 360° stays near 1, as in the float.
    let h = div_by((num << 16) + 3 * delta, rd).min(65535);
    let s = div_by((delta << 16) + max / 2, RECIP_MAX[max as usize & 255]);
    let s_bin = bin_of_q16(s);
    let v = V_OF_MAX[max as usize & 255];
    let v_bin = bin_of_q16(v);
    Hsv {
        h,
        s,
        v,
        h_bin,
        s_bin,
        v_bin,
    }
}

/// Largest `r` with `r² ≤ n` (bit by bit).
fn isqrt_u128(n: u128) -> u128 {
    let mut rem = n;
    let mut root = 0u128;
    let mut bit = 1u128 << 126;
    while bit > n {
        bit >>= 2;
    }
    while bit != 0 {
        if rem >= root + bit {
            rem -= root + bit;
            root = (root >> 1) + bit;
        } else {
            root >>= 1;
        }
        bit >>= 2;
    }
    root
}

/// Running sums and histograms of the sampled HSV values of one pixel set.
#[derive(Clone, Copy)]
struct ColourStats {
    sum: [u64; 3],
    sq: [u64; 3],
    hist: [[u32; HSV_BINS]; 3],
}

impl ColourStats {
    const fn new() -> Self {
        Self {
            sum: [0; 3],
            sq: [0; 3],
            hist: [[0; HSV_BINS]; 3],
        }
    }

    fn add(&mut self, p: Hsv) {
        for (c, v) in [p.h, p.s, p.v].into_iter().enumerate() {
            self.sum[c] += u64::from(v);
            self.sq[c] += u64::from(v) * u64::from(v);
        }
        for (c, b) in [p.h_bin, p.s_bin, p.v_bin].into_iter().enumerate() {
            // Bins are below HSV_BINS: the mask only spares the bounds check.
            self.hist[c][usize::from(b) & (HSV_BINS - 1)] += 1;
        }
    }

    /// Adds every `step`-th pixel of `row`, from its first.
    #[inline(always)]
    fn add_row(&mut self, row: &[[u8; 3]], step: usize) {
        let mut i = 0;
        while let Some(&c) = row.get(i) {
            i += step;
            self.add(hsv(c));
        }
    }

    /// Sample standard deviation of channel `c`, Q16.16 (floor of the exact root).
    fn std(&self, c: usize) -> i32 {
        // Every pixel added counts once in each histogram.
        let n: u128 = self.hist[0].iter().map(|&k| u128::from(k)).sum();
        if n < 2 {
            return 0;
        }
        let (s, q) = (u128::from(self.sum[c]), u128::from(self.sq[c]));
        // var = (n·Σx² − (Σx)²) / (n (n − 1)), in Q0.32.
        let var = (n * q).saturating_sub(s * s) / (n * (n - 1));
        isqrt_u128(var) as i32
    }
}

/// Cosine distance between two histograms, Q16.16; 1 when either is empty.
fn cosine_distance(a: &[u32; HSV_BINS], b: &[u32; HSV_BINS]) -> i32 {
    let (mut dot, mut na, mut nb) = (0u128, 0u128, 0u128);
    for (&x, &y) in a.iter().zip(b) {
        let (x, y) = (u128::from(x), u128::from(y));
        dot += x * y;
        na += x * x;
        nb += y * y;
    }
    if na == 0 || nb == 0 {
        return ONE as i32;
    }
    // cos in Q0.16 = √(dot² · 2^32 / (na · nb)), floor; at most 65536.
    let cos = isqrt_u128(((dot * dot) << 32) / (na * nb)).min(ONE as u128);
    (ONE - cos as i64) as i32
}

/// `num / den` in Q16.16, rounded, for `den > 0`, saturated to `i32::MAX`.
fn q16(num: u64, den: u64) -> i32 {
    if den == 0 {
        return 0;
    }
    let v = (u128::from(num) << 16) + u128::from(den / 2);
    (v / u128::from(den)).min(i32::MAX as u128) as i32
}

/// Features 3-13 of `p` (exact edge sums and geometry), written into `f`.
fn exact_and_geometry(maps: &FeatureMaps<'_>, p: &Proposal, f: &mut [i32; PROPOSAL_FEATURES]) {
    let r = p.rect();
    let (fw, fh) = (maps.width as u64, maps.height as u64);
    // Exact sums.
    let c = central_rect(r);
    let (cs, cn) = maps.edge_sums(c);
    // Edge sums are in Q0.16 units already: the mean is their plain quotient.
    f[3] = div_round(cs, c.area()) as i32;
    f[4] = q16(cn, c.area());
    let (ws, wn) = maps.edge_sums(r);
    f[5] = div_round(ws, r.area()) as i32;
    f[6] = q16(wn, r.area());

    // Geometry.
    f[7] = q16(r.area(), fw * fh);
    f[8] = q16(u64::from(r.w), u64::from(r.h));
    f[9] = p.score.min(i32::MAX as u32) as i32;
    f[10] = q16(2 * u64::from(r.x) + u64::from(r.w), 2 * fw);
    f[11] = q16(2 * u64::from(r.y) + u64::from(r.h), 2 * fh);
    f[12] = q16(u64::from(r.w), fw);
    f[13] = q16(u64::from(r.h), fh);
}

/// The features of one box, which must lie inside the frame and be non-empty.
fn box_features(maps: &FeatureMaps<'_>, p: &Proposal) -> [i32; PROPOSAL_FEATURES] {
    let r = p.rect();
    let (bw, bh) = (r.w as usize, r.h as usize);
    let (bx, by) = (r.x as usize, r.y as usize);
    let mut f = [0i32; PROPOSAL_FEATURES];

    // Sampled edge statistics and box colour. The mode is tracked as counts grow: the level
    // whose count passes the best count, or equals it from a smaller level, takes over, which
    // leaves the smallest level of the highest count.
    let s = sample_stride(bw, bh);
    let mut levels = [0u32; 256];
    let (mut mode, mut mode_count) = (0usize, 0u32);
    let (mut max_e, mut nonzero) = (0u16, 0u32);
    let mut inner = ColourStats::new();
    for y in (by..by + bh).step_by(s) {
        let erow = maps.edges.row(y).and_then(|row| row.get(bx..bx + bw));
        let crow = maps.rgb_row(y).and_then(|row| row.get(bx..bx + bw));
        let (Some(erow), Some(crow)) = (erow, crow) else {
            continue;
        };
        let mut i = 0;
        while let (Some(&e), Some(&c)) = (erow.get(i), crow.get(i)) {
            i += s;
            if e > 0 {
                max_e = max_e.max(e);
                nonzero += 1;
                let level = usize::from(e >> MODE_SHIFT);
                let count = &mut levels[level & 255];
                *count += 1;
                if *count > mode_count || (*count == mode_count && level < mode) {
                    (mode, mode_count) = (level, *count);
                }
            }
            inner.add(hsv(c));
        }
    }
    if nonzero > 0 {
        f[0] = i32::from(max_e);
        f[1] = ((mode as i32) << MODE_SHIFT) + (1 << (MODE_SHIFT - 1));
        f[2] = q16(u64::from(mode_count), u64::from(nonzero));
    }

    exact_and_geometry(maps, p, &mut f);

    // Colour spread and contrast against the ring.
    for ch in 0..3 {
        f[14 + ch] = inner.std(ch);
    }
    let g = ring_rect(r, maps.width, maps.height);
    let (gx, gw) = (g.x as usize, g.w as usize);
    let gs = sample_stride(gw, g.h as usize);
    // On the box's rows the samples left of the box are the row's first `bx − gx` pixels; the
    // first sample right of it is the first multiple of `gs` at or past the box's right edge.
    let left = bx - gx;
    let right = (bx + bw - gx).div_ceil(gs) * gs;
    let mut ring = ColourStats::new();
    for y in (g.y as usize..g.bottom() as usize).step_by(gs) {
        let Some(crow) = maps.rgb_row(y).and_then(|row| row.get(gx..gx + gw)) else {
            continue;
        };
        if (by..by + bh).contains(&y) {
            ring.add_row(crow.get(..left).unwrap_or(&[]), gs);
            ring.add_row(crow.get(right..).unwrap_or(&[]), gs);
        } else {
            ring.add_row(crow, gs);
        }
    }
    for ch in 0..3 {
        f[17 + ch] = cosine_distance(&inner.hist[ch], &ring.hist[ch]);
    }
    f
}

/// One feature vector per box into `out` (`out.len() ≥ boxes.len()`; extra entries are left
/// alone). Every box must be non-empty and inside the frame (`RectOutOfBounds` otherwise,
/// checked for all boxes before any is computed).
pub fn features(
    maps: &FeatureMaps<'_>,
    boxes: &[Proposal],
    out: &mut [[i32; PROPOSAL_FEATURES]],
) -> Result<(), Error> {
    if out.len() < boxes.len() {
        return Err(Error::BufferTooSmall {
            needed: boxes.len(),
            got: out.len(),
        });
    }
    if boxes
        .iter()
        .any(|b| b.rect().is_empty() || !b.rect().fits_in(maps.width, maps.height))
    {
        return Err(Error::RectOutOfBounds);
    }
    for (b, o) in boxes.iter().zip(out.iter_mut()) {
        *o = box_features(maps, b);
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    extern crate std;
    use super::*;
    use std::{vec, vec::Vec};

    fn run(
        rgb: &[[u8; 3]],
        edges: &[u16],
        w: usize,
        h: usize,
        boxes: &[Proposal],
    ) -> Vec<[i32; PROPOSAL_FEATURES]> {
        let mut scratch = vec![0u8; scratch_len(w, h)];
        let maps = prepare(
            ImageView::new(rgb, w, h).unwrap(),
            ImageView::new(edges, w, h).unwrap(),
            &mut scratch,
        )
        .unwrap();
        let mut out = vec![[0; PROPOSAL_FEATURES]; boxes.len()];
        features(&maps, boxes, &mut out).unwrap();
        out
    }

    fn prop(x: u32, y: u32, w: u32, h: u32, score: u32) -> Proposal {
        Proposal { x, y, w, h, score }
    }

    /// [`box_features`] written plainly: every sample column tested against the box, the
    /// mode by a scan of the histogram.
    fn box_features_plain(maps: &FeatureMaps<'_>, p: &Proposal) -> [i32; PROPOSAL_FEATURES] {
        let r = p.rect();
        let (bw, bh) = (r.w as usize, r.h as usize);
        let mut f = [0i32; PROPOSAL_FEATURES];

        // Sampled edge statistics and box colour.
        let s = sample_stride(bw, bh);
        let mut levels = [0u32; 256];
        let (mut max_e, mut nonzero) = (0u16, 0u32);
        let mut inner = ColourStats::new();
        for y in (r.y as usize..r.y as usize + bh).step_by(s) {
            let (Some(erow), Some(crow)) = (maps.edges.row(y), maps.rgb_row(y)) else {
                continue;
            };
            for x in (r.x as usize..r.x as usize + bw).step_by(s) {
                if let (Some(&e), Some(&c)) = (erow.get(x), crow.get(x)) {
                    if e > 0 {
                        max_e = max_e.max(e);
                        nonzero += 1;
                        if let Some(l) = levels.get_mut(usize::from(e >> MODE_SHIFT)) {
                            *l += 1;
                        }
                    }
                    inner.add(hsv(c));
                }
            }
        }
        if nonzero > 0 {
            let mut mode = 0usize;
            for (i, &c) in levels.iter().enumerate() {
                if c > levels[mode] {
                    mode = i;
                }
            }
            f[0] = i32::from(max_e);
            f[1] = ((mode as i32) << MODE_SHIFT) + (1 << (MODE_SHIFT - 1));
            f[2] = q16(u64::from(levels[mode]), u64::from(nonzero));
        }

        exact_and_geometry(maps, p, &mut f);

        // Colour spread and contrast against the ring.
        for ch in 0..3 {
            f[14 + ch] = inner.std(ch);
        }
        let g = ring_rect(r, maps.width, maps.height);
        let gs = sample_stride(g.w as usize, g.h as usize);
        let mut ring = ColourStats::new();
        for y in (g.y as usize..g.bottom() as usize).step_by(gs) {
            let Some(crow) = maps.rgb_row(y) else {
                continue;
            };
            let in_rows = (r.y as usize..r.bottom() as usize).contains(&y);
            for x in (g.x as usize..g.right() as usize).step_by(gs) {
                if in_rows && (r.x as usize..r.right() as usize).contains(&x) {
                    continue;
                }
                if let Some(&c) = crow.get(x) {
                    ring.add(hsv(c));
                }
            }
        }
        for ch in 0..3 {
            f[17 + ch] = cosine_distance(&inner.hist[ch], &ring.hist[ch]);
        }
        f
    }

    /// An 8x4 frame: edges written as ASCII art ('.' 0, digits d · 4096), grey left half,
    /// pure red right half.
    #[test]
    fn hand_built_frame_gives_hand_computed_features() {
        let art = ["..1.....", ".22.3...", "..2.....", "........"];
        let (w, h) = (8, 4);
        let edges: Vec<u16> = art
            .iter()
            .flat_map(|r| r.bytes())
            .map(|c| {
                if c == b'.' {
                    0
                } else {
                    u16::from(c - b'0') * 4096
                }
            })
            .collect();
        let rgb: Vec<[u8; 3]> = (0..w * h)
            .map(|i| {
                if i % w < 4 {
                    [100, 100, 100]
                } else {
                    [255, 0, 0]
                }
            })
            .collect();
        // The left 4x4 half: nonzero 4096, 8192 x3; score 1.5.
        let f = run(&rgb, &edges, w, h, &[prop(0, 0, 4, 4, 3 << 15)]);
        let f = f[0];
        assert_eq!(f[0], 8192, "max");
        assert_eq!(f[1], (32 << 8) + 128, "mode level 32");
        assert_eq!(f[2], 49152, "3 of 4 at the mode");
        // Central box (1, 1, 2, 2): 8192, 8192, 0, 8192 -> mean 6144; 3 of 4 nonzero.
        assert_eq!(f[3], 6144);
        assert_eq!(f[4], 49152);
        // Whole box: 4096 + 3·8192 = 28672 over 16 -> 1792; 4/16 nonzero.
        assert_eq!(f[5], 1792);
        assert_eq!(f[6], 16384);
        assert_eq!(f[7], 32768, "half the frame");
        assert_eq!(f[8], 65536, "square");
        assert_eq!(f[9], 3 << 15);
        assert_eq!(f[10], 16384, "centre x 2/8");
        assert_eq!(f[11], 32768, "centre y 2/4");
        assert_eq!(f[12], 32768);
        assert_eq!(f[13], 65536);
        // Uniform grey: no spread.
        assert_eq!(&f[14..17], &[0, 0, 0]);
        // Ring = (0, 0, 6, 4) minus box = the 2x4 red strip. Grey: H 0 (bin 0), S 0 (bin 0),
        // V 100/255 (bin 6). Red: H 0 (bin 0), S 1 (bin 15), V 1 (bin 15).
        assert_eq!(f[17], 0, "same H bin");
        assert_eq!(f[18], 65536, "disjoint S bins");
        assert_eq!(f[19], 65536, "disjoint V bins");

        // The whole frame: ring is empty -> distance 1; H std 0 (all hue 0); V std of
        // 16 x 100/255 and 16 x 1.
        let f = run(&rgb, &edges, w, h, &[prop(0, 0, 8, 4, 0)])[0];
        assert_eq!(f[0], 12288);
        assert_eq!(f[1], (32 << 8) + 128, "4096, 8192 x3, 12288: mode level 32");
        assert_eq!(&f[17..20], &[65536, 65536, 65536]);
        assert_eq!(f[14], 0);
        // S: 16 zeros, 16 ones; sample std = sqrt(32/(4·31)·... ) computed in f64.
        let s_std = ((16.0 * 0.25 * 2.0) / 31.0f64).sqrt();
        assert!(
            (f[15] as f64 / 65536.0 - s_std).abs() < 2.0 / 65536.0,
            "{}",
            f[15]
        );
    }

    /// Random frames (edges from a few levels, so modes tie often) and boxes of every size,
    /// strides above 1 included: [`box_features`] gives [`box_features_plain`]'s features.
    #[test]
    fn box_features_match_the_plain_version() {
        let mut seed = 0x9e37_79b9_u32;
        let mut next = move || {
            seed ^= seed << 13;
            seed ^= seed >> 17;
            seed ^= seed << 5;
            seed
        };
        for (w, h) in [(150usize, 90usize), (7, 300), (97, 61)] {
            let rgb: Vec<[u8; 3]> = (0..w * h)
                .map(|_| {
                    let v = next();
                    [v as u8, (v >> 8) as u8, (v >> 16) as u8]
                })
                .collect();
            let edges: Vec<u16> = (0..w * h)
                .map(|_| match next() % 4 {
                    0 => 0,
                    1 => 300,
                    2 => 9000,
                    _ => (next() >> 16) as u16,
                })
                .collect();
            let mut scratch = vec![0u8; scratch_len(w, h)];
            let maps = prepare(
                ImageView::new(&rgb, w, h).unwrap(),
                ImageView::new(&edges, w, h).unwrap(),
                &mut scratch,
            )
            .unwrap();
            let mut boxes = vec![prop(0, 0, w as u32, h as u32, 3), prop(0, 0, 1, 1, 0)];
            for _ in 0..400 {
                let bw = 1 + next() % w as u32;
                let bh = 1 + next() % h as u32;
                let x = next() % (w as u32 - bw + 1);
                let y = next() % (h as u32 - bh + 1);
                boxes.push(prop(x, y, bw, bh, next()));
            }
            for b in &boxes {
                assert_eq!(
                    box_features(&maps, b),
                    box_features_plain(&maps, b),
                    "{b:?}"
                );
            }
        }
    }

    #[test]
    fn mode_takes_the_smallest_level_on_ties() {
        let (w, h) = (4, 1);
        let edges = [300u16, 9000, 300, 9000];
        let rgb = vec![[0u8; 3]; 4];
        let f = run(&rgb, &edges, w, h, &[prop(0, 0, 4, 1, 0)])[0];
        assert_eq!(
            f[1], 384,
            "level 1 (300 >> 8) ties with level 35: smaller wins"
        );
        assert_eq!(f[2], 32768);
        assert_eq!(f[0], 9000);
    }

    #[test]
    fn hue_bins_follow_the_degree_boundaries() {
        // Pure colours: red 0°, yellow 60°, green 120°, cyan 180°, blue 240°, magenta 300°.
        let cases = [
            ([255, 0, 0], 0),
            ([255, 255, 0], 4),
            ([0, 255, 0], 6),
            ([0, 255, 255], 8),
            ([0, 0, 255], 10),
            ([255, 0, 255], 13),
        ];
        for (c, bin) in cases {
            assert_eq!(hsv(c).h_bin, bin, "{c:?}");
        }
        // 15° exactly is bin 1: r = 255, g = 63.75 is not integral; take r 240, g 60, b 0
        // (60/240 of a sextant = 15°).
        assert_eq!(hsv([240, 60, 0]).h_bin, 1);
        assert_eq!(hsv([240, 59, 0]).h_bin, 0);
        // 350° (in [345, 361)) merges into bin 0.
        let p = hsv([240, 0, 40]);
        assert_eq!(p.h_bin, 0);
        assert_eq!(hsv([255, 255, 255]).s, 0);
        assert_eq!(hsv([255, 255, 255]).v, 65536);
        assert_eq!(hsv([255, 255, 255]).v_bin, 15);
    }

    /// HSV straight from the definitions: 64-bit ratios, the bin by a search for the first
    /// degree boundary above `H`.
    fn hsv_by_definition(p: [u8; 3]) -> Hsv {
        let [r, g, b] = p.map(u64::from);
        let (max, min) = (r.max(g).max(b), r.min(g).min(b));
        let delta = max - min;
        let num = match () {
            _ if delta == 0 => 0,
            _ if max == r && g >= b => g - b,
            _ if max == r => 6 * delta - (b - g),
            _ if max == g => 2 * delta + b - r,
            _ => 4 * delta + r - g,
        };
        let den = (6 * delta).max(1);
        let h_bin = H_BIN_EDGES
            .iter()
            .skip(1)
            .position(|&hi| num * 360 < u64::from(hi) * den)
            .map_or(0, |i| (i % HSV_BINS) as u8);
        let round = |n: u64, d: u64| (n + d / 2) / d;
        Hsv {
            h: round(num << 16, den).min(65535) as u32,
            s: if max == 0 {
                0
            } else {
                round(delta << 16, max) as u32
            },
            v: round(max << 16, 255) as u32,
            h_bin,
            s_bin: (16 * delta).checked_div(max).map_or(0, |b| b.min(15) as u8),
            v_bin: ((16 * max) / 255).min(15) as u8,
        }
    }

    #[test]
    fn hsv_matches_its_definition_on_every_colour() {
        for c in 0u32..1 << 24 {
            let p = [(c >> 16) as u8, (c >> 8) as u8, c as u8];
            let got = hsv(p);
            assert_eq!(got, hsv_by_definition(p), "{p:?}");
        }
    }

    #[test]
    fn stride_bounds_the_samples() {
        assert_eq!(sample_stride(45, 45), 1);
        assert_eq!(sample_stride(46, 45), 2);
        for (w, h) in [(1, 1), (938, 293), (2048, 1024), (1, 5000), (3, 7)] {
            let s = sample_stride(w, h);
            assert!(w.div_ceil(s) * h.div_ceil(s) <= MAX_SAMPLES);
            assert!(s == 1 || w.div_ceil(s - 1) * h.div_ceil(s - 1) > MAX_SAMPLES);
        }
    }

    /// With edges zero outside a support rectangle, the integral image over the support gives
    /// every feature of the full-frame one, for boxes inside, across and outside the support;
    /// a nonzero edge outside the support is refused.
    #[test]
    fn integral_over_the_support_gives_the_same_features() {
        let (w, h) = (61, 37);
        let support = Rect::new(9, 5, 40, 23);
        let mut seed = 0x1234_5678_u32;
        let mut next = move || {
            seed ^= seed << 13;
            seed ^= seed >> 17;
            seed ^= seed << 5;
            seed
        };
        let rgb: Vec<[u8; 3]> = (0..w * h)
            .map(|_| {
                let v = next();
                [v as u8, (v >> 8) as u8, (v >> 16) as u8]
            })
            .collect();
        let mut edges: Vec<u16> = (0..w * h)
            .map(|i| {
                let (x, y) = ((i % w) as u32, (i / w) as u32);
                let inside = x >= support.x
                    && x < support.x + support.w
                    && y >= support.y
                    && y < support.y + support.h;
                if inside && next() % 3 == 0 {
                    (next() >> 16) as u16 | 1
                } else {
                    0
                }
            })
            .collect();
        let mut boxes = vec![
            prop(0, 0, w as u32, h as u32, 5),
            prop(support.x, support.y, support.w, support.h, 7),
            prop(0, 0, 9, 5, 1),
            prop(50, 30, 11, 7, 2),
        ];
        for _ in 0..300 {
            let (bw, bh) = (1 + next() % 40, 1 + next() % 30);
            let (x, y) = (next() % (w as u32 - bw + 1), next() % (h as u32 - bh + 1));
            boxes.push(prop(x, y, bw, bh, next() % 70_000));
        }
        let want = run(&rgb, &edges, w, h, &boxes);
        let (rv, ev) = (
            ImageView::new(&rgb, w, h).unwrap(),
            ImageView::new(&edges, w, h).unwrap(),
        );
        let mut scratch = vec![0u8; scratch_len_within(w, h, support)];
        assert!(scratch.len() < scratch_len(w, h));
        let maps = prepare_within(rv, ev, support, &mut scratch).unwrap();
        let mut got = vec![[0; PROPOSAL_FEATURES]; boxes.len()];
        features(&maps, &boxes, &mut got).unwrap();
        assert_eq!(got, want);
        // A nonzero edge just left of, then just below, the support.
        for at in [support.y as usize * w + support.x as usize - 1, 28 * w + 20] {
            edges[at] = 9;
            let ev = ImageView::new(&edges, w, h).unwrap();
            let mut scratch = vec![0u8; scratch_len_within(w, h, support)];
            assert_eq!(
                prepare_within(rv, ev, support, &mut scratch).err(),
                Some(Error::ParameterOutOfRange)
            );
            edges[at] = 0;
        }
        let outside = Rect::new(30, 20, 40, 20);
        let ev = ImageView::new(&edges, w, h).unwrap();
        let mut scratch = vec![0u8; scratch_len_within(w, h, outside)];
        assert!(prepare_within(rv, ev, outside, &mut scratch).is_err());
    }

    #[test]
    fn bad_inputs_are_errors() {
        let rgb = vec![[0u8; 3]; 12];
        let edges = vec![0u16; 12];
        let mut scratch = vec![0u8; scratch_len(4, 3)];
        let e = prepare(
            ImageView::new(&rgb, 4, 3).unwrap(),
            ImageView::new(&edges, 3, 4).unwrap(),
            &mut scratch,
        )
        .unwrap_err();
        assert!(matches!(e, Error::SizeMismatch { .. }));
        // One entry short of the integral image, wherever the buffer starts.
        let mut small = vec![0u8; 5 * 4 * 8 - 1];
        assert!(prepare(
            ImageView::new(&rgb, 4, 3).unwrap(),
            ImageView::new(&edges, 4, 3).unwrap(),
            &mut small,
        )
        .is_err());
        let maps = prepare(
            ImageView::new(&rgb, 4, 3).unwrap(),
            ImageView::new(&edges, 4, 3).unwrap(),
            &mut scratch,
        )
        .unwrap();
        let mut out = [[0; PROPOSAL_FEATURES]; 2];
        for b in [
            prop(1, 0, 4, 1, 0),
            prop(0, 0, 0, 1, 0),
            prop(u32::MAX, 0, 2, 2, 0),
        ] {
            assert_eq!(features(&maps, &[b], &mut out), Err(Error::RectOutOfBounds));
        }
        assert!(matches!(
            features(&maps, &[prop(0, 0, 1, 1, 0); 3], &mut out),
            Err(Error::BufferTooSmall { .. })
        ));
    }
}
