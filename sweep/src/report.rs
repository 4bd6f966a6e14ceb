//! The sweep's report, from its results database: the paper's Table 1 (mean ± std over seeds of
//! each run's score, success rate) with rliable's interquartile mean and its stratified bootstrap
//! interval, performance profiles (the paper's Figure 4, left), learning curves where cells were
//! evaluated at several checkpoints, and the farm's figures (throughput, round trips, where the
//! time went). Everything is a pure function of the database and [`ReportOptions`], so the same
//! database and seed give the same files.
//!
//! A run is a done cell: its score is the mean normalised score over the completed episodes
//! (no error) of its final checkpoint (the largest step it has episodes for), its success rate
//! the share of those that succeeded. Failed and pending cells are listed, with their errors,
//! and left out of every statistic.
//!
//! Files written into the sweep directory, each atomically (a temporary name, then a rename, so
//! that a reader never sees half of one): `report.md`, `table.csv`, `runs.csv`, `profile.csv`,
//! `profile.png`, `profile.svg`, where there are learning curves `curves.csv`, `curves.png`,
//! `curves.svg`, where runs span three waypoint horizons or more `horizon.csv`, `horizon.png`,
//! `horizon.svg`, where rollouts were traced on a PointMaze `maze.png`, `maze.svg`, and on a
//! reward task `crtg_std.csv`, `crtg_std.png`, `crtg_std.svg`.

use std::collections::{BTreeMap, BTreeSet};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use crate::db::{CellRow, Db, EpisodeRow, Status};
use crate::error::SweepError;
use crate::figures::{self, Line};
use crate::stats::{iqm, mean_std, performance_profile, stratified_bootstrap, Interval};

/// How the report computes what is random in it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ReportOptions {
    /// Seed of the bootstrap's resampling (printed in the report, so that it can be reproduced).
    pub bootstrap_seed: u64,
    /// Bootstrap resamples per interval (0: no intervals).
    pub bootstrap_reps: usize,
}

impl Default for ReportOptions {
    /// Seed 0 and rliable's 2000 resamples.
    fn default() -> Self {
        ReportOptions {
            bootstrap_seed: 0,
            bootstrap_reps: 2000,
        }
    }
}

/// What a report covered.
#[derive(Debug, Clone, PartialEq)]
pub struct ReportSummary {
    /// The files written, report.md last.
    pub files: Vec<PathBuf>,
    /// The groups in the table, in spec order.
    pub groups: Vec<String>,
    /// Cells done.
    pub done: usize,
    /// Cells failed.
    pub failed: usize,
    /// Cells pending or running (not finished).
    pub pending: usize,
}

/// The taus of a performance profile: 0, 1, ..., 100.
const TAUS: usize = 101;

/// One cell's episodes at one checkpoint step.
#[derive(Debug, Clone, Copy, Default)]
struct StepTally {
    completed: usize,
    errored: usize,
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
struct Run<'a> {
    cell: &'a CellRow,
    step: u64,
    tally: StepTally,
    score: f64,
    success: f64,
}

/// One row of Table 1.
struct Row {
    group: String,
    scores: Vec<f64>,
    score: (f64, f64),
    success_pct: (f64, f64),
    iqm: Option<Interval>,
}

/// One point of a learning curve.
struct CurvePoint {
    step: u64,
    n: usize,
    mean: f64,
    std: f64,
}

/// Writes the report into `dir` (the sweep directory) from `db`; see the module's doc for the
/// files. Figures need the font [`figures::FONT_PATH`].
pub fn write(dir: &Path, db: &Db, opts: &ReportOptions) -> Result<ReportSummary, SweepError> {
    write_with(dir, db, &[], opts)
}

