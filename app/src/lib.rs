//! The pipelines behind the `wt` commands. The command line maps its arguments to one call here;
//! everything a command does (the files it writes, what it prints, how it resumes) lives in
//! these modules, where the tests and other front ends can call it too.
//!
//! This crate is the binary's edge, split off so that it reads as a library: its errors are
//! `anyhow` reports for the person at the terminal, with the typed errors of the crates below
//! (`learner`, `farm`, `datasets`, `sweep`) as their causes, and [`Interrupted`] the one error a
//! caller acts on (exit code 130).

pub mod bench;
pub mod config;
pub mod data;
pub mod eval;
pub mod main_job;
pub mod python;
pub mod report;
mod run_dir;
pub mod sweeps;
pub mod train;

pub use config::{ConfigRequest, Resolved};
pub use eval::Interrupted;
pub use run_dir::new_run_dir;
