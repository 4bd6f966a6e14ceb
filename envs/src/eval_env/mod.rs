//! Evaluation environments as the Waypoint Transformer paper evaluates them (docs/references.md §1-§3),
//! one per eval actor: [`EvalSpec::for_task`] says what to make, [`EvalEnv`] runs episodes and keeps
//! the return, success and D4RL normalised score. The per-task constants (env ids, widths, limits,
//! cells, radii, reference scores) are the registry's, [`tasks::TaskSpec`]; this module holds
//! what it takes to lay gymnasium's observations out as D4RL's and to score them.
//!
//! States and goals are laid out like the D4RL data the policy is trained on, not like gymnasium's
//! observations. Per task:
//!
//! | task | env | steps | state | goal | score |
//! |---|---|---|---|---|---|
//! | `hopper`, `walker2d`, `halfcheetah` | `Hopper-v4`, `Walker2d-v4`, `HalfCheetah-v4` | 1000 | obs (11, 17, 17) | none | `100 (R - min) / (max - min)` |
//! | `pointmaze-*` | `PointMaze_{UMaze,Medium,Large}-v3` | 300, 600, 800 | `observation` (x, y, vx, vy) | `desired_goal` (2) | 100 x success |
//! | `ogbench-pointmaze-*` | OGBench's `pointmaze-{medium,large}-v0` | 1000 | its observation (x, y) | `info["goal"]` of the reset (2) | 100 x success |
//! | `ogbench-antmaze-*` | OGBench's `antmaze-{medium,large}-v0` (its own ant, 0.1 s a step) | 1000 | its observation qpos\[..15\] ++ qvel\[..14\] (29) | the xy of `info["goal"]` (2) | 100 x success |
//! | `antmaze-*` | `AntMaze_{UMaze,Medium,Large}-v4` | 700, 1000, 1000 | `achieved_goal ++ observation` = qpos\[..15\] ++ qvel\[..14\] (29) | `desired_goal` (2) | 100 x success |
//! | `kitchen` | `FrankaKitchen-v1` | 280 | robot qpos 9 ++ object qpos 21 ++ task goal 30 (60) | reset state with the task elements at their goals (60) | 100 x tasks done / 4 |
//!
//! Locomotion uses v4, whose dynamics are those of the D4RL v2 data (docs/references.md §3); `success`
//! is informational there: the episode reached the step limit without terminating.
//!
//! **Mazes.** `continuing_task = False`, and reset fixes start and goal cells (with gymnasium's
//! uniform noise of ±0.25 cell per axis on both). Success means the xy position came within
//! [`MazeSetup::success_radius`] of the goal; that ends the episode, and the reward is D4RL's sparse
//! one (1 on that step, else 0), so the return is the success indicator.
//! - PointMaze (our own stitching evaluation; data from `wt data gen pointmaze`, which is in
//!   gymnasium's coordinates): large (1,1)→(7,9), medium (1,1)→(6,6), umaze (3,1)→(1,1), radius
//!   0.45 (gymnasium's). D4RL's maze2d fixes only the goal, at those same cells (umaze's `G` is
//!   (1,1)), and draws the start uniformly over free cells; we fix the start at the far end of the
//!   maze instead (for umaze (3,1), the other end of the U). D4RL maze2d files use another frame
//!   (x = row, y = col, a 90° rotation plus offsets), which is not converted here.
//! - OGBench's PointMaze (docs/references.md §7): its own env, in its own frame (cell (r, c) at
//!   `(4c - 4, 4r - 4)`), where the point moves `0.2 x action` per step and observes only its
//!   position. The maze has [`tasks::OGBENCH_TASKS`] fixed evaluation tasks (start
//!   and goal cells); the episode of reset seed `s` runs task `s mod 5 + 1`
//!   ([`ogbench_task`]), so consecutive seeds cycle through them
//!   (OGBench evaluates each task with its own 50 episodes: `farm.episodes = 250`). Success is
//!   OGBench's own rule: within 1.0 of the goal after a step, which ends the episode. OGBench
//!   draws its start and goal noise from numpy's global generator, which the reset seeds with `s`
//!   so that equal seeds give equal episodes.
//! - AntMaze: start (1,1), goal umaze (3,1), medium (6,6), large (7,9), radius 0.5, as D4RL's
//!   `antmaze-*-v2` (`eval=True`: the episode ends at the goal). In `ant_maze_v4.py`,
//!   `achieved_goal = ant_obs[:2]` and `observation = ant_obs[2:]`, where `ant_obs` is Ant-v4's
//!   observation with `exclude_current_positions_from_observation=False` (and no contact forces):
//!   `qpos[:15] ++ qvel[:14]`. So `achieved_goal ++ observation` is exactly D4RL's
//!   `expose_all_qpos` observation, joint order included (both ant.xml files list the same bodies).
//!
//!   D4RL builds its maze mirrored relative to gymnasium's: row r, col c sits at
//!   `(4c - 4, 4r - 4)` (start cell at the origin, y growing with the row), gymnasium's at
//!   `(4(c + 0.5) - 2W, 2H - 4(r + 0.5))`. A policy trained on D4RL files therefore needs the
//!   mirrored world, and [`Frame::D4rl`] (the default for antmaze) gives it: positions,
//!   orientation, joints and velocities are reflected in y and shifted so that they read as in
//!   D4RL, legs swap pairwise (front-left with back-right, front-right with back-left, hips
//!   negated), and the action is mapped back the same way. Because the ant is mirror-symmetric,
//!   the mirrored gymnasium world is physically the D4RL one (checked on Ant-v4: stepping a mirrored
//!   state with the mirrored action gives the mirrored next state to 1e-13; the tests check the
//!   maps through both frames of one maze). [`Frame::Gymnasium`] keeps
//!   gymnasium's coordinates (for data collected in gymnasium, such as Minari's).
//!
//!   Known mismatches that no relabelling removes: gymnasium's ant has timestep 0.01 and gear 150
//!   (±150 torque, 0.05 s per step); D4RL's has timestep 0.02 and ±30 torque (0.1 s per step), and
//!   other contact parameters, so D4RL-trained policies do not transfer exactly (docs/references.md §3).
//!   Start noise also differs: gymnasium adds U(±1) to the start xy and no joint noise; D4RL starts
//!   within U(±0.1) of the origin on every qpos entry with N(0, 0.1²) velocities. The goal is
//!   the cell centre + U(±1) per axis here, + U(0, 1) + U(0, 0.5) (towards larger rows and
//!   columns) in D4RL. Gymnasium's own success radius is 0.45; we use D4RL's 0.5.
//!
//! **Kitchen.** D4RL's kitchen observation (60) is `[robot qpos 9, object qpos 21, goal 30]`, where
//! the goal part is the env's task goal: zeros except the task elements' entries
//! (`OBS_ELEMENT_INDICES`, which index the 30 positions) set to their goal values; the D4RL files
//! carry that same constant vector (`generate_kitchen_datasets.py` relabels `obs[30:]` with
//! `env._get_task_goal()`). Gymnasium's `observation` (59) is `[robot qpos 9, robot qvel 9,
//! object qpos 21, object qvel 20]`, with the task goals only as a Dict. Our state is gymnasium's
//! robot and object positions (`obs[0:9] ++ obs[18:39]`) followed by the task-goal vector, so it
//! has D4RL's layout and values exactly; velocities are dropped, as in D4RL. The goal is the
//! reference code's (`get_kitchen_goal(subtask="all")`): the reset state with each task element set
//! to its goal value, fixed for the episode. The return counts completed tasks (gymnasium removes a
//! task once done, as D4RL does), so score = 100 x completed / number of tasks. What still differs:
//! observation noise (gymnasium `robot_noise_ratio` 0.01 on robot positions and 0.0005 on objects;
//! D4RL 0.1 on both) and gymnasium's reimplementation of the simulation on the current MuJoCo.
//! `kitchen-complete` and `kitchen-partial` use the four tasks microwave, kettle, light switch,
//! slide cabinet ([`KITCHEN_TASKS`], what `for_task("kitchen")` gives); `kitchen-mixed` uses
//! microwave, kettle, bottom burner, light switch (through [`EvalSpec::kitchen`]), and the task-goal part of its data differs accordingly.

