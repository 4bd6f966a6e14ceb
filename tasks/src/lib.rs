//! The task registry: every constant `wt` knows about a task, defined once here, where the
//! learner (conditioning, split rule, reference scores), the actors (which env to make and how to
//! lay out and score it) and the Python scripts (through `python/tasks.json`) all read it.
//!
//! What genuinely depends on gymnasium's internals or on a dataset stays beside the code that
//! needs it: kitchen's per-element goal values and entry indices, the ant's mirroring maps and
//! the maze maps are in `envs`; how a dataset's width resolves against its task is in `learner`.
//!
//! **Reference scores of PointMaze are (0, 1).** D4RL's maze2d references (e.g. 6.7 / 273.99
//! for large) normalise returns of D4RL's own maze2d env, which never ends at the goal and
//! counts the steps spent within reach of it over an 800-step episode. Our PointMaze
//! evaluation is gymnasium-robotics' `PointMaze_*-v3` with `continuing_task = False`: the episode
//! ends at success and the return is the success indicator, so `score = 100 x success`, which is
//! what (0, 1) gives. The learner's goal tasks never turn a target return into omega, so nothing
//! but reporting reads them there; for data made by `wt data gen pointmaze` (whose segments end at
//! the goal and whose return counts the steps within 0.5 of it) `wt data inspect`'s normalised
//! score is then `100 x return`, no more a success rate than the maze2d-normalised number was.

use std::sync::LazyLock;

use serde::{Deserialize, Serialize};
use serde_json::json;

/// Every task `wt` knows, by its canonical name, in [`TaskSpec::all`]'s order (a test keeps the
/// two equal). A const array, so it can size things and be iterated without the registry.
pub const KNOWN_TASKS: [&str; 14] = [
    "pointmaze-umaze",
    "pointmaze-medium",
    "pointmaze-large",
    "ogbench-pointmaze-medium",
    "ogbench-pointmaze-large",
    "ogbench-antmaze-medium",
    "ogbench-antmaze-large",
    "antmaze-umaze",
    "antmaze-medium",
    "antmaze-large",
    "kitchen",
    "hopper",
    "walker2d",
    "halfcheetah",
];

/// The subtasks of task `kitchen`: D4RL's `kitchen-complete` and `kitchen-partial`
/// (`KitchenMicrowaveKettleLightSliderV0`). Its reference max is their number.
pub const KITCHEN_TASKS: [&str; 4] = ["microwave", "kettle", "light switch", "slide cabinet"];
/// The Franka's joint positions (7 arm + 2 fingers): the first entries of a kitchen state, and
/// so of a kitchen goal, which is a whole state.
pub const KITCHEN_ROBOT_JOINTS: usize = 9;

/// gymnasium-robotics' success radius (`<= 0.45`), used for PointMaze.
const GYM_SUCCESS_RADIUS: f64 = 0.45;
/// OGBench's success radius for the point (`goal_tol`, in its 4-unit cells).
const OGBENCH_POINT_SUCCESS_RADIUS: f64 = 1.0;
/// OGBench's success radius for the ant (`goal_tol`).
const OGBENCH_ANT_SUCCESS_RADIUS: f64 = 0.5;
/// How many fixed evaluation tasks (start and goal cells) each OGBench maze defines.
pub const OGBENCH_TASKS: usize = 5;

/// A maze evaluation's start and goal cells, `[row, col]` each.
pub type StartGoal = ([usize; 2], [usize; 2]);

/// OGBench's evaluation tasks on `maze` (`medium`, `large`), in `task_id` order: its
/// `locomaze/maze.py::set_tasks`. Its maps are D4RL's, and so ours ([`maze_map`]).
pub fn ogbench_task_cells(maze: &str) -> Option<&'static [StartGoal; OGBENCH_TASKS]> {
    const MEDIUM: [StartGoal; OGBENCH_TASKS] = [
        ([1, 1], [6, 6]),
        ([6, 1], [1, 6]),
        ([5, 3], [4, 2]),
        ([6, 5], [6, 1]),
        ([2, 6], [1, 1]),
    ];
    const LARGE: [StartGoal; OGBENCH_TASKS] = [
        ([1, 1], [7, 10]),
        ([5, 4], [7, 1]),
        ([7, 4], [1, 10]),
        ([3, 8], [5, 4]),
        ([1, 1], [5, 4]),
    ];
    match maze {
        "medium" => Some(&MEDIUM),
        "large" => Some(&LARGE),
        _ => None,
    }
}

