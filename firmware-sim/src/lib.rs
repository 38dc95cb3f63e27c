//! # tod-firmware-sim
//!
//! The deployable frame loop of `tod` on static memory, shared by the host run (the
//! `tod-firmware-sim` binary, feature `host`) and the bare-metal builds under QEMU
//! (`firmware-sim/cortex-m4`, `firmware-sim/aarch64`; `docs/firmware.md`).
//!
//! One tick ([`frame_loop::FrameLoop::step`]): a frame from the simulated camera (RGB
//! `[u8; 3]`), the full detector (`tod_core::detector::detect`: layers, edges, fusion,
//! superpixels, atomic and occlusion edges, proposals, regressor, ranking, probability map),
//! every stage's output hashed with CRC-32 for the golden vectors and timed by an observer
//! ([`pipeline`]), the compact detection message ([`message`]: ranked boxes with Q16.16 scores
//! and distances from the bundle's camera, overflow flags), and the overlay drawn with
//! embedded-graphics into a framebuffer ([`overlay`]: probability heat map and boxes).
//! `#![no_std]`, no `alloc`, no `unsafe`: the caller passes every buffer (the scratch sized by
//! [`frame_loop::FrameLoop::scratch_len`]).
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

/// Frame size of the Cortex-M4 build's embedded camera frame (`frames/m4-160x120.rgb`) and of
/// its bundle (`models/m4-160x120.todm`).
pub const M4_FRAME: (usize, usize) = (160, 120);

/// Static scratch of the Cortex-M4 build: `FrameLoop::scratch_len` of its bundle with
/// [`firmware::m4_config`] is 1,262,173 bytes (measured); 1.25 MiB leaves 47 KB for core
/// changes. `tests/tests/firmware_golden.rs` checks it still suffices.
pub const M4_SCRATCH: usize = 1_310_720;

/// Static scratch of the aarch64 build: `FrameLoop::scratch_len` of `models/tod-default.todm`
/// (2048 x 1024, four layers) with [`firmware::aarch64_config`] is 20,418,448 bytes
/// (measured: the detector's 16,204,140 plus the probability map and the box list); 22 MiB.
pub const AARCH64_SCRATCH: usize = 22 << 20;

/// Seed of the aarch64 build's procedural frame ([`scene::draw`]).
pub const SCENE_SEED: u32 = 1;
