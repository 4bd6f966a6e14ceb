//! `report.md`: the report's sections in order, each a paragraph of what it shows and its table
//! or figure.

use std::collections::BTreeMap;
use std::fmt::Write as _;

use super::model::Model;
use super::table::{Column, Table, Value};
use super::traces::{self, MAZE_EPISODES, MAZE_VISITS_PER_CELL, MAZE_WAYPOINT_EVERY};
use super::{runs_table, table_1, ReportOptions};
use crate::db::CellRow;
use crate::stats::mean_std;

pub(super) fn render(m: &Model, opts: &ReportOptions) -> String {
    let mut md = String::from("# Sweep report\n\n");
    let _ = writeln!(
        md,
        "{} cells: {} done, {} failed, {} pending or running. Statistics are over the done cells with scores ({} runs); failed and pending cells are listed at the end and left out of them.\n",
        m.inputs.cells.len(),
        m.done.len(),
        m.failed.len(),
        m.pending.len(),
        m.runs.len()
    );
    md.push_str("A run's score is the mean normalised score (D4RL: 0 random, 100 expert) over the completed episodes of its final checkpoint (the largest step evaluated); its success rate is the share of those episodes that succeeded.\n\n");
    md.push_str(&traces::machines_text(&m.runs, &|id| m.inputs.cell_dir(id)));
    table_section(&mut md, m, opts);
    figure_sections(&mut md, m);
    if !m.runs.is_empty() {
        md.push_str("## Runs\n\n");
        md.push_str(&runs_table(m).markdown());
        md.push('\n');
    }
    farm_section(&mut md, m);
    left_out_section(&mut md, m);
    md
}

fn table_section(md: &mut String, m: &Model, opts: &ReportOptions) {
    md.push_str("## Table 1\n\n");
    if m.rows.is_empty() {
        md.push_str("No done cell has a score yet.\n\n");
        return;
    }
    md.push_str(&table_1(m).markdown());
    let _ = writeln!(
        md,
        "\nStd is the population standard deviation over seeds. IQM: the interquartile mean of the seeds' scores (rliable), with a 95% percentile stratified bootstrap interval: {} resamples, bootstrap seed {} (`ReportOptions::bootstrap_seed`; the same seed gives the same interval). Data: `table.csv`, each run in `runs.csv`.\n",
        opts.bootstrap_reps, opts.bootstrap_seed
    );
    if let Some(training) = training_table(m) {
        md.push_str("## Training\n\nEach run's last logged value (`train.jsonl`), mean ± std over the group's runs.\n\n");
        md.push_str(&training.markdown());
        md.push('\n');
    }
}

