//! Edge-box search (spec §5; Zitnick & Dollár, ECCV 2014) on one layer's occlusion edge map.
//!
//! Takes: the layer's edge map (**u16 Q0.16**, expected thin: one-pixel boundaries such as the
//! occlusion map; no suppression is run here) and its orientation (**u16, π/65536 units**, the
//! edge *normal* as [`crate::edge_forest::orient::orientation`] gives it), the layer's
//! [`LayerFrame`] and an optional [`SizePrior`]. Gives: [`Proposal`]s in **frame** pixels with
//! scores in **u32 Q16.16**, best first, after greedy NMS.
//!
//! Steps, all in integers:
//! 1. *Groups.* Pixels with `E > edge_min_mag` are chained in raster-seeded depth-first order
//!    through 8-neighbours; a chain stops growing when the summed orientation change between
//!    consecutive pixels would exceed `edge_merge_thr`. Pixels of groups with `ΣE ≤
//!    cluster_min_mag` join the 8-neighbouring strong group of most similar pixel orientation
//!    (repeated until nothing changes); the rest are dropped. Per group: magnitude `m = ΣE`
//!    (u32, Q16.16 value), centroid (Q.8 pixels, rounded), bounding box, mean normal from the
//!    magnitude-weighted double-angle sum (angle by the table arctangent of
//!    [`crate::channels::gradient::orientation`]).
//! 2. *Affinities.* Groups with pixels within 2 px (5x5) are neighbours; with `d` the centroid
//!    difference and `t` the unit tangents, `a = (|t_i·d̂|·|t_j·d̂|)^γ` — the spec's
//!    `|cos(θi−θij)cos(θj−θij)|^γ` with θ the tangent — in Q0.16 from the quarter-wave sine table
//!    of [`crate::edge_forest::nms::cos_sin`]; links below `min_affinity` are dropped.
//! 3. *Windows.* Aspect ratios `((1+α)/(2α))^i` up to `max_aspect_ratio` either way, scales with
//!    `s² = min_box_area / α^j` (so the side step is `√(1/α)`), `w = round(s·√ar)`,
//!    `h = round(s/√ar)` by integer square roots of Q48 products; position steps
//!    `max(2, ⌊b(1−α)/(1+α)⌋)`. With a prior, a window size no band admits (in frame pixels)
//!    is skipped whole, and so is every window row whose frame box the prior rejects.
//! 4. *Score* `(Σ_{anchor in b} m_i − Σ q_i m_i − Σ_{p ∈ b_in} E_p) / (2(w+h))^κ`, clamped at
//!    0. A group's *anchor* is its first pixel in raster order (a pixel of the group, not its
//!    centroid: a box holding no pixel of a group never counts it, so a closed loop around a
//!    small box no longer scores it). The first sum comes from an integral image of group
//!    magnitudes placed at their anchors, the last from an integral image of grouped pixel
//!    magnitudes over the central `⌊w/2⌋ x ⌊h/2⌋` box; `q_i` is 1 for groups with a pixel on
//!    the box's outer ring and the best product of affinities along paths from them through
//!    groups lying strictly inside the ring (max-product relaxation, links of product below
//!    `min_affinity` cut). The ring is scanned through per-row and per-column jump tables to
//!    the next label-run start, so a side costs its label runs, not its length. The
//!    normaliser is a table of `p^κ · 2^16` (κ in halves: `p^⌊k/2⌋`, times `√p` in Q16 by
//!    integer square root when k is odd).
//!
//!    Bounds skip work without changing any result: as groups are 8-connected, a group with
//!    its anchor in the box either touches the ring (weight 1, contributes 0) or lies strictly
//!    inside it, so the numerator is at most both (anchored magnitude − inner) and (grouped
//!    pixel magnitude strictly inside the ring − inner). A window is scored only when both
//!    exceed `min_score` times its normaliser; along a window row the anchored magnitude left
//!    of a column never decreases, so runs of windows that cannot pass are galloped over;
//!    a refinement move is scored only when its bounds can beat the current score. While a
//!    box is scored, its numerator only falls as groups are reached and their weights rise:
//!    the search stops once the box can no longer beat its floor (`min_score`, or the score a
//!    refinement move must beat), so only boxes that pass run the relaxation to its end.
//!    The relaxation's weights do not depend on the order groups are taken in (they are the
//!    best path products), so it takes them first in, first out, and each group's links are
//!    sorted by affinity, highest first: a group's expansion ends at its first link whose
//!    product falls below `min_affinity`.
//! 5. *Refine* every stored candidate by coordinate descent: each side moves by ± half the
//!    position step, then a quarter, … down to one pixel, keeping any move that raises the score.
//!    With `tight` (default) the refined box is then shrunk by one pixel on every side (the
//!    inside of its ring, the tightest box around the edges it scores). Neighbouring
//!    candidates' descents try the same boxes, so the candidates are refined in order of
//!    size and position, and a small direct-mapped memo keeps what was learnt of each box
//!    tried: its exact score, or a value its score cannot exceed (a box's score is a function
//!    of the box alone, so either answers a later try exactly).
//! 6. *Prior and NMS.* Refined boxes are mapped to the frame; those with score ≤ `min_score`
//!    or rejected by the prior are dropped; the rest are sorted (score descending, ties by
//!    position) and greedily suppressed at IoU ≥ β (β ← β·η after each kept box while β > ½).
//!
//! Candidates are kept in a min-heap of `max(max_candidates, capacity)` boxes by their
//! pre-refinement score; windows pushed out of a full heap count as overflow, as do kept boxes
//! beyond `out.len()`.
//!
//! Memory ([`scratch_len`]): per working pixel 4 u32 (labels; chain stack / pixel lists, then
//! the row and column jump tables as u16; raw group masses, then the group-magnitude integral
//! image; the pixel-magnitude integral image), 16 bytes, so **16 MB per Mpixel**, plus per
//! group (`max_groups`, default 8192: 0.69 MB) 84 bytes, 8 bytes per affinity link
//! (`max_affinities`, default 2^17: 1.0 MB), 24 bytes per candidate (the box, and its place
//! in the area-sorted list the NMS searches), 8 per perimeter length and the refinement's
//! memo (16 bytes per entry, half the candidate store rounded to a power of two within
//! 256..4096 entries: 64 KiB by default).
//!
//! The integral images hold `u32`: every sum is exact while the layer's grouped magnitude is
//! below 2^32 Q0.16 units (65536 full-strength pixels; the shipped bundle's layers reach at
//! most 3.9 · 10^8 on 140 synthetic frames). Past that, the magnitudes in the integral images
//! drop their lowest bits (`integral_shift`), deterministically, so the sums stay in range.

use super::prior::SizePrior;
use super::{Proposal, ProposalCount};
use crate::arena::{bytes_for, Arena};
use crate::channels::gradient::orientation as atan_angle;
use crate::edge_forest::nms::cos_sin;
use crate::layers::LayerFrame;
use crate::{Error, ImageView, Rect};

/// Largest side of a working image (coordinates are kept in u16).
pub const MAX_SIDE: usize = 16384;

/// Parameters of the search; defaults are the release's call (spec §5).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct EdgeBoxConfig {
    /// α, **u32 Q16.16** (0.65): IoU between neighbouring windows; sets the scale, aspect and
    /// position steps. Supported 0.1 ≤ α < 1.
    pub alpha: u32,
    /// β, **u32 Q16.16** (0.75 = α + 0.1, the release): NMS IoU threshold.
    pub beta: u32,
    /// η, **u32 Q16.16** (1.0): β shrinks by this factor after each kept box.
    pub eta: u32,
    /// Smallest score kept, **u32 Q16.16** (0.01).
    pub min_score: u32,
    /// Edge pixels are those above this, **u16 Q0.16** (0.1).
    pub edge_min_mag: u16,
    /// Summed orientation change ending a chain, **π/65536 units** (0.5 rad = 10430).
    pub edge_merge_thr: u32,
    /// Groups with `ΣE` at most this are merged into neighbours, **u32 Q16.16** (0.5).
    pub cluster_min_mag: u32,
    /// Largest aspect ratio either way, integer (6, the release; the paper's default is 3).
    pub max_aspect_ratio: u32,
    /// Smallest window area in working pixels (60, the release; the paper's default is 1000).
    pub min_box_area: u32,
    /// Affinity exponent γ, integer 1..=4 (2).
    pub gamma: u8,
    /// Normalisation exponent κ in halves, 0..=4 (3 = κ 1.5).
    pub kappa_halves: u8,
    /// Affinity links and path products below this are cut, **u16 Q0.16** (0.05 = 3277): an
    /// implementation bound that keeps propagation short; a cut path changes a weight by < 5 %.
    pub min_affinity: u16,
    /// Most edge groups per layer (8192; the shipped bundle's layers form at most 2.4 k on
    /// 140 synthetic frames, the plain-edge baseline 3.7 k): bounds memory. Groups past it, in
    /// raster order of their first pixel, are left ungrouped and counted
    /// ([`ProposalCount::groups_dropped`]).
    pub max_groups: u32,
    /// Most affinity links per layer (2^17; at most 5.7 k seen with the shipped bundle, 18 k
    /// with the baseline): bounds memory. Links past it are left out and counted
    /// ([`ProposalCount::links_dropped`]).
    pub max_affinities: u32,
    /// Candidate windows kept for refinement (10000, the release's maxBoxes).
    pub max_candidates: u32,
    /// Report each refined box shrunk by one pixel on every side (when at least 3 x 3), i.e.
    /// the part inside its outer ring, the tightest box around the edges it scores (true):
    /// matches inclusive object extents; the paper's box is one pixel larger all round, which
    /// costs small boxes IoU (a 10 x 5 object gives 12 x 7, IoU 0.60).
    pub tight: bool,
}

impl Default for EdgeBoxConfig {
    fn default() -> Self {
        Self {
            alpha: 42598,
            beta: 49152,
            eta: 65536,
            min_score: 655,
            edge_min_mag: 6554,
            edge_merge_thr: 10430,
            cluster_min_mag: 32768,
            max_aspect_ratio: 6,
            min_box_area: 60,
            gamma: 2,
            kappa_halves: 3,
            min_affinity: 3277,
            max_groups: 1 << 13,
            max_affinities: 1 << 17,
            max_candidates: 10_000,
            tight: true,
        }
    }
}

impl EdgeBoxConfig {
    fn validate(&self) -> Result<(), Error> {
        let ok = (6554..65536).contains(&self.alpha)
            && self.beta <= 65536
            && (1..=65536).contains(&self.eta)
            && (1..=64).contains(&self.max_aspect_ratio)
            && self.min_box_area >= 1
            && (1..=4).contains(&self.gamma)
            && self.kappa_halves <= 4
            && self.edge_merge_thr <= 65536
            && self.max_groups >= 1
            && self.max_affinities >= 1
            && self.max_candidates >= 1;
        if ok {
            Ok(())
        } else {
            Err(Error::ParameterOutOfRange)
        }
    }
}