mod ant_frame;
mod kitchen;
mod locomotion;
mod maze;
mod ogbench;

use serde::{Deserialize, Serialize};
use serde_json::json;

use control::EnvBackend;
use tasks::TaskSpec;
use tasks::{Family, SuccessRule, ANT_MAZE_CELL};

use crate::env::{Obs, PyEnv, Step};
use crate::error::EnvError;
use crate::maze::{Cell, Maze};
use ant_frame::{d4rl_offset, to_frame_xy};
use kitchen::kitchen_elements;

/// The tasks [`EvalSpec::for_task`] knows (the registry's).
pub use tasks::KNOWN_TASKS;
/// The subtasks of task `kitchen` (D4RL's `kitchen-complete` and `kitchen-partial`), and the ant
/// maze frames; both defined in the registry.
pub use tasks::{Frame, KITCHEN_TASKS};

/// Where a maze episode starts and ends.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MazeSetup {
    /// `umaze`, `medium` or `large` ([`Maze::by_name`]).
    pub maze: String,
    /// `[row, col]` the agent starts in (gymnasium `reset_cell`).
    pub start_cell: [usize; 2],
    /// `[row, col]` of the goal (gymnasium `goal_cell`).
    pub goal_cell: [usize; 2],
    /// The goal is reached within this xy distance; that ends the episode.
    pub success_radius: f64,
}

impl MazeSetup {
    /// The map, start and goal, checked: checked before an env is made, since a bad cell would
    /// otherwise only fail at reset. `task` names the task in errors.
    fn cells(&self, task: &str) -> Result<(Maze, Cell, Cell), EnvError> {
        let invalid = |reason: String| EnvError::InvalidSpec {
            task: task.to_string(),
            reason,
        };
        let maze = Maze::by_name(&self.maze).ok_or_else(|| {
            invalid(format!(
                "unknown maze `{}` (known: {})",
                self.maze,
                Maze::NAMES.join(", ")
            ))
        })?;
        let cell = |[row, col]: [usize; 2], what: &str| {
            let c = Cell::new(row, col);
            if maze.is_free(c) {
                Ok(c)
            } else {
                Err(invalid(format!(
                    "{what} cell {c} is a wall or outside the {} maze",
                    self.maze
                )))
            }
        };
        let (start, goal) = (
            cell(self.start_cell, "start")?,
            cell(self.goal_cell, "goal")?,
        );
        if self.success_radius.is_nan() || self.success_radius <= 0.0 {
            return Err(invalid(format!(
                "success_radius must be positive, got {}",
                self.success_radius
            )));
        }
        Ok((maze, start, goal))
    }
}

/// The family of a task, with what is particular to it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "family", rename_all = "snake_case")]
pub enum TaskKind {
    /// Hopper, Walker2d, HalfCheetah: state = observation, no goal.
    Locomotion,
    /// PointMaze: state = `observation`, goal = `desired_goal`, in gymnasium's coordinates.
    PointMaze(MazeSetup),
    /// AntMaze: state = `achieved_goal ++ observation`, goal = `desired_goal`.
    AntMaze {
        /// Start, goal and success radius.
        setup: MazeSetup,
        /// Coordinates of states, goals and actions.
        frame: Frame,
    },
    /// FrankaKitchen with D4RL's 60-wide state and goal.
    Kitchen {
        /// The task elements to complete, by gymnasium/D4RL name.
        tasks: Vec<String>,
    },
    /// OGBench's mazes: state = its observation, goal = the xy of `info["goal"]` of the reset;
    /// the episode of seed `s` runs the env's task [`ogbench_task`]`(s)`.
    OgbenchMaze {
        /// The goal is reached within this xy distance; that ends the episode.
        success_radius: f64,
    },
}

/// Everything an eval actor needs to make its environment; plain data, so it can travel as JSON.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EvalSpec {
    /// Task name, one of [`KNOWN_TASKS`].
    pub task: String,
    /// Gymnasium id.
    pub env_id: String,
    /// Keyword arguments of `gymnasium.make` (a JSON object).
    pub kwargs: serde_json::Value,
    /// Episode length limit.
    pub max_episode_steps: usize,
    /// Width of [`EvalObs::state`].
    pub obs_dim: usize,
    /// Number of action components.
    pub act_dim: usize,
    /// Width of [`EvalObs::goal`]; `None` for reward-conditioned tasks.
    pub goal_dim: Option<usize>,
    /// D4RL normalised-score reference return giving 0.
    pub ref_min: f64,
    /// Reference return giving 100.
    pub ref_max: f64,
    /// Family and its particulars.
    pub kind: TaskKind,
    /// What steps the env (Gymnasium, or MuJoCo from Rust where `env::mujoco` supports it).
    #[serde(default)]
    pub backend: EnvBackend,
}

