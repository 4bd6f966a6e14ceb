//! Message types shared by the `wt` inference server and the actor processes, defined once here
//! so both sides agree on layout and name (no libtorch, no Python).
//!
//! ```text
//!   wt-actor (xN) --request--> wt serve  (iceoryx2 request-response, one service per run)
//!   wt-actor (xN) <-response-- wt serve
//! ```
//!
//! This crate holds the protocol version and the service naming; the `#[repr(C)]` request,
//! response and control payloads arrive with the inference server.

#![warn(missing_docs)]

/// Bumped on any change to a payload's layout or meaning; checked when an actor connects.
pub const PROTOCOL_VERSION: u32 = 1;

/// Services of one farm, named under its run id so that two farms on one machine never meet.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Service {
    /// Actions and waypoints for observations.
    Act,
    /// Farm control: start, stop, weight swaps.
    Control,
}

impl Service {
    fn leaf(self) -> &'static str {
        match self {
            Service::Act => "act",
            Service::Control => "control",
        }
    }
}

/// Error for a run id that cannot be part of a service name.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("run id `{0}` must be 1-64 characters of [A-Za-z0-9_-]")]
pub struct BadRunId(pub String);

/// `wt/<run id>/v<protocol>/<service>`; the protocol version is part of the name so that a
/// mismatched build fails to find the service instead of misreading it.
pub fn service_name(run_id: &str, service: Service) -> Result<String, BadRunId> {
    let ok = (1..=64).contains(&run_id.len()) && run_id.bytes().all(|b| b.is_ascii_alphanumeric() || b == b'-' || b == b'_');
    if !ok {
        return Err(BadRunId(run_id.to_string()));
    }
    Ok(format!("wt/{run_id}/v{PROTOCOL_VERSION}/{}", service.leaf()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_are_per_run_and_versioned() {
        let a = service_name("farm-1", Service::Act).unwrap();
        assert_eq!(a, format!("wt/farm-1/v{PROTOCOL_VERSION}/act"));
        assert_ne!(a, service_name("farm-2", Service::Act).unwrap());
        assert_ne!(a, service_name("farm-1", Service::Control).unwrap());
        assert!(service_name("a/b", Service::Act).is_err());
        assert!(service_name("", Service::Act).is_err());
    }
}