/// One edge group.
#[derive(Clone, Copy, Debug, Default, bytemuck::Pod, bytemuck::Zeroable)]
#[repr(C)]
struct Group {
    /// ΣE, Q16.16 value (saturating).
    m: u32,
    /// Centroid, Q.8 pixels.
    cx: u32,
    cy: u32,
    /// First entry in the pixel list and pixel count.
    pstart: u32,
    pcount: u32,
    /// First affinity link and link count.
    astart: u32,
    acount: u32,
    /// Bounding box, inclusive.
    x0: u16,
    y0: u16,
    x1: u16,
    y1: u16,
    /// Anchor pixel: the group's first pixel in raster order. A box counts the group's
    /// magnitude when it holds the anchor; as groups are 8-connected, a group with its anchor
    /// in a box either lies strictly inside the box's outer ring or has a pixel on it.
    px: u16,
    py: u16,
    /// Mean normal, π/65536 units.
    o: u16,
    _pad: u16,
}

/// Accumulators of one group's statistics.
#[derive(Clone, Copy, Debug, Default, bytemuck::Pod, bytemuck::Zeroable)]
#[repr(C)]
struct Acc {
    sx: u64,
    sy: u64,
    sc: i64,
    ss: i64,
}

/// A group as box scoring reads it, with its state while one box is scored: 32 bytes, so
/// that reaching a group touches one cache line (it lives in the accumulators' memory, the
/// same size, done with by then).
#[derive(Clone, Copy, Debug, Default, bytemuck::Pod, bytemuck::Zeroable)]
#[repr(C)]
struct Node {
    /// Bounding box, inclusive, as lanes `(x0, y0, LANE_MAX − x1, LANE_MAX − y1)` with each
    /// lane's top bit set, for [`lanes_ge_topped`].
    bb: u64,
    /// Anchor pixel ([`Group::px`]).
    px: u16,
    py: u16,
    /// ΣE, Q16.16 value (saturating).
    m: u32,
    /// The group's affinity links, `astart..aend`.
    astart: u32,
    aend: u32,
    /// The group's state while boxes are scored, one word read and written at once: the
    /// tick of the box that last reached it in bits 32-63, [`QUEUED`] while it waits in that
    /// box's queue, and its weight q for that box (Q0.16, at most 2^16) in bits 0-16
    /// ([`WEIGHT`]).
    state: u64,
}

// The nodes reuse the accumulators' memory: the two must agree in size and alignment.
const _: () = assert!(
    core::mem::size_of::<Node>() == core::mem::size_of::<Acc>()
        && core::mem::align_of::<Node>() == core::mem::align_of::<Acc>()
);

/// Largest coordinate (sides are at most [`MAX_SIDE`]): 16-bit lanes of coordinates and their
/// complements to it stay below 2^15.
const LANE_MAX: u64 = MAX_SIDE as u64 - 1;

/// The top bit of each 16-bit lane.
const LANE_TOP: u64 = 0x8000_8000_8000_8000;

/// Four values below 2^15 as 16-bit lanes, `a` lowest.
fn lanes(a: u64, b: u64, c: u64, d: u64) -> u64 {
    a | b << 16 | c << 32 | d << 48
}

/// True when every lane of `a` is at least that of `b` (lanes below 2^15): lane by lane,
/// `a + 2^15 − b` lies in `1..2^16` (no borrow crosses lanes) and has its top bit set exactly
/// when `a ≥ b`. (Scoring keeps the top bits set in its nodes and calls
/// [`lanes_ge_topped`]; the tests check this form against plain comparisons.)
#[cfg(test)]
fn lanes_ge(a: u64, b: u64) -> bool {
    lanes_ge_topped(a | LANE_TOP, b)
}

/// [`lanes_ge`] of `a` given with the top bit of each lane set (`a | LANE_TOP`).
fn lanes_ge_topped(a: u64, b: u64) -> bool {
    (a - b) & LANE_TOP == LANE_TOP
}

/// The bit of [`Node::state`] set while the group waits in the queue.
const QUEUED: u64 = 1 << 20;

/// The bits of [`Node::state`] holding the weight (at most 2^16).
const WEIGHT: u64 = (1 << 17) - 1;

/// The tick of a [`Node::state`].
fn tick_of(state: u64) -> u32 {
    (state >> 32) as u32
}

/// One affinity link: neighbour group and affinity (Q0.16).
#[derive(Clone, Copy, Debug, Default, bytemuck::Pod, bytemuck::Zeroable)]
#[repr(C)]
struct Link {
    j: u32,
    a: u32,
}

/// One entry of the refinement's score memo: a box and what is known of its score.
#[derive(Clone, Copy, Debug, Default, bytemuck::Pod, bytemuck::Zeroable)]
#[repr(C)]
struct Memo {
    /// The box's `x0, y0, x1, y1` in 16 bits each ([`memo_key`]); 0 for an empty entry (no
    /// scored box has `x1 = 0`).
    key: u64,
    /// The score, **Q16.16**, when `exact` is 1, else a value the score is known not to exceed.
    val: u32,
    exact: u32,
}

/// Most entries of the refinement's score memo (a power of two; direct-mapped). Larger
/// memos answer no more of the default search's moves.
const MEMO_MAX: usize = 1 << 12;

/// Entries of the memo for a candidate store of `cands` boxes: half of it, as a power of two
/// between 256 and [`MEMO_MAX`], so that small configurations (the microcontroller build's
/// 2000 candidates) keep a small memo. Its size changes no result, only how many moves it
/// answers.
fn memo_len(cands: usize) -> usize {
    (cands / 2).next_power_of_two().clamp(1 << 8, MEMO_MAX)
}

/// The memo key of a box (sides are at most [`MAX_SIDE`] < 2^16).
fn memo_key(b: &B) -> u64 {
    (b.x0 as u64) | (b.y0 as u64) << 16 | (b.x1 as u64) << 32 | (b.y1 as u64) << 48
}

/// The memo slot of a key in a memo of `2^bits` entries (multiplicative hashing).
fn memo_slot(key: u64, bits: u32) -> usize {
    (key.wrapping_mul(0x9E37_79B9_7F4A_7C15) >> (64 - bits)) as usize
}

/// Groups the buffers are sized for.
fn group_cap(config: &EdgeBoxConfig, n: usize) -> usize {
    (config.max_groups as usize).min(n)
}

/// Candidate store size.
fn cand_cap(config: &EdgeBoxConfig, capacity: usize) -> usize {
    (config.max_candidates as usize).max(capacity)
}

/// Scratch bytes [`propose`] needs for a `width` x `height` working image and `capacity`
/// output boxes (0 for sizes past [`MAX_SIDE`]).
pub fn scratch_len(config: &EdgeBoxConfig, width: usize, height: usize, capacity: usize) -> usize {
    if width > MAX_SIDE || height > MAX_SIDE {
        return 0;
    }
    let n = width * height;
    let ni = (width + 1) * (height + 1);
    let g = group_cap(config, n) + 1;
    2 * bytes_for::<u32>(n + 1)
        + 2 * bytes_for::<u32>(ni)
        + bytes_for::<Group>(g)
        + bytes_for::<Acc>(g)
        + 2 * bytes_for::<u32>(g)
        + bytes_for::<Link>(config.max_affinities as usize)
        + bytes_for::<u64>(2 * (width + height) + 1)
        + bytes_for::<Proposal>(cand_cap(config, capacity))
        + bytes_for::<u32>(cand_cap(config, capacity))
        + bytes_for::<Memo>(memo_len(cand_cap(config, capacity)))
}

/// Smallest difference of two orientations mod π, π/65536 units.
fn odiff(a: u16, b: u16) -> u32 {
    let d = u32::from(a.wrapping_sub(b));
    d.min(65536 - d)
}

/// Integer square root of a u128 (floor), by Newton's method from above.
fn isqrt128(n: u128) -> u128 {
    if n < 2 {
        return n;
    }
    let bits = 128 - n.leading_zeros();
    let mut x = 1u128 << bits.div_ceil(2);
    loop {
        let y = (x + n / x) >> 1;
        if y >= x {
            return x;
        }
        x = y;
    }
}

/// (cos 2O, sin 2O) in Q0.16 for an orientation O in π/65536 units.
fn cos_sin_double(o: u16) -> (i64, i64) {
    let d = u32::from(o) * 2;
    if d < 65536 {
        cos_sin(d as u16)
    } else {
        let (c, s) = cos_sin((d - 65536) as u16);
        (-c, -s)
    }
}

/// The half angle of the vector (`c`, `s`) in [0, 2π), i.e. an orientation in [0, π), π/65536
/// units.
fn half_angle(c: i64, s: i64) -> u16 {
    let mut c = c;
    let mut s = s;
    while c.unsigned_abs() > (i32::MAX as u64) || s.unsigned_abs() > (i32::MAX as u64) {
        c >>= 1;
        s >>= 1;
    }
    if s == 0 {
        return if c < 0 { 32768 } else { 0 };
    }
    let psi = u32::from(atan_angle(c as i32, s as i32));
    let phi = if s < 0 { psi + 65536 } else { psi };
    (phi / 2) as u16
}

/// A box in working pixels, half-open.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct B {
    x0: usize,
    y0: usize,
    x1: usize,
    y1: usize,
}

impl B {
    fn rect(&self) -> Rect {
        Rect::new(
            self.x0 as u32,
            self.y0 as u32,
            (self.x1 - self.x0) as u32,
            (self.y1 - self.y0) as u32,
        )
    }
    fn from_proposal(p: &Proposal) -> Self {
        let (x0, y0) = (p.x as usize, p.y as usize);
        B {
            x0,
            y0,
            x1: x0 + p.w as usize,
            y1: y0 + p.h as usize,
        }
    }
}

/// Box sum of an integral image with row length `w + 1` whose entries hold the magnitudes
/// shifted right by `shift` ([`integral_shift`]), shifted back. The entries are below 2^32 and
/// so is every box sum: the `u32` arithmetic is exact modulo 2^32, hence exact.
#[inline]
fn box_sum(ii: &[u32], w1: usize, b: &B, shift: u32) -> u64 {
    let at = |x: usize, y: usize| ii.get(y * w1 + x).copied().unwrap_or(0);
    let v = at(b.x1, b.y1)
        .wrapping_add(at(b.x0, b.y0))
        .wrapping_sub(at(b.x1, b.y0))
        .wrapping_sub(at(b.x0, b.y1));
    u64::from(v) << shift
}

/// The right shift that keeps the integral images in `u32`: 0 (every sum exact) while the
/// layer's grouped magnitude `total` (Q0.16 units) is below 2^32, i.e. 65536 full-strength
/// pixels; above, the fewest bits that bring it below (sums then lose those low bits of each
/// pixel's and group's magnitude).
fn integral_shift(total: u64) -> u32 {
    (64 - total.leading_zeros()).saturating_sub(32)
}

