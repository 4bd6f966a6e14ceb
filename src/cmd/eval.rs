//! `wt eval`: the eval farm on a checkpoint. Each episode goes into `eval/episodes.jsonl` as it
//! ends; `--resume` runs the seeds that are not in the log yet.

use std::path::PathBuf;

use anyhow::Result;

use super::ConfigArgs;

/// `wt eval` arguments.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// A run directory or checkpoint directory.
    #[arg(long)]
    pub checkpoint: PathBuf,
    /// Actor processes (overrides farm.actors).
    #[arg(long)]
    pub actors: Option<usize>,
    /// Episodes in all (overrides farm.episodes).
    #[arg(long)]
    pub episodes: Option<usize>,
    #[command(flatten)]
    pub config: ConfigArgs,
    /// Where `eval/` goes (default: the checkpoint's run directory).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Finish an interrupted evaluation: run only the episode seeds missing from
    /// `eval/episodes.jsonl` (same checkpoint and settings, or it is refused).
    #[arg(long)]
    pub resume: bool,
}

/// Runs `wt eval`.
pub fn run(args: Args) -> Result<()> {
    let (request, own) = app::eval::config_request(&args.checkpoint, args.config.request())?;
    if let Some(own) = own {
        eprintln!(
            "config: {} (the run's own; --config or --preset evaluates it otherwise)",
            own.display()
        );
    }
    let resolved = request.resolve()?;
    let farm = app::eval::farm_config(&resolved, args.actors, args.episodes)?;
    let (dir, summary) =
        app::eval::eval(&args.checkpoint, &farm, args.out.as_deref(), args.resume)?;
    app::eval::report(&dir, &summary)
}