impl EvalSpec {
    /// The paper's evaluation of a task named as in [`KNOWN_TASKS`].
    pub fn for_task(task: &str) -> Result<EvalSpec, EnvError> {
        let t = TaskSpec::by_name(task).ok_or_else(|| EnvError::UnknownTask {
            task: task.to_string(),
            known: KNOWN_TASKS.iter().map(|t| t.to_string()).collect(),
        })?;
        let invalid = |reason: &str| EnvError::InvalidSpec {
            task: task.to_string(),
            reason: reason.to_string(),
        };
        let setup = || -> Result<MazeSetup, EnvError> {
            match (&t.maze, t.success) {
                (Some(cells), SuccessRule::ReachGoal { radius }) => Ok(MazeSetup {
                    maze: cells.maze.clone(),
                    start_cell: cells.start_cell,
                    goal_cell: cells.goal_cell,
                    success_radius: radius,
                }),
                _ => Err(invalid(
                    "the registry gives a maze task no cells or no goal radius",
                )),
            }
        };
        let kind = match t.family {
            Family::Locomotion => TaskKind::Locomotion,
            Family::PointMaze => TaskKind::PointMaze(setup()?),
            Family::AntMaze => TaskKind::AntMaze {
                setup: setup()?,
                frame: t.frame.unwrap_or(Frame::D4rl),
            },
            Family::Kitchen => return EvalSpec::kitchen(&KITCHEN_TASKS),
            Family::OgbenchMaze => match t.success {
                SuccessRule::ReachGoal { radius } => TaskKind::OgbenchMaze {
                    success_radius: radius,
                },
                _ => return Err(invalid("the registry gives an OGBench maze no goal radius")),
            },
        };
        Ok(EvalSpec::from_registry(t, kind))
    }

    /// FrankaKitchen with these task elements (`kitchen-mixed`'s: microwave, kettle, bottom
    /// burner, light switch); task `kitchen`,
    /// its reference max the number of elements.
    pub fn kitchen(tasks: &[&str]) -> Result<EvalSpec, EnvError> {
        kitchen_elements("kitchen", tasks)?;
        let t = TaskSpec::by_name("kitchen").expect("the registry has kitchen");
        let mut spec = EvalSpec::from_registry(
            t,
            TaskKind::Kitchen {
                tasks: tasks.iter().map(|t| t.to_string()).collect(),
            },
        );
        spec.kwargs["tasks_to_complete"] = json!(tasks);
        spec.ref_max = tasks.len() as f64;
        Ok(spec)
    }

    /// Episodes end after `steps` steps: the limit this spec checks and the one Gymnasium's
    /// time limit is made with (`gymnasium.make(..., max_episode_steps=steps)`).
    pub fn set_max_episode_steps(&mut self, steps: usize) {
        self.max_episode_steps = steps;
        if !self.kwargs.is_object() {
            self.kwargs = json!({});
        }
        self.kwargs["max_episode_steps"] = json!(steps);
    }

    fn from_registry(t: &TaskSpec, kind: TaskKind) -> EvalSpec {
        EvalSpec {
            task: t.name.clone(),
            env_id: t.env_id.clone(),
            kwargs: t.kwargs.clone(),
            max_episode_steps: t.max_episode_steps,
            obs_dim: t.obs_dim,
            act_dim: t.act_dim,
            goal_dim: t.goal_dim(),
            ref_min: t.ref_min,
            ref_max: t.ref_max,
            kind,
            backend: EnvBackend::Gymnasium,
        }
    }

    /// Hand-placed waypoints for the paper's Algorithm 2 (`policy.manual_waypoints`), placed by
    /// rule rather than by hand: the turns of D4RL's planned cell path from the start cell to the
    /// goal cell, each at its cell's centre, in the goal's coordinates (the task's frame). The
    /// path is a shortest one and straight between turns, so a waypoint is always in sight of the
    /// previous one. `None` for tasks without a maze.
    pub fn manual_waypoints(&self) -> Result<Option<Vec<Vec<f32>>>, EnvError> {
        let (setup, scale, frame) = match &self.kind {
            TaskKind::PointMaze(setup) => (setup, 1.0, Frame::Gymnasium),
            TaskKind::AntMaze { setup, frame } => (setup, ANT_MAZE_CELL, *frame),
            TaskKind::Locomotion | TaskKind::Kitchen { .. } => return Ok(None),
            // Its tasks have five start and goal pairs, in OGBench's own frame.
            TaskKind::OgbenchMaze { .. } => {
                return Err(EnvError::InvalidSpec {
                    task: self.task.clone(),
                    reason: "manual waypoints are placed on gymnasium-robotics' and D4RL's mazes, not on OGBench's".into(),
                })
            }
        };
        let (maze, start, goal) = setup.cells(&self.task)?;
        let path = maze
            .plan(start, goal)
            .ok_or_else(|| EnvError::InvalidSpec {
                task: self.task.clone(),
                reason: format!("no path from the start cell {start} to the goal cell {goal}"),
            })?;
        let offset = (frame == Frame::D4rl).then(|| d4rl_offset(&maze));
        let turns = path.windows(3).filter_map(|w| {
            let step = |a: Cell, b: Cell| {
                (
                    b.row as isize - a.row as isize,
                    b.col as isize - a.col as isize,
                )
            };
            (step(w[0], w[1]) != step(w[1], w[2])).then_some(w[1])
        });
        Ok(Some(
            turns
                .map(|c| {
                    let xy = maze.cell_center(c).map(|v| v * scale);
                    to_f32(&to_frame_xy(&xy, offset))
                })
                .collect(),
        ))
    }

    /// `100 * (ret - ref_min) / (ref_max - ref_min)`.
    pub fn normalised_score(&self, ret: f64) -> f64 {
        100.0 * (ret - self.ref_min) / (self.ref_max - self.ref_min)
    }
}

/// What a reset returns.
#[derive(Debug, Clone, PartialEq)]
pub struct EvalObs {
    /// The state, [`EvalSpec::obs_dim`] wide.
    pub state: Vec<f32>,
    /// The episode's goal, [`EvalSpec::goal_dim`] wide; fixed for the episode.
    pub goal: Option<Vec<f32>>,
}

/// What a step returns.
#[derive(Debug, Clone, PartialEq)]
pub struct EvalStep {
    /// The state after the step.
    pub state: Vec<f32>,
    /// The step's reward (mazes: 1 on reaching the goal, else 0).
    pub reward: f64,
    /// The episode is over (terminated, goal reached, or the step limit); reset before stepping on.
    pub done: bool,
    /// The episode counts as a success so far (see [`EpisodeStats::success`]).
    pub success: bool,
}

