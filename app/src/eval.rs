//! Evaluation: the eval farm (the `farm` crate) on a checkpoint. Each episode goes into
//! `eval/episodes.jsonl` (fsynced) as it ends; `summary.json` and `latency.hgrm` are written at
//! the end, also after an interruption; a resumed evaluation runs the seeds that are not in the log yet (`resume`).

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use control::EpisodeRecord;
use farm::{
    Binaries, Checkpoints, EpisodeLog, EvalPlan, Farm, FarmConfig, FarmEvent, Manifest, Summary,
};
use learner::Checkpoint;

use crate::train::RESOLVED_CONFIG;
use crate::ConfigRequest;

/// The run was stopped by SIGINT or SIGTERM; what finished is on disk.
#[derive(Debug, thiserror::Error)]
#[error("interrupted: {done} of {total} {unit} are in {}; {resume} runs the rest", .log.display())]
pub struct Interrupted {
    /// Episodes (or a sweep's cells) recorded.
    pub done: usize,
    /// How many were asked for.
    pub total: usize,
    /// What `done` counts: `episodes` or `cells`.
    pub unit: &'static str,
    /// Where they are.
    pub log: PathBuf,
    /// The command that finishes the job.
    pub resume: String,
}

/// A checkpoint's step directory (`<run>/checkpoints/step-N`), its run directory and its sidecar.
fn locate(checkpoint: &Path) -> Result<(PathBuf, PathBuf, learner::Sidecar)> {
    let (step_dir, side) = Checkpoint::read_sidecar(checkpoint)
        .with_context(|| format!("reading checkpoint {}", checkpoint.display()))?;
    // <run>/checkpoint is a symlink to <run>/checkpoints/step-N: resolve it to find <run>.
    let step_dir = step_dir
        .canonicalize()
        .with_context(|| format!("resolving {}", step_dir.display()))?;
    let run_dir = step_dir
        .parent()
        .and_then(Path::parent)
        .map(Path::to_path_buf)
        .unwrap_or_else(|| step_dir.clone());
    Ok((step_dir, run_dir, side))
}

/// The configuration an evaluation of `checkpoint` resolves: `request` where it names a file or
/// a preset, else the checkpoint's run's own `run.resolved.toml` under `request`'s overrides,
/// so that a run is evaluated as it was set up (its preset's episode limit and env backend, say)
/// unless told otherwise. Returns that file too, where it is used.
pub fn config_request(
    checkpoint: &Path,
    request: ConfigRequest,
) -> Result<(ConfigRequest, Option<PathBuf>)> {
    if request.config.is_some() || request.preset.is_some() {
        return Ok((request, None));
    }
    // A checkpoint that cannot be read is reported by the evaluation, after the config's errors.
    let Ok((_, run_dir, _)) = locate(checkpoint) else {
        return Ok((request, None));
    };
    let own = run_dir.join(RESOLVED_CONFIG);
    if !own.is_file() {
        return Ok((request, None));
    }
    Ok((
        ConfigRequest {
            config: Some(own.clone()),
            ..request
        },
        Some(own),
    ))
}

/// What the farm is to run for a checkpoint, and the checkpoint's run directory.
pub fn plan(checkpoint: &Path, farm: &FarmConfig) -> Result<(EvalPlan, PathBuf, learner::Sidecar)> {
    let (step_dir, run_dir, side) = locate(checkpoint)?;
    side.check_task_env(&step_dir)?;
    if farm.hot_swap && std::fs::read_link(run_dir.join("checkpoint")).is_err() {
        bail!("farm.hot_swap: {} has no `checkpoint` link to watch (give a run directory's checkpoint)", run_dir.display());
    }
    let task = &side.task;
    let goal_task = side.slots.goal_dim.is_some();
    // Reward tasks: omega from the target return, as the reference's evaluation builds it.
    let target_return = task.ref_min + (task.ref_max - task.ref_min) * farm.return_target / 100.0;
    let c = side
        .reward_scale
        .map(|s| s.crtg_divisor as f64)
        .unwrap_or(1.0);
    let (artg, crtg) = (
        target_return / task.max_episode_steps as f64,
        target_return / c,
    );
    use learner::config::Conditioning::*;
    let omega = match side.slots.variant {
        _ if goal_task => vec![],
        WaypointNet => vec![artg, crtg],
        ConstantArtg => vec![artg],
        _ => vec![crtg],
    };
    // The actors' default is D4RL's frame; checkpoints from before the format was recorded are D4RL's.
    let format = side.dataset.format.unwrap_or(datasets::Format::D4rl);
    let data_frame = side.dataset.frame.unwrap_or(format.ant_maze_frame());
    let frame = (task.name.starts_with("antmaze") && data_frame == tasks::Frame::Gymnasium)
        .then(|| "gymnasium".to_string());
    let plan = EvalPlan {
        checkpoint: step_dir,
        step: side.step as u64,
        checkpoints: if farm.hot_swap {
            Checkpoints::FollowLink(run_dir.clone())
        } else {
            Checkpoints::Fixed
        },
        task: task.name.clone(),
        frame,
        omega,
        crtg_divisor: c,
        decrement_crtg: !goal_task && side.slots.variant != ConstantArtg,
        seeds: farm.seeds(),
    };
    Ok((plan, run_dir, side))
}

/// Runs the farm on `checkpoint` and writes its outputs into `<out or the run>/eval/`.
pub fn eval(
    checkpoint: &Path,
    farm_cfg: &FarmConfig,
    out: Option<&Path>,
    resume: bool,
) -> Result<(PathBuf, Summary)> {
    eval_with(checkpoint, farm_cfg, out, resume, &mut |_| Ok(()))
}

