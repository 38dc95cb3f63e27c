//! `tod`: tiny obstacle discovery on road images. See `tod --help`.

use clap::{Parser, Subcommand};
use tod_host::cmd;

/// Tiny obstacle discovery for automotive edge compute.
#[derive(Parser)]
#[command(name = "tod", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// The main job: synthesise test frames, run the shipped bundle, evaluate, write a report.
    Demo(cmd::demo::Args),
    /// Train every model of the pipeline on a dataset into one bundle.
    Train(cmd::train::Args),
    /// Run the pipeline on frames: probability maps, ranked boxes, overlays.
    Detect(cmd::detect::Args),
    /// Per-stage time and scratch memory of the pipeline on one frame (one thread).
    Bench(cmd::bench::Args),
    /// Write a synthetic road-scene dataset in the Lost and Found layout.
    Synth(cmd::synth::Args),
    /// Evaluate a detector's probability maps and boxes on a dataset split.
    Eval(cmd::eval::CliArgs),
    /// Run the BSDS boundary benchmark (ODS, OIS, AP) on edge maps.
    EvalEdges(cmd::eval_edges::Args),
    /// Write structured-forest edge maps of images with a model bundle's edge forest.
    Edges(cmd::edges::Args),
    /// Write gradient-magnitude edge maps of a BSDS500 split (a baseline for eval-edges).
    EdgesBaseline(cmd::edges_baseline::Args),
    /// Markdown tables comparing several `tod eval` reports (docs/results.md).
    ResultsTable(cmd::results_table::Args),
    /// Train the structured edge forest on BSDS500 and/or road scenes into a model bundle.
    TrainEdges(cmd::train_edges::Args),
    /// Check (or with --update rewrite) the golden vectors of the core (tests/golden/).
    Golden(cmd::golden::Args),
}

fn main() {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Demo(a) => cmd::demo::run(a),
        Command::Train(a) => cmd::train::run(a),
        Command::Detect(a) => cmd::detect::run(a),
        Command::Bench(a) => cmd::bench::run(a),
        Command::Synth(a) => cmd::synth::run(a),
        Command::Eval(a) => cmd::eval::run_cli(a),
        Command::EvalEdges(a) => cmd::eval_edges::run(a),
        Command::Edges(a) => cmd::edges::run(a),
        Command::EdgesBaseline(a) => cmd::edges_baseline::run(a),
        Command::TrainEdges(a) => cmd::train_edges::run(a),
        Command::ResultsTable(a) => cmd::results_table::run(a),
        Command::Golden(a) => cmd::golden::run(a),
    };
    if let Err(e) = result {
        // One line: the cause chain joined by ": ".
        eprintln!("tod: error: {e:#}");
        std::process::exit(1);
    }
}