/// The OGBench evaluation task (its `task_id`, 1 to [`OGBENCH_TASKS`]) that the episode of reset
/// seed `seed` runs: consecutive seeds cycle through the tasks.
pub fn ogbench_task(seed: u64) -> u64 {
    seed % OGBENCH_TASKS as u64 + 1
}
/// D4RL antmaze's goal radius (`<= 0.5`): sparse reward and, with `eval=True`, the episode's end.
const D4RL_ANT_SUCCESS_RADIUS: f64 = 0.5;

/// The family of a task: which layout of state and goal, and which scoring, its env gets.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Family {
    /// Hopper, Walker2d, HalfCheetah: state = observation, no goal.
    Locomotion,
    /// PointMaze: state = `observation`, goal = `desired_goal`, in gymnasium's coordinates.
    PointMaze,
    /// OGBench's mazes (its own envs and bodies, not gymnasium-robotics'): state = its observation,
    /// the xy position first (the point's is that alone, the ant's qpos\[..15\] ++ qvel\[..14\]),
    /// goal = the xy of `info["goal"]` of the reset; evaluated on the maze's [`OGBENCH_TASKS`]
    /// fixed tasks.
    OgbenchMaze,
    /// AntMaze: state = `achieved_goal ++ observation` (D4RL's layout), goal = `desired_goal`.
    AntMaze,
    /// FrankaKitchen with D4RL's 60-wide state and goal.
    Kitchen,
}

/// What a task's policy is conditioned on: a goal or a target return. The same serde form as
/// the checkpoints' `task.target`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Target {
    /// A goal: the first `goal_dim` entries of an observation (kitchen: all of them).
    Goal {
        /// Goal width. Checkpoints written before the registry carry 0 for kitchen, meaning
        /// "the whole observation"; the learner still reads that.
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

/// When an evaluation episode counts as a success.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SuccessRule {
    /// The xy position came within `radius` of the goal; that ends the episode.
    ReachGoal {
        /// Distance in the env's length units.
        radius: f64,
    },
    /// Every subtask was completed.
    TasksDone,
    /// The step limit was reached without termination (informational for locomotion).
    Survive,
}

/// Coordinates an ant maze's states, goals and actions are given in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Frame {
    /// Gymnasium's own: centred maze, y decreasing with the row.
    Gymnasium,
    /// D4RL's: the world mirrored in y and shifted so that cell (1, 1) is the origin (see
    /// `envs::eval_env`); actions are mirrored back before they reach the env.
    D4rl,
}

impl std::str::FromStr for Frame {
    type Err = String;

    fn from_str(s: &str) -> Result<Frame, String> {
        match s {
            "gymnasium" => Ok(Frame::Gymnasium),
            "d4rl" => Ok(Frame::D4rl),
            other => Err(format!("frame `{other}`: expected `d4rl` or `gymnasium`")),
        }
    }
}

/// An ant maze's cell, in metres (`maze_size_scaling` of Gymnasium's AntMaze and of D4RL's).
pub const ANT_MAZE_CELL: f64 = 4.0;

const U_MAZE: [&str; 5] = ["11111", "10001", "11101", "10001", "11111"];

const MEDIUM_MAZE: [&str; 8] = [
    "11111111", "10011001", "10010001", "11000111", "10010001", "10100101", "10001001", "11111111",
];

const LARGE_MAZE: [&str; 9] = [
    "111111111111",
    "100001000001",
    "101101010101",
    "100000010001",
    "101111011101",
    "100101000001",
    "110101010111",
    "100100010001",
    "111111111111",
];

