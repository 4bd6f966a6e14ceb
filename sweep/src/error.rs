//! The sweep's errors, naming the file and key.

use std::path::PathBuf;

/// What stops a sweep's bookkeeping.
#[derive(Debug, thiserror::Error)]
pub enum SweepError {
    /// A bad spec.
    #[error("{}: {}{reason}", .path.display(), if .key.is_empty() { String::new() } else { format!("{}: ", .key) })]
    Spec {
        /// The spec file.
        path: PathBuf,
        /// The key, empty where TOML itself failed.
        key: String,
        /// What is wrong.
        reason: String,
    },
    /// A file could not be read or written.
    #[error("{}: {cause}", .path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// What the OS said.
        cause: std::io::Error,
    },
    /// SQLite failed.
    #[error("{}: {message}", .path.display())]
    Db {
        /// The database.
        path: PathBuf,
        /// SQLite's message.
        message: String,
    },
    /// A figure could not be drawn, or its font read.
    #[error("{}: {reason}", .path.display())]
    Figure {
        /// The figure, or the font file.
        path: PathBuf,
        /// What went wrong.
        reason: String,
    },
}
