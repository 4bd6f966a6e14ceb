//! What a report says, computed once from the databases: the runs (done cells at their final
//! checkpoint), Table 1's rows, the learning curves and the series read from the runs' files.
//! The renderers (CSV, Markdown, figures) only format it.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use super::traces::{self, MazeFigure};
use super::ReportOptions;
use crate::db::{CellRow, Db, EpisodeRow, EvalRow, FinalMetric, Status};
use crate::error::SweepError;
use crate::stats::{iqm, mean_std, stratified_bootstrap, Interval};

/// Everything the report reads from the databases: this sweep's and the other sweeps' cells, a
/// cell another sweep shares counting once.
pub(super) struct Inputs {
    pub(super) cells: Vec<CellRow>,
    pub(super) episodes: Vec<EpisodeRow>,
    pub(super) evals: Vec<EvalRow>,
    pub(super) metrics: Vec<FinalMetric>,
    /// The sweep directory each cell's files are under.
    cell_dirs: BTreeMap<String, PathBuf>,
}

impl Inputs {
    /// This sweep's rows, then each other sweep's cells that this one lacks, their groups and
    /// labels prefixed with that sweep's folder name.
    pub(super) fn load(dir: &Path, db: &Db, others: &[(&Path, &Db)]) -> Result<Inputs, SweepError> {
        let cells = db.cells()?;
        let cell_dirs = cells
            .iter()
            .map(|c| (c.id.clone(), dir.to_path_buf()))
            .collect();
        let mut inputs = Inputs {
            cells,
            episodes: db.episodes()?,
            evals: db.evals()?,
            metrics: db.final_train_metrics()?,
            cell_dirs,
        };
        for &(other, other_db) in others {
            inputs.add_sweep(other, other_db)?;
        }
        Ok(inputs)
    }

    fn add_sweep(&mut self, other: &Path, db: &Db) -> Result<(), SweepError> {
        let name = other.file_name().map_or_else(
            || other.display().to_string(),
            |n| n.to_string_lossy().into_owned(),
        );
        let offset = self.cells.iter().map(|c| c.index + 1).max().unwrap_or(0);
        let mut added = BTreeSet::new();
        for mut c in db.cells()? {
            if self.cell_dirs.contains_key(&c.id) {
                continue;
            }
            c.group = format!("{name}: {}", c.group);
            c.label = format!("{name}: {}", c.label);
            c.index += offset;
            self.cell_dirs.insert(c.id.clone(), other.to_path_buf());
            added.insert(c.id.clone());
            self.cells.push(c);
        }
        let ours = |cell: &String| added.contains(cell);
        self.episodes
            .extend(db.episodes()?.into_iter().filter(|e| ours(&e.cell)));
        self.evals
            .extend(db.evals()?.into_iter().filter(|e| ours(&e.cell)));
        self.metrics.extend(
            db.final_train_metrics()?
                .into_iter()
                .filter(|m| ours(&m.cell)),
        );
        Ok(())
    }

    /// `<sweep>/cells/<id>`.
    pub(super) fn cell_dir(&self, id: &str) -> Option<PathBuf> {
        self.cell_dirs.get(id).map(|d| d.join("cells").join(id))
    }
}

/// One cell's episodes at one checkpoint step.
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct StepTally {
    pub(super) completed: usize,
    pub(super) errored: usize,
    successes: usize,
    score_sum: f64,
    scored: usize,
}

impl StepTally {
    fn add(&mut self, e: &EpisodeRow) {
        if e.error.is_some() {
            self.errored += 1;
            return;
        }
        self.completed += 1;
        self.successes += usize::from(e.success);
        if let Some(s) = e.score.filter(|s| s.is_finite()) {
            self.score_sum += s;
            self.scored += 1;
        }
    }

    fn score(&self) -> Option<f64> {
        (self.scored > 0).then(|| self.score_sum / self.scored as f64)
    }

    fn success(&self) -> Option<f64> {
        (self.completed > 0).then(|| self.successes as f64 / self.completed as f64)
    }
}

/// A done cell's result at its final checkpoint.
pub(super) struct Run<'a> {
    pub(super) cell: &'a CellRow,
    pub(super) step: u64,
    pub(super) tally: StepTally,
    pub(super) score: f64,
    pub(super) success: f64,
}

