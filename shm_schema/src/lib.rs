//! Message types shared by the `wt` inference server and the actor processes, defined once here
//! so both sides agree on layout and type name (no libtorch, no Python).
//!
//! ```text
//!   wt-actor (xN) --ActRequest---> wt serve      request-response  wt/<run>/v<P>/act
//!   wt-actor (xN) <--ActResponse-- wt serve
//!   wt-actor (xN) --notify-------> wt serve      event             wt/<run>/v<P>/server-wake
//!   wt-actor  i   <--notify------- wt serve      event, one service per actor  wt/<run>/v<P>/actor-wake-<i>
//! ```
//!
//! An actor process runs one or more environments; each environment has a *slot*, its context
//! on the server, and sends its own requests (several per actor can be in flight).
//!
//! Request-response has no wake-up of its own (reference-notes §4), so each side blocks on an
//! event listener instead of spinning. Payloads are fixed-capacity `#[repr(C)]` arrays with a
//! length, sized by the named consts below (FrankaKitchen's 60-wide goal is the largest input).
//!
//! - [`services`]: service names and iceoryx2 file prefixes derived from a run id.
//! - [`control`]: the typed JSON lines between the farm's supervisor and its children
//!   ([`ActorMessage`], [`ActorCommand`], [`ServerMessage`], [`EpisodeRecord`]).
//! - [`messages`]: [`ActRequest`], [`ActResponse`], [`Status`].
//! - [`report`]: the wire form of the timing histograms in the processes' JSON reports.
//! - [`tasks`]: [`KNOWN_TASKS`], the task names both sides know.

#![warn(missing_docs)]

pub mod control;
pub mod messages;
pub mod report;
pub mod services;
pub mod tasks;

pub use messages::{monotonic_ns, ActRequest, ActResponse, Status, MAX_ACT, MAX_OBS, MAX_TARGET, MAX_WAYPOINT, RESET};
pub use control::{ActorCommand, ActorMessage, ActorReport, EpisodeRecord, Precision, ServerMessage, ServerStats, Swap, TraceStep, WaypointMode};
pub use services::{file_prefix, ipc_error, node_config, service_name, BadRunId, IpcError, Service, FILE_PREFIX, PROTOCOL_VERSION};
pub use tasks::KNOWN_TASKS;
