//! What fills the target (omega) and waypoint (phi) slots of a policy token, per task and
//! variant, and the paper's Algorithm 2 for manual waypoints.

use std::ops::Range;

use serde::{Deserialize, Serialize};

use crate::config::{Conditioning, GoalRobot, PolicyConfig, WaypointConfig};
use crate::error::ConfigError;
use crate::model::{Residual, WaypointNetDims};
use datasets::task::{Target, Task};

/// The resolved slot layout of a policy token: a task and a variant that fit together.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SlotSpec {
    /// The variant.
    pub variant: Conditioning,
    /// omega width: the goal width, 2 for [ARTG, CRTG], 1 for a lone ARTG or CRTG.
    pub target_dim: usize,
    /// phi width (0: no waypoint slot).
    pub waypoint_dim: usize,
    /// For goal tasks: how many leading observation entries form a goal.
    pub goal_dim: Option<usize>,
    /// The waypoint network's residual, where the variant has a waypoint network.
    pub waypoint_net: Option<Residual>,
    /// Algorithm 2's points, `[n][goal_dim]`.
    pub manual_waypoints: Vec<Vec<f32>>,
    /// Entries of omega that are zero in every goal, in training and at evaluation
    /// (`policy.goal_robot = "zero"`: kitchen's robot joints); empty for the reference's goals.
    #[serde(default)]
    pub zeroed_goal_entries: Range<usize>,
}

impl SlotSpec {
    /// Checks that `variant` applies to `task` and works out the widths.
    pub fn new(
        task: &Task,
        obs_dim: usize,
        variant: Conditioning,
        manual_waypoints: &[Vec<f32>],
    ) -> Result<SlotSpec, ConfigError> {
        use Conditioning::*;
        let wrong = |kind: &str| ConfigError::Invalid {
            key: "policy.conditioning".into(),
            reason: format!(
                "`{}` is for {kind} tasks; task `{}` is not one",
                serde_plain(variant),
                task.name
            ),
        };
        let spec = |target_dim, waypoint_dim, goal_dim, waypoint_net| SlotSpec {
            variant,
            target_dim,
            waypoint_dim,
            goal_dim,
            waypoint_net,
            manual_waypoints: manual_waypoints.to_vec(),
            zeroed_goal_entries: 0..0,
        };
        match (task.target, variant) {
            (Target::Goal { .. }, _) => {
                let g = task.goal_dim(obs_dim).expect("goal task");
                if g > obs_dim {
                    return Err(ConfigError::Invalid {
                        key: "data".into(),
                        reason: format!(
                            "task `{}` needs goal width {g} but observations have {obs_dim}",
                            task.name
                        ),
                    });
                }
                match variant {
                    WaypointNet => Ok(spec(g, g, Some(g), Some(Residual::StatePrefix))),
                    GlobalGoal => Ok(spec(g, 0, Some(g), None)),
                    ManualWaypoints => {
                        if manual_waypoints.is_empty() {
                            return Err(ConfigError::Invalid {
                                key: "policy.manual_waypoints".into(),
                                reason:
                                    "conditioning = \"manual_waypoints\" needs at least one point"
                                        .into(),
                            });
                        }
                        if let Some(bad) = manual_waypoints.iter().position(|p| p.len() != g) {
                            return Err(ConfigError::Invalid {
                                key: format!("policy.manual_waypoints[{bad}]"),
                                reason: format!(
                                    "has {} coordinates, the goal has {g}",
                                    manual_waypoints[bad].len()
                                ),
                            });
                        }
                        Ok(spec(g, g, Some(g), None))
                    }
                    ConstantArtg | CrtgDecrement => Err(wrong("reward")),
                }
            }
            (Target::Reward, WaypointNet) => Ok(spec(2, 2, None, Some(Residual::Target))),
            (Target::Reward, ConstantArtg | CrtgDecrement) => Ok(spec(1, 0, None, None)),
            (Target::Reward, GlobalGoal | ManualWaypoints) => Err(wrong("goal")),
        }
    }
}

impl SlotSpec {
    /// The layout `policy` configures for `task`: [`SlotSpec::new`] with `policy.goal_robot`
    /// applied, which only a kitchen goal accepts.
    pub fn for_policy(
        task: &Task,
        obs_dim: usize,
        policy: &PolicyConfig,
    ) -> Result<SlotSpec, ConfigError> {
        let mut spec = SlotSpec::new(task, obs_dim, policy.conditioning, &policy.manual_waypoints)?;
        if policy.goal_robot == GoalRobot::Zero {
            let kitchen = task.spec().map(|t| t.family) == Some(tasks::Family::Kitchen);
            if !kitchen || spec.goal_dim.is_none() {
                return Err(ConfigError::Invalid {
                    key: "policy.goal_robot".into(),
                    reason: format!(
                        "`zero` is for kitchen's goals; task `{}` has no robot joints in its goal",
                        task.name
                    ),
                });
            }
            spec.zeroed_goal_entries = 0..tasks::KITCHEN_ROBOT_JOINTS;
        }
        Ok(spec)
    }

