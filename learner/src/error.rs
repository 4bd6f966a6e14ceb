//! Typed errors of the learner crate. Every variant names the file, key or field at fault.
//! I/O causes are part of the message (field `cause`, not `source`), so that anyhow's `{:#}`
//! does not print them twice.
// The fields of each variant are the values its message names; documenting each would repeat it.
#![allow(missing_docs)]

use std::path::PathBuf;

use datasets::DataError;

/// Errors from the run configuration.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// Values that do not parse as their sections, or are out of range: every one of them.
    #[error("{origin}: {problems}")]
    Problems {
        origin: String,
        problems: run_config::Problems,
    },
    /// The layers (defaults, preset, file, overrides) do not merge.
    #[error(transparent)]
    Layers(#[from] run_config::Error),
    /// A value is out of its allowed range or inconsistent with another.
    #[error("config key `{key}`: {reason}")]
    Invalid { key: String, reason: String },
}

/// Errors from writing or loading checkpoints.
#[derive(Debug, thiserror::Error)]
pub enum CheckpointError {
    /// The checkpoint's files could not be read or written.
    #[error("{path}: {cause}")]
    Io {
        path: PathBuf,
        cause: std::io::Error,
    },
    /// The sidecar is not valid JSON for this format version.
    #[error("{path}: bad checkpoint sidecar: {message}")]
    Sidecar { path: PathBuf, message: String },
    /// The checkpoint was written by a format version we cannot read.
    #[error("{path}: checkpoint format version {got}, this build reads version {expected}")]
    Version {
        path: PathBuf,
        got: u32,
        expected: u32,
    },
    /// A tensor's shape differs from what the sidecar's sizes imply.
    #[error("{path}: tensor `{name}` has shape {got:?}, expected {expected:?}")]
    ShapeMismatch {
        path: PathBuf,
        name: String,
        expected: Vec<i64>,
        got: Vec<i64>,
    },
    /// libtorch failed to read or write the weights.
    #[error("{path}: {message}")]
    Torch { path: PathBuf, message: String },
    /// The checkpoint's sizes do not fit its task's evaluation environment. (Not a `source`:
    /// the message already holds it, and an error chain would print it twice.)
    #[error("{path}: {mismatch}")]
    TaskMismatch {
        path: PathBuf,
        mismatch: tasks::TaskMismatch,
    },
    /// The checkpoint names a task this build does not know.
    #[error("{path}: unknown task `{task}` (known: {})", tasks::KNOWN_TASKS.join(", "))]
    UnknownTask { path: PathBuf, task: String },
}

/// Errors from training.
#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    /// Bad configuration.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// Bad dataset.
    #[error(transparent)]
    Data(#[from] DataError),
    /// Checkpoint I/O.
    #[error(transparent)]
    Checkpoint(#[from] CheckpointError),
    /// The training loss became NaN or Inf: training stops there, before any further checkpoint,
    /// since every later step would only spread the NaN through the weights.
    #[error("{model} training diverged: the loss became non-finite (NaN or Inf) at step {step}; {lr_key} = {lr:e} may be too high")]
    Diverged {
        model: String,
        step: usize,
        lr_key: &'static str,
        lr: f64,
    },
    /// [`crate::TrainOptions::stop`] ended the training after `step` of `model`; `saved`: with a
    /// resume point at that step.
    #[error("{path}: interrupted at {model} step {step}; {}", if *saved { "its resume point is saved at that step" } else { "nothing to resume from yet: the waypoint network trains again" })]
    Interrupted {
        path: PathBuf,
        model: &'static str,
        step: usize,
        saved: bool,
    },
    /// A run directory's resume point cannot be resumed with this config.
    #[error("{path}: cannot resume: {reason}")]
    Resume { path: PathBuf, reason: String },
    /// libtorch raised an error.
    #[error("libtorch: {0}")]
    Torch(tch::TchError),
    /// Writing the run directory failed.
    #[error("{path}: {cause}")]
    Io {
        path: PathBuf,
        cause: std::io::Error,
    },
}

/// A TensorBoard event file that cannot be written fails the training like `train.jsonl` would.
impl From<tb_events::Error> for TrainError {
    fn from(e: tb_events::Error) -> TrainError {
        TrainError::Io {
            path: e.path,
            cause: e.cause,
        }
    }
}

/// libtorch's message is this error's own text, so it is not also its `source()`: an error chain
/// printed whole (`{:#}`) says it once.
impl From<tch::TchError> for TrainError {
    fn from(e: tch::TchError) -> TrainError {
        TrainError::Torch(e)
    }
}
