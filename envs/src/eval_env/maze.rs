//! Gymnasium-robotics' PointMaze and AntMaze at fixed start and goal cells: the state is
//! `observation` (point) or `achieved_goal ++ observation` (ant, in D4RL's frame or
//! gymnasium's), the goal `desired_goal`, and reaching it within the radius ends the episode
//! with D4RL's sparse reward.

use serde_json::json;

use crate::env::{Obs, PyEnv, Step};
use crate::error::EnvError;
use crate::maze::Cell;

use super::ant_frame::{d4rl_offset, mirror_ant_action, mirror_ant_state, to_frame_xy};
use super::{distance, EvalSpec, Frame, MazeSetup, Outcome, Rules};

/// What moves in the maze.
#[derive(Debug)]
enum Body {
    Point,
    /// The `[x, y]` offsets of D4RL's frame, for an ant in that frame.
    Ant {
        d4rl_offset: Option<[f64; 2]>,
    },
}

/// A maze's rules.
#[derive(Debug)]
pub(super) struct MazeRules {
    body: Body,
    start: Cell,
    goal: Cell,
    radius: f64,
}

impl MazeRules {
    pub(super) fn point(task: &str, setup: &MazeSetup) -> Result<MazeRules, EnvError> {
        let (_, start, goal) = setup.cells(task)?;
        Ok(MazeRules {
            body: Body::Point,
            start,
            goal,
            radius: setup.success_radius,
        })
    }

    pub(super) fn ant(task: &str, setup: &MazeSetup, frame: Frame) -> Result<MazeRules, EnvError> {
        let (maze, start, goal) = setup.cells(task)?;
        Ok(MazeRules {
            body: Body::Ant {
                d4rl_offset: (frame == Frame::D4rl).then(|| d4rl_offset(&maze)),
            },
            start,
            goal,
            radius: setup.success_radius,
        })
    }

    fn d4rl_offset(&self) -> Option<[f64; 2]> {
        match self.body {
            Body::Ant { d4rl_offset } => d4rl_offset,
            Body::Point => None,
        }
    }
}

/// A 2-wide goal entry of a maze's observation, or what is wrong with it.
fn goal_entry(entry: Option<&Vec<f64>>, key: &str, env_id: &str) -> Result<Vec<f64>, EnvError> {
    match entry {
        Some(xy) if xy.len() == 2 => Ok(xy.clone()),
        other => Err(EnvError::Unsupported {
            id: env_id.to_string(),
            reason: format!("expected a 2-wide `{key}`, got {other:?}"),
        }),
    }
}

impl Rules for MazeRules {
    fn env_obs_dim(&self, obs_dim: usize) -> usize {
        match self.body {
            Body::Point => obs_dim,
            // The env's observation lacks the xy that leads our state.
            Body::Ant { .. } => obs_dim.saturating_sub(2),
        }
    }

    fn check_env(&self, spec: &EvalSpec, env: &PyEnv) -> Result<(), String> {
        if env.goal_dim() != Some(2) || spec.goal_dim != Some(2) {
            return Err(format!(
                "`{}` has goal width {:?}, the spec expects {:?}",
                spec.env_id,
                env.goal_dim(),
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
        let (start, goal) = (self.start, self.goal);
        let options =
            json!({ "reset_cell": [start.row, start.col], "goal_cell": [goal.row, goal.col] });
        let obs = env.reset(Some(seed), options)?;
        let desired = goal_entry(obs.desired_goal.as_ref(), "desired_goal", env_id)?;
        let goal = to_frame_xy(&desired, self.d4rl_offset());
        Ok((self.state(&obs, env_id)?, Some(goal)))
    }

    fn action(&self, action: Vec<f32>) -> Vec<f32> {
        match self.d4rl_offset() {
            Some(_) => mirror_ant_action(&action),
            None => action,
        }
    }

    fn state(&self, obs: &Obs, env_id: &str) -> Result<Vec<f64>, EnvError> {
        match self.body {
            Body::Point => Ok(obs.observation.clone()),
            Body::Ant { d4rl_offset } => {
                let mut state = goal_entry(obs.achieved_goal.as_ref(), "achieved_goal", env_id)?;
                state.extend_from_slice(&obs.observation);
                if let Some(offset) = d4rl_offset {
                    mirror_ant_state(&mut state, offset);
                }
                Ok(state)
            }
        }
    }

    fn outcome(
        &self,
        step: &Step,
        at_limit: bool,
        _episode_return: f64,
        env_id: &str,
    ) -> Result<Outcome, EnvError> {
        // The distance is the same in either frame; gymnasium's own test is this with 0.45.
        let achieved = goal_entry(step.obs.achieved_goal.as_ref(), "achieved_goal", env_id)?;
        let desired = goal_entry(step.obs.desired_goal.as_ref(), "desired_goal", env_id)?;
        let reached = distance(&achieved, &desired) <= self.radius;
        Ok(Outcome {
            reward: if reached { 1.0 } else { 0.0 },
            done: reached || step.terminated || at_limit,
            success: reached,
        })
    }
}