/// Everything box scoring reads and the per-box work buffers.
struct Scorer<'s> {
    w: usize,
    h: usize,
    lab: &'s [u32],
    /// Per pixel: the column of the first label-run start at or right of it in its row
    /// (`u16::MAX` if none); a run start is a labelled pixel whose left neighbour differs.
    nr: &'s [u16],
    /// Per pixel, column-major (index `x·h + y`): the row of the first label-run start at or
    /// below it in its column (`u16::MAX` if none).
    nd: &'s [u16],
    links: &'s [Link],
    gi: &'s [u32],
    pi: &'s [u32],
    /// [`integral_shift`] of `gi` and `pi`.
    shift: u32,
    den: &'s [u64],
    min_affinity: u32,
    /// Per group: what scoring reads, the box it was last reached for, whether it is queued,
    /// its weight.
    nodes: &'s mut [Node],
    queue: &'s mut [u32],
    tick: u32,
    /// What the refinement learnt of the boxes it scored ([`Scorer::score_memo`]).
    memo: &'s mut [Memo],
}

/// The max-product relaxation of one box, after its ring scan: what it reads.
struct Relax<'s> {
    links: &'s [Link],
    min_affinity: u32,
    /// The strictly-inside bound as lanes for [`lanes_ge`].
    inner: u64,
    /// The box's tick.
    tick: u32,
    /// The box is hopeless once the subtracted mass passes this.
    lim: u64,
}

impl Relax<'_> {
    /// Runs the relaxation from the `len` groups the ring scan queued (`queue[..len]`, each
    /// marked [`QUEUED`] with weight 1) and the ring's subtracted mass `sub`; gives the final
    /// subtracted mass, or `None` once it passes `lim`. `queue` has more entries than there
    /// are groups.
    ///
    /// The weights reached are those of the best path products whatever order the groups are
    /// taken in: a weight only rises, a group is queued again whenever its weight rises, and
    /// a group is expanded with its weight at that time, so at the end every link out of a
    /// group gives its neighbour no more than the weight it has (the plain fixed point of the
    /// max-product rule). The groups are taken first in, first out, and a group's links are
    /// sorted by affinity, highest first, so the first link whose product
    /// falls below `min_affinity` ends its expansion. `sub` is the sum, over the groups
    /// reached, of `⌊m_i q_i / 2^16⌋` (each rise adds the difference), a function of the final
    /// weights alone; it only grows, so "passes `lim` at some point" is "passes it at the
    /// end".
    #[inline(never)]
    fn run(&self, nodes: &mut [Node], queue: &mut [u32], len: usize, sub: u64) -> Option<u64> {
        let (links, inner, tick, lim) = (self.links, self.inner, self.tick, self.lim);
        // The state of a group reached and queued by this box, weight 0.
        let reached = u64::from(tick) << 32 | QUEUED;
        let min_affinity = u64::from(self.min_affinity);
        let cap = queue.len();
        let mut sub = sub;
        if sub > lim {
            return None;
        }
        // A ring buffer of `cap` entries at `head..tail`. Only groups marked [`QUEUED`] for
        // this box wait in it, each once, and there are fewer groups than entries: `tail`
        // never comes round to `head`, so `head == tail` is the empty queue.
        let mut head = 0usize;
        let mut tail = if len < cap { len } else { 0 };
        while head != tail {
            let i = queue.get(head).copied().unwrap_or(0) as usize;
            head = if head + 1 >= cap { 0 } else { head + 1 };
            let Some(ni) = nodes.get_mut(i) else {
                continue;
            };
            ni.state &= !QUEUED;
            let qi = ni.state & WEIGHT;
            let end = (ni.aend as usize).min(links.len());
            let start = (ni.astart as usize).min(end);
            for l in &links[start..end] {
                // The weight test first: it needs no read of the neighbour. Links are sorted
                // by affinity, highest first: the rest fall below too.
                let nq = (qi * u64::from(l.a)) >> 16;
                if nq < min_affinity {
                    break;
                }
                let j = l.j as usize;
                let Some(nj) = nodes.get_mut(j) else {
                    continue;
                };
                // A group not yet reached for this box (another box's tick) has weight 0 and
                // is not queued.
                let st = nj.state;
                let cur = if tick_of(st) == tick { st & WEIGHT } else { 0 };
                if nq <= cur {
                    continue;
                }
                // Only groups strictly inside the ring are relaxed. The weight test may come
                // first: a group outside that carries this box's tick is a ring group, of
                // weight 1, which no product exceeds.
                if !lanes_ge_topped(nj.bb, inner) {
                    continue;
                }
                nj.state = reached | nq;
                if st & !WEIGHT != reached {
                    if let Some(s) = queue.get_mut(tail) {
                        *s = j as u32;
                    }
                    tail = if tail + 1 >= cap { 0 } else { tail + 1 };
                }
                // A group strictly inside the ring has its anchor in the box.
                let m = u64::from(nj.m);
                sub += ((m * nq) >> 16) - ((m * cur) >> 16);
            }
            if sub > lim {
                return None;
            }
        }
        Some(sub)
    }
}

impl Scorer<'_> {
    /// Grouped pixel magnitude strictly inside the outer ring of `b`: with the inner-box sum
    /// subtracted, an upper bound of the score's numerator (only groups lying strictly inside
    /// the ring keep a non-zero weight).
    fn interior(&self, b: &B) -> u64 {
        if b.x1 < b.x0 + 3 || b.y1 < b.y0 + 3 {
            return 0;
        }
        let i = B {
            x0: b.x0 + 1,
            y0: b.y0 + 1,
            x1: b.x1 - 1,
            y1: b.y1 - 1,
        };
        box_sum(self.pi, self.w + 1, &i, self.shift)
    }

    /// The inner-box pixel magnitude of `b`.
    fn inner(&self, b: &B) -> u64 {
        let (bw, bh) = (b.x1 - b.x0, b.y1 - b.y0);
        let (iw, ih) = (bw / 2, bh / 2);
        let ix = b.x0 + (bw - iw) / 2;
        let iy = b.y0 + (bh - ih) / 2;
        let inner = B {
            x0: ix,
            y0: iy,
            x1: ix + iw,
            y1: iy + ih,
        };
        box_sum(self.pi, self.w + 1, &inner, self.shift)
    }

    /// Score of `b` when it can exceed `floor` (**Q16.16**), else `None`: the full scoring
    /// runs only when both magnitude bounds allow it.
    fn score_above(&mut self, b: &B, floor: u32) -> Option<u32> {
        let g = box_sum(self.gi, self.w + 1, b, self.shift);
        let p = self.inner(b);
        let ub = g.saturating_sub(p);
        let tight = ub.min(self.interior(b).saturating_sub(p));
        let lim = u128::from(floor) * u128::from(self.den(b));
        if u128::from(tight) << 16 <= lim {
            return None;
        }
        self.score_from(b, ub, floor)
    }

    /// [`Scorer::score_above`] through the memo: a box's score is a function of the box
    /// alone, so a stored exact score answers for any floor, and a stored "at most `v`"
    /// answers `None` for every floor of at least `v`; anything else is scored and stored.
    fn score_memo(&mut self, b: &B, floor: u32) -> Option<u32> {
        let key = memo_key(b);
        let slot = memo_slot(key, self.memo.len().trailing_zeros());
        if let Some(m) = self.memo.get(slot).copied() {
            if m.key == key {
                if m.exact != 0 {
                    return (m.val > floor).then_some(m.val);
                }
                if m.val <= floor {
                    return None;
                }
            }
        }
        let r = self.score_above(b, floor);
        if let Some(m) = self.memo.get_mut(slot) {
            *m = match r {
                Some(v) => Memo {
                    key,
                    val: v,
                    exact: 1,
                },
                None => Memo {
                    key,
                    val: floor,
                    exact: 0,
                },
            };
        }
        r
    }

    /// The normaliser `p^κ · 2^16` of a box.
    fn den(&self, b: &B) -> u64 {
        let p = 2 * (b.x1 - b.x0 + b.y1 - b.y0);
        self.den.get(p).copied().unwrap_or(u64::MAX).max(1)
    }

    /// Starts a new box: a fresh stamp marks the groups it reaches.
    fn next_tick(&mut self) {
        if self.tick == u32::MAX {
            for n in self.nodes.iter_mut() {
                n.state = 0;
            }
            self.tick = 0;
        }
        self.tick += 1;
    }

    /// Score of `b` given `ub`, its anchored group magnitude minus its inner-box pixel
    /// magnitude, **Q16.16**; `None` as soon as the score is certain not to exceed `floor`.
    ///
    /// The numerator `ub − Σ ⌊m_i q_i / 2^16⌋` only falls as groups are reached and their
    /// weights rise, so the search stops once it can no longer reach `floor + 1`: the weights
    /// of the boxes that pass are the full relaxation's, and so are their scores.
    fn score_from(&mut self, b: &B, ub: u64, floor: u32) -> Option<u32> {
        if ub == 0 {
            return Some(0);
        }
        let den = u128::from(self.den(b));
        // The score exceeds `floor` only if numerator · 2^16 ≥ (floor + 1) · den, i.e. the
        // numerator `ub − sub` is at least `q = ⌈(floor + 1) · den / 2^16⌉`: the box is
        // hopeless as soon as `sub > ub − q` (`sub` only grows), and from the start when
        // `ub < q`.
        let need = (u128::from(floor) + 1) * den;
        let lim = u64::try_from(need.div_ceil(1 << 16))
            .ok()
            .and_then(|q| ub.checked_sub(q))?;
        self.next_tick();
        let tick = self.tick;
        let nodes = &mut *self.nodes;
        let queue = &mut *self.queue;
        let cap = queue.len();
        let (mut len, mut sub) = (0usize, 0u64);
        // Groups with a pixel on the outer ring of the box: the first pixel of each side, then
        // the starts of label runs along it (jump tables). Each gets weight 1 (only the ring
        // reaches groups before the relaxation, so a group reached before has weight 1).
        let mut ring = |g: usize| -> u64 {
            let Some(n) = nodes.get_mut(g) else {
                return 0;
            };
            if tick_of(n.state) == tick {
                return 0;
            }
            n.state = u64::from(tick) << 32 | 65536;
            if len < cap {
                n.state |= QUEUED;
                if let Some(s) = queue.get_mut(len) {
                    *s = g as u32;
                }
                len += 1;
            }
            let (px, py) = (usize::from(n.px), usize::from(n.py));
            if px >= b.x0 && px < b.x1 && py >= b.y0 && py < b.y1 {
                u64::from(n.m)
            } else {
                0
            }
        };
        let (x0, y0, x1, y1) = (b.x0, b.y0, b.x1 - 1, b.y1 - 1);
        let (w, h) = (self.w, self.h);
        for y in [y0, y1] {
            let row = y * w;
            let (Some(lr), Some(nr)) = (self.lab.get(row..row + w), self.nr.get(row..row + w))
            else {
                break;
            };
            let mut x = x0;
            let g = lr.get(x).copied().unwrap_or(0) as usize;
            if g != 0 {
                sub += ring(g);
                if sub > lim {
                    return None;
                }
            }
            while x < x1 {
                x = usize::from(nr.get(x + 1).copied().unwrap_or(u16::MAX));
                if x > x1 {
                    break;
                }
                sub += ring(lr.get(x).copied().unwrap_or(0) as usize);
                if sub > lim {
                    return None;
                }
            }
            if y1 == y0 {
                break;
            }
        }
        if y1 > y0 + 1 {
            for x in [x0, x1] {
                let Some(nd) = self.nd.get(x * h..x * h + h) else {
                    break;
                };
                let mut y = y0 + 1;
                let g = self.lab.get(y * w + x).copied().unwrap_or(0) as usize;
                if g != 0 {
                    sub += ring(g);
                    if sub > lim {
                        return None;
                    }
                }
                while y + 1 < y1 {
                    y = usize::from(nd.get(y + 1).copied().unwrap_or(u16::MAX));
                    if y >= y1 {
                        break;
                    }
                    sub += ring(self.lab.get(y * w + x).copied().unwrap_or(0) as usize);
                    if sub > lim {
                        return None;
                    }
                }
                if x1 == x0 {
                    break;
                }
            }
        }
        // A group lies strictly inside the ring when x0 ≥ ring x0 + 1, y0 ≥ ring y0 + 1,
        // x1 ≤ ring x1 − 1 and y1 ≤ ring y1 − 1 (the ring's sides are below MAX_SIDE).
        let inner = lanes(
            x0 as u64 + 1,
            y0 as u64 + 1,
            LANE_MAX - x1 as u64 + 1,
            LANE_MAX - y1 as u64 + 1,
        );
        let relax = Relax {
            links: self.links,
            min_affinity: self.min_affinity,
            inner,
            tick,
            lim,
        };
        let sub = relax.run(nodes, queue, len, sub)?;
        let s = ub.saturating_sub(sub);
        let v = (u128::from(s) << 16) / den;
        Some(v.min(u128::from(u32::MAX)) as u32)
    }

    /// Coordinate descent on the four sides from steps (`sr`, `sc`) halving down to 1.
    fn refine(&mut self, mut b: B, mut score: u32, rs: usize, cs: usize) -> (B, u32) {
        let (mut sr, mut sc) = (rs / 2, cs / 2);
        while sr > 0 || sc > 0 {
            for side in 0..4 {
                let step = if side % 2 == 0 { sr } else { sc };
                if step == 0 {
                    continue;
                }
                for up in [false, true] {
                    let mut t = b;
                    let v = match side {
                        0 => &mut t.y0,
                        1 => &mut t.x0,
                        2 => &mut t.y1,
                        _ => &mut t.x1,
                    };
                    if up {
                        *v += step;
                    } else if *v >= step {
                        *v -= step;
                    } else {
                        continue;
                    }
                    if t.x1 > self.w || t.y1 > self.h || t.x1 < t.x0 + 2 || t.y1 < t.y0 + 2 {
                        continue;
                    }
                    if let Some(s) = self.score_memo(&t, score) {
                        if s > score {
                            score = s;
                            b = t;
                        }
                    }
                }
            }
            sr /= 2;
            sc /= 2;
        }
        (b, score)
    }
}