/// A PointMaze map by name (`umaze`, `medium`, `large`; [`MazeCells::maze`]), with the name as
/// a `'static` string: rows from the top, `1` a wall and `0` free. Copied from
/// `gymnasium_robotics/envs/maze/maps.py` (1.4.2); the `r`/`g`/`c` markers of its diverse
/// variants are free cells too, and these maps have none. The centre of cell (row r, col c) of
/// an H x W map is `x = (c + 0.5) - W / 2`, `y = H / 2 - (r + 0.5)` (`maze_size_scaling = 1`).
pub fn maze_map(name: &str) -> Option<(&'static str, &'static [&'static str])> {
    match name {
        "umaze" => Some(("umaze", &U_MAZE)),
        "medium" => Some(("medium", &MEDIUM_MAZE)),
        "large" => Some(("large", &LARGE_MAZE)),
        _ => None,
    }
}

/// The centre of cell `[r, c]` of `map` in the map's own coordinates (cells, centred, y up):
/// `(c + 0.5 - W / 2, H / 2 - r - 0.5)`, where [`TaskSpec::xy_on_map`] places positions.
pub fn cell_centre_on_map(map: &[&str], [r, c]: [usize; 2]) -> (f64, f64) {
    let (rows, cols) = (
        map.len() as f64,
        map.first().map_or(0, |row| row.len()) as f64,
    );
    (c as f64 + 0.5 - cols / 2.0, rows / 2.0 - (r as f64 + 0.5))
}

/// Where a maze's evaluation episodes start and end (gymnasium's `reset_cell` and `goal_cell`).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct MazeCells {
    /// Map name, as `envs::Maze::by_name` knows it: `umaze`, `medium`, `large`.
    pub maze: String,
    /// `[row, col]` the agent starts in.
    pub start_cell: [usize; 2],
    /// `[row, col]` of the goal.
    pub goal_cell: [usize; 2],
}

/// One task's constants; plain data, so it travels as JSON (`python/tasks.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TaskSpec {
    /// Canonical name, one of [`KNOWN_TASKS`].
    pub name: String,
    /// State layout and scoring.
    pub family: Family,
    /// Gymnasium id.
    pub env_id: String,
    /// Keyword arguments of `gymnasium.make` (a JSON object).
    pub kwargs: serde_json::Value,
    /// Width of the state as the policy sees it (D4RL's layout, not always gymnasium's
    /// `observation`: antmaze prepends the xy, kitchen is positions plus the task goal).
    pub obs_dim: usize,
    /// A goal (with its width) or a target return.
    #[serde(alias = "conditioning")]
    pub target: Target,
    /// Number of action components.
    pub act_dim: usize,
    /// Episode length limit at evaluation (also the `T` of ARTG = R / T).
    pub max_episode_steps: usize,
    /// When an episode is a success.
    pub success: SuccessRule,
    /// Return that scores 0 (`score = 100 (R - min) / (max - min)`).
    pub ref_min: f64,
    /// Return that scores 100.
    pub ref_max: f64,
    /// How the task's datasets split into trajectories.
    pub split: SplitRule,
    /// Mazes: the evaluation's start and goal cells.
    pub maze: Option<MazeCells>,
    /// AntMaze: the frame its policies see by default (D4RL's, as the project's antmaze data are
    /// D4RL files; the farm asks for gymnasium's for Minari data).
    pub frame: Option<Frame>,
}

/// Which of a checkpoint's widths disagrees with its task.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Width {
    /// The state.
    Observation,
    /// The goal (none for reward tasks).
    Goal,
    /// The action.
    Action,
}

impl std::fmt::Display for Width {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Width::Observation => "observation width",
            Width::Goal => "goal width",
            Width::Action => "action width",
        })
    }
}

/// A checkpoint whose sizes the task's env cannot feed: serving it would fail on the first
/// request, or worse, run on misread inputs.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("checkpoint {width} {} does not match task `{task}` ({env_id} gives {})", size(.checkpoint), size(.task_has))]
pub struct TaskMismatch {
    /// Which width.
    pub width: Width,
    /// The task's name.
    pub task: String,
    /// The task's gymnasium id.
    pub env_id: String,
    /// The checkpoint's size (`None`: no goal).
    pub checkpoint: Option<usize>,
    /// The task's size.
    pub task_has: Option<usize>,
}

fn size(s: &Option<usize>) -> String {
    s.map_or_else(|| "none".to_string(), |n| n.to_string())
}

static REGISTRY: LazyLock<Vec<TaskSpec>> = LazyLock::new(registry);

