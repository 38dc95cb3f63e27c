//! Sticky superpixels driven by an edge map (spec §3, the "iterative optimisation" of the SED
//! toolbox).
//!
//! Takes a layer's working image (`[u8; 3]` RGB) and its edge map (u16 Q0.16, same size) and
//! gives a label map (`u16`, one label per pixel, values `0..n`, every region 4-connected) and
//! the region count `n` (at most 65535).
//!
//! # Method
//!
//! 1. Half resolution: RGB and edges are averaged over 2x2 blocks (partial blocks at an odd
//!    border average the pixels present). The labels start as a regular grid of about `k`
//!    cells, not one superpixel per pixel as the spec's wording says: from single pixels a
//!    sweep moves a boundary by at most one pixel, so 8 sweeps cannot grow regions of the
//!    ~300 half-resolution pixels that `k` = 1024 needs on a 1900x620 layer, and one label
//!    per pixel would not fit u16 labels either. (That the toolbox also starts from a grid is
//!    our reading, unverified.) This is reasoning, not a measured run of the per-pixel start.
//! 2. Up to `sweeps_half` sticky sweeps with weights σ_s/4 and 4σ_x, then the labels are
//!    upsampled x2 (nearest) and up to `sweeps_full` sweeps run at full resolution.
//! 3. One sweep visits the pixels in raster order and skips those whose in-image 4-neighbours
//!    all share its label. For every candidate label `t` (the pixel's own first, then its
//!    neighbours' labels in the order up, left, right, down) it evaluates
//!    `cost = σ_x·|μ_xy(t) − p|² + σ_c·|μ_rgb(t) − I(p)|² − σ_e·e_t + σ_s/n_t`, with
//!    `e_t` the smallest edge value over the 4-neighbours not labelled `t` (1 when there is
//!    none: joining `t` then makes no boundary). The strict arg-min wins (ties keep the
//!    earlier candidate, so a pixel stays unless another label is strictly cheaper); a move
//!    updates both regions' sums and cached means at once (Gauss-Seidel). A sweep without a
//!    move ends the level.
//! 4. Relabel 4-connected components in raster order. A component smaller than `min_area`
//!    pixels, and any component past the 65535th, joins the region of the pixel left of (or,
//!    in column 0, above) its raster-first pixel, which keeps that region connected.
//!
//! # Fixed point
//!
//! Costs are `i64` in units of 2^-40 (σ values are the spec's, for positions in pixels, RGB in
//! [0, 1] and edges in [0, 1]). Positions and means are Q.4 pixels (1/16 px), colours and
//! colour means Q8.4 (1/16 of a u8 step), edges Q0.16. Weights per unit:
//!
//! - spatial `w_xy = α·2^16/10^4` per (1/16 px)² (= σ_x·2^40/256), x4 at half resolution;
//! - colour `w_c = (1−α)(1−β)·256/4080²` per (1/16 u8)², summed over R, G, B;
//! - edge `w_e = (1−α)β·2^24` per Q0.16 step (= σ_e·2^40/2^16);
//! - size `S = k·α·2^24/10^4` (= σ_s·2^40), S/4 at half resolution, divided by `n_t`,
//!
//! with α, β and 1 − α, 1 − β as Q0.16 integers, so every weight is an exact integer
//! expression rounded once. Region sums are `u64`. Frames are limited to 4096 x 4096: then a
//! squared distance is below 2^41, each term below 2^61 and a cost (four terms, one negative)
//! cannot overflow; for 2048 x 1024 each term is below 2^51.
//!
//! The stage is deterministic (fixed raster order, integer arithmetic) and allocation-free:
//! [`scratch_len`] bytes of caller memory hold the half-resolution planes, the region table,
//! a flood-fill queue and visit marks (about 8 bytes per pixel).

use crate::arena::{bytes_for, Arena};
use crate::{Error, ImageView};
use bytemuck::{Pod, Zeroable};

/// Largest width or height [`segment`] accepts (keeps every cost sum inside `i64`).
pub const MAX_SIDE: usize = 4096;

/// Largest region count (labels are `u16`, `0..n`).
pub const MAX_REGIONS: usize = 65535;

/// Parameters of the sticky superpixels (spec §3).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SuperpixelConfig {
    /// Target region count `k`; 1024, the release's value.
    pub k: u16,
    /// α, u16 Q0.16: weight of the spatial and size terms against edge and colour; 0.5
    /// (32768), the toolbox default.
    pub alpha: u16,
    /// β, u16 Q0.16: share of the edge term in the non-spatial part; 0.9 (58982), the toolbox
    /// default.
    pub beta: u16,
    /// Most sweeps at half resolution; 8, the toolbox's (2 x nIter).
    pub sweeps_half: u8,
    /// Most sweeps at full resolution; 4, the toolbox's nIter.
    pub sweeps_full: u8,
    /// Components of fewer pixels join a neighbour at relabelling; 4, because shorter
    /// fragments give atomic edges too short to score (our choice, not the toolbox's).
    pub min_area: u16,
}

impl Default for SuperpixelConfig {
    fn default() -> Self {
        Self {
            k: 1024,
            alpha: 32768,
            beta: 58982,
            sweeps_half: 8,
            sweeps_full: 4,
            min_area: 4,
        }
    }
}

/// Integer cost weights of one resolution level, in units of 2^-40 (see the module doc).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Weights {
    /// Per (1/16 px)² of squared distance to the region's mean position.
    pub xy: i64,
    /// Per (1/16 u8 step)² of squared colour distance (R, G, B summed).
    pub c: i64,
    /// Per Q0.16 step of `e_t`.
    pub e: i64,
    /// Numerator of the size term (divided by the region's pixel count).
    pub s: i64,
}

impl Weights {
    /// Full-resolution weights of `config`.
    pub fn full(config: &SuperpixelConfig) -> Self {
        let a = i64::from(config.alpha);
        let b = i64::from(config.beta);
        let (na, nb) = (65536 - a, 65536 - b);
        let div = |num: i64, den: i64| (num + den / 2) / den;
        Self {
            xy: div(a << 16, 10_000),
            c: div(na * nb * 256, 4080 * 4080),
            e: div(na * b, 256),
            s: div((i64::from(config.k) * a) << 24, 10_000),
        }
    }

    /// Half-resolution weights: 4σ_x and σ_s/4 (positions and counts are in half-resolution
    /// pixels).
    pub fn half(config: &SuperpixelConfig) -> Self {
        let f = Self::full(config);
        Self {
            xy: f.xy * 4,
            s: (f.s + 2) / 4,
            ..f
        }
    }
}

