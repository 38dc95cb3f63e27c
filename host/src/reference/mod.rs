//! The float reference of the core's stages: the same stage boundaries as `tod-core`, written
//! in f64 for clarity, against which the fixed-point results are measured.

pub mod affinity;
pub mod channels;
pub mod edges;
pub mod fusion;
pub mod occlusion;
pub mod pipeline;
pub mod prob_map;
pub mod proposals;
pub mod regressor;
pub mod superpixels;
pub mod ucm;