impl TaskSpec {
    /// The task of a canonical name, or `None` for a name we do not know.
    pub fn by_name(name: &str) -> Option<&'static TaskSpec> {
        REGISTRY.iter().find(|t| t.name == name)
    }

    /// Every task, in [`KNOWN_TASKS`]' order.
    pub fn all() -> &'static [TaskSpec] {
        &REGISTRY
    }

    /// Goal width, `None` for reward tasks.
    pub fn goal_dim(&self) -> Option<usize> {
        match self.target {
            Target::Goal { goal_dim } => Some(goal_dim),
            Target::Reward => None,
        }
    }

    /// The map ([`maze_map`]) a maze task runs on: its evaluation cells' maze, or for OGBench's
    /// the maze its env id names (`antmaze-large-v0`: `large`). None for a task without a maze.
    pub fn maze_name(&self) -> Option<&str> {
        match self.family {
            Family::OgbenchMaze => self.env_id.split('-').nth(1),
            _ => self.maze.as_ref().map(|m| m.maze.as_str()),
        }
    }

    /// The start and goal cells of a maze task's evaluation episodes: its one pair, or
    /// OGBench's five tasks. Empty for a task without a maze.
    pub fn start_goal_cells(&self) -> Vec<StartGoal> {
        match (&self.maze, self.family) {
            (Some(m), _) => vec![(m.start_cell, m.goal_cell)],
            (None, Family::OgbenchMaze) => self
                .maze_name()
                .and_then(ogbench_task_cells)
                .map(|t| t.to_vec())
                .unwrap_or_default(),
            (None, _) => vec![],
        }
    }

    /// [`Self::start_goal_cells`] at their cells' centres on the map ([`cell_centre_on_map`]),
    /// where the figures draw them.
    pub fn start_goals_on_map(&self) -> Vec<((f64, f64), (f64, f64))> {
        let Some((_, map)) = self.maze_name().and_then(maze_map) else {
            return vec![];
        };
        (self.start_goal_cells().into_iter())
            .map(|(s, g)| (cell_centre_on_map(map, s), cell_centre_on_map(map, g)))
            .collect()
    }

    /// Where the position `xy` of this maze task lies on its map ([`Self::maze_name`]), in
    /// cells: centred and y up, the centre of cell (r, c) of an H x W map at
    /// `(c + 0.5 - W / 2, H / 2 - r - 0.5)`, what the figures draw in. `frame` is the ant
    /// maze's (None: the task's default). None for a task without a maze.
    pub fn xy_on_map(&self, xy: [f64; 2], frame: Option<Frame>) -> Option<(f64, f64)> {
        let (_, map) = maze_map(self.maze_name()?)?;
        let (rows, cols) = (map.len() as f64, map[0].len() as f64);
        // D4RL's cell (r, c) is at (4c - 4, 4r - 4), and so is OGBench's (`ij_to_xy`, its
        // `maze_unit` 4 and offsets 4 for the point and the ant alike).
        let cell_at_4c_minus_4 = || {
            Some((
                xy[0] / ANT_MAZE_CELL + 1.5 - cols / 2.0,
                rows / 2.0 - xy[1] / ANT_MAZE_CELL - 1.5,
            ))
        };
        match self.family {
            Family::PointMaze => Some((xy[0], xy[1])),
            Family::AntMaze => match frame.or(self.frame).unwrap_or(Frame::D4rl) {
                Frame::Gymnasium => Some((xy[0] / ANT_MAZE_CELL, xy[1] / ANT_MAZE_CELL)),
                Frame::D4rl => cell_at_4c_minus_4(),
            },
            Family::OgbenchMaze => cell_at_4c_minus_4(),
            _ => None,
        }
    }

    /// `100 * (ret - ref_min) / (ref_max - ref_min)`.
    pub fn normalised_score(&self, ret: f64) -> f64 {
        100.0 * (ret - self.ref_min) / (self.ref_max - self.ref_min)
    }

    /// Checks a checkpoint's widths against what this task's evaluation env gives, before the
    /// farm serves it; the error names the first width that differs and both sizes.
    pub fn check_checkpoint(
        &self,
        obs_dim: usize,
        goal_dim: Option<usize>,
        act_dim: usize,
    ) -> Result<(), TaskMismatch> {
        let checks = [
            (Width::Observation, Some(obs_dim), Some(self.obs_dim)),
            (Width::Goal, goal_dim, self.goal_dim()),
            (Width::Action, Some(act_dim), Some(self.act_dim)),
        ];
        match checks.into_iter().find(|(_, ours, theirs)| ours != theirs) {
            None => Ok(()),
            Some((width, checkpoint, task_has)) => Err(TaskMismatch {
                width,
                task: self.name.clone(),
                env_id: self.env_id.clone(),
                checkpoint,
                task_has,
            }),
        }
    }
}

