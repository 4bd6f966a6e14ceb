//! A cell's files into the database and TensorBoard: its episodes, its evaluations' figures,
//! its training metrics.

use std::path::Path;

use anyhow::{Context, Result};
use sweep::db::EvalRow;
use sweep::{Db, Spec};

use super::status::status_text;
use super::{cell_dir, config_text, db_path, CellFile};

/// Reads every cell's files in the sweep `dir` into its database (`wt sweep collect`, after a
/// cluster ran the cells), and returns its status table.
pub fn collect(dir: &Path) -> Result<String> {
    let spec = Spec::load(&dir.join("spec.toml"))?;
    let db = Db::open(&db_path(dir))?;
    let cells = spec.cells();
    db.add_cells(&cells, |c| config_text(&spec, c))?;
    let mut read = 0;
    for c in &cells {
        let Some(file) = CellFile::read(dir, &c.id) else {
            continue;
        };
        let cdir = cell_dir(dir, &c.id);
        for e in std::fs::read_dir(&cdir)?.flatten() {
            let name = e.file_name().to_string_lossy().into_owned();
            if let Some(step) = name
                .strip_prefix("eval-")
                .and_then(|s| s.parse::<u64>().ok())
            {
                if eval_figures(&e.path().join("eval"))?.is_some() {
                    record_eval(&db, &c.id, step, &e.path().join("eval"))?;
                }
            }
        }
        let train_log = cdir.join("run/train.jsonl");
        if train_log.exists() {
            db.add_train_metrics(&c.id, &train_metrics(&train_log)?)?;
        }
        match file.status.as_str() {
            "done" => db.finish_cell(
                &c.id,
                file.train_s.unwrap_or(0.0),
                file.eval_s.unwrap_or(0.0),
                file.overhead_s.unwrap_or(0.0),
                file.checkpoint_sha256.as_deref().unwrap_or(""),
            )?,
            "failed" => db.fail_cell(&c.id, file.error.as_deref().unwrap_or("failed"))?,
            "interrupted" => db.interrupt_cell(&c.id)?,
            _ => db.start_cell(&c.id)?,
        }
        read += 1;
    }
    Ok(format!(
        "collected            {read} of {} cells into {}\n{}",
        cells.len(),
        db_path(dir).display(),
        status_text(dir, &db)?
    ))
}

/// An evaluation's success, score and throughput as TensorBoard scalars at its training step.
pub(super) fn tensorboard_eval(run: &Path, step: u64, eval_dir: &Path) -> Result<()> {
    let log = eval_dir.join("episodes.jsonl");
    let episodes: Vec<control::EpisodeRecord> = std::fs::read_to_string(&log)
        .with_context(|| format!("reading {}", log.display()))?
        .lines()
        .filter_map(|l| serde_json::from_str(l).ok())
        .filter(|e: &control::EpisodeRecord| e.is_ok())
        .collect();
    let mut events = tb_events::EventWriter::create(run, &format!("eval-{step}"))?;
    if !episodes.is_empty() {
        let n = episodes.len() as f64;
        let success = episodes.iter().filter(|e| e.success).count() as f64 / n;
        events.scalar("eval/success_pct", step, 100.0 * success)?;
        let scores: Vec<f64> = episodes.iter().filter_map(|e| e.score).collect();
        if !scores.is_empty() {
            let mean = scores.iter().sum::<f64>() / scores.len() as f64;
            events.scalar("eval/score", step, mean)?;
        }
    }
    if let Some((steps_per_s, _, _)) = eval_figures(eval_dir)? {
        events.scalar("eval/env_steps_per_s", step, steps_per_s)?;
    }
    Ok(())
}

/// An evaluation's files into the database: every episode on disk (also one whose streamed
/// insert a kill cut off, or that a cluster task wrote), and the farm's figures.
pub(super) fn record_eval(db: &Db, cell: &str, step: u64, eval_dir: &Path) -> Result<()> {
    let log = eval_dir.join("episodes.jsonl");
    for line in std::fs::read_to_string(&log)
        .with_context(|| format!("reading {}", log.display()))?
        .lines()
    {
        db.add_episode(
            cell,
            step,
            &serde_json::from_str(line)
                .with_context(|| format!("{}: a bad line", log.display()))?,
        )?;
    }
    let (steps_per_s, rt_p50_us, rt_p99_us) = eval_figures(eval_dir)?.with_context(|| {
        format!(
            "{}: neither summary.json nor round.json",
            eval_dir.display()
        )
    })?;
    db.add_eval(&EvalRow {
        cell: cell.to_string(),
        step,
        steps_per_s,
        rt_p50_us,
        rt_p99_us,
    })?;
    Ok(())
}

/// An evaluation's throughput and round-trip p50 and p99: from its own `summary.json`, or, for
/// a round of a live cell, its `round.json` and the live farm's latencies (all rounds together).
/// None while the evaluation is not finished.
fn eval_figures(eval_dir: &Path) -> Result<Option<(f64, f64, f64)>> {
    let read = |p: &Path| -> Result<Option<serde_json::Value>> {
        if !p.exists() {
            return Ok(None);
        }
        Ok(Some(
            serde_json::from_str(&std::fs::read_to_string(p)?)
                .with_context(|| format!("reading {}", p.display()))?,
        ))
    };
    let num = |v: &serde_json::Value| v.as_f64().unwrap_or(f64::NAN);
    if let Some(s) = read(&eval_dir.join("summary.json"))? {
        return Ok(Some((
            num(&s["steps_per_s"]),
            num(&s["latency_us"]["p50"]),
            num(&s["latency_us"]["p99"]),
        )));
    }
    let Some(round) = read(&eval_dir.join("round.json"))? else {
        return Ok(None);
    };
    // <cell>/eval-<step>/eval -> <cell>/eval-live/eval/summary.json
    let live = eval_dir
        .parent()
        .and_then(Path::parent)
        .map(|c| c.join("eval-live/eval/summary.json"));
    let farm = match live {
        Some(p) => read(&p)?,
        None => None,
    };
    let rt = |q: &str| farm.as_ref().map_or(f64::NAN, |f| num(&f["latency_us"][q]));
    Ok(Some((num(&round["steps_per_s"]), rt("p50"), rt("p99"))))
}

/// `(model, step, key, value)` of every number in `train.jsonl`.
pub(super) fn train_metrics(path: &Path) -> Result<Vec<(String, u64, String, f64)>> {
    let mut rows = vec![];
    for line in std::fs::read_to_string(path)
        .with_context(|| format!("reading {}", path.display()))?
        .lines()
    {
        let v: serde_json::Value = serde_json::from_str(line)
            .with_context(|| format!("{}: a line that is not JSON", path.display()))?;
        rows.extend(
            learner::train::log_metrics(&v)
                .into_iter()
                .map(|(model, step, key, x)| (model.to_string(), step, key.to_string(), x)),
        );
    }
    Ok(rows)
}
