//! One cell of a sweep: its training (resumed where it stopped), the evaluation of each of its
//! checkpoints, and its record in the database and in its own files.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result};
use sweep::{Cell, Db, Spec, Status};

use super::collect::{record_eval, tensorboard_eval, train_metrics};
use super::{cell_dir, db_path, resolve, tensorboard_dir, CellFile, Sink};

/// What goes on with an interrupted cell, its training's or its evaluation's.
pub(super) const SWEEP_RESUME: &str = "the sweep's next `wt sweep run`";

/// How one cell runs.
#[derive(Debug, Clone, Default)]
pub struct CellRun {
    /// Write only the cell's own files, not results.sqlite: for cells on several machines over
    /// a shared filesystem, where SQLite's locking is not safe (`collect` merges them).
    pub files_only: bool,
    /// libtorch threads for the cell's training (overrides runtime.threads).
    pub threads: Option<usize>,
}

/// Runs the cell `id` of the sweep in `dir` (`wt sweep cell`): trains it (or goes on from its
/// resume point), evaluates its checkpoints, and records it.
pub fn cell(dir: &Path, id: &str, how: &CellRun) -> Result<()> {
    let started = Instant::now();
    let spec = Spec::load(&dir.join("spec.toml"))?;
    let cell = spec
        .cells()
        .into_iter()
        .find(|c| c.id == id)
        .with_context(|| format!("{}: no cell `{}` in its spec.toml", dir.display(), id))?;
    let sink = if how.files_only {
        Sink::Files
    } else {
        Sink::Db(Db::open(&db_path(dir))?)
    };
    let done_in_db = matches!(&sink, Sink::Db(db) if db.status(&cell.id)? == Some(Status::Done));
    if done_in_db || CellFile::read(dir, &cell.id).is_some_and(|f| f.status == "done") {
        println!("cell {} is done", cell.id);
        return Ok(());
    }
    if let Sink::Db(db) = &sink {
        db.start_cell(&cell.id)?;
    }
    CellFile::unfinished("running", None).write(dir, &cell.id)?;
    anyhow::ensure!(how.threads != Some(0), "--threads must be at least 1");
    let Err(e) = run_cell(dir, &spec, &cell, &sink, started, how.threads) else {
        return Ok(());
    };
    match e.downcast::<crate::Interrupted>() {
        Ok(interrupted) => {
            if let Sink::Db(db) = &sink {
                db.interrupt_cell(&cell.id)?;
            }
            CellFile::unfinished("interrupted", None).write(dir, &cell.id)?;
            Err(crate::Interrupted {
                resume: SWEEP_RESUME.into(),
                ..interrupted
            }
            .into())
        }
        Err(e) => {
            let error = format!("{e:#}");
            if let Sink::Db(db) = &sink {
                db.fail_cell(&cell.id, &error)?;
            }
            CellFile::unfinished("failed", Some(error)).write(dir, &cell.id)?;
            Err(e)
        }
    }
}

