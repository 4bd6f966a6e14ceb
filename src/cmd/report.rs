//! `wt report DIR`: the sweep's tables and figures from its results database
//! (`sweep::report`): report.md, CSV files, PNG and SVG figures, in DIR.

use std::path::PathBuf;

use anyhow::Result;
use sweep::report::{write_with, ReportOptions};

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
    let db = open(&args.dir)?;
    let others = args
        .with
        .iter()
        .map(|d| Ok((d.as_path(), open(d)?)))
        .collect::<Result<Vec<_>>>()?;
    let others: Vec<(&std::path::Path, &sweep::Db)> =
        others.iter().map(|(d, db)| (*d, db)).collect();
    let s = write_with(
        &args.dir,
        &db,
        &others,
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

fn open(dir: &std::path::Path) -> Result<sweep::Db> {
    let db_path = dir.join("results.sqlite");
    anyhow::ensure!(db_path.exists(), "{}: no results.sqlite (not a sweep directory? `wt sweep run` makes one, `wt sweep collect` fills it after a cluster run)", dir.display());
    Ok(sweep::Db::open(&db_path)?)
}
