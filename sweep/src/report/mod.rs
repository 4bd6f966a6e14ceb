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
//! `horizon.svg`, where WT's runs at one horizon span three waypoint training lengths or more
//! `waypoint_rmse.csv`, `waypoint_rmse.png`, `waypoint_rmse.svg`, where rollouts were traced on a maze `maze.png`, `maze.svg`, and on a
//! reward task `crtg_std.csv`, `crtg_std.png`, `crtg_std.svg`; with the maze figure,
//! `time_to_goal.csv`, `time_to_goal.png`, `time_to_goal.svg`.

mod markdown;
mod model;
mod table;
mod traces;

use std::path::{Path, PathBuf};

use crate::db::Db;
use crate::error::SweepError;
use crate::figures::{self, Line};
use crate::stats::{iqm, performance_profile};
use model::{Inputs, Model, Series};
use table::{Column, Table, Value};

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
    let inputs = Inputs::load(dir, db, others)?;
    let m = Model::build(&inputs, opts);
    let mut out = Output { dir, files: vec![] };
    write_csv(&m, &mut out)?;
    write_figures(&m, &mut out)?;
    out.remove_stale(&m)?;
    out.put("report.md", markdown::render(&m, opts).as_bytes())?;
    Ok(ReportSummary {
        files: out.files,
        done: m.done.len(),
        failed: m.failed.len(),
        pending: m.pending.len(),
        groups: m.groups,
    })
}

/// Table 1: a row per group, mean ± std over its seeds and the IQM with its interval.
fn table_1(m: &Model) -> Table {
    let mut t = Table::new(vec![
        Column::text("group", "group"),
        Column::number("seeds", &["n_seeds"]),
        Column::number("score (mean ± std)", &["score_mean", "score_std"]),
        Column::number(
            "success % (mean ± std)",
            &["success_mean_pct", "success_std_pct"],
        ),
        Column::number("IQM [95% CI]", &["iqm", "iqm_ci_lo", "iqm_ci_hi"]),
    ]);
    for r in &m.rows {
        t.push(vec![
            Value::Text(r.group.clone()),
            Value::Int(r.scores.len() as u64),
            Value::MeanStd(r.score.0, r.score.1, 1),
            Value::MeanStd(r.success_pct.0, r.success_pct.1, 1),
            Value::Iqm(r.iqm, iqm(&r.scores)),
        ]);
    }
    t
}

/// Each run at its final checkpoint.
fn runs_table(m: &Model) -> Table {
    let mut t = Table::new(vec![
        Column::text("cell", "cell"),
        Column::text("run", "label"),
        Column::csv_only("group"),
        Column::csv_only("seed"),
        Column::number("step", &["step"]),
        Column::number("episodes", &["episodes"]),
        Column::number("errored", &["errored_episodes"]),
        Column::number("score", &["score"]),
        Column::number("success %", &["success_pct"]),
    ]);
    for r in &m.runs {
        let c = r.cell;
        t.push(vec![
            Value::Code(c.id.clone()),
            Value::Text(c.label.clone()),
            Value::Text(c.group.clone()),
            Value::Int(c.seed),
            Value::Int(r.step),
            Value::Int(r.tally.completed as u64),
            Value::Int(r.tally.errored as u64),
            Value::Num(r.score, 1),
            Value::Num(100.0 * r.success, 1),
        ]);
    }
    t
}

/// Labelled points under the CSV `header` (label, step, n, mean, and with `std` the std).
fn series_table(header: &str, series: &[Series], std: bool) -> Table {
    let mut t = Table::new(header.split(',').map(Column::csv_only).collect());
    for (label, points) in series {
        for p in points {
            let mut row = vec![
                Value::Text(label.clone()),
                Value::Int(p.step),
                Value::Int(p.n as u64),
                Value::Num(p.mean, 1),
            ];
            if std {
                row.push(Value::Num(p.std, 1));
            }
            t.push(row);
        }
    }
    t
}

/// The performance profile of each row: the fraction of its runs above each tau.
fn profiles(m: &Model) -> Vec<Line> {
    let taus: Vec<f64> = (0..TAUS).map(|t| t as f64).collect();
    m.rows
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
        .collect()
}

fn write_csv(m: &Model, out: &mut Output) -> Result<(), SweepError> {
    out.put("table.csv", table_1(m).csv().as_bytes())?;
    out.put("runs.csv", runs_table(m).csv().as_bytes())?;
    let mut profile = Table::new(vec![
        Column::csv_only("group"),
        Column::csv_only("tau"),
        Column::csv_only("fraction"),
    ]);
    for p in profiles(m) {
        for (tau, fraction) in &p.points {
            profile.push(vec![
                Value::Text(p.label.clone()),
                Value::Num(*tau, 0),
                Value::Num(*fraction, 1),
            ]);
        }
    }
    out.put("profile.csv", profile.csv().as_bytes())?;
    if let Some(curves) = &m.curves {
        let csv = series_table("group,step,n_seeds,score_mean,score_std", curves, true).csv();
        out.put("curves.csv", csv.as_bytes())?;
    }
    if !m.horizons.is_empty() {
        let header = "task,k,n_seeds,success_mean_pct,success_std_pct";
        out.put(
            "horizon.csv",
            series_table(header, &m.horizons, true).csv().as_bytes(),
        )?;
    }
    if !m.waypoint_rmse.is_empty() {
        let mut t = Table::new(
            "line,waypoint_steps,waypoint_val_rmse,n_seeds,success_mean_pct,success_std_pct"
                .split(',')
                .map(Column::csv_only)
                .collect(),
        );
        for (label, points) in &m.waypoint_rmse {
            for p in points {
                t.push(vec![
                    Value::Text(label.clone()),
                    Value::Int(p.waypoint_steps),
                    Value::Num(p.rmse, 4),
                    Value::Int(p.n as u64),
                    Value::Num(p.mean, 1),
                    Value::Num(p.std, 1),
                ]);
            }
        }
        out.put("waypoint_rmse.csv", t.csv().as_bytes())?;
    }
    if !m.time_to_goal.is_empty() {
        let header = "group,steps,episodes,reached_pct";
        out.put(
            "time_to_goal.csv",
            series_table(header, &m.time_to_goal, false)
                .csv()
                .as_bytes(),
        )?;
    }
    if !m.crtg_std.is_empty() {
        let header = "group,step,episodes,crtg_std";
        out.put(
            "crtg_std.csv",
            series_table(header, &m.crtg_std, false).csv().as_bytes(),
        )?;
    }
    Ok(())
}

