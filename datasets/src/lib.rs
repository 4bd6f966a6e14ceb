//! Offline datasets, read and written in one place: D4RL HDF5 files, local Minari directories and
//! OGBench `.npz` files, read into one flat [`Dataset`], validated, split into trajectories and
//! given their reward-to-go targets; and D4RL files written atomically. No libtorch, no Python.
//!
//! - [`dataset`]: [`Dataset`], opened by path with the reader its layout needs ([`Format`]).
//! - [`d4rl`]: the flat D4RL layouts (locomotion, antmaze, maze2d, kitchen): read, and
//!   [`d4rl::write`] for the generators.
//! - [`minari`]: Minari 0.5 `main_data.hdf5` + `metadata.json` directories.
//! - [`ogbench`]: OGBench's `.npz` files (episode ends become timeouts; no rewards).
//! - [`npz`]: the `.npz` arrays OGBench's files hold.
//! - [`task`]: a dataset's task as checkpoints record it ([`Task`]): conditioning, split rule,
//!   reference scores, episode limit, from the registry (`tasks::TaskSpec`).
//! - [`trajectories`]: splitting rules, returns, ARTG/CRTG targets.
//! - [`inspect`]: the `wt data inspect` report.
//! - [`error`]: [`DataError`] (reading) and [`WriteError`] (writing).

#![warn(missing_docs)]

pub mod d4rl;
pub mod dataset;
pub mod error;
mod hdf5_io;
pub mod inspect;
pub mod minari;
pub mod npz;
pub mod ogbench;
pub mod task;
pub mod trajectories;

pub use dataset::{Dataset, Format};
pub use error::{DataError, WriteError};
pub use task::{Task, TaskChoice};
pub use trajectories::{RewardTargets, Trajectories};