/// One row of Table 1.
pub(super) struct Row {
    pub(super) group: String,
    pub(super) scores: Vec<f64>,
    pub(super) score: (f64, f64),
    pub(super) success_pct: (f64, f64),
    pub(super) iqm: Option<Interval>,
}

/// One point of a series: a learning curve's step, a horizon's K, a rollout's step.
pub(super) struct CurvePoint {
    pub(super) step: u64,
    pub(super) n: usize,
    pub(super) mean: f64,
    pub(super) std: f64,
}

/// A labelled line of points.
pub(super) type Series = (String, Vec<CurvePoint>);

/// The report's content.
pub(super) struct Model<'a> {
    pub(super) inputs: &'a Inputs,
    pub(super) done: Vec<&'a CellRow>,
    pub(super) failed: Vec<&'a CellRow>,
    pub(super) pending: Vec<&'a CellRow>,
    pub(super) runs: Vec<Run<'a>>,
    /// Done cells whose final checkpoint has no completed, scored episode.
    pub(super) unscored: Vec<&'a CellRow>,
    /// The groups of the runs, in spec order.
    pub(super) groups: Vec<String>,
    pub(super) rows: Vec<Row>,
    /// Where some run has scores at more than one checkpoint.
    pub(super) curves: Option<Vec<Series>>,
    pub(super) horizons: Vec<Series>,
    pub(super) waypoint_rmse: Vec<traces::RmseSeries>,
    pub(super) crtg_std: Vec<Series>,
    pub(super) maze: Option<MazeFigure>,
    /// On a maze task: per group, the share of its final episodes (all seeds) that reached the
    /// goal within each number of steps.
    pub(super) time_to_goal: Vec<Series>,
}

