//! Structured edge detection (spec §2.4): pad, compute the channels, walk the trees at every
//! location of the stride-2 grid, accumulate the leaves' edge votes, normalise, smooth, and
//! optionally sharpen, thin (orientation + non-maximum suppression) and average over scales.
//!
//! Stages, each a public function over borrowed views:
//!
//! | stage | function | output format |
//! |---|---|---|
//! | padding | [`super::pad::pad`] | RGB `[u8; 3]`, [`super::pad::padded_size`] |
//! | channels | [`crate::channels::compute`] | see [`crate::channels`] |
//! | colour for sharpening | [`smooth_rgb`] | 3 planes `u16` Q8.8, triangle r = 1 |
//! | votes | [`votes`] | `u16` integer counts on the vote grid ([`vote_size`]) |
//! | normalisation + crop | [`normalise`] | `u16` Q1.15 edge strength |
//! | smoothing | [`finish`] (triangle r = 1, then Q1.15 → Q0.16) | `u16` Q0.16 |
//! | orientation | [`super::orient::orientation`] | `u16`, π/65536 units |
//! | thinning | [`super::nms::suppress`] | `u16` Q0.16 |
//! | scales | [`resize_rgb`], [`resize`] | bilinear, Q16.16 positions |
//!
//! **Edge strength** is `votes · stride² / (g² · trees per location) · k` with k = 2, 1.8 or
//! 1.66 for sharpening 0, 1 or 2 (the reference's normalisation). It can exceed 1 (at most k,
//! where every tree at every covering location votes for the pixel), so the normalised map
//! is Q1.15 (saturating at 2 − 2^−15) until the smoothing, and the final map is **u16 Q0.16
//! saturating at 65535** (strengths ≥ 1 all read 65535; they are rare in trained forests and
//! are edges at every threshold of the boundary benchmark anyway).
//!
//! Every output pixel of a leaf's g x g window is the padded-image pixel
//! `(2r + (32 − g)/2 + i, 2c + (32 − g)/2 + j)` of grid location (r, c), as in the reference.

use super::features::{CELLS, CELL_AT, PAIRS, PATCH, PIXEL_FEATURES};
use super::model::{EdgeForestModel, BANDS, IMAGE_PATCH, MAX_OUT, STRIDE};
use super::nms::{self, NmsConfig};
use super::rows::{self, ROW_MASK};
use super::{orient, pad};
use crate::arena::{bytes_for, Arena};
use crate::channels::{self, Channels, CHANNELS};
use crate::{triangle, Error, ImageView};

/// Largest frame side [`detect`] accepts (keeps every size computation far from overflow).
pub const MAX_SIDE: usize = 16384;
/// Radius of the final edge-map smoothing (spec: triangle(·, 1)).
pub const EDGE_SMOOTH_RADIUS: usize = 1;
/// Radius of the colour smoothing for sharpening (the reference's `convTri(I, 1)`).
pub const COLOUR_SMOOTH_RADIUS: usize = 1;
/// Scales of the multiscale mode, as (numerator, denominator): 1/2, 1, 2.
pub const SCALES: [(usize, usize); 3] = [(1, 2), (1, 1), (2, 1)];
/// The normalisation factor k per sharpening level, as (numerator, denominator).
pub const SHARPEN_GAIN: [(u64, u64); 3] = [(2, 1), (9, 5), (83, 50)];

/// Detection settings; the defaults are the reference's (sharpen 2, single scale, thinning
/// on with r = 1, s = 5, m = 1.01).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct EdgeConfig {
    /// Sharpening 0 (plain votes), 1 or 2 (relabel bands 0..sharpen − 1 by colour, vote at
    /// bands 0..=sharpen); reference default 2.
    pub sharpen: u8,
    /// Average the edge maps of the frame at scales 1/2, 1 and 2 (reference: off, 5x slower).
    pub multiscale: bool,
    /// Thin the edge map by non-maximum suppression (reference: on for benchmarking).
    pub thin: bool,
    /// Suppression parameters.
    pub nms: NmsConfig,
}

impl Default for EdgeConfig {
    fn default() -> Self {
        Self {
            sharpen: 2,
            multiscale: false,
            thin: true,
            nms: NmsConfig::default(),
        }
    }
}

/// Width and height of the vote map of a padded `pw` x `ph` frame for output side `g`: the
/// stride-2 grid of `((pw − 32) / 2) x ((ph − 32) / 2)` locations plus one window.
pub const fn vote_size(pw: usize, ph: usize, g: usize) -> (usize, usize) {
    (
        pw.saturating_sub(IMAGE_PATCH) + g,
        ph.saturating_sub(IMAGE_PATCH) + g,
    )
}

/// Grid locations (columns, rows) of a padded `pw` x `ph` frame.
pub const fn grid_size(pw: usize, ph: usize) -> (usize, usize) {
    (
        pw.saturating_sub(IMAGE_PATCH).div_ceil(STRIDE),
        ph.saturating_sub(IMAGE_PATCH).div_ceil(STRIDE),
    )
}

/// Size of the frame at scale `num / den`: rounded half up, at least 1.
pub const fn scaled_size(width: usize, height: usize, num: usize, den: usize) -> (usize, usize) {
    let sw = (2 * width * num + den) / (2 * den);
    let sh = (2 * height * num + den) / (2 * den);
    (if sw == 0 { 1 } else { sw }, if sh == 0 { 1 } else { sh })
}

/// Scratch bytes of one scale ([`detect_single`]) at `width` x `height`.
const fn single_len(config: &EdgeConfig, width: usize, height: usize) -> usize {
    let (pw, ph) = pad::padded_size(width, height);
    let (vw, vh) = vote_size(pw, ph, MAX_OUT);
    // Sharpening colours and their conversion plane.
    let colour = if config.sharpen > 0 {
        bytes_for::<u16>(3 * pw * ph) + bytes_for::<u16>(pw * ph)
    } else {
        0
    };
    // The votes' buffers take the channels' working planes once the channels are done.
    let after = colour + bytes_for::<u16>(vw * vh) + bytes_for::<u16>(width * height);
    let work = channels::work_len(pw, ph);
    bytes_for::<[u8; 3]>(pw * ph)
        + channels::output_len(pw, ph)
        + if after > work { after } else { work }
        + bytes_for::<u32>(triangle::scratch_len(pw, 1))
}

/// True when a frame is too large for this build: a side above [`MAX_SIDE`], or scratch sizes
/// that would overflow `usize` (on 32-bit targets). Generous: 128 bytes per pixel of the
/// padded frame at scale 2 bound every buffer.
pub const fn too_large(width: usize, height: usize) -> bool {
    if width > MAX_SIDE || height > MAX_SIDE {
        return true;
    }
    let padded = (2 * width as u64 + 40) * (2 * height as u64 + 40);
    padded * 128 > usize::MAX as u64
}

/// Scratch bytes [`detect`] needs for a `width` x `height` frame (`usize::MAX` for a frame
/// that is [`too_large`], which `detect` refuses).
pub const fn detect_scratch_len(config: &EdgeConfig, width: usize, height: usize) -> usize {
    if too_large(width, height) {
        return usize::MAX;
    }
    let n = width * height;
    // Thinning keeps the unthinned map, and runs in the memory of the edge map's stage
    // once that is done: orientation plane and its scratch.
    let (kept, thin) = if config.thin {
        (
            bytes_for::<u16>(n),
            bytes_for::<u16>(n) + orient::scratch_len(width, height),
        )
    } else {
        (0, 0)
    };
    let scales = if config.multiscale {
        let mut most = 0;
        let mut i = 0;
        while i < SCALES.len() {
            let (sw, sh) = scaled_size(width, height, SCALES[i].0, SCALES[i].1);
            let need = bytes_for::<[u8; 3]>(sw * sh)
                + bytes_for::<u16>(sw * sh)
                + single_len(config, sw, sh);
            if need > most {
                most = need;
            }
            i += 1;
        }
        most + bytes_for::<u32>(n)
    } else {
        single_len(config, width, height)
    };
    let stage = if thin > scales { thin } else { scales };
    kept + stage
}

/// Cell (row, column) pairs of the pairwise features, in feature order, built at compile
/// time so that the hot loop decodes a feature id with two divisions and one table load.
const PAIR_CELLS: [[u8; 4]; PAIRS] = pair_cells();

const fn pair_cells() -> [[u8; 4]; PAIRS] {
    let mut t = [[0u8; 4]; PAIRS];
    let n = CELLS * CELLS;
    let mut p = 0;
    let mut i = 0;
    while i < n {
        let mut j = i + 1;
        while j < n {
            t[p] = [
                CELL_AT[i % CELLS] as u8,
                CELL_AT[i / CELLS] as u8,
                CELL_AT[j % CELLS] as u8,
                CELL_AT[j / CELLS] as u8,
            ];
            p += 1;
            j += 1;
        }
        i += 1;
    }
    t
}

