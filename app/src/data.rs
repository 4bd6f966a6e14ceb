//! Offline datasets: inspection, and the generators (PointMaze in Rust; AntMaze, Kitchen and the
//! locomotion datasets through the venv's Python scripts).

use std::ffi::OsString;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
pub use datasets::inspect::Report;
use datasets::Dataset;
pub use datasets::TaskChoice;

/// `wt data inspect`: a dataset's report, as text or JSON; with `figure`, also its coverage
/// drawn there (PNG, and SVG beside it).
pub fn inspect(path: &Path, task: TaskChoice, json: bool, figure: Option<&Path>) -> Result<String> {
    let data = Dataset::open(path, task)?;
    let report = Report::new(&data)?;
    if let Some(out) = figure {
        coverage_figure(&data, out)?;
    }
    Ok(if json {
        serde_json::to_string_pretty(&report)? + "\n"
    } else {
        report.to_text()
    })
}

/// Squares to a cell (per side) of the coverage figure.
const COVERAGE_PER_CELL: usize = 8;

/// The dataset's xy visits on its maze, as D4RL's dataset pages draw coverage, with the task's
/// evaluation start and goal and, where the generator recorded it, the share of episodes that
/// reached their commanded goal. `out` is the PNG; the SVG goes beside it.
pub fn coverage_figure(data: &Dataset, out: &Path) -> Result<()> {
    let spec = data.task.spec().with_context(|| {
        format!(
            "{}: task `{}` is not in the registry",
            data.source.display(),
            data.task.name
        )
    })?;
    let Some((_, map)) = spec.maze_name().and_then(tasks::maze_map) else {
        anyhow::bail!(
            "--figure: {} is a {} dataset; its coverage is drawn on a maze, and this task has none",
            data.source.display(),
            data.task.name
        );
    };
    let mut visits = sweep::figures::Visits::new(map.len(), map[0].len(), COVERAGE_PER_CELL);
    for i in 0..data.len() {
        let o = data.obs(i);
        if let Some(p) = spec.xy_on_map([o[0] as f64, o[1] as f64], data.frame) {
            visits.add(p);
        }
    }
    let reached = data
        .provenance
        .as_ref()
        .and_then(|p| p["reached_share"].as_f64())
        .map(|r| format!("; {:.0}% of episodes reached their goal", 100.0 * r))
        .unwrap_or_default();
    // The file's name, not the task's: a maze's play and diverse files share their task.
    let file = data.source.file_name().map_or_else(
        || data.task.name.clone(),
        |f| f.to_string_lossy().into_owned(),
    );
    let panel = sweep::figures::MazePanel {
        label: format!("{file}: {} transitions{reached}", visits.total()),
        paths: vec![],
        waypoints: vec![],
        start_goals: spec.start_goals_on_map(),
        visits: Some(visits),
    };
    let fig = sweep::figures::maze(out, map, &[panel], 1)?;
    procs::write_atomic(out, &fig.png).with_context(|| format!("writing {}", out.display()))?;
    let svg = out.with_extension("svg");
    procs::write_atomic(&svg, fig.svg.as_bytes())
        .with_context(|| format!("writing {}", svg.display()))?;
    Ok(())
}

/// AntMaze datasets to make with [`antmaze`]: one per maze and kind, each kind's recipe D4RL's
/// (`play`, `diverse`) or OGBench's (`navigate`, `stitch`).
#[derive(Debug, Clone)]
pub struct AntMazeGen {
    /// Of `umaze`, `medium`, `large` (None: every maze of each kind's recipe).
    pub mazes: Option<Vec<String>>,
    /// Of `play`, `diverse`, `navigate`, `stitch`.
    pub kinds: Vec<String>,
    /// The expert's actor (`actor.pt`; None: the shipped one of each kind's ant).
    pub expert: Option<PathBuf>,
    /// Where the files go.
    pub out_dir: PathBuf,
    /// Transitions per dataset (None: the recipe's).
    pub steps: Option<u64>,
    /// Steps per episode (None: the recipe's).
    pub episode_steps: Option<u64>,
    /// Envs stepped together.
    pub envs: usize,
    /// The same seed makes the same files.
    pub seed: u64,
    /// D4RL's kinds: an ant that turned over is recorded to its episode's end (D4RL), instead of
    /// its episode ending there.
    pub keep_turned_over: bool,
}

