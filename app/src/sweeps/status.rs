//! Where a sweep's cells stand: done, running (with progress and time left), failed,
//! interrupted (with where it goes on from), pending.

use std::path::Path;

use anyhow::Result;
use sweep::{Db, Status};

use super::{cell_dir, db_path};

/// Where a running cell stands: its phase with the step out of the total, and the seconds it
/// has left (from its own speed so far, and the done cells' evaluation times).
struct CellProgress {
    phase: String,
    left_s: Option<f64>,
}

/// A running cell's progress, read from its files: the last lines of `run/train.jsonl` against
/// `run/run.resolved.toml`'s step counts, then the evaluations' episode logs.
fn cell_progress(dir: &Path, id: &str, mean_eval_s: Option<f64>) -> CellProgress {
    let run = cell_dir(dir, id).join("run");
    let config: Option<toml::Table> =
        std::fs::read_to_string(run.join(crate::train::RESOLVED_CONFIG))
            .ok()
            .and_then(|t| toml::from_str(&t).ok());
    let total = |section: &str, key: &str| {
        config
            .as_ref()
            .and_then(|c| c.get(section)?.get(key)?.as_integer())
            .map(|v| v.max(0) as f64)
    };
    let (waypoint_steps, policy_steps) = (total("waypoint", "steps"), total("train", "steps"));
    let has_waypoint = config.as_ref().is_some_and(|c| {
        c.get("policy")
            .and_then(|p| p.get("conditioning"))
            .and_then(|v| v.as_str())
            .is_some_and(|v| v == "waypoint_net")
    });
    let lines: Vec<serde_json::Value> = std::fs::read_to_string(run.join("train.jsonl"))
        .unwrap_or_default()
        .lines()
        .filter_map(|l| serde_json::from_str(l).ok())
        .collect();
    let last = |model: &str| {
        lines
            .iter()
            .rev()
            .find(|l| l["model"] == model && l["steps_per_s"].is_number())
            .map(|l| {
                (
                    l["step"].as_f64().unwrap_or(0.0),
                    l["steps_per_s"].as_f64().unwrap_or(0.0),
                )
            })
    };
    let left = |done: f64, total: Option<f64>, per_s: f64| {
        total
            .filter(|_| per_s > 0.0)
            .map(|t| (t - done).max(0.0) / per_s)
    };
    if run.join("train_summary.json").exists() {
        let episodes: usize = std::fs::read_dir(cell_dir(dir, id))
            .into_iter()
            .flatten()
            .flatten()
            .filter(|e| e.file_name().to_string_lossy().starts_with("eval-"))
            .map(|e| {
                std::fs::read_to_string(e.path().join("eval/episodes.jsonl"))
                    .map_or(0, |t| t.lines().count())
            })
            .sum();
        return CellProgress {
            phase: format!("evaluation, {episodes} episodes done"),
            left_s: mean_eval_s,
        };
    }
    match (last("policy"), last("waypoint")) {
        (Some((step, per_s)), _) => CellProgress {
            phase: format!(
                "policy {step:.0}/{}",
                policy_steps.map_or("?".into(), |t| format!("{t:.0}"))
            ),
            left_s: left(step, policy_steps, per_s).map(|s| s + mean_eval_s.unwrap_or(0.0)),
        },
        (None, Some((step, per_s))) => CellProgress {
            phase: format!(
                "waypoint net {step:.0}/{}",
                waypoint_steps.map_or("?".into(), |t| format!("{t:.0}"))
            ),
            // The policy's speed is not known yet: only the waypoint network's time counts.
            left_s: left(step, waypoint_steps, per_s),
        },
        (None, None) if lines.is_empty() => CellProgress {
            phase: "starting".into(),
            left_s: None,
        },
        (None, None) => CellProgress {
            phase: if has_waypoint {
                "waypoint net 0".into()
            } else {
                "policy 0".into()
            },
            left_s: None,
        },
    }
}

/// Where an interrupted cell goes on from: its training's resume point, its evaluation, or a
/// fresh start where it stopped before its first resume point.
fn resume_text(dir: &Path, id: &str) -> String {
    let run = cell_dir(dir, id).join("run");
    if run.join("train_summary.json").exists() {
        return "trained; its evaluation goes on with the missing episodes".into();
    }
    match learner::resume::saved_step(&run) {
        Some(step) => format!("goes on from its resume point at policy step {step}"),
        None => "starts again (stopped before its first resume point)".into(),
    }
}

