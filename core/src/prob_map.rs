//! The per-pixel obstacle probability map (spec §7). Filled in by the regressor stage.