/// Running sums and cached means of one region.
#[derive(Clone, Copy, Debug, Default, Pod, Zeroable)]
#[repr(C)]
struct Region {
    /// Σx, Σy in pixels of the level.
    sx: u64,
    sy: u64,
    /// Σ colour, Q8.4.
    sc: [u64; 3],
    /// Pixel count.
    n: u64,
    /// `Weights::s / n` (0 when empty).
    size_cost: i64,
    /// Mean position, Q.4.
    mx: i32,
    my: i32,
    /// Mean colour, Q8.4.
    mc: [i32; 3],
    _pad: i32,
}

impl Region {
    fn add(&mut self, x: usize, y: usize, c: [i32; 3], sign: bool) {
        let (x, y) = (x as u64, y as u64);
        let c = c.map(|v| v as u64);
        if sign {
            self.sx += x;
            self.sy += y;
            self.n += 1;
            for (s, v) in self.sc.iter_mut().zip(c) {
                *s += v;
            }
        } else {
            self.sx = self.sx.saturating_sub(x);
            self.sy = self.sy.saturating_sub(y);
            self.n = self.n.saturating_sub(1);
            for (s, v) in self.sc.iter_mut().zip(c) {
                *s = s.saturating_sub(v);
            }
        }
    }

    fn refresh(&mut self, w: &Weights) {
        let n = self.n;
        if n == 0 {
            self.size_cost = 0;
            return;
        }
        // The same quotient in u32 when both operands fit (the usual case), u64 otherwise.
        let mean = |s: u64| {
            let v = s + n / 2;
            if (v | n) <= u64::from(u32::MAX) {
                (v as u32 / n as u32) as i32
            } else {
                (v / n) as i32
            }
        };
        self.mx = mean(self.sx * 16);
        self.my = mean(self.sy * 16);
        self.mc = self.sc.map(mean);
        self.size_cost = w.s / n as i64;
    }
}

/// A pixel colour as Q8.4 (1/16 of a u8 step).
trait Colour: Copy {
    fn q4(self) -> [i32; 3];
}

impl Colour for [u8; 3] {
    #[inline(always)]
    fn q4(self) -> [i32; 3] {
        self.map(|v| i32::from(v) << 4)
    }
}

impl Colour for [u16; 3] {
    #[inline(always)]
    fn q4(self) -> [i32; 3] {
        self.map(i32::from)
    }
}

/// Grid cells across and down for a `w` x `h` level and target `k` (at least 1 each, product
/// at most [`MAX_REGIONS`] and at most `w·h`).
pub fn grid_dims(k: u16, w: usize, h: usize) -> (usize, usize) {
    let k = u64::from(k.max(1));
    let (wu, hu) = (w as u64, h as u64);
    // Cell side in Q.8 pixels.
    let side = isqrt(((wu * hu) << 16) / k).max(1);
    let round = |len: u64| ((len * 256 + side / 2) / side).clamp(1, len.max(1));
    let (nx, mut ny) = (round(wu) as usize, round(hu) as usize);
    while nx * ny > MAX_REGIONS && ny > 1 {
        ny -= 1;
    }
    (nx, ny)
}

/// The integer square root (largest `r` with `r² ≤ v`).
fn isqrt(v: u64) -> u64 {
    let mut r = 0u64;
    let mut bit = 1u64 << 62;
    let mut v = v;
    while bit > v {
        bit >>= 2;
    }
    while bit != 0 {
        if v >= r + bit {
            v -= r + bit;
            r = (r >> 1) + bit;
        } else {
            r >>= 1;
        }
        bit >>= 2;
    }
    r
}

fn half_dims(width: usize, height: usize) -> (usize, usize) {
    (width.div_ceil(2), height.div_ceil(2))
}

/// Bytes of scratch [`segment`] needs for a `width` x `height` frame.
pub fn scratch_len(config: &SuperpixelConfig, width: usize, height: usize) -> usize {
    let (hw, hh) = half_dims(width, height);
    let (nx, ny) = grid_dims(config.k, hw, hh);
    let hn = hw * hh;
    let n = width * height;
    bytes_for::<u16>(hn)
        + bytes_for::<[u16; 3]>(hn)
        + bytes_for::<u16>(hn)
        + bytes_for::<Region>(nx * ny)
        + (bytes_for::<u32>(n) + bytes_for::<u8>(n))
            .max(bytes_for::<u64>(mark_words(width, height)))
}

/// Words of the boundary marks of a `w` x `h` level (one bit per pixel, rows word-aligned).
const fn mark_words(w: usize, h: usize) -> usize {
    w.div_ceil(64) * h
}

