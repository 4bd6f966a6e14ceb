//! The environments of `wt`: Gymnasium + MuJoCo through an embedded Python, the maze maps and
//! planner, and the PointMaze data generator. The actor process (`actors`) and `wt eval` step
//! them; never links libtorch (the learner crate does).
//!
//! - [`venv`]: finding the Python venv (`WT_VENV`, else the one baked in at build time).
//! - [`env`]: the one pyo3 boundary: [`init_python`] and [`PyEnv`] with plain [`Obs`] / [`Step`];
//!   stepped by Gymnasium's `env.step`, or by `mj_step` from Rust with Gymnasium's rules
//!   (`EnvBackend::Mujoco`, the private `env::mujoco`).
//! - [`eval_env`]: the paper's evaluation environments per task ([`EvalSpec`], [`EvalEnv`]), with
//!   D4RL's state and goal layouts and normalised scores: one private module per task family
//!   (locomotion, gymnasium-robotics mazes, OGBench's maze, kitchen) behind one trait; the
//!   per-task constants are the registry's (`tasks::TaskSpec`).
//! - [`maze`]: the PointMaze maps, cell geometry and D4RL's Q-iteration planner.
//! - [`pointmaze_gen`]: the D4RL maze2d generator behind `wt data gen pointmaze` (`[generate]`).
//! - [`error`]: the typed errors of this crate.
//!
//! The interpreter is set up on first use by every entry point; calling [`init_python`] first
//! only moves a missing-venv error earlier.

#![warn(missing_docs)]

pub mod env;
pub mod error;
pub mod eval_env;
pub mod maze;
pub mod pointmaze_gen;
pub mod venv;

pub use env::{init_python, Obs, PyEnv, Step};
pub use error::{EnvError, GenError};
pub use eval_env::{EpisodeStats, EvalEnv, EvalObs, EvalSpec, EvalStep, TaskKind};
pub use maze::{Cell, Maze};
pub use pointmaze_gen::{
    generate, generate_with_progress, CellSet, GenSummary, PointMazeGenConfig,
};
pub use venv::Venv;