/// [`write`], with the cells of other sweeps (`others`: each sweep's directory and database)
/// beside this one's: their groups and labels start with the other sweep's folder name, a cell
/// that two of them share counts once, and the files go into `dir`. This is how one report
/// compares variants that sweeps of different specs ran (the K figure takes K = 0 and K = 30
/// from the default's sweep).
pub fn write_with(
    dir: &Path,
    db: &Db,
    others: &[(&Path, &Db)],
    opts: &ReportOptions,
) -> Result<ReportSummary, SweepError> {
    let mut cells = db.cells()?;
    let mut episodes = db.episodes()?;
    let mut evals = db.evals()?;
    let mut metrics = db.final_train_metrics()?;
    let mut cell_dirs: BTreeMap<String, PathBuf> = cells
        .iter()
        .map(|c| (c.id.clone(), dir.to_path_buf()))
        .collect();
    for &(other, other_db) in others {
        let name = other.file_name().map_or_else(
            || other.display().to_string(),
            |n| n.to_string_lossy().into_owned(),
        );
        let offset = cells.iter().map(|c| c.index + 1).max().unwrap_or(0);
        let mut added = BTreeSet::new();
        for mut c in other_db.cells()? {
            if cell_dirs.contains_key(&c.id) {
                continue;
            }
            c.group = format!("{name}: {}", c.group);
            c.label = format!("{name}: {}", c.label);
            c.index += offset;
            cell_dirs.insert(c.id.clone(), other.to_path_buf());
            added.insert(c.id.clone());
            cells.push(c);
        }
        episodes.extend(
            other_db
                .episodes()?
                .into_iter()
                .filter(|e| added.contains(&e.cell)),
        );
        evals.extend(
            other_db
                .evals()?
                .into_iter()
                .filter(|e| added.contains(&e.cell)),
        );
        metrics.extend(
            other_db
                .final_train_metrics()?
                .into_iter()
                .filter(|m| added.contains(&m.cell)),
        );
    }
    let cell_dir = |id: &str| cell_dirs.get(id).map(|d| d.join("cells").join(id));

    let mut tallies: BTreeMap<&str, BTreeMap<u64, StepTally>> = BTreeMap::new();
    for e in &episodes {
        tallies
            .entry(e.cell.as_str())
            .or_default()
            .entry(e.step)
            .or_default()
            .add(e);
    }

    let done: Vec<&CellRow> = cells.iter().filter(|c| c.status == Status::Done).collect();
    let failed: Vec<&CellRow> = cells
        .iter()
        .filter(|c| c.status == Status::Failed)
        .collect();
    let pending: Vec<&CellRow> = cells
        .iter()
        .filter(|c| matches!(c.status, Status::Pending | Status::Running))
        .collect();

    // Done cells whose final checkpoint has no completed, scored episode have no run score.
    let mut runs = vec![];
    let mut unscored = vec![];
    for &cell in &done {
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

    // Groups in spec order (cells come in it).
    let mut groups: Vec<String> = vec![];
    for r in &runs {
        if !groups.contains(&r.cell.group) {
            groups.push(r.cell.group.clone());
        }
    }
    let reps = opts.bootstrap_reps;
    let rows: Vec<Row> = groups
        .iter()
        .map(|g| {
            let of: Vec<&Run> = runs.iter().filter(|r| &r.cell.group == g).collect();
            let scores: Vec<f64> = of.iter().map(|r| r.score).collect();
            let success: Vec<f64> = of.iter().map(|r| 100.0 * r.success).collect();
            Row {
                group: g.clone(),
                score: mean_std(&scores).unwrap_or((f64::NAN, f64::NAN)),
                success_pct: mean_std(&success).unwrap_or((f64::NAN, f64::NAN)),
                // One stratum: each row is one group (one task, in rliable's terms).
                iqm: if reps == 0 {
                    None
                } else {
                    stratified_bootstrap(
                        std::slice::from_ref(&scores),
                        iqm,
                        reps,
                        opts.bootstrap_seed,
                    )
                },
                scores,
            }
        })
        .collect();

    // Learning curves: every step a group's done cells have scores at.
    let multi_step = runs.iter().any(|r| {
        tallies
            .get(r.cell.id.as_str())
            .is_some_and(|t| t.values().filter(|t| t.score().is_some()).count() > 1)
    });
    let curves: Vec<(String, Vec<CurvePoint>)> = groups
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
        .collect();

    let horizons = horizon_lines(&cell_dir, &runs);
    let crtg_std = crtg_std_lines(&cell_dir, &runs, &groups);

    let mut files = vec![];
    let mut put = |name: &str, bytes: &[u8]| put_file(dir, &mut files, name, bytes);

    // --- CSV ---
    let mut csv = String::from("group,n_seeds,score_mean,score_std,success_mean_pct,success_std_pct,iqm,iqm_ci_lo,iqm_ci_hi\n");
    for r in &rows {
        let (lo, point, hi) = r.iqm.map_or(
            (
                String::new(),
                iqm(&r.scores).map_or(String::new(), |x| x.to_string()),
                String::new(),
            ),
            |i| (i.lo.to_string(), i.point.to_string(), i.hi.to_string()),
        );
        let _ = writeln!(
            csv,
            "{},{},{},{},{},{},{point},{lo},{hi}",
            csv_field(&r.group),
            r.scores.len(),
            r.score.0,
            r.score.1,
            r.success_pct.0,
            r.success_pct.1
        );
    }
    put("table.csv", csv.as_bytes())?;

    let mut csv =
        String::from("cell,label,group,seed,step,episodes,errored_episodes,score,success_pct\n");
    for r in &runs {
        let c = r.cell;
        let _ = writeln!(
            csv,
            "{},{},{},{},{},{},{},{},{}",
            c.id,
            csv_field(&c.label),
            csv_field(&c.group),
            c.seed,
            r.step,
            r.tally.completed,
            r.tally.errored,
            r.score,
            100.0 * r.success
        );
    }
    put("runs.csv", csv.as_bytes())?;

    let taus: Vec<f64> = (0..TAUS).map(|t| t as f64).collect();
    let profiles: Vec<Line> = rows
        .iter()
        .map(|r| Line {
            label: r.group.clone(),
            points: taus
                .iter()
                .copied()
                .zip(performance_profile(&r.scores, &taus))
                .collect(),
            band: vec![],
        })
        .collect();
    let mut csv = String::from("group,tau,fraction\n");
    for p in &profiles {
        for (tau, frac) in &p.points {
            let _ = writeln!(csv, "{},{tau},{frac}", csv_field(&p.label));
        }
    }
    put("profile.csv", csv.as_bytes())?;

    if multi_step {
        let csv = series_csv("group,step,n_seeds,score_mean,score_std", &curves, true);
        put("curves.csv", csv.as_bytes())?;
    }

    // --- figures ---
    if !rows.is_empty() {
        let lines: Vec<Line> = rows
            .iter()
            .map(|r| Line {
                label: r.group.clone(),
                points: figures::profile_steps(&r.scores),
                band: vec![],
            })
            .collect();
        let fig = figures::profile(&dir.join("profile.png"), &lines)?;
        put("profile.png", &fig.png)?;
        put("profile.svg", fig.svg.as_bytes())?;
    }
    if multi_step {
        let fig = figures::curves(&dir.join("curves.png"), &lines_of(&curves, true))?;
        put("curves.png", &fig.png)?;
        put("curves.svg", fig.svg.as_bytes())?;
    }
    if !horizons.is_empty() {
        let csv = series_csv(
            "task,k,n_seeds,success_mean_pct,success_std_pct",
            &horizons,
            true,
        );
        put("horizon.csv", csv.as_bytes())?;
        let fig = figures::horizon(&dir.join("horizon.png"), &lines_of(&horizons, true))?;
        put("horizon.png", &fig.png)?;
        put("horizon.svg", fig.svg.as_bytes())?;
    }
    if !crtg_std.is_empty() {
        let csv = series_csv("group,step,episodes,crtg_std", &crtg_std, false);
        put("crtg_std.csv", csv.as_bytes())?;
        let fig = figures::crtg_std(&dir.join("crtg_std.png"), &lines_of(&crtg_std, false))?;
        put("crtg_std.png", &fig.png)?;
        put("crtg_std.svg", fig.svg.as_bytes())?;
    }
    let maze = maze_panels(&cell_dir, &runs, &groups);
    if let Some((map, panels)) = &maze {
        let fig = figures::maze(&dir.join("maze.png"), map, panels, MAZE_WAYPOINT_EVERY)?;
        put("maze.png", &fig.png)?;
        put("maze.svg", fig.svg.as_bytes())?;
    }
    // A figure from an earlier report that this one does not draw would contradict report.md.
    for name in [
        "profile.png",
        "profile.svg",
        "curves.png",
        "curves.svg",
        "curves.csv",
        "maze.png",
        "maze.svg",
        "horizon.csv",
        "horizon.png",
        "horizon.svg",
        "crtg_std.csv",
        "crtg_std.png",
        "crtg_std.svg",
    ] {
        if !(rows.is_empty() && name.starts_with("profile")
            || !multi_step && name.starts_with("curves")
            || maze.is_none() && name.starts_with("maze")
            || horizons.is_empty() && name.starts_with("horizon")
            || crtg_std.is_empty() && name.starts_with("crtg_std"))
        {
            continue;
        }
        let path = dir.join(name);
        match std::fs::remove_file(&path) {
            Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
                return Err(SweepError::Io { path, source: e })
            }
            _ => {}
        }
    }

    // --- report.md ---
    let mut md = String::from("# Sweep report\n\n");
    let _ = writeln!(
        md,
        "{} cells: {} done, {} failed, {} pending or running. Statistics are over the done cells with scores ({} runs); failed and pending cells are listed at the end and left out of them.\n",
        cells.len(),
        done.len(),
        failed.len(),
        pending.len(),
        runs.len()
    );
    md.push_str("A run's score is the mean normalised score (D4RL: 0 random, 100 expert) over the completed episodes of its final checkpoint (the largest step evaluated); its success rate is the share of those episodes that succeeded.\n\n");
    md.push_str(&machines_text(&runs, &cell_dir));

    md.push_str("## Table 1\n\n");
    if rows.is_empty() {
        md.push_str("No done cell has a score yet.\n\n");
    } else {
        md.push_str("| group | seeds | score (mean ± std) | success % (mean ± std) | IQM [95% CI] |\n|---|---:|---:|---:|---:|\n");
        for r in &rows {
            let iqm_text = match (r.iqm, iqm(&r.scores)) {
                (Some(i), _) => format!("{:.1} [{:.1}, {:.1}]", i.point, i.lo, i.hi),
                (None, Some(p)) => format!("{p:.1}"),
                (None, None) => "n/a".into(),
            };
            let _ = writeln!(
                md,
                "| {} | {} | {:.1} ± {:.1} | {:.1} ± {:.1} | {iqm_text} |",
                md_cell(&r.group),
                r.scores.len(),
                r.score.0,
                r.score.1,
                r.success_pct.0,
                r.success_pct.1
            );
        }
        let _ = writeln!(
            md,
            "\nStd is the population standard deviation over seeds. IQM: the interquartile mean of the seeds' scores (rliable), with a 95% percentile stratified bootstrap interval: {} resamples, bootstrap seed {} (`ReportOptions::bootstrap_seed`; the same seed gives the same interval). Data: `table.csv`, each run in `runs.csv`.\n",
            reps, opts.bootstrap_seed
        );
    }

    if !rows.is_empty() {
        md.push_str(&training_table(&groups, &runs, &metrics));
    }

    md.push_str("## Performance profile\n\n");
    if rows.is_empty() {
        md.push_str("No runs to profile.\n\n");
    } else {
        md.push_str("The fraction of runs (seeds) with score above τ, for τ from 0 to 100 (the paper's Figure 4, left).\n\n![performance profile](profile.png)\n\n`profile.svg`, data in `profile.csv`.\n\n");
    }

    md.push_str("## Learning curves\n\n");
    if multi_step {
        md.push_str("Mean ± std over seeds of each run's score at every checkpoint evaluated.\n\n![learning curves](curves.png)\n\n`curves.svg`, data in `curves.csv`.\n\n");
    } else {
        md.push_str("Every cell was evaluated at one checkpoint only (set `eval_every` in the spec's `[sweep]` for more): no learning curves.\n\n");
    }

    if !horizons.is_empty() {
        md.push_str("## Waypoint horizon\n\nSuccess % (mean ± std over seeds) against K, the steps ahead that the goal waypoint network predicts, for each task with runs at three horizons or more; K = 0 is the global-goal variant (no intermediate goal). Runs of one task and one K pool, whatever else their groups set. The paper's Figure 3, left.\n\n![success against K](horizon.png)\n\n`horizon.svg`, data in `horizon.csv`.\n\n");
    }

    if !crtg_std.is_empty() {
        md.push_str("## CRTG input along rollouts\n\nThe standard deviation, over every traced evaluation episode of a group (all its seeds), of the cumulative reward-to-go the policy reads at each step: the reward waypoint network's for WT, the target decremented by the rewards for the CRTG variant. The paper's Figure 4, right. Steps with fewer than two episodes still running are left out.\n\n![std of the CRTG input](crtg_std.png)\n\n`crtg_std.svg`, data in `crtg_std.csv`.\n\n");
    }

    if let Some((_, panels)) = &maze {
        let _ = write!(
            md,
            "## Rollouts on the maze\n\nFor each group, the first seed's run: up to {MAZE_EPISODES} evaluation episodes of its final checkpoint from the start (black dot) toward the goal (triangle), as the farm ran them (`farm.trace_steps`), and every {MAZE_WAYPOINT_EVERY}th step's waypoint as the farm answered it (circle, joined to its state). The paper's Figure 2.\n\n![rollouts on the maze](maze.png)\n\n`maze.svg`; {}.\n\n",
            panels.iter().map(|p| p.label.as_str()).collect::<Vec<_>>().join("; ")
        );
    }

    if !runs.is_empty() {
        md.push_str("## Runs\n\n| cell | run | step | episodes | errored | score | success % |\n|---|---|---:|---:|---:|---:|---:|\n");
        for r in &runs {
            let _ = writeln!(
                md,
                "| `{}` | {} | {} | {} | {} | {:.1} | {:.1} |",
                r.cell.id,
                md_cell(&r.cell.label),
                r.step,
                r.tally.completed,
                r.tally.errored,
                r.score,
                100.0 * r.success
            );
        }
        md.push('\n');
    }

    md.push_str("## Farm\n\n### Evaluations\n\n");
    if evals.is_empty() {
        md.push_str("No evaluation recorded its farm figures.\n\n");
    } else {
        md.push_str("| cell | step | env steps/s | round trip p50 (µs) | round trip p99 (µs) |\n|---|---:|---:|---:|---:|\n");
        let label: BTreeMap<&str, &CellRow> = cells.iter().map(|c| (c.id.as_str(), c)).collect();
        let mut ordered: Vec<_> = evals.iter().collect();
        ordered.sort_by_key(|e| {
            (
                label.get(e.cell.as_str()).map_or(usize::MAX, |c| c.index),
                e.step,
            )
        });
        for e in ordered {
            let name = label
                .get(e.cell.as_str())
                .map_or(format!("`{}`", e.cell), |c| md_cell(&c.label));
            let _ = writeln!(
                md,
                "| {name} | {} | {:.0} | {:.0} | {:.0} |",
                e.step, e.steps_per_s, e.rt_p50_us, e.rt_p99_us
            );
        }
        md.push('\n');
    }
    md.push_str("### Timings\n\n");
    let timed: Vec<&CellRow> = cells
        .iter()
        .filter(|c| c.train_s.is_some() || c.eval_s.is_some() || c.overhead_s.is_some())
        .collect();
    if timed.is_empty() {
        md.push_str("No cell recorded its timings.\n\n");
    } else {
        md.push_str("| cell | train s | eval s | overhead s |\n|---|---:|---:|---:|\n");
        let secs = |x: Option<f64>| x.map_or("".into(), |x| format!("{x:.1}"));
        for c in &timed {
            let _ = writeln!(
                md,
                "| {} | {} | {} | {} |",
                md_cell(&c.label),
                secs(c.train_s),
                secs(c.eval_s),
                secs(c.overhead_s)
            );
        }
        let total = |f: fn(&CellRow) -> Option<f64>| timed.iter().filter_map(|c| f(c)).sum::<f64>();
        let (train, eval, overhead) = (
            total(|c| c.train_s),
            total(|c| c.eval_s),
            total(|c| c.overhead_s),
        );
        let _ = writeln!(
            md,
            "| **total** | {train:.1} | {eval:.1} | {overhead:.1} |\n"
        );
        // Over the cells with all three, so that a cell cut short does not skew the share.
        let full: Vec<(f64, f64, f64)> = timed
            .iter()
            .filter_map(|c| Some((c.train_s?, c.eval_s?, c.overhead_s?)))
            .collect();
        let all: f64 = full.iter().map(|(t, e, o)| t + e + o).sum();
        if all > 0.0 {
            let share = full.iter().map(|f| f.2).sum::<f64>() / all;
            let _ = writeln!(md, "Overhead share (the sweep's own work): {:.1}% = sum(overhead_s) / sum(train_s + eval_s + overhead_s), over the {} cells with all three.\n", 100.0 * share, full.len());
        }
    }

    md.push_str("## Failed and pending cells\n\n");
    if failed.is_empty() && pending.is_empty() && unscored.is_empty() {
        md.push_str("None: every cell is done.\n");
    } else {
        let _ = writeln!(md, "{} failed, {} pending or running, {} done without a scored episode; all left out of the statistics.\n", failed.len(), pending.len(), unscored.len());
        md.push_str("| cell | run | status | error |\n|---|---|---|---|\n");
        for c in failed.iter().chain(&pending) {
            let _ = writeln!(
                md,
                "| `{}` | {} | {} | {} |",
                c.id,
                md_cell(&c.label),
                c.status.as_str(),
                md_cell(c.error.as_deref().unwrap_or(""))
            );
        }
        for c in &unscored {
            let _ = writeln!(
                md,
                "| `{}` | {} | done | no completed episode with a score at its final checkpoint |",
                c.id,
                md_cell(&c.label)
            );
        }
    }
    put("report.md", md.as_bytes())?;

    Ok(ReportSummary {
        files,
        groups,
        done: done.len(),
        failed: failed.len(),
        pending: pending.len(),
    })
}

