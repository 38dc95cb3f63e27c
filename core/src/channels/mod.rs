//! Edge channels (spec §2.2): the colour, gradient-magnitude and orientation-histogram planes
//! the structured edge forest reads its features from.
//!
//! Built so far: [`luv`] (RGB to CIE-LUV), [`gradient`] (gradient magnitude, orientation,
//! normalisation, orientation histograms) and [`resample`] (2x2 area downsampling). The
//! triangle filter is [`crate::triangle`]. The assembly of the 13 channels follows.

pub mod gradient;
pub mod luv;
pub mod resample;

/// Tables built by `build.rs` in f64 (lightness curve, arctangent).
mod tables {
    include!(concat!(env!("OUT_DIR"), "/tables.rs"));
}
