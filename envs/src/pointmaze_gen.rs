//! `wt data gen pointmaze`: D4RL's maze2d data generator on gymnasium-robotics' PointMaze.
//!
//! As in D4RL (docs/references.md §2), a waypoint controller follows the planner's cells through the
//! maze with Gaussian action noise, one long run split into segments: a segment aims for one goal
//! cell and its last row is marked `timeouts` ("goal reached, new goal drawn"); `terminals` stay
//! false. Two knobs make stitching datasets: the goal is drawn among cells at most
//! `max_plan_cells` planned moves away, and segments may start from fixed cells instead of
//! continuing where the last one ended.
//!
//! Randomness is ours (ChaCha8 from `seed`) plus the env's reset noise (seeded with `seed` at the
//! first reset); MuJoCo is deterministic, so the same config gives the same arrays.

use std::fmt;
use std::path::{Path, PathBuf};
use std::time::Instant;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Deserializer, Serialize, Serializer};
use serde_json::json;

use crate::env::{Obs, PyEnv};
use crate::error::{EnvError, GenError};
use crate::maze::{Cell, Maze};
use datasets::d4rl::{self, Column};

/// The env's own episode limit, set out of reach: segment boundaries are ours, and a `TimeLimit`
/// truncation would only force a reset that D4RL's one continuous run never has.
const ENV_MAX_EPISODE_STEPS: u64 = 10_000_000;
/// Controller gains, `a = clip(P * (wp - pos) + D * vel)` (D4RL `WaypointController`).
const P_GAIN: f64 = 10.0;
const D_GAIN: f64 = -1.0;
/// A waypoint counts as reached within this distance (D4RL `solve_thresh`).
const WAYPOINT_RADIUS: f64 = 0.1;
/// Intermediate waypoints move by `-U(0,1)^2 * JITTER` per axis (D4RL).
const WAYPOINT_JITTER: f64 = 0.2;
/// The goal sits within `U(-GOAL_OFFSET, GOAL_OFFSET)` per axis of its cell's centre (D4RL).
const GOAL_OFFSET: f64 = 0.1;
/// maze2d's sparse reward: 1 within this distance of the goal.
const REWARD_RADIUS: f64 = 0.5;
/// Rows between progress callbacks.
const PROGRESS_EVERY: usize = 1000;

/// The `[generate]` table of run.toml.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PointMazeGenConfig {
    /// `umaze`, `medium` or `large`.
    pub maze: String,
    /// Transitions to record.
    pub steps: usize,
    /// Seeds our generator and the env's first reset.
    pub seed: u64,
    /// Standard deviation of the Gaussian noise added to each action component (D4RL: 0.5).
    pub action_noise: f64,
    /// Where segments start. `all`: the first segment resets at a random free cell and later ones
    /// continue where the agent is (D4RL); a list: every segment resets at one of these cells.
    pub start_cells: CellSet,
    /// The cells a segment may aim for.
    pub goal_cells: CellSet,
    /// A segment's goal is at most this many planned moves from its start cell (0: no bound).
    pub max_plan_cells: usize,
    /// A segment that has not reached its goal after this many steps ends anyway (as a timeout).
    pub max_segment_steps: usize,
}

/// `"all"` free cells, or a list of `[row, col]` pairs.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum CellSet {
    /// Every free cell of the maze.
    All,
    /// These cells; signed so that a negative entry reaches validation and gets a named error.
    Cells(Vec<[i64; 2]>),
}

impl Serialize for CellSet {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self {
            CellSet::All => s.serialize_str("all"),
            CellSet::Cells(cells) => cells.serialize(s),
        }
    }
}

