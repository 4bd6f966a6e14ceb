//! What the report reads from the runs' own files rather than the database: the recorded
//! config and task of a run's final evaluation, its traced episodes, and the machine it trained
//! on. The waypoint-horizon, CRTG and maze series come from these.

use std::collections::BTreeMap;
use std::path::PathBuf;

use super::model::{CurvePoint, Run, Series};
use crate::figures;
use crate::stats::mean_std;

/// A maze figure: the map's rows (from the top) and one panel per group.
pub(super) type MazeFigure = (&'static [&'static str], Vec<figures::MazePanel>);

/// Where the runs trained: each machine and precision (from the runs' `train_summary.json`) with
/// how many runs it holds, as a line of report.md.
pub(super) fn machines_text(runs: &[Run], cell_dir: &dyn Fn(&str) -> Option<PathBuf>) -> String {
    let mut seen: BTreeMap<String, usize> = BTreeMap::new();
    for r in runs {
        let text = RunFiles::of(cell_dir, r).and_then(|f| {
            std::fs::read_to_string(f.cell.join("run").join("train_summary.json")).ok()
        });
        let summary: Option<serde_json::Value> = text.and_then(|t| serde_json::from_str(&t).ok());
        let key = match summary.as_ref().and_then(|s| {
            let m: procs::Machine = serde_json::from_value(s.get("machine")?.clone()).ok()?;
            let precision = s["precision"]["precision"]
                .as_str()
                .unwrap_or("?")
                .to_string();
            Some(format!("{}, trained in {precision}", m.describe()))
        }) {
            Some(k) => k,
            None => "a machine not recorded (a run from before machines were)".to_string(),
        };
        *seen.entry(key).or_default() += 1;
    }
    if seen.is_empty() {
        return String::new();
    }
    let parts: Vec<String> = seen
        .iter()
        .map(|(m, n)| format!("{m} ({n} runs)"))
        .collect();
    format!("Trained on: {}.\n\n", parts.join("; "))
}

/// The files of a done run's final evaluation: `cells/<id>/run/run.resolved.toml` and
/// `cells/<id>/eval-<step>/eval/{farm.json, episodes.jsonl}`.
struct RunFiles {
    cell: PathBuf,
    eval: PathBuf,
}

impl RunFiles {
    fn of(cell_dir: &dyn Fn(&str) -> Option<PathBuf>, run: &Run) -> Option<RunFiles> {
        let cell = cell_dir(&run.cell.id)?;
        let eval = cell.join(format!("eval-{}", run.step)).join("eval");
        Some(RunFiles { cell, eval })
    }

    /// The recorded config.
    fn config(&self) -> Option<toml::Table> {
        let text = std::fs::read_to_string(self.cell.join("run").join("run.resolved.toml")).ok()?;
        text.parse().ok()
    }

    /// The task the farm evaluated (its `farm.json`).
    fn task(&self) -> Option<&'static tasks::TaskSpec> {
        Some(self.task_and_frame()?.0)
    }

    /// The task, and the frame the traces are in (an ant maze's, as the checkpoint was
    /// trained; None: the task's default), from one read of `farm.json`.
    fn task_and_frame(&self) -> Option<(&'static tasks::TaskSpec, Option<tasks::Frame>)> {
        let manifest = self.manifest()?;
        let task = tasks::TaskSpec::by_name(manifest["task"].as_str()?)?;
        let frame = manifest["outcome_settings"]["frame"]
            .as_str()
            .and_then(|f| f.parse().ok());
        Some((task, frame))
    }

    fn manifest(&self) -> Option<serde_json::Value> {
        let text = std::fs::read_to_string(self.eval.join("farm.json")).ok()?;
        serde_json::from_str(&text).ok()
    }

    /// The episodes with a trace (`farm.trace_steps`), by seed.
    fn traced(&self) -> Vec<control::EpisodeRecord> {
        let Ok(text) = std::fs::read_to_string(self.eval.join("episodes.jsonl")) else {
            return vec![];
        };
        let mut traced: Vec<control::EpisodeRecord> = text
            .lines()
            .filter_map(|l| serde_json::from_str::<control::EpisodeRecord>(l).ok())
            .filter(|e| e.trace.as_ref().is_some_and(|t| !t.is_empty()))
            .collect();
        traced.sort_by_key(|e| e.seed);
        traced
    }
}

