//! Edge channels (spec §2.2): the colour, gradient-magnitude and orientation-histogram planes
//! the structured edge forest reads its features from.
//!
//! Built so far: [`luv`], the RGB to CIE-LUV conversion in fixed point. Gradients, histograms
//! and the triangle filters follow.

pub mod luv;
