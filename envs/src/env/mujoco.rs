//! Gymnasium's MuJoCo environments stepped from Rust (`farm.env_backend = "mujoco"`): the action
//! goes into the env's own `MjData`, `mujoco.mj_step` runs through pyo3, and the observation,
//! reward, termination and time limit follow Gymnasium's rules here. What this skips is the
//! Python around the physics (the wrapper stack, the env's `step`, numpy's small-array calls);
//! `cargo bench -p envs --bench env_step` measures what that saves per task (docs/benchmarks.md).
//!
//! Resets stay Gymnasium's (`env.reset`: its generator, start noise and goal), so an episode
//! starts as on the reference path, and then each step equals `env.step`'s bit for bit:
//! `envs/tests/mujoco_backend.rs` steps both side by side over thousands of steps and several seeds.
//!
//! | env ids | Gymnasium class | observation | reward, termination |
//! |---|---|---|---|
//! | `Hopper-v4`, `Walker2d-v4` | `gymnasium.envs.mujoco.{hopper,walker2d}_v4` | qpos\[1..\] ++ clip(qvel, ±10) | forward + healthy - ctrl; ends when unhealthy |
//! | `HalfCheetah-v4` | `gymnasium.envs.mujoco.half_cheetah_v4` | qpos\[1..\] ++ qvel | forward - ctrl; never ends |
//! | `PointMaze_*-v3` | `gymnasium_robotics.envs.maze.point_maze` | qpos ++ qvel; goal qpos\[..2\] | sparse: 1 within 0.45 of the goal |
//! | `AntMaze_*-v4` | `gymnasium_robotics.envs.maze.ant_maze_v4` | qpos\[2..\] ++ qvel; goal qpos\[..2\] | the same |
//!
//! Anything else (another version, a subclass, dense maze rewards, goals that move on success,
//! Ant's contact forces, rendering) is refused when the env is made, saying what.
//!
//! Two calls of Gymnasium's are left out because nothing they compute is read: the
//! `mj_rnePostConstraint` after each `mj_step` (it fills `cacc` and the `cfrc_*` forces, which
//! no observation or reward here uses and the integrator does not read), and the inner agent's
//! own reward and termination in the mazes (`AntMazeEnv.step` discards them).

use pyo3::buffer::PyBuffer;
use pyo3::prelude::*;

use super::{Obs, Step, StepTimes};

/// Gymnasium's maze goal radius (`maze_v4.py`: `distance <= 0.45`).
const MAZE_GOAL_RADIUS: f64 = 0.45;
/// PointMaze's velocity limit (`point.py`, `_clip_velocity`).
const POINT_MAX_VELOCITY: f64 = 5.0;
/// PointMaze's action bound (`point.py`, `np.clip(action, -1.0, 1.0)`).
const POINT_MAX_ACTION: f32 = 1.0;

/// The env classes this steps, by `module.QualName` of the unwrapped env.
const HOPPER: &str = "gymnasium.envs.mujoco.hopper_v4.HopperEnv";
const WALKER2D: &str = "gymnasium.envs.mujoco.walker2d_v4.Walker2dEnv";
const HALF_CHEETAH: &str = "gymnasium.envs.mujoco.half_cheetah_v4.HalfCheetahEnv";
const POINT_MAZE: &str = "gymnasium_robotics.envs.maze.point_maze.PointMazeEnv";
const POINT: &str = "gymnasium_robotics.envs.maze.point.PointEnv";
const ANT_MAZE: &str = "gymnasium_robotics.envs.maze.ant_maze_v4.AntMazeEnv";
const ANT: &str = "gymnasium.envs.mujoco.ant_v4.AntEnv";

/// Why an env cannot be stepped here; the caller names the env.
pub(super) type Refusal = String;

