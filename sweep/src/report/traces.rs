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

/// One point of success against the waypoint network's RMSE: the runs of one training length.
pub(super) struct RmsePoint {
    /// `waypoint.steps`.
    pub(super) waypoint_steps: u64,
    /// The runs' mean held-out RMSE (each run's last `val_rmse`).
    pub(super) rmse: f64,
    pub(super) n: usize,
    /// Success %, mean and std over the runs.
    pub(super) mean: f64,
    pub(super) std: f64,
}

/// A labelled line of [`RmsePoint`]s, ascending in RMSE.
pub(super) type RmseSeries = (String, Vec<RmsePoint>);

/// Success against the goal waypoint network's held-out RMSE, its training length varied at one
/// horizon (the paper's Figure 3, right): one line per goal task and K whose WT runs span three
/// `waypoint.steps` or more, a point per length at its runs' mean RMSE (`rmse` of a cell: its
/// last logged `val_rmse`).
pub(super) fn waypoint_rmse_lines(
    cell_dir: &dyn Fn(&str) -> Option<PathBuf>,
    runs: &[Run],
    rmse: &dyn Fn(&str) -> Option<f64>,
) -> Vec<RmseSeries> {
    type ByLength = BTreeMap<u64, Vec<(f64, f64)>>;
    let mut by_line: BTreeMap<(String, i64), ByLength> = BTreeMap::new();
    for r in runs {
        let Some(files) = RunFiles::of(cell_dir, r) else {
            continue;
        };
        let Some(config) = files.config() else {
            continue;
        };
        if conditioning(&config) != Some("waypoint_net") {
            continue;
        }
        let waypoint = config.get("waypoint");
        let int = |key: &str| {
            waypoint
                .and_then(|w| w.get(key))
                .and_then(|v| v.as_integer())
        };
        let (Some(k), Some(steps), Some(rmse), Some(task)) =
            (int("horizon"), int("steps"), rmse(&r.cell.id), files.task())
        else {
            continue;
        };
        if matches!(task.target, tasks::Target::Goal { .. }) {
            by_line
                .entry((task.name.clone(), k))
                .or_default()
                .entry(steps.max(0) as u64)
                .or_default()
                .push((rmse, 100.0 * r.success));
        }
    }
    by_line
        .into_iter()
        .filter(|(_, lengths)| lengths.len() >= 3)
        .map(|((task, k), lengths)| {
            let mut points: Vec<RmsePoint> = lengths
                .into_iter()
                .filter_map(|(waypoint_steps, runs)| {
                    let rmses: Vec<f64> = runs.iter().map(|r| r.0).collect();
                    let success: Vec<f64> = runs.iter().map(|r| r.1).collect();
                    let (mean, std) = mean_std(&success)?;
                    Some(RmsePoint {
                        waypoint_steps,
                        rmse: mean_std(&rmses)?.0,
                        n: runs.len(),
                        mean,
                        std,
                    })
                })
                .collect();
            points.sort_by(|a, b| a.rmse.total_cmp(&b.rmse));
            (format!("{task}, K = {k}"), points)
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::db::{CellRow, Status};

    fn cell(id: &str, seed: u64) -> CellRow {
        CellRow {
            id: id.into(),
            index: 0,
            label: id.into(),
            group: id.into(),
            seed,
            status: Status::Done,
            error: None,
            train_s: None,
            eval_s: None,
            overhead_s: None,
            started: None,
            finished: None,
        }
    }

    /// A run's recorded config and evaluated task, as a cell's files hold them.
    fn write_run(dir: &std::path::Path, id: &str, conditioning: &str, horizon: u64, steps: u64) {
        let cell = dir.join(id);
        std::fs::create_dir_all(cell.join("run")).unwrap();
        std::fs::create_dir_all(cell.join("eval-5000/eval")).unwrap();
        let config = format!("[policy]\nconditioning = \"{conditioning}\"\n[waypoint]\nhorizon = {horizon}\nsteps = {steps}\n");
        std::fs::write(cell.join("run/run.resolved.toml"), config).unwrap();
        std::fs::write(
            cell.join("eval-5000/eval/farm.json"),
            r#"{"task": "antmaze-large"}"#,
        )
        .unwrap();
    }

    #[test]
    fn success_against_rmse_is_a_line_per_horizon_over_three_training_lengths_or_more() {
        let tmp = tempfile::tempdir().unwrap();
        // (id, conditioning, K, waypoint.steps, seed, success, rmse)
        let runs_spec = [
            ("a0", "waypoint_net", 30, 300, 0, 0.2, 1.2),
            ("a1", "waypoint_net", 30, 300, 1, 0.4, 1.0),
            ("b0", "waypoint_net", 30, 1000, 0, 0.6, 0.7),
            ("c0", "waypoint_net", 30, 10000, 0, 0.8, 0.5),
            ("c1", "waypoint_net", 30, 10000, 1, 0.7, 0.6),
            // Another horizon with two lengths only, and the global goal: no line of theirs.
            ("d0", "waypoint_net", 10, 300, 0, 0.5, 0.3),
            ("d1", "waypoint_net", 10, 10000, 0, 0.5, 0.2),
            ("g0", "global_goal", 30, 300, 0, 0.1, 9.0),
        ];
        let cells: Vec<CellRow> = runs_spec.iter().map(|r| cell(r.0, r.4)).collect();
        for r in &runs_spec {
            write_run(tmp.path(), r.0, r.1, r.2, r.3);
        }
        let runs: Vec<Run> = cells
            .iter()
            .zip(&runs_spec)
            .map(|(c, r)| Run {
                cell: c,
                step: 5000,
                tally: Default::default(),
                score: 100.0 * r.5,
                success: r.5,
            })
            .collect();
        let dir = tmp.path().to_path_buf();
        let cell_dir = move |id: &str| Some(dir.join(id));
        let rmse = |id: &str| runs_spec.iter().find(|r| r.0 == id).map(|r| r.6);
        let lines = waypoint_rmse_lines(&cell_dir, &runs, &rmse);
        assert_eq!(lines.len(), 1, "only K = 30 spans three lengths");
        let (label, points) = &lines[0];
        assert_eq!(label, "antmaze-large, K = 30");
        let got: Vec<(u64, usize)> = points.iter().map(|p| (p.waypoint_steps, p.n)).collect();
        assert_eq!(got, [(10000, 2), (1000, 1), (300, 2)], "ascending in RMSE");
        let longest = &points[0];
        assert!((longest.rmse - 0.55).abs() < 1e-12, "{}", longest.rmse);
        assert!((longest.mean - 75.0).abs() < 1e-9 && (longest.std - 5.0).abs() < 1e-9);
        let shortest = &points[2];
        assert!((shortest.rmse - 1.1).abs() < 1e-12 && (shortest.mean - 30.0).abs() < 1e-9);
    }
}