/// Min-heap push on `heap[..len]` by score; returns true when a box was pushed out (or `p` was
/// not stored).
fn heap_push(heap: &mut [Proposal], len: &mut usize, p: Proposal) -> bool {
    let cap = heap.len();
    if cap == 0 {
        return true;
    }
    if *len < cap {
        let mut i = *len;
        heap[i] = p;
        *len += 1;
        while i > 0 {
            let parent = (i - 1) / 2;
            if heap[parent].score <= heap[i].score {
                break;
            }
            heap.swap(parent, i);
            i = parent;
        }
        return false;
    }
    if p.score <= heap[0].score {
        return true;
    }
    heap[0] = p;
    let mut i = 0;
    loop {
        let (l, r) = (2 * i + 1, 2 * i + 2);
        let mut m = i;
        if l < cap && heap[l].score < heap[m].score {
            m = l;
        }
        if r < cap && heap[r].score < heap[m].score {
            m = r;
        }
        if m == i {
            break;
        }
        heap.swap(m, i);
        i = m;
    }
    true
}

/// A working length in frame pixels (as [`LayerFrame::to_frame`] scales sizes).
fn to_frame_len(n: usize, shift: i8) -> u32 {
    let v = if shift < 0 {
        n * 2
    } else if shift > 0 {
        n.div_ceil(2)
    } else {
        n
    };
    v as u32
}

/// Edge-box proposals of one layer: `edges` **u16 Q0.16** and `orient` (**u16, π/65536
/// units**, from [`crate::edge_forest::orient::orientation`]) of the layer's working image;
/// `frame` maps working to frame coordinates; with `prior`, boxes are kept only if it admits
/// them in frame coordinates, and window sizes (and rows) it rejects are not searched. `out`
/// receives boxes in frame coordinates, scores **Q16.16**, best first, after NMS at β; kept
/// boxes beyond `out.len()` and candidates pushed out of the candidate store are counted as
/// overflow. `scratch` needs [`scratch_len`] bytes.
pub fn propose(
    config: &EdgeBoxConfig,
    edges: ImageView<'_, u16>,
    orient: ImageView<'_, u16>,
    frame: &LayerFrame,
    prior: Option<&SizePrior<'_>>,
    scratch: &mut [u8],
    out: &mut [Proposal],
) -> Result<ProposalCount, Error> {
    propose_shifted(config, edges, orient, frame, prior, scratch, out, 0)
}

