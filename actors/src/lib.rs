//! The actor process of the farm: it runs evaluation environments (the `envs` crate) and asks
//! the farm's inference server for every action over iceoryx2. Links libpython through `envs`,
//! never libtorch.
//!
//! - [`rollout`]: one actor process's episodes against the server ([`run`], [`RolloutConfig`]),
//!   with injected faults for the farm's fault tests ([`Fault`]).
//!
//! The binary `wt-actor` wraps [`run`] in the farm's control lines.

#![warn(missing_docs)]

pub mod rollout;

pub use rollout::{run, Fault, RolloutConfig, RolloutError, RolloutReport};