/// Trains and evaluates one cell. Its timings split the compute (the trainer's own wall time,
/// the farm's rollouts from its start barrier) from the sweep's overhead: everything else since
/// `started` (config, data load, farm start-up, database and file writes).
fn run_cell(
    dir: &Path,
    spec: &Spec,
    cell: &Cell,
    sink: &Sink,
    started: Instant,
    threads: Option<usize>,
) -> Result<()> {
    let cdir = cell_dir(dir, &cell.id);
    let mut resolved = resolve(spec, cell)?;
    if let Some(t) = threads {
        resolved.set_threads(t);
    }
    // Cells share the default dataset; the generator writes it atomically, so two cells that
    // make it at once waste a little time and nothing else.
    let (data, _) = crate::data::ensure_dataset(&resolved)?;
    resolved.set_data_path(data.canonicalize().unwrap_or(data));
    let farm = crate::eval::farm_config(&resolved, None, None)?;
    let run_dir = cdir.join("run");
    if farm.hot_swap && spec.sweep.eval_every > 0 {
        return super::live::run(dir, cell, sink, started, resolved, farm);
    }
    let tensorboard = tensorboard_dir(dir, cell);
    let train_s = match training_state(&run_dir)? {
        Training::Finished(wall_s) => wall_s,
        state => {
            let resume = state == Training::Resumable;
            if !resume {
                // A training begun again starts its TensorBoard run again too.
                remove_tree(&tensorboard)?;
            }
            let opts = learner::TrainOptions {
                tensorboard: Some(tensorboard.clone()),
                resume,
                ..Default::default()
            };
            crate::train::train_run_with(&resolved, Some(&run_dir), opts)?
                .1
                .wall_s
        }
    };
    if let Sink::Db(db) = sink {
        db.add_train_metrics(&cell.id, &train_metrics(&run_dir.join("train.jsonl"))?)?;
    }
    // The checkpoints to evaluate: every one saved (train.save_every = eval_every), the final included.
    let mut steps = checkpoint_steps(&run_dir)?;
    steps.sort();
    let mut eval_s = 0.0;
    let mut sha = String::new();
    for (step, ckpt) in &steps {
        let out = cdir.join(format!("eval-{step}"));
        let resume = out.join("eval/farm.json").exists();
        let id = cell.id.clone();
        let (eval_dir, summary) =
            crate::eval::eval_with(ckpt, &farm, Some(&out), resume, &mut |e| {
                sink.episode(&id, *step, e)
            })?;
        eval_s += summary.wall_s;
        if summary.interrupted {
            return Err(crate::Interrupted {
                done: summary.episodes,
                total: farm.episodes,
                unit: "episodes",
                log: eval_dir.join("episodes.jsonl"),
                resume: SWEEP_RESUME.into(),
            }
            .into());
        }
        if let Sink::Db(db) = sink {
            record_eval(db, &cell.id, *step, &eval_dir)?;
        }
        tensorboard_eval(&tensorboard, *step, &eval_dir)?;
        sha = learner::Checkpoint::read_sidecar(ckpt)?.1.policy_sha256;
    }
    let overhead_s = (started.elapsed().as_secs_f64() - train_s - eval_s).max(0.0);
    finish_cell(dir, &cell.id, sink, train_s, eval_s, overhead_s, sha)
}

pub(super) fn finish_cell(
    dir: &Path,
    id: &str,
    sink: &Sink,
    train_s: f64,
    eval_s: f64,
    overhead_s: f64,
    sha: String,
) -> Result<()> {
    if let Sink::Db(db) = sink {
        db.finish_cell(id, train_s, eval_s, overhead_s, &sha)?;
    }
    CellFile {
        status: "done".into(),
        error: None,
        train_s: Some(train_s),
        eval_s: Some(eval_s),
        overhead_s: Some(overhead_s),
        checkpoint_sha256: Some(sha),
    }
    .write(dir, id)
}

/// A cell's training: finished (its summary exists), resumable (a resume point exists), or
/// fresh (an interrupted one without a resume point is removed, to run again cleanly: same seed,
/// same weights).
pub(super) fn training_state(run_dir: &Path) -> Result<Training> {
    let summary_path = run_dir.join("train_summary.json");
    if summary_path.exists() {
        let s: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&summary_path)?)
                .with_context(|| format!("reading {}", summary_path.display()))?;
        return Ok(Training::Finished(s["wall_s"].as_f64().unwrap_or(0.0)));
    }
    if learner::resume::exists(run_dir) {
        return Ok(Training::Resumable);
    }
    if run_dir.exists() {
        std::fs::remove_dir_all(run_dir).with_context(|| {
            format!("removing the interrupted training in {}", run_dir.display())
        })?;
    }
    Ok(Training::Fresh)
}

/// Where a cell's training stands.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum Training {
    /// Done: its wall seconds.
    Finished(f64),
    /// Interrupted after a resume point: it goes on from there.
    Resumable,
    /// Not begun, or interrupted before its first resume point (and removed).
    Fresh,
}

/// `(step, directory)` of every checkpoint a run saved.
pub(super) fn checkpoint_steps(run_dir: &Path) -> Result<Vec<(u64, PathBuf)>> {
    Ok(std::fs::read_dir(run_dir.join("checkpoints"))
        .with_context(|| format!("listing {}", run_dir.join("checkpoints").display()))?
        .flatten()
        .filter_map(|e| {
            e.file_name()
                .to_string_lossy()
                .strip_prefix("step-")
                .and_then(|s| s.parse().ok())
                .map(|s: u64| (s, e.path()))
        })
        .collect())
}

/// Removes `path` and what it holds; a path that is not there is fine.
pub(super) fn remove_tree(path: &Path) -> Result<()> {
    match std::fs::remove_dir_all(path) {
        Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
            Err(e).with_context(|| format!("removing {}", path.display()))
        }
        _ => Ok(()),
    }
}