impl<'de> Deserialize<'de> for CellSet {
    // By hand rather than `#[serde(untagged)]`, whose error ("did not match any variant") would not
    // say what is expected.
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<CellSet, D::Error> {
        struct Visitor;
        impl<'de> serde::de::Visitor<'de> for Visitor {
            type Value = CellSet;
            fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str(r#""all" or a list of [row, col] pairs"#)
            }
            fn visit_str<E: serde::de::Error>(self, v: &str) -> Result<CellSet, E> {
                match v {
                    "all" => Ok(CellSet::All),
                    other => Err(E::invalid_value(serde::de::Unexpected::Str(other), &self)),
                }
            }
            fn visit_seq<A: serde::de::SeqAccess<'de>>(self, seq: A) -> Result<CellSet, A::Error> {
                Vec::<[i64; 2]>::deserialize(serde::de::value::SeqAccessDeserializer::new(seq))
                    .map(CellSet::Cells)
            }
        }
        d.deserialize_any(Visitor)
    }
}

/// What [`generate`] did.
#[derive(Debug, Clone, PartialEq)]
pub struct GenSummary {
    /// The file written.
    pub path: PathBuf,
    /// Rows recorded (= `steps`).
    pub transitions: usize,
    /// Segments, the unfinished last one included.
    pub segments: usize,
    /// Segments that ended by reaching their goal.
    pub goals_reached: usize,
    /// Seconds for the whole call: env start-up, stepping and writing.
    pub wall_s: f64,
    /// Env steps per second of the stepping loop alone.
    pub env_steps_per_s: f64,
}

/// The config checked against its maze.
#[derive(Debug)]
struct Resolved {
    maze: Maze,
    /// `start_cells = "all"`: segments after the first continue from the agent's cell.
    continuing: bool,
    /// Start cells with at least one goal in reach, in config order.
    starts: Vec<Cell>,
    /// `goals[i]`: the allowed goals for a segment starting in cell index `i`.
    goals: Vec<Vec<Cell>>,
}

impl Resolved {
    fn goals_from(&self, cell: Cell) -> &[Cell] {
        &self.goals[cell.row * self.maze.cols() + cell.col]
    }
}

impl PointMazeGenConfig {
    /// Checks every field; errors name the field, as `generate.start_cells[2]`.
    pub fn validate(&self) -> Result<(), GenError> {
        self.resolve().map(drop)
    }

    fn resolve(&self) -> Result<Resolved, GenError> {
        let invalid = |field: &str, reason: String| GenError::Config {
            field: format!("generate.{field}"),
            reason,
        };
        let maze = Maze::by_name(&self.maze).ok_or_else(|| {
            invalid(
                "maze",
                format!(
                    "unknown maze `{}`; known: {}",
                    self.maze,
                    Maze::NAMES.join(", ")
                ),
            )
        })?;
        if self.steps == 0 {
            return Err(invalid("steps", "must be at least 1".into()));
        }
        if !(self.action_noise.is_finite() && self.action_noise >= 0.0) {
            return Err(invalid(
                "action_noise",
                format!("must be a finite number >= 0, got {}", self.action_noise),
            ));
        }
        if self.max_segment_steps == 0 {
            return Err(invalid("max_segment_steps", "must be at least 1".into()));
        }
        let cells = |field: &str, set: &CellSet| -> Result<Vec<Cell>, GenError> {
            let CellSet::Cells(list) = set else {
                return Ok(maze.free_cells());
            };
            if list.is_empty() {
                return Err(invalid(
                    field,
                    r#"empty list; use "all" for every free cell"#.into(),
                ));
            }
            let mut out: Vec<Cell> = Vec::with_capacity(list.len());
            for (i, &[row, col]) in list.iter().enumerate() {
                let cell = match (usize::try_from(row), usize::try_from(col)) {
                    (Ok(r), Ok(c)) if r < maze.rows() && c < maze.cols() => Cell::new(r, c),
                    _ => {
                        return Err(invalid(
                            &format!("{field}[{i}]"),
                            format!(
                                "[{row}, {col}] is outside the {}x{} {} maze",
                                maze.rows(),
                                maze.cols(),
                                maze.name()
                            ),
                        ))
                    }
                };
                if !maze.is_free(cell) {
                    return Err(invalid(
                        &format!("{field}[{i}]"),
                        format!("[{row}, {col}] is a wall in the {} maze", maze.name()),
                    ));
                }
                // A repeated cell would weigh double in the uniform draw; keep the first.
                if !out.contains(&cell) {
                    out.push(cell);
                }
            }
            Ok(out)
        };
        let starts = cells("start_cells", &self.start_cells)?;
        let goal_cells = cells("goal_cells", &self.goal_cells)?;

        let in_reach = |d: usize| self.max_plan_cells == 0 || d <= self.max_plan_cells;
        let mut goals = vec![Vec::new(); maze.rows() * maze.cols()];
        for from in maze.free_cells() {
            let dist = maze.distances_from(from);
            goals[from.row * maze.cols() + from.col] = goal_cells
                .iter()
                .copied()
                .filter(|&g| g != from && dist[g.row * maze.cols() + g.col].is_some_and(in_reach))
                .collect();
        }
        let resolved = Resolved {
            continuing: self.start_cells == CellSet::All,
            starts,
            goals,
            maze,
        };
        let starts: Vec<Cell> = resolved
            .starts
            .iter()
            .copied()
            .filter(|&s| !resolved.goals_from(s).is_empty())
            .collect();
        if starts.is_empty() {
            let (field, bound) = if self.max_plan_cells > 0 {
                (
                    "max_plan_cells",
                    format!("within {} planned moves", self.max_plan_cells),
                )
            } else {
                ("goal_cells", "connected".to_string())
            };
            let reason = format!(
                "no start cell has a goal cell other than itself {bound}; widen start_cells, goal_cells or max_plan_cells"
            );
            return Err(invalid(field, reason));
        }
        Ok(Resolved { starts, ..resolved })
    }
}