/// `policy.conditioning` of a recorded config.
fn conditioning(config: &toml::Table) -> Option<&str> {
    config.get("policy")?.get("conditioning")?.as_str()
}

/// The paper's Figure 4 (right): for each group of a reward task whose policy reads a CRTG, the
/// standard deviation over its traced episodes (every seed's) of that CRTG input at each step:
/// WT's is the reward waypoint network's CRTG (`waypoint[1]`), the decremented variant's its
/// target (`target[0]`); constant ARTG has none. Steps where fewer than two episodes are still
/// running are left out. The points reuse [`CurvePoint`]: the step, the episodes, the std in
/// `mean`.
pub(super) fn crtg_std_lines(
    cell_dir: &dyn Fn(&str) -> Option<PathBuf>,
    runs: &[Run],
    groups: &[String],
) -> Vec<Series> {
    let mut lines = vec![];
    for g in groups {
        let mut at_step: Vec<Vec<f64>> = vec![];
        for r in runs.iter().filter(|r| &r.cell.group == g) {
            let Some(files) = RunFiles::of(cell_dir, r) else {
                continue;
            };
            let reward = files
                .task()
                .is_some_and(|t| t.target == tasks::Target::Reward);
            let Some(config) = files.config().filter(|_| reward) else {
                continue;
            };
            let pick: fn(&control::TraceStep) -> Option<f32> = match conditioning(&config) {
                Some("waypoint_net") => |t| t.waypoint.get(1).copied(),
                Some("crtg_decrement") => |t| t.target.first().copied(),
                _ => continue,
            };
            for e in files.traced() {
                for (i, step) in e.trace.iter().flatten().enumerate() {
                    if at_step.len() <= i {
                        at_step.resize(i + 1, vec![]);
                    }
                    at_step[i].extend(pick(step).map(f64::from));
                }
            }
        }
        let points: Vec<CurvePoint> = at_step
            .iter()
            .enumerate()
            .filter(|(_, v)| v.len() >= 2)
            .filter_map(|(i, v)| {
                let (_, std) = mean_std(v)?;
                Some(CurvePoint {
                    step: i as u64,
                    n: v.len(),
                    mean: std,
                    std: 0.0,
                })
            })
            .collect();
        if !points.is_empty() {
            lines.push((g.clone(), points));
        }
    }
    lines
}

/// Success against the waypoint horizon, one line per goal task whose runs span three horizons
/// or more: each run's K from its recorded config (`cells/<id>/run/run.resolved.toml`), 0 for the
/// global-goal variant and `waypoint.horizon` for WT; other variants are left out. The points
/// reuse [`CurvePoint`], K in `step`.
pub(super) fn horizon_lines(
    cell_dir: &dyn Fn(&str) -> Option<PathBuf>,
    runs: &[Run],
) -> Vec<Series> {
    let mut by_task: BTreeMap<String, BTreeMap<u64, Vec<f64>>> = BTreeMap::new();
    for r in runs {
        let Some(files) = RunFiles::of(cell_dir, r) else {
            continue;
        };
        let Some(config) = files.config() else {
            continue;
        };
        let horizon = match conditioning(&config) {
            Some("global_goal") => Some(0),
            Some("waypoint_net") => config
                .get("waypoint")
                .and_then(|w| w.get("horizon"))
                .and_then(|h| h.as_integer())
                .and_then(|h| u64::try_from(h).ok()),
            _ => None,
        };
        let (Some(k), Some(task)) = (horizon, files.task()) else {
            continue;
        };
        if matches!(task.target, tasks::Target::Goal { .. }) {
            let points = by_task.entry(task.name.clone()).or_default();
            points.entry(k).or_default().push(100.0 * r.success);
        }
    }
    by_task
        .into_iter()
        .filter(|(_, ks)| ks.len() >= 3)
        .map(|(task, ks)| {
            let points = ks
                .into_iter()
                .filter_map(|(k, success)| {
                    let (mean, std) = mean_std(&success)?;
                    Some(CurvePoint {
                        step: k,
                        n: success.len(),
                        mean,
                        std,
                    })
                })
                .collect();
            (task, points)
        })
        .collect()
}

