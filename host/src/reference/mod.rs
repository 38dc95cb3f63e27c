//! The float reference of the core's stages: the same stage boundaries as `tod-core`, written
//! in f64 for clarity, against which the fixed-point results are measured.

pub mod channels;
pub mod edges;
