//! `wt data inspect` and `wt data gen`.

use std::path::PathBuf;

use anyhow::{Context, Result};
use datasets::inspect::Report;
use datasets::Dataset;

use crate::config::ConfigArgs;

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
            let data = Dataset::open(&path, task.as_deref())?;
            let report = Report::new(&data)?;
            if json {
                println!("{}", serde_json::to_string_pretty(&report)?);
            } else {
                print!("{}", report.to_text());
            }
            Ok(())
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
        }) => {
            let script = super::python_dir().join("antmaze_gen.py");
            let status = std::process::Command::new(super::venv_python()?)
                .arg(&script)
                .args(["--maze", &maze, "--kind", &kind])
                .arg("--expert")
                .arg(&expert)
                .arg("--out")
                .arg(&out)
                .args(["--steps", &steps.to_string()])
                .args(["--episode-steps", &episode_steps.to_string()])
                .args(["--envs", &envs.to_string(), "--seed", &seed.to_string()])
                .status()
                .with_context(|| format!("running {}", script.display()))?;
            anyhow::ensure!(status.success(), "{} failed ({status})", script.display());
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

/// The config's dataset, generated with its `[generate]` settings when the file is missing
/// (what `wt run` and a sweep's cells do), with the generator's summary when it was made now.
/// A file that exists and was made by `wt data gen` is refused where the config changes a
/// `[generate]` key from the embedded default and the file was made otherwise (naming the key):
/// reusing it would silently train on data the config does not describe. A file made with other
/// settings is fine where the config leaves `[generate]` alone (`--data` of a file made earlier).
pub fn ensure_dataset(
    resolved: &crate::config::Resolved,
) -> Result<(std::path::PathBuf, Option<envs::GenSummary>)> {
    let data = learner::config::resolve_path(&resolved.run.data.path);
    let cfg = resolved.generator()?;
    let ogbench = data.extension().is_some_and(|e| e == "npz");
    anyhow::ensure!(
        data.exists() || !ogbench,
        "data.path {}: no such file; OGBench datasets are made with `.venv/bin/python python/ogbench_gen.py --maze medium --dataset stitch --out {}`",
        data.display(),
        data.display()
    );
    if !data.exists() {
        return Ok((data.clone(), Some(generate(&cfg, &data)?)));
    }
    let Ok(file) = datasets::Dataset::open(&data, Some(resolved.run.data.task.as_str())) else {
        // Not ours to judge here: training opens it and says what is wrong with it.
        return Ok((data, None));
    };
    let Some(made) = file
        .provenance
        .filter(|p| p["generator"] == "wt data gen pointmaze")
    else {
        return Ok((data, None));
    };
    let wanted = serde_json::to_value(&cfg)?;
    let default = serde_json::to_value(
        crate::config::ConfigArgs::default()
            .resolve()?
            .generator()?,
    )?;
    for (key, value) in wanted.as_object().into_iter().flatten() {
        let Some(had) = made.get(key) else { continue };
        if default.get(key) == Some(value) {
            continue;
        }
        // Numbers compare as numbers (a file's 0.5 and the config's 0.5 may differ in type).
        let same = match (had.as_f64(), value.as_f64()) {
            (Some(a), Some(b)) => a == b,
            _ => had == value,
        };
        anyhow::ensure!(
            same,
            "{}: generated with generate.{key} = {had}, but the config has {value}: point data.path at another file (or delete this one to make it anew)",
            data.display()
        );
    }
    Ok((data, None))
}

/// Generates the PointMaze dataset into `out` (the generator creates its folder), with a
/// progress bar.
pub fn generate(cfg: &envs::PointMazeGenConfig, out: &std::path::Path) -> Result<envs::GenSummary> {
    let bar = indicatif::ProgressBar::new(cfg.steps as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{prefix:>9} [{bar:30}] {pos}/{len} {per_sec} eta {eta}",
        )
        .expect("template")
        .progress_chars("=> "),
    );
    bar.set_prefix("data");
    let summary = envs::generate_with_progress(cfg, out, &mut |rows| bar.set_position(rows as u64));
    bar.finish_and_clear();
    Ok(summary?)
}

/// The generator's summary lines.
pub fn gen_summary_text(s: &envs::GenSummary) -> String {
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