/// The (pairwise, first, second) read offsets of feature `f` relative to the patch corner for
/// channel planes `w` wide and `n` pixels large (as [`super::features::tap`] decodes it).
#[inline]
pub fn tap_offsets(f: usize, w: usize, n: usize) -> Option<(bool, usize, usize)> {
    if f < PIXEL_FEATURES {
        let z = f / (PATCH * PATCH);
        let c = (f % (PATCH * PATCH)) / PATCH;
        let r = f % PATCH;
        return Some((false, z * n + r * w + c, 0));
    }
    let g = f - PIXEL_FEATURES;
    let z = (g / PAIRS) * n;
    let [ra, ca, rb, cb] = *PAIR_CELLS.get(g % PAIRS)?;
    if g >= PAIRS * crate::channels::CHANNELS {
        return None;
    }
    Some((
        true,
        z + usize::from(ra) * w + usize::from(ca),
        z + usize::from(rb) * w + usize::from(cb),
    ))
}

/// Every feature's read offsets for one frame's channels, so that a split costs a table load
/// rather than a decoding: pixel features by their id's fixed arithmetic, pairwise ones from
/// a table of their two offsets with the channel's plane offset added (the decoding of
/// [`tap_offsets`], 31 KB).
pub(crate) struct Taps {
    width: usize,
    plane: usize,
    pair: [(u32, u32); PAIRS * CHANNELS],
}

impl Taps {
    /// The offsets for `ch`, or `None` when an offset would not fit in 32 bits (channel
    /// planes beyond those of the frames `detect` accepts, sides up to MAX_SIDE: 13 planes of
    /// at most (16384 + 32)^2 values), which are refused rather than decoded another way.
    pub(crate) fn new(ch: &Channels<'_>) -> Option<Self> {
        let (cw, cn) = (ch.width, ch.width * ch.height);
        let fits = CHANNELS
            .checked_mul(cn)
            .and_then(|n| n.checked_add(PATCH * cw + PATCH))
            .is_some_and(|n| u32::try_from(n).is_ok());
        if !fits {
            return None;
        }
        let pair_at: [(usize, usize); PAIRS] = PAIR_CELLS.map(|[ra, ca, rb, cb]| {
            (
                usize::from(ra) * cw + usize::from(ca),
                usize::from(rb) * cw + usize::from(cb),
            )
        });
        let mut pair = [(0u32, 0u32); PAIRS * CHANNELS];
        for (g, t) in pair.iter_mut().enumerate() {
            let ((a, b), z) = (pair_at[g % PAIRS], (g / PAIRS) * cn);
            *t = ((z + a) as u32, (z + b) as u32);
        }
        Some(Self {
            width: cw,
            plane: cn,
            pair,
        })
    }

    /// Feature `f`'s value at the patch whose corner is channel offset `base` (any id is
    /// safe to pass: unknown ones read 0 or a value that is ignored; ids were validated at
    /// parse, so a pairwise id's channel is below `CHANNELS`).
    #[inline]
    pub(crate) fn value(&self, ch: &Channels<'_>, base: usize, f: usize) -> i32 {
        let at = |buf: &[u16], i: usize| buf.get(i).map_or(0, |&v| i32::from(v));
        if f < PIXEL_FEATURES {
            let pixel =
                (f / (PATCH * PATCH)) * self.plane + (f % PATCH) * self.width + (f / PATCH) % PATCH;
            return at(ch.reg, base + pixel);
        }
        let (a, b) = self
            .pair
            .get(f - PIXEL_FEATURES)
            .copied()
            .unwrap_or_default();
        at(ch.sim, base + a as usize) - at(ch.sim, base + b as usize)
    }
}

/// Smooths the padded RGB frame for sharpening: 3 planes of `u16` Q8.8, triangle r = 1.
pub fn smooth_rgb(
    rgb: ImageView<'_, [u8; 3]>,
    tmp: &mut [u32],
    scratch_plane: &mut [u16],
    out: &mut [u16],
) -> Result<(), Error> {
    let (w, h) = (rgb.width(), rgb.height());
    let n = w * h;
    if out.len() < 3 * n || scratch_plane.len() < n {
        return Err(Error::BufferTooSmall {
            needed: 3 * n,
            got: out.len().min(scratch_plane.len()),
        });
    }
    for k in 0..3 {
        for (y, row) in rgb.rows().enumerate() {
            for (x, p) in row.iter().enumerate() {
                scratch_plane[y * w + x] = u16::from(p[k]) << 8;
            }
        }
        let src = ImageView::new(&scratch_plane[..n], w, h)?;
        triangle::smooth(src, COLOUR_SMOOTH_RADIUS, tmp, &mut out[k * n..(k + 1) * n])?;
    }
    Ok(())
}

/// Trees walked at once per location ([`EdgeForestModel::walk_lanes`]; the trained forests
/// evaluate 4 per location).
pub(crate) const WALK_LANES: usize = 4;

/// Most segments a leaf can have (labels are bytes).
const MAX_SEGMENTS: usize = 256;

/// Accumulates the edge votes of every grid location of a padded frame into `votes`
/// (`vote_size` elements, tightly packed, zeroed first). `colour` is the [`smooth_rgb`] output
/// of the padded frame, used when `sharpen > 0`.
pub fn votes(
    model: &EdgeForestModel<'_>,
    ch: &Channels<'_>,
    colour: &[u16],
    sharpen: u8,
    votes: &mut [u16],
) -> Result<(), Error> {
    let (pw, ph) = (2 * ch.width, 2 * ch.height);
    let g = model.out();
    let (vw, vh) = vote_size(pw, ph, g);
    let (gw, gh) = grid_size(pw, ph);
    if votes.len() < vw * vh {
        return Err(Error::BufferTooSmall {
            needed: vw * vh,
            got: votes.len(),
        });
    }
    if sharpen > 2 {
        return Err(Error::ParameterOutOfRange);
    }
    if sharpen > 0 && colour.len() < 3 * pw * ph {
        return Err(Error::BufferTooSmall {
            needed: 3 * pw * ph,
            got: colour.len(),
        });
    }
    votes[..vw * vh].fill(0);
    let cw = ch.width;
    let (trees, per_loc) = (model.trees(), model.trees_per_location());
    let margin = (IMAGE_PATCH - g) / 2;
    // The leaf's segmentation with a border of `OUTSIDE` labels (`G` = g + 2 wide), so that
    // the four neighbours of every window pixel are plain loads.
    let gg = g + 2;
    let mut seg = [OUTSIDE; SEG_LEN];
    let mut stats = SegmentStats::new();
    // Per window pixel p (row i, column j), built once per frame (g and the strides are only
    // known at run time, and a division per edge pixel is a measurable part of the frame):
    // its vote-map offset i · vw + j, its colour-plane offset i · pw + j and its index in the
    // bordered segmentation (i + 1) · G + j + 1. Indexed by the pool's byte, so no checks.
    let mut tables = PixelTables {
        vote: [0; MAX_SEGMENTS],
        colour: [0; MAX_SEGMENTS],
        seg: [0; MAX_SEGMENTS],
        row: [0; MAX_SEGMENTS],
        col: [0; MAX_SEGMENTS],
        neighbours: [0; MAX_SEGMENTS],
    };
    for p in 0..g * g {
        let (i, j) = (p / g, p % g);
        tables.vote[p] = i * vw + j;
        tables.colour[p] = i * pw + j;
        tables.seg[p] = ((i + 1) * gg + j + 1) as u16;
        tables.row[p] = i as u8;
        tables.col[p] = j as u8;
        tables.neighbours[p] = u64::from(j > 0) << LEFT
            | u64::from(j + 1 < g) << RIGHT
            | u64::from(i > 0) << UP
            | u64::from(i + 1 < g) << DOWN;
    }
    let planes_n = pw * ph;
    let Some(taps) = Taps::new(ch) else {
        return Err(Error::ParameterOutOfRange);
    };
    let value = |base: usize, f: usize| taps.value(ch, base, f);
    // Locations of one parity of a row use the same trees: a group of [`WALK_LANES`] of
    // them (columns c, c + 2, ...) walks each of its trees in lock-step, so that the walks
    // share node records and read neighbouring channel values. The votes are counts (+0 or
    // +1, saturating, so any order gives min(sum, 65535)), and a leaf's relabelling depends
    // on its own location only, so the order of the leaves does not matter.
    let groups = gw.div_ceil(2 * WALK_LANES);
    for r in 0..gh {
        for (parity, first) in [(r % 2, 0), ((r + 1) % 2, 1)] {
            for k in 0..groups {
                let c0 = first + 2 * WALK_LANES * k;
                if c0 >= gw {
                    continue;
                }
                let last = c0 + 2 * ((gw - 1 - c0) / 2);
                let cols: [usize; WALK_LANES] = core::array::from_fn(|l| (c0 + 2 * l).min(last));
                let valid = (gw - c0).div_ceil(2).min(WALK_LANES);
                // The windows' sample sums, shared by each location's two-segment leaves.
                let mut totals: [Option<[u32; 3]>; WALK_LANES] = [None; WALK_LANES];
                for t in 0..per_loc {
                    let tree = (parity * per_loc + t) % trees;
                    let leaves = model.walk_lanes([tree; WALK_LANES], |l, f| {
                        value(r * cw + cols.get(l).copied().unwrap_or(0), f)
                    });
                    for (lane, (&leaf, &c)) in leaves.iter().zip(&cols).enumerate().take(valid) {
                        let Some(total) = totals.get_mut(lane) else {
                            continue;
                        };
                        let (e0, window) = (
                            STRIDE * r * vw + STRIDE * c,
                            (STRIDE * r + margin) * pw + STRIDE * c + margin,
                        );
                        if sharpen == 0 {
                            for &p in model.bands(leaf, 0, 1) {
                                if let Some(v) = votes.get_mut(e0 + tables.vote[usize::from(p)]) {
                                    *v = v.saturating_add(1);
                                }
                            }
                            continue;
                        }
                        let segments = usize::from(model.segments(leaf));
                        if segments < 2 {
                            continue;
                        }
                        if segments == 2 {
                            let planes = window_planes(colour, planes_n, window, g, pw);
                            let total = *total.get_or_insert_with(|| window_sums(&planes, g, pw));
                            let leaf_votes = Votes {
                                map: &mut *votes,
                                stride: vw,
                                at: e0,
                            };
                            two_segments(
                                model, leaf, &planes, total, sharpen, &tables, pw, leaf_votes,
                            );
                            continue;
                        }
                        sharpen_leaf(
                            model, leaf, segments, colour, pw, ph, window, sharpen, &mut seg,
                            &mut stats, &tables,
                        );
                        for &p in model.bands(leaf, 0, usize::from(sharpen) + 1) {
                            let p = usize::from(p);
                            let q = usize::from(tables.seg[p]);
                            let at = |q: usize| seg[q & SEG_MASK];
                            let l = at(q);
                            // A neighbour outside the window never differs.
                            let differs = |n: u8| n != l && n != OUTSIDE;
                            if differs(at(q - 1))
                                || differs(at(q + 1))
                                || differs(at(q - gg))
                                || differs(at(q + gg))
                            {
                                if let Some(v) = votes.get_mut(e0 + tables.vote[p]) {
                                    *v = v.saturating_add(1);
                                }
                            }
                        }
                    }
                }
            }
        }
    }
    Ok(())
}