/// Segments `rgb` into sticky superpixels guided by `edges`.
///
/// `rgb`: the layer's working image; `edges`: u16 Q0.16 edge map of the same size; `scratch`:
/// at least [`scratch_len`] bytes; `labels` (out): `w·h` labels, row-major without padding,
/// values `0..n`, every region 4-connected. Returns `n` (≤ 65535).
///
/// Errors: `SizeMismatch` when the two views differ in size, `ParameterOutOfRange` for a side
/// above [`MAX_SIDE`] or `k == 0`, `BufferTooSmall` for a short `labels` or `scratch`.
pub fn segment(
    config: &SuperpixelConfig,
    rgb: ImageView<'_, [u8; 3]>,
    edges: ImageView<'_, u16>,
    scratch: &mut [u8],
    labels: &mut [u16],
) -> Result<usize, Error> {
    let (w, h) = (rgb.width(), rgb.height());
    if (edges.width(), edges.height()) != (w, h) {
        return Err(Error::SizeMismatch {
            expected: (w, h),
            got: (edges.width(), edges.height()),
        });
    }
    if w > MAX_SIDE || h > MAX_SIDE || config.k == 0 {
        return Err(Error::ParameterOutOfRange);
    }
    let n = w * h;
    if labels.len() < n {
        return Err(Error::BufferTooSmall {
            needed: n,
            got: labels.len(),
        });
    }
    let labels = &mut labels[..n];
    let needed = scratch_len(config, w, h);
    if scratch.len() < needed {
        return Err(Error::BufferTooSmall {
            needed,
            got: scratch.len(),
        });
    }
    let (hw, hh) = half_dims(w, h);
    let hn = hw * hh;
    let (nx, ny) = grid_dims(config.k, hw, hh);
    let mut arena = Arena::new(scratch);
    let hlab: &mut [u16] = arena.take(hn)?;
    let hrgb: &mut [[u16; 3]] = arena.take(hn)?;
    let hedge: &mut [u16] = arena.take(hn)?;
    let regions: &mut [Region] = arena.take(nx * ny)?;
    // The sweeps' boundary marks, then the relabelling's queue and visit marks.
    let work = arena.rest();
    let marks: &mut [u64] = Arena::new(&mut *work).take(mark_words(w, h))?;

    downsample(rgb, edges, hw, hh, hrgb, hedge)?;
    for y in 0..hh {
        let cy = y * ny / hh;
        for (x, l) in hlab[y * hw..(y + 1) * hw].iter_mut().enumerate() {
            *l = (cy * nx + x * nx / hw) as u16;
        }
    }
    let hw_ = Weights::half(config);
    let hrgb_v = ImageView::new(&*hrgb, hw, hh)?;
    let hedge_v = ImageView::new(&*hedge, hw, hh)?;
    init_regions(regions, hlab, hrgb_v, hw, hh, &hw_)?;
    sweeps::<_, true>(
        regions,
        hlab,
        hrgb_v,
        hedge_v,
        &hw_,
        config.sweeps_half,
        marks,
    )?;

    // Nearest upsampling: every half-resolution label twice along a row, every row twice.
    for (y, row) in labels.chunks_exact_mut(w).enumerate() {
        let Some(src) = hlab.get((y / 2) * hw..(y / 2 + 1) * hw) else {
            return Err(Error::EmptyImage);
        };
        for (pair, &l) in row.chunks_exact_mut(2).zip(src) {
            if let [a, b] = pair {
                (*a, *b) = (l, l);
            }
        }
        if w % 2 == 1 {
            if let (Some(last), Some(&l)) = (row.last_mut(), src.last()) {
                *last = l;
            }
        }
    }
    let fw = Weights::full(config);
    init_regions(regions, labels, rgb, w, h, &fw)?;
    sweeps::<_, true>(regions, labels, rgb, edges, &fw, config.sweeps_full, marks)?;
    let mut arena = Arena::new(work);
    let queue: &mut [u32] = arena.take(n)?;
    let seen: &mut [u8] = arena.take(n)?;
    Ok(relabel(
        labels,
        w,
        h,
        usize::from(config.min_area),
        queue,
        seen,
    ))
}

/// 2x2 block means: colour as Q8.4, edges as Q0.16 (rounded).
fn downsample(
    rgb: ImageView<'_, [u8; 3]>,
    edges: ImageView<'_, u16>,
    hw: usize,
    hh: usize,
    hrgb: &mut [[u16; 3]],
    hedge: &mut [u16],
) -> Result<(), Error> {
    let h = rgb.height();
    for hy in 0..hh {
        let (y0, y1) = (2 * hy, (2 * hy + 1).min(h - 1));
        let (Some(c0), Some(c1), Some(e0), Some(e1)) =
            (rgb.row(y0), rgb.row(y1), edges.row(y0), edges.row(y1))
        else {
            return Err(Error::EmptyImage);
        };
        let (Some(oc), Some(oe)) = (
            hrgb.get_mut(hy * hw..(hy + 1) * hw),
            hedge.get_mut(hy * hw..(hy + 1) * hw),
        ) else {
            return Err(Error::EmptyImage);
        };
        let rows_n: u32 = if y1 > y0 { 2 } else { 1 };
        let w = c0.len();
        // Whole 2x2 blocks: with 4 pixels, (16·Σc + 2) / 4 is exactly 4·Σc and the edge
        // mean (Σe + 2) / 4 a shift.
        let pairs = if rows_n == 2 { w / 2 } else { 0 };
        let blocks = oc
            .iter_mut()
            .zip(oe.iter_mut())
            .zip(c0.chunks_exact(2).zip(c1.chunks_exact(2)))
            .zip(e0.chunks_exact(2).zip(e1.chunks_exact(2)))
            .take(pairs);
        for (((o, oe), (a, b)), (ea, eb)) in blocks {
            if let ([a0, a1], [b0, b1], [ea0, ea1], [eb0, eb1]) = (a, b, ea, eb) {
                *o = core::array::from_fn(|k| {
                    (u16::from(a0[k]) + u16::from(a1[k]) + u16::from(b0[k]) + u16::from(b1[k])) << 2
                });
                let es = u32::from(*ea0) + u32::from(*ea1) + u32::from(*eb0) + u32::from(*eb1);
                *oe = ((es + 2) >> 2) as u16;
            }
        }
        for hx in pairs..hw {
            let (x0, x1) = (2 * hx, (2 * hx + 1).min(w - 1));
            let cols_n: u32 = if x1 > x0 { 2 } else { 1 };
            let cnt = rows_n * cols_n;
            let mut cs = [0u32; 3];
            let mut es = 0u32;
            let xs = [x0, x1];
            let ys = [(c0, e0), (c1, e1)];
            for &(cr, er) in &ys[..rows_n as usize] {
                for &x in &xs[..cols_n as usize] {
                    let (Some(c), Some(e)) = (cr.get(x), er.get(x)) else {
                        return Err(Error::EmptyImage);
                    };
                    for (s, &v) in cs.iter_mut().zip(c) {
                        *s += u32::from(v);
                    }
                    es += u32::from(*e);
                }
            }
            let (Some(o), Some(oe)) = (oc.get_mut(hx), oe.get_mut(hx)) else {
                return Err(Error::EmptyImage);
            };
            *o = cs.map(|s| ((s * 16 + cnt / 2) / cnt) as u16);
            *oe = ((es + cnt / 2) / cnt) as u16;
        }
    }
    Ok(())
}