/// [`eval`], handing each episode to `on_episode` once it is on disk (a sweep records it in its
/// database); an error there stops the farm like a failed write.
pub fn eval_with(
    checkpoint: &Path,
    farm_cfg: &FarmConfig,
    out: Option<&Path>,
    resume: bool,
    on_episode: &mut dyn FnMut(&EpisodeRecord) -> Result<()>,
) -> Result<(PathBuf, Summary)> {
    farm_cfg.check()?;
    if let Some(w) = farm_cfg.server_precision(&procs::Machine::detect()).warning {
        eprintln!("warning: farm.precision: {w}");
    }
    let (mut plan, run_dir, side) = plan(checkpoint, farm_cfg)?;
    let dir = out.map(Path::to_path_buf).unwrap_or(run_dir).join("eval");
    let (mut log, done) = open_log(&dir, &plan, &side, farm_cfg, resume)?;
    plan.seeds.retain(|s| !done.iter().any(|r| r.seed == *s));
    let log_path = dir.join("episodes.jsonl");

    procs::signals::install();
    let handle = Farm::start(
        farm_cfg.clone(),
        plan,
        Binaries::beside_current_exe()?,
        Some(dir.join("farm.log")),
    )?;
    let mut this_run = vec![];
    let mut write_error = None;
    for event in handle.events().iter() {
        match event {
            FarmEvent::Episode(r) if write_error.is_none() => match log
                .append(&r)
                .map_err(anyhow::Error::from)
                .and_then(|()| on_episode(&r))
            {
                Ok(()) => this_run.push(r),
                Err(e) => {
                    // Stop at once: results that cannot be written must not be run for nothing.
                    handle.stop();
                    write_error = Some(e);
                }
            },
            FarmEvent::Episode(_) => {}
            FarmEvent::Restarted { who, reason } => eprintln!("farm: restarted {who}: {reason}"),
            FarmEvent::SwapFailed { dir, error, .. } => {
                eprintln!("farm: not swapped in: {dir}: {error}")
            }
            FarmEvent::RoundDone { .. } => {}
        }
    }
    let outcome = handle.wait();
    if let Some(e) = write_error {
        return Err(e.context(format!(
            "the farm stopped: the episodes written so far stay in {}",
            log_path.display()
        )));
    }
    let outcome = outcome?;
    let all: Vec<_> = done.into_iter().chain(this_run.iter().cloned()).collect();
    let (summary, round_trip) = Summary::new(&side.task.name, &all, &this_run, &outcome, farm_cfg);
    write_summary(&dir, &summary, &round_trip)?;
    Ok((dir, summary))
}

/// A farm run's `summary.json` and `latency.hgrm` (its round trips) into `dir`, atomically.
pub fn write_summary(
    dir: &Path,
    summary: &Summary,
    round_trip: &hdrhistogram::Histogram<u64>,
) -> Result<()> {
    for (name, text) in [
        ("summary.json", serde_json::to_string_pretty(summary)?),
        ("latency.hgrm", farm::summary::hgrm(round_trip)),
    ] {
        procs::write_atomic(&dir.join(name), text.as_bytes())
            .with_context(|| format!("writing {}", dir.join(name).display()))?;
    }
    Ok(())
}

/// The episode log of an evaluation of `plan` in `dir` (made if need be) and the episodes it
/// already holds: a new log under a new `farm.json`, or, with `resume`, the old one, after
/// checking that its `farm.json` describes the same evaluation.
pub fn open_log(
    dir: &Path,
    plan: &EvalPlan,
    side: &learner::Sidecar,
    farm_cfg: &FarmConfig,
    resume: bool,
) -> Result<(EpisodeLog, Vec<EpisodeRecord>)> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let manifest = Manifest {
        checkpoint: plan.checkpoint.display().to_string(),
        policy_sha256: side.policy_sha256.clone(),
        task: plan.task.clone(),
        seeds: plan.seeds.clone(),
        outcome_settings: serde_json::json!({
            "return_target": farm_cfg.return_target, "waypoints": farm_cfg.waypoints, "precision": farm_cfg.server_precision(&procs::Machine::detect()).precision,
            "null_model": farm_cfg.null_model, "hot_swap": farm_cfg.hot_swap, "trace_steps": farm_cfg.trace_steps,
            "max_episode_steps": farm_cfg.max_episode_steps, "frame": plan.frame,
        }),
    };
    let (manifest_path, log_path) = (dir.join("farm.json"), dir.join("episodes.jsonl"));
    if resume {
        manifest.check_resumable(&manifest_path)?;
        Ok(EpisodeLog::resume(&log_path)?)
    } else {
        manifest.write(&manifest_path)?;
        Ok((EpisodeLog::create(&log_path)?, vec![]))
    }
}

/// `[farm]` of a resolved config, with the command line's overrides.
pub fn farm_config(
    resolved: &crate::Resolved,
    actors: Option<usize>,
    episodes: Option<usize>,
) -> Result<FarmConfig> {
    let mut farm = resolved.farm()?;
    if let Some(a) = actors {
        farm.actors = a;
    }
    if let Some(e) = episodes {
        farm.episodes = e;
    }
    Ok(farm)
}

/// Prints the table; an interrupted run is an error (exit code 130) after it.
pub fn report(dir: &Path, summary: &Summary) -> Result<()> {
    print!("{}", summary.text(dir));
    if summary.interrupted {
        return Err(Interrupted {
            done: summary.episodes,
            total: summary.farm.episodes,
            unit: "episodes",
            log: dir.join("episodes.jsonl"),
            resume: "`wt eval --resume`".into(),
        }
        .into());
    }
    Ok(())
}
