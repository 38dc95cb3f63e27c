//! # tod-core
//!
//! The inference side of `tod`, the multi-layer tiny-obstacle discovery method for one
//! monocular road camera. This crate is `#![no_std]` and never uses `alloc`: every stage is a
//! function over borrowed views that writes its output into memory the caller provides, and
//! every per-frame computation is integer or fixed point, so the results are identical bit for
//! bit on every target.
//!
//! The vocabulary the stages are written in:
//!
//! - [`image`]: borrowed, strided image views ([`ImageView`], [`ImageViewMut`]) over any
//!   pixel type, checked once at construction so that later indexing cannot go out of bounds;
//! - [`rect`]: integer rectangles ([`Rect`]) with intersection, union and IoU in exact integer
//!   arithmetic;
//! - [`error`]: the small `Copy` error type ([`Error`]) that every fallible call returns;
//! - [`arena`]: typed buffers carved from the caller's bytes; [`bundle`]: the `.todm`
//!   container the models are read from, zero-copy.
//!
//! The stages, each in a module named after it: [`channels`] and [`edge_forest`] (structured
//! edges), [`config`] and [`layers`] (the pseudo-distance layers), [`fusion`],
//! [`superpixels`], [`atomic_edges`], [`occlusion`], [`ucm`] and [`affinity`] (the
//! ultrametric contour map), [`proposals`] (Edge Boxes and the size prior),
//! [`proposal_features`], [`regressor`], [`prob_map`]; [`detector`] runs them over a frame in
//! one scratch buffer.
#![no_std]
#![forbid(unsafe_code)]

pub mod affinity;
pub mod arena;
pub mod atomic_edges;
pub mod bundle;
pub mod channels;
pub mod config;
pub mod crc32;
pub mod detector;
pub mod divider;
pub mod edge_forest;
pub mod error;
pub mod fusion;
pub mod image;
pub mod layers;
pub mod occlusion;
pub mod prob_map;
pub mod proposal_features;
pub mod proposals;
pub mod rect;
pub mod regressor;
pub mod superpixels;
pub mod triangle;
pub mod ucm;

pub use error::{Error, ModelError};
pub use image::{ImageView, ImageViewMut};
pub use rect::Rect;
