//! The learner's view of a task: how it is conditioned, how its trajectories split, its
//! reference scores and episode limit, all read from the registry ([`tasks::TaskSpec`]).
//! [`Task`] is what checkpoints record, so it keeps its own wire form.

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

use tasks::TaskSpec;
/// Names accepted for `data.task` (the registry's).
pub use tasks::KNOWN_TASKS;
pub use tasks::{SplitRule, Target};

/// What `data.task` (or `--task`) says a dataset is: `auto`, found from the file (its attributes,
/// else its name), or a task of the registry by name. Only a known name parses.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum TaskChoice {
    /// Told by the file.
    #[default]
    Auto,
    /// This task, whatever the file says.
    Named(&'static TaskSpec),
}

impl TaskChoice {
    /// The task's name, or `auto`.
    pub fn as_str(&self) -> &'static str {
        match self {
            TaskChoice::Auto => "auto",
            TaskChoice::Named(spec) => spec.name.as_str(),
        }
    }
}

impl FromStr for TaskChoice {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "auto" => Ok(TaskChoice::Auto),
            name => TaskSpec::by_name(name)
                .map(TaskChoice::Named)
                .ok_or_else(|| {
                    format!(
                        "unknown task `{name}`; expected auto or one of: {}",
                        KNOWN_TASKS.join(", ")
                    )
                }),
        }
    }
}

impl fmt::Display for TaskChoice {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl Serialize for TaskChoice {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        serializer.serialize_str(self.as_str())
    }
}

impl<'de> Deserialize<'de> for TaskChoice {
    fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        let s = String::deserialize(deserializer)?;
        s.parse().map_err(serde::de::Error::custom)
    }
}

/// A known task family with its constants.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Task {
    /// Canonical name, e.g. `pointmaze-large`, `hopper`.
    pub name: String,
    /// A goal or a target return.
    #[serde(alias = "conditioning")]
    pub target: Target,
    /// Trajectory split rule.
    pub split: SplitRule,
    /// Normalised-score reference returns (min, max); see [`tasks`] for why
    /// PointMaze's are (0, 1). Checkpoints keep the values they were trained with.
    pub ref_min: f64,
    /// See `ref_min`.
    pub ref_max: f64,
    /// Episode length limit at evaluation.
    pub max_episode_steps: usize,
}

impl Task {
    /// The task of a canonical name, or `None` for a name we do not know.
    pub fn by_name(name: &str) -> Option<Task> {
        TaskSpec::by_name(name).map(Task::from)
    }

    /// The registry's entry for this task (`None` only for a checkpoint naming a task this build
    /// no longer knows).
    pub fn spec(&self) -> Option<&'static TaskSpec> {
        TaskSpec::by_name(&self.name)
    }

    /// Guesses the task from a dataset's file or directory name (D4RL and Minari ids), e.g.
    /// `hopper-medium-replay-v2.hdf5`, `maze2d-large-v1`, `pointmaze/large-v2`.
    pub fn guess_from_name(name: &str) -> Option<Task> {
        let n = name.to_ascii_lowercase();
        let size = ["umaze", "medium", "large"]
            .into_iter()
            .find(|s| n.contains(s));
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
        match self.target {
            // Checkpoints from before the registry wrote 0 for kitchen: the whole observation.
            Target::Goal { goal_dim: 0 } => Some(obs_dim),
            Target::Goal { goal_dim } => Some(goal_dim),
            Target::Reward => None,
        }
    }

    /// Normalised score of an undiscounted return (D4RL's for reward tasks).
    pub fn normalised_score(&self, ret: f64) -> f64 {
        100.0 * (ret - self.ref_min) / (self.ref_max - self.ref_min)
    }
}

impl From<&TaskSpec> for Task {
    fn from(t: &TaskSpec) -> Task {
        Task {
            name: t.name.clone(),
            target: t.target,
            split: t.split,
            ref_min: t.ref_min,
            ref_max: t.ref_max,
            max_episode_steps: t.max_episode_steps,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn guesses_d4rl_and_minari_names() {
        assert_eq!(
            Task::guess_from_name("hopper-medium-replay-v2.hdf5")
                .unwrap()
                .name,
            "hopper"
        );
        assert_eq!(
            Task::guess_from_name("antmaze-large-play-v2")
                .unwrap()
                .split,
            SplitRule::TimeoutsOnly
        );
        assert_eq!(
            Task::guess_from_name("maze2d-large-v1.hdf5").unwrap().name,
            "pointmaze-large"
        );
        assert_eq!(
            Task::guess_from_name("pointmaze/umaze-v2").unwrap().name,
            "pointmaze-umaze"
        );
        assert!(Task::guess_from_name("pointmaze-unknown").is_none());
        assert!(Task::guess_from_name("cartpole").is_none());
    }

    #[test]
    fn a_task_choice_is_auto_or_a_known_name() {
        assert_eq!("auto".parse::<TaskChoice>(), Ok(TaskChoice::Auto));
        let hopper: TaskChoice = "hopper".parse().unwrap();
        assert_eq!(hopper.as_str(), "hopper");
        let err = "hoper".parse::<TaskChoice>().unwrap_err();
        assert!(
            err.contains("unknown task `hoper`") && err.contains("walker2d"),
            "{err}"
        );
        let back: TaskChoice =
            serde_json::from_str(&serde_json::to_string(&hopper).unwrap()).unwrap();
        assert_eq!(back, hopper);
    }

    #[test]
    fn a_task_recorded_under_its_older_key_reads_back() {
        let hopper = Task::by_name("hopper").unwrap();
        let mut json = serde_json::to_value(&hopper).unwrap();
        let target = json.as_object_mut().unwrap().remove("target").unwrap();
        json["conditioning"] = target;
        let back: Task = serde_json::from_value(json).unwrap();
        assert_eq!(back, hopper);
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
        // A kitchen checkpoint written before the registry.
        let old: Task = serde_json::from_str(
            r#"{"name":"kitchen","conditioning":{"goal":{"goal_dim":0}},"split":"terminals_or_timeouts","ref_min":0.0,"ref_max":4.0,"max_episode_steps":280}"#,
        )
        .unwrap();
        assert_eq!(old.goal_dim(60), Some(60));
    }

    #[test]
    fn pointmaze_scores_success_as_the_eval_env_does() {
        let maze = Task::by_name("pointmaze-large").unwrap();
        assert_eq!(
            (maze.ref_min, maze.ref_max, maze.max_episode_steps),
            (0.0, 1.0, 800)
        );
        assert_eq!(maze.normalised_score(1.0), 100.0);
    }
}
