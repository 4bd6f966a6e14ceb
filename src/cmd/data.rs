//! `wt data inspect`, `wt data gen` and `wt data collect`.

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
        /// Task: auto (from the file's attributes or name) or a task's name.
        #[arg(long, default_value = "auto")]
        task: app::data::TaskChoice,
        /// Print JSON instead of text.
        #[arg(long)]
        json: bool,
        /// Also draw the xy coverage on the maze into this PNG (and an SVG beside it).
        #[arg(long)]
        figure: Option<PathBuf>,
    },
    /// Generate a D4RL-format dataset.
    #[command(subcommand)]
    Gen(Gen),
    /// D4RL's locomotion datasets (expert, medium, medium-replay, medium-expert) from a SAC run
    /// of `python/sac/train_sac.py` (`python/sac/collect.py` documents the recipe).
    Collect(CollectArgs),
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
    /// AntMaze datasets with a SAC ant expert, one per maze and kind: D4RL's recipe on
    /// AntMaze_*-v4 (`python/antmaze_gen.py`), `<out-dir>/antmaze-<maze>-<kind>.hdf5` (D4RL's
    /// `antmaze-umaze` is `umaze-play`), and OGBench's in its own env (`python/ogbench_gen.py`),
    /// `<out-dir>/antmaze-<maze>-<kind>-v0.npz` with its `-val` file.
    Antmaze(AntmazeArgs),
    /// Kitchen demonstrations on FrankaKitchen-v1 by a scripted Franka (`python/kitchen_gen.py`,
    /// which documents it), in place of D4RL's human teleoperation: one per kind,
    /// `<out-dir>/kitchen-<kind>.hdf5`.
    Kitchen(KitchenArgs),
}

/// `wt data gen kitchen`'s arguments.
#[derive(Debug, clap::Args)]
pub struct KitchenArgs {
    /// `complete` (all four tasks in kitchen-complete's order), `partial` (a quarter of the
    /// demos complete, the rest 2-3 tasks), `mixed` (2-3 tasks each, never all four).
    #[arg(long, value_delimiter = ',', default_value = "complete,partial,mixed",
          value_parser = ["complete", "partial", "mixed"])]
    kinds: Vec<String>,
    /// Where the files go.
    #[arg(long, default_value = "data")]
    out_dir: PathBuf,
    /// Demos per dataset (default: 40 for complete, 400 for the others).
    #[arg(long)]
    demos: Option<u64>,
    /// Std of the Gaussian noise on the demonstrator's actions (joint velocities in [-1, 1]).
    #[arg(long, default_value_t = 0.05)]
    action_noise: f64,
    /// Seed: the same seed makes the same files.
    #[arg(long, default_value_t = 0)]
    seed: u64,
}

impl From<KitchenArgs> for app::data::KitchenGen {
    fn from(a: KitchenArgs) -> Self {
        app::data::KitchenGen {
            kinds: a.kinds,
            out_dir: a.out_dir,
            demos: a.demos,
            action_noise: a.action_noise,
            seed: a.seed,
        }
    }
}

