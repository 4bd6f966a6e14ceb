//! Service names: `wt/<run id>/v<protocol>/<service>`, so that two farms on one machine never
//! meet and a build of another protocol fails to find the service instead of misreading it.

/// Bumped on any change to a payload's layout or meaning, or to the services.
pub const PROTOCOL_VERSION: u32 = 3;

/// The services of one farm.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Service {
    /// Request-response: actions and waypoints for observations, answered by the server's serve
    /// loop `w` ([`loop_of`] says which loop serves an actor).
    Act(u32),
    /// Event: actors wake serve loop `w` after sending it a request.
    ServerWake(u32),
    /// Event: the server wakes actor process `i` after a batch that answered any of its
    /// environments (one service per actor, so a wake-up reaches exactly the actor it is for).
    ActorWake(u32),
}

impl Service {
    fn leaf(self) -> String {
        match self {
            Service::Act(w) => format!("act-{w}"),
            Service::ServerWake(w) => format!("server-wake-{w}"),
            Service::ActorWake(i) => format!("actor-wake-{i}"),
        }
    }
}

/// The serve loop (of `loops`) that answers actor `actor`: both sides of the farm derive it
/// from here, so an actor always opens the services of the loop that owns its slots.
pub fn loop_of(actor: usize, loops: usize) -> usize {
    actor % loops.max(1)
}

/// An iceoryx2 operation that failed: what was being done, and iceoryx2's error. Both sides of
/// the farm report their IPC failures through it.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("iceoryx2 {what}: {message}")]
pub struct IpcError {
    /// What was being done.
    pub what: String,
    /// iceoryx2's error, as its Debug text.
    pub message: String,
}

/// `.map_err(ipc_error("opening the act service"))`.
pub fn ipc_error<E: std::fmt::Debug>(what: &str) -> impl Fn(E) -> IpcError + '_ {
    move |e| IpcError {
        what: what.to_string(),
        message: format!("{e:?}"),
    }
}

/// A run id that cannot be part of a service name.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("run id `{0}` must be 1-64 characters of [A-Za-z0-9_-]")]
pub struct BadRunId(pub String);

/// Prefix of every file iceoryx2 creates for the farm `run_id` (shared memory under `/dev/shm`,
/// service and node records under its root path): a farm can then find and remove what a
/// SIGKILLed predecessor left behind, and what it leaves itself, without touching other farms'.
pub fn file_prefix(run_id: &str) -> String {
    format!("{FILE_PREFIX}{run_id}_")
}

/// What every farm's file prefix starts with.
pub const FILE_PREFIX: &str = "wt_";

/// The iceoryx2 configuration of every node of the farm `run_id`: the global one with the
/// farm's file prefix.
pub fn node_config(run_id: &str) -> Result<iceoryx2::config::Config, BadRunId> {
    use iceoryx2::prelude::{FileName, SemanticString};
    // Checked first: a valid run id makes a valid file name.
    service_name(run_id, Service::Act(0))?;
    let mut config = iceoryx2::config::Config::global_config().clone();
    config.global.prefix =
        FileName::new(file_prefix(run_id).as_bytes()).map_err(|_| BadRunId(run_id.to_string()))?;
    Ok(config)
}

/// The name of `service` for the farm `run_id`.
pub fn service_name(run_id: &str, service: Service) -> Result<String, BadRunId> {
    let ok = (1..=64).contains(&run_id.len())
        && run_id
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || b == b'-' || b == b'_');
    if !ok {
        return Err(BadRunId(run_id.to_string()));
    }
    Ok(format!(
        "wt/{run_id}/v{PROTOCOL_VERSION}/{}",
        service.leaf()
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_are_per_run_and_versioned() {
        let a = service_name("farm-1", Service::Act(0)).unwrap();
        assert_eq!(a, format!("wt/farm-1/v{PROTOCOL_VERSION}/act-0"));
        assert_ne!(a, service_name("farm-2", Service::Act(0)).unwrap());
        assert_ne!(a, service_name("farm-1", Service::Act(1)).unwrap());
        assert_ne!(a, service_name("farm-1", Service::ServerWake(0)).unwrap());
        assert_ne!(
            service_name("farm-1", Service::ActorWake(0)).unwrap(),
            service_name("farm-1", Service::ActorWake(1)).unwrap()
        );
        assert!(service_name("a/b", Service::Act(0)).is_err());
        assert!(service_name("", Service::Act(0)).is_err());
    }

    #[test]
    fn actors_spread_over_the_serve_loops_in_turn() {
        let loops: Vec<usize> = (0..5).map(|a| loop_of(a, 2)).collect();
        assert_eq!(loops, [0, 1, 0, 1, 0]);
        assert!((0..5).all(|a| loop_of(a, 1) == 0));
    }
}