/// One env's stepper: its `MjData` arrays, `mj_step`, and the rules of its class.
#[derive(Debug)]
pub(super) struct MujocoStep {
    rules: Rules,
    mj_step: Py<PyAny>,
    mj_forward: Py<PyAny>,
    model: Py<PyAny>,
    data: Py<PyAny>,
    frame_skip: u32,
    qpos: PyBuffer<f64>,
    qvel: PyBuffer<f64>,
    ctrl: PyBuffer<f64>,
    /// The `TimeLimit` wrapper's limit, if the env has one.
    time_limit: Option<usize>,
    /// Steps since the last reset; `None` before the first.
    elapsed: Option<usize>,
    /// The maze goal of the running episode (the reset's `desired_goal`).
    goal: [f64; 2],
    /// Scratch copies of the state, reused every step.
    qpos_now: Vec<f64>,
    qvel_now: Vec<f64>,
    ctrl_now: Vec<f64>,
}

/// What differs between the supported classes.
#[derive(Debug, Clone, PartialEq)]
enum Rules {
    Locomotion(Locomotion),
    Maze {
        /// PointMaze clips its action and velocity first; AntMaze does not.
        point: bool,
        /// `continuing_task`: reaching the goal does not end the episode.
        continuing: bool,
    },
}

/// Hopper, Walker2d and HalfCheetah v4, with the constructor's values.
#[derive(Debug, Clone, PartialEq)]
struct Locomotion {
    forward_reward_weight: f64,
    ctrl_cost_weight: f64,
    /// `None` for HalfCheetah, which has no health and never terminates.
    health: Option<Health>,
    exclude_x: bool,
    /// Hopper and Walker2d clip observed velocities to ±10; HalfCheetah does not.
    velocity_clip: Option<f64>,
    dt: f64,
}

#[derive(Debug, Clone, PartialEq)]
struct Health {
    reward: f64,
    terminate_when_unhealthy: bool,
    z: (f64, f64),
    angle: (f64, f64),
    /// Hopper only: every entry of `state_vector()[2:]` inside this open range.
    state: Option<(f64, f64)>,
}

impl Health {
    /// `is_healthy` of hopper_v4 / walker2d_v4 (open intervals, so NaN is unhealthy).
    fn is_healthy(&self, qpos: &[f64], qvel: &[f64]) -> bool {
        let inside = |v: f64, (lo, hi): (f64, f64)| lo < v && v < hi;
        let state_ok = match self.state {
            Some(range) => qpos[2..].iter().chain(qvel).all(|&v| inside(v, range)),
            None => true,
        };
        state_ok && inside(qpos[1], self.z) && inside(qpos[2], self.angle)
    }
}

impl Locomotion {
    /// The step's reward and termination, from the state before (`x_before`) and after.
    fn reward(&self, action: &[f32], x_before: f64, qpos: &[f64], qvel: &[f64]) -> (f64, bool) {
        let x_velocity = (qpos[0] - x_before) / self.dt;
        // A Python float times numpy's float32 sum stays float32 (NEP 50).
        let ctrl_cost = f64::from(self.ctrl_cost_weight as f32 * numpy_sum_squares(action));
        let forward = self.forward_reward_weight * x_velocity;
        match &self.health {
            None => (forward - ctrl_cost, false),
            Some(h) => {
                let healthy = h.is_healthy(qpos, qvel);
                let healthy_reward =
                    f64::from(u8::from(healthy || h.terminate_when_unhealthy)) * h.reward;
                (
                    (forward + healthy_reward) - ctrl_cost,
                    h.terminate_when_unhealthy && !healthy,
                )
            }
        }
    }

    fn observation(&self, qpos: &[f64], qvel: &[f64]) -> Vec<f64> {
        let position = if self.exclude_x { &qpos[1..] } else { qpos };
        let velocity = qvel.iter().map(|&v| match self.velocity_clip {
            Some(c) => v.clamp(-c, c),
            None => v,
        });
        position.iter().copied().chain(velocity).collect()
    }
}

