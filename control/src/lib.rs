//! What the farm's supervisor and its children say to each other outside shared memory: one
//! JSON line per message over the children's stdin and stdout (observations and actions go over
//! iceoryx2, in `shm_schema`).
//!
//! - [`lines`]: the messages ([`ActorMessage`], [`ActorCommand`], [`ServerMessage`],
//!   [`ServerCommand`], [`EpisodeRecord`]) and how a line becomes one ([`from_line`], [`to_line`]).
//! - [`choices`]: the settings the messages and config keys name: [`Precision`] and
//!   [`PrecisionChoice`] (with `auto` resolved against the machine), [`WaypointMode`],
//!   [`BatchShape`], [`EnvBackend`].
//! - [`histogram`]: the wire form of the timing histograms in the messages.

#![warn(missing_docs)]

pub mod choices;
pub mod histogram;
pub mod lines;

pub use choices::{
    BadChoice, BatchShape, EnvBackend, Precision, PrecisionChoice, PrecisionDecision, WaypointMode,
    EMULATED_BF16_SLOWDOWN,
};
pub use lines::{
    from_line, split, to_line, ActorCommand, ActorMessage, ActorReport, ActorTimes, EpisodeRecord,
    ServerCommand, ServerMessage, ServerStats, Swap, TraceStep,
};
