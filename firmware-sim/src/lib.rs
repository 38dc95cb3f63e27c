//! # tod-firmware-sim
//!
//! The frame loop that will run the detector on static memory, on the host and on bare-metal
//! targets under an emulator. Until the detector exists this crate only proves that the core
//! links into a `#![no_std]` crate: it builds with `tod-core`'s default features off and
//! without `std` or `alloc`.
#![no_std]
#![forbid(unsafe_code)]

pub use tod_core as core_crate;

/// Frame width and height of the embedded default: the Lost and Found camera resolution.
pub const DEFAULT_FRAME: (u32, u32) = (2048, 1024);
