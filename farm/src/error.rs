//! The farm's errors: what went wrong, naming the key, file or process, with the tail of a
//! failed child's stderr where it explains the failure.

use std::path::PathBuf;

/// Everything that stops a farm, or its results.
#[derive(Debug, thiserror::Error)]
pub enum FarmError {
    /// `[farm]` settings the farm cannot run with, every one of them.
    #[error("{0}")]
    Config(run_config::Problems),
    /// What is to be evaluated does not fit the task (checked before any process starts).
    #[error("{0}")]
    Plan(String),
    /// `wt-server` or `wt-actor` is not where it should be.
    #[error("{path} not found (build it: cargo build --release --workspace --bins)")]
    MissingBinary {
        /// Where it was looked for.
        path: PathBuf,
    },
    /// A child process could not be started.
    #[error("starting {what}: {cause}")]
    Spawn {
        /// Which child.
        what: String,
        /// Why.
        cause: std::io::Error,
    },
    /// A child failed more often than `farm.max_restarts` allows, or cannot start at all.
    #[error("{who} failed{}: {reason}{}", restarts_text(*.restarts), stderr_text(.stderr))]
    ChildFailed {
        /// `server` or `actor N`.
        who: String,
        /// Restarts spent before giving up.
        restarts: u32,
        /// The last failure.
        reason: String,
        /// The end of its stderr.
        stderr: String,
    },
    /// Reading or writing the farm's result files.
    #[error("{}: {cause}", .path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// What the OS said.
        cause: std::io::Error,
    },
    /// Existing results that cannot be resumed.
    #[error("{}: {reason}", .path.display())]
    Resume {
        /// The file.
        path: PathBuf,
        /// Why.
        reason: String,
    },
}

fn restarts_text(n: u32) -> String {
    if n == 0 {
        String::new()
    } else {
        format!(" after {n} restart{}", if n == 1 { "" } else { "s" })
    }
}

fn stderr_text(s: &str) -> String {
    if s.trim().is_empty() {
        String::new()
    } else {
        format!("\n--- its stderr, last lines ---\n{}", s.trim_end())
    }
}

/// `.map_err(io_at(path))`.
pub(crate) fn io_at(path: &std::path::Path) -> impl Fn(std::io::Error) -> FarmError + '_ {
    move |cause| FarmError::Io {
        path: path.to_path_buf(),
        cause,
    }
}