/// The table itself. Each constant is written once; where gymnasium wants it in `kwargs` too
/// (the step limit), it is the same variable.
fn registry() -> Vec<TaskSpec> {
    let mut tasks = point_maze_tasks();
    tasks.extend(ogbench_maze_tasks());
    tasks.extend(ant_maze_tasks());
    tasks.push(kitchen_task());
    tasks.extend(locomotion_tasks());
    tasks
}

/// D4RL's maze cells of an evaluation: start and goal.
fn cells(maze: &str, start_cell: [usize; 2], goal_cell: [usize; 2]) -> Option<MazeCells> {
    Some(MazeCells {
        maze: maze.to_string(),
        start_cell,
        goal_cell,
    })
}

/// Gymnasium's PointMaze (D4RL's maze2d cells).
fn point_maze_tasks() -> Vec<TaskSpec> {
    let point_maze = |name: &str, env_id: &str, steps: usize, maze| TaskSpec {
        name: name.to_string(),
        family: Family::PointMaze,
        env_id: env_id.to_string(),
        kwargs: json!({ "continuing_task": false, "max_episode_steps": steps }),
        // x, y, vx, vy
        obs_dim: 4,
        target: Target::Goal { goal_dim: 2 },
        act_dim: 2,
        max_episode_steps: steps,
        success: SuccessRule::ReachGoal {
            radius: GYM_SUCCESS_RADIUS,
        },
        // The return is the success indicator (see the module docs).
        ref_min: 0.0,
        ref_max: 1.0,
        split: SplitRule::TerminalsOrTimeouts,
        maze,
        frame: None,
    };
    vec![
        // Start at the far end of the maze (umaze: the other end of the U), goal at D4RL's `G`.
        point_maze(
            "pointmaze-umaze",
            "PointMaze_UMaze-v3",
            300,
            cells("umaze", [3, 1], [1, 1]),
        ),
        point_maze(
            "pointmaze-medium",
            "PointMaze_Medium-v3",
            600,
            cells("medium", [1, 1], [6, 6]),
        ),
        point_maze(
            "pointmaze-large",
            "PointMaze_Large-v3",
            800,
            cells("large", [1, 1], [7, 9]),
        ),
    ]
}

/// OGBench's mazes in its own envs (docs/references.md §7): 1000 steps, the episode ends at the
/// goal; the start and goal cells are the env's own tasks, chosen per episode (`envs::eval_env`).
fn ogbench_maze_tasks() -> Vec<TaskSpec> {
    let ogbench_maze = |name: &str, env_id: &str, obs_dim, act_dim, radius| {
        let steps = 1000;
        TaskSpec {
            name: name.to_string(),
            family: Family::OgbenchMaze,
            env_id: env_id.to_string(),
            kwargs: json!({ "max_episode_steps": steps }),
            obs_dim,
            target: Target::Goal { goal_dim: 2 },
            act_dim,
            max_episode_steps: steps,
            success: SuccessRule::ReachGoal { radius },
            ref_min: 0.0,
            ref_max: 1.0,
            // `wt`'s reader turns OGBench's episode ends (`terminals`) into timeouts.
            split: SplitRule::TerminalsOrTimeouts,
            maze: None,
            frame: None,
        }
    };
    let point = OGBENCH_POINT_SUCCESS_RADIUS;
    let ant = OGBENCH_ANT_SUCCESS_RADIUS;
    vec![
        // The point observes its xy alone; OGBench's ant (0.1 s a step) qpos[..15] ++ qvel[..14].
        ogbench_maze(
            "ogbench-pointmaze-medium",
            "pointmaze-medium-v0",
            2,
            2,
            point,
        ),
        ogbench_maze("ogbench-pointmaze-large", "pointmaze-large-v0", 2, 2, point),
        ogbench_maze("ogbench-antmaze-medium", "antmaze-medium-v0", 29, 8, ant),
        ogbench_maze("ogbench-antmaze-large", "antmaze-large-v0", 29, 8, ant),
    ]
}

