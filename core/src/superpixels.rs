//! Sticky superpixels driven by an edge map (spec §3). Filled in by the superpixel stage.
