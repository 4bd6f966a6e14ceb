//! Training: the waypoint network, then the policy, into a run directory.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use datasets::Dataset;
pub use learner::TrainOptions;
use learner::TrainSummary;

use crate::config::Resolved;

/// The run directory's file with the whole configuration the run was made with.
pub const RESOLVED_CONFIG: &str = "run.resolved.toml";

/// Opens the data, makes the run directory, writes `run.resolved.toml`, trains, writes
/// `train_summary.json`.
pub fn train_run(
    resolved: &Resolved,
    out: Option<&Path>,
    progress: bool,
) -> Result<(PathBuf, TrainSummary)> {
    train_run_with(
        resolved,
        out,
        learner::TrainOptions {
            progress,
            ..Default::default()
        },
    )
}

/// [`train_run`], as `opts` asks; with `opts.resume`, `out` may be a run directory with a resume
/// point, which the training goes on from. SIGINT or SIGTERM ends it with [`crate::Interrupted`],
/// after a resume point at the policy step it had reached.
pub fn train_run_with(
    resolved: &Resolved,
    out: Option<&Path>,
    opts: learner::TrainOptions,
) -> Result<(PathBuf, TrainSummary)> {
    let data_path = learner::config::resolve_path(&resolved.run.data.path);
    let data = Dataset::open(&data_path, resolved.run.data.task)
        .context("opening the dataset (data.path)")?;
    let resolved = &with_task_waypoints(resolved, &data)?;
    let cfg = &resolved.run;
    // Before the run directory exists, so that a missing GPU leaves nothing behind.
    let device = learner::runtime::device(cfg.runtime.device)?;
    // A variant that does not fit the task is a config error: report it before making the run dir.
    learner::conditioning::SlotSpec::for_policy(&data.task, data.obs_dim, &cfg.policy)?;
    let variant = serde_json::to_value(cfg.policy.conditioning)?
        .as_str()
        .unwrap_or("variant")
        .to_string();
    let dir = match out {
        Some(out) if opts.resume && learner::resume::exists(out) => out.to_path_buf(),
        _ => crate::new_run_dir(out, &data.task.name, &variant, cfg.train.seed)?,
    };
    // The precision that runs, not `auto`: the file reruns the same arithmetic on any machine.
    let machine = procs::Machine::detect();
    let precision = learner::train::precision_for(cfg, &machine, device);
    let mut table = resolved.layers.table.clone();
    if let Some(toml::Value::Table(train)) = table.get_mut("train") {
        train.insert(
            "precision".into(),
            precision.precision.as_str().to_string().into(),
        );
    }
    let resolved_toml = format!(
        "# train.precision: {precision}\n# machine: {}\n{}",
        machine.describe(),
        toml::to_string(&table).context("serialising the resolved config")?
    );
    procs::write_atomic(&dir.join(RESOLVED_CONFIG), resolved_toml.as_bytes())
        .with_context(|| format!("writing {RESOLVED_CONFIG}"))?;
    procs::signals::install();
    let opts = learner::TrainOptions {
        stop: Some(procs::signals::interrupted),
        ..opts
    };
    let summary = match learner::train_with(cfg, &data, &dir, opts) {
        Err(learner::TrainError::Interrupted { step, saved, .. }) => {
            return Err(crate::Interrupted {
                done: if saved { step } else { 0 },
                total: cfg.train.steps,
                unit: "policy steps",
                log: if saved {
                    learner::resume::dir(&dir)
                } else {
                    dir.clone()
                },
                resume: format!(
                    "`wt train --out {} --resume` with the same config",
                    dir.display()
                ),
            }
            .into())
        }
        r => r?,
    };
    let json = serde_json::to_string_pretty(&summary)?;
    procs::write_atomic(&dir.join("train_summary.json"), json.as_bytes())
        .context("writing train_summary.json")?;
    Ok((dir, summary))
}

/// Manual waypoints with none given: the task's own (`envs::EvalSpec::manual_waypoints`, the
/// turns of the planned path between its evaluation cells) in the frame of `data`'s goals,
/// written into the config so that `run.resolved.toml` and the checkpoint record them.
fn with_task_waypoints(resolved: &Resolved, data: &Dataset) -> Result<Resolved> {
    let mut resolved = resolved.clone();
    let policy = &resolved.run.policy;
    if policy.conditioning == learner::config::Conditioning::ManualWaypoints
        && policy.manual_waypoints.is_empty()
    {
        let task = data.task.name.as_str();
        let mut spec = envs::EvalSpec::for_task(task)?;
        if let envs::TaskKind::AntMaze { frame, .. } = &mut spec.kind {
            *frame = data.ant_maze_frame();
        }
        let points = spec
            .manual_waypoints()?
            .filter(|p| !p.is_empty())
            .with_context(|| format!("policy.manual_waypoints is empty and task {task} has no maze path to place them on: give the points, [[x, y], ...]"))?;
        resolved.set_manual_waypoints(points);
    }
    Ok(resolved)
}

/// The summary table printed after training.
pub fn summary_text(dir: &Path, s: &TrainSummary) -> String {
    let opt =
        |v: Option<f64>, d: usize| v.map(|x| format!("{x:.d$}")).unwrap_or_else(|| "-".into());
    format!(
        "run directory        {}\nmachine              {}\nprecision            {}\ncheckpoint           {}\ntrajectories         {} train / {} held out\nwaypoint val RMSE    {}\nwaypoint steps/s     {}\npolicy train NLL     {:.4}\npolicy val NLL       {:.4}\npolicy val act MSE   {:.4}\npolicy steps/s       {:.2}\nsampling share       {:.2}%\ntraining wall time   {:.1} s\n",
        dir.display(),
        s.machine.describe(),
        s.precision,
        s.checkpoint.display(),
        s.trajectories.0,
        s.trajectories.1,
        opt(s.waypoint_val_rmse, 4),
        opt(s.waypoint_steps_per_s, 1),
        s.policy_train_nll,
        s.policy_val_nll,
        s.policy_val_action_mse,
        s.policy_steps_per_s,
        100.0 * s.policy_sampling_share,
        s.wall_s
    )
}