/// The running or finished episode's totals.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct EpisodeStats {
    /// Undiscounted return (mazes: 1 if the goal was reached; kitchen: tasks completed).
    pub episode_return: f64,
    /// Steps taken.
    pub length: usize,
    /// Mazes: goal reached; kitchen: every task done; locomotion: the step limit reached without
    /// termination.
    pub success: bool,
    /// [`EvalSpec::normalised_score`] of the return.
    pub score: f64,
}

/// What a step came to under the family's rules.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Outcome {
    reward: f64,
    done: bool,
    success: bool,
}

/// What is particular to a task family: the width of gymnasium's observation, the checks of a
/// spec against the family and its env, how a reset is asked for and read, the action's and the
/// state's frame, and what a step comes to. One module per family implements it.
trait Rules: std::fmt::Debug + Send {
    /// Gymnasium's observation width for a spec whose states are `obs_dim` wide.
    fn env_obs_dim(&self, obs_dim: usize) -> usize {
        obs_dim
    }

    /// What is wrong with `spec` for this family, before an env is made.
    fn check_spec(&self, _spec: &EvalSpec) -> Result<(), String> {
        Ok(())
    }

    /// What is wrong with `env` for `spec`, once made (beyond the widths of observations and
    /// actions, which every family checks).
    fn check_env(&self, _spec: &EvalSpec, _env: &PyEnv) -> Result<(), String> {
        Ok(())
    }

    /// Resets `env` with `seed`: the first state, and the episode's goal.
    fn reset(
        &mut self,
        env: &mut PyEnv,
        seed: u64,
        env_id: &str,
    ) -> Result<(Vec<f64>, Option<Vec<f64>>), EnvError>;

    /// The task frame's action in the env's frame.
    fn action(&self, action: Vec<f32>) -> Vec<f32> {
        action
    }

    /// The task's state from gymnasium's observation (by default the observation itself).
    fn state(&self, obs: &Obs, _env_id: &str) -> Result<Vec<f64>, EnvError> {
        Ok(obs.observation.clone())
    }

    /// The reward, end and success of `step`, `at_limit` if it was the episode's last allowed
    /// one, after `episode_return` so far.
    fn outcome(
        &self,
        step: &Step,
        at_limit: bool,
        episode_return: f64,
        env_id: &str,
    ) -> Result<Outcome, EnvError>;
}

/// The rules of `spec`'s family.
fn rules_of(spec: &EvalSpec) -> Result<Box<dyn Rules>, EnvError> {
    let task = spec.task.as_str();
    Ok(match &spec.kind {
        TaskKind::Locomotion => Box::new(locomotion::Locomotion),
        TaskKind::PointMaze(setup) => Box::new(maze::MazeRules::point(task, setup)?),
        TaskKind::AntMaze { setup, frame } => Box::new(maze::MazeRules::ant(task, setup, *frame)?),
        TaskKind::OgbenchMaze { success_radius } => Box::new(
            ogbench::OgbenchMaze::new(*success_radius).map_err(|reason| EnvError::InvalidSpec {
                task: task.to_string(),
                reason,
            })?,
        ),
        TaskKind::Kitchen { tasks } => Box::new(kitchen::Kitchen::new(task, tasks)?),
    })
}

/// One evaluation environment: gymnasium's env behind the D4RL-layout state and goal of its task.
#[derive(Debug)]
pub struct EvalEnv {
    spec: EvalSpec,
    env: PyEnv,
    rules: Box<dyn Rules>,
    act_low: Vec<f32>,
    act_high: Vec<f32>,
    stats: EpisodeStats,
    /// An episode is running: reset done and no `done` step since.
    running: bool,
}

impl EvalEnv {
    /// Makes the env and checks that its spaces fit the spec.
    pub fn new(spec: EvalSpec) -> Result<EvalEnv, EnvError> {
        let invalid = |reason: String| EnvError::InvalidSpec {
            task: spec.task.clone(),
            reason,
        };
        let rules = rules_of(&spec)?;
        rules.check_spec(&spec).map_err(invalid)?;
        if spec.max_episode_steps == 0 {
            return Err(invalid("max_episode_steps must be at least 1".into()));
        }
        let env = PyEnv::make_with(&spec.env_id, spec.kwargs.clone(), spec.backend)?;
        let width = |what: &str, env_has: usize, spec_has: usize| {
            invalid(format!(
                "`{}` has {what} of width {env_has}, the spec expects {spec_has}",
                spec.env_id
            ))
        };
        let env_obs_dim = rules.env_obs_dim(spec.obs_dim);
        if env.obs_dim() != env_obs_dim {
            return Err(width("observations", env.obs_dim(), env_obs_dim));
        }
        if env.act_dim() != spec.act_dim {
            return Err(width("actions", env.act_dim(), spec.act_dim));
        }
        rules.check_env(&spec, &env).map_err(invalid)?;
        let act_low = env.act_low().iter().map(|&v| v as f32).collect();
        let act_high = env.act_high().iter().map(|&v| v as f32).collect();
        Ok(EvalEnv {
            spec,
            env,
            rules,
            act_low,
            act_high,
            stats: EpisodeStats::default(),
            running: false,
        })
    }

    /// Starts an episode; `seed` seeds the env's reset noise, so equal seeds give equal episodes
    /// under equal actions.
    pub fn reset(&mut self, seed: u64) -> Result<EvalObs, EnvError> {
        let (state, goal) = self.rules.reset(&mut self.env, seed, &self.spec.env_id)?;
        self.stats = EpisodeStats {
            score: self.spec.normalised_score(0.0),
            ..EpisodeStats::default()
        };
        self.running = true;
        Ok(EvalObs {
            state: to_f32(&state),
            goal: goal.map(|g| to_f32(&g)),
        })
    }