/// Region sums and means from scratch for the current labels.
fn init_regions<C: Colour>(
    regions: &mut [Region],
    lab: &[u16],
    rgb: ImageView<'_, C>,
    w: usize,
    h: usize,
    weights: &Weights,
) -> Result<(), Error> {
    regions.fill(Region::default());
    // Run by run of equal labels along each row: a run's sums are added at once (Σx of the
    // columns `start..end` in closed form), the same integer sums as pixel by pixel.
    let mut flush = |l: u16, start: usize, end: usize, y: usize, sc: [u64; 3]| {
        if let Some(r) = regions.get_mut(usize::from(l)) {
            let len = (end - start) as u64;
            r.sx += (start + end - 1) as u64 * len / 2;
            r.sy += y as u64 * len;
            r.n += len;
            for (s, v) in r.sc.iter_mut().zip(sc) {
                *s += v;
            }
        }
    };
    for y in 0..h {
        let (Some(row), Some(lrow)) = (rgb.row(y), lab.get(y * w..(y + 1) * w)) else {
            return Err(Error::EmptyImage);
        };
        let Some(&first) = lrow.first() else {
            continue;
        };
        let (mut run, mut start, mut sc) = (first, 0, [0u64; 3]);
        for (x, (&l, &c)) in lrow.iter().zip(row).enumerate() {
            if l != run {
                flush(run, start, x, y, sc);
                (run, start, sc) = (l, x, [0; 3]);
            }
            for (s, v) in sc.iter_mut().zip(c.q4()) {
                *s += v as u64;
            }
        }
        flush(run, start, lrow.len(), y, sc);
    }
    for r in regions.iter_mut() {
        r.refresh(weights);
    }
    Ok(())
}

/// True when pixel `i` = (x, y) of a `w` x `h` label map has an in-image 4-neighbour with
/// another label (a pixel a sweep must evaluate; every other pixel keeps its label).
fn on_boundary(lab: &[u16], w: usize, h: usize, x: usize, y: usize) -> bool {
    let i = y * w + x;
    let s = lab.get(i).copied();
    let differs = |j: usize| lab.get(j).copied() != s;
    (y > 0 && differs(i - w))
        || (x > 0 && differs(i - 1))
        || (x + 1 < w && differs(i + 1))
        || (y + 1 < h && differs(i + w))
}

/// Sets or clears the boundary mark of (x, y) in `marks` (`words` per row).
fn set_mark(marks: &mut [u64], words: usize, x: usize, y: usize, on: bool) {
    if let Some(m) = marks.get_mut(y * words + x / 64) {
        let bit = 1u64 << (x % 64);
        if on {
            *m |= bit;
        } else {
            *m &= !bit;
        }
    }
}

/// Boundary marks of every pixel of a `w` x `h` label map (`words` per row), row by row: a
/// pixel is marked when an in-image 4-neighbour has another label ([`on_boundary`]).
fn mark_all(lab: &[u16], w: usize, h: usize, words: usize, marks: &mut [u64]) {
    if w == 0 {
        return;
    }
    for (y, mrow) in marks.chunks_exact_mut(words).take(h).enumerate() {
        let Some(row) = lab.get(y * w..(y + 1) * w) else {
            return;
        };
        // A missing row above or below stands in as the row itself, which never differs.
        let up = y
            .checked_sub(1)
            .and_then(|u| lab.get(u * w..(u + 1) * w))
            .unwrap_or(row);
        let dn = lab.get((y + 1) * w..(y + 2) * w).unwrap_or(row);
        // Per word of 64 columns: `v` has the pixels differing from the one above or below,
        // `hd` those differing from their right neighbour, which marks both of the pair
        // (bit 63 of a word's `hd` marks column 0 of the next word).
        let mut carry = 0u64;
        for (k, m) in mrow.iter_mut().enumerate() {
            let (x0, x1) = (k * 64, ((k + 1) * 64).min(w));
            let (Some(seg), Some(su), Some(sd), Some(right)) = (
                row.get(x0..x1),
                up.get(x0..x1),
                dn.get(x0..x1),
                row.get(x0 + 1..(x1 + 1).min(w)),
            ) else {
                return;
            };
            let v = differ_bits(seg, su) | differ_bits(seg, sd);
            let hd = differ_bits(seg, right);
            *m = v | hd | (hd << 1) | carry;
            carry = hd >> 63;
        }
    }
}

/// Bit `j` set where `a[j] != b[j]`, over the first 64 columns both slices have.
fn differ_bits(a: &[u16], b: &[u16]) -> u64 {
    if let (Ok(a), Ok(b)) = (<&[u16; 64]>::try_from(a), <&[u16; 64]>::try_from(b)) {
        // A whole word: the compares as bytes (wide compares), then each 8 bytes of 0 or 1
        // gathered into 8 bits by one multiplication (byte j lands in bit 56 + j).
        let mut t = [0u8; 64];
        for ((t, x), y) in t.iter_mut().zip(a).zip(b) {
            *t = u8::from(x != y);
        }
        let mut m = 0u64;
        for (k, c) in t.chunks_exact(8).enumerate() {
            let mut q = [0u8; 8];
            q.copy_from_slice(c);
            m |= (u64::from_le_bytes(q).wrapping_mul(0x0102_0408_1020_4080) >> 56) << (8 * k);
        }
        return m;
    }
    let mut m = 0u64;
    for (j, (x, y)) in a.iter().zip(b).enumerate().take(64) {
        m |= u64::from(x != y) << j;
    }
    m
}

/// The rows of one sweep row `y`: colours, edges of the row and of the rows above and below
/// (empty outside the image).
struct Rows<'a, C> {
    y: usize,
    /// Whether rows `y - 1` and `y + 1` both exist.
    inner: bool,
    colour: &'a [C],
    edge: &'a [u16],
    edge_up: &'a [u16],
    edge_down: &'a [u16],
}

/// The state one sweep works on: region table, labels and boundary marks of a `w` x `h`
/// level.
struct Sweep<'a> {
    regions: &'a mut [Region],
    lab: &'a mut [u16],
    marks: &'a mut [u64],
    w: usize,
    h: usize,
    words: usize,
    weights: &'a Weights,
}