/// Label of the border around a bordered segmentation: labels are below the leaf's segment
/// count, a byte, so never 255.
const OUTSIDE: u8 = u8::MAX;
/// Bytes of a bordered segmentation: a power of two above (g + 2)², so that an index masked
/// with `SEG_LEN − 1` (a no-op for the indices used) needs no bounds check.
const SEG_LEN: usize = ((MAX_OUT + 2) * (MAX_OUT + 2)).next_power_of_two();
/// The mask of [`SEG_LEN`].
const SEG_MASK: usize = SEG_LEN - 1;

/// Per-window-pixel offsets (see [`votes`]), indexed by pool entry.
struct PixelTables {
    vote: [usize; MAX_SEGMENTS],
    colour: [usize; MAX_SEGMENTS],
    seg: [u16; MAX_SEGMENTS],
    /// Row i and column j of the pixel in the window.
    row: [u8; MAX_SEGMENTS],
    col: [u8; MAX_SEGMENTS],
    /// Which 4-neighbours lie in the window, as the bits [`LEFT`], [`RIGHT`], [`UP`] and
    /// [`DOWN`] of the three-row word of [`two_segments`].
    neighbours: [u64; MAX_SEGMENTS],
}

/// The vote map, its width and the offset of a leaf's window in it.
struct Votes<'a> {
    map: &'a mut [u16],
    stride: usize,
    at: usize,
}

/// The window's rows of the three colour planes (`n` pixels each; empty, so reading 0, if
/// ever outside).
fn window_planes(colour: &[u16], n: usize, window: usize, g: usize, pw: usize) -> [&[u16]; 3] {
    let plane = |k: usize| {
        let start = k * n + window;
        colour.get(start..start + (g - 1) * pw + g).unwrap_or(&[])
    };
    [plane(0), plane(1), plane(2)]
}

/// Sums of the three planes over the window's samples (even rows and columns), Q8.8 (at most
/// 64 samples of 16 bits, so a `u32` holds them).
fn window_sums(planes: &[&[u16]; 3], g: usize, pw: usize) -> [u32; 3] {
    let mut sums = [0u32; 3];
    for (sum, plane) in sums.iter_mut().zip(planes) {
        for i in (0..g).step_by(2) {
            let row = plane.get(i * pw..i * pw + g).unwrap_or(&[]);
            // A full-width row as an array (unrolled); other widths by the iterator.
            *sum += match row.first_chunk::<MAX_OUT>() {
                Some(r) => (0..MAX_OUT / 2).map(|k| u32::from(r[2 * k])).sum::<u32>(),
                None => row.iter().step_by(2).map(|&v| u32::from(v)).sum::<u32>(),
            };
        }
    }
    sums
}

/// Bits of the even columns of a [`rows::BitRows`] row (bit j + 1 = column j).
const EVEN_COLUMNS: u32 = 0x5555_5555 << 1;

/// Sharpening and voting of a two-segment leaf, with the same result as [`sharpen_leaf`]
/// followed by the vote loop of [`votes`]: the segmentation as [`rows::BitRows`] of label 1, the
/// segment sums as the window's `total` minus or plus the smaller segment's samples, the
/// colour test as one dot product, and, when the model's bands allow it
/// ([`EdgeForestModel::votes_cover_edges`]), the votes straight from the edge rows.
#[allow(clippy::too_many_arguments)]
fn two_segments(
    model: &EdgeForestModel<'_>,
    leaf: usize,
    planes: &[&[u16]; 3],
    total: [u32; 3],
    sharpen: u8,
    tables: &PixelTables,
    pw: usize,
    votes: Votes<'_>,
) {
    let g = model.out();
    let mut ones = rows::label_rows(model.segmentation(leaf), g);
    let samples = EVEN_COLUMNS & rows::width_mask(g);
    let mut count1 = 0u32;
    for i in (0..g).step_by(2) {
        count1 += (ones[(i + 1) & ROW_MASK] & samples).count_ones();
    }
    let all = ((g / 2) * (g / 2)) as u32;
    let counts = [all - count1, count1];
    // Sums of the smaller segment's samples; the other is the rest of the total.
    let small = usize::from(counts[1] < counts[0]);
    let mut part = [0u32; 3];
    for i in (0..g).step_by(2) {
        let row = ones[(i + 1) & ROW_MASK];
        let mut m = if small == 1 { row } else { !row } & samples;
        if m == 0 {
            continue;
        }
        let [r0, r1, r2] = planes.map(|plane| plane.get(i * pw..i * pw + g).unwrap_or(&[]));
        let at = |row: &[u16], j: usize| row.get(j).map_or(0, |&v| u32::from(v));
        while m != 0 {
            let j = m.trailing_zeros() as usize - 1;
            part[0] += at(r0, j);
            part[1] += at(r1, j);
            part[2] += at(r2, j);
            m &= m - 1;
        }
    }
    let mut sums = [part; 2];
    for k in 0..3 {
        sums[1 - small][k] = total[k] - part[k];
    }
    // Means in Q8.8, rounded (as in [`sharpen_leaf`]).
    let mean = |s: usize| {
        let c = counts[s];
        sums[s].map(|v| i64::from((v + c / 2).checked_div(c).unwrap_or(0)))
    };
    let (m0, m1) = (mean(0), mean(1));
    // e0 − e1 = |m0|² − |m1|² − 2 v·(m0 − m1): the difference of the squared colour
    // distances of a pixel v to the two means, exactly.
    let bias: i64 = (0..3).map(|k| m0[k] * m0[k] - m1[k] * m1[k]).sum();
    let diff = [0, 1, 2].map(|k| 2 * (m0[k] - m1[k]));
    let sampled = [counts[0] > 0, counts[1] > 0];
    for &p in model.bands(leaf, 0, usize::from(sharpen).min(BANDS)) {
        let p = usize::from(p);
        let (r, j) = (usize::from(tables.row[p]) + 1, u32::from(tables.col[p]));
        let present = tables.neighbours[p];
        let here = ones[r & ROW_MASK];
        // The three rows side by side, shifted so that the 4-neighbours of (i, j) sit at
        // the bits [`LEFT`], [`RIGHT`], [`UP`] and [`DOWN`].
        let three = (u64::from(ones[(r - 1) & ROW_MASK])
            | u64::from(here) << ROW_BITS
            | u64::from(ones[(r + 1) & ROW_MASK]) << (2 * ROW_BITS))
            >> j;
        let set = three & present;
        let new = if set == 0 {
            // Every neighbour is label 0: it wins if it has samples.
            if !sampled[0] {
                continue;
            }
            0
        } else if set == present {
            if !sampled[1] {
                continue;
            }
            1
        } else if !sampled[0] {
            1
        } else if !sampled[1] {
            0
        } else {
            let o = tables.colour[p];
            let v = planes.map(|plane| plane.get(o).map_or(0, |&v| i64::from(v)));
            let d = bias - (diff[0] * v[0] + diff[1] * v[1] + diff[2] * v[2]);
            if d < 0 {
                0
            } else if d > 0 {
                1
            } else {
                // A tie keeps the first neighbour's label in the order left, right, up,
                // down: the left one unless the pixel is in column 0.
                let first = if j > 0 { LEFT } else { RIGHT };
                (three >> first & 1) as u32
            }
        };
        ones[r & ROW_MASK] = here & !(1 << (j + 1)) | new << (j + 1);
    }
    let edges = rows::edge_rows(&ones, g);
    let Votes { map, at, stride } = votes;
    if !model.votes_cover_edges(sharpen) {
        for &p in model.bands(leaf, 0, usize::from(sharpen) + 1) {
            let p = usize::from(p);
            let (r, j) = (usize::from(tables.row[p]) + 1, u32::from(tables.col[p]));
            let vote = (edges[r & ROW_MASK] >> (j + 1) & 1) as u16;
            if let Some(v) = map.get_mut(at + tables.vote[p]) {
                *v = v.saturating_add(vote);
            }
        }
        return;
    }
    // The vote pixels are exactly the edge pixels: one vote per pixel, a row at a time.
    for i in 0..g {
        let m = (edges[(i + 1) & ROW_MASK] >> 1) as usize;
        if m == 0 {
            continue;
        }
        let row = map.get_mut(at + i * stride..).unwrap_or(&mut []);
        if let Some(row) = row.first_chunk_mut::<MAX_OUT>() {
            let (lo, hi) = row.split_at_mut(MAX_OUT / 2);
            let spread = |bits: usize| SPREAD.get(bits & 0xFF).copied().unwrap_or_default();
            for (v, d) in lo.iter_mut().zip(spread(m)) {
                *v = v.saturating_add(d);
            }
            for (v, d) in hi.iter_mut().zip(spread(m >> 8)) {
                *v = v.saturating_add(d);
            }
        } else {
            for (j, v) in row.iter_mut().enumerate().take(g) {
                *v = v.saturating_add((m >> j & 1) as u16);
            }
        }
    }
}

