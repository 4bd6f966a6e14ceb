//! `wt data inspect` and `wt data gen`.

use std::path::PathBuf;

use anyhow::Result;
use learner::data::inspect::Report;
use learner::Dataset;

use crate::config::ConfigArgs;

/// `wt data` subcommands.
#[derive(Debug, clap::Subcommand)]
pub enum Command {
    /// Format, sizes, trajectories, returns and problems of a D4RL file or Minari directory.
    Inspect {
        /// The dataset.
        path: PathBuf,
        /// Task (default: from the file's attributes or name).
        #[arg(long)]
        task: Option<String>,
        /// Print JSON instead of text.
        #[arg(long)]
        json: bool,
    },
    /// Generate a D4RL-format dataset.
    #[command(subcommand)]
    Gen(Gen),
}

/// Generators.
#[derive(Debug, clap::Subcommand)]
pub enum Gen {
    /// PointMaze_*-v3 with the D4RL maze2d controller; options are the `[generate]` keys
    /// (`--set generate.maze=medium`, ...).
    Pointmaze {
        #[command(flatten)]
        config: ConfigArgs,
        /// Output HDF5 file (default: `data.path` of the config).
        #[arg(long)]
        out: Option<PathBuf>,
    },
}

/// Runs `wt data ...`.
pub fn run(cmd: Command) -> Result<()> {
    match cmd {
        Command::Inspect { path, task, json } => {
            let data = Dataset::open(&path, task.as_deref())?;
            let report = Report::new(&data)?;
            if json {
                println!("{}", serde_json::to_string_pretty(&report)?);
            } else {
                print!("{}", report.to_text());
            }
            Ok(())
        }
        Command::Gen(Gen::Pointmaze { config, out }) => {
            let resolved = config.resolve()?;
            let out = out.unwrap_or_else(|| resolved.run.data.path.clone());
            let summary = generate(&resolved.generator()?, &out)?;
            print!("{}", gen_summary_text(&summary));
            Ok(())
        }
    }
}

/// Generates the PointMaze dataset into `out` (the generator creates its folder), with a
/// progress bar.
pub fn generate(
    cfg: &actors::PointMazeGenConfig,
    out: &std::path::Path,
) -> Result<actors::GenSummary> {
    let bar = indicatif::ProgressBar::new(cfg.steps as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{prefix:>9} [{bar:30}] {pos}/{len} {per_sec} eta {eta}",
        )
        .expect("template")
        .progress_chars("=> "),
    );
    bar.set_prefix("data");
    let summary =
        actors::generate_with_progress(cfg, out, &mut |rows| bar.set_position(rows as u64));
    bar.finish_and_clear();
    Ok(summary?)
}

/// The generator's summary lines.
pub fn gen_summary_text(s: &actors::GenSummary) -> String {
    format!(
        "dataset              {}\ntransitions          {}\nsegments             {} ({} reached their goal)\ngeneration           {:.1} s ({:.0} env steps/s)\n",
        s.path.display(),
        s.transitions,
        s.segments,
        s.goals_reached,
        s.wall_s,
        s.env_steps_per_s
    )
}