impl Sweep<'_> {
    /// Evaluates pixel (x, `rows.y`) and moves it to the cheapest candidate label; true on a
    /// move.
    #[inline(always)]
    fn visit<C: Colour, const MARKED: bool>(&mut self, rows: &Rows<'_, C>, x: usize) -> bool {
        let (w, h, y) = (self.w, self.h, rows.y);
        let i = y * w + x;
        if rows.inner && x > 0 && x + 1 < w {
            // Away from the border every neighbour exists.
            let (Some(&u), Some(&[l, s, r]), Some(&d)) = (
                self.lab.get(i - w),
                self.lab.get(i - 1..i + 2),
                self.lab.get(i + w),
            ) else {
                return false;
            };
            let (Some(&eu), Some(&[el, _, er]), Some(&ed)) = (
                rows.edge_up.get(x),
                rows.edge.get(x - 1..x + 2),
                rows.edge_down.get(x),
            ) else {
                return false;
            };
            return self.evaluate::<C, MARKED>(
                rows,
                x,
                i,
                s,
                [u, l, r, d],
                [eu, el, er, ed],
                [true; 4],
            );
        }
        let Some(&s) = self.lab.get(i) else {
            return false;
        };
        // Neighbours up, left, right, down: whether they exist, their labels (this pixel's
        // own outside the image) and edge values (u16::MAX outside the image, which leaves
        // every minimum below unchanged).
        let nv = [y > 0, x > 0, x + 1 < w, y + 1 < h];
        let at = |ok: bool, j: usize| if ok { self.lab.get(j).copied() } else { None };
        let nl = [
            at(nv[0], i.wrapping_sub(w)).unwrap_or(s),
            at(nv[1], i.wrapping_sub(1)).unwrap_or(s),
            at(nv[2], i + 1).unwrap_or(s),
            at(nv[3], i + w).unwrap_or(s),
        ];
        let ne = [
            rows.edge_up.get(x).copied().unwrap_or(u16::MAX),
            if nv[1] {
                rows.edge.get(x - 1).copied().unwrap_or(u16::MAX)
            } else {
                u16::MAX
            },
            rows.edge.get(x + 1).copied().unwrap_or(u16::MAX),
            rows.edge_down.get(x).copied().unwrap_or(u16::MAX),
        ];
        self.evaluate::<C, MARKED>(rows, x, i, s, nl, ne, nv)
    }

    /// The cost comparison and move of pixel `i` = (x, `rows.y`) of label `s`, given its
    /// neighbours' existence `nv`, labels `nl` and edge values `ne` (as [`Sweep::visit`]
    /// gathers them); true on a move.
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    fn evaluate<C: Colour, const MARKED: bool>(
        &mut self,
        rows: &Rows<'_, C>,
        x: usize,
        i: usize,
        s: u16,
        nl: [u16; 4],
        ne: [u16; 4],
        nv: [bool; 4],
    ) -> bool {
        let y = rows.y;
        // A pixel whose neighbours all share its label has no other candidate and stays;
        // the plain sweep skips it here, a marked one never visits it (element by element:
        // comparing the array as a whole reads the four labels back as one word right after
        // storing them one by one, which stalls).
        if !MARKED && nl[0] == s && nl[1] == s && nl[2] == s && nl[3] == s {
            return false;
        }
        let Some(c) = rows.colour.get(x).map(|&c| c.q4()) else {
            return false;
        };
        let (px, py) = ((x as i32) << 4, (y as i32) << 4);
        let (regions, weights) = (&*self.regions, self.weights);
        let cost = |t: u16| -> i64 {
            let Some(r) = regions.get(usize::from(t)) else {
                return i64::MAX;
            };
            // e_t: the smallest edge value over the neighbours not labelled t.
            let mut e = u16::MAX;
            for k in 0..4 {
                let v = if nl[k] != t { ne[k] } else { u16::MAX };
                e = e.min(v);
            }
            let (dx, dy) = (i64::from(r.mx - px), i64::from(r.my - py));
            // Means and colours are at most 4080, so the three squares sum below 2^26.
            let dc: i32 = (0..3)
                .map(|k| {
                    let d = r.mc[k] - c[k];
                    d * d
                })
                .sum();
            weights.xy * (dx * dx + dy * dy) + weights.c * i64::from(dc) - weights.e * i64::from(e)
                + r.size_cost
        };
        // Candidates in the order own, up, left, right, down, each distinct label once (a
        // missing neighbour carries the own label, so it is never a candidate).
        let [t0, t1, t2, t3] = nl;
        let mut best = s;
        let mut best_cost = cost(s);
        let mut consider = |t: u16| {
            let ct = cost(t);
            if ct < best_cost {
                best = t;
                best_cost = ct;
            }
        };
        if t0 != s {
            consider(t0);
        }
        if t1 != s && t1 != t0 {
            consider(t1);
        }
        if t2 != s && t2 != t0 && t2 != t1 {
            consider(t2);
        }
        if t3 != s && t3 != t0 && t3 != t1 && t3 != t2 {
            consider(t3);
        }
        if best == s {
            return false;
        }
        self.apply(x, y, i, s, best, c, nl, nv);
        true
    }

    /// Moves pixel `i` = (x, y) of colour `c` from label `s` to `best`: both regions' sums
    /// and means, the label, and the marks of the pixel and its 4-neighbours (labels `nl`,
    /// existence `nv`). Out of line: a small share of the visits move.
    #[allow(clippy::too_many_arguments)]
    #[inline(never)]
    fn apply(
        &mut self,
        x: usize,
        y: usize,
        i: usize,
        s: u16,
        best: u16,
        c: [i32; 3],
        nl: [u16; 4],
        nv: [bool; 4],
    ) {
        let (w, h, weights) = (self.w, self.h, self.weights);
        if let Some(r) = self.regions.get_mut(usize::from(s)) {
            r.add(x, y, c, false);
            r.refresh(weights);
        }
        if let Some(r) = self.regions.get_mut(usize::from(best)) {
            r.add(x, y, c, true);
            r.refresh(weights);
        }
        if let Some(l) = self.lab.get_mut(i) {
            *l = best;
        }
        // The move changes the marks of this pixel and its 4-neighbours only: the pixel is
        // marked when a neighbour is not labelled `best`, a neighbour of another label than
        // `best` now differs from it, and a neighbour labelled `best` depends on its own
        // other neighbours.
        let own = (0..4).any(|k| nv[k] && nl[k] != best);
        set_mark(self.marks, self.words, x, y, own);
        let near = [
            (x, y.wrapping_sub(1)),
            (x.wrapping_sub(1), y),
            (x + 1, y),
            (x, y + 1),
        ];
        for k in 0..4 {
            if nv[k] {
                let (qx, qy) = near[k];
                let on = nl[k] != best || on_boundary(self.lab, w, h, qx, qy);
                set_mark(self.marks, self.words, qx, qy, on);
            }
        }
    }
}

