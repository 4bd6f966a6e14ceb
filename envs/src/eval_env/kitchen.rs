//! FrankaKitchen with D4RL's 60-wide state and goal: robot and object positions, then the task
//! goal (see the module docs of [`super`]).

use crate::env::{Obs, PyEnv, Step};
use crate::error::EnvError;

use super::{EvalSpec, Outcome, Rules};
use tasks::KITCHEN_ROBOT_JOINTS as KITCHEN_ROBOT;

/// A kitchen task element: name, its entries among the 30 positions, their goal values.
pub(super) type KitchenElement = (&'static str, &'static [usize], &'static [f64]);
/// Each kitchen element's entries among the 30 positions (robot 9, objects 21) and its goal values;
/// the same in D4RL's `kitchen_envs.py` and gymnasium-robotics' `kitchen_env.py`.
pub(super) const KITCHEN_ELEMENTS: [KitchenElement; 7] = [
    ("bottom burner", &[11, 12], &[-0.88, -0.01]),
    ("top burner", &[15, 16], &[-0.92, -0.01]),
    ("light switch", &[17, 18], &[-0.69, -0.05]),
    ("slide cabinet", &[19], &[0.37]),
    ("hinge cabinet", &[20, 21], &[0.0, 1.45]),
    ("microwave", &[22], &[-0.75]),
    (
        "kettle",
        &[23, 24, 25, 26, 27, 28, 29],
        &[-0.23, 0.75, 1.62, 0.99, 0.0, 0.0, -0.06],
    ),
];
/// Object positions in the kitchen (the kettle's free joint counts 7).
const KITCHEN_OBJECTS: usize = 21;
/// Positions (robot + objects): the width of D4RL's state part, and of its goal part.
pub(super) const KITCHEN_QPOS: usize = KITCHEN_ROBOT + KITCHEN_OBJECTS;
/// Width of gymnasium's kitchen `observation`: robot qpos, qvel (9 each), object qpos 21, qvel 20.
const KITCHEN_GYM_OBS: usize = 59;

/// The kitchen's rules for a list of task elements.
#[derive(Debug)]
pub(super) struct Kitchen {
    /// D4RL's goal part: zeros except each task element's goal values.
    task_goal: Vec<f64>,
    /// Each task element entry (in `0..KITCHEN_QPOS`) with its goal value.
    task_entries: Vec<(usize, f64)>,
    /// Number of tasks: all done is a success.
    tasks: usize,
}

impl Kitchen {
    pub(super) fn new(task: &str, tasks: &[String]) -> Result<Kitchen, EnvError> {
        let names: Vec<&str> = tasks.iter().map(String::as_str).collect();
        let mut task_goal = vec![0.0; KITCHEN_QPOS];
        let mut task_entries = vec![];
        for (_, idx, values) in kitchen_elements(task, &names)? {
            for (&i, &v) in idx.iter().zip(values) {
                task_goal[i] = v;
                task_entries.push((i, v));
            }
        }
        Ok(Kitchen {
            task_goal,
            task_entries,
            tasks: tasks.len(),
        })
    }
}

impl Rules for Kitchen {
    fn env_obs_dim(&self, _obs_dim: usize) -> usize {
        KITCHEN_GYM_OBS
    }

    fn check_spec(&self, spec: &EvalSpec) -> Result<(), String> {
        if spec.obs_dim != 2 * KITCHEN_QPOS {
            return Err(format!(
                "kitchen states are {} wide, spec says {}",
                2 * KITCHEN_QPOS,
                spec.obs_dim
            ));
        }
        if spec.goal_dim != Some(2 * KITCHEN_QPOS) {
            return Err(format!(
                "kitchen goals are {} wide, spec says {:?}",
                2 * KITCHEN_QPOS,
                spec.goal_dim
            ));
        }
        Ok(())
    }

    fn reset(
        &mut self,
        env: &mut PyEnv,
        seed: u64,
        env_id: &str,
    ) -> Result<(Vec<f64>, Option<Vec<f64>>), EnvError> {
        let obs = env.reset(Some(seed), serde_json::Value::Null)?;
        let state = self.state(&obs, env_id)?;
        // The reference code's kitchen goal: the reset state with every task element at its
        // goal value; the goal part stays the task goal.
        let mut goal = state.clone();
        for &(i, v) in &self.task_entries {
            goal[i] = v;
        }
        Ok((state, Some(goal)))
    }

    fn state(&self, obs: &Obs, env_id: &str) -> Result<Vec<f64>, EnvError> {
        let o = &obs.observation;
        if o.len() != KITCHEN_GYM_OBS {
            return Err(EnvError::Unsupported {
                id: env_id.to_string(),
                reason: format!(
                    "expected a {KITCHEN_GYM_OBS}-wide observation, got {}",
                    o.len()
                ),
            });
        }
        let robot_qvel_end = 2 * KITCHEN_ROBOT;
        let mut state = Vec::with_capacity(2 * KITCHEN_QPOS);
        state.extend_from_slice(&o[..KITCHEN_ROBOT]);
        state.extend_from_slice(&o[robot_qvel_end..robot_qvel_end + KITCHEN_OBJECTS]);
        state.extend_from_slice(&self.task_goal);
        Ok(state)
    }

    fn outcome(
        &self,
        step: &Step,
        at_limit: bool,
        episode_return: f64,
        _env_id: &str,
    ) -> Result<Outcome, EnvError> {
        // The reward is the number of tasks completed on this step, each counted once.
        let all = episode_return + step.reward >= self.tasks as f64;
        Ok(Outcome {
            reward: step.reward,
            done: step.terminated || at_limit,
            success: all,
        })
    }
}

/// Looks up kitchen task elements, or names the unknown one and the known ones.
pub(super) fn kitchen_elements(
    task: &str,
    names: &[&str],
) -> Result<Vec<KitchenElement>, EnvError> {
    if names.is_empty() {
        return Err(EnvError::InvalidSpec {
            task: task.to_string(),
            reason: "no kitchen tasks given".into(),
        });
    }
    names
        .iter()
        .enumerate()
        .map(|(k, name)| {
            if names[..k].contains(name) {
                return Err(EnvError::InvalidSpec {
                    task: task.to_string(),
                    reason: format!("kitchen task `{name}` is listed twice"),
                });
            }
            KITCHEN_ELEMENTS
                .iter()
                .find(|(n, _, _)| n == name)
                .copied()
                .ok_or_else(|| EnvError::InvalidSpec {
                    task: task.to_string(),
                    reason: format!(
                        "unknown kitchen task `{name}` (known: {})",
                        KITCHEN_ELEMENTS.map(|(n, _, _)| n).join(", ")
                    ),
                })
        })
        .collect()
}