    /// One step with `action` (in the spec's frame), clipped to the action space.
    pub fn step(&mut self, action: &[f32]) -> Result<EvalStep, EnvError> {
        let id = || self.spec.env_id.clone();
        if !self.running {
            return Err(EnvError::NoEpisode { id: id() });
        }
        if action.len() != self.spec.act_dim {
            return Err(EnvError::ActionLength {
                id: id(),
                expected: self.spec.act_dim,
                got: action.len(),
            });
        }
        if let Some((index, &value)) = action.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(EnvError::NonFiniteAction {
                id: id(),
                index,
                value,
            });
        }
        let mut action = self.rules.action(action.to_vec());
        for ((a, &lo), &hi) in action.iter_mut().zip(&self.act_low).zip(&self.act_high) {
            *a = a.clamp(lo, hi);
        }
        let step = self.env.step(&action)?;
        let env_id = self.spec.env_id.as_str();
        let state = self.rules.state(&step.obs, env_id)?;
        let length = self.stats.length + 1;
        let at_limit = step.truncated || length >= self.spec.max_episode_steps;
        let Outcome {
            reward,
            done,
            success,
        } = self
            .rules
            .outcome(&step, at_limit, self.stats.episode_return, env_id)?;
        let episode_return = self.stats.episode_return + reward;
        self.stats = EpisodeStats {
            episode_return,
            length,
            success,
            score: self.spec.normalised_score(episode_return),
        };
        self.running = !done;
        Ok(EvalStep {
            state: to_f32(&state),
            reward,
            done,
            success,
        })
    }

    /// Totals of the running episode, or of the last one once it is done.
    pub fn episode(&self) -> EpisodeStats {
        self.stats
    }

    /// Where its Python env's steps spent their time so far.
    pub fn step_times(&self) -> crate::env::StepTimes {
        self.env.step_times()
    }

    /// What it evaluates.
    pub fn spec(&self) -> &EvalSpec {
        &self.spec
    }
}

/// The xy distance of two points.
fn distance(a: &[f64], b: &[f64]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
}

fn to_f32(v: &[f64]) -> Vec<f32> {
    v.iter().map(|&x| x as f32).collect()
}

#[cfg(test)]
mod tests {
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    use super::ant_frame::{ANT_QPOS, ANT_QVEL};
    use super::kitchen::{KITCHEN_ELEMENTS, KITCHEN_QPOS};
    use super::*;

    fn make(task: &str) -> EvalEnv {
        EvalEnv::new(EvalSpec::for_task(task).unwrap()).unwrap_or_else(|e| panic!("{task}: {e}"))
    }

    fn random_action(rng: &mut ChaCha8Rng, n: usize) -> Vec<f32> {
        (0..n).map(|_| rng.gen_range(-1.0..1.0)).collect()
    }

    fn near(a: f32, b: f64, tol: f64) -> bool {
        (a as f64 - b).abs() <= tol
    }