/// Up to `max` sticky sweeps; returns the moves of the last sweep. `marks` (at least
/// [`mark_words`] words) holds which pixels lie on a region boundary, kept exact as pixels
/// move, so a sweep visits only those: every other pixel would keep its label. With `MARKED`
/// false every pixel is visited (the plain sweep the tests compare against).
fn sweeps<C: Colour, const MARKED: bool>(
    regions: &mut [Region],
    lab: &mut [u16],
    rgb: ImageView<'_, C>,
    edges: ImageView<'_, u16>,
    weights: &Weights,
    max: u8,
    marks: &mut [u64],
) -> Result<usize, Error> {
    let (w, h) = (rgb.width(), rgb.height());
    let words = w.div_ceil(64);
    let got = marks.len();
    let marks = marks
        .get_mut(..mark_words(w, h))
        .ok_or(Error::BufferTooSmall {
            needed: mark_words(w, h),
            got,
        })?;
    let got = lab.len();
    let lab = lab
        .get_mut(..w * h)
        .ok_or(Error::BufferTooSmall { needed: w * h, got })?;
    mark_all(lab, w, h, words, marks);
    let mut sweep = Sweep {
        regions,
        lab,
        marks,
        w,
        h,
        words,
        weights,
    };
    let mut moved = 0;
    for _ in 0..max {
        moved = 0;
        for y in 0..h {
            let (Some(colour), Some(edge)) = (rgb.row(y), edges.row(y)) else {
                return Err(Error::EmptyImage);
            };
            let rows = Rows {
                y,
                inner: y > 0 && y + 1 < h,
                colour,
                edge,
                edge_up: y.checked_sub(1).and_then(|u| edges.row(u)).unwrap_or(&[]),
                edge_down: edges.row(y + 1).unwrap_or(&[]),
            };
            if MARKED {
                // The marked columns left to right; the word is read again after a move,
                // which re-marks this pixel's right neighbour.
                let base = y * words;
                let mut k = 0;
                let mut m = sweep.marks.get(base).copied().unwrap_or(0);
                loop {
                    while m == 0 {
                        k += 1;
                        if k >= words {
                            break;
                        }
                        m = sweep.marks.get(base + k).copied().unwrap_or(0);
                    }
                    if m == 0 {
                        break;
                    }
                    let b = m.trailing_zeros() as usize;
                    let x = k * 64 + b;
                    if x >= w {
                        break;
                    }
                    if sweep.visit::<C, MARKED>(&rows, x) {
                        moved += 1;
                        m = sweep.marks.get(base + k).copied().unwrap_or(0) & (u64::MAX << b << 1);
                    } else {
                        m &= m - 1;
                    }
                }
            } else {
                for x in 0..w {
                    if sweep.visit::<C, MARKED>(&rows, x) {
                        moved += 1;
                    }
                }
            }
        }
        if moved == 0 {
            break;
        }
    }
    Ok(moved)
}

/// Relabels 4-connected components in raster order (in place); components under `min_area`
/// pixels and those past the 65535th join the region left of (or above) their first pixel.
/// `queue` and `seen` hold `w·h` entries. Returns the region count.
///
/// A component is filled once, taking the next new label as it goes; one that then joins
/// its neighbour is filled a second time over that label (no earlier region has it).
fn relabel(
    lab: &mut [u16],
    w: usize,
    h: usize,
    min_area: usize,
    queue: &mut [u32],
    seen: &mut [u8],
) -> usize {
    let n = w * h;
    let (Some(lab), Some(queue), Some(seen)) =
        (lab.get_mut(..n), queue.get_mut(..n), seen.get_mut(..n))
    else {
        return 0;
    };
    seen.fill(0);
    let mut count = 0usize;
    for seed in 0..n {
        let (Some(&0), Some(&old)) = (seen.get(seed), lab.get(seed)) else {
            continue;
        };
        let neighbour = if seed % w > 0 {
            lab.get(seed - 1).copied()
        } else {
            seed.checked_sub(w).and_then(|j| lab.get(j).copied())
        };
        let label = count.min(MAX_REGIONS) as u16;
        let size = fill(
            lab,
            seen,
            queue,
            w,
            h,
            seed,
            |l, s| s == 0 && l == old,
            |l, s| {
                *s = 1;
                *l = label;
            },
        );
        match neighbour {
            Some(to) if size < min_area || count >= MAX_REGIONS => {
                fill(
                    lab,
                    seen,
                    queue,
                    w,
                    h,
                    seed,
                    |l, s| s != 0 && l == label,
                    |l, _| *l = to,
                );
            }
            _ => count += 1,
        }
    }
    count
}

/// Scanline flood fill of a `w` x `h` map from `seed` over the 4-connected pixels whose
/// label and visit mark `member` accepts; `claim` rewrites a pixel so that `member` no longer
/// accepts it. `queue` holds the pixels whose row spans are still to extend (each pixel is
/// claimed before it is queued, so at most `w·h`). Returns the pixels claimed.
#[allow(clippy::too_many_arguments)]
fn fill(
    lab: &mut [u16],
    seen: &mut [u8],
    queue: &mut [u32],
    w: usize,
    h: usize,
    seed: usize,
    member: impl Fn(u16, u8) -> bool,
    claim: impl Fn(&mut u16, &mut u8),
) -> usize {
    match (lab.get_mut(seed), seen.get_mut(seed), queue.first_mut()) {
        (Some(l), Some(s), Some(q)) if member(*l, *s) => {
            claim(l, s);
            *q = seed as u32;
        }
        _ => return 0,
    }
    let (mut head, mut tail, mut claimed) = (0usize, 1usize, 0usize);
    while head < tail {
        let Some(&p) = queue.get(head) else {
            break;
        };
        head += 1;
        let p = p as usize;
        let (x, y) = (p % w, p / w);
        let row = y * w;
        // The span of members through p along its row.
        let (Some(lr), Some(sr)) = (lab.get_mut(row..row + w), seen.get_mut(row..row + w)) else {
            break;
        };
        let (ll, lr) = lr.split_at_mut(x);
        let (sl, sr) = sr.split_at_mut(x);
        let mut left = 0;
        for (l, s) in ll.iter_mut().rev().zip(sl.iter_mut().rev()) {
            if !member(*l, *s) {
                break;
            }
            claim(l, s);
            left += 1;
        }
        let mut right = 0;
        for (l, s) in lr.iter_mut().zip(sr.iter_mut()).skip(1) {
            if !member(*l, *s) {
                break;
            }
            claim(l, s);
            right += 1;
        }
        let (xl, xr) = (x - left, x + right);
        claimed += xr - xl + 1;
        // The rows above and below: the first pixel of every run of members is claimed and
        // queued; its own span takes the rest of the run.
        for ny in [y.checked_sub(1), Some(y + 1).filter(|&d| d < h)]
            .into_iter()
            .flatten()
        {
            let start = ny * w + xl;
            let range = start..ny * w + xr + 1;
            let (Some(lr), Some(sr)) = (lab.get_mut(range.clone()), seen.get_mut(range)) else {
                continue;
            };
            let mut run = false;
            for (j, (l, s)) in lr.iter_mut().zip(sr.iter_mut()).enumerate() {
                let inside = member(*l, *s);
                if inside && !run {
                    claim(l, s);
                    if let Some(e) = queue.get_mut(tail) {
                        *e = (start + j) as u32;
                        tail += 1;
                    }
                }
                run = inside;
            }
        }
    }
    claimed
}