    /// Zeroes the entries of a goal omega that this layout leaves out.
    pub fn mask_goal(&self, omega: &mut [f32]) {
        if let Some(entries) = omega.get_mut(self.zeroed_goal_entries.clone()) {
            entries.fill(0.0);
        }
    }

    /// Sizes of the waypoint network this layout needs, or None where it has none.
    pub fn waypoint_dims(&self, obs_dim: usize, cfg: &WaypointConfig) -> Option<WaypointNetDims> {
        self.waypoint_net.map(|residual| WaypointNetDims {
            obs_dim,
            target_dim: self.target_dim,
            out_dim: self.waypoint_dim,
            hidden: cfg.hidden,
            layers: cfg.layers,
            residual,
        })
    }
}

fn serde_plain(v: Conditioning) -> String {
    serde_json::to_value(v)
        .ok()
        .and_then(|v| v.as_str().map(str::to_string))
        .unwrap_or_default()
}

/// The paper's Algorithm 2: among the points no farther from `goal` than `state` is, the one
/// nearest to `state`; `goal` itself when there is none. Writes it into `out`.
pub fn manual_waypoint(points: &[Vec<f32>], state: &[f32], goal: &[f32], out: &mut [f32]) {
    let d2 = |a: &[f32], b: &[f32]| a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum::<f32>();
    let to_goal = d2(state, goal);
    let best = points
        .iter()
        .filter(|p| d2(p, goal) <= to_goal)
        .min_by(|a, b| d2(a, state).total_cmp(&d2(b, state)));
    out.copy_from_slice(best.map(|p| p.as_slice()).unwrap_or(goal));
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn algorithm_2_picks_the_nearest_point_that_is_closer_to_the_goal() {
        let pts = vec![vec![1.0, 0.0], vec![-1.0, 0.0], vec![4.0, 0.0]];
        let mut out = [0.0; 2];
        manual_waypoint(&pts, &[0.0, 0.0], &[5.0, 0.0], &mut out);
        assert_eq!(out, [1.0, 0.0]); // (-1, 0) is farther from the goal than the state: excluded
        manual_waypoint(&pts, &[4.5, 0.0], &[5.0, 0.0], &mut out);
        assert_eq!(out, [5.0, 0.0]); // nothing is closer to the goal than the state: the goal
    }

    #[test]
    fn variants_must_fit_the_task() {
        let hopper = Task::by_name("hopper").unwrap();
        let maze = Task::by_name("pointmaze-large").unwrap();
        assert!(SlotSpec::new(&hopper, 11, Conditioning::GlobalGoal, &[]).is_err());
        assert!(SlotSpec::new(&maze, 4, Conditioning::ConstantArtg, &[]).is_err());
        let s = SlotSpec::new(&maze, 4, Conditioning::WaypointNet, &[]).unwrap();
        assert_eq!((s.target_dim, s.waypoint_dim), (2, 2));
        let s = SlotSpec::new(&hopper, 11, Conditioning::CrtgDecrement, &[]).unwrap();
        assert_eq!((s.target_dim, s.waypoint_dim), (1, 0));
        let e = SlotSpec::new(&maze, 4, Conditioning::ManualWaypoints, &[vec![1.0]])
            .unwrap_err()
            .to_string();
        assert!(e.contains("manual_waypoints[0]"), "{e}");
    }

    #[test]
    fn only_a_kitchen_goal_can_leave_out_the_robot() {
        let policy = crate::config::embedded_policy;
        let kitchen = Task::by_name("kitchen").unwrap();
        let s = SlotSpec::for_policy(&kitchen, 60, &policy(GoalRobot::Zero)).unwrap();
        let mut omega: Vec<f32> = (1..=60).map(|i| i as f32).collect();
        s.mask_goal(&mut omega);
        assert!(omega[..9].iter().all(|&x| x == 0.0), "{omega:?}");
        assert_eq!(
            omega[9..],
            (10..=60).map(|i| i as f32).collect::<Vec<_>>()[..]
        );
        let keep = SlotSpec::for_policy(&kitchen, 60, &policy(GoalRobot::Keep)).unwrap();
        assert!(keep.zeroed_goal_entries.is_empty());
        for (task, obs) in [("antmaze-large", 29), ("hopper", 11)] {
            let e =
                SlotSpec::for_policy(&Task::by_name(task).unwrap(), obs, &policy(GoalRobot::Zero))
                    .unwrap_err()
                    .to_string();
            assert!(e.contains("policy.goal_robot") && e.contains(task), "{e}");
        }
    }
}