/// [`propose`] with the integral images' shift at least `min_shift` (tests reach the
/// shifted path on small maps this way).
// The loops walk several parallel per-pixel and per-group buffers by index.
#[allow(clippy::too_many_arguments, clippy::needless_range_loop)]
fn propose_shifted(
    config: &EdgeBoxConfig,
    edges: ImageView<'_, u16>,
    orient: ImageView<'_, u16>,
    frame: &LayerFrame,
    prior: Option<&SizePrior<'_>>,
    scratch: &mut [u8],
    out: &mut [Proposal],
    min_shift: u32,
) -> Result<ProposalCount, Error> {
    config.validate()?;
    let (w, h) = (edges.width(), edges.height());
    if (orient.width(), orient.height()) != (w, h) {
        return Err(Error::SizeMismatch {
            expected: (w, h),
            got: (orient.width(), orient.height()),
        });
    }
    if frame.working_size() != (w, h) {
        return Err(Error::SizeMismatch {
            expected: frame.working_size(),
            got: (w, h),
        });
    }
    if w > MAX_SIDE || h > MAX_SIDE {
        return Err(Error::ParameterOutOfRange);
    }
    let needed = scratch_len(config, w, h, out.len());
    if scratch.len() < needed {
        return Err(Error::BufferTooSmall {
            needed,
            got: scratch.len(),
        });
    }
    let n = w * h;
    let gcap = group_cap(config, n);
    let mut arena = Arena::new(scratch);
    let lab: &mut [u32] = arena.take(n + 1)?;
    let stack: &mut [u32] = arena.take(n + 1)?;
    // Sized for the group-magnitude integral image it becomes once the masses are done with.
    let rmass: &mut [u32] = arena.take((w + 1) * (h + 1))?;
    let e = |i: usize| edges.get(i % w, i / w).unwrap_or(0);
    let exy = |x: usize, y: usize| edges.get(x, y).unwrap_or(0);
    let oxy = |x: usize, y: usize| orient.get(x, y).unwrap_or(0);

    // 1. Chains.
    const UNSEEN: u32 = u32::MAX;
    for (y, row) in edges.rows().enumerate() {
        for (x, &v) in row.iter().enumerate() {
            if let Some(l) = lab.get_mut(y * w + x) {
                *l = if v > config.edge_min_mag { UNSEEN } else { 0 };
            }
        }
    }
    let mut raw = 0u32;
    for seed in 0..n {
        if lab[seed] != UNSEEN {
            continue;
        }
        raw += 1;
        lab[seed] = raw;
        let mut mass = u32::from(e(seed));
        let mut sum = 0u32;
        let mut top = 0usize;
        stack[top] = seed as u32;
        top += 1;
        'grow: while top > 0 {
            top -= 1;
            let c = stack[top] as usize;
            let (cx, cy) = (c % w, c / w);
            let oc = oxy(cx, cy);
            for (dx, dy) in NEIGHBOURS {
                let (nx, ny) = (cx as isize + dx, cy as isize + dy);
                if nx < 0 || ny < 0 || nx as usize >= w || ny as usize >= h {
                    continue;
                }
                let q = ny as usize * w + nx as usize;
                if lab[q] != UNSEEN {
                    continue;
                }
                let d = odiff(oxy(nx as usize, ny as usize), oc);
                if sum + d > config.edge_merge_thr {
                    break 'grow;
                }
                sum += d;
                lab[q] = raw;
                mass = mass.saturating_add(u32::from(exy(nx as usize, ny as usize)));
                if top < stack.len() {
                    stack[top] = q as u32;
                    top += 1;
                }
            }
        }
        rmass[raw as usize] = mass;
    }

    // Weak groups' pixels join strong neighbours.
    let strong = |r: u32, rmass: &[u32]| r != 0 && rmass[r as usize] > config.cluster_min_mag;
    let mut weak = 0usize;
    for p in 0..n {
        if lab[p] != 0 && !strong(lab[p], rmass) {
            stack[weak] = p as u32;
            weak += 1;
        }
    }
    loop {
        let mut changed = false;
        let mut keep = 0usize;
        for k in 0..weak {
            let p = stack[k] as usize;
            let (px, py) = (p % w, p / w);
            let op = oxy(px, py);
            let mut best: Option<(u32, u32)> = None;
            for (dx, dy) in NEIGHBOURS {
                let (nx, ny) = (px as isize + dx, py as isize + dy);
                if nx < 0 || ny < 0 || nx as usize >= w || ny as usize >= h {
                    continue;
                }
                let q = ny as usize * w + nx as usize;
                if !strong(lab[q], rmass) {
                    continue;
                }
                let d = odiff(oxy(nx as usize, ny as usize), op);
                if best.is_none_or(|(bd, _)| d < bd) {
                    best = Some((d, lab[q]));
                }
            }
            match best {
                Some((_, g)) => {
                    lab[p] = g;
                    changed = true;
                }
                None => {
                    stack[keep] = p as u32;
                    keep += 1;
                }
            }
        }
        weak = keep;
        if !changed {
            break;
        }
    }
    for k in 0..weak {
        let p = stack[k] as usize;
        lab[p] = 0;
    }

    // Compact ids in raster order of first appearance.
    for r in 1..=raw as usize {
        if rmass[r] > config.cluster_min_mag {
            rmass[r] = UNSEEN;
        } else {
            rmass[r] = 0;
        }
    }
    let mut ng = 0usize;
    let mut groups_dropped = 0usize;
    for p in 0..n {
        let r = lab[p] as usize;
        if r == 0 {
            continue;
        }
        if rmass[r] == UNSEEN {
            if ng < gcap {
                ng += 1;
                rmass[r] = ng as u32;
            } else {
                // No room: the group's pixels stay ungrouped, and it is counted.
                rmass[r] = 0;
                groups_dropped += 1;
            }
        }
        lab[p] = rmass[r];
    }

    // Group statistics.
    let groups: &mut [Group] = arena.take(gcap + 1)?;
    let acc: &mut [Acc] = arena.take(gcap + 1)?;
    for g in groups.iter_mut() {
        g.x0 = u16::MAX;
        g.y0 = u16::MAX;
    }
    // Grouped magnitude of the layer: it sets the integral images' shift.
    let mut total = 0u64;
    for p in 0..n {
        let g = lab[p] as usize;
        if g == 0 {
            continue;
        }
        let (x, y) = (p % w, p / w);
        let ev = u64::from(exy(x, y));
        total += ev;
        let (c2, s2) = cos_sin_double(oxy(x, y));
        let gr = &mut groups[g];
        gr.m = gr.m.saturating_add(ev as u32);
        if gr.pcount == 0 {
            gr.px = x as u16;
            gr.py = y as u16;
        }
        gr.pcount += 1;
        gr.x0 = gr.x0.min(x as u16);
        gr.y0 = gr.y0.min(y as u16);
        gr.x1 = gr.x1.max(x as u16);
        gr.y1 = gr.y1.max(y as u16);
        let a = &mut acc[g];
        a.sx += x as u64 * ev;
        a.sy += y as u64 * ev;
        a.sc += c2 * ev as i64;
        a.ss += s2 * ev as i64;
    }
    let mut start = 0u32;
    for g in 1..=ng {
        let gr = &mut groups[g];
        let a = &acc[g];
        let m = u64::from(gr.m).max(1);
        // The exact sums (not the saturated m) give the centroid.
        let mx = a.sx.checked_mul(256).map_or(0, |v| (v + m / 2) / m);
        let my = a.sy.checked_mul(256).map_or(0, |v| (v + m / 2) / m);
        gr.cx = (mx as u32).min(((w - 1) as u32) << 8);
        gr.cy = (my as u32).min(((h - 1) as u32) << 8);
        gr.o = half_angle(a.sc, a.ss);
        gr.pstart = start;
        start += gr.pcount;
    }

    // Pixel lists by group (counting sort into `stack`), cursors in `cur`.
    let cur: &mut [u32] = arena.take(gcap + 1)?;
    for g in 1..=ng {
        cur[g] = groups[g].pstart;
    }
    for p in 0..n {
        let g = lab[p] as usize;
        if g != 0 {
            let c = cur[g] as usize;
            if c < stack.len() {
                stack[c] = p as u32;
            }
            cur[g] += 1;
        }
    }

    // 2. Affinities.
    // Written front to back; a group's links are read only in its written range.
    let links: &mut [Link] = arena.take_uncleared(config.max_affinities as usize)?;
    let seen = cur;
    seen.fill(0);
    let mut nl = 0usize;
    let mut needed_links = 0usize;
    for i in 1..=ng {
        let gi = groups[i];
        let astart = nl;
        for k in gi.pstart as usize..(gi.pstart + gi.pcount) as usize {
            let p = stack.get(k).copied().unwrap_or(0) as usize;
            let (px, py) = (p % w, p / w);
            for dy in -2isize..=2 {
                for dx in -2isize..=2 {
                    let (nx, ny) = (px as isize + dx, py as isize + dy);
                    if nx < 0 || ny < 0 || nx as usize >= w || ny as usize >= h {
                        continue;
                    }
                    let j = lab[ny as usize * w + nx as usize] as usize;
                    if j == 0 || j == i || seen[j] == i as u32 {
                        continue;
                    }
                    seen[j] = i as u32;
                    let a = affinity(&gi, &groups[j], config.gamma);
                    if a < u32::from(config.min_affinity) {
                        continue;
                    }
                    needed_links += 1;
                    if let Some(l) = links.get_mut(nl) {
                        *l = Link { j: j as u32, a };
                        nl += 1;
                    }
                }
            }
        }
        // Highest affinity first: the relaxation stops a group's expansion at the first link
        // whose product falls below `min_affinity` ([`Relax::run`]).
        if let Some(own) = links.get_mut(astart..nl) {
            own.sort_unstable_by_key(|l| core::cmp::Reverse(l.a));
        }
        groups[i].astart = astart as u32;
        groups[i].acount = (nl - astart) as u32;
    }
    // Links past the capacity were left out (those groups look less connected); counted.
    let links_dropped = needed_links - nl;

    // Run-start jump tables for the ring scans, both in the pixel lists' memory (done with);
    // sides are at most MAX_SIDE < u16::MAX, the "none" mark.
    let (nr, nd) = bytemuck::cast_slice_mut::<u32, u16>(stack).split_at_mut(n + 1);
    for y in 0..h {
        let row = y * w;
        let mut next = u16::MAX;
        for x in (0..w).rev() {
            let p = row + x;
            let l = lab[p];
            if l != 0 && (x == 0 || lab[p - 1] != l) {
                next = x as u16;
            }
            nr[p] = next;
        }
    }
    // Column-major (index x·h + y), so a column scan reads consecutive entries.
    for y in (0..h).rev() {
        let row = y * w;
        for x in 0..w {
            let p = row + x;
            let l = lab[p];
            let t = x * h + y;
            nd[t] = if l != 0 && (y == 0 || lab[p - w] != l) {
                y as u16
            } else if y + 1 < h {
                nd[t + 1]
            } else {
                u16::MAX
            };
        }
    }
    nr[n] = u16::MAX;
    nd[n] = u16::MAX;

    // Integral images: group magnitudes at centroids, grouped pixel magnitudes.
    let w1 = w + 1;
    // Entries are magnitudes shifted right by `shift`; every entry and box sum is then at
    // most `total >> shift < 2^32` (a group's m never exceeds its pixels' sum).
    let shift = integral_shift(total).max(min_shift);
    // In the raw masses' memory (done with).
    let gi_img: &mut [u32] = rmass;
    gi_img.fill(0);
    // Row 0 and column 0 are zeroed here, every other entry is written below.
    let pi_img: &mut [u32] = arena.take_uncleared(w1 * (h + 1))?;
    pi_img.iter_mut().step_by(w1).for_each(|v| *v = 0);
    pi_img[..w1].fill(0);
    for g in 1..=ng {
        let gr = &groups[g];
        let at = (usize::from(gr.py) + 1) * w1 + usize::from(gr.px) + 1;
        gi_img[at] += gr.m >> shift;
    }
    for y in 0..h {
        let mut rg = 0u32;
        let mut rp = 0u32;
        for x in 0..w {
            let p = y * w + x;
            let at = (y + 1) * w1 + x + 1;
            rg += gi_img[at];
            if lab[p] != 0 {
                rp += u32::from(exy(x, y)) >> shift;
            }
            gi_img[at] = gi_img[at - w1] + rg;
            pi_img[at] = pi_img[at - w1] + rp;
        }
    }

    // Normaliser table.
    let den: &mut [u64] = arena.take(2 * (w + h) + 1)?;
    for (p, d) in den.iter_mut().enumerate() {
        let p = p as u64;
        let k = u32::from(config.kappa_halves);
        let whole = p.pow(k / 2);
        *d = if k % 2 == 1 {
            whole * isqrt128(u128::from(p) << 32) as u64
        } else {
            whole << 16
        };
    }

    // Scoring's view of the groups, in the accumulators' memory (done with; the same size).
    let nodes: &mut [Node] = bytemuck::cast_slice_mut(acc);
    for (n, g) in nodes.iter_mut().zip(groups.iter()) {
        *n = Node {
            // Unused entries (bounding box still empty) are clamped into range; no box
            // reaches them.
            bb: lanes(
                u64::from(g.x0).min(LANE_MAX),
                u64::from(g.y0).min(LANE_MAX),
                LANE_MAX - u64::from(g.x1).min(LANE_MAX),
                LANE_MAX - u64::from(g.y1).min(LANE_MAX),
            ) | LANE_TOP,
            px: g.px,
            py: g.py,
            m: g.m,
            astart: g.astart,
            aend: g.astart + g.acount,
            state: 0,
        };
    }
    let queue: &mut [u32] = arena.take(gcap + 1)?;
    let cands: &mut [Proposal] = arena.take(cand_cap(config, out.len()))?;
    let by_area: &mut [u32] = arena.take(cand_cap(config, out.len()))?;
    let memo: &mut [Memo] = arena.take(memo_len(cand_cap(config, out.len())))?;
    let mut sc = Scorer {
        w,
        h,
        lab,
        nr,
        nd,
        links,
        gi: gi_img,
        pi: pi_img,
        shift,
        den,
        min_affinity: u32::from(config.min_affinity),
        nodes,
        queue,
        tick: 0,
        memo,
    };

    // 3.-4. Windows.
    let mut nc = 0usize;
    let mut dropped = 0usize;
    let a = u128::from(config.alpha);
    let one = 1u128 << 16;
    let max_ar = u128::from(config.max_aspect_ratio) << 32;
    // Aspect ratios ar_i in Q32: i = 0, 1, … up and then down.
    let step_num = one + a;
    let step_den = 2 * a;
    let mut imax = 0u32;
    {
        let mut ar = 1u128 << 32;
        loop {
            let next = ar * step_num / step_den;
            if next > max_ar {
                break;
            }
            ar = next;
            imax += 1;
        }
    }
    let pos_step = |b: usize| -> usize {
        let s = (b as u128 * (one - a) / (one + a)) as usize;
        s.max(2)
    };
    for ii in 0..=2 * imax {
        let i = ii as i64 - i64::from(imax);
        let mut ar = 1u128 << 32;
        for _ in 0..i.unsigned_abs() {
            ar = if i > 0 {
                ar * step_num / step_den
            } else {
                ar * step_den / step_num
            };
        }
        let mut s2 = u128::from(config.min_box_area) << 16;
        loop {
            let bw = ((isqrt128(s2 * ar) + (1 << 23)) >> 24) as usize;
            let bh = ((isqrt128((s2 << 64) / ar.max(1)) + (1 << 23)) >> 24) as usize;
            s2 = s2 * one / a;
            if bw > w || bh > h {
                break;
            }
            if bw < 2 || bh < 2 {
                continue;
            }
            let mask = match prior {
                Some(pr) => {
                    let m =
                        pr.size_mask(to_frame_len(bw, frame.shift), to_frame_len(bh, frame.shift));
                    if m == 0 {
                        continue;
                    }
                    m
                }
                None => 0,
            };
            let (rs, cs) = (pos_step(bh), pos_step(bw));
            // Skip a window when its bound `ub` has `ub · 2^16 ≤ min_score · den`, i.e.
            // `ub ≤ ⌊min_score · den / 2^16⌋`.
            let lim = u128::from(config.min_score)
                * u128::from(sc.den(&B {
                    x0: 0,
                    y0: 0,
                    x1: bw,
                    y1: bh,
                }));
            let thr = u64::try_from(lim >> 16).unwrap_or(u64::MAX);
            let (iw, ih) = (bw / 2, bh / 2);
            let (dx, dy) = ((bw - iw) / 2, (bh - ih) / 2);
            let w1 = w + 1;
            for y0 in (0..=h - bh).step_by(rs) {
                if let Some(pr) = prior {
                    let fr = frame.to_frame(Rect::new(0, y0 as u32, bw as u32, bh as u32));
                    let row = u64::from(fr.y) + u64::from(fr.h / 2);
                    if !pr.mask_has_row(mask, row) {
                        continue;
                    }
                }
                // Rows of the integral images this window row reads.
                let (Some(g0), Some(g1), Some(p0), Some(p1)) = (
                    sc.gi.get(y0 * w1..(y0 + 1) * w1),
                    sc.gi.get((y0 + bh) * w1..(y0 + bh + 1) * w1),
                    sc.pi.get((y0 + dy) * w1 + dx..(y0 + dy + 1) * w1),
                    sc.pi.get((y0 + dy + ih) * w1 + dx..(y0 + dy + ih + 1) * w1),
                ) else {
                    continue;
                };
                let at = |r: &[u32], x: usize| r.get(x).copied().unwrap_or(0);
                // Anchored group magnitude in this row strip left of column x (non-decreasing).
                let strip = |x: usize| u64::from(at(g1, x).wrapping_sub(at(g0, x))) << shift;
                let last = w - bw;
                let mut next = 0usize;
                while next <= last {
                    let x0 = next;
                    next += cs;
                    // Group magnitudes anchored in the window, then minus the inner box.
                    let base = strip(x0);
                    let gsum = strip(x0 + bw).wrapping_sub(base);
                    if gsum <= thr {
                        // A later window x0 + k·cs needs strip(x0 + k·cs + bw) > base + thr
                        // (the strip never decreases): gallop to the first k that may pass.
                        let target = base.saturating_add(thr);
                        let fails = |k: usize| strip(x0 + k * cs + bw) <= target;
                        let kmax = (last - x0) / cs;
                        let mut hi = 1usize;
                        while hi <= kmax && fails(hi) {
                            hi *= 2;
                        }
                        // First passing k lies in (hi / 2, min(hi, kmax + 1)].
                        let mut lo = hi / 2;
                        let mut hi = hi.min(kmax + 1);
                        while hi - lo > 1 {
                            let mid = (lo + hi) / 2;
                            if fails(mid) {
                                lo = mid;
                            } else {
                                hi = mid;
                            }
                        }
                        next = x0 + hi * cs;
                        continue;
                    }
                    let psum = u64::from(
                        at(p1, x0 + iw)
                            .wrapping_add(at(p0, x0))
                            .wrapping_sub(at(p1, x0))
                            .wrapping_sub(at(p0, x0 + iw)),
                    ) << shift;
                    let ub = gsum.saturating_sub(psum);
                    if ub <= thr {
                        continue;
                    }
                    let b = B {
                        x0,
                        y0,
                        x1: x0 + bw,
                        y1: y0 + bh,
                    };
                    if sc.interior(&b).saturating_sub(psum) <= thr {
                        continue;
                    }
                    let Some(s) = sc.score_from(&b, ub, config.min_score) else {
                        continue;
                    };
                    if s <= config.min_score {
                        continue;
                    }
                    let p = Proposal {
                        x: x0 as u32,
                        y: y0 as u32,
                        w: bw as u32,
                        h: bh as u32,
                        score: s,
                    };
                    // Step sizes ride along in the heap: recomputed from the size below.
                    if heap_push(cands, &mut nc, p) {
                        dropped += 1;
                    }
                }
            }
        }
    }

    // 5.-6. Refine, map to the frame, filter by the prior.
    let mut kept = 0usize;
    // Same-size neighbours one after the other: their descents share boxes the memo holds.
    // The order of refinement is free: the kept boxes are sorted below by every field.
    cands[..nc].sort_unstable_by_key(|c| (c.h, c.w, c.y, c.x));
    for k in 0..nc {
        let c = cands[k];
        let b = B::from_proposal(&c);
        let (rs, cs) = (pos_step(c.h as usize), pos_step(c.w as usize));
        let (mut b, s) = sc.refine(b, c.score, rs, cs);
        if s <= config.min_score {
            continue;
        }
        if config.tight && b.x1 >= b.x0 + 3 && b.y1 >= b.y0 + 3 {
            b = B {
                x0: b.x0 + 1,
                y0: b.y0 + 1,
                x1: b.x1 - 1,
                y1: b.y1 - 1,
            };
        }
        let fr = frame.to_frame(b.rect());
        if prior.is_some_and(|pr| !pr.admits(fr)) || fr.is_empty() {
            continue;
        }
        cands[kept] = Proposal {
            x: fr.x,
            y: fr.y,
            w: fr.w,
            h: fr.h,
            score: s,
        };
        kept += 1;
    }
    let list = &mut cands[..kept];
    list.sort_unstable_by(|a, b| {
        b.score
            .cmp(&a.score)
            .then(a.y.cmp(&b.y))
            .then(a.x.cmp(&b.x))
            .then(a.h.cmp(&b.h))
            .then(a.w.cmp(&b.w))
    });
    let nk = nms(list, config.beta, config.eta, by_area);
    let count = nk.min(out.len());
    out[..count].copy_from_slice(&list[..count]);
    Ok(ProposalCount {
        count,
        overflow: nk - count + dropped,
        groups_dropped,
        links_dropped,
    })
}

