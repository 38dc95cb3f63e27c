//! Boundaries, region adjacency and atomic edges of a superpixel label map (spec §3).
//!
//! An **atomic edge** is the boundary fragment shared by two regions `a < b`. Its pixels are
//! the boundary pixels whose entry in the per-pixel edge-id map is `1 + its index` (0 = not a
//! boundary pixel), so a later stage gathers per-edge statistics in one scan of that map.

/// One atomic edge: the two regions it separates and summary counts.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, bytemuck::Pod, bytemuck::Zeroable)]
#[repr(C)]
pub struct AtomicEdge {
    /// The smaller region label.
    pub a: u16,
    /// The larger region label.
    pub b: u16,
    /// Boundary pixels of this edge.
    pub len: u32,
}

/// How many atomic edges a map produced, and how many did not fit the caller's table.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct AtomicEdgeCount {
    /// Edges written to the table.
    pub count: usize,
    /// Edges found beyond the table's capacity (their pixels keep id 0).
    pub overflow: usize,
}