/// `np.sum(np.square(a))` for a float32 array, rounded as numpy rounds it: squares in float32,
/// then its pairwise sum (sequential below 8 elements, 8 running sums up to 128, halves above).
fn numpy_sum_squares(a: &[f32]) -> f32 {
    fn pairwise(a: &[f32]) -> f32 {
        let n = a.len();
        if n < 8 {
            return a.iter().fold(0.0f32, |sum, &x| sum + x * x);
        }
        if n <= 128 {
            let mut r = [0.0f32; 8];
            for (j, r) in r.iter_mut().enumerate() {
                *r = a[j] * a[j];
            }
            let whole = n - n % 8;
            for block in a[8..whole].chunks_exact(8) {
                for (r, &x) in r.iter_mut().zip(block) {
                    *r += x * x;
                }
            }
            let head = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]));
            return a[whole..].iter().fold(head, |sum, &x| sum + x * x);
        }
        let half = n / 2 - (n / 2) % 8;
        pairwise(&a[..half]) + pairwise(&a[half..])
    }
    pairwise(a)
}

/// `module.QualName` of an object's class.
fn class_name(obj: &Bound<'_, PyAny>) -> PyResult<String> {
    let class = obj.get_type();
    Ok(format!(
        "{}.{}",
        class.getattr("__module__")?.extract::<String>()?,
        class.getattr("__qualname__")?.extract::<String>()?
    ))
}

impl MujocoStep {
    /// The stepper for `env` (as `gymnasium.make` returned it), or why it cannot have one.
    pub(super) fn new(env: &Bound<'_, PyAny>) -> Result<Result<MujocoStep, Refusal>, PyErr> {
        let py = env.py();
        let unwrapped = env.getattr("unwrapped")?;
        if !unwrapped.getattr("render_mode")?.is_none() {
            return Ok(Err("it renders (render_mode is set)".into()));
        }
        let class = class_name(&unwrapped)?;
        let range = |obj: &Bound<'_, PyAny>, name: &str| -> PyResult<(f64, f64)> {
            obj.getattr(name)?.extract()
        };
        let (rules, agent) = match class.as_str() {
            HOPPER | WALKER2D | HALF_CHEETAH => {
                let u = &unwrapped;
                let health = if class == HALF_CHEETAH {
                    None
                } else {
                    Some(Health {
                        reward: u.getattr("_healthy_reward")?.extract()?,
                        terminate_when_unhealthy: u
                            .getattr("_terminate_when_unhealthy")?
                            .is_truthy()?,
                        z: range(u, "_healthy_z_range")?,
                        angle: range(u, "_healthy_angle_range")?,
                        state: if class == HOPPER {
                            Some(range(u, "_healthy_state_range")?)
                        } else {
                            None
                        },
                    })
                };
                let rules = Rules::Locomotion(Locomotion {
                    forward_reward_weight: u.getattr("_forward_reward_weight")?.extract()?,
                    ctrl_cost_weight: u.getattr("_ctrl_cost_weight")?.extract()?,
                    health,
                    exclude_x: u
                        .getattr("_exclude_current_positions_from_observation")?
                        .is_truthy()?,
                    velocity_clip: (class != HALF_CHEETAH).then_some(10.0),
                    dt: u.getattr("dt")?.extract()?,
                });
                (rules, unwrapped.clone())
            }
            POINT_MAZE | ANT_MAZE => {
                let point = class == POINT_MAZE;
                let reward_type: String = unwrapped.getattr("reward_type")?.extract()?;
                if reward_type != "sparse" {
                    return Ok(Err(format!(
                        "reward_type is `{reward_type}`; only `sparse` is stepped from Rust"
                    )));
                }
                let continuing = unwrapped.getattr("continuing_task")?.is_truthy()?;
                if continuing && unwrapped.getattr("reset_target")?.is_truthy()? {
                    return Ok(Err(
                        "reset_target moves the goal with gymnasium's generator on success".into(),
                    ));
                }
                let agent = unwrapped.getattr(if point { "point_env" } else { "ant_env" })?;
                let agent_class = class_name(&agent)?;
                let expected = if point { POINT } else { ANT };
                if agent_class != expected {
                    return Ok(Err(format!(
                        "its agent is a {agent_class}, not a {expected}"
                    )));
                }
                if !point
                    && (agent.getattr("_use_contact_forces")?.is_truthy()?
                        || agent
                            .getattr("_exclude_current_positions_from_observation")?
                            .is_truthy()?)
                {
                    return Ok(Err(
                        "its ant observes contact forces or leaves out its xy position".into(),
                    ));
                }
                (Rules::Maze { point, continuing }, agent)
            }
            other => {
                return Ok(Err(format!(
                    "its class {other} is not one of those stepped from Rust ({})",
                    [HOPPER, WALKER2D, HALF_CHEETAH, POINT_MAZE, ANT_MAZE].join(", ")
                )))
            }
        };