/// What training ended with, per group: mean ± std over its runs of each run's last logged
/// policy validation NLL and action MSE, policy steps/s (over the whole loop) and waypoint
/// validation RMSE; a column no run logged is left out.
fn training_table(groups: &[String], runs: &[Run], metrics: &[crate::db::FinalMetric]) -> String {
    // (model, key, heading, decimals)
    let columns = [
        ("policy", "val_nll", "policy val NLL", 4),
        ("policy", "val_action_mse", "policy val action MSE", 4),
        ("policy", "steps_per_s", "policy steps/s", 2),
        ("waypoint", "val_rmse", "waypoint val RMSE", 4),
    ];
    let value = |cell: &str, model: &str, key: &str| {
        metrics
            .iter()
            .find(|m| m.cell == cell && m.model == model && m.key == key)
            .map(|m| m.value)
    };
    let cells: Vec<Vec<Option<(f64, f64)>>> = groups
        .iter()
        .map(|g| {
            columns
                .iter()
                .map(|(model, key, _, _)| {
                    let v: Vec<f64> = runs
                        .iter()
                        .filter(|r| &r.cell.group == g)
                        .filter_map(|r| value(&r.cell.id, model, key))
                        .collect();
                    mean_std(&v)
                })
                .collect()
        })
        .collect();
    let shown: Vec<usize> = (0..columns.len())
        .filter(|&c| cells.iter().any(|row| row[c].is_some()))
        .collect();
    if shown.is_empty() {
        return String::new();
    }
    let mut md = String::from("## Training\n\nEach run's last logged value (`train.jsonl`), mean ± std over the group's runs.\n\n| group |");
    for &c in &shown {
        let _ = write!(md, " {} |", columns[c].2);
    }
    md.push_str("\n|---|");
    md.push_str(&"---:|".repeat(shown.len()));
    md.push('\n');
    for (g, row) in groups.iter().zip(&cells) {
        let _ = write!(md, "| {} |", md_cell(g));
        for &c in &shown {
            let _ = match row[c] {
                Some((m, sd)) => write!(md, " {m:.d$} ± {sd:.d$} |", d = columns[c].3),
                None => write!(md, " n/a |"),
            };
        }
        md.push('\n');
    }
    md.push('\n');
    md
}

