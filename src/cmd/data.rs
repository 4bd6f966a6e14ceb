//! `wt data inspect` and `wt data gen`.

use std::path::PathBuf;

use anyhow::Result;

use super::ConfigArgs;

/// `wt data` subcommands.
#[derive(Debug, clap::Subcommand)]
pub enum Command {
    /// Format, sizes, trajectories, returns and problems of a D4RL file, Minari directory or OGBench `.npz` file.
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
    /// AntMaze_*-v4 with D4RL's recipe (BFS waypoints, N(0, 0.2) action noise) and a SAC ant
    /// expert (`python/antmaze_gen.py`, which documents the recipe).
    Antmaze {
        /// `umaze`, `medium` or `large`.
        #[arg(long)]
        maze: String,
        /// `play` (goals at D4RL's hand-picked cells) or `diverse` (goals at any free cell).
        #[arg(long)]
        kind: String,
        /// The expert's actor (`python/sac/train_sac.py ant-xy` writes `actor.pt`).
        #[arg(long)]
        expert: PathBuf,
        /// Output HDF5 file.
        #[arg(long)]
        out: PathBuf,
        /// Transitions (D4RL: 1,000,000).
        #[arg(long, default_value_t = 1_000_000)]
        steps: u64,
        /// Steps per episode (D4RL: 1000).
        #[arg(long, default_value_t = 1000)]
        episode_steps: u64,
        /// Envs stepped together, the expert batched over them.
        #[arg(long, default_value_t = 16)]
        envs: usize,
        /// Seed: the same seed makes the same file.
        #[arg(long, default_value_t = 0)]
        seed: u64,
    },
}

/// Runs `wt data ...`.
pub fn run(cmd: Command) -> Result<()> {
    match cmd {
        Command::Inspect { path, task, json } => {
            print!("{}", app::data::inspect(&path, task.as_deref(), json)?)
        }
        Command::Gen(Gen::Antmaze {
            maze,
            kind,
            expert,
            out,
            steps,
            episode_steps,
            envs,
            seed,
        }) => app::data::antmaze(&app::data::AntMazeGen {
            maze,
            kind,
            expert,
            out,
            steps,
            episode_steps,
            envs,
            seed,
        })?,
        Command::Gen(Gen::Pointmaze { config, out }) => {
            let summary = app::data::pointmaze(&config.request(), out.as_deref())?;
            print!("{}", app::data::gen_summary_text(&summary));
        }
    }
    Ok(())
}
