//! Hopper, Walker2d, HalfCheetah: the state is gymnasium's observation, there is no goal, and a
//! success is an episode that reached the step limit without terminating.

use crate::env::{PyEnv, Step};
use crate::error::EnvError;

use super::{EvalSpec, Outcome, Rules};

/// The locomotion tasks' rules.
#[derive(Debug)]
pub(super) struct Locomotion;

impl Rules for Locomotion {
    fn check_spec(&self, spec: &EvalSpec) -> Result<(), String> {
        match spec.goal_dim {
            Some(_) => Err("locomotion tasks have no goal; set goal_dim to null".into()),
            None => Ok(()),
        }
    }

    fn reset(
        &mut self,
        env: &mut PyEnv,
        seed: u64,
        env_id: &str,
    ) -> Result<(Vec<f64>, Option<Vec<f64>>), EnvError> {
        let obs = env.reset(Some(seed), serde_json::Value::Null)?;
        Ok((self.state(&obs, env_id)?, None))
    }

    fn outcome(
        &self,
        step: &Step,
        at_limit: bool,
        _episode_return: f64,
        _env_id: &str,
    ) -> Result<Outcome, EnvError> {
        let done = step.terminated || at_limit;
        Ok(Outcome {
            reward: step.reward,
            done,
            success: done && !step.terminated,
        })
    }
}
