//! `wt run`: the main job on the embedded default (or `--config`): generate the dataset when the
//! file is missing, train, evaluate with the eval farm (`[farm]`), print a summary.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Result;

use crate::config::ConfigArgs;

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
    let started = Instant::now();
    let resolved = args.config.resolve()?;
    let (data, generated) = super::data::ensure_dataset(&resolved)?;
    match &generated {
        Some(s) => print!("{}", super::data::gen_summary_text(s)),
        None => println!("dataset              {} (exists, reused)", data.display()),
    }
    let farm = super::eval::farm_config(&resolved, None, None)?;
    let (dir, summary) = super::train::train_run(&resolved, args.out.as_deref(), !args.quiet)?;
    print!("{}", super::train::summary_text(&dir, &summary));
    let (eval_dir, eval) = super::eval::eval(&dir, &farm, None, false)?;
    super::eval::report(&eval_dir, &eval)?;
    let gen_s = generated.map(|g| g.wall_s).unwrap_or(0.0);
    println!(
        "main job wall time   {:.1} s (generation {:.1} s, training {:.1} s, evaluation {:.1} s)",
        started.elapsed().as_secs_f64(),
        gen_s,
        summary.wall_s,
        eval.wall_s
    );
    Ok(())
}