/// `wt data gen antmaze`'s arguments.
#[derive(Debug, clap::Args)]
pub struct AntmazeArgs {
    /// Mazes, comma-separated (default: every maze of each kind's recipe: umaze, medium and large
    /// for D4RL's, medium and large for OGBench's).
    #[arg(long, value_delimiter = ',', value_parser = ["umaze", "medium", "large"])]
    mazes: Option<Vec<String>>,
    /// D4RL's `play` (goals at its hand-picked cells) and `diverse` (goals at any free cell), in
    /// `AntMaze_*-v4`; OGBench's `navigate` (a new goal at each arrival) and `stitch` (goals 4 cells
    /// away), in its own `antmaze-*-v0` with its own ant.
    #[arg(long, value_delimiter = ',', default_value = "play,diverse",
          value_parser = ["play", "diverse", "navigate", "stitch"])]
    kinds: Vec<String>,
    /// The expert's actor (default: the shipped `data/experts/ant-xy.pt` for D4RL's kinds,
    /// `data/experts/ogbench-ant-xy.pt` for OGBench's; `python/sac/train_sac.py ant-xy` and
    /// `ogbench-ant-xy` write `actor.pt`). Its body must be the kinds' ant, so one `--expert`
    /// serves one recipe's kinds.
    #[arg(long)]
    expert: Option<PathBuf>,
    /// Where the files go.
    #[arg(long, default_value = "data")]
    out_dir: PathBuf,
    /// Transitions per dataset (default: D4RL's 1,000,000; OGBench's episodes, 1000 x 1001
    /// navigate and 5000 x 201 stitch, plus a tenth for its `-val` file).
    #[arg(long)]
    steps: Option<u64>,
    /// Steps per episode (default: D4RL's 1000; OGBench's 1001 navigate, 201 stitch).
    #[arg(long)]
    episode_steps: Option<u64>,
    /// Envs stepped together, the expert batched over them.
    #[arg(long, default_value_t = 16)]
    envs: usize,
    /// Seed: the same seed makes the same files.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// D4RL's kinds: record an ant that turned over to its episode's end, as D4RL does (by
    /// default its episode ends there, as a timeout, and further episodes fill the file).
    /// OGBench's recipe records every episode to its end.
    #[arg(long)]
    keep_turned_over: bool,
}

impl From<AntmazeArgs> for app::data::AntMazeGen {
    fn from(a: AntmazeArgs) -> Self {
        app::data::AntMazeGen {
            mazes: a.mazes,
            kinds: a.kinds,
            expert: a.expert,
            out_dir: a.out_dir,
            steps: a.steps,
            episode_steps: a.episode_steps,
            envs: a.envs,
            seed: a.seed,
            keep_turned_over: a.keep_turned_over,
        }
    }
}

/// `wt data collect`'s arguments.
#[derive(Debug, clap::Args)]
pub struct CollectArgs {
    /// The SAC run directory (hopper, walker2d or halfcheetah).
    #[arg(long)]
    run: PathBuf,
    /// Where `<env>-<kind>.hdf5` go.
    #[arg(long, default_value = "data")]
    out_dir: PathBuf,
    /// Which datasets, comma-separated.
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "expert,medium,medium-replay,medium-expert"
    )]
    kinds: Vec<app::data::LocomotionKind>,
    /// Rows of rollouts per policy (D4RL: 1,000,000).
    #[arg(long, default_value_t = 1_000_000)]
    size: u64,
    /// Seed: the same seed makes the same rows.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Envs stepped together, the actor batched over them.
    #[arg(long, default_value_t = 8)]
    envs: usize,
    /// The medium snapshot's step (default: of the snapshots up to the first at a third of D4RL's
    /// expert return, the one nearest it).
    #[arg(long)]
    medium_step: Option<u64>,
}

impl From<CollectArgs> for app::data::LocomotionCollect {
    fn from(a: CollectArgs) -> Self {
        app::data::LocomotionCollect {
            run: a.run,
            out_dir: a.out_dir,
            kinds: a.kinds,
            size: a.size,
            seed: a.seed,
            envs: a.envs,
            medium_step: a.medium_step,
        }
    }
}

/// Runs `wt data ...`.
pub fn run(cmd: Command) -> Result<()> {
    match cmd {
        Command::Inspect {
            path,
            task,
            json,
            figure,
        } => print!(
            "{}",
            app::data::inspect(&path, task, json, figure.as_deref())?
        ),
        Command::Gen(Gen::Antmaze(a)) => print_reports(&app::data::antmaze(&a.into())?),
        Command::Gen(Gen::Kitchen(a)) => print_reports(&app::data::kitchen(&a.into())?),
        Command::Collect(a) => print_reports(&app::data::collect(&a.into())?),
        Command::Gen(Gen::Pointmaze { config, out }) => {
            let summary = app::data::pointmaze(&config.request(), out.as_deref())?;
            print!("{}", app::data::gen_summary_text(&summary));
        }
    }
    Ok(())
}

fn print_reports(made: &[(PathBuf, app::data::Report)]) {
    for (path, report) in made {
        println!("== {}\n{}", path.display(), report.to_text());
    }
}