/// Gymnasium's AntMaze at D4RL's antmaze-*-v2 cells.
fn ant_maze_tasks() -> Vec<TaskSpec> {
    let ant_maze = |name: &str, env_id: &str, steps: usize, maze| TaskSpec {
        name: name.to_string(),
        family: Family::AntMaze,
        env_id: env_id.to_string(),
        kwargs: json!({ "continuing_task": false, "max_episode_steps": steps }),
        // qpos[..15] ++ qvel[..14]: D4RL's `expose_all_qpos` observation.
        obs_dim: 29,
        target: Target::Goal { goal_dim: 2 },
        act_dim: 8,
        max_episode_steps: steps,
        success: SuccessRule::ReachGoal {
            radius: D4RL_ANT_SUCCESS_RADIUS,
        },
        // D4RL's antmaze references: the return is the success indicator there too.
        ref_min: 0.0,
        ref_max: 1.0,
        split: SplitRule::TimeoutsOnly,
        maze,
        frame: Some(Frame::D4rl),
    };
    vec![
        ant_maze(
            "antmaze-umaze",
            "AntMaze_UMaze-v4",
            700,
            cells("umaze", [1, 1], [3, 1]),
        ),
        ant_maze(
            "antmaze-medium",
            "AntMaze_Medium-v4",
            1000,
            cells("medium", [1, 1], [6, 6]),
        ),
        ant_maze(
            "antmaze-large",
            "AntMaze_Large-v4",
            1000,
            cells("large", [1, 1], [7, 9]),
        ),
    ]
}

/// Gymnasium-Robotics' FrankaKitchen with `kitchen-complete`'s four tasks.
fn kitchen_task() -> TaskSpec {
    let steps = 280;
    // Robot qpos 9 ++ object qpos 21 ++ task goal 30; the goal is a whole such state.
    let width = 60;
    TaskSpec {
        name: "kitchen".to_string(),
        family: Family::Kitchen,
        env_id: "FrankaKitchen-v1".to_string(),
        // The passive checker warns that gymnasium's kitchen hands out one goal dict in every
        // observation; harmless here, as each observation is copied out at once.
        kwargs: json!({ "tasks_to_complete": KITCHEN_TASKS, "max_episode_steps": steps, "disable_env_checker": true }),
        obs_dim: width,
        target: Target::Goal { goal_dim: width },
        act_dim: 9,
        max_episode_steps: steps,
        success: SuccessRule::TasksDone,
        // The return counts completed subtasks.
        ref_min: 0.0,
        ref_max: KITCHEN_TASKS.len() as f64,
        split: SplitRule::TerminalsOrTimeouts,
        maze: None,
        frame: None,
    }
}