/// Whose recipe an AntMaze kind is, with what each needs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum AntMazeRecipe {
    /// `python/antmaze_gen.py` on Gymnasium-Robotics' `AntMaze_*-v4`.
    D4rl,
    /// `python/ogbench_gen.py --agent ant` on OGBench's `antmaze-*-v0`.
    Ogbench,
}

impl AntMazeRecipe {
    fn of(kind: &str) -> AntMazeRecipe {
        match kind {
            "navigate" | "stitch" => AntMazeRecipe::Ogbench,
            _ => AntMazeRecipe::D4rl,
        }
    }

    fn mazes(self) -> &'static [&'static str] {
        match self {
            AntMazeRecipe::D4rl => &["umaze", "medium", "large"],
            AntMazeRecipe::Ogbench => &["medium", "large"],
        }
    }

    /// The shipped expert of this recipe's ant, and the `train_sac.py` env that makes one.
    fn expert(self) -> (&'static str, &'static str) {
        match self {
            AntMazeRecipe::D4rl => ("data/experts/ant-xy.pt", "ant-xy"),
            AntMazeRecipe::Ogbench => ("data/experts/ogbench-ant-xy.pt", "ogbench-ant-xy"),
        }
    }
}

/// Runs the AntMaze generators in the venv once per maze and kind: D4RL's recipe
/// (`python/antmaze_gen.py`, which documents it) into `antmaze-<maze>-<kind>.hdf5`, OGBench's
/// (`python/ogbench_gen.py`) into `antmaze-<maze>-<kind>-v0.npz` and its `-val` file; returns the
/// files written, each opened and inspected.
pub fn antmaze(g: &AntMazeGen) -> Result<Vec<(PathBuf, Report)>> {
    let recipes: Vec<AntMazeRecipe> = g.kinds.iter().map(|k| AntMazeRecipe::of(k)).collect();
    anyhow::ensure!(
        g.expert.is_none() || recipes.windows(2).all(|w| w[0] == w[1]),
        "--expert with --kinds {}: D4RL's kinds (play, diverse) and OGBench's (navigate, stitch) are made with two different ants; give one recipe's kinds per command",
        g.kinds.join(",")
    );
    let mut jobs = vec![];
    for (kind, recipe) in g.kinds.iter().zip(recipes) {
        let mazes: Vec<String> = match &g.mazes {
            Some(m) => m.clone(),
            None => recipe.mazes().iter().map(|m| m.to_string()).collect(),
        };
        if let Some(maze) = mazes.iter().find(|m| !recipe.mazes().contains(&m.as_str())) {
            anyhow::bail!(
                "--mazes {maze} with --kinds {kind}: OGBench's antmaze datasets are on its {} mazes",
                recipe.mazes().join(" and ")
            );
        }
        let (shipped, trainer) = recipe.expert();
        let expert = g.expert.clone().unwrap_or_else(|| PathBuf::from(shipped));
        anyhow::ensure!(
            expert.exists(),
            "--expert {}: no such file (python/sac/train_sac.py {trainer} writes actor.pt)",
            expert.display()
        );
        jobs.extend(
            mazes
                .into_iter()
                .map(|maze| (recipe, maze, kind, expert.clone())),
        );
    }
    std::fs::create_dir_all(&g.out_dir)
        .with_context(|| format!("creating {}", g.out_dir.display()))?;
    let mut made = vec![];
    for (recipe, maze, kind, expert) in jobs {
        let mut args: Vec<OsString> = vec!["--maze".into(), maze.clone().into()];
        let mut sizes = vec![("--envs", g.envs as u64), ("--seed", g.seed)];
        let (script, out) = match recipe {
            AntMazeRecipe::D4rl => {
                let out = g.out_dir.join(format!("antmaze-{maze}-{kind}.hdf5"));
                args.extend(["--kind".into(), kind.into()]);
                let turned_over = if g.keep_turned_over { "keep" } else { "end" };
                args.extend(["--turned-over".into(), turned_over.into()]);
                sizes.push(("--steps", g.steps.unwrap_or(1_000_000)));
                sizes.push(("--episode-steps", g.episode_steps.unwrap_or(1000)));
                ("antmaze_gen.py", out)
            }
            AntMazeRecipe::Ogbench => {
                let out = g.out_dir.join(format!("antmaze-{maze}-{kind}-v0.npz"));
                args.extend([
                    "--agent".into(),
                    "ant".into(),
                    "--dataset".into(),
                    kind.into(),
                ]);
                sizes.extend(g.steps.map(|n| ("--transitions", n)));
                sizes.extend(g.episode_steps.map(|n| ("--steps", n)));
                ("ogbench_gen.py", out)
            }
        };
        args.extend([
            "--expert".into(),
            expert.into(),
            "--out".into(),
            out.clone().into(),
        ]);
        for (flag, value) in sizes {
            args.extend([flag.into(), value.to_string().into()]);
        }
        crate::python::run_script(script, args)?;
        made.push(inspected(out)?);
    }
    Ok(made)
}