/// Episodes per panel of the maze figure, and the waypoints' spacing along them (in steps).
pub(super) const MAZE_EPISODES: usize = 6;
pub(super) const MAZE_WAYPOINT_EVERY: usize = 10;
/// Squares to a cell (per side) of the visit counts under the maze figure's lines.
pub(super) const MAZE_VISITS_PER_CELL: usize = 4;

/// The maze figure's panels: for each group on a maze task, its first seed's traced episodes
/// of the final checkpoint, read from the cell's files (`cells/<id>/eval-<step>/eval/`): all of
/// them counted as visits, the first few drawn. None where no run has traces (the spec did not
/// set `farm.trace_steps`) or the task has no maze map.
pub(super) fn maze_panels(
    cell_dir: &dyn Fn(&str) -> Option<PathBuf>,
    runs: &[Run],
    groups: &[String],
) -> Option<MazeFigure> {
    let mut map = None;
    let mut panels = vec![];
    for g in groups {
        let Some(run) = runs
            .iter()
            .filter(|r| &r.cell.group == g)
            .min_by_key(|r| r.cell.seed)
        else {
            continue;
        };
        let Some(files) = RunFiles::of(cell_dir, run) else {
            continue;
        };
        let Some((task, frame)) = files.task_and_frame() else {
            continue;
        };
        let Some((name, rows)) = task.maze_name().and_then(tasks::maze_map) else {
            continue;
        };
        // Every panel on one map: the first group's.
        if map.is_some_and(|(n, _)| n != name) {
            continue;
        }
        let all = files.traced();
        if all.is_empty() {
            continue;
        }
        map = Some((name, rows));
        let on_map = |v: &[f32]| {
            let xy = [
                v.first().copied().unwrap_or(0.0) as f64,
                v.get(1).copied().unwrap_or(0.0) as f64,
            ];
            task.xy_on_map(xy, frame)
        };
        let steps = |e: &control::EpisodeRecord| e.trace.clone().unwrap_or_default();
        // Every traced episode's visits (the paper's Figure 2 heat maps), a few drawn as lines.
        let mut visits = figures::Visits::new(rows.len(), rows[0].len(), MAZE_VISITS_PER_CELL);
        for t in all.iter().flat_map(steps) {
            if let Some(p) = on_map(&t.state) {
                visits.add(p);
            }
        }
        let reached = all.iter().filter(|e| e.success).count();
        let traced = &all[..all.len().min(MAZE_EPISODES)];
        panels.push(figures::MazePanel {
            label: format!("{g}: {reached}/{} at the goal", all.len()),
            paths: traced
                .iter()
                .map(|e| steps(e).iter().filter_map(|t| on_map(&t.state)).collect())
                .collect(),
            waypoints: traced
                .iter()
                .map(|e| {
                    steps(e)
                        .iter()
                        .filter(|t| t.waypoint.len() >= 2)
                        .filter_map(|t| on_map(&t.waypoint))
                        .collect()
                })
                .filter(|w: &Vec<(f64, f64)>| !w.is_empty())
                .collect(),
            start_goals: task.start_goals_on_map(),
            visits: Some(visits),
        });
    }
    Some((map?.1, panels))
}
