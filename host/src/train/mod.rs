//! Training of every model of the pipeline (`tod train`).

pub mod layers;
pub mod occlusion;
pub mod regressor;
pub mod size_prior;
