//! Trajectory boundaries, returns and reward-to-go targets (docs/references.md §1, §2).

use std::ops::Range;

use serde::{Deserialize, Serialize};

use crate::error::DataError;
use crate::task::SplitRule;
use crate::Dataset;

/// The complete trajectories of a dataset as row ranges, in file order.
#[derive(Debug, Clone, PartialEq)]
pub struct Trajectories {
    /// Row ranges, each ending on an end flag.
    pub ranges: Vec<Range<usize>>,
    /// Rows after the last end flag, dropped as an unfinished trajectory.
    pub dropped_tail: usize,
}

impl Trajectories {
    /// Splits on the task's rule: antmaze on `timeouts` only, every other task on
    /// `terminals | timeouts`; the partial tail after the last end flag is dropped.
    pub fn split(data: &Dataset) -> Result<Trajectories, DataError> {
        let ends = |i: usize| match data.task.split {
            SplitRule::TimeoutsOnly => data.timeouts[i],
            SplitRule::TerminalsOrTimeouts => data.terminals[i] || data.timeouts[i],
        };
        let mut ranges = vec![];
        let mut start = 0;
        for i in 0..data.len() {
            if ends(i) {
                ranges.push(start..i + 1);
                start = i + 1;
            }
        }
        if ranges.is_empty() {
            let flags = match data.task.split {
                SplitRule::TimeoutsOnly => "`timeouts`",
                SplitRule::TerminalsOrTimeouts => "`terminals` or `timeouts`",
            };
            return Err(DataError::NoCompleteTrajectory {
                path: data.source.clone(),
                flags: flags.into(),
                rows: data.len(),
            });
        }
        Ok(Trajectories {
            ranges,
            dropped_tail: data.len() - start,
        })
    }

    /// Number of complete trajectories.
    pub fn len(&self) -> usize {
        self.ranges.len()
    }

    /// Whether there is none (never true for a value `split` returned).
    pub fn is_empty(&self) -> bool {
        self.ranges.is_empty()
    }

    /// Undiscounted return of each trajectory.
    pub fn returns(&self, data: &Dataset) -> Vec<f64> {
        self.ranges
            .iter()
            .map(|r| data.rewards[r.clone()].iter().map(|&x| x as f64).sum())
            .collect()
    }

    /// Rows covered by complete trajectories.
    pub fn rows(&self) -> usize {
        self.ranges.iter().map(|r| r.len()).sum()
    }
}

/// Per-row reward-to-go targets for reward-conditioned tasks: `artg[i]` is the remaining return
/// over the remaining steps of row `i`'s trajectory, `crtg[i]` the remaining return over `scale`.
#[derive(Debug, Clone, PartialEq)]
pub struct RewardTargets {
    /// Average reward-to-go per row (rows outside complete trajectories are 0).
    pub artg: Vec<f32>,
    /// Cumulative reward-to-go per row, divided by `scale.crtg_divisor`.
    pub crtg: Vec<f32>,
    /// The constants that turn returns into targets; the checkpoint records them.
    pub scale: RewardScale,
}

/// Constants that map a return to the policy's reward targets.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RewardScale {
    /// C: the largest trajectory return rounded to the nearest 1000 (reference code). We floor it
    /// at 1000 so that data whose returns are all below 500 do not divide by zero.
    pub crtg_divisor: f32,
}

impl RewardScale {
    /// C from the returns of the dataset's trajectories.
    pub fn from_returns(returns: &[f64]) -> RewardScale {
        let max = returns.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        RewardScale {
            crtg_divisor: ((max / 1000.0).round() * 1000.0).max(1000.0) as f32,
        }
    }
}

impl RewardTargets {
    /// Computes ARTG/CRTG for every row of every complete trajectory (undiscounted, as the
    /// reference code: the paper's gamma is 1 there).
    pub fn compute(data: &Dataset, trajectories: &Trajectories) -> RewardTargets {
        let scale = RewardScale::from_returns(&trajectories.returns(data));
        let mut artg = vec![0.0; data.len()];
        let mut crtg = vec![0.0; data.len()];
        for r in &trajectories.ranges {
            let mut to_go = 0.0f64;
            for i in r.clone().rev() {
                to_go += data.rewards[i] as f64;
                artg[i] = (to_go / (r.end - i) as f64) as f32;
                crtg[i] = (to_go / scale.crtg_divisor as f64) as f32;
            }
        }
        RewardTargets { artg, crtg, scale }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn splits_on_either_flag_and_drops_the_tail() {
        let d = Dataset::toy(
            "hopper",
            vec![1.0; 7],
            vec![false, true, false, false, false, false, false],
            vec![false, false, false, true, false, false, false],
        );
        let t = d.trajectories().unwrap();
        assert_eq!(t.ranges, vec![0..2, 2..4]);
        assert_eq!(t.dropped_tail, 3);
    }

    #[test]
    fn antmaze_ignores_terminals() {
        let d = Dataset::toy(
            "antmaze-large",
            vec![1.0; 4],
            vec![true, true, false, false],
            vec![false, false, true, false],
        );
        let t = d.trajectories().unwrap();
        assert_eq!(t.ranges, vec![0..3]);
    }

    #[test]
    fn no_end_flag_is_an_error_naming_the_flags() {
        let d = Dataset::toy("antmaze-large", vec![1.0; 3], vec![true; 3], vec![false; 3]);
        let e = d.trajectories().unwrap_err().to_string();
        assert!(e.contains("toy.hdf5") && e.contains("`timeouts`"), "{e}");
    }

    #[test]
    fn reward_to_go_targets() {
        // one trajectory of rewards 1, 2, 3 (return 6 -> C = 1000 after the floor)
        let d = Dataset::toy(
            "hopper",
            vec![1.0, 2.0, 3.0],
            vec![false, false, true],
            vec![false; 3],
        );
        let t = d.trajectories().unwrap();
        let rt = RewardTargets::compute(&d, &t);
        assert_eq!(rt.artg, vec![2.0, 2.5, 3.0]);
        assert_eq!(rt.crtg, vec![0.006, 0.005, 0.003]);
        assert_eq!(
            RewardScale::from_returns(&[3234.0, 100.0]).crtg_divisor,
            3000.0
        );
        assert_eq!(RewardScale::from_returns(&[3600.0]).crtg_divisor, 4000.0);
    }
}
