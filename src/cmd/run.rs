//! `wt run`: the main job on the embedded default (or `--config`): generate the dataset when the
//! file is missing, train, evaluate with the eval farm, print a summary.

use std::path::PathBuf;

use anyhow::Result;

use super::ConfigArgs;

/// `wt run` arguments.
#[derive(Debug, clap::Args)]
pub struct Args {
    #[command(flatten)]
    config: ConfigArgs,
    /// Run directory (default: runs/<task>-<variant>-s<seed>-<time>).
    #[arg(long)]
    out: Option<PathBuf>,
    /// No progress bars.
    #[arg(long)]
    quiet: bool,
}

/// Runs the main job.
pub fn run(args: Args) -> Result<()> {
    app::main_job::run(&args.config.request(), args.out.as_deref(), !args.quiet)
}