/// What training ended with, per group: mean ± std over its runs of each run's last logged
/// policy validation NLL and action MSE, policy steps/s (over the whole loop) and waypoint
/// validation RMSE; a column no run logged is left out, and so is the table where none is left.
fn training_table(m: &Model) -> Option<Table> {
    // (model, key, heading, decimals)
    let columns = [
        ("policy", "val_nll", "policy val NLL", 4),
        ("policy", "val_action_mse", "policy val action MSE", 4),
        ("policy", "steps_per_s", "policy steps/s", 2),
        ("waypoint", "val_rmse", "waypoint val RMSE", 4),
    ];
    let value = |cell: &str, model: &str, key: &str| {
        m.inputs
            .metrics
            .iter()
            .find(|x| x.cell == cell && x.model == model && x.key == key)
            .map(|x| x.value)
    };
    let cells: Vec<Vec<Option<(f64, f64)>>> = m
        .groups
        .iter()
        .map(|g| {
            columns
                .iter()
                .map(|(model, key, _, _)| {
                    let v: Vec<f64> = m
                        .runs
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
        return None;
    }
    let mut heads = vec![Column::md_only("group", false)];
    heads.extend(shown.iter().map(|&c| Column::md_only(columns[c].2, true)));
    let mut table = Table::new(heads);
    for (g, row) in m.groups.iter().zip(&cells) {
        let mut values = vec![Value::Text(g.clone())];
        values.extend(shown.iter().map(|&c| match row[c] {
            Some((mean, std)) => Value::MeanStd(mean, std, columns[c].3),
            None => Value::NotAvailable,
        }));
        table.push(values);
    }
    Some(table)
}

fn figure_sections(md: &mut String, m: &Model) {
    md.push_str("## Performance profile\n\n");
    if m.rows.is_empty() {
        md.push_str("No runs to profile.\n\n");
    } else {
        md.push_str("The fraction of runs (seeds) with score above τ, for τ from 0 to 100 (the paper's Figure 4, left).\n\n![performance profile](profile.png)\n\n`profile.svg`, data in `profile.csv`.\n\n");
    }
    md.push_str("## Learning curves\n\n");
    if m.curves.is_some() {
        md.push_str("Mean ± std over seeds of each run's score at every checkpoint evaluated.\n\n![learning curves](curves.png)\n\n`curves.svg`, data in `curves.csv`.\n\n");
    } else {
        md.push_str("Every cell was evaluated at one checkpoint only (set `eval_every` in the spec's `[sweep]` for more): no learning curves.\n\n");
    }
    if !m.horizons.is_empty() {
        md.push_str("## Waypoint horizon\n\nSuccess % (mean ± std over seeds) against K, the steps ahead that the goal waypoint network predicts, for each task with runs at three horizons or more; K = 0 is the global-goal variant (no intermediate goal). Runs of one task and one K pool, whatever else their groups set. The paper's Figure 3, left.\n\n![success against K](horizon.png)\n\n`horizon.svg`, data in `horizon.csv`.\n\n");
    }
    if !m.waypoint_rmse.is_empty() {
        md.push_str("## Waypoint network RMSE\n\nSuccess % (mean ± std over seeds) against the goal waypoint network's held-out RMSE (each run's last `val_rmse`, mean over the seeds), for each task and K whose WT runs span three `waypoint.steps` or more: a point per training length. The paper's Figure 3, right.\n\n![success against waypoint RMSE](waypoint_rmse.png)\n\n`waypoint_rmse.svg`, data in `waypoint_rmse.csv`.\n\n");
    }
    if !m.crtg_std.is_empty() {
        md.push_str("## CRTG input along rollouts\n\nThe standard deviation, over every traced evaluation episode of a group (all its seeds), of the cumulative reward-to-go the policy reads at each step: the reward waypoint network's for WT, the target decremented by the rewards for the CRTG variant. The paper's Figure 4, right. Steps with fewer than two episodes still running are left out.\n\n![std of the CRTG input](crtg_std.png)\n\n`crtg_std.svg`, data in `crtg_std.csv`.\n\n");
    }
    if let Some((_, panels)) = &m.maze {
        let _ = write!(
            md,
            "## Rollouts on the maze\n\nFor each group, the first seed's run: the visits of all its traced evaluation episodes of its final checkpoint (blue, log-scaled, {MAZE_VISITS_PER_CELL} x {MAZE_VISITS_PER_CELL} squares to a cell), up to {MAZE_EPISODES} of them drawn from the start (black dot) toward the goal (triangle), as the farm ran them (`farm.trace_steps`), and every {MAZE_WAYPOINT_EVERY}th step's waypoint as the farm answered it (circle, joined to its state). The paper's Figure 2.\n\n![rollouts on the maze](maze.png)\n\n`maze.svg`; {}.\n\n",
            panels.iter().map(|p| p.label.as_str()).collect::<Vec<_>>().join("; ")
        );
    }
    if !m.time_to_goal.is_empty() {
        md.push_str("## Time to the goal

For each group, the share of all its seeds' final evaluation episodes that reached the goal within each number of env steps (an episode ends at the goal, so a success's length is its time to it). The paper's Figure 2, right.

![time to the goal](time_to_goal.png)

`time_to_goal.svg`, data in `time_to_goal.csv`.

");
    }
}

fn farm_section(md: &mut String, m: &Model) {
    md.push_str("## Farm\n\n### Evaluations\n\n");
    if m.inputs.evals.is_empty() {
        md.push_str("No evaluation recorded its farm figures.\n\n");
    } else {
        let mut table = Table::new(vec![
            Column::md_only("cell", false),
            Column::md_only("step", true),
            Column::md_only("env steps/s", true),
            Column::md_only("round trip p50 (µs)", true),
            Column::md_only("round trip p99 (µs)", true),
        ]);
        let cell: BTreeMap<&str, &CellRow> =
            m.inputs.cells.iter().map(|c| (c.id.as_str(), c)).collect();
        let mut ordered: Vec<_> = m.inputs.evals.iter().collect();
        ordered.sort_by_key(|e| {
            (
                cell.get(e.cell.as_str()).map_or(usize::MAX, |c| c.index),
                e.step,
            )
        });
        for e in ordered {
            table.push(vec![
                cell.get(e.cell.as_str())
                    .map_or(Value::Code(e.cell.clone()), |c| {
                        Value::Text(c.label.clone())
                    }),
                Value::Int(e.step),
                Value::Num(e.steps_per_s, 0),
                Value::Num(e.rt_p50_us, 0),
                Value::Num(e.rt_p99_us, 0),
            ]);
        }
        md.push_str(&table.markdown());
        md.push('\n');
    }
    md.push_str("### Timings\n\n");
    timings(md, m);
}

fn timings(md: &mut String, m: &Model) {
    let timed: Vec<&CellRow> = m
        .inputs
        .cells
        .iter()
        .filter(|c| c.train_s.is_some() || c.eval_s.is_some() || c.overhead_s.is_some())
        .collect();
    if timed.is_empty() {
        md.push_str("No cell recorded its timings.\n\n");
        return;
    }
    let mut table = Table::new(vec![
        Column::md_only("cell", false),
        Column::md_only("train s", true),
        Column::md_only("eval s", true),
        Column::md_only("overhead s", true),
    ]);
    let secs = |x: Option<f64>| x.map_or(Value::Blank, |x| Value::Num(x, 1));
    for c in &timed {
        table.push(vec![
            Value::Text(c.label.clone()),
            secs(c.train_s),
            secs(c.eval_s),
            secs(c.overhead_s),
        ]);
    }
    let total = |f: fn(&CellRow) -> Option<f64>| timed.iter().filter_map(|c| f(c)).sum::<f64>();
    table.push(vec![
        Value::Text("**total**".into()),
        Value::Num(total(|c| c.train_s), 1),
        Value::Num(total(|c| c.eval_s), 1),
        Value::Num(total(|c| c.overhead_s), 1),
    ]);
    md.push_str(&table.markdown());
    md.push('\n');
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

fn left_out_section(md: &mut String, m: &Model) {
    md.push_str("## Failed and pending cells\n\n");
    if m.failed.is_empty() && m.pending.is_empty() && m.unscored.is_empty() {
        md.push_str("None: every cell is done.\n");
        return;
    }
    let _ = writeln!(md, "{} failed, {} pending or running, {} done without a scored episode; all left out of the statistics.\n", m.failed.len(), m.pending.len(), m.unscored.len());
    let mut table = Table::new(vec![
        Column::md_only("cell", false),
        Column::md_only("run", false),
        Column::md_only("status", false),
        Column::md_only("error", false),
    ]);
    for c in m.failed.iter().chain(&m.pending) {
        table.push(vec![
            Value::Code(c.id.clone()),
            Value::Text(c.label.clone()),
            Value::Text(c.status.as_str().into()),
            Value::Text(c.error.clone().unwrap_or_default()),
        ]);
    }
    for c in &m.unscored {
        table.push(vec![
            Value::Code(c.id.clone()),
            Value::Text(c.label.clone()),
            Value::Text("done".into()),
            Value::Text("no completed episode with a score at its final checkpoint".into()),
        ]);
    }
    md.push_str(&table.markdown());
}