#[cfg(test)]
mod tests {
    extern crate std;
    use super::*;
    use std::{vec, vec::Vec};

    fn run(
        config: &SuperpixelConfig,
        rgb: &[[u8; 3]],
        edges: &[u16],
        w: usize,
        h: usize,
    ) -> (usize, Vec<u16>) {
        let mut scratch = vec![0u8; scratch_len(config, w, h)];
        let mut labels = vec![0u16; w * h];
        let n = segment(
            config,
            ImageView::new(rgb, w, h).unwrap(),
            ImageView::new(edges, w, h).unwrap(),
            &mut scratch,
            &mut labels,
        )
        .unwrap();
        (n, labels)
    }

    /// The marked sweeps visit only boundary pixels; they must give the labels, region sums
    /// and move count of sweeps that visit every pixel, on random pictures and edges of odd
    /// sizes (rows of 1 to 130 pixels, so marks span word borders), from grid starts.
    #[test]
    fn marked_sweeps_match_plain_sweeps() {
        let mut seed = 0x2545_f491_u32;
        let mut next = move || {
            seed ^= seed << 13;
            seed ^= seed >> 17;
            seed ^= seed << 5;
            seed
        };
        let config = SuperpixelConfig {
            k: 40,
            ..SuperpixelConfig::default()
        };
        let weights = Weights::full(&config);
        for (w, h) in [
            (1, 1),
            (1, 9),
            (7, 1),
            (13, 11),
            (64, 5),
            (65, 17),
            (130, 23),
        ] {
            for case in 0..4 {
                let blocks = 1 + case * 3;
                let rgb: Vec<[u8; 3]> = (0..w * h)
                    .map(|i| {
                        let b = ((i % w) * blocks / w + (i / w) * blocks / h) as u32;
                        let v = (b * 53 + (next() >> 28)) as u8;
                        [v, v / 2 + (next() >> 29) as u8, 255 - v]
                    })
                    .collect();
                let edges: Vec<u16> = (0..w * h).map(|_| (next() >> 16) as u16).collect();
                let (nx, ny) = grid_dims(config.k, w, h);
                let start: Vec<u16> = (0..w * h)
                    .map(|i| ((i / w) * ny / h * nx + (i % w) * nx / w) as u16)
                    .collect();
                let rv = ImageView::new(&rgb, w, h).unwrap();
                let ev = ImageView::new(&edges, w, h).unwrap();
                let mut runs = Vec::new();
                for marked in [false, true] {
                    let mut lab = start.clone();
                    let mut regions = vec![Region::default(); nx * ny];
                    let mut marks = vec![0u64; mark_words(w, h)];
                    init_regions(&mut regions, &lab, rv, w, h, &weights).unwrap();
                    let moved = if marked {
                        sweeps::<_, true>(&mut regions, &mut lab, rv, ev, &weights, 6, &mut marks)
                    } else {
                        sweeps::<_, false>(&mut regions, &mut lab, rv, ev, &weights, 6, &mut marks)
                    }
                    .unwrap();
                    let sums: Vec<_> = regions.iter().map(|r| (r.sx, r.sy, r.sc, r.n)).collect();
                    runs.push((lab, sums, moved));
                }
                assert!(runs[0] == runs[1], "{w}x{h} case {case}");
                assert!(
                    runs[0].0 != start || w * h == 1,
                    "{w}x{h} case {case}: nothing moved"
                );
            }
        }
    }

    /// The marks of a whole label map, word by word, are those of [`on_boundary`] pixel by
    /// pixel, on random labels of few values (long runs and short ones) in sizes around the
    /// word width.
    #[test]
    fn mark_all_matches_on_boundary() {
        let mut seed = 0x9e37_79b9_u32;
        let mut next = move || {
            seed ^= seed << 13;
            seed ^= seed >> 17;
            seed ^= seed << 5;
            seed
        };
        for (w, h) in [
            (1usize, 1usize),
            (1, 5),
            (6, 1),
            (63, 4),
            (64, 3),
            (65, 7),
            (128, 2),
            (200, 9),
        ] {
            for values in [1u32, 2, 3, 40] {
                let lab: Vec<u16> = (0..w * h)
                    .map(|_| {
                        let r = next();
                        if r % 8 == 0 {
                            ((r >> 8) % values) as u16
                        } else {
                            0
                        }
                    })
                    .collect();
                let words = w.div_ceil(64);
                let mut marks = vec![u64::MAX; mark_words(w, h)];
                mark_all(&lab, w, h, words, &mut marks);
                for y in 0..h {
                    for x in 0..words * 64 {
                        let bit = marks[y * words + x / 64] >> (x % 64) & 1 == 1;
                        let want = x < w && on_boundary(&lab, w, h, x, y);
                        assert_eq!(bit, want, "{w}x{h} values {values} at ({x},{y})");
                    }
                }
            }
        }
    }

    /// Breadth-first relabelling pixel by pixel, the plain form of [`relabel`].
    fn relabel_plain(lab: &mut [u16], w: usize, h: usize, min_area: usize) -> usize {
        let n = w * h;
        let mut seen = vec![false; n];
        let mut queue = Vec::new();
        let mut count = 0usize;
        for seed in 0..n {
            if seen[seed] {
                continue;
            }
            let old = lab[seed];
            seen[seed] = true;
            queue.clear();
            queue.push(seed);
            let mut head = 0;
            while head < queue.len() {
                let p = queue[head];
                head += 1;
                let (x, y) = (p % w, p / w);
                let mut near = Vec::new();
                if y > 0 {
                    near.push(p - w);
                }
                if x > 0 {
                    near.push(p - 1);
                }
                if x + 1 < w {
                    near.push(p + 1);
                }
                if y + 1 < h {
                    near.push(p + w);
                }
                for q in near {
                    if !seen[q] && lab[q] == old {
                        seen[q] = true;
                        queue.push(q);
                    }
                }
            }
            let neighbour = if seed % w > 0 {
                Some(lab[seed - 1])
            } else if seed >= w {
                Some(lab[seed - w])
            } else {
                None
            };
            let label = match neighbour {
                Some(l) if queue.len() < min_area || count >= MAX_REGIONS => l,
                _ => {
                    count += 1;
                    (count - 1) as u16
                }
            };
            for &q in &queue {
                lab[q] = label;
            }
        }
        count
    }