/// Entry b: the bits of byte b as eight 0/1 lanes (bit j in lane j).
const SPREAD: [[u16; 8]; 256] = {
    let mut t = [[0u16; 8]; 256];
    let mut b = 0;
    while b < 256 {
        let mut j = 0;
        while j < 8 {
            t[b][j] = ((b >> j) & 1) as u16;
            j += 1;
        }
        b += 1;
    }
    t
};

/// Bits per row in the three-row word of [`two_segments`] (a row uses bits 0..=g + 1).
const ROW_BITS: u32 = 20;
/// Bit of the left, right, up and down neighbour of pixel (i, j) in the three-row word of
/// rows i − 1, i, i + 1 (bordered, bit j + 1 = column j) shifted right by j.
const LEFT: u32 = ROW_BITS;
const RIGHT: u32 = ROW_BITS + 2;
const UP: u32 = 1;
const DOWN: u32 = 2 * ROW_BITS + 1;

/// Per-segment colour sums, sample counts and means of one leaf (reused across leaves).
struct SegmentStats {
    sums: [[u64; 3]; MAX_SEGMENTS],
    counts: [u64; MAX_SEGMENTS],
    means: [[i64; 3]; MAX_SEGMENTS],
}

impl SegmentStats {
    fn new() -> Self {
        Self {
            sums: [[0; 3]; MAX_SEGMENTS],
            counts: [0; MAX_SEGMENTS],
            means: [[0; 3]; MAX_SEGMENTS],
        }
    }
}

/// Relabels leaf `leaf`'s segmentation into the bordered `seg` by colour (spec §2.4,
/// sharpening): segment means from every other pixel of the smoothed colour under the window,
/// then every pixel of bands `0..sharpen` takes the label of the 4-neighbour whose segment mean
/// is closest to its colour (in pool order, in place, as the reference).
#[allow(clippy::too_many_arguments)]
fn sharpen_leaf(
    model: &EdgeForestModel<'_>,
    leaf: usize,
    segments: usize,
    colour: &[u16],
    pw: usize,
    ph: usize,
    window: usize,
    sharpen: u8,
    seg: &mut [u8; SEG_LEN],
    stats: &mut SegmentStats,
    tables: &PixelTables,
) {
    let g = model.out();
    let gg = g + 2;
    let n = pw * ph;
    let src = model.segmentation(leaf);
    for (i, row) in src.chunks_exact(g).enumerate().take(g) {
        let at = (i + 1) * gg + 1;
        seg[at..at + g].copy_from_slice(row);
    }
    // The window's rows of the three colour planes (empty, so reading 0, if ever outside).
    let plane = |k: usize| {
        let start = k * n + window;
        colour.get(start..start + (g - 1) * pw + g).unwrap_or(&[])
    };
    let planes = [plane(0), plane(1), plane(2)];
    let px = |o: usize, k: usize| planes[k].get(o).map_or(0, |&v| i64::from(v));
    let segments = segments.min(MAX_SEGMENTS);
    let SegmentStats {
        sums,
        counts,
        means,
    } = stats;
    // Only the leaf's own segments are reset: clearing all 256 per leaf would dominate. The
    // count of `OUTSIDE` (never a label) stays 0.
    sums[..segments].fill([0; 3]);
    counts[..segments].fill(0);
    for i in (0..g).step_by(2) {
        for j in (0..g).step_by(2) {
            let s = usize::from(seg[((i + 1) * gg + j + 1) & SEG_MASK]);
            let o = i * pw + j;
            counts[s] += 1;
            for (k, sum) in sums[s].iter_mut().enumerate() {
                *sum += px(o, k) as u64;
            }
        }
    }
    // Means in Q8.8, rounded; a segment without samples is never chosen.
    for s in 0..segments {
        let c = counts[s];
        for k in 0..3 {
            means[s][k] = (sums[s][k] + c / 2).checked_div(c).unwrap_or(0) as i64;
        }
    }
    for &p in model.bands(leaf, 0, usize::from(sharpen).min(BANDS)) {
        let p = usize::from(p);
        let q = usize::from(tables.seg[p]);
        // Left, right, up, down; `OUTSIDE` for a neighbour outside the window.
        let labels = [q - 1, q + 1, q - gg, q + gg].map(|n| seg[n & SEG_MASK]);
        let first = if labels[0] != OUTSIDE {
            labels[0]
        } else if labels[1] != OUTSIDE {
            labels[1]
        } else {
            labels[2]
        };
        // One neighbouring label (the common case away from the boundary): it wins if it has
        // samples, with no distance to compute.
        if labels.iter().all(|&l| l == first || l == OUTSIDE) {
            if counts[usize::from(first)] > 0 {
                seg[q & SEG_MASK] = first;
            }
            continue;
        }
        let o = tables.colour[p];
        let v = [0, 1, 2].map(|k| px(o, k));
        let mut best: Option<(i64, u8)> = None;
        for s in labels {
            // Outside labels have no samples; a segment without samples is never chosen; a
            // label seen before cannot win again (strictly smaller distance needed).
            if counts[usize::from(s)] == 0 {
                continue;
            }
            let m = means[usize::from(s)];
            let e: i64 = (0..3).map(|k| (m[k] - v[k]) * (m[k] - v[k])).sum();
            if best.is_none_or(|b| e < b.0) {
                best = Some((e, s));
            }
        }
        if let Some((_, s)) = best {
            seg[q & SEG_MASK] = s;
        }
    }
}

/// Normalises the votes and crops the padding: the `width` x `height` frame's edge strength
/// in **Q1.15** (saturating), written into `out`.
pub fn normalise(
    model: &EdgeForestModel<'_>,
    votes: ImageView<'_, u16>,
    sharpen: u8,
    width: usize,
    height: usize,
    out: &mut [u16],
) -> Result<(), Error> {
    let g = model.out();
    let off = pad::PAD - (IMAGE_PATCH - g) / 2;
    if votes.width() < off + width || votes.height() < off + height {
        return Err(Error::SizeMismatch {
            expected: (off + width, off + height),
            got: (votes.width(), votes.height()),
        });
    }
    if out.len() < width * height {
        return Err(Error::BufferTooSmall {
            needed: width * height,
            got: out.len(),
        });
    }
    let (kn, kd) = match SHARPEN_GAIN.get(usize::from(sharpen)) {
        Some(&k) => k,
        None => return Err(Error::ParameterOutOfRange),
    };
    let num = (1u64 << 15) * (STRIDE * STRIDE) as u64 * kn;
    let den = (g * g * model.trees_per_location()) as u64 * kd;
    for y in 0..height {
        let Some(row) = votes.row(y + off) else {
            return Err(Error::EmptyImage);
        };
        for (o, &v) in out[y * width..(y + 1) * width]
            .iter_mut()
            .zip(&row[off..off + width])
        {
            *o = ((u64::from(v) * num + den / 2) / den).min(u64::from(u16::MAX)) as u16;
        }
    }
    Ok(())
}

