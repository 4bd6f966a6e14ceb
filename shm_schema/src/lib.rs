//! The shared-memory protocol, defined once here (no libtorch, no Python): the messages between
//! the inference server and the actor processes, and the iceoryx2 services that carry them. The
//! supervisor's control lines are the `control` crate; the task registry is the `tasks` crate.
//!
//! ```text
//!   wt-actor (xN) --ActRequest---> wt-server      request-response  wt/<run>/v<P>/act
//!   wt-actor (xN) <--ActResponse-- wt-server
//!   wt-actor (xN) --notify-------> wt-server      event             wt/<run>/v<P>/server-wake
//!   wt-actor  i   <--notify------- wt-server      event, one service per actor  wt/<run>/v<P>/actor-wake-<i>
//! ```
//!
//! An actor process runs one or more environments; each environment has a *slot*, its context
//! on the server, and sends its own requests (several per actor can be in flight).
//!
//! Request-response has no wake-up of its own (a request-response port only polls), so each side blocks on an
//! event listener instead of spinning. Payloads are fixed-capacity `#[repr(C)]` arrays with a
//! length, sized by the named consts below (FrankaKitchen's 60-wide goal is the largest input).
//!
//! - [`services`]: service names and iceoryx2 file prefixes derived from a run id.
//! - [`messages`]: [`ActRequest`], [`ActResponse`], [`Status`].

#![warn(missing_docs)]

pub mod messages;
pub mod services;

pub use messages::{
    monotonic_ns, ActRequest, ActResponse, Status, MAX_ACT, MAX_OBS, MAX_TARGET, MAX_WAYPOINT,
    RESET,
};
pub use services::{
    file_prefix, ipc_error, loop_of, node_config, service_name, BadRunId, IpcError, Service,
    FILE_PREFIX, PROTOCOL_VERSION,
};
