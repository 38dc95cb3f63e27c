//! Object proposals per layer: edge-box search (spec §5) on a layer's occlusion edge map and
//! its orientation, confined to the pseudo-distance size prior.
//!
//! - [`edge_boxes`]: the search itself, [`propose`] (working image in, frame boxes out);
//! - [`prior`]: the size prior [`SizePrior`] parsed from the bundle's `SPRI` section.

pub mod edge_boxes;
pub mod prior;

pub use edge_boxes::{propose, scratch_len, EdgeBoxConfig};
pub use prior::{SizePrior, PRIOR_TAG};

/// One proposal box with its edge-box score.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, bytemuck::Pod, bytemuck::Zeroable)]
#[repr(C)]
pub struct Proposal {
    /// Left column.
    pub x: u32,
    /// Top row.
    pub y: u32,
    /// Width.
    pub w: u32,
    /// Height.
    pub h: u32,
    /// Edge-box score (objectness), **u32 Q16.16**.
    pub score: u32,
}

impl Proposal {
    /// The box as a [`crate::Rect`].
    pub const fn rect(&self) -> crate::Rect {
        crate::Rect::new(self.x, self.y, self.w, self.h)
    }
}

/// How many proposals a search kept, and how many it found beyond the caller's capacity.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct ProposalCount {
    /// Boxes written.
    pub count: usize,
    /// Boxes that scored high enough but did not fit (the lowest-scoring are dropped).
    pub overflow: usize,
    /// Edge groups past the search's group capacity, left ungrouped (they score nothing).
    pub groups_dropped: usize,
    /// Affinity links past the search's link capacity, left out (their groups then count as
    /// less connected to a box's boundary).
    pub links_dropped: usize,
}

/// One row band of the size prior, in **frame** pixels: a box whose centre row lies in
/// `row_lo..row_hi` is kept only when its height, width and area lie in the closed ranges.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, bytemuck::Pod, bytemuck::Zeroable)]
#[repr(C)]
pub struct SizeBand {
    /// First centre row of the band.
    pub row_lo: u16,
    /// One past the last centre row.
    pub row_hi: u16,
    /// Smallest height.
    pub h_lo: u16,
    /// Largest height.
    pub h_hi: u16,
    /// Smallest width.
    pub w_lo: u16,
    /// Largest width.
    pub w_hi: u16,
    /// Smallest area.
    pub area_lo: u32,
    /// Largest area.
    pub area_hi: u32,
}