impl<'a> Model<'a> {
    pub(super) fn build(inputs: &'a Inputs, opts: &ReportOptions) -> Model<'a> {
        let mut tallies: BTreeMap<&str, BTreeMap<u64, StepTally>> = BTreeMap::new();
        for e in &inputs.episodes {
            tallies
                .entry(e.cell.as_str())
                .or_default()
                .entry(e.step)
                .or_default()
                .add(e);
        }
        let with = |f: fn(Status) -> bool| -> Vec<&CellRow> {
            inputs.cells.iter().filter(|c| f(c.status)).collect()
        };
        let done = with(|s| s == Status::Done);
        let (runs, unscored) = final_runs(&done, &tallies);
        let mut groups: Vec<String> = vec![];
        for r in &runs {
            if !groups.contains(&r.cell.group) {
                groups.push(r.cell.group.clone());
            }
        }
        let rows = groups.iter().map(|g| table_row(g, &runs, opts)).collect();
        let multi_step = runs.iter().any(|r| {
            tallies
                .get(r.cell.id.as_str())
                .is_some_and(|t| t.values().filter(|t| t.score().is_some()).count() > 1)
        });
        let curves = multi_step.then(|| learning_curves(&groups, &runs, &tallies));
        let cell_dir = |id: &str| inputs.cell_dir(id);
        let maze = traces::maze_panels(&cell_dir, &runs, &groups);
        let time_to_goal = if maze.is_some() {
            time_to_goal(&groups, &runs, &inputs.episodes)
        } else {
            vec![]
        };
        Model {
            horizons: traces::horizon_lines(&cell_dir, &runs),
            waypoint_rmse: traces::waypoint_rmse_lines(&cell_dir, &runs, &|cell| {
                inputs
                    .metrics
                    .iter()
                    .find(|x| x.cell == cell && x.model == "waypoint" && x.key == "val_rmse")
                    .map(|x| x.value)
            }),
            crtg_std: traces::crtg_std_lines(&cell_dir, &runs, &groups),
            maze,
            time_to_goal,
            inputs,
            done,
            failed: with(|s| s == Status::Failed),
            pending: with(|s| matches!(s, Status::Pending | Status::Running | Status::Interrupted)),
            runs,
            unscored,
            groups,
            rows,
            curves,
        }
    }
}

/// Per group, the share (%) of its runs' completed final episodes, seeds pooled, that reached the
/// goal within each length a successful episode had (maze episodes end at the goal, so a
/// success's length is its time to the goal): the paper's Figure 2, right, as a CDF. Groups
/// without a success are left out.
fn time_to_goal(groups: &[String], runs: &[Run], episodes: &[EpisodeRow]) -> Vec<Series> {
    groups
        .iter()
        .filter_map(|g| {
            let finals: Vec<&EpisodeRow> = runs
                .iter()
                .filter(|r| &r.cell.group == g)
                .flat_map(|r| {
                    episodes.iter().filter(move |e| {
                        e.cell == r.cell.id && e.step == r.step && e.error.is_none()
                    })
                })
                .collect();
            let mut reached: Vec<u64> = finals
                .iter()
                .filter(|e| e.success)
                .map(|e| e.length)
                .collect();
            if reached.is_empty() {
                return None;
            }
            reached.sort_unstable();
            let n = finals.len();
            let mut points: Vec<CurvePoint> = vec![];
            for (i, &len) in reached.iter().enumerate() {
                let share = 100.0 * (i + 1) as f64 / n as f64;
                match points.last_mut() {
                    Some(p) if p.step == len => p.mean = share,
                    _ => points.push(CurvePoint {
                        step: len,
                        n,
                        mean: share,
                        std: 0.0,
                    }),
                }
            }
            Some((g.clone(), points))
        })
        .collect()
}

/// Each done cell at its final checkpoint (the largest step it has episodes for), or among the
/// unscored where that checkpoint has no completed, scored episode.
fn final_runs<'a>(
    done: &[&'a CellRow],
    tallies: &BTreeMap<&str, BTreeMap<u64, StepTally>>,
) -> (Vec<Run<'a>>, Vec<&'a CellRow>) {
    let mut runs = vec![];
    let mut unscored = vec![];
    for &cell in done {
        let last = tallies
            .get(cell.id.as_str())
            .and_then(|t| t.iter().next_back());
        match last.and_then(|(&step, t)| {
            Some(Run {
                cell,
                step,
                tally: *t,
                score: t.score()?,
                success: t.success()?,
            })
        }) {
            Some(run) => runs.push(run),
            None => unscored.push(cell),
        }
    }
    (runs, unscored)
}

fn table_row(group: &str, runs: &[Run], opts: &ReportOptions) -> Row {
    let of: Vec<&Run> = runs.iter().filter(|r| r.cell.group == group).collect();
    let scores: Vec<f64> = of.iter().map(|r| r.score).collect();
    let success: Vec<f64> = of.iter().map(|r| 100.0 * r.success).collect();
    Row {
        group: group.to_string(),
        score: mean_std(&scores).unwrap_or((f64::NAN, f64::NAN)),
        success_pct: mean_std(&success).unwrap_or((f64::NAN, f64::NAN)),
        // One stratum: each row is one group (one task, in rliable's terms).
        iqm: (opts.bootstrap_reps > 0)
            .then(|| {
                stratified_bootstrap(
                    std::slice::from_ref(&scores),
                    iqm,
                    opts.bootstrap_reps,
                    opts.bootstrap_seed,
                )
            })
            .flatten(),
        scores,
    }
}

/// Every step a group's done cells have scores at: mean ± std over the cells scored there.
fn learning_curves(
    groups: &[String],
    runs: &[Run],
    tallies: &BTreeMap<&str, BTreeMap<u64, StepTally>>,
) -> Vec<Series> {
    groups
        .iter()
        .map(|g| {
            let of: Vec<&BTreeMap<u64, StepTally>> = runs
                .iter()
                .filter(|r| &r.cell.group == g)
                .filter_map(|r| tallies.get(r.cell.id.as_str()))
                .collect();
            let steps: BTreeSet<u64> = of.iter().flat_map(|t| t.keys().copied()).collect();
            let points = steps
                .into_iter()
                .filter_map(|step| {
                    let scores: Vec<f64> =
                        of.iter().filter_map(|t| t.get(&step)?.score()).collect();
                    let (mean, std) = mean_std(&scores)?;
                    Some(CurvePoint {
                        step,
                        n: scores.len(),
                        mean,
                        std,
                    })
                })
                .collect();
            (g.clone(), points)
        })
        .collect()
}