fn write_figures(m: &Model, out: &mut Output) -> Result<(), SweepError> {
    let dir = out.dir;
    if !m.rows.is_empty() {
        let lines: Vec<Line> = m
            .rows
            .iter()
            .map(|r| Line {
                label: r.group.clone(),
                points: figures::profile_steps(&r.scores),
                band: vec![],
            })
            .collect();
        out.figure(
            "profile",
            figures::profile(&dir.join("profile.png"), &lines)?,
        )?;
    }
    if let Some(curves) = &m.curves {
        let fig = figures::curves(&dir.join("curves.png"), &lines_of(curves, true))?;
        out.figure("curves", fig)?;
    }
    if !m.horizons.is_empty() {
        let fig = figures::horizon(&dir.join("horizon.png"), &lines_of(&m.horizons, true))?;
        out.figure("horizon", fig)?;
    }
    if !m.waypoint_rmse.is_empty() {
        let lines: Vec<Line> = m
            .waypoint_rmse
            .iter()
            .map(|(label, pts)| Line {
                label: label.clone(),
                points: pts.iter().map(|p| (p.rmse, p.mean)).collect(),
                band: pts.iter().map(|p| p.std).collect(),
            })
            .collect();
        let fig = figures::waypoint_rmse(&dir.join("waypoint_rmse.png"), &lines)?;
        out.figure("waypoint_rmse", fig)?;
    }
    if !m.crtg_std.is_empty() {
        let fig = figures::crtg_std(&dir.join("crtg_std.png"), &lines_of(&m.crtg_std, false))?;
        out.figure("crtg_std", fig)?;
    }
    if !m.time_to_goal.is_empty() {
        let lines = lines_of(&m.time_to_goal, false);
        let fig = figures::time_to_goal(&dir.join("time_to_goal.png"), &lines)?;
        out.figure("time_to_goal", fig)?;
    }
    if let Some((map, panels)) = &m.maze {
        let fig = figures::maze(
            &dir.join("maze.png"),
            map,
            panels,
            traces::MAZE_WAYPOINT_EVERY,
        )?;
        out.figure("maze", fig)?;
    }
    Ok(())
}

/// A figure's lines from labelled points: x the point's `step`, y its `mean`, and with `band`
/// a band of ± its `std`.
fn lines_of(series: &[Series], band: bool) -> Vec<Line> {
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

/// The report's directory and the files written into it so far, in order.
struct Output<'a> {
    dir: &'a Path,
    files: Vec<PathBuf>,
}

impl Output<'_> {
    fn put(&mut self, name: &str, bytes: &[u8]) -> Result<(), SweepError> {
        let path = self.dir.join(name);
        write_atomic(&path, bytes)?;
        self.files.push(path);
        Ok(())
    }

    fn figure(&mut self, stem: &str, fig: figures::Figure) -> Result<(), SweepError> {
        self.put(&format!("{stem}.png"), &fig.png)?;
        self.put(&format!("{stem}.svg"), fig.svg.as_bytes())
    }

    /// Removes the files of an earlier report that this one does not write: they would
    /// contradict report.md.
    fn remove_stale(&self, m: &Model) -> Result<(), SweepError> {
        let drawn = [
            ("profile", !m.rows.is_empty(), &["png", "svg"][..]),
            ("curves", m.curves.is_some(), &["png", "svg", "csv"]),
            ("maze", m.maze.is_some(), &["png", "svg"]),
            ("horizon", !m.horizons.is_empty(), &["csv", "png", "svg"]),
            (
                "waypoint_rmse",
                !m.waypoint_rmse.is_empty(),
                &["csv", "png", "svg"],
            ),
            ("crtg_std", !m.crtg_std.is_empty(), &["csv", "png", "svg"]),
            (
                "time_to_goal",
                !m.time_to_goal.is_empty(),
                &["csv", "png", "svg"],
            ),
        ];
        for (stem, _, extensions) in drawn.iter().filter(|(_, drawn, _)| !drawn) {
            for ext in *extensions {
                let path = self.dir.join(format!("{stem}.{ext}"));
                match std::fs::remove_file(&path) {
                    Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
                        return Err(SweepError::Io { path, cause: e })
                    }
                    _ => {}
                }
            }
        }
        Ok(())
    }
}

/// [`procs::write_atomic`], its error naming the file.
pub(crate) fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), SweepError> {
    procs::write_atomic(path, bytes).map_err(|cause| SweepError::Io {
        path: path.to_path_buf(),
        cause,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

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
