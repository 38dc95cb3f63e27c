//! One module per `tod` command: its clap arguments and its `run` function.

pub mod bench;
pub mod demo;
pub mod detect;
pub mod edges;
pub mod edges_baseline;
pub mod eval;
pub mod eval_edges;
pub mod golden;
pub mod results_table;
pub mod synth;
pub mod train;
pub mod train_edges;