/// Greedy NMS of `list` (best first) in place: a box is dropped when its IoU with a kept one
/// is at least β (Q0.16, starting at `beta` and multiplied by `eta` after each kept box while
/// above ½); returns the kept count, the kept boxes first in their order. `by_area` holds at
/// least `list.len()` entries.
fn nms(list: &mut [Proposal], beta: u32, eta: u32, by_area: &mut [u32]) -> usize {
    let kept = list.len().min(by_area.len());
    let mut beta = u64::from(beta);
    let mut nk = 0usize;
    // Positions of the kept boxes in `list`, ordered by area (ties by position): a box can
    // only be suppressed by one whose area is within a factor β of its own (IoU ≤ smaller /
    // larger area), so only that stretch is tested. The verdict is that of testing them all.
    for k in 0..kept {
        let c = list[k];
        let r = c.rect();
        let a = r.area();
        // Areas b with b·2^16 ≥ β·a and a·2^16 ≥ β·b.
        let lo = (u128::from(beta) * u128::from(a)).div_ceil(65536);
        let hi = (u128::from(a) << 16)
            .checked_div(u128::from(beta))
            .unwrap_or(u128::MAX);
        let area_at = |i: &u32| {
            list.get(*i as usize)
                .map_or(0, |b| u128::from(b.rect().area()))
        };
        let keys = &by_area[..nk];
        let first = keys.partition_point(|i| area_at(i) < lo);
        let suppressed = keys[first..]
            .iter()
            .take_while(|i| area_at(i) <= hi)
            .any(|&i| {
                list.get(i as usize)
                    .is_some_and(|kb| kb.rect().iou_at_least(&r, beta, 65536))
            });
        if suppressed {
            continue;
        }
        list[nk] = c;
        // After the boxes of a smaller or equal area (positions grow, so ties stay in order).
        let at = by_area[..nk]
            .partition_point(|i| list.get(*i as usize).map_or(0, |b| b.rect().area()) <= a);
        by_area.copy_within(at..nk, at + 1);
        by_area[at] = nk as u32;
        nk += 1;
        if eta < 65536 && beta > 32768 {
            beta = (beta * u64::from(eta)) >> 16;
        }
    }
    nk
}

/// The 8-neighbourhood.
const NEIGHBOURS: [(isize, isize); 8] = [
    (1, 0),
    (-1, 0),
    (0, 1),
    (0, -1),
    (1, 1),
    (-1, -1),
    (1, -1),
    (-1, 1),
];