/// A CSV of labelled points under `header`: label, step, n, mean, and with `std` the std.
fn series_csv(header: &str, series: &[(String, Vec<CurvePoint>)], std: bool) -> String {
    let mut csv = format!("{header}\n");
    for (label, points) in series {
        for p in points {
            let _ = write!(csv, "{},{},{},{}", csv_field(label), p.step, p.n, p.mean);
            let _ = if std {
                writeln!(csv, ",{}", p.std)
            } else {
                writeln!(csv)
            };
        }
    }
    csv
}

/// A figure's lines from labelled points: x the point's `step`, y its `mean`, and with `band`
/// a band of ± its `std`.
fn lines_of(series: &[(String, Vec<CurvePoint>)], band: bool) -> Vec<Line> {
    series
        .iter()
        .map(|(label, pts)| Line {
            label: label.clone(),
            points: pts.iter().map(|p| (p.step as f64, p.mean)).collect(),
            band: if band {
                pts.iter().map(|p| p.std).collect()
            } else {
                vec![]
            },
        })
        .collect()
}

/// The files of a done run's final evaluation: `cells/<id>/run/run.resolved.toml` and
/// Where the runs trained: each machine and precision (from the runs' `train_summary.json`) with
/// how many runs it holds, as a line of report.md.
fn machines_text(runs: &[Run], cell_dir: &dyn Fn(&str) -> Option<PathBuf>) -> String {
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
        let text = std::fs::read_to_string(self.eval.join("farm.json")).ok()?;
        let manifest: serde_json::Value = serde_json::from_str(&text).ok()?;
        tasks::TaskSpec::by_name(manifest["task"].as_str()?)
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
fn crtg_std_lines(
    cell_dir: &dyn Fn(&str) -> Option<PathBuf>,
    runs: &[Run],
    groups: &[String],
) -> Vec<(String, Vec<CurvePoint>)> {
    let mut lines = vec![];
    for g in groups {
        let mut at_step: Vec<Vec<f64>> = vec![];
        for r in runs.iter().filter(|r| &r.cell.group == g) {
            let Some(files) = RunFiles::of(cell_dir, r) else {
                continue;
            };
            let reward = files
                .task()
                .is_some_and(|t| t.conditioning == tasks::Conditioning::Reward);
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
fn horizon_lines(
    cell_dir: &dyn Fn(&str) -> Option<PathBuf>,
    runs: &[Run],
) -> Vec<(String, Vec<CurvePoint>)> {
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
        if matches!(
            task.conditioning,
            tasks::Conditioning::Goal { .. }
        ) {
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
const MAZE_EPISODES: usize = 6;
const MAZE_WAYPOINT_EVERY: usize = 10;

/// The maze figure's panels: for each group on a PointMaze task, its first seed's traced episodes
/// of the final checkpoint, read from the cell's files (`cells/<id>/eval-<step>/eval/`). None
/// where no run has traces (the spec did not set `farm.trace_steps`) or the task is no PointMaze.
fn maze_panels(
    cell_dir: &dyn Fn(&str) -> Option<PathBuf>,
    runs: &[Run],
    groups: &[String],
) -> Option<(&'static [&'static str], Vec<figures::MazePanel>)> {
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
        let Some(task) = files.task() else {
            continue;
        };
        let Some(cells) = task
            .maze
            .as_ref()
            .filter(|_| task.family == tasks::Family::PointMaze)
        else {
            continue;
        };
        let Some((name, rows)) = tasks::maze_map(&cells.maze) else {
            continue;
        };
        // Every panel on one map: the first group's.
        if map.is_some_and(|(n, _)| n != name) {
            continue;
        }
        let mut traced = files.traced();
        traced.truncate(MAZE_EPISODES);
        if traced.is_empty() {
            continue;
        }
        map = Some((name, rows));
        let xy = |v: &[f32]| {
            (
                v.first().copied().unwrap_or(0.0) as f64,
                v.get(1).copied().unwrap_or(0.0) as f64,
            )
        };
        let steps = |e: &control::EpisodeRecord| e.trace.clone().unwrap_or_default();
        let centre = |[r, c]: [usize; 2]| {
            (
                c as f64 + 0.5 - rows[0].len() as f64 / 2.0,
                rows.len() as f64 / 2.0 - (r as f64 + 0.5),
            )
        };
        let reached = traced.iter().filter(|e| e.success).count();
        panels.push(figures::MazePanel {
            label: format!("{g}: {reached}/{} at the goal", traced.len()),
            paths: traced
                .iter()
                .map(|e| steps(e).iter().map(|t| xy(&t.state)).collect())
                .collect(),
            waypoints: traced
                .iter()
                .map(|e| {
                    steps(e)
                        .iter()
                        .filter(|t| t.waypoint.len() >= 2)
                        .map(|t| xy(&t.waypoint))
                        .collect()
                })
                .filter(|w: &Vec<(f64, f64)>| !w.is_empty())
                .collect(),
            start: centre(cells.start_cell),
            goal: centre(cells.goal_cell),
        });
    }
    Some((map?.1, panels))
}

fn put_file(
    dir: &Path,
    files: &mut Vec<PathBuf>,
    name: &str,
    bytes: &[u8],
) -> Result<(), SweepError> {
    let path = dir.join(name);
    write_atomic(&path, bytes)?;
    files.push(path);
    Ok(())
}

/// [`procs::write_atomic`], its error naming the file.
pub(crate) fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), SweepError> {
    procs::write_atomic(path, bytes).map_err(|source| SweepError::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// A CSV field, quoted where it holds a comma, quote or line break (RFC 4180).
fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

/// Text for a Markdown table cell: a `|` or a line break would end the cell or the row.
fn md_cell(s: &str) -> String {
    s.replace('|', "\\|").replace(['\r', '\n'], " ")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fields_are_quoted_only_where_needed() {
        assert_eq!(csv_field("base"), "base");
        assert_eq!(csv_field("a=1, b=\"x\""), "\"a=1, b=\"\"x\"\"\"");
        assert_eq!(md_cell("a|b\nc"), "a\\|b c");
    }

    #[test]
    fn an_atomic_write_replaces_the_file_and_leaves_no_temporary() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("x.csv");
        write_atomic(&p, b"one").unwrap();
        write_atomic(&p, b"two").unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"two");
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
        let e = write_atomic(&dir.path().join("no/such/dir/x.csv"), b"")
            .unwrap_err()
            .to_string();
        assert!(e.contains("no/such/dir"), "{e}");
    }
}
