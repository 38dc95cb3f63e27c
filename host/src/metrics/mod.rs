//! Evaluation metrics.

pub mod boundary;
pub mod matching;
pub mod thin;
