//! Typed errors of the datasets crate. Every variant names the file, key or field at fault.
//! I/O causes are part of the message (field `cause`, not `source`), so that anyhow's `{:#}`
//! does not print them twice.
// The fields of each variant are the values its message names; documenting each would repeat it.
#![allow(missing_docs)]

use std::path::PathBuf;

/// Errors from reading and validating offline datasets.
#[derive(Debug, thiserror::Error)]
pub enum DataError {
    /// The path does not exist.
    #[error("{path}: no such file or directory")]
    NotFound { path: PathBuf },
    /// HDF5 could not open or read the file (truncated, not HDF5, unreadable).
    #[error("{path}: cannot read HDF5{}: {message}", key.as_ref().map(|k| format!(" key `{k}`")).unwrap_or_default())]
    Hdf5 {
        path: PathBuf,
        key: Option<String>,
        message: String,
    },
    /// An `.npz` archive could not be opened or one of its arrays read.
    #[error("{path}: cannot read .npz{}: {message}", key.as_ref().map(|k| format!(" array `{k}`")).unwrap_or_default())]
    Npz {
        path: PathBuf,
        key: Option<String>,
        message: String,
    },
    /// A required key is absent.
    #[error("{path}: missing key `{key}` ({expected})")]
    MissingKey {
        path: PathBuf,
        key: String,
        expected: String,
    },
    /// A key has the wrong shape.
    #[error("{path}: key `{key}` has shape {got:?}, expected {expected}")]
    Shape {
        path: PathBuf,
        key: String,
        got: Vec<usize>,
        expected: String,
    },
    /// A key has a dtype we cannot use.
    #[error("{path}: key `{key}` has dtype {got}, expected {expected}")]
    Dtype {
        path: PathBuf,
        key: String,
        got: String,
        expected: String,
    },
    /// A key holds NaN or infinite values.
    #[error("{path}: key `{key}` holds a non-finite value (NaN or Inf) at row {row}")]
    NonFinite {
        path: PathBuf,
        key: String,
        row: usize,
    },
    /// The dataset holds no transitions.
    #[error("{path}: the dataset is empty (key `{key}` has 0 rows)")]
    Empty { path: PathBuf, key: String },
    /// No end flag: no trajectory is complete.
    #[error("{path}: no complete trajectory: no row of {flags} is set among {rows} transitions")]
    NoCompleteTrajectory {
        path: PathBuf,
        flags: String,
        rows: usize,
    },
    /// A Minari directory whose contents we do not recognise.
    #[error("{path}: unknown Minari layout: {reason}")]
    MinariLayout { path: PathBuf, reason: String },
    /// The task of the dataset could not be told, or is not one we know.
    #[error("{path}: {reason}")]
    Task { path: PathBuf, reason: String },
    /// A file attribute has a value we do not know.
    #[error("{path}: attribute `{key}`: {reason}")]
    Attribute {
        path: PathBuf,
        key: String,
        reason: String,
    },
    /// Reading a file failed at the OS level.
    #[error("{path}: {cause}")]
    Io {
        path: PathBuf,
        cause: std::io::Error,
    },
}

/// Errors from writing a dataset file.
#[derive(Debug, thiserror::Error)]
pub enum WriteError {
    /// HDF5 could not write the output file.
    #[error("{path}: cannot write HDF5: {message}")]
    Hdf5 { path: PathBuf, message: String },
    /// A file-system operation on the output failed.
    #[error("{path}: {cause}")]
    Io {
        path: PathBuf,
        cause: std::io::Error,
    },
}
