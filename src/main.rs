//! `wt`: the Waypoint Transformer command line. It parses arguments and dispatches: each
//! subcommand's arguments live in `src/cmd/<name>.rs`, mapped to one call into the `app` crate.

mod cmd;

use clap::{Parser, Subcommand};

/// Waypoint Transformer: offline data, training, benchmarks.
#[derive(Debug, Parser)]
#[command(name = "wt", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// The main job on the embedded default: generate the stitching PointMaze data if missing,
    /// train, evaluate with the eval farm, print a summary.
    Run(cmd::run::Args),
    /// Offline datasets: inspect, generate.
    #[command(subcommand)]
    Data(cmd::data::Command),
    /// Train the waypoint network and the policy.
    Train(cmd::train::Args),
    /// The eval farm: an inference server and N actor processes over iceoryx2 shared memory.
    Eval(cmd::eval::Args),
    /// Seed sweeps: run a spec's cells, one cell, their status.
    #[command(subcommand)]
    Sweep(cmd::sweep::SweepCommand),
    /// A sweep's tables and figures from its results database: report.md, CSV, PNG, SVG.
    Report(cmd::report::Args),
    /// Benchmarks that print numbers.
    #[command(subcommand)]
    Bench(cmd::bench::Command),
    /// The configuration: `wt config show` prints it resolved, with each value's source.
    #[command(subcommand)]
    Config(cmd::config::Command),
}

fn main() {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Run(a) => cmd::run::run(a),
        Command::Data(c) => cmd::data::run(c),
        Command::Train(a) => cmd::train::run(a),
        Command::Eval(a) => cmd::eval::run(a),
        Command::Sweep(c) => cmd::sweep::run(c),
        Command::Report(a) => cmd::report::run(a),
        Command::Bench(c) => cmd::bench::run(c),
        Command::Config(c) => cmd::config::run(c),
    };
    if let Err(e) = result {
        eprintln!("error: {e:#}");
        // 128 + SIGINT, as a shell reports a process that Ctrl-C ended.
        let interrupted = e.downcast_ref::<app::Interrupted>().is_some();
        std::process::exit(if interrupted { 130 } else { 1 });
    }
}