/// Smooths the normalised map (Q1.15) with the triangle of radius 1 and converts it to the
/// final **Q0.16** edge map (saturating at 65535).
pub fn finish(
    normalised: ImageView<'_, u16>,
    tmp: &mut [u32],
    out: &mut [u16],
) -> Result<(), Error> {
    let n = normalised.width() * normalised.height();
    triangle::smooth(normalised, EDGE_SMOOTH_RADIUS, tmp, out)?;
    for v in &mut out[..n] {
        *v = v.saturating_mul(2);
    }
    Ok(())
}

/// Edge map of one scale: the steps from padding to [`finish`], into `out` (Q0.16).
pub fn detect_single(
    model: &EdgeForestModel<'_>,
    config: &EdgeConfig,
    rgb: ImageView<'_, [u8; 3]>,
    scratch: &mut [u8],
    out: &mut [u16],
) -> Result<(), Error> {
    let (w, h) = (rgb.width(), rgb.height());
    if too_large(w, h) {
        return Err(Error::ParameterOutOfRange);
    }
    if config.sharpen > 2 {
        return Err(Error::ParameterOutOfRange);
    }
    let needed = single_len(config, w, h);
    if scratch.len() < needed {
        return Err(Error::BufferTooSmall {
            needed,
            got: scratch.len(),
        });
    }
    if out.len() < w * h {
        return Err(Error::BufferTooSmall {
            needed: w * h,
            got: out.len(),
        });
    }
    let (pw, ph) = pad::padded_size(w, h);
    let (vw, vh) = vote_size(pw, ph, model.out());
    let mut arena = Arena::new(scratch);
    // Written in full by `pad::pad` below.
    let padded: &mut [[u8; 3]] = arena.take_uncleared(pw * ph)?;
    // `compute_into` carves (and zeroes) its planes from these bytes itself.
    let chn_out: &mut [u8] = arena.take_uncleared(channels::output_len(pw, ph))?;
    let tmp: &mut [u32] = arena.take(triangle::scratch_len(pw, 1))?;
    let work = arena.rest();

    pad::pad(rgb, padded)?;
    let padded = ImageView::new(&*padded, pw, ph)?;
    let ch = channels::compute_into(padded, &mut *work, chn_out)?;
    // The channels' working planes are free again: the votes' buffers live there.
    let mut arena = Arena::new(work);
    let colour: &mut [u16] = if config.sharpen > 0 {
        arena.take(3 * pw * ph)?
    } else {
        &mut []
    };
    // `votes` clears its map itself; `normalise` writes every pixel of `norm`.
    let vote_map: &mut [u16] = arena.take_uncleared(vw * vh)?;
    let norm: &mut [u16] = arena.take_uncleared(w * h)?;
    if config.sharpen > 0 {
        let plane: &mut [u16] = arena.take(pw * ph)?;
        smooth_rgb(padded, tmp, plane, colour)?;
    }
    votes(model, &ch, colour, config.sharpen, vote_map)?;
    normalise(
        model,
        ImageView::new(&*vote_map, vw, vh)?,
        config.sharpen,
        w,
        h,
        norm,
    )?;
    finish(ImageView::new(&*norm, w, h)?, tmp, out)
}

/// Bilinear resampling of an RGB frame to `dw` x `dh` (pixel centres aligned, Q16.16
/// positions, rounded): at exactly half size this is the 2x2 average.
pub fn resize_rgb(
    src: ImageView<'_, [u8; 3]>,
    dw: usize,
    dh: usize,
    dst: &mut [[u8; 3]],
) -> Result<(), Error> {
    if dst.len() < dw * dh {
        return Err(Error::BufferTooSmall {
            needed: dw * dh,
            got: dst.len(),
        });
    }
    let (sw, sh) = (src.width(), src.height());
    // `bilinear`'s arithmetic per channel, with the column positions tabled per chunk of
    // columns and the row position computed once per row (no divisions per pixel).
    const CHUNK: usize = 256;
    let mut cols = [(0usize, 0usize, 0u64); CHUNK];
    for c0 in (0..dw).step_by(CHUNK) {
        let n = CHUNK.min(dw - c0);
        for (i, c) in cols.iter_mut().take(n).enumerate() {
            *c = source_pos(c0 + i, sw, dw);
        }
        for y in 0..dh {
            let (y0, y1, fy) = source_pos(y, sh, dh);
            let (r0, r1) = (src.row(y0), src.row(y1));
            let at = |r: Option<&[[u8; 3]]>, x: usize| r.and_then(|r| r.get(x)).copied();
            let row = &mut dst[y * dw + c0..y * dw + c0 + n];
            for (d, &(x0, x1, fx)) in row.iter_mut().zip(&cols[..n]) {
                let (a, b, c, e) = (at(r0, x0), at(r0, x1), at(r1, x0), at(r1, x1));
                for (k, o) in d.iter_mut().enumerate() {
                    let ch = |p: Option<[u8; 3]>| p.map_or(0, |p| u64::from(p[k]));
                    let v = ch(a) * (65536 - fx) * (65536 - fy)
                        + ch(b) * fx * (65536 - fy)
                        + ch(c) * (65536 - fx) * fy
                        + ch(e) * fx * fy;
                    *o = ((v + (1 << 31)) >> 32) as u8;
                }
            }
        }
    }
    Ok(())
}

/// Bilinear resampling of a `u16` plane to `dw` x `dh` (as [`resize_rgb`]); the format
/// carries through.
pub fn resize(src: ImageView<'_, u16>, dw: usize, dh: usize, dst: &mut [u16]) -> Result<(), Error> {
    if dst.len() < dw * dh {
        return Err(Error::BufferTooSmall {
            needed: dw * dh,
            got: dst.len(),
        });
    }
    let (sw, sh) = (src.width(), src.height());
    if (sw, sh) == (dw, dh) {
        // At the same size every source position is a whole pixel (weights 1 and 0): the
        // resampling is the identity, and the rows are copied.
        for (d, r) in dst.chunks_exact_mut(dw.max(1)).zip(src.rows()) {
            d.copy_from_slice(r);
        }
        return Ok(());
    }
    // The same arithmetic as `bilinear`, with the column positions tabled per chunk of
    // columns and the row position computed once per row (no divisions per pixel). When a
    // chunk's source columns fit [`BLEND`], the two source rows are blended first:
    // a(1 − fx)(1 − fy) + b·fx(1 − fy) + c(1 − fx)fy + d·fx·fy
    //   = (1 − fx)(a(1 − fy) + c·fy) + fx(b(1 − fy) + d·fy),
    // the same integer, with each blended value below 2^32 (weights sum to 2^16).
    const CHUNK: usize = 256;
    const BLEND: usize = 1024;
    let mut cols = [(0usize, 0usize, 0u64); CHUNK];
    let mut blend = [0u32; BLEND];
    for c0 in (0..dw).step_by(CHUNK) {
        let n = CHUNK.min(dw - c0);
        for (i, c) in cols.iter_mut().take(n).enumerate() {
            *c = source_pos(c0 + i, sw, dw);
        }
        let lo = cols[0].0;
        let span = cols[n - 1].1 + 1 - lo;
        for y in 0..dh {
            let (y0, y1, fy) = source_pos(y, sh, dh);
            let (r0, r1) = (src.row(y0), src.row(y1));
            let row = &mut dst[y * dw + c0..y * dw + c0 + n];
            let at =
                |r: Option<&[u16]>, x: usize| r.and_then(|r| r.get(x)).map_or(0, |&v| u64::from(v));
            if span <= BLEND {
                for (k, t) in blend.iter_mut().take(span).enumerate() {
                    *t = (at(r0, lo + k) * (65536 - fy) + at(r1, lo + k) * fy) as u32;
                }
                let bl = |x: usize| blend.get(x - lo).map_or(0, |&t| u64::from(t));
                for (d, &(x0, x1, fx)) in row.iter_mut().zip(&cols[..n]) {
                    let v = bl(x0) * (65536 - fx) + bl(x1) * fx;
                    *d = ((v + (1 << 31)) >> 32) as u16;
                }
                continue;
            }
            for (d, &(x0, x1, fx)) in row.iter_mut().zip(&cols[..n]) {
                let v = at(r0, x0) * (65536 - fx) * (65536 - fy)
                    + at(r0, x1) * fx * (65536 - fy)
                    + at(r1, x0) * (65536 - fx) * fy
                    + at(r1, x1) * fx * fy;
                *d = ((v + (1 << 31)) >> 32) as u16;
            }
        }
    }
    Ok(())
}

