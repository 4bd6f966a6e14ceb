//! `wt sweep`: run a spec's cells here or on Slurm (`run`), one cell (`cell`, what `run` starts
//! for each, and what a cluster task runs), gather a cluster's results (`collect`), and see
//! where the cells stand (`status`).

use std::path::PathBuf;

use anyhow::Result;
use app::sweeps::{Launcher, SlurmOptions, SweepRun};

/// `wt sweep` subcommands.
#[derive(Debug, clap::Subcommand)]
pub enum SweepCommand {
    /// Runs every cell of SPEC that is not done yet.
    Run(RunArgs),
    /// Runs one cell of a sweep directory (what `run` starts for each cell).
    Cell(CellArgs),
    /// Lists the cells of a sweep directory: done, running, failed or pending, with timings.
    Status(StatusArgs),
    /// Reads every cell's files into results.sqlite (after a cluster ran the cells).
    Collect(StatusArgs),
}

/// `wt sweep run`.
#[derive(Debug, clap::Args)]
pub struct RunArgs {
    /// The sweep spec (TOML).
    pub spec: PathBuf,
    /// The sweep directory (default: runs/sweeps/<spec file stem>).
    #[arg(long)]
    pub dir: Option<PathBuf>,
    /// Cells run at once. With more than one, each cell's training gets max(1, CPUs / N)
    /// libtorch threads instead of runtime.threads (2 cells with 2 threads each on 2 cores run
    /// at a third of the speed of one: see docs/sweeps.md).
    #[arg(long, default_value_t = 1)]
    pub jobs: usize,
    /// Run only share I of N (cells whose index is I modulo N), for other launchers: `0/4`.
    #[arg(long)]
    pub shard: Option<String>,
    /// Run only the cells with these values of a grid key or of `seed` (repeatable; each must
    /// hold): `--only seed=0,1,2 --only policy.conditioning=waypoint_net`. The other cells stay
    /// to run, under the same ids, when the command is given without it.
    #[arg(long)]
    pub only: Vec<String>,
    /// Submit the unfinished cells to Slurm as one job array (one task per cell) instead of
    /// running them here; `wt sweep collect DIR` gathers the results once it is done.
    #[arg(long)]
    pub slurm: bool,
    /// Slurm partition (`sbatch --partition`).
    #[arg(long, requires = "slurm")]
    pub partition: Option<String>,
    /// Slurm time limit per task (`sbatch --time`, e.g. `02:00:00`).
    #[arg(long, requires = "slurm")]
    pub time: Option<String>,
    /// More `sbatch` options, e.g. `--sbatch-arg=--cpus-per-task=2` (repeatable).
    #[arg(long = "sbatch-arg", requires = "slurm", allow_hyphen_values = true)]
    pub sbatch_args: Vec<String>,
}

/// `wt sweep cell`.
#[derive(Debug, clap::Args)]
pub struct CellArgs {
    /// The sweep directory.
    pub dir: PathBuf,
    /// The cell's id (`wt sweep status` lists them).
    pub id: String,
    /// Write only the cell's own files, not results.sqlite: for cells on several machines over
    /// a shared filesystem, where SQLite's locking is not safe (`wt sweep collect` merges them).
    #[arg(long)]
    pub files_only: bool,
    /// libtorch threads for this cell's training (overrides runtime.threads): `run --jobs N`
    /// gives each cell its share of the CPUs.
    #[arg(long)]
    pub threads: Option<usize>,
}

/// `wt sweep status`.
#[derive(Debug, clap::Args)]
pub struct StatusArgs {
    /// The sweep directory.
    pub dir: PathBuf,
}

/// Runs `wt sweep ...`.
pub fn run(c: SweepCommand) -> Result<()> {
    match c {
        SweepCommand::Run(a) => {
            let run = SweepRun {
                spec: a.spec,
                dir: a.dir,
                shard: a.shard.as_deref().map(str::parse).transpose()?,
                only: a.only.iter().map(|o| o.parse()).collect::<Result<_>>()?,
            };
            let launcher = if a.slurm {
                Launcher::Slurm(SlurmOptions {
                    partition: a.partition,
                    time: a.time,
                    sbatch_args: a.sbatch_args,
                })
            } else {
                Launcher::Here { jobs: a.jobs }
            };
            app::sweeps::run(&run, &launcher)
        }
        SweepCommand::Cell(a) => {
            let how = app::sweeps::CellRun {
                files_only: a.files_only,
                threads: a.threads,
            };
            app::sweeps::cell(&a.dir, &a.id, &how)
        }
        SweepCommand::Status(a) => {
            print!("{}", app::sweeps::status(&a.dir)?);
            Ok(())
        }
        SweepCommand::Collect(a) => {
            print!("{}", app::sweeps::collect(&a.dir)?);
            Ok(())
        }
    }
}
