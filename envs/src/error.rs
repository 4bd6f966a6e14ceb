//! Typed errors of the actors crate. Every variant names the venv, module, env id, field or file at
//! fault, so the CLI only has to add what it was doing.
// The fields of each variant are the values its message names; documenting each would repeat it.
#![allow(missing_docs)]

use std::path::PathBuf;

/// Errors from the embedded Python interpreter and the Gymnasium environments behind it.
///
/// `Clone` so that the outcome of the one-time interpreter set-up can be handed to every caller.
#[derive(Debug, Clone, thiserror::Error)]
pub enum EnvError {
    /// Neither `WT_VENV` at run time nor the venv baked in at build time is known.
    #[error(
        "no Python venv configured: WT_VENV is unset and this binary was built without it; \
         run scripts/main.sh (it creates the venv) or set WT_VENV to the venv's directory"
    )]
    VenvUnset,
    /// The venv directory, or its site-packages, does not exist.
    #[error(
        "Python venv {path} is missing ({reason}); run scripts/main.sh to create it, \
         or set WT_VENV to an existing venv"
    )]
    VenvMissing { path: PathBuf, reason: String },
    /// The embedded interpreter and the venv are different Python versions, so the venv's compiled
    /// packages (numpy, mujoco) would not load.
    #[error(
        "the embedded Python is {embedded} but venv {venv} was made with Python {venv_version}; \
         rebuild wt against this venv (scripts/main.sh) or point WT_VENV at a {embedded} venv"
    )]
    VersionMismatch {
        venv: PathBuf,
        venv_version: String,
        embedded: String,
    },
    /// A Python module could not be imported from the venv.
    #[error("cannot import Python module `{module}` from venv {venv}: {message}")]
    Import {
        module: String,
        venv: PathBuf,
        message: String,
    },
    /// `gymnasium.make` does not know the environment id.
    #[error("unknown Gymnasium environment `{id}`{}", suggestion(.close))]
    UnknownEnv { id: String, close: Vec<String> },
    /// A Python call raised; `context` says which call, `message` is the exception without traceback.
    #[error("{context}: {message}")]
    Python { context: String, message: String },
    /// The environment's spaces or returned values are not what this wrapper handles.
    #[error("environment `{id}`: {reason}")]
    Unsupported { id: String, reason: String },
    /// An action of the wrong length was passed to `step`.
    #[error("environment `{id}`: action has {got} components, the action space has {expected}")]
    ActionLength {
        id: String,
        expected: usize,
        got: usize,
    },
    /// An action component is NaN or infinite (clipping would pass NaN on to the simulator).
    #[error("environment `{id}`: action component {index} is {value}, not a finite number")]
    NonFiniteAction {
        id: String,
        index: usize,
        value: f32,
    },
    /// `step` with no episode running: before the first reset, or after a step returned `done`.
    #[error("environment `{id}`: no episode is running (none started, or the last one is done); call reset first")]
    NoEpisode { id: String },
    /// An evaluation task name that `EvalSpec::for_task` does not know.
    #[error("unknown evaluation task `{task}`; known tasks: {}", .known.join(", "))]
    UnknownTask { task: String, known: Vec<String> },
    /// An evaluation spec that is inconsistent in itself or with its environment.
    #[error("evaluation spec for task `{task}`: {reason}")]
    InvalidSpec { task: String, reason: String },
}

fn suggestion(close: &[String]) -> String {
    if close.is_empty() {
        String::new()
    } else {
        format!(" (did you mean {}?)", close.join(", "))
    }
}

/// Errors from the offline data generator.
#[derive(Debug, thiserror::Error)]
pub enum GenError {
    /// A `[generate]` field is out of range or inconsistent; `field` is its dotted path, such as
    /// `generate.start_cells[2]`.
    #[error("config key `{field}`: {reason}")]
    Config { field: String, reason: String },
    /// The environment failed while generating.
    #[error(transparent)]
    Env(#[from] EnvError),
    /// The output file could not be written.
    #[error(transparent)]
    Write(#[from] datasets::WriteError),
}
