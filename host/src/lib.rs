//! # tod-host
//!
//! The std harness around `tod-core`: dataset readers (the Lost and Found layout, BSDS500), the
//! synthetic road-scene generator, evaluation metrics with their reports and plots, and the
//! `tod` command line. Training, the float reference and benchmarks arrive with later stages.

pub mod bundle;
pub mod cmd;
pub mod dataset;
pub mod edges;
pub mod imageio;
pub mod metrics;
pub mod output;
pub mod overlay;
pub mod plot;
pub mod progress;
pub mod reference;
pub mod regression;
pub mod report;
pub mod rng;
pub mod synth;
pub mod train;
