//! The eval farm as a library: one inference server (`wt-server`) and N actor processes
//! (`wt-actor`) exchanging observations and actions over iceoryx2 shared memory, supervised so
//! that a crash or a hang costs the episodes in flight and nothing else. `wt eval`, the tests and
//! sweeps all run it through [`Farm::start`], and get each episode as it ends.
//!
//! ```text
//!   Farm::start ──> supervisor thread ──spawn──> wt-server      (libtorch, no Python)
//!        │               │  select! over        wt-actor x N   (Python + MuJoCo, no libtorch)
//!        │               │  children's lines,   control: `control` lines on stdio
//!        ▼               │  a 100 ms tick       data: iceoryx2 request-response + events
//!   FarmHandle::events <─┘  (deadlines, stop)
//! ```
//!
//! - [`config`]: `[farm]` ([`FarmConfig`]) and its checks.
//! - [`supervisor`]: [`Farm`], [`FarmHandle`], [`EvalPlan`], [`FarmEvent`], [`FarmOutcome`]:
//!   the processes: starting, watching and stopping them.
//! - `state` (private): what the supervisor decides, without processes: the barrier, each
//!   actor's seeds, rounds, restarts, heartbeats and deadlines.
//! - [`results`]: [`EpisodeLog`] (fsynced `episodes.jsonl`, resumable) and [`Manifest`].
//! - [`summary`]: [`Summary`], the table and `summary.json`.
//! - [`cpus`]: CPU placement, with server CPUs claimed across farms.
//! - [`shm`]: the farms' iceoryx2 files: run ids, and removing what dead farms left.
//! - [`FarmError`] (in [`error`]): what stops a farm, naming the key, file or child.
//!
//! This crate links neither libtorch nor Python; the caller reads the checkpoint and hands the
//! farm an [`EvalPlan`].

#![warn(missing_docs)]

mod child;
pub mod config;
pub mod cpus;
pub mod error;
pub mod results;
pub mod shm;
mod state;
pub mod summary;
pub mod supervisor;

pub use child::Role;
pub use config::{Batching, FarmConfig, Placement, ServeLoops};
pub use error::FarmError;
pub use results::{EpisodeLog, Manifest};
pub use summary::Summary;
pub use supervisor::{
    Binaries, Checkpoints, EvalPlan, Farm, FarmEvent, FarmHandle, FarmOutcome, Restarts, Round,
};
