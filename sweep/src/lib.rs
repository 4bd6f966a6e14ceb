//! Seed sweeps: a spec names the cells (the product of a grid of config keys and seeds), the
//! results database records each cell's training and every evaluation episode as it ends, and
//! the report computes the paper's tables (mean ± std over seeds) and rliable's robust
//! aggregates from it. Running a cell (training, the farm) is the command line's job; this crate
//! links neither libtorch nor Python.
//!
//! - [`spec`]: [`Spec`] and its [`Cell`]s, with stable ids.
//! - [`db`]: [`Db`], the SQLite results database (WAL, unique keys).
//! - [`stats`]: mean, std, interquartile mean, stratified bootstrap intervals, performance profiles.
//! - [`report`]: [`report::write`], the sweep's report.md, CSV files and figures from its database.
//! - [`figures`]: the report's figures (PNG and SVG, plotters, no system libraries).
//! - [`SweepError`] (in [`error`]): what goes wrong, naming the file and key.

#![warn(missing_docs)]

pub mod db;
pub mod error;
pub mod figures;
pub mod report;
pub mod spec;
pub mod stats;

pub use db::{Db, Status};
pub use error::SweepError;
pub use report::{ReportOptions, ReportSummary};
pub use spec::{Cell, Spec};
