//! The `wt data inspect` report: what a dataset holds and what looks wrong with it.

use serde::Serialize;

use crate::{Dataset, Format};

/// Summary statistics of one dataset.
#[derive(Debug, Clone, Serialize)]
pub struct Report {
    /// File or directory.
    pub source: String,
    /// `d4rl` or `minari`.
    pub format: Format,
    /// Task name.
    pub task: String,
    /// Transitions.
    pub transitions: usize,
    /// Complete trajectories.
    pub trajectories: usize,
    /// Rows dropped as an unfinished tail.
    pub dropped_tail: usize,
    /// Observation width.
    pub obs_dim: usize,
    /// Action width.
    pub act_dim: usize,
    /// Trajectory length min / mean / max.
    pub length: [f64; 3],
    /// Trajectory return min / mean / max.
    pub returns: [f64; 3],
    /// Normalised score min / mean / max: D4RL's of the returns on reward tasks; on goal tasks
    /// 100 x reached (a positive return), so that the mean is the share of trajectories that
    /// reached their goal.
    pub normalised: [f64; 3],
    /// The normalised scores' quartiles (25%, median, 75%).
    pub normalised_quartiles: [f64; 3],
    /// The returns that normalise to 0 and 100 (D4RL's random and expert references).
    pub reference_returns: [f64; 2],
    /// Generator settings or Minari metadata, if recorded.
    pub provenance: Option<serde_json::Value>,
    /// Problems found that do not stop training.
    pub problems: Vec<String>,
}

fn min_mean_max(v: &[f64]) -> [f64; 3] {
    let min = v.iter().copied().fold(f64::INFINITY, f64::min);
    let max = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    [min, v.iter().sum::<f64>() / v.len() as f64, max]
}

/// The 25%, 50% and 75% points of `v`, interpolated between order statistics.
fn quartiles(v: &[f64]) -> [f64; 3] {
    if v.is_empty() {
        return [f64::NAN; 3];
    }
    let mut sorted = v.to_vec();
    sorted.sort_by(f64::total_cmp);
    let at = |q: f64| {
        let x = q * (sorted.len() - 1) as f64;
        let (lo, hi) = (x.floor() as usize, x.ceil() as usize);
        sorted[lo] + (sorted[hi] - sorted[lo]) * (x - lo as f64)
    };
    [at(0.25), at(0.5), at(0.75)]
}

impl Report {
    /// Inspects a dataset that opened and validated. Errors only when no trajectory is complete.
    pub fn new(d: &Dataset) -> Result<Report, crate::error::DataError> {
        let t = d.trajectories()?;
        let returns = t.returns(d);
        let lengths: Vec<f64> = t.ranges.iter().map(|r| r.len() as f64).collect();
        let returns_mmm = min_mean_max(&returns);
        // A goal task's score is 100 x success, and a trajectory that reached its goal has a
        // positive return (its rewards are the goal indicator); a reward task's is D4RL's.
        let scores: Vec<f64> = match d.task.target {
            crate::task::Target::Goal { .. } => returns
                .iter()
                .map(|&r| if r > 0.0 { 100.0 } else { 0.0 })
                .collect(),
            crate::task::Target::Reward => returns
                .iter()
                .map(|&r| d.task.normalised_score(r))
                .collect(),
        };
        let mut problems = vec![];
        if t.dropped_tail > 0 {
            problems.push(format!(
                "{} rows after the last end flag are an unfinished trajectory and are dropped",
                t.dropped_tail
            ));
        }
        // Where only `timeouts` end a trajectory (AntMaze), `terminals` is the goal indicator:
        // an episode that ends at its goal rightly sets both on its last row.
        let both = d
            .terminals
            .iter()
            .zip(&d.timeouts)
            .filter(|(a, b)| **a && **b)
            .count();
        if both > 0 && d.task.split == crate::task::SplitRule::TerminalsOrTimeouts {
            problems.push(format!("{both} rows set both `terminals` and `timeouts`"));
        }
        let short = lengths.iter().filter(|&&l| l < 2.0).count();
        if short > 0 {
            problems.push(format!("{short} trajectories have a single step"));
        }
        if returns_mmm[0] == returns_mmm[2] && matches!(d.task.target, crate::task::Target::Reward)
        {
            problems.push("every trajectory has the same return: reward conditioning has nothing to learn from".into());
        }
        Ok(Report {
            source: d.source.display().to_string(),
            format: d.format,
            task: d.task.name.clone(),
            transitions: d.len(),
            trajectories: t.len(),
            dropped_tail: t.dropped_tail,
            obs_dim: d.obs_dim,
            act_dim: d.act_dim,
            length: min_mean_max(&lengths),
            returns: returns_mmm,
            normalised: min_mean_max(&scores),
            normalised_quartiles: quartiles(&scores),
            reference_returns: [d.task.ref_min, d.task.ref_max],
            provenance: d.provenance.clone(),
            problems,
        })
    }

    /// The human-readable form.
    pub fn to_text(&self) -> String {
        let f = |v: [f64; 3]| format!("{:.2} / {:.2} / {:.2}", v[0], v[1], v[2]);
        let mut s = format!(
            "source        {}\nformat        {}\ntask          {}\ntransitions   {}\ntrajectories  {} (dropped tail: {} rows)\nobs / action  {} / {}\nlength        {} (min / mean / max)\nreturn        {}\nnormalised    {} (quartiles {}; returns {} and {} score 0 and 100)\n",
            self.source, serde_json::to_value(self.format).ok().and_then(|v| v.as_str().map(str::to_string)).unwrap_or_default(), self.task, self.transitions, self.trajectories, self.dropped_tail, self.obs_dim, self.act_dim,
            f(self.length), f(self.returns), f(self.normalised), f(self.normalised_quartiles),
            self.reference_returns[0], self.reference_returns[1]
        );
        if let Some(p) = &self.provenance {
            s += &format!("provenance    {p}\n");
        }
        if self.problems.is_empty() {
            s += "problems      none\n";
        }
        for p in &self.problems {
            s += &format!("problem       {p}\n");
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::{quartiles, Report};
    use crate::Dataset;

    #[test]
    fn both_flags_on_a_row_are_a_problem_only_where_terminals_end_trajectories() {
        let flags = || {
            (
                vec![false, true, false, true],
                vec![false, true, false, true],
            )
        };
        let (terminals, timeouts) = flags();
        let hopper =
            Report::new(&Dataset::toy("hopper", vec![1.0; 4], terminals, timeouts)).unwrap();
        assert!(
            hopper
                .problems
                .iter()
                .any(|p| p.contains("2 rows set both")),
            "{:?}",
            hopper.problems
        );
        let (terminals, timeouts) = flags();
        let ant = Report::new(&Dataset::toy(
            "antmaze-large",
            vec![1.0; 4],
            terminals,
            timeouts,
        ))
        .unwrap();
        assert!(
            !ant.problems.iter().any(|p| p.contains("set both")),
            "{:?}",
            ant.problems
        );
    }

    #[test]
    fn quartiles_interpolate_between_order_statistics() {
        assert_eq!(quartiles(&[4.0, 1.0, 3.0, 2.0, 5.0]), [2.0, 3.0, 4.0]);
        assert_eq!(quartiles(&[0.0, 10.0]), [2.5, 5.0, 7.5]);
        assert_eq!(quartiles(&[7.0]), [7.0, 7.0, 7.0]);
    }
}