/// Affinity of two groups, Q0.16: `(|t_i·d̂|·|t_j·d̂|)^γ` with `t` the unit tangents (normal
/// turned by π/2) and `d` the centroid difference.
fn affinity(gi: &Group, gj: &Group, gamma: u8) -> u32 {
    let dx = i64::from(gj.cx) - i64::from(gi.cx);
    let dy = i64::from(gj.cy) - i64::from(gi.cy);
    let d2 = (dx * dx + dy * dy) as u128;
    if d2 == 0 {
        return 0;
    }
    let (ci, si) = cos_sin(gi.o);
    let (cj, sj) = cos_sin(gj.o);
    // Tangent (−sin, cos) dotted with d: Q0.16 · Q.8 = Q.24.
    let ti = (-si * dx + ci * dy).unsigned_abs() as u128;
    let tj = (-sj * dx + cj * dy).unsigned_abs() as u128;
    // ti·tj / |d|² is Q.48 / Q.16 = Q.32; shift to Q0.16.
    let base = ((ti * tj / d2) >> 16).min(65536) as u64;
    let mut a = 65536u64;
    for _ in 0..gamma {
        a = (a * base) >> 16;
    }
    a as u32
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::edge_forest::orient;
    extern crate std;
    use std::{vec, vec::Vec};

    /// Edge map from ASCII art: `#` full strength, `+` half, anything else 0.
    fn art(rows: &[&str]) -> (Vec<u16>, usize, usize) {
        let h = rows.len();
        let w = rows[0].len();
        let mut v = vec![0u16; w * h];
        for (y, r) in rows.iter().enumerate() {
            for (x, ch) in r.bytes().enumerate() {
                v[y * w + x] = match ch {
                    b'#' => 65535,
                    b'+' => 32768,
                    _ => 0,
                };
            }
        }
        (v, w, h)
    }

    fn orientation_of(e: &[u16], w: usize, h: usize) -> Vec<u16> {
        let mut s = vec![0u8; orient::scratch_len(w, h)];
        let mut o = vec![0u16; w * h];
        orient::orientation(ImageView::new(e, w, h).unwrap(), &mut s, &mut o).unwrap();
        o
    }

    fn run(
        config: &EdgeBoxConfig,
        e: &[u16],
        w: usize,
        h: usize,
        frame: &LayerFrame,
        prior: Option<&SizePrior<'_>>,
        cap: usize,
    ) -> (Vec<Proposal>, ProposalCount) {
        let o = orientation_of(e, w, h);
        let mut scratch = vec![0u8; scratch_len(config, w, h, cap)];
        let mut out = vec![Proposal::default(); cap];
        let c = propose(
            config,
            ImageView::new(e, w, h).unwrap(),
            ImageView::new(&o, w, h).unwrap(),
            frame,
            prior,
            &mut scratch,
            &mut out,
        )
        .unwrap();
        out.truncate(c.count);
        (out, c)
    }

    fn frame0(w: usize, h: usize) -> LayerFrame {
        LayerFrame {
            rect: Rect::new(0, 0, w as u32, h as u32),
            shift: 0,
        }
    }

    fn rectangle(w: usize, h: usize, r: Rect) -> Vec<u16> {
        let mut e = vec![0u16; w * h];
        for y in r.y..r.y + r.h {
            for x in r.x..r.x + r.w {
                let ring = x == r.x || y == r.y || x == r.x + r.w - 1 || y == r.y + r.h - 1;
                if ring {
                    e[y as usize * w + x as usize] = 60000;
                }
            }
        }
        e
    }

    /// With the integral images' low bits dropped (as for a layer whose grouped magnitude
    /// passes 2^32), a rectangle outline still gives the same top box, its score within
    /// 0.1 % of the exact one, and every sum stays in range.
    #[test]
    fn shifted_integral_images_score_as_the_exact_ones() {
        let (w, h) = (64, 48);
        let target = Rect::new(17, 11, 24, 18);
        let e = rectangle(w, h, target);
        let o = orientation_of(&e, w, h);
        let cfg = EdgeBoxConfig::default();
        let boxes = |shift: u32| {
            let mut scratch = vec![0u8; scratch_len(&cfg, w, h, 20)];
            let mut out = vec![Proposal::default(); 20];
            let c = propose_shifted(
                &cfg,
                ImageView::new(&e, w, h).unwrap(),
                ImageView::new(&o, w, h).unwrap(),
                &frame0(w, h),
                None,
                &mut scratch,
                &mut out,
                shift,
            )
            .unwrap();
            out.truncate(c.count);
            out
        };
        let exact = boxes(0);
        for shift in [1, 4, 8] {
            let got = boxes(shift);
            assert_eq!(got[0].rect(), exact[0].rect(), "shift {shift}");
            let (a, b) = (i64::from(got[0].score), i64::from(exact[0].score));
            assert!((a - b).abs() * 1000 <= b, "shift {shift}: {a} vs {b}");
        }
    }

    #[test]
    fn one_rectangle_outline_is_the_top_box() {
        let (w, h) = (64, 48);
        let target = Rect::new(17, 11, 24, 18);
        let e = rectangle(w, h, target);
        let (boxes, c) = run(&EdgeBoxConfig::default(), &e, w, h, &frame0(w, h), None, 50);
        assert!(c.count > 0);
        let top = boxes[0].rect();
        assert!(
            top.iou_at_least(&target, 8, 10),
            "top {top:?} vs {target:?}: {boxes:?}"
        );
        for p in &boxes {
            assert!(p.rect().fits_in(w, h));
        }
        assert!(boxes.windows(2).all(|p| p[0].score >= p[1].score));
    }

    #[test]
    fn the_outline_in_ascii_art() {
        let (e, w, h) = art(&[
            "................................",
            "................................",
            "................................",
            "......##################........",
            "......#................#........",
            "......#................#........",
            "......#................#........",
            "......#................#........",
            "......#................#........",
            "......#................#........",
            "......#................#........",
            "......#................#........",
            "......##################........",
            "................................",
            "................................",
            "................................",
        ]);
        let (boxes, _) = run(&EdgeBoxConfig::default(), &e, w, h, &frame0(w, h), None, 20);
        // The tight box is about the outline (6, 3, 18, 10) itself; the paper's box
        // (`tight: false`) encloses it with a one-pixel margin.
        let target = Rect::new(6, 3, 18, 10);
        assert!(boxes[0].rect().iou_at_least(&target, 8, 10), "{boxes:?}");
        let loose = EdgeBoxConfig {
            tight: false,
            ..EdgeBoxConfig::default()
        };
        let (boxes, _) = run(&loose, &e, w, h, &frame0(w, h), None, 20);
        let target = Rect::new(5, 2, 20, 12);
        assert!(boxes[0].rect().iou_at_least(&target, 8, 10), "{boxes:?}");
    }

    #[test]
    fn empty_map_gives_no_box() {
        let (w, h) = (40, 30);
        let e = vec![0u16; w * h];
        let (boxes, c) = run(&EdgeBoxConfig::default(), &e, w, h, &frame0(w, h), None, 10);
        assert!(boxes.is_empty());
        assert_eq!(c.overflow, 0);
    }

    #[test]
    fn boxes_map_to_the_frame_and_obey_the_prior() {
        let (w, h) = (64, 48);
        let target = Rect::new(17, 11, 24, 18);
        let e = rectangle(w, h, target);
        // Working image is the half-size view of frame rect (100, 200, 128, 96).
        let frame = LayerFrame {
            rect: Rect::new(100, 200, 128, 96),
            shift: -1,
        };
        let (boxes, _) = run(&EdgeBoxConfig::default(), &e, w, h, &frame, None, 50);
        let want = Rect::new(100 + 34, 200 + 22, 48, 36);
        assert!(boxes[0].rect().iou_at_least(&want, 8, 10), "{boxes:?}");
        // A prior whose only band wants small boxes rejects the big one.
        let band = crate::proposals::SizeBand {
            row_lo: 0,
            row_hi: 1000,
            h_lo: 1,
            h_hi: 20,
            w_lo: 1,
            w_hi: 20,
            area_lo: 1,
            area_hi: 400,
        };
        let mut bytes = vec![0u8; 28];
        crate::proposals::prior::encode_into(&[band], &mut bytes).unwrap();
        let prior = SizePrior::parse(&bytes).unwrap();
        let (boxes, _) = run(
            &EdgeBoxConfig::default(),
            &e,
            w,
            h,
            &frame,
            Some(&prior),
            50,
        );
        assert!(!boxes.is_empty());
        for b in &boxes {
            assert!(prior.admits(b.rect()), "{b:?}");
            assert!(b.w <= 20 && b.h <= 20);
        }
    }

    #[test]
    fn tiny_capacity_reports_overflow() {
        let (w, h) = (64, 48);
        let mut e = rectangle(w, h, Rect::new(5, 5, 20, 16));
        let e2 = rectangle(w, h, Rect::new(36, 20, 22, 20));
        for (a, b) in e.iter_mut().zip(&e2) {
            *a = (*a).max(*b);
        }
        let (_, full) = run(
            &EdgeBoxConfig::default(),
            &e,
            w,
            h,
            &frame0(w, h),
            None,
            1000,
        );
        assert!(full.count > 2, "{full:?}");
        let (boxes, c) = run(&EdgeBoxConfig::default(), &e, w, h, &frame0(w, h), None, 2);
        assert_eq!(boxes.len(), 2);
        assert_eq!(c.count, 2);
        assert_eq!(c.overflow, full.count - 2);
    }

    #[test]
    fn bad_sizes_and_parameters_error() {
        let (w, h) = (20, 10);
        let e = vec![0u16; w * h];
        let o = vec![0u16; w * h];
        let cfg = EdgeBoxConfig::default();
        let mut out = [Proposal::default(); 4];
        let mut s = vec![0u8; scratch_len(&cfg, w, h, 4)];
        let ev = ImageView::new(&e, w, h).unwrap();
        let ov = ImageView::new(&o[..w * (h - 1)], w, h - 1).unwrap();
        assert!(matches!(
            propose(&cfg, ev, ov, &frame0(w, h), None, &mut s, &mut out),
            Err(Error::SizeMismatch { .. })
        ));
        let ov = ImageView::new(&o, w, h).unwrap();
        assert!(matches!(
            propose(&cfg, ev, ov, &frame0(w + 1, h), None, &mut s, &mut out),
            Err(Error::SizeMismatch { .. })
        ));
        let mut small = vec![0u8; s.len() - 1];
        assert!(matches!(
            propose(&cfg, ev, ov, &frame0(w, h), None, &mut small, &mut out),
            Err(Error::BufferTooSmall { .. })
        ));
        let bad = EdgeBoxConfig {
            alpha: 65536,
            ..cfg
        };
        assert_eq!(
            propose(&bad, ev, ov, &frame0(w, h), None, &mut s, &mut out),
            Err(Error::ParameterOutOfRange)
        );
        let bad = EdgeBoxConfig { gamma: 0, ..cfg };
        assert_eq!(
            propose(&bad, ev, ov, &frame0(w, h), None, &mut s, &mut out),
            Err(Error::ParameterOutOfRange)
        );
    }

    /// Isolated strong dots every 3 pixels of a 30x30 layer: 100 groups, no links.
    fn dots(cfg: &EdgeBoxConfig) -> (Result<ProposalCount, Error>, [Proposal; 4]) {
        let (w, h) = (30, 30);
        let mut e = vec![0u16; w * h];
        for y in (0..h).step_by(3) {
            for x in (0..w).step_by(3) {
                e[y * w + x] = 65535;
            }
        }
        let o = vec![0u16; w * h];
        let mut s = vec![0u8; scratch_len(cfg, w, h, 4)];
        let mut out = [Proposal::default(); 4];
        let r = propose(
            cfg,
            ImageView::new(&e, w, h).unwrap(),
            ImageView::new(&o, w, h).unwrap(),
            &frame0(w, h),
            None,
            &mut s,
            &mut out,
        );
        (r, out)
    }

    #[test]
    fn groups_past_the_cap_are_left_out_and_counted() {
        let (all, top) = dots(&EdgeBoxConfig::default());
        assert_eq!(all.unwrap().groups_dropped, 0);
        // With every group, the best box reaches below row 10.
        assert!(top[0].y + top[0].h > 10, "{:?}", top[0]);
        let cfg = EdgeBoxConfig {
            max_groups: 40,
            ..EdgeBoxConfig::default()
        };
        let (r, out) = dots(&cfg);
        let r = r.unwrap();
        assert_eq!(r.groups_dropped, 60);
        // Only the first four rows of dots (raster order, rows 0-9) are grouped: every box
        // holds one of them inside its outer ring, so it starts above row 9, and none reaches
        // past row 10, as the rows below add nothing but perimeter.
        assert!(r.count > 0);
        for b in &out[..r.count] {
            assert!(b.y < 9 && b.y + b.h <= 10, "{b:?}");
        }
    }

    #[test]
    fn links_past_the_cap_are_left_out_and_counted() {
        // A ring of edge pixels: its groups link to their neighbours along it.
        let (w, h) = (40, 40);
        let mut e = vec![0u16; w * h];
        let mut o = vec![0u16; w * h];
        for i in 5..35 {
            for (x, y, or) in [(i, 5, 32768u16), (i, 34, 32768), (5, i, 0), (34, i, 0)] {
                e[y * w + x] = 60000;
                o[y * w + x] = or;
            }
        }
        let run = |cfg: &EdgeBoxConfig| {
            let mut s = vec![0u8; scratch_len(cfg, w, h, 8)];
            let mut out = [Proposal::default(); 8];
            propose(
                cfg,
                ImageView::new(&e, w, h).unwrap(),
                ImageView::new(&o, w, h).unwrap(),
                &frame0(w, h),
                None,
                &mut s,
                &mut out,
            )
            .unwrap()
        };
        let full = run(&EdgeBoxConfig::default());
        assert_eq!(full.links_dropped, 0);
        let cfg = EdgeBoxConfig {
            max_affinities: 1,
            ..EdgeBoxConfig::default()
        };
        let cut = run(&cfg);
        assert!(cut.links_dropped > 0, "{cut:?}");
        assert_eq!(cut.groups_dropped, 0);
    }

    #[test]
    fn integral_shift_keeps_every_sum_in_u32() {
        assert_eq!(integral_shift(0), 0);
        assert_eq!(integral_shift(u64::from(u32::MAX)), 0);
        assert_eq!(integral_shift(1 << 32), 1);
        assert_eq!(integral_shift(u64::MAX), 32);
        for t in [1u64 << 32, (1 << 33) + 5, 3 << 40, u64::MAX / 3] {
            let s = integral_shift(t);
            assert!(t >> s <= u64::from(u32::MAX), "{t}");
            // The fewest bits: one less would not fit.
            assert!(t >> (s - 1) > u64::from(u32::MAX), "{t}");
        }
    }

    #[test]
    fn affinity_of_collinear_and_parallel_groups() {
        let g = |cx: u32, cy: u32, o: u16| Group {
            cx: cx << 8,
            cy: cy << 8,
            o,
            ..Group::default()
        };
        // Two pieces of one vertical edge (normal along x, O = 0) stacked vertically.
        let a = affinity(&g(10, 10, 0), &g(10, 20, 0), 2);
        assert!(a > 65000, "{a}");
        // Side by side across the normal: no affinity.
        let a = affinity(&g(10, 10, 0), &g(20, 10, 0), 2);
        assert!(a < 10, "{a}");
        // 45 degrees off for both: (cos² 45°)² = 1/4.
        let a = affinity(&g(10, 10, 0), &g(20, 20, 0), 2);
        assert!((a as i64 - 16384).abs() < 100, "{a}");
    }

    #[test]
    fn half_angle_and_double_angle_agree() {
        for o in (0..65536u32).step_by(997) {
            let (c, s) = cos_sin_double(o as u16);
            let back = half_angle(c * 1000, s * 1000);
            assert!(odiff(back, o as u16) <= 8, "{o} -> {back}");
        }
    }

    /// The area-ordered NMS against testing every kept box, on random overlapping boxes.
    #[test]
    fn nms_keeps_what_testing_every_kept_box_keeps() {
        let mut s = 11u32;
        let mut next = |m: u32| {
            s = s.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
            (s >> 8) % m
        };
        for (beta, eta) in [(49152, 65536), (49152, 60000), (65536, 65536), (0, 65536)] {
            let mut list: Vec<Proposal> = (0..400)
                .map(|i| Proposal {
                    x: next(60),
                    y: next(60),
                    w: 1 + next(40),
                    h: 1 + next(40),
                    score: 1000 - i,
                })
                .collect();
            let mut naive = Vec::new();
            let mut b = u64::from(beta);
            for c in &list {
                if naive
                    .iter()
                    .any(|k: &Proposal| k.rect().iou_at_least(&c.rect(), b, 65536))
                {
                    continue;
                }
                naive.push(*c);
                if eta < 65536 && b > 32768 {
                    b = (b * u64::from(eta)) >> 16;
                }
            }
            let mut by_area = vec![0u32; list.len()];
            let n = nms(&mut list, beta, eta, &mut by_area);
            assert_eq!(&list[..n], &naive[..], "beta {beta} eta {eta}");
            assert!(n > 1 || beta == 0, "{n}");
        }
    }

    /// A small xorshift generator for the random cases.
    struct Rng(u64);
    impl Rng {
        fn below(&mut self, n: u64) -> u64 {
            self.0 ^= self.0 << 13;
            self.0 ^= self.0 >> 7;
            self.0 ^= self.0 << 17;
            self.0 % n
        }
    }

    /// The relaxation as scoring runs it (each group's links sorted by affinity and its
    /// expansion stopped at the first product below `min_affinity`, groups taken first in,
    /// first out, stale states of earlier boxes, the stop once past `lim`) against the plain
    /// fixed point: every link of every reached group tried again and again until no weight
    /// rises, then the sum of `⌊m q / 2^16⌋`, on random groups and links.
    #[test]
    fn relaxation_is_the_plain_fixed_point() {
        let mut rng = Rng(0x9E37_79B9_7F4A_7C15);
        let min_affinity = 3277u32;
        for case in 0..400 {
            let ng = 2 + rng.below(48) as usize;
            let mut boxes = vec![(0u64, 0u64, 0u64, 0u64); ng + 1];
            let mut mass = vec![0u32; ng + 1];
            for g in 1..=ng {
                let (x0, y0) = (rng.below(60), rng.below(60));
                boxes[g] = (x0, y0, x0 + rng.below(5), y0 + rng.below(5));
                mass[g] = rng.below(1 << 20) as u32;
            }
            let mut adj: Vec<Vec<(u32, u32)>> = vec![Vec::new(); ng + 1];
            for _ in 0..rng.below(3 * ng as u64 + 1) {
                let i = 1 + rng.below(ng as u64) as usize;
                let j = 1 + rng.below(ng as u64) as usize;
                if i == j || adj[i].iter().any(|l| l.0 == j as u32) {
                    continue;
                }
                // Affinities from min_affinity to 1, the ends included.
                let a = match rng.below(8) {
                    0 => min_affinity,
                    1 => 65536,
                    _ => min_affinity + rng.below(65537 - u64::from(min_affinity)) as u32,
                };
                adj[i].push((j as u32, a));
                adj[j].push((i as u32, a));
            }
            let mut links = Vec::new();
            let mut nodes = vec![Node::default(); ng + 1];
            for g in 1..=ng {
                let astart = links.len() as u32;
                let mut own: Vec<Link> = adj[g].iter().map(|&(j, a)| Link { j, a }).collect();
                own.sort_unstable_by_key(|l| core::cmp::Reverse(l.a));
                links.extend(own);
                let (x0, y0, x1, y1) = boxes[g];
                nodes[g] = Node {
                    bb: lanes(x0, y0, LANE_MAX - x1, LANE_MAX - y1) | LANE_TOP,
                    px: x0 as u16,
                    py: y0 as u16,
                    m: mass[g],
                    astart,
                    aend: links.len() as u32,
                    // A stale state of an earlier box, sometimes marked queued.
                    state: (rng.below(5) << 32) | (rng.below(2) * QUEUED) | rng.below(65537),
                };
            }
            // The ring (inclusive) and the strictly-inside test.
            let (rx0, ry0) = (rng.below(20), rng.below(20));
            let (rx1, ry1) = (rx0 + 4 + rng.below(44), ry0 + 4 + rng.below(44));
            let inner = lanes(rx0 + 1, ry0 + 1, LANE_MAX - rx1 + 1, LANE_MAX - ry1 + 1);
            let inside = |g: usize| {
                let (x0, y0, x1, y1) = boxes[g];
                x0 > rx0 && y0 > ry0 && x1 < rx1 && y1 < ry1
            };
            // Ring groups: some of those not strictly inside.
            let ring: Vec<usize> = (1..=ng)
                .filter(|&g| !inside(g) && rng.below(3) != 0)
                .collect();
            let ring_sub = rng.below(1 << 20);
            // The plain fixed point.
            let mut q = vec![0u64; ng + 1];
            for &g in &ring {
                q[g] = 65536;
            }
            loop {
                let mut changed = false;
                for i in 1..=ng {
                    if q[i] == 0 {
                        continue;
                    }
                    for &(j, a) in &adj[i] {
                        let j = j as usize;
                        let nq = (q[i] * u64::from(a)) >> 16;
                        if nq >= u64::from(min_affinity) && inside(j) && nq > q[j] {
                            q[j] = nq;
                            changed = true;
                        }
                    }
                }
                if !changed {
                    break;
                }
            }
            let plain = ring_sub
                + (1..=ng)
                    .filter(|&g| inside(g))
                    .map(|g| (u64::from(mass[g]) * q[g]) >> 16)
                    .sum::<u64>();
            let lims = [
                plain.saturating_sub(1),
                plain,
                plain + 1,
                rng.below(plain + 1),
                u64::MAX,
            ];
            for (k, &lim) in lims.iter().enumerate() {
                let tick = 7 + k as u32;
                let mut nodes = nodes.clone();
                let mut queue = vec![0u32; ng + 1];
                for (n, &g) in ring.iter().enumerate() {
                    nodes[g].state = u64::from(tick) << 32 | QUEUED | 65536;
                    queue[n] = g as u32;
                }
                let relax = Relax {
                    links: &links,
                    min_affinity,
                    inner,
                    tick,
                    lim,
                };
                let got = relax.run(&mut nodes, &mut queue, ring.len(), ring_sub);
                let want = (plain <= lim).then_some(plain);
                assert_eq!(got, want, "case {case} lim {lim}");
            }
        }
    }

    /// The lane-wise strictly-inside test against four plain comparisons: every pair of the
    /// four sides takes a spread of coordinates (the ends of the lane range included), for
    /// the group and the ring, the other two sides a passing pair.
    #[test]
    fn lane_test_is_the_plain_inside_test() {
        let vals = [0u64, 1, 2, 3, 7, 100, 8191, 8192, 16381, 16382, LANE_MAX];
        for i in 0..4 {
            for j in i + 1..4 {
                let quads = vals.iter().flat_map(|&a| vals.iter().map(move |&b| (a, b)));
                let quads: Vec<(u64, u64)> = quads.collect();
                for &(g0, g1) in &quads {
                    for &(r0, r1) in &quads {
                        // Sides x0, y0, x1, y1 of the group and of the ring (both inclusive).
                        let mut g = [40, 40, 50, 50];
                        let mut r = [30, 30, 60, 60];
                        (g[i], g[j], r[i], r[j]) = (g0, g1, r0, r1);
                        let plain = g[0] > r[0] && g[1] > r[1] && g[2] < r[2] && g[3] < r[3];
                        let bb = lanes(g[0], g[1], LANE_MAX - g[2], LANE_MAX - g[3]);
                        let need =
                            lanes(r[0] + 1, r[1] + 1, LANE_MAX - r[2] + 1, LANE_MAX - r[3] + 1);
                        assert_eq!(lanes_ge(bb, need), plain, "{g:?} in {r:?}");
                    }
                }
            }
        }
    }

    /// Memo keys tell every in-range box apart, and no such box has the empty key.
    #[test]
    fn memo_keys_are_distinct() {
        let sides = [0usize, 1, 2, 255, 256, 4097, MAX_SIDE];
        let mut keys = Vec::new();
        for &x0 in &sides {
            for &y0 in &sides {
                for &x1 in &sides {
                    for &y1 in &sides {
                        if x1 < x0 + 2 || y1 < y0 + 2 {
                            continue;
                        }
                        let k = memo_key(&B { x0, y0, x1, y1 });
                        assert_ne!(k, 0);
                        for len in [memo_len(0), memo_len(2000), memo_len(10_000)] {
                            assert!(memo_slot(k, len.trailing_zeros()) < len);
                        }
                        keys.push(k);
                    }
                }
            }
        }
        assert_eq!(
            [memo_len(0), memo_len(2000), memo_len(10_000)],
            [256, 1024, MEMO_MAX]
        );
        let n = keys.len();
        keys.sort_unstable();
        keys.dedup();
        assert_eq!(keys.len(), n);
    }

    #[test]
    fn isqrt128_is_exact() {
        for n in [
            0u128,
            1,
            2,
            3,
            4,
            15,
            16,
            17,
            1 << 64,
            (1 << 100) + 12345,
            u128::MAX,
        ] {
            let r = isqrt128(n);
            assert!(r * r <= n);
            assert!((r + 1).checked_mul(r + 1).is_none_or(|s| s > n));
        }
    }
}