/// Rows as D4RL stores them, flat and row-major.
#[derive(Debug, Default)]
struct Rows {
    observations: Vec<f32>,
    actions: Vec<f32>,
    rewards: Vec<f32>,
    terminals: Vec<bool>,
    timeouts: Vec<bool>,
    goal: Vec<f32>,
    qpos: Vec<f32>,
    qvel: Vec<f32>,
}

impl Rows {
    fn with_capacity(n: usize) -> Rows {
        Rows {
            observations: Vec::with_capacity(4 * n),
            actions: Vec::with_capacity(2 * n),
            rewards: Vec::with_capacity(n),
            terminals: Vec::with_capacity(n),
            timeouts: Vec::with_capacity(n),
            goal: Vec::with_capacity(2 * n),
            qpos: Vec::with_capacity(2 * n),
            qvel: Vec::with_capacity(2 * n),
        }
    }

    fn len(&self) -> usize {
        self.rewards.len()
    }

    fn push(&mut self, obs: [f64; 4], action: [f64; 2], reward: f64, goal: [f64; 2]) {
        let f = |v: &[f64]| v.iter().map(|&x| x as f32).collect::<Vec<_>>();
        self.observations.extend(f(&obs));
        self.actions.extend(f(&action));
        self.rewards.push(reward as f32);
        self.terminals.push(false);
        self.timeouts.push(false);
        self.goal.extend(f(&goal));
        // PointMaze's observation is exactly [qpos, qvel].
        self.qpos.extend(f(&obs[..2]));
        self.qvel.extend(f(&obs[2..]));
    }

    /// The rows as a D4RL file at `out`, with the task and generator attributes.
    fn write(&self, out: &Path, task: &str, generator: &str) -> Result<(), GenError> {
        let columns = [
            (
                "observations",
                Column::Matrix {
                    data: &self.observations,
                    width: 4,
                },
            ),
            (
                "actions",
                Column::Matrix {
                    data: &self.actions,
                    width: 2,
                },
            ),
            ("rewards", Column::Vector(&self.rewards)),
            ("terminals", Column::Flags(&self.terminals)),
            ("timeouts", Column::Flags(&self.timeouts)),
            (
                "infos/goal",
                Column::Matrix {
                    data: &self.goal,
                    width: 2,
                },
            ),
            (
                "infos/qpos",
                Column::Matrix {
                    data: &self.qpos,
                    width: 2,
                },
            ),
            (
                "infos/qvel",
                Column::Matrix {
                    data: &self.qvel,
                    width: 2,
                },
            ),
        ];
        d4rl::write(
            out,
            self.len(),
            &columns,
            &[("wt_task", task), ("wt_generator", generator)],
        )?;
        Ok(())
    }
}

