//! Dataset readers: the Lost and Found layout (the real download and the synthetic one) and
//! BSDS500.

pub mod bsds;
pub mod laf;
pub mod layout;