/// Source position of destination index `x` in a `s` → `d` resampling: the two neighbours
/// and the fraction (Q0.16) of the second, as [`bilinear`] computes them.
fn source_pos(x: usize, s: usize, d: usize) -> (usize, usize, u64) {
    // Source coordinate (x + 1/2) · s / d − 1/2 in Q16.16, clamped to the image.
    // In u64: the products overflow a 32-bit usize for large frames.
    let (x, s64, d) = (x as u64, s as u64, d.max(1) as u64);
    let p = (((2 * x + 1) * s64) << 16) / (2 * d);
    let p = p.saturating_sub(1 << 15).min(s64.saturating_sub(1) << 16);
    let i0 = (p >> 16) as usize;
    (i0, (i0 + 1).min(s.saturating_sub(1)), p & 0xFFFF)
}

/// The value at destination pixel (x, y) of a `sw` x `sh` → `dw` x `dh` bilinear resampling.
fn bilinear(
    sw: usize,
    sh: usize,
    dw: usize,
    dh: usize,
    x: usize,
    y: usize,
    at: impl Fn(usize, usize) -> u64,
) -> u64 {
    let (x0, x1, fx) = source_pos(x, sw, dw);
    let (y0, y1, fy) = source_pos(y, sh, dh);
    let v = at(x0, y0) * (65536 - fx) * (65536 - fy)
        + at(x1, y0) * fx * (65536 - fy)
        + at(x0, y1) * (65536 - fx) * fy
        + at(x1, y1) * fx * fy;
    (v + (1 << 31)) >> 32
}

/// The whole detector: edge map of `rgb` into `out` (`width · height`, **u16 Q0.16**, thinned
/// when `config.thin`), in `scratch` of at least [`detect_scratch_len`] bytes.
pub fn detect(
    model: &EdgeForestModel<'_>,
    config: &EdgeConfig,
    rgb: ImageView<'_, [u8; 3]>,
    scratch: &mut [u8],
    out: &mut [u16],
) -> Result<(), Error> {
    let (w, h) = (rgb.width(), rgb.height());
    if too_large(w, h) || config.sharpen > 2 {
        return Err(Error::ParameterOutOfRange);
    }
    let n = w * h;
    let needed = detect_scratch_len(config, w, h);
    if scratch.len() < needed {
        return Err(Error::BufferTooSmall {
            needed,
            got: scratch.len(),
        });
    }
    if out.len() < n {
        return Err(Error::BufferTooSmall {
            needed: n,
            got: out.len(),
        });
    }
    let mut arena = Arena::new(scratch);
    if !config.thin {
        return edge_map(model, config, rgb, &mut arena, &mut out[..n]);
    }
    let edges: &mut [u16] = arena.take(n)?;
    let stage = arena.rest();
    edge_map(model, config, rgb, &mut Arena::new(&mut *stage), edges)?;
    // The edge map's buffers are done with: thinning reuses their memory.
    let mut arena = Arena::new(stage);
    let o: &mut [u16] = arena.take(n)?;
    let os = arena.take::<u8>(orient::scratch_len(w, h))?;
    let ev = ImageView::new(&*edges, w, h)?;
    orient::orientation(ev, os, o)?;
    nms::suppress(ev, ImageView::new(&*o, w, h)?, &config.nms, out)?;
    Ok(())
}

/// The unthinned edge map (one scale or the average of [`SCALES`]) into `edges`.
fn edge_map(
    model: &EdgeForestModel<'_>,
    config: &EdgeConfig,
    rgb: ImageView<'_, [u8; 3]>,
    arena: &mut Arena<'_>,
    edges: &mut [u16],
) -> Result<(), Error> {
    let (w, h) = (rgb.width(), rgb.height());
    if !config.multiscale {
        // Scratch for `detect_single`, which carves its own buffers from it.
        let single = arena.take_uncleared::<u8>(single_len(config, w, h))?;
        return detect_single(model, config, rgb, single, edges);
    }
    let acc: &mut [u32] = arena.take(w * h)?;
    let most = SCALES.iter().fold(0, |most, &(num, den)| {
        let (sw, sh) = scaled_size(w, h, num, den);
        most.max(
            bytes_for::<[u8; 3]>(sw * sh) + bytes_for::<u16>(sw * sh) + single_len(config, sw, sh),
        )
    });
    let region = arena.take::<u8>(most)?;
    for &(num, den) in &SCALES {
        let (sw, sh) = scaled_size(w, h, num, den);
        let mut sub = Arena::new(&mut *region);
        let img: &mut [[u8; 3]] = sub.take(sw * sh)?;
        let e: &mut [u16] = sub.take(sw * sh)?;
        resize_rgb(rgb, sw, sh, img)?;
        let single = sub.take::<u8>(single_len(config, sw, sh))?;
        detect_single(model, config, ImageView::new(&*img, sw, sh)?, single, e)?;
        let ev = ImageView::new(&*e, sw, sh)?;
        for y in 0..h {
            for x in 0..w {
                acc[y * w + x] += bilinear(sw, sh, w, h, x, y, |xx, yy| {
                    ev.get(xx, yy).map_or(0, u64::from)
                }) as u32;
            }
        }
    }
    let k = SCALES.len() as u32;
    for (o, &a) in edges.iter_mut().zip(acc.iter()) {
        *o = ((a + k / 2) / k) as u16;
    }
    Ok(())
}

#[cfg(test)]
pub(crate) mod tests {
    extern crate std;
    use super::*;
    use crate::edge_forest::features::{tap, Tap, FEATURES};
    use crate::edge_forest::model::{CHANNEL_FORMAT, HEADER_LEN, SECTION_VERSION, SHRINK};
    use std::{vec, vec::Vec};

    /// An `EDGF` section of one tree that is one leaf (`segments`, a g x g `segmentation`,
    /// three `bands`).
    pub(crate) fn one_leaf_section(
        g: usize,
        segments: u8,
        segmentation: &[u8],
        bands: &[Vec<u8>; 3],
    ) -> Vec<u8> {
        let pool: usize = bands.iter().map(Vec::len).sum();
        let mut d = Vec::new();
        let u16s = |d: &mut Vec<u8>, v: usize| d.extend_from_slice(&(v as u16).to_le_bytes());
        let u32s = |d: &mut Vec<u8>, v: usize| d.extend_from_slice(&(v as u32).to_le_bytes());
        u32s(&mut d, SECTION_VERSION as usize);
        u32s(&mut d, CHANNEL_FORMAT as usize);
        for v in [
            IMAGE_PATCH,
            g,
            SHRINK,
            STRIDE,
            crate::channels::CHANNELS,
            CELLS,
            1,
            1,
        ] {
            u16s(&mut d, v);
        }
        for v in [FEATURES, 1, 1, pool] {
            u32s(&mut d, v);
        }
        u16s(&mut d, BANDS);
        u16s(&mut d, 0);
        u32s(&mut d, 0);
        assert_eq!(d.len(), HEADER_LEN);
        // Tree starts 0, 1; the node: leaf 0.
        for v in [0, 1, 0, 0, 0] {
            u32s(&mut d, v);
        }
        let mut at = 0;
        u32s(&mut d, 0);
        for b in bands {
            at += b.len();
            u32s(&mut d, at);
        }
        d.push(segments);
        d.extend_from_slice(segmentation);
        for b in bands {
            d.extend_from_slice(b);
        }
        d
    }

    /// The vote map of one frame (a padded `w` x `h` of test colours) under `section`.
    fn frame_votes(section: &[u8], w: usize, h: usize, seed: u32, sharpen: u8) -> Vec<u16> {
        let model = EdgeForestModel::parse(section).expect("hand-built section parses");
        let mut s = seed;
        let rgb: Vec<[u8; 3]> = (0..w * h)
            .map(|i| {
                s = s.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
                let (x, y) = (i % w, i / w);
                let step = if (x + 2 * y) % 23 < 11 { 40 } else { 170 };
                [
                    step + (s >> 29) as u8,
                    (s >> 24) as u8,
                    if x % 7 < 3 { 20 } else { 90 },
                ]
            })
            .collect();
        let view = ImageView::new(&rgb, w, h).expect("view");
        let mut tmp = vec![0u32; triangle::scratch_len(w, 1)];
        let mut plane = vec![0u16; w * h];
        let mut colour = vec![0u16; 3 * w * h];
        smooth_rgb(view, &mut tmp, &mut plane, &mut colour).expect("colour");
        let mut scratch = vec![0u8; channels::scratch_len(w, h)];
        let ch = channels::compute(view, &mut scratch).expect("channels");
        let (vw, vh) = vote_size(w, h, model.out());
        let mut v = vec![0u16; vw * vh];
        votes(&model, &ch, &colour, sharpen, &mut v).expect("votes");
        v
    }

