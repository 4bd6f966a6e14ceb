//! `wt report DIR`: the sweep's tables and figures from its results database
//! (`sweep::report`): report.md, CSV files, PNG and SVG figures, in DIR.

use std::path::PathBuf;

use anyhow::Result;
use sweep::report::{write, ReportOptions};

/// `wt report` arguments.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The sweep directory (it holds results.sqlite).
    pub dir: PathBuf,
    /// Seed of the bootstrap confidence intervals (the report prints it).
    #[arg(long, default_value_t = 0)]
    pub bootstrap_seed: u64,
    /// Bootstrap resamples per interval.
    #[arg(long, default_value_t = 2000)]
    pub bootstrap_reps: usize,
}

/// Runs `wt report`.
pub fn run(args: Args) -> Result<()> {
    let db_path = args.dir.join("results.sqlite");
    anyhow::ensure!(db_path.exists(), "{}: no results.sqlite (not a sweep directory? `wt sweep run` makes one, `wt sweep collect` fills it after a cluster run)", args.dir.display());
    let db = sweep::Db::open(&db_path)?;
    let s = write(
        &args.dir,
        &db,
        &ReportOptions {
            bootstrap_seed: args.bootstrap_seed,
            bootstrap_reps: args.bootstrap_reps,
        },
    )?;
    println!(
        "report               {} cells done, {} failed, {} not finished; {} groups",
        s.done,
        s.failed,
        s.pending,
        s.groups.len()
    );
    for f in &s.files {
        println!("wrote                {}", f.display());
    }
    Ok(())
}
