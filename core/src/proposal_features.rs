//! The 20 proposal features (spec §6). Filled in by the regressor stage.