/// [`generate_with_progress`] without a progress callback.
pub fn generate(cfg: &PointMazeGenConfig, out: &Path) -> Result<GenSummary, GenError> {
    generate_with_progress(cfg, out, &mut |_| {})
}

/// Generates `cfg.steps` transitions into the D4RL-layout file `out` (replaced atomically).
/// `progress` gets the number of rows recorded so far, every 1000 rows and at the end.
/// Starts the embedded Python on first use (see [`crate::env::init_python`]); prints nothing.
pub fn generate_with_progress(
    cfg: &PointMazeGenConfig,
    out: &Path,
    progress: &mut dyn FnMut(usize),
) -> Result<GenSummary, GenError> {
    let started = Instant::now();
    let plan = cfg.resolve()?;
    let maze = &plan.maze;
    let env_id = maze.env_id();
    let mut env = PyEnv::make(
        env_id,
        json!({"max_episode_steps": ENV_MAX_EPISODE_STEPS, "continuing_task": true, "reset_target": false}),
    )?;
    if (env.obs_dim(), env.act_dim()) != (4, 2) {
        return Err(EnvError::Unsupported {
            id: env_id.into(),
            reason: format!(
                "expected a 4-d observation and 2-d action, got {} and {}",
                env.obs_dim(),
                env.act_dim()
            ),
        }
        .into());
    }

    let stepping = Instant::now();
    let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed);
    let mut rows = Rows::with_capacity(cfg.steps);
    let (mut segments, mut goals_reached) = (0, 0);
    // The agent's [x, y, vx, vy]; None before the first reset.
    let mut state: Option<[f64; 4]> = None;
    while rows.len() < cfg.steps {
        // --- segment start: where from, and which goal ---
        let here = state.map(|s| maze.nearest_free_cell(s[0], s[1]));
        let (from, goal_cell, mut s) = match (here, state) {
            (Some(cell), Some(s)) if plan.continuing && !plan.goals_from(cell).is_empty() => {
                (cell, *choose(&mut rng, plan.goals_from(cell)), s)
            }
            // First segment, fixed start cells, or (with a restricted goal list) no goal in reach
            // of where the agent stands: reset at an allowed start.
            _ => {
                let start = *choose(&mut rng, &plan.starts);
                let goal = *choose(&mut rng, plan.goals_from(start));
                let seed = if state.is_none() {
                    Some(cfg.seed)
                } else {
                    None
                };
                let obs =
                    env.reset(seed, json!({"reset_cell": [start.row, start.col], "goal_cell": [goal.row, goal.col]}))?;
                (start, goal, xyv(env_id, &obs)?)
            }
        };
        let path = maze
            .plan(from, goal_cell)
            .ok_or_else(|| EnvError::Unsupported {
                id: env_id.into(),
                reason: format!("the planner found no path {from} -> {goal_cell}"),
            })?;
        let waypoints = jittered_waypoints(maze, &path[1..], &mut rng);
        let goal = waypoints[waypoints.len() - 1];
        segments += 1;

        // --- follow the waypoints ---
        let mut next_wp = 0;
        let mut reached = false;
        let mut seg_rows = 0;
        while seg_rows < cfg.max_segment_steps && rows.len() < cfg.steps && !reached {
            let action = noisy(pd_action(s, waypoints[next_wp]), cfg.action_noise, &mut rng);
            let step = env.step(&action.map(|a| a as f32))?;
            let next = xyv(env_id, &step.obs)?;
            let reward = if dist([next[0], next[1]], goal) < REWARD_RADIUS {
                1.0
            } else {
                0.0
            };
            rows.push(s, action, reward, goal);
            seg_rows += 1;
            s = next;
            while dist([s[0], s[1]], waypoints[next_wp]) < WAYPOINT_RADIUS {
                if next_wp + 1 == waypoints.len() {
                    reached = true;
                    break;
                }
                next_wp += 1;
            }
            if rows.len().is_multiple_of(PROGRESS_EVERY) {
                progress(rows.len());
            }
        }
        state = Some(s);
        // The run's unfinished tail is not marked, as in D4RL.
        if reached || seg_rows == cfg.max_segment_steps {
            if let Some(last) = rows.timeouts.last_mut() {
                *last = true;
            }
        }
        goals_reached += usize::from(reached);
    }
    progress(rows.len());
    let loop_s = stepping.elapsed().as_secs_f64();

    let n = rows.len();
    rows.write(
        out,
        &format!("pointmaze-{}", maze.name()),
        &generator_json(cfg, env_id),
    )?;

    Ok(GenSummary {
        path: out.to_path_buf(),
        transitions: n,
        segments,
        goals_reached,
        wall_s: started.elapsed().as_secs_f64(),
        env_steps_per_s: if loop_s > 0.0 { n as f64 / loop_s } else { 0.0 },
    })
}

