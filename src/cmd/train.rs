//! `wt train`: the waypoint network, then the policy, into a run directory.

use std::path::PathBuf;

use anyhow::Result;

use super::ConfigArgs;

/// `wt train` arguments.
#[derive(Debug, clap::Args)]
pub struct Args {
    #[command(flatten)]
    config: ConfigArgs,
    /// Dataset (overrides `data.path`): a D4RL HDF5 file or a Minari directory.
    #[arg(long)]
    data: Option<PathBuf>,
    /// Run directory (default: runs/<task>-<variant>-s<seed>-<time>).
    #[arg(long)]
    out: Option<PathBuf>,
    /// No progress bar.
    #[arg(long)]
    quiet: bool,
    /// Go on from the resume point of the run directory given by `--out` (a killed training:
    /// `train.resume_every`), with the same config.
    #[arg(long, requires = "out")]
    resume: bool,
}

/// Runs `wt train`.
pub fn run(args: Args) -> Result<()> {
    let mut resolved = args.config.request().resolve()?;
    if let Some(d) = args.data {
        resolved.set_data_path(d);
    }
    let opts = app::train::TrainOptions {
        progress: !args.quiet,
        resume: args.resume,
        ..Default::default()
    };
    let (dir, summary) = app::train::train_run_with(&resolved, args.out.as_deref(), opts)?;
    print!("{}", app::train::summary_text(&dir, &summary));
    Ok(())
}
