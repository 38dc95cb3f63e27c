//! The structured edge forest (spec §2.3-§2.4): features of a channel patch ([`features`]),
//! the forest model parsed from a bundle's `EDGF` section ([`model`]), and edge detection
//! ([`detect`](mod@detect), with [`pad`], [`orient`], [`nms`] and the bit-row pixel sets of [`rows`]).

pub mod detect;
pub mod features;
pub mod model;
pub mod nms;
pub mod orient;
pub mod pad;
pub mod rows;

pub use detect::{detect, detect_scratch_len, EdgeConfig};
pub use model::{EdgeForestModel, MAX_TREES_PER_LOCATION};