    /// The scanline relabelling gives the labels and count of the plain one, on random maps
    /// of few labels (components of every shape, holes, spirals of runs) and on a map of more
    /// than 65535 components.
    #[test]
    fn relabel_matches_plain_relabel() {
        let mut seed = 0x1234_5677_u32;
        let mut next = move || {
            seed ^= seed << 13;
            seed ^= seed >> 17;
            seed ^= seed << 5;
            seed
        };
        let mut maps: Vec<(usize, usize, Vec<u16>)> = Vec::new();
        for (w, h) in [
            (1usize, 1usize),
            (1, 9),
            (8, 1),
            (13, 11),
            (64, 20),
            (97, 33),
        ] {
            for values in [1u32, 2, 3, 7] {
                let lab = (0..w * h)
                    .map(|_| {
                        let r = next();
                        if r % 4 == 0 {
                            ((r >> 8) % values) as u16
                        } else {
                            (r >> 20) as u16 % 2
                        }
                    })
                    .collect();
                maps.push((w, h, lab));
            }
        }
        let (w, h) = (600, 500);
        maps.push((
            w,
            h,
            (0..w * h).map(|i| ((i % w + i / w) % 2) as u16).collect(),
        ));
        for (w, h, lab) in maps {
            for min_area in [0, 1, 2, 4, 9] {
                let mut want = lab.clone();
                let n_want = relabel_plain(&mut want, w, h, min_area);
                let mut got = lab.clone();
                let mut q = vec![0u32; w * h];
                let mut s = vec![0u8; w * h];
                let n_got = relabel(&mut got, w, h, min_area, &mut q, &mut s);
                assert_eq!(n_got, n_want, "{w}x{h} min_area {min_area}");
                assert!(got == want, "{w}x{h} min_area {min_area}");
            }
        }
    }

    #[test]
    fn reference_weights() {
        let f = Weights::full(&SuperpixelConfig::default());
        // σ_x = 5e-5, σ_c = 0.05, σ_e = 0.45, σ_s = 0.0512 at 2^-40 per unit.
        assert_eq!(f.xy, 214_748);
        assert_eq!(f.c, 3303);
        assert_eq!(f.e, 7_549_696);
        assert_eq!(f.s, (1024i64 * 32768 * (1 << 24) + 5000) / 10_000);
        let hf = Weights::half(&SuperpixelConfig::default());
        assert_eq!(hf.xy, 4 * f.xy);
    }

    #[test]
    fn isqrt_is_exact() {
        for v in [
            0u64,
            1,
            2,
            3,
            4,
            15,
            16,
            17,
            1 << 40,
            (1 << 40) - 1,
            u64::MAX,
        ] {
            let r = isqrt(v);
            assert!(
                r * r <= v && (r + 1).checked_mul(r + 1).is_none_or(|s| s > v),
                "{v}"
            );
        }
    }

    #[test]
    fn two_flat_halves_with_an_edge_give_two_regions() {
        let (w, h) = (64, 32);
        let mut rgb = vec![[40u8, 40, 40]; w * h];
        let mut edges = vec![0u16; w * h];
        for y in 0..h {
            for x in 0..w {
                if x >= 32 {
                    rgb[y * w + x] = [200, 180, 160];
                }
                if x == 31 || x == 32 {
                    edges[y * w + x] = 60000;
                }
            }
        }
        let config = SuperpixelConfig {
            k: 2,
            ..SuperpixelConfig::default()
        };
        let (n, labels) = run(&config, &rgb, &edges, w, h);
        assert_eq!(n, 2);
        for y in 0..h {
            for x in 0..w {
                assert_eq!(labels[y * w + x], u16::from(x >= 32), "({x},{y})");
            }
        }
    }

    #[test]
    fn grid_has_about_k_cells() {
        let (nx, ny) = grid_dims(1024, 950, 310);
        assert!((900..=1150).contains(&(nx * ny)), "{nx}x{ny}");
        assert_eq!(grid_dims(1024, 1, 1), (1, 1));
        let (nx, ny) = grid_dims(65535, 4096, 4096);
        assert!(nx * ny <= 65535);
    }

    #[test]
    fn bad_sizes_are_errors() {
        let c = SuperpixelConfig::default();
        let rgb = vec![[0u8; 3]; 12];
        let e = vec![0u16; 12];
        let mut labels = vec![0u16; 12];
        let mut scratch = vec![0u8; scratch_len(&c, 4, 3)];
        let r = ImageView::new(&rgb, 4, 3).unwrap();
        assert!(matches!(
            segment(
                &c,
                r,
                ImageView::new(&e, 3, 4).unwrap(),
                &mut scratch,
                &mut labels
            ),
            Err(Error::SizeMismatch { .. })
        ));
        let ev = ImageView::new(&e, 4, 3).unwrap();
        assert!(matches!(
            segment(&c, r, ev, &mut scratch, &mut labels[..11]),
            Err(Error::BufferTooSmall {
                needed: 12,
                got: 11
            })
        ));
        let short = scratch.len() - 1;
        assert!(matches!(
            segment(&c, r, ev, &mut scratch[..short], &mut labels),
            Err(Error::BufferTooSmall { .. })
        ));
        let k0 = SuperpixelConfig { k: 0, ..c };
        assert_eq!(
            segment(&k0, r, ev, &mut scratch, &mut labels),
            Err(Error::ParameterOutOfRange)
        );
        assert_eq!(segment(&c, r, ev, &mut scratch, &mut labels), Ok(1));
    }

    #[test]
    fn relabel_splits_and_merges() {
        // Label 1 in two pieces; a lone pixel of label 2 is below min_area.
        #[rustfmt::skip]
        let mut lab = vec![
            0, 0, 1, 1,
            1, 0, 0, 0,
            1, 0, 2, 0,
        ];
        let mut q = vec![0u32; 12];
        let mut s = vec![0u8; 12];
        let n = relabel(&mut lab, 4, 3, 2, &mut q, &mut s);
        assert_eq!(n, 3);
        assert_eq!(lab, vec![0, 0, 1, 1, 2, 0, 0, 0, 2, 0, 0, 0]);
    }
}
