//! # tod-firmware-sim
//!
//! The deployable frame loop of `tod` on static memory, shared by the host run (the
//! `tod-firmware-sim` binary, feature `host`) and the bare-metal builds under QEMU
//! (`firmware-sim/cortex-m4`, `firmware-sim/aarch64`; `docs/firmware.md`).
//!
//! One tick ([`frame_loop::FrameLoop::step`]): a frame from the simulated camera (RGB
//! `[u8; 3]`), the detector's stages ([`pipeline`]: each stage's output hashed with CRC-32 for
//! the golden vectors, and timed), the compact detection message ([`message`]: ranked boxes
//! with Q16.16 scores and flat-road distances, overflow flags), and the overlay drawn with
//! embedded-graphics into a framebuffer ([`overlay`]). `#![no_std]`, no `alloc`, no `unsafe`:
//! the caller passes every buffer (the scratch sized by [`frame_loop::FrameLoop::scratch_len`]).
#![no_std]
#![deny(unsafe_code)]

pub mod firmware;
pub mod frame_loop;
#[cfg(feature = "host")]
pub mod host;
pub mod message;
pub mod overlay;
pub mod pipeline;
pub mod scene;

pub use tod_core as core_crate;

/// Frame width and height of the embedded default: the Lost and Found camera resolution.
pub const DEFAULT_FRAME: (u32, u32) = (2048, 1024);

/// Frame size of the Cortex-M4 build's embedded camera frame (`frames/m4-160x120.rgb`).
pub const M4_FRAME: (usize, usize) = (160, 120);

/// Seed of the aarch64 build's procedural frame ([`scene::draw`]).
pub const SCENE_SEED: u32 = 1;
