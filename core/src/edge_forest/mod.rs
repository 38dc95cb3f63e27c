//! The structured edge forest (spec §2.3-§2.4): features of a channel patch, the forest model
//! parsed from a bundle's `EDGF` section, and edge detection.
//!
//! Built so far: [`features`]. The model parser and detection follow.

pub mod features;
