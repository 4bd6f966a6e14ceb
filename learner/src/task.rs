//! The tasks `wt` knows: how each is conditioned, how its trajectories split, and its D4RL
//! reference scores (reference-notes §2, §3).

use serde::{Deserialize, Serialize};

/// What the policy is conditioned on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Conditioning {
    /// A goal: the first `goal_dim` entries of an observation (the whole one for kitchen).
    Goal {
        /// Goal width (0: the whole observation).
        goal_dim: usize,
    },
    /// A target return, as [ARTG, CRTG].
    Reward,
}

/// How a flat dataset splits into trajectories.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SplitRule {
    /// `terminals | timeouts` (locomotion, maze2d, kitchen).
    TerminalsOrTimeouts,
    /// `timeouts` only: antmaze's `terminals` flag rewards, not episode ends.
    TimeoutsOnly,
}

/// A known task family with its constants.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Task {
    /// Canonical name, e.g. `pointmaze-large`, `hopper`.
    pub name: String,
    /// Goal or reward conditioning.
    pub conditioning: Conditioning,
    /// Trajectory split rule.
    pub split: SplitRule,
    /// D4RL normalised-score reference returns (min, max).
    pub ref_min: f64,
    /// See `ref_min`.
    pub ref_max: f64,
    /// Episode length limit at evaluation.
    pub max_episode_steps: usize,
}

/// Names accepted for `data.task` (defined once, with the messages: actors know them too).
pub use shm_schema::KNOWN_TASKS;

impl Task {
    /// The task of a canonical name, or `None` for a name we do not know.
    pub fn by_name(name: &str) -> Option<Task> {
        use Conditioning::*;
        use SplitRule::*;
        let (conditioning, split, ref_min, ref_max, steps) = match name {
            // maze2d refs (sparse reward) from D4RL; the PointMaze step limits of gymnasium-robotics.
            "pointmaze-umaze" => (Goal { goal_dim: 2 }, TerminalsOrTimeouts, 23.85, 161.86, 300),
            "pointmaze-medium" => (Goal { goal_dim: 2 }, TerminalsOrTimeouts, 13.13, 277.39, 600),
            "pointmaze-large" => (Goal { goal_dim: 2 }, TerminalsOrTimeouts, 6.7, 273.99, 800),
            "antmaze-umaze" => (Goal { goal_dim: 2 }, TimeoutsOnly, 0.0, 1.0, 700),
            "antmaze-medium" => (Goal { goal_dim: 2 }, TimeoutsOnly, 0.0, 1.0, 1000),
            "antmaze-large" => (Goal { goal_dim: 2 }, TimeoutsOnly, 0.0, 1.0, 1000),
            // goal_dim 0 stands for "the whole observation" and is resolved against the dataset.
            "kitchen" => (Goal { goal_dim: 0 }, TerminalsOrTimeouts, 0.0, 4.0, 280),
            "hopper" => (Reward, TerminalsOrTimeouts, -20.272305, 3234.3, 1000),
            "walker2d" => (Reward, TerminalsOrTimeouts, 1.629008, 4592.3, 1000),
            "halfcheetah" => (Reward, TerminalsOrTimeouts, -280.178953, 12135.0, 1000),
            _ => return None,
        };
        Some(Task { name: name.to_string(), conditioning, split, ref_min, ref_max, max_episode_steps: steps })
    }

    /// Guesses the task from a dataset's file or directory name (D4RL and Minari ids), e.g.
    /// `hopper-medium-replay-v2.hdf5`, `maze2d-large-v1`, `pointmaze/large-v2`.
    pub fn guess_from_name(name: &str) -> Option<Task> {
        let n = name.to_ascii_lowercase();
        let size = ["umaze", "medium", "large"].into_iter().find(|s| n.contains(s));
        let family = if n.contains("antmaze") {
            "antmaze"
        } else if n.contains("maze2d") || n.contains("pointmaze") {
            "pointmaze"
        } else {
            return ["kitchen", "hopper", "walker2d", "halfcheetah"]
                .into_iter()
                .find(|t| n.contains(t))
                .and_then(Task::by_name);
        };
        Task::by_name(&format!("{family}-{}", size?))
    }

    /// The goal width for a dataset with observations of `obs_dim`, for goal tasks.
    pub fn goal_dim(&self, obs_dim: usize) -> Option<usize> {
        match self.conditioning {
            Conditioning::Goal { goal_dim: 0 } => Some(obs_dim),
            Conditioning::Goal { goal_dim } => Some(goal_dim),
            Conditioning::Reward => None,
        }
    }

    /// D4RL normalised score of an undiscounted return.
    pub fn normalised_score(&self, ret: f64) -> f64 {
        100.0 * (ret - self.ref_min) / (self.ref_max - self.ref_min)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn guesses_d4rl_and_minari_names() {
        assert_eq!(Task::guess_from_name("hopper-medium-replay-v2.hdf5").unwrap().name, "hopper");
        assert_eq!(Task::guess_from_name("antmaze-large-play-v2").unwrap().split, SplitRule::TimeoutsOnly);
        assert_eq!(Task::guess_from_name("maze2d-large-v1.hdf5").unwrap().name, "pointmaze-large");
        assert_eq!(Task::guess_from_name("pointmaze/umaze-v2").unwrap().name, "pointmaze-umaze");
        assert!(Task::guess_from_name("pointmaze-unknown").is_none());
        assert!(Task::guess_from_name("cartpole").is_none());
    }

    #[test]
    fn hopper_score_matches_d4rl_reference() {
        let hopper = Task::by_name("hopper").unwrap();
        assert!((hopper.normalised_score(3234.3) - 100.0).abs() < 1e-9);
        assert!(hopper.normalised_score(-20.272305).abs() < 1e-9);
    }

    #[test]
    fn kitchen_goal_is_the_whole_observation() {
        assert_eq!(Task::by_name("kitchen").unwrap().goal_dim(60), Some(60));
        assert_eq!(Task::by_name("hopper").unwrap().goal_dim(11), None);
    }
}
