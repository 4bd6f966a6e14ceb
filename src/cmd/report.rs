//! `wt report DIR`: the sweep's tables and figures from its results database: report.md, CSV
//! files, PNG and SVG figures, in DIR.

use std::path::PathBuf;

use anyhow::Result;
use sweep::report::ReportOptions;

/// `wt report` arguments.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The sweep directory (it holds results.sqlite); the report is written into it.
    pub dir: PathBuf,
    /// Another sweep directory whose cells join the report, its groups prefixed with its folder
    /// name (repeatable): variants that sweeps of different specs ran, in one table and figure.
    #[arg(long = "with", value_name = "DIR")]
    pub with: Vec<PathBuf>,
    /// Seed of the bootstrap confidence intervals (the report prints it).
    #[arg(long, default_value_t = 0)]
    pub bootstrap_seed: u64,
    /// Bootstrap resamples per interval.
    #[arg(long, default_value_t = 2000)]
    pub bootstrap_reps: usize,
}

/// Runs `wt report`.
pub fn run(args: Args) -> Result<()> {
    let options = ReportOptions {
        bootstrap_seed: args.bootstrap_seed,
        bootstrap_reps: args.bootstrap_reps,
    };
    print!("{}", app::report::write(&args.dir, &args.with, &options)?);
    Ok(())
}