    /// The two-segment path (bit rows, one dot product, row votes when the bands cover the
    /// edges) against the general one: the same leaf declared with 3 segments (label 2
    /// unused, so never sampled nor chosen) takes the general path and must vote the same,
    /// for random segmentations, both with ring bands (covering) and with random, repeating
    /// band pixels (not covering), g = 16 and g = 8, sharpening 1 and 2.
    #[test]
    fn two_segment_leaves_vote_as_the_general_path() {
        let mut s = 12345u32;
        let mut next = |n: u32| {
            s = s.wrapping_mul(1_103_515_245).wrapping_add(12345);
            (s >> 8) % n
        };
        let (mut covering, mut tested) = (0, 0);
        for case in 0..48 {
            let g = if case % 3 == 2 { 8 } else { 16 };
            let (a, b, c) = (next(7) as i32 - 3, next(7) as i32 - 3, next(40) as i32 - 20);
            let noisy = case % 4 == 3;
            let seg: Vec<u8> = (0..g * g)
                .map(|p| {
                    let (i, j) = ((p / g) as i32, (p % g) as i32);
                    let line = a * (i - g as i32 / 2) + b * (j - g as i32 / 2) > c / 4;
                    u8::from(line ^ (noisy && next(5) == 0))
                })
                .collect();
            if seg.iter().all(|&l| l == seg[0]) {
                continue;
            }
            tested += 1;
            let bands: [Vec<u8>; 3] = if case % 2 == 0 {
                // Rings: the edges, then two dilations, each in a shuffled order.
                let at = |r: &rows::BitRows, p: usize| r[p / g + 1] >> (p % g + 1) & 1 != 0;
                let e = rows::edge_rows(&rows::label_rows(&seg, g), g);
                let e1 = rows::grow(&e, g);
                let e2 = rows::grow(&e1, g);
                let mut out = [Vec::new(), Vec::new(), Vec::new()];
                for p in 0..g * g {
                    let k = if at(&e, p) {
                        0
                    } else if at(&e1, p) {
                        1
                    } else if at(&e2, p) {
                        2
                    } else {
                        3
                    };
                    if let Some(band) = out.get_mut(k) {
                        band.push(p as u8);
                    }
                }
                for band in &mut out {
                    for i in (1..band.len()).rev() {
                        band.swap(i, next(i as u32 + 1) as usize);
                    }
                }
                out
            } else {
                [0, 1, 2].map(|_| (0..next(40)).map(|_| next((g * g) as u32) as u8).collect())
            };
            let two = one_leaf_section(g, 2, &seg, &bands);
            let three = one_leaf_section(g, 3, &seg, &bands);
            let model = EdgeForestModel::parse(&two).expect("parses");
            covering += usize::from(model.votes_cover_edges(2));
            for sharpen in [1u8, 2] {
                let (w, h) = (40 + 2 * (case % 3), 36 + case % 5);
                let want = frame_votes(&three, w, h, case as u32, sharpen);
                assert!(want.iter().any(|&v| v > 0), "case {case}: some votes");
                assert_eq!(
                    frame_votes(&two, w, h, case as u32, sharpen),
                    want,
                    "case {case}, sharpen {sharpen}"
                );
            }
        }
        // Both vote paths ran: the ring bands cover, the random ones (with repeats) not.
        assert!(tested >= 40, "{tested} two-label segmentations");
        assert!((15..=30).contains(&covering), "{covering} covering leaves");
    }

    /// An `EDGF` section of random trees of uneven depth (g = 8, one-segment leaves, a
    /// random band 0 of up to 12 pixels, possibly repeated): node records in breadth-first
    /// order, children allocated as a pair at the end.
    fn random_forest_section(trees: usize, seed: u32) -> Vec<u8> {
        let mut s = seed;
        let mut next = |n: u32| {
            s = s.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
            (s >> 8) % n
        };
        let (mut nodes, mut starts, mut leaves) = (Vec::new(), vec![0usize], 0u32);
        for _ in 0..trees {
            let root = nodes.len();
            // (depth) per node still to decide, in allocation order.
            let mut depth = vec![0u32];
            nodes.push((0u32, 0i32, 0u32));
            let mut i = 0;
            while i < depth.len() {
                let d = depth[i];
                if d < 9 && (d < 2 || next(4) != 0) {
                    let child = nodes.len();
                    let f = next(FEATURES as u32);
                    nodes[root + i] = (f, next(4000) as i32 - 2000, child as u32);
                    nodes.push((0, 0, 0));
                    nodes.push((0, 0, 0));
                    depth.extend([d + 1, d + 1]);
                } else {
                    nodes[root + i] = (leaves, 0, 0);
                    leaves += 1;
                }
                i += 1;
            }
            starts.push(nodes.len());
        }
        let g = 8;
        let mut d = Vec::new();
        let u16s = |d: &mut Vec<u8>, v: usize| d.extend_from_slice(&(v as u16).to_le_bytes());
        let u32s = |d: &mut Vec<u8>, v: usize| d.extend_from_slice(&(v as u32).to_le_bytes());
        u32s(&mut d, SECTION_VERSION as usize);
        u32s(&mut d, CHANNEL_FORMAT as usize);
        let channels = crate::channels::CHANNELS;
        for v in [
            IMAGE_PATCH,
            g,
            SHRINK,
            STRIDE,
            channels,
            CELLS,
            trees,
            4.min(trees),
        ] {
            u16s(&mut d, v);
        }
        let bands: Vec<Vec<u8>> = (0..leaves)
            .map(|_| (0..next(13)).map(|_| next((g * g) as u32) as u8).collect())
            .collect();
        let pool: usize = bands.iter().map(Vec::len).sum();
        for v in [FEATURES, nodes.len(), leaves as usize, pool] {
            u32s(&mut d, v);
        }
        u16s(&mut d, BANDS);
        u16s(&mut d, 0);
        u32s(&mut d, 0);
        for &v in &starts {
            u32s(&mut d, v);
        }
        for &(a, t, c) in &nodes {
            u32s(&mut d, a as usize);
            d.extend_from_slice(&t.to_le_bytes());
            u32s(&mut d, c as usize);
        }
        let mut at = 0;
        u32s(&mut d, 0);
        for band in &bands {
            at += band.len();
            for _ in 0..BANDS {
                u32s(&mut d, at);
            }
        }
        d.extend(core::iter::repeat_n(1u8, leaves as usize));
        d.extend(core::iter::repeat_n(0u8, leaves as usize * g * g));
        for band in &bands {
            d.extend_from_slice(band);
        }
        d
    }

    /// The lock-step walk reaches the leaf of the one-tree walk, for every lane, with lanes
    /// of different depths, repeated trees, and feature values that depend on the lane.
    /// `resize` (row-blended when a chunk's source columns fit, four-term otherwise) gives
    /// `bilinear`'s value at every pixel, up and down, with extreme values.
    #[test]
    fn resize_matches_bilinear() {
        let mut seed = 0x9e37_79b9_u32;
        for (sw, sh, dw, dh) in [
            (1, 1, 5, 3),
            (256, 128, 2048, 1024),
            (7, 5, 3, 2),
            (3000, 4, 300, 9),
            (1200, 3, 700, 5),
            (33, 17, 1031, 40),
            (1295, 6, 647, 3),
            // Same size: copied.
            (37, 11, 37, 11),
            (1, 1, 1, 1),
        ] {
            let src: Vec<u16> = (0..sw * sh)
                .map(|i| {
                    seed = seed.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
                    match i % 5 {
                        0 => u16::MAX,
                        1 => 0,
                        _ => (seed >> 16) as u16,
                    }
                })
                .collect();
            let view = ImageView::new(&src, sw, sh).unwrap();
            let mut out = vec![0u16; dw * dh];
            resize(view, dw, dh, &mut out).unwrap();
            for y in 0..dh {
                for x in 0..dw {
                    let want = bilinear(sw, sh, dw, dh, x, y, |xx, yy| {
                        view.get(xx, yy).map_or(0, u64::from)
                    });
                    assert_eq!(
                        u64::from(out[y * dw + x]),
                        want,
                        "{sw}x{sh} -> {dw}x{dh} at ({x}, {y})"
                    );
                }
            }
        }
    }