/// `1 h 05 min`, `12 min`, `40 s`.
fn duration_text(s: f64) -> String {
    let s = s.max(0.0).round() as u64;
    match s {
        0..=99 => format!("{s} s"),
        100..=3599 => format!("{} min", (s + 30) / 60),
        _ => format!("{} h {:02} min", s / 3600, (s % 3600 + 30) / 60),
    }
}

pub(super) fn status_text(dir: &Path, db: &Db) -> Result<String> {
    let cells = db.cells()?;
    let episodes = db.episodes()?;
    let done: Vec<&sweep::db::CellRow> =
        cells.iter().filter(|c| c.status == Status::Done).collect();
    let mean = |v: Vec<f64>| (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64);
    let mean_eval_s = mean(done.iter().filter_map(|c| c.eval_s).collect());
    let mean_cell_s = mean(
        done.iter()
            .filter_map(|c| Some(c.train_s? + c.eval_s? + c.overhead_s.unwrap_or(0.0)))
            .collect(),
    );
    let mut running_left = vec![];
    let mut t = format!(
        "{:<13} {:<11} {:>8} {:>8} {:>10}  {}\n",
        "cell", "status", "train s", "eval s", "score", "config"
    );
    for c in &cells {
        let last = episodes
            .iter()
            .filter(|e| e.cell == c.id)
            .map(|e| e.step)
            .max();
        let scores: Vec<f64> = episodes
            .iter()
            .filter(|e| e.cell == c.id && Some(e.step) == last && e.error.is_none())
            .filter_map(|e| e.score)
            .collect();
        let score = sweep::stats::mean_std(&scores).map_or("-".into(), |(m, _)| format!("{m:.1}"));
        let secs = |v: Option<f64>| v.map_or("-".into(), |x| format!("{x:.1}"));
        t += &format!(
            "{:<13} {:<11} {:>8} {:>8} {:>10}  {}\n",
            c.id,
            c.status.as_str(),
            secs(c.train_s),
            secs(c.eval_s),
            score,
            c.label
        );
        if let Some(e) = &c.error {
            t += &format!("              error: {}\n", e.lines().next().unwrap_or(""));
        }
        if c.status == Status::Interrupted {
            t += &format!("              {}\n", resume_text(dir, &c.id));
        }
        if c.status == Status::Running {
            let p = cell_progress(dir, &c.id, mean_eval_s);
            t += &format!(
                "              {}, {}\n",
                p.phase,
                p.left_s.map_or("time left unknown".into(), |s| format!(
                    "about {} left",
                    duration_text(s)
                ))
            );
            running_left.push(p.left_s);
        }
    }
    let count = |s: Status| cells.iter().filter(|c| c.status == s).count();
    t += &format!(
        "{}: {} done, {} running, {} failed, {} interrupted, {} pending\n",
        dir.display(),
        count(Status::Done),
        count(Status::Running),
        count(Status::Failed),
        count(Status::Interrupted),
        count(Status::Pending)
    );
    // Cells run as many at a time as are running now (at least one).
    let at_once = running_left.len().max(1) as f64;
    // An interrupted cell has less left than a pending one; counted whole, the estimate errs long.
    let pending = (count(Status::Pending) + count(Status::Interrupted)) as f64;
    let sweep_left = match (mean_cell_s, running_left.iter().all(Option::is_some)) {
        (Some(cell_s), true) => {
            let running: f64 = running_left.iter().flatten().sum();
            Some((running + pending * cell_s) / at_once)
        }
        _ if pending == 0.0 && running_left.iter().all(Option::is_some) => {
            running_left.iter().flatten().copied().reduce(f64::max)
        }
        _ => None,
    };
    t += &match sweep_left {
        _ if pending == 0.0 && running_left.is_empty() => {
            "time left: none, nothing is pending or running\n".to_string()
        }
        Some(s) => format!(
            "time left: about {} at {at_once} cell{} at a time\n",
            duration_text(s),
            if at_once == 1.0 { "" } else { "s" }
        ),
        None if pending > 0.0 => "time left: unknown until a cell is done\n".to_string(),
        None => "time left: unknown\n".to_string(),
    };
    Ok(t)
}

/// The status table of the sweep in `dir` (`wt sweep status`): each cell's state, timings and
/// score, a running cell's progress, and the time left.
pub fn status(dir: &Path) -> Result<String> {
    anyhow::ensure!(
        db_path(dir).exists(),
        "{}: no results.sqlite (not a sweep directory?)",
        dir.display()
    );
    let db = Db::open(&db_path(dir))?;
    status_text(dir, &db)
}
