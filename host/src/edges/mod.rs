//! The structured edge forest on the host: the model as plain data ([`model`]), its encoding
//! into a bundle's `EDGF` section, and training.

pub mod encode;
pub mod model;
