//! OGBench's mazes in their own envs and frame: the state is the env's observation, the xy
//! position first (the point observes that alone, the ant qpos\[..15\] ++ qvel\[..14\]), the goal
//! the xy of its reset's `info["goal"]` (the observation at the goal), and the episode of seed `s`
//! runs the env's task [`ogbench_task`]`(s)`.

use serde_json::json;
use tasks::ogbench_task;

use crate::env::{PyEnv, Step};
use crate::error::EnvError;

use super::{distance, EvalSpec, Outcome, Rules};

/// OGBench's maze rules, for the point and the ant.
#[derive(Debug)]
pub(super) struct OgbenchMaze {
    radius: f64,
    /// The running episode's goal xy, from the reset's `info["goal"]`.
    goal: Vec<f64>,
}

impl OgbenchMaze {
    pub(super) fn new(success_radius: f64) -> Result<OgbenchMaze, String> {
        if success_radius.is_nan() || success_radius <= 0.0 {
            return Err(format!(
                "success_radius must be positive, got {success_radius}"
            ));
        }
        Ok(OgbenchMaze {
            radius: success_radius,
            goal: vec![],
        })
    }
}

impl Rules for OgbenchMaze {
    fn check_spec(&self, spec: &EvalSpec) -> Result<(), String> {
        if spec.obs_dim < 2 || spec.goal_dim != Some(2) {
            return Err(format!(
                "OGBench's agents observe their xy position first and aim at an xy goal: obs_dim must be at least 2 and goal_dim 2, the spec says {} and {:?}",
                spec.obs_dim, spec.goal_dim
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
        // OGBench's start and goal noise come from numpy's global generator.
        env.seed_global_numpy(seed)?;
        let task_id = ogbench_task(seed);
        let (obs, info_goal) =
            env.reset_with_info(Some(seed), json!({ "task_id": task_id }), "goal")?;
        // The goal observation: the point's is its xy, the ant's its whole state there.
        self.goal = match info_goal {
            Some(g) if g.len() == obs.observation.len() => g[..2].to_vec(),
            other => {
                return Err(EnvError::Unsupported {
                    id: env_id.to_string(),
                    reason: format!(
                        "expected an `info[\"goal\"]` as wide as the observation ({}) at reset, got {other:?}",
                        obs.observation.len()
                    ),
                })
            }
        };
        Ok((obs.observation, Some(self.goal.clone())))
    }

    fn outcome(
        &self,
        step: &Step,
        at_limit: bool,
        _episode_return: f64,
        _env_id: &str,
    ) -> Result<Outcome, EnvError> {
        // OGBench's `compute_success` after the step ('post' timing): the position is the
        // observation's first two entries. Its eval env also terminates there
        // (`terminate_at_goal`).
        let reached = distance(&step.obs.observation, &self.goal) <= self.radius;
        Ok(Outcome {
            reward: if reached { 1.0 } else { 0.0 },
            done: reached || step.terminated || at_limit,
            success: reached,
        })
    }
}