/// Kitchen datasets to make with [`kitchen`]: a scripted demonstrator's, one per kind.
#[derive(Debug, Clone)]
pub struct KitchenGen {
    /// Of `complete`, `partial`, `mixed` (D4RL's three kitchen datasets).
    pub kinds: Vec<String>,
    /// Where `kitchen-<kind>.hdf5` go.
    pub out_dir: PathBuf,
    /// Demos per dataset (None: the generator's default per kind).
    pub demos: Option<u64>,
    /// Std of the Gaussian noise on the demonstrator's joint velocities.
    pub action_noise: f64,
    /// The same seed makes the same files.
    pub seed: u64,
}

/// Runs the kitchen demonstrator (`python/kitchen_gen.py`, which documents it) in the venv once
/// per kind, and returns the files it wrote, each opened and inspected.
pub fn kitchen(g: &KitchenGen) -> Result<Vec<(PathBuf, Report)>> {
    anyhow::ensure!(
        g.action_noise.is_finite() && g.action_noise >= 0.0,
        "--action-noise {}: expected a std of 0 or more",
        g.action_noise
    );
    std::fs::create_dir_all(&g.out_dir)
        .with_context(|| format!("creating {}", g.out_dir.display()))?;
    let mut made = vec![];
    for kind in &g.kinds {
        let out = g.out_dir.join(format!("kitchen-{kind}.hdf5"));
        let mut args: Vec<OsString> = vec!["--kind".into(), kind.into()];
        args.extend(["--out".into(), out.clone().into()]);
        args.extend(["--seed".into(), g.seed.to_string().into()]);
        args.extend(["--action-noise".into(), g.action_noise.to_string().into()]);
        if let Some(demos) = g.demos {
            args.extend(["--demos".into(), demos.to_string().into()]);
        }
        crate::python::run_script("kitchen_gen.py", args)?;
        made.push(inspected(out)?);
    }
    Ok(made)
}

/// One of D4RL's locomotion datasets made from a SAC run (`python/sac/collect.py` documents the
/// recipe).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LocomotionKind {
    /// Rollouts of the final policy.
    Expert,
    /// Rollouts of the snapshot at about a third of the expert's return.
    Medium,
    /// The replay buffer up to that snapshot.
    MediumReplay,
    /// Medium's rows, then expert's.
    MediumExpert,
}

impl LocomotionKind {
    /// All four, in D4RL's order of mention.
    pub const ALL: [LocomotionKind; 4] = [
        LocomotionKind::Expert,
        LocomotionKind::Medium,
        LocomotionKind::MediumReplay,
        LocomotionKind::MediumExpert,
    ];

    /// D4RL's name for it (`medium-replay`, ...).
    pub fn as_str(self) -> &'static str {
        match self {
            LocomotionKind::Expert => "expert",
            LocomotionKind::Medium => "medium",
            LocomotionKind::MediumReplay => "medium-replay",
            LocomotionKind::MediumExpert => "medium-expert",
        }
    }
}

impl std::str::FromStr for LocomotionKind {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        LocomotionKind::ALL
            .into_iter()
            .find(|k| k.as_str() == s)
            .ok_or_else(|| {
                format!("unknown dataset kind `{s}`; expected expert, medium, medium-replay or medium-expert")
            })
    }
}