/// D4RL's Gym-MuJoCo tasks.
fn locomotion_tasks() -> Vec<TaskSpec> {
    // D4RL reference returns (docs/references.md §2); v4, whose dynamics are the D4RL v2 data's.
    let locomotion = |name: &str, env_id: &str, obs_dim, act_dim, ref_min, ref_max| {
        let steps = 1000;
        TaskSpec {
            name: name.to_string(),
            family: Family::Locomotion,
            env_id: env_id.to_string(),
            kwargs: json!({ "max_episode_steps": steps }),
            obs_dim,
            target: Target::Reward,
            act_dim,
            max_episode_steps: steps,
            success: SuccessRule::Survive,
            ref_min,
            ref_max,
            split: SplitRule::TerminalsOrTimeouts,
            maze: None,
            frame: None,
        }
    };
    vec![
        locomotion("hopper", "Hopper-v4", 11, 3, -20.272305, 3234.3),
        locomotion("walker2d", "Walker2d-v4", 17, 6, 1.629008, 4592.3),
        locomotion("halfcheetah", "HalfCheetah-v4", 17, 6, -280.178953, 12135.0),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn known_tasks_are_the_registry_in_order() {
        let names: Vec<&str> = TaskSpec::all().iter().map(|t| t.name.as_str()).collect();
        assert_eq!(names, KNOWN_TASKS);
        for name in KNOWN_TASKS {
            assert_eq!(TaskSpec::by_name(name).map(|t| t.name.as_str()), Some(name));
        }
        assert!(TaskSpec::by_name("antmaze-huge").is_none());
    }

    #[test]
    fn every_task_is_coherent() {
        for t in TaskSpec::all() {
            let n = &t.name;
            assert!(t.ref_max > t.ref_min, "{n}");
            assert_eq!(
                t.kwargs["max_episode_steps"], t.max_episode_steps,
                "{n}: kwargs and limit agree"
            );
            let maze = t.maze.is_some();
            match t.family {
                Family::Locomotion => assert!(
                    t.goal_dim().is_none() && !maze && t.success == SuccessRule::Survive,
                    "{n}"
                ),
                Family::PointMaze => {
                    assert!(t.goal_dim() == Some(2) && maze && t.frame.is_none(), "{n}")
                }
                // Its start and goal cells are the env's tasks, not the registry's.
                Family::OgbenchMaze => assert!(
                    t.goal_dim() == Some(2)
                        && !maze
                        && matches!(t.success, SuccessRule::ReachGoal { .. }),
                    "{n}"
                ),
                Family::AntMaze => {
                    assert!(
                        t.goal_dim() == Some(2)
                            && maze
                            && t.frame.is_some()
                            && t.split == SplitRule::TimeoutsOnly,
                        "{n}"
                    )
                }
                Family::Kitchen => assert!(
                    t.goal_dim() == Some(t.obs_dim) && t.success == SuccessRule::TasksDone,
                    "{n}"
                ),
            }
            assert_eq!(
                matches!(t.success, SuccessRule::ReachGoal { .. }),
                maze || t.family == Family::OgbenchMaze,
                "{n}"
            );
        }
    }

    #[test]
    fn pointmaze_scores_are_success_times_100() {
        let t = TaskSpec::by_name("pointmaze-large").unwrap();
        assert_eq!(
            (t.normalised_score(0.0), t.normalised_score(1.0)),
            (0.0, 100.0)
        );
        let hopper = TaskSpec::by_name("hopper").unwrap();
        assert!((hopper.normalised_score(3234.3) - 100.0).abs() < 1e-9);
    }

    #[test]
    fn check_checkpoint_names_the_width_and_both_sizes() {
        let walker = TaskSpec::by_name("walker2d").unwrap();
        assert_eq!(walker.check_checkpoint(17, None, 6), Ok(()));
        let err = walker.check_checkpoint(11, None, 3).unwrap_err();
        assert_eq!(
            err.width,
            Width::Observation,
            "the first mismatch is reported"
        );
        assert_eq!(
            err.to_string(),
            "checkpoint observation width 11 does not match task `walker2d` (Walker2d-v4 gives 17)"
        );
        let err = walker
            .check_checkpoint(17, None, 3)
            .unwrap_err()
            .to_string();
        assert_eq!(
            err,
            "checkpoint action width 3 does not match task `walker2d` (Walker2d-v4 gives 6)"
        );
        let err = walker
            .check_checkpoint(17, Some(2), 6)
            .unwrap_err()
            .to_string();
        assert_eq!(
            err,
            "checkpoint goal width 2 does not match task `walker2d` (Walker2d-v4 gives none)"
        );

        let maze = TaskSpec::by_name("pointmaze-large").unwrap();
        assert_eq!(maze.check_checkpoint(4, Some(2), 2), Ok(()));
        let err = maze.check_checkpoint(4, None, 2).unwrap_err().to_string();
        assert_eq!(err, "checkpoint goal width none does not match task `pointmaze-large` (PointMaze_Large-v3 gives 2)");
        let kitchen = TaskSpec::by_name("kitchen").unwrap();
        assert_eq!(kitchen.check_checkpoint(60, Some(60), 9), Ok(()));
        assert_eq!(
            kitchen.check_checkpoint(60, Some(30), 9).unwrap_err().width,
            Width::Goal
        );
    }

    #[test]
    fn frames_parse_by_name() {
        assert_eq!("gymnasium".parse::<Frame>(), Ok(Frame::Gymnasium));
        assert_eq!("d4rl".parse::<Frame>(), Ok(Frame::D4rl));
        assert!("mirrored"
            .parse::<Frame>()
            .unwrap_err()
            .contains("`mirrored`"));
    }

    /// `python/tasks.json` is the registry for the Python scripts; this keeps it current.
    #[test]
    fn tasks_json_is_the_registry() {
        let repo = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .parent()
            .expect("tasks sits in the workspace");
        let path = repo.join("python/tasks.json");
        let json = serde_json::to_string_pretty(TaskSpec::all()).unwrap() + "\n";
        if std::env::var_os("WT_WRITE_TASKS").is_some_and(|v| v == "1") {
            std::fs::write(&path, &json)
                .unwrap_or_else(|e| panic!("writing {}: {e}", path.display()));
        }
        let committed = std::fs::read_to_string(&path).unwrap_or_default();
        assert!(
            committed == json,
            "{} is not the registry; regenerate with WT_WRITE_TASKS=1 cargo test -p tasks tasks_json",
            path.display()
        );
        let back: Vec<TaskSpec> = serde_json::from_str(&committed).unwrap();
        assert_eq!(back, TaskSpec::all());
    }

    #[test]
    fn a_cell_centre_lies_at_the_same_place_on_the_map_in_either_ant_frame() {
        let t = TaskSpec::by_name("antmaze-large").unwrap();
        // Cell (7, 9) of the 9 x 12 large maze: Gymnasium's (4 * 9.5 - 24, 18 - 4 * 7.5),
        // D4RL's (4 * 9 - 4, 4 * 7 - 4).
        let want = Some((9.5 - 6.0, 4.5 - 7.5));
        assert_eq!(t.xy_on_map([14.0, -12.0], Some(Frame::Gymnasium)), want);
        assert_eq!(t.xy_on_map([32.0, 24.0], Some(Frame::D4rl)), want);
        let (_, large) = maze_map("large").unwrap();
        assert_eq!(
            t.xy_on_map([14.0, -12.0], Some(Frame::Gymnasium)),
            Some(cell_centre_on_map(large, [7, 9]))
        );
        let p = TaskSpec::by_name("pointmaze-large").unwrap();
        assert_eq!(p.xy_on_map([3.5, -3.0], None), Some((3.5, -3.0)));
        assert_eq!(
            TaskSpec::by_name("hopper")
                .unwrap()
                .xy_on_map([0.0, 0.0], None),
            None
        );
    }

    #[test]
    fn ogbench_tasks_start_and_end_on_free_cells_placed_where_its_ij_to_xy_puts_them() {
        for name in ["ogbench-antmaze-large", "ogbench-pointmaze-medium"] {
            let t = TaskSpec::by_name(name).unwrap();
            let (_, map) = maze_map(t.maze_name().unwrap()).unwrap();
            let tasks = t.start_goal_cells();
            assert_eq!(tasks.len(), OGBENCH_TASKS, "{name}");
            for [r, c] in tasks.iter().flat_map(|&(s, g)| [s, g]) {
                assert_eq!(
                    map[r].as_bytes()[c],
                    b'0',
                    "{name}: cell ({r}, {c}) is a wall"
                );
                // OGBench's `ij_to_xy`: (4 j - 4, 4 i - 4).
                let xy = [4.0 * c as f64 - 4.0, 4.0 * r as f64 - 4.0];
                assert_eq!(t.xy_on_map(xy, None), Some(cell_centre_on_map(map, [r, c])));
            }
        }
        let large = TaskSpec::by_name("ogbench-antmaze-large").unwrap();
        assert_eq!(large.start_goal_cells()[0], ([1, 1], [7, 10]));
        assert_eq!(
            TaskSpec::by_name("antmaze-large")
                .unwrap()
                .start_goal_cells(),
            vec![([1, 1], [7, 9])]
        );
        assert!(TaskSpec::by_name("hopper")
            .unwrap()
            .start_goal_cells()
            .is_empty());
    }
}