        let mujoco = py.import("mujoco")?;
        let (model, data) = (agent.getattr("model")?, agent.getattr("data")?);
        let buffer =
            |name: &str| -> PyResult<PyBuffer<f64>> { PyBuffer::get(&data.getattr(name)?) };
        let (qpos, qvel, ctrl) = (buffer("qpos")?, buffer("qvel")?, buffer("ctrl")?);
        if [&qpos, &qvel, &ctrl].iter().any(|b| !b.is_c_contiguous()) || ctrl.readonly() {
            return Ok(Err(
                "its MjData arrays are not contiguous and writable".into()
            ));
        }
        let width = |b: &PyBuffer<f64>| b.item_count();
        let needed = match &rules {
            Rules::Locomotion(_) => 3,
            Rules::Maze { .. } => 2,
        };
        if width(&qpos) < needed {
            return Ok(Err(format!("its qpos has {} entries", width(&qpos))));
        }
        Ok(Ok(MujocoStep {
            qpos_now: vec![0.0; width(&qpos)],
            qvel_now: vec![0.0; width(&qvel)],
            ctrl_now: vec![0.0; width(&ctrl)],
            rules,
            mj_step: mujoco.getattr("mj_step")?.unbind(),
            mj_forward: mujoco.getattr("mj_forward")?.unbind(),
            frame_skip: agent.getattr("frame_skip")?.extract()?,
            model: model.unbind(),
            data: data.unbind(),
            qpos,
            qvel,
            ctrl,
            time_limit: time_limit(env)?,
            elapsed: None,
            goal: [0.0; 2],
        }))
    }

    /// After each of Gymnasium's resets: the episode's step count and goal start over.
    pub(super) fn on_reset(&mut self, obs: &Obs) {
        self.elapsed = Some(0);
        if let Some(&[x, y]) = obs.desired_goal.as_deref() {
            self.goal = [x, y];
        }
    }

    /// Whether a reset has started an episode (Gymnasium's `OrderEnforcing`).
    pub(super) fn has_reset(&self) -> bool {
        self.elapsed.is_some()
    }

    /// One `env.step(action)`. `times` gets the MuJoCo calls as its Python time and the rest
    /// (reading and writing `MjData`, the rules) as conversion.
    pub(super) fn step(
        &mut self,
        py: Python<'_>,
        action: &[f32],
        times: &mut StepTimes,
    ) -> PyResult<Step> {
        let t0 = std::time::Instant::now();
        let (model, data) = (self.model.bind(py), self.data.bind(py));
        self.qpos.copy_to_slice(py, &mut self.qpos_now)?;
        let x_before = self.qpos_now[0];
        let point = matches!(self.rules, Rules::Maze { point: true, .. });
        // Only PointMaze clips its action, and only into ctrl: the locomotion rules read the
        // action as given.
        for (c, &a) in self.ctrl_now.iter_mut().zip(action) {
            *c = f64::from(if point {
                a.clamp(-POINT_MAX_ACTION, POINT_MAX_ACTION)
            } else {
                a
            });
        }
        if point {
            self.qvel.copy_to_slice(py, &mut self.qvel_now)?;
            for v in &mut self.qvel_now {
                *v = v.clamp(-POINT_MAX_VELOCITY, POINT_MAX_VELOCITY);
            }
            self.qvel.copy_from_slice(py, &self.qvel_now)?;
        }
        self.ctrl.copy_from_slice(py, &self.ctrl_now)?;
        let (mj_step, mj_forward, frame_skip) = (
            self.mj_step.bind(py),
            self.mj_forward.bind(py),
            self.frame_skip,
        );
        let t1 = std::time::Instant::now();
        let cpu = procs::thread_cpu_ns();
        if point {
            // `set_state` in `_clip_velocity` runs mj_forward on the clipped velocity.
            mj_forward.call1((model, data))?;
        }
        mj_step.call1((model, data, frame_skip))?;
        times.python_cpu_ns += procs::thread_cpu_ns() - cpu;
        let t2 = std::time::Instant::now();
        times.python_ns += (t2 - t1).as_nanos() as u64;
        self.qpos.copy_to_slice(py, &mut self.qpos_now)?;
        self.qvel.copy_to_slice(py, &mut self.qvel_now)?;
        let (qpos, qvel) = (&self.qpos_now, &self.qvel_now);

        let elapsed = self.elapsed.map_or(1, |e| e + 1);
        self.elapsed = Some(elapsed);
        let truncated = self.time_limit.is_some_and(|limit| elapsed >= limit);
        let (obs, reward, terminated) = match &self.rules {
            Rules::Locomotion(rules) => {
                let (reward, terminated) = rules.reward(action, x_before, qpos, qvel);
                let obs = Obs {
                    observation: rules.observation(qpos, qvel),
                    achieved_goal: None,
                    desired_goal: None,
                };
                (obs, reward, terminated)
            }
            Rules::Maze { point, continuing } => {
                let achieved = [qpos[0], qpos[1]];
                let (dx, dy) = (achieved[0] - self.goal[0], achieved[1] - self.goal[1]);
                let reached = (dx * dx + dy * dy).sqrt() <= MAZE_GOAL_RADIUS;
                let position = if *point { &qpos[..] } else { &qpos[2..] };
                let obs = Obs {
                    observation: position.iter().chain(qvel).copied().collect(),
                    achieved_goal: Some(achieved.to_vec()),
                    desired_goal: Some(self.goal.to_vec()),
                };
                (obs, f64::from(u8::from(reached)), reached && !continuing)
            }
        };
        times.convert_ns += ((t1 - t0) + t2.elapsed()).as_nanos() as u64;
        Ok(Step {
            obs,
            reward,
            terminated,
            truncated,
        })
    }
}