/// `wt data collect`: what to make from which SAC run.
#[derive(Debug, Clone)]
pub struct LocomotionCollect {
    /// A run directory of `python/sac/train_sac.py` (hopper, walker2d or halfcheetah).
    pub run: PathBuf,
    /// Where `<env>-<kind>.hdf5` go.
    pub out_dir: PathBuf,
    /// Which datasets.
    pub kinds: Vec<LocomotionKind>,
    /// Rows of rollouts per policy (D4RL: 1,000,000).
    pub size: u64,
    /// The same seed makes the same rows.
    pub seed: u64,
    /// Envs stepped together, the actor batched over them.
    pub envs: usize,
    /// The medium snapshot's step (default: `python/sac/collect.py::medium_snapshot` chooses it).
    pub medium_step: Option<u64>,
}

/// Runs D4RL's locomotion recipe (`python/sac/collect.py`) in the venv and returns the files it
/// wrote, each opened and inspected (the normalised-return distribution with D4RL's reference
/// scores).
pub fn collect(c: &LocomotionCollect) -> Result<Vec<(PathBuf, Report)>> {
    anyhow::ensure!(
        !c.kinds.is_empty(),
        "--kinds: name at least one dataset kind"
    );
    let kinds: Vec<&str> = c.kinds.iter().map(|k| k.as_str()).collect();
    let mut args: Vec<OsString> = vec!["--run".into(), c.run.clone().into()];
    args.extend(["--out-dir".into(), c.out_dir.clone().into()]);
    for (flag, value) in [
        ("--kinds", kinds.join(",")),
        ("--size", c.size.to_string()),
        ("--seed", c.seed.to_string()),
        ("--envs", c.envs.to_string()),
    ]
    .into_iter()
    .chain(c.medium_step.map(|s| ("--medium-step", s.to_string())))
    {
        args.extend([flag.into(), value.into()]);
    }
    crate::python::run_script("sac/collect.py", args)?;
    // The files are named by the run's env, which its state.json records.
    let state_path = c.run.join("state.json");
    let state = std::fs::read_to_string(&state_path)
        .with_context(|| format!("reading {}", state_path.display()))?;
    let state: serde_json::Value = serde_json::from_str(&state)
        .with_context(|| format!("{}: not JSON", state_path.display()))?;
    let env = state["env"]
        .as_str()
        .with_context(|| format!("{}: no `env` string", state_path.display()))?;
    c.kinds
        .iter()
        .map(|k| inspected(c.out_dir.join(format!("{env}-{}.hdf5", k.as_str()))))
        .collect()
}

/// A file a generator wrote, opened and inspected.
fn inspected(path: PathBuf) -> Result<(PathBuf, Report)> {
    let data = Dataset::open(&path, TaskChoice::Auto)?;
    let report = Report::new(&data)?;
    Ok((path, report))
}

/// `wt data gen pointmaze`: the config's `[generate]` dataset into `out` (default: `data.path`).
pub fn pointmaze(request: &crate::ConfigRequest, out: Option<&Path>) -> Result<envs::GenSummary> {
    let resolved = request.resolve()?;
    let out = out.map_or_else(|| resolved.run.data.path.clone(), Path::to_path_buf);
    generate(&resolved.generator()?, &out)
}

/// The config's dataset, generated with its `[generate]` settings when the file is missing
/// (what `wt run` and a sweep's cells do), with the generator's summary when it was made now.
/// A file that exists and was made by `wt data gen` is refused where the config changes a
/// `[generate]` key from the embedded default and the file was made otherwise (naming the key):
/// reusing it would silently train on data the config does not describe. A file made with other
/// settings is fine where the config leaves `[generate]` alone (`--data` of a file made earlier).
pub fn ensure_dataset(
    resolved: &crate::Resolved,
) -> Result<(std::path::PathBuf, Option<envs::GenSummary>)> {
    let data = learner::config::resolve_path(&resolved.run.data.path);
    let cfg = resolved.generator()?;
    let ogbench = data.extension().is_some_and(|e| e == "npz");
    anyhow::ensure!(
        data.exists() || !ogbench,
        "data.path {}: no such file; OGBench's datasets are made with `.venv/bin/python python/ogbench_gen.py --maze medium --dataset stitch --out {}` (the point) or `wt data gen antmaze --kinds navigate,stitch` (the ant)",
        data.display(),
        data.display()
    );
    if !data.exists() {
        return Ok((data.clone(), Some(generate(&cfg, &data)?)));
    }
    let Ok(file) = datasets::Dataset::open(&data, resolved.run.data.task) else {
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
    let default = serde_json::to_value(crate::ConfigRequest::default().resolve()?.generator()?)?;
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