/// The config plus what made the file, for the `wt_generator` attribute.
fn generator_json(cfg: &PointMazeGenConfig, env_id: &str) -> String {
    let mut value = serde_json::to_value(cfg).unwrap_or_else(|_| json!({}));
    if let Some(map) = value.as_object_mut() {
        map.insert("generator".into(), json!("wt data gen pointmaze"));
        map.insert("env_id".into(), json!(env_id));
        map.insert("version".into(), json!(env!("CARGO_PKG_VERSION")));
    }
    value.to_string()
}

/// Centres of `cells`; all but the last pulled by `-U(0,1)^2 * 0.2` per axis, the last (the goal)
/// offset by `U(-0.1, 0.1)` per axis, as D4RL's waypoints and new-goal draw do.
fn jittered_waypoints(maze: &Maze, cells: &[Cell], rng: &mut ChaCha8Rng) -> Vec<[f64; 2]> {
    let last = cells.len().saturating_sub(1);
    cells
        .iter()
        .enumerate()
        .map(|(i, &c)| {
            let [x, y] = maze.cell_center(c);
            if i < last {
                let mut jitter = || -rng.gen::<f64>().powi(2) * WAYPOINT_JITTER;
                [x + jitter(), y + jitter()]
            } else {
                let mut offset = || rng.gen_range(-GOAL_OFFSET..GOAL_OFFSET);
                [x + offset(), y + offset()]
            }
        })
        .collect()
}

/// `clip(P * (wp - pos) + D * vel, -1, 1)` per axis.
fn pd_action(s: [f64; 4], wp: [f64; 2]) -> [f64; 2] {
    [0, 1].map(|k| (P_GAIN * (wp[k] - s[k]) + D_GAIN * s[2 + k]).clamp(-1.0, 1.0))
}

/// `clip(a + N(0, std^2), -1, 1)` per component. Noise is drawn even at `std = 0`, so that the
/// noise level does not change the rest of the random stream.
fn noisy(a: [f64; 2], std: f64, rng: &mut ChaCha8Rng) -> [f64; 2] {
    let [z0, z1] = standard_normal_pair(rng);
    [
        (a[0] + std * z0).clamp(-1.0, 1.0),
        (a[1] + std * z1).clamp(-1.0, 1.0),
    ]
}

/// Box-Muller: two independent N(0, 1) draws (rand 0.8 has no normal distribution without rand_distr).
fn standard_normal_pair(rng: &mut ChaCha8Rng) -> [f64; 2] {
    // 1 - U[0, 1) lies in (0, 1], so the log is finite.
    let r = (-2.0 * (1.0 - rng.gen::<f64>()).ln()).sqrt();
    let theta = std::f64::consts::TAU * rng.gen::<f64>();
    [r * theta.cos(), r * theta.sin()]
}

fn choose<'a, T>(rng: &mut ChaCha8Rng, items: &'a [T]) -> &'a T {
    // Callers pass non-empty slices (resolve() keeps only starts with goals).
    &items[rng.gen_range(0..items.len())]
}

fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

fn xyv(env_id: &str, obs: &Obs) -> Result<[f64; 4], EnvError> {
    obs.observation
        .as_slice()
        .try_into()
        .map_err(|_| EnvError::Unsupported {
            id: env_id.into(),
            reason: format!(
                "observation has {} values, expected [x, y, vx, vy]",
                obs.observation.len()
            ),
        })
}