/// The limit of the first `TimeLimit` in the wrapper stack.
fn time_limit(env: &Bound<'_, PyAny>) -> PyResult<Option<usize>> {
    let mut layer = env.clone();
    loop {
        if class_name(&layer)? == "gymnasium.wrappers.common.TimeLimit" {
            return layer.getattr("_max_episode_steps")?.extract().map(Some);
        }
        match layer.getattr("env") {
            Ok(inner) => layer = inner,
            Err(_) => return Ok(None),
        }
    }
}

#[cfg(test)]
mod tests {
    use pyo3::prelude::*;
    use rand::{Rng, SeedableRng};

    use super::numpy_sum_squares;

    #[test]
    fn sum_of_squares_rounds_as_numpy_does() {
        crate::init_python().expect("the venv");
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        Python::attach(|py| {
            let numpy = py.import("numpy").expect("numpy");
            let mut differs_from_sequential = 0;
            for len in (0..20).chain([63, 64, 127, 128, 129, 300, 1000]) {
                for _ in 0..50 {
                    let a: Vec<f32> = (0..len).map(|_| rng.gen_range(-1.0..1.0)).collect();
                    let arr = numpy
                        .call_method1("array", (a.clone(), "float32"))
                        .expect("array");
                    let expected: f32 = numpy
                        .call_method1(
                            "sum",
                            (numpy.call_method1("square", (arr,)).expect("square"),),
                        )
                        .and_then(|s| s.extract())
                        .expect("sum");
                    assert_eq!(numpy_sum_squares(&a).to_bits(), expected.to_bits(), "{a:?}");
                    let sequential = a.iter().fold(0.0f32, |s, &x| s + x * x);
                    differs_from_sequential += usize::from(sequential != expected);
                }
            }
            // The check has teeth: left-to-right summation would fail it.
            assert!(differs_from_sequential > 100, "{differs_from_sequential}");
        });
    }
}
