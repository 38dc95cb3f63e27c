//! The random-forest regressor over proposal features (spec §7). Filled in by the regressor stage.
