//! The learner side of `wt`: the waypoint networks, the Waypoint Transformer policy, training on
//! offline datasets (the `datasets` crate) and checkpoints. Links libtorch (tch); the actor processes never do. Serving
//! a trained policy (the inference engine, `wt-server`) is the `serve` crate's.
//!
//! - [`config`]: `run.toml` and its presets, as typed sections.
//! - [`conditioning`]: what fills a token's target and waypoint slots per variant; Algorithm 2.
//! - [`model`]: [`WaypointNet`] and [`Policy`].
//! - [`sampler`]: hindsight windows and waypoint-network samples from whole trajectories.
//! - [`runtime`]: the device (CUDA loaded at run time where a driver is) and libtorch's threads.
//! - [`train`]: waypoint network, then policy; `train.jsonl`; the final checkpoint.
//! - [`optim`]: Adam with its state in plain tensors, so that a training can resume.
//! - [`resume`]: a training's resume point, `<run>/resume/`.
//! - [`checkpoint`]: safetensors + sidecar, written atomically, loaded with checks.
//! - [`error`]: the typed errors of this crate.

#![warn(missing_docs)]

pub mod checkpoint;
pub mod conditioning;
pub mod config;
pub mod error;
pub mod model;
pub mod optim;
pub mod resume;
pub mod runtime;
pub mod sampler;
pub mod train;

pub use checkpoint::{Checkpoint, Sidecar};
pub use config::{ConfigSource, RunConfig};
pub use error::{CheckpointError, ConfigError, TrainError};
pub use model::{Policy, WaypointNet};
pub use train::{train, train_with, TrainOptions, TrainSummary};
