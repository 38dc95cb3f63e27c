//! Float reference of the proposal features and the regression forest.