    /// `resize_rgb` gives `bilinear`'s value per channel at every pixel, up and down.
    #[test]
    fn resize_rgb_matches_bilinear() {
        let mut seed = 0x85eb_ca6b_u32;
        for (sw, sh, dw, dh) in [
            (1, 1, 5, 3),
            (1295, 6, 647, 3),
            (7, 5, 3, 2),
            (300, 4, 700, 9),
            (33, 17, 1031, 40),
        ] {
            let src: Vec<[u8; 3]> = (0..sw * sh)
                .map(|i| {
                    seed = seed.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
                    match i % 5 {
                        0 => [255; 3],
                        1 => [0; 3],
                        _ => [(seed >> 24) as u8, (seed >> 16) as u8, (seed >> 8) as u8],
                    }
                })
                .collect();
            let view = ImageView::new(&src, sw, sh).unwrap();
            let mut out = vec![[0u8; 3]; dw * dh];
            resize_rgb(view, dw, dh, &mut out).unwrap();
            for y in 0..dh {
                for x in 0..dw {
                    for k in 0..3 {
                        let want = bilinear(sw, sh, dw, dh, x, y, |xx, yy| {
                            view.get(xx, yy).map_or(0, |p| u64::from(p[k]))
                        });
                        assert_eq!(
                            u64::from(out[y * dw + x][k]),
                            want,
                            "{sw}x{sh} -> {dw}x{dh} at ({x}, {y}) channel {k}"
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn walk_lanes_reaches_the_leaves_of_walk() {
        for seed in 0..6u32 {
            let section = random_forest_section(7, seed);
            let model = EdgeForestModel::parse(&section).expect("random forest parses");
            let hash = |lane: usize, f: usize, k: u32| {
                let x = (f as u32 ^ (lane as u32) << 20).wrapping_mul(0x9E37_79B9) ^ k;
                (x.wrapping_mul(0x85EB_CA6B) >> 16) as i32 - 32768 / 16
            };
            let mut depths = std::collections::BTreeSet::new();
            let mut reached = std::collections::BTreeSet::new();
            for k in 0..40u32 {
                let trees = [0, 1, 2, 3].map(|l| ((k as usize) * 3 + l * (1 + k as usize % 3)) % 7);
                let got = model.walk_lanes(trees, |lane, f| hash(lane, f, k));
                for (lane, &t) in trees.iter().enumerate() {
                    let mut visits = 0;
                    let want = model.walk(t, |f| {
                        visits += 1;
                        hash(lane, f, k)
                    });
                    depths.insert(visits);
                    reached.insert(want);
                    assert_eq!(got[lane], want, "seed {seed}, case {k}, lane {lane}");
                }
                let one = model.walk_lanes([trees[0]], |_, f| hash(0, f, k));
                assert_eq!(one[0], got[0]);
                // One tree in every lane, the lanes' values equal but at one feature in
                // `every` (never, for the last case): the walks go together, then part at
                // varied depths.
                let every = [2, 3, 5, 9, 17, usize::MAX][k as usize % 6];
                let shared =
                    |lane: usize, f: usize| hash(if f % every == 0 { lane } else { 0 }, f, k);
                let together = model.walk_lanes([trees[1]; 4], shared);
                for (lane, &leaf) in together.iter().enumerate() {
                    assert_eq!(leaf, model.walk(trees[1], |f| shared(lane, f)), "case {k}");
                }
            }
            assert!(depths.len() >= 4, "walks of varied depth: {depths:?}");
            assert!(reached.len() >= 10, "{} distinct leaves", reached.len());
        }
    }

    /// `votes` (walks in lock-step over same-tree groups, tabled pairwise offsets, leaves in
    /// group order) against the plain order: every location, its trees one by one, each walk
    /// reading features tap by tap ([`crate::edge_forest::features::value`]), band 0 voted
    /// pixel by pixel (sharpen 0). Random forests, frames of random colours, tiny and odd
    /// sizes (down to one grid location, grids narrower than a group).
    #[test]
    fn votes_match_walks_in_plain_order() {
        use crate::edge_forest::features::value;
        let mut tested = 0;
        for (case, &(w, h)) in [(40, 36), (35, 47), (34, 34), (71, 40), (48, 35), (90, 53)]
            .iter()
            .enumerate()
        {
            let section = random_forest_section(3 + case % 4, 100 + case as u32);
            let model = EdgeForestModel::parse(&section).expect("random forest parses");
            let mut s = case as u32 * 7919 + 1;
            let rgb: Vec<[u8; 3]> = (0..w * h)
                .map(|i| {
                    s = s.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
                    let (x, y) = (i % w, i / w);
                    let base = if (x / 7 + y / 5) % 3 == 0 { 30 } else { 160 };
                    [base + (s >> 28) as u8, (s >> 20) as u8, (s >> 12) as u8 / 2]
                })
                .collect();
            let view = ImageView::new(&rgb, w, h).expect("view");
            let mut scratch = vec![0u8; channels::scratch_len(w, h)];
            let ch = channels::compute(view, &mut scratch).expect("channels");
            // The padded frame `votes` sees: twice the channels' size.
            let (pw, ph) = (2 * ch.width, 2 * ch.height);
            let g = model.out();
            let (vw, vh) = vote_size(pw, ph, g);
            let (gw, gh) = grid_size(pw, ph);
            let mut got = vec![0u16; vw * vh];
            votes(&model, &ch, &[], 0, &mut got).expect("votes");
            let mut want = vec![0u16; vw * vh];
            let (trees, per_loc) = (model.trees(), model.trees_per_location());
            for r in 0..gh {
                for c in 0..gw {
                    for t in 0..per_loc {
                        let tree = (((r + c) % 2) * per_loc + t) % trees;
                        let leaf = model.walk(tree, |f| value(&ch, f, r, c));
                        for &p in model.bands(leaf, 0, 1) {
                            let (i, j) = (usize::from(p) / g, usize::from(p) % g);
                            let v = &mut want[(STRIDE * r + i) * vw + STRIDE * c + j];
                            *v = v.saturating_add(1);
                        }
                    }
                }
            }
            assert!(want.iter().any(|&v| v > 0), "case {case}: some votes");
            assert_eq!(got, want, "case {case}: {w}x{h}, grid {gw}x{gh}");
            tested += 1;
        }
        assert_eq!(tested, 6);
    }

    /// A model given another count of trees per location detects exactly as a section stored
    /// with that count, the count changes the result, and counts outside 1..=T are errors.
    #[test]
    fn trees_per_location_override_equals_a_section_stored_with_it() {
        let trees = 5;
        let section = random_forest_section(trees, 77);
        let model = EdgeForestModel::parse(&section).expect("random forest parses");
        assert_eq!(model.trees_per_location(), 4);
        let (w, h) = (45, 38);
        let mut s = 12_345u32;
        let rgb: Vec<[u8; 3]> = (0..w * h)
            .map(|i| {
                s = s.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
                let base = if (i % w / 6 + i / w / 4) % 2 == 0 {
                    40
                } else {
                    190
                };
                [base + (s >> 28) as u8, (s >> 21) as u8, (s >> 13) as u8 / 3]
            })
            .collect();
        let view = ImageView::new(&rgb, w, h).expect("view");
        // Sharpen 0: the random leaves have one segment, which sharpening leaves without edges.
        let config = EdgeConfig {
            sharpen: 0,
            ..EdgeConfig::default()
        };
        let run = |m: &EdgeForestModel<'_>| {
            let mut scratch = vec![0u8; detect_scratch_len(&config, w, h)];
            let mut out = vec![0u16; w * h];
            detect(m, &config, view, &mut scratch, &mut out).expect("detect");
            out
        };
        let mut maps = Vec::new();
        for n in 1..=trees {
            let mut stored = section.clone();
            stored[22..24].copy_from_slice(&(n as u16).to_le_bytes());
            let stored = EdgeForestModel::parse(&stored).expect("patched section parses");
            let given = model.with_trees_per_location(n).expect("n in range");
            assert_eq!(given.trees_per_location(), n);
            let map = run(&given);
            assert_eq!(map, run(&stored), "{n} trees per location");
            maps.push(map);
        }
        assert!(maps.iter().any(|m| m.iter().any(|&v| v > 0)), "some edges");
        assert_ne!(maps[0], maps[trees - 1], "the count changes the map");
        for n in [0, trees + 1] {
            assert_eq!(
                model.with_trees_per_location(n).err(),
                Some(Error::ParameterOutOfRange)
            );
        }
    }

    #[test]
    fn tap_offsets_agree_with_the_feature_decoder() {
        let (w, n) = (37usize, 37 * 29);
        for f in 0..FEATURES + 2 {
            let want = match tap(f) {
                Some(Tap::Pixel { z, r, c }) => {
                    Some((false, z as usize * n + r as usize * w + c as usize, 0))
                }
                Some(Tap::Pair { z, a, b }) => Some((
                    true,
                    z as usize * n + a.0 as usize * w + a.1 as usize,
                    z as usize * n + b.0 as usize * w + b.1 as usize,
                )),
                None => None,
            };
            assert_eq!(tap_offsets(f, w, n), want, "feature {f}");
        }
    }
}