    #[test]
    fn unknown_task_lists_the_known_ones() {
        let err = EvalSpec::for_task("antmaze-huge").unwrap_err();
        let msg = err.to_string();
        assert!(matches!(err, EnvError::UnknownTask { .. }), "{msg}");
        assert!(
            msg.contains("antmaze-huge") && KNOWN_TASKS.iter().all(|t| msg.contains(t)),
            "{msg}"
        );
        let err = EvalSpec::kitchen(&["microwave", "toaster"])
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("toaster") && err.contains("slide cabinet"),
            "{err}"
        );
        assert!(EvalSpec::kitchen(&["kettle", "kettle"]).is_err());
    }

    #[test]
    fn registry_widths_are_these_layouts() {
        for task in ["antmaze-umaze", "antmaze-medium", "antmaze-large"] {
            assert_eq!(
                EvalSpec::for_task(task).unwrap().obs_dim,
                ANT_QPOS + ANT_QVEL,
                "{task}"
            );
        }
        let kitchen = EvalSpec::for_task("kitchen").unwrap();
        assert_eq!(
            (kitchen.obs_dim, kitchen.goal_dim, kitchen.ref_max),
            (2 * KITCHEN_QPOS, Some(2 * KITCHEN_QPOS), 4.0)
        );
        // D4RL's `kitchen-mixed` (`KitchenMicrowaveKettleBottomBurnerLightV0`).
        let mixed_tasks = ["microwave", "kettle", "bottom burner", "light switch"];
        let mixed = EvalSpec::kitchen(&mixed_tasks).unwrap();
        assert_eq!(mixed.kwargs["tasks_to_complete"], json!(mixed_tasks));
        assert_eq!(mixed.kwargs["max_episode_steps"], 280);
    }

    #[test]
    fn every_task_resets_steps_and_repeats_with_its_seed() {
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        for task in KNOWN_TASKS {
            let mut env = make(task);
            let spec = env.spec().clone();
            let first = env.reset(11).unwrap();
            assert_eq!(first.state.len(), spec.obs_dim, "{task}");
            assert_eq!(first.goal.as_ref().map(Vec::len), spec.goal_dim, "{task}");
            assert_eq!(
                env.reset(11).unwrap(),
                first,
                "{task}: same seed, same first observation"
            );
            assert_ne!(
                env.reset(12).unwrap().state,
                first.state,
                "{task}: another seed, another start"
            );
            env.reset(11).unwrap();
            for k in 0..5 {
                let a = if k == 0 {
                    vec![0.0; spec.act_dim]
                } else {
                    random_action(&mut rng, spec.act_dim)
                };
                let step = env.step(&a).unwrap();
                assert_eq!(step.state.len(), spec.obs_dim, "{task}");
                assert!(step.state.iter().all(|v| v.is_finite()), "{task}: {step:?}");
                assert!(!step.done, "{task} ended after {} steps", k + 1);
            }
            assert_eq!(env.episode().length, 5, "{task}");
            // Out-of-range actions are clipped, not refused; wrong lengths and NaN are refused.
            env.step(&vec![5.0; spec.act_dim]).unwrap();
            let err = env.step(&[0.0]).unwrap_err();
            assert!(
                matches!(err, EnvError::ActionLength { .. }),
                "{task}: {err}"
            );
            let mut nan = vec![0.0; spec.act_dim];
            nan[spec.act_dim - 1] = f32::NAN;
            let err = env.step(&nan).unwrap_err();
            assert!(
                matches!(err, EnvError::NonFiniteAction { index, .. } if index == spec.act_dim - 1),
                "{err}"
            );
        }
    }

    #[test]
    fn pointmaze_large_runs_from_cell_1_1_to_cell_7_9() {
        let maze = Maze::by_name("large").unwrap();
        let mut env = make("pointmaze-large");
        for seed in 0..5 {
            let obs = env.reset(seed).unwrap();
            let ([sx, sy], [gx, gy]) = (
                maze.cell_center(Cell::new(1, 1)),
                maze.cell_center(Cell::new(7, 9)),
            );
            // gymnasium adds U(±0.25) per axis to both.
            assert!(
                near(obs.state[0], sx, 0.25) && near(obs.state[1], sy, 0.25),
                "{obs:?}"
            );
            let goal = obs.goal.unwrap();
            assert!(
                near(goal[0], gx, 0.25) && near(goal[1], gy, 0.25),
                "{goal:?}"
            );
        }
    }

    /// OGBench's medium tasks (`ogbench/locomaze/maze.py`), `(init_ij, goal_ij)`.
    const OGBENCH_MEDIUM_TASKS: [([usize; 2], [usize; 2]); 5] = [
        ([1, 1], [6, 6]),
        ([6, 1], [1, 6]),
        ([5, 3], [4, 2]),
        ([6, 5], [6, 1]),
        ([2, 6], [1, 1]),
    ];

    /// OGBench's cell centre: (4c - 4, 4r - 4).
    fn ogbench_xy([row, col]: [usize; 2]) -> [f64; 2] {
        [4.0 * col as f64 - 4.0, 4.0 * row as f64 - 4.0]
    }

    #[test]
    fn ogbench_seeds_cycle_through_the_five_tasks() {
        let mut env = make("ogbench-pointmaze-medium");
        for seed in 0..10u64 {
            let obs = env.reset(seed).unwrap();
            let (init, goal) = OGBENCH_MEDIUM_TASKS[(seed % 5) as usize];
            let goal_xy = obs.goal.clone().unwrap();
            // Start and goal noise: U(±1) per axis (noise 1 x cell 4 / 4), plus the start's ±0.1.
            for (k, axis) in ["x", "y"].into_iter().enumerate() {
                assert!(
                    near(obs.state[k], ogbench_xy(init)[k], 1.1),
                    "seed {seed}: start {axis} {:?} vs cell {init:?}",
                    obs.state
                );
                assert!(
                    near(goal_xy[k], ogbench_xy(goal)[k], 1.0),
                    "seed {seed}: goal {axis} {goal_xy:?} vs cell {goal:?}"
                );
            }
        }
        assert_ne!(
            env.reset(0).unwrap(),
            env.reset(5).unwrap(),
            "task 1 twice, with other noise"
        );
    }

    #[test]
    fn ogbench_point_reaching_its_goal_ends_the_episode_with_score_100() {
        let maze = Maze::by_name("medium").unwrap();
        let mut env = make("ogbench-pointmaze-medium");
        // Seed 2: task 3, (5, 3) to (4, 2). Follow the planned cells' centres, then the goal.
        let obs = env.reset(2).unwrap();
        let (init, goal) = OGBENCH_MEDIUM_TASKS[2];
        let cells = maze
            .plan(Cell::new(init[0], init[1]), Cell::new(goal[0], goal[1]))
            .unwrap();
        let goal_xy: Vec<f64> = obs.goal.unwrap().iter().map(|&v| v as f64).collect();
        let mut targets: Vec<[f64; 2]> = cells[1..cells.len() - 1]
            .iter()
            .map(|c| ogbench_xy([c.row, c.col]))
            .collect();
        targets.push([goal_xy[0], goal_xy[1]]);
        let mut pos: Vec<f64> = obs.state.iter().map(|&v| v as f64).collect();
        let (mut next, mut last) = (0, None);
        for _ in 0..200 {
            if next + 1 < targets.len() && distance(&pos, &targets[next]) < 0.5 {
                next += 1;
            }
            // The point moves 0.2 x action: aim to land on the target.
            let action: Vec<f32> = (0..2)
                .map(|k| ((targets[next][k] - pos[k]) / 0.2).clamp(-1.0, 1.0) as f32)
                .collect();
            let step = env.step(&action).unwrap();
            pos = step.state.iter().map(|&v| v as f64).collect();
            if step.done {
                last = Some(step);
                break;
            }
            assert!(!step.success && step.reward == 0.0, "{step:?}");
        }
        let last = last.expect("the goal is reached within 200 steps");
        assert!(last.success && last.reward == 1.0, "{last:?}");
        assert!(distance(&pos, &goal_xy) <= 1.0, "{pos:?} vs {goal_xy:?}");
        let ep = env.episode();
        assert!(ep.success && ep.score == 100.0 && ep.length < 200, "{ep:?}");
        assert!(matches!(
            env.step(&[0.0, 0.0]),
            Err(EnvError::NoEpisode { .. })
        ));
        // A full episode without moving toward the goal ends at OGBench's limit, 1000 steps.
        env.reset(0).unwrap();
        let mut steps = 0;
        loop {
            steps += 1;
            if env.step(&[0.0, 0.0]).unwrap().done {
                break;
            }
        }
        assert_eq!((steps, env.episode().success), (1000, false));
    }

    #[test]
    fn ogbench_ant_observes_its_whole_state_and_aims_at_the_xy_of_its_tasks() {
        let mut env = make("ogbench-antmaze-medium");
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        for seed in [0u64, 3] {
            let obs = env.reset(seed).unwrap();
            let (init, goal) = OGBENCH_MEDIUM_TASKS[(seed % 5) as usize];
            // qpos[..15] ++ qvel[..14], the xy first; the goal is the xy of the goal observation.
            assert_eq!(obs.state.len(), 29);
            let goal_xy = obs.goal.clone().unwrap();
            assert_eq!(goal_xy.len(), 2);
            for k in 0..2 {
                // The start's noise, plus the few random steps OGBench's reset takes.
                assert!(
                    near(obs.state[k], ogbench_xy(init)[k], 1.3),
                    "seed {seed}: start {:?} vs cell {init:?}",
                    &obs.state[..2]
                );
                assert!(
                    near(goal_xy[k], ogbench_xy(goal)[k], 1.0),
                    "seed {seed}: goal {goal_xy:?} vs cell {goal:?}"
                );
            }
            for _ in 0..20 {
                let step = env.step(&random_action(&mut rng, 8)).unwrap();
                assert_eq!(step.state.len(), 29);
                assert!(
                    !step.done && !step.success && step.reward == 0.0,
                    "{step:?}"
                );
            }
        }
    }

    #[test]
    fn pointmaze_umaze_success_ends_the_episode_with_score_100() {
        let maze = Maze::by_name("umaze").unwrap();
        let mut env = make("pointmaze-umaze");
        let obs = env.reset(3).unwrap();
        let goal = obs.goal.unwrap();
        // Follow the planner's cells around the U with D4RL's PD controller, then the goal itself.
        let cells = maze.plan(Cell::new(3, 1), Cell::new(1, 1)).unwrap();
        let mut waypoints: Vec<[f64; 2]> = cells[1..cells.len() - 1]
            .iter()
            .map(|&c| maze.cell_center(c))
            .collect();
        waypoints.push([goal[0] as f64, goal[1] as f64]);
        let (mut state, mut next) = (obs.state, 0);
        let last = loop {
            let wp = waypoints[next];
            let (pos, vel) = (
                [state[0] as f64, state[1] as f64],
                [state[2] as f64, state[3] as f64],
            );
            if next + 1 < waypoints.len() && distance(&pos, &wp) < 0.3 {
                next += 1;
            }
            let a: Vec<f32> = (0..2)
                .map(|i| (10.0 * (wp[i] - pos[i]) - vel[i]).clamp(-1.0, 1.0) as f32)
                .collect();
            let step = env.step(&a).unwrap();
            state = step.state.clone();
            if step.done {
                break step;
            }
        };
        let stats = env.episode();
        assert!(last.success && last.reward == 1.0, "{last:?} {stats:?}");
        assert!(
            stats.success && stats.episode_return == 1.0 && stats.score == 100.0,
            "{stats:?}"
        );
        assert!(stats.length < 300, "{stats:?}");
        let pos = [last.state[0] as f64, last.state[1] as f64];
        assert!(distance(&pos, &[goal[0] as f64, goal[1] as f64]) <= 0.45 + 1e-6);
        assert!(matches!(
            env.step(&[0.0, 0.0]).unwrap_err(),
            EnvError::NoEpisode { .. }
        ));

        // Standing still never reaches the goal: the episode runs to its limit and scores 0.
        env.reset(3).unwrap();
        let mut steps = 0;
        while !env.step(&[0.0, 0.0]).unwrap().done {
            steps += 1;
        }
        let stats = env.episode();
        assert_eq!(
            (steps + 1, stats.success, stats.score, stats.length),
            (300, false, 0.0, 300)
        );
    }

    #[test]
    fn antmaze_state_is_d4rl_layout_in_either_frame() {
        let maze = Maze::by_name("large").unwrap();
        let mut spec = EvalSpec::for_task("antmaze-large").unwrap();
        let mut d4rl = EvalEnv::new(spec.clone()).unwrap();
        if let TaskKind::AntMaze { frame, .. } = &mut spec.kind {
            *frame = Frame::Gymnasium;
        }
        let mut gym = EvalEnv::new(spec).unwrap();

        let (d_obs, g_obs) = (d4rl.reset(4).unwrap(), gym.reset(4).unwrap());
        assert_eq!((d_obs.state.len(), g_obs.state.len()), (29, 29));
        // Gymnasium: cell (1, 1)'s centre is 4 * cell_center, give or take U(±1) per axis.
        let [sx, sy] = maze.cell_center(Cell::new(1, 1)).map(|v| v * ANT_MAZE_CELL);
        let [gx, gy] = maze.cell_center(Cell::new(7, 9)).map(|v| v * ANT_MAZE_CELL);
        assert!(
            near(g_obs.state[0], sx, 1.0) && near(g_obs.state[1], sy, 1.0),
            "{:?}",
            &g_obs.state[..2]
        );
        let g_goal = g_obs.goal.unwrap();
        assert!(
            near(g_goal[0], gx, 1.0) && near(g_goal[1], gy, 1.0),
            "{g_goal:?}"
        );
        // D4RL: the start cell is the origin and cell (7, 9) is at (4 * 9 - 4, 4 * 7 - 4) = (32, 24).
        assert!(
            near(d_obs.state[0], 0.0, 1.0) && near(d_obs.state[1], 0.0, 1.0),
            "{:?}",
            &d_obs.state[..2]
        );
        let d_goal = d_obs.goal.clone().unwrap();
        assert!(
            near(d_goal[0], 32.0, 1.0) && near(d_goal[1], 24.0, 1.0),
            "{d_goal:?}"
        );
        // Upright (quaternion 1, 0, 0, 0), resting, at the torso's height.
        assert!(
            near(d_obs.state[3], 1.0, 1e-9) && d_obs.state[15..].iter().all(|&v| v == 0.0),
            "{d_obs:?}"
        );
        assert!(d_obs.state[2] > 0.3 && d_obs.state[2] < 1.0, "{d_obs:?}");

        // At reset the ant is mirror-symmetric, so giving the same actions to both frames makes
        // the D4RL-frame ant (which gets them mirrored) move as the mirror image of the other: its
        // state in D4RL's frame equals the other's in gymnasium's, xy shifted. This checks the
        // state and action maps together against the physics (until a leg touches a wall).
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let y0 = g_obs.state[1] as f64;
        let mut moved = 0.0f64;
        for _ in 0..20 {
            let a = random_action(&mut rng, 8);
            let (d, g) = (d4rl.step(&a).unwrap(), gym.step(&a).unwrap());
            assert!(
                near(d.state[0], g.state[0] as f64 + 18.0, 1e-4),
                "x {} vs {}",
                d.state[0],
                g.state[0]
            );
            // y_d = 12 - y_phys_d, and the mirrored ant is at y_phys_d = 2 y0 - y_g.
            assert!(
                near(d.state[1], 12.0 - (2.0 * y0 - g.state[1] as f64), 1e-4),
                "y {} vs {}",
                d.state[1],
                g.state[1]
            );
            for i in 2..29 {
                assert!(
                    near(d.state[i], g.state[i] as f64, 1e-4),
                    "entry {i}: {} vs {}",
                    d.state[i],
                    g.state[i]
                );
            }
            moved = moved.max((g.state[15] as f64).abs() + (g.state[16] as f64).abs());
        }
        assert!(moved > 0.01, "the ant should have moved: {moved}");
    }

    #[test]
    fn antmaze_velocities_integrate_to_positions() {
        // qvel[0..2] sits at state[15..17]; its integral over a step is the xy change. In the D4RL
        // frame both y and vy are reflected, so this also checks their signs agree.
        let mut env = make("antmaze-umaze");
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let mut prev = env.reset(0).unwrap().state;
        let dt = 0.05; // timestep 0.01, frame_skip 5
        let (mut err, mut travel) = (0.0f64, 0.0f64);
        for _ in 0..100 {
            let s = env.step(&random_action(&mut rng, 8)).unwrap().state;
            for i in 0..2 {
                let predicted = dt * 0.5 * (prev[15 + i] + s[15 + i]) as f64;
                let actual = (s[i] - prev[i]) as f64;
                err += (predicted - actual).abs();
                travel += actual.abs();
            }
            prev = s;
        }
        assert!(
            travel > 0.05 && err < 0.5 * travel,
            "error {err} over travel {travel}"
        );
    }

    #[test]
    fn kitchen_state_and_goal_have_d4rl_layout() {
        let mut env = make("kitchen");
        let obs = env.reset(0).unwrap();
        let (state, goal) = (obs.state, obs.goal.unwrap());
        assert_eq!((state.len(), goal.len()), (60, 60));
        // Robot and object positions start at the init pose, within gymnasium's observation noise
        // (robot 0.01 * 0.1, objects far less).
        let init = [
            0.148388023,
            -1.76848573,
            1.84390296,
            -2.4768576,
            0.260252026,
            0.712533105,
            1.59515394,
        ];
        for (i, v) in init.iter().enumerate() {
            assert!(near(state[i], *v, 0.0011), "robot qpos {i}: {}", state[i]);
        }
        // The kettle's position (entries 23..26) and quaternion w (26).
        for (i, v) in [
            (23, -0.269397440),
            (24, 0.350383255),
            (25, 1.61944683),
            (26, 1.00618764),
        ] {
            assert!(near(state[i], v, 1e-3), "object qpos {i}: {}", state[i]);
        }
        // The goal part is D4RL's task goal: zeros except the four tasks' entries.
        let mut task_goal = [0.0f64; 30];
        for name in KITCHEN_TASKS {
            let (_, idx, values) = KITCHEN_ELEMENTS
                .iter()
                .find(|(n, _, _)| *n == name)
                .unwrap();
            for (&i, &v) in idx.iter().zip(values.iter()) {
                task_goal[i] = v;
            }
        }
        for i in 0..30 {
            assert_eq!(state[30 + i], task_goal[i] as f32, "goal part {i}");
            assert_eq!(goal[30 + i], state[30 + i], "goal's goal part {i}");
        }
        // The goal's positions are the reset state's, with the 11 task entries at their goals.
        let changed: Vec<usize> = (0..30).filter(|&i| goal[i] != state[i]).collect();
        assert_eq!(changed, [17, 18, 19, 22, 23, 24, 25, 26, 27, 28, 29]);
        assert!(
            goal[22] == -0.75f32
                && goal[19] == 0.37f32
                && goal[17] == -0.69f32
                && goal[23] == -0.23f32
        );

        // Doing nothing completes nothing: 280 steps, return 0, score 0.
        let mut last = env.step(&[0.0; 9]).unwrap();
        assert_eq!(&last.state[30..], &state[30..], "the goal part is constant");
        while !last.done {
            last = env.step(&[0.0; 9]).unwrap();
        }
        let stats = env.episode();
        assert_eq!(
            (
                stats.length,
                stats.episode_return,
                stats.success,
                stats.score
            ),
            (280, 0.0, false, 0.0)
        );
    }

    #[test]
    fn hopper_scores_are_d4rl_normalised() {
        let spec = EvalSpec::for_task("hopper").unwrap();
        assert!((spec.normalised_score(3234.3) - 100.0).abs() < 1e-9);
        assert!(spec.normalised_score(-20.272305).abs() < 1e-9);
        assert!((spec.normalised_score(1607.013848) - 50.0).abs() < 1e-6);
        let mut env = EvalEnv::new(spec.clone()).unwrap();
        env.reset(0).unwrap();
        let (mut ret, mut steps, mut last) = (0.0, 0, None);
        while last.as_ref().is_none_or(|s: &EvalStep| !s.done) {
            let step = env.step(&[0.0; 3]).unwrap();
            ret += step.reward;
            steps += 1;
            last = Some(step);
        }
        let stats = env.episode();
        assert_eq!((stats.length, stats.episode_return), (steps, ret));
        assert!(
            (stats.score - spec.normalised_score(ret)).abs() < 1e-9,
            "{stats:?}"
        );
        // A hopper that does nothing falls before 1000 steps: terminated, so no success.
        assert!(steps < 1000 && !stats.success, "{stats:?}");
    }

    #[test]
    fn manual_waypoints_are_the_turns_of_the_planned_path_in_the_goal_frame() {
        let large = EvalSpec::for_task("pointmaze-large").unwrap();
        // D4RL's planner goes (1,1) -> (3,1) -> (3,6) -> (5,6) -> (5,8) -> (7,8) -> (7,9), one of
        // the shortest paths (14 moves): five turns.
        let turns = [
            [-4.5, 1.0],
            [0.5, 1.0],
            [0.5, -1.0],
            [2.5, -1.0],
            [2.5, -3.0],
        ];
        let points = large.manual_waypoints().unwrap().unwrap();
        assert_eq!(points, turns.map(|p| p.to_vec()).to_vec());
        // Algorithm 2 needs each to be nearer the goal than the one before, as here.
        let goal = [3.5f32, -3.0]; // the centre of (7, 9)
        let d = |p: &[f32]| (p[0] - goal[0]).hypot(p[1] - goal[1]);
        assert!(points.windows(2).all(|w| d(&w[1]) < d(&w[0])), "{points:?}");
        // The ant's are the same cells, 4 m apart, in D4RL's frame: cell (r, c) at (4c - 4, 4r - 4).
        let ant = EvalSpec::for_task("antmaze-large").unwrap();
        let cells = [[3, 1], [3, 6], [5, 6], [5, 8], [7, 8]];
        let d4rl: Vec<Vec<f32>> = cells
            .iter()
            .map(|[r, c]| vec![4.0 * *c as f32 - 4.0, 4.0 * *r as f32 - 4.0])
            .collect();
        assert_eq!(ant.manual_waypoints().unwrap().unwrap(), d4rl);
        // In Gymnasium's frame (Minari's data): the PointMaze centres, 4 m cells.
        let mut gym_ant = ant.clone();
        if let TaskKind::AntMaze { frame, .. } = &mut gym_ant.kind {
            *frame = Frame::Gymnasium;
        }
        let scaled: Vec<Vec<f32>> = turns
            .iter()
            .map(|p| p.iter().map(|v| 4.0 * v).collect())
            .collect();
        assert_eq!(gym_ant.manual_waypoints().unwrap().unwrap(), scaled);
        assert_eq!(
            EvalSpec::for_task("hopper")
                .unwrap()
                .manual_waypoints()
                .unwrap(),
            None
        );
    }

    #[test]
    fn invalid_specs_are_named() {
        let mut spec = EvalSpec::for_task("pointmaze-large").unwrap();
        if let TaskKind::PointMaze(setup) = &mut spec.kind {
            setup.goal_cell = [1, 5];
        }
        let err = EvalEnv::new(spec).unwrap_err().to_string();
        assert!(
            err.contains("goal cell (1, 5)") && err.contains("wall"),
            "{err}"
        );
        let mut spec = EvalSpec::for_task("hopper").unwrap();
        spec.obs_dim = 17;
        let err = EvalEnv::new(spec).unwrap_err().to_string();
        assert!(
            err.contains("Hopper-v4") && err.contains("11") && err.contains("17"),
            "{err}"
        );
        // The spec travels as JSON.
        let spec = EvalSpec::for_task("antmaze-medium").unwrap();
        let back: EvalSpec = serde_json::from_str(&serde_json::to_string(&spec).unwrap()).unwrap();
        assert_eq!(back, spec);
    }
}
