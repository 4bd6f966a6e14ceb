//! The request and response payloads. Fixed capacities keep them plain old data (no heap, no
//! `Drop`), as iceoryx2's zero-copy payloads must be; `*_len` says how much of each array is used.

use iceoryx2::prelude::ZeroCopySend;

/// Nanoseconds of `CLOCK_MONOTONIC`: one clock for every process on the machine, so a time
/// stamped by the actor and one stamped by the server can be subtracted.
pub fn monotonic_ns() -> u64 {
    // SAFETY: clock_gettime writes only the timespec handed to it.
    let mut t: libc::timespec = unsafe { std::mem::zeroed() };
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut t) };
    t.tv_sec as u64 * 1_000_000_000 + t.tv_nsec as u64
}

/// Largest observation (FrankaKitchen: 59; D4RL kitchen: 60).
pub const MAX_OBS: usize = 64;
/// Largest target omega (kitchen goals are whole observations).
pub const MAX_TARGET: usize = 64;
/// Largest action (kitchen: 9).
pub const MAX_ACT: usize = 16;
/// Largest waypoint (kitchen: the whole observation).
pub const MAX_WAYPOINT: usize = 64;
/// `ActRequest::flags`: this is the first step of an episode.
pub const RESET: u32 = 1;

/// One environment's observation and target. An actor process runs one or more environments;
/// each has a slot, its context on the server.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("wt::ActRequest")]
#[repr(C)]
pub struct ActRequest {
    /// The sender's `PROTOCOL_VERSION`, checked by the server on every request.
    pub protocol: u32,
    /// The environment's slot (its context on the server), 0..slots.
    pub slot: u32,
    /// Per-slot request counter, echoed in the response.
    pub seq: u64,
    /// The actor process that sent it: the server wakes that actor's event once per batch.
    pub actor: u32,
    /// Bit set of `RESET`.
    pub flags: u32,
    /// Used entries of `obs`.
    pub obs_len: u32,
    /// Used entries of `target`.
    pub target_len: u32,
    /// [`monotonic_ns`] when the actor sent it.
    pub sent_ns: u64,
    /// The observation.
    pub obs: [f32; MAX_OBS],
    /// omega.
    pub target: [f32; MAX_TARGET],
}

/// What a response says about its request.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum Status {
    /// `action` and `waypoint` hold the answer.
    Ok = 0,
    /// An input had the wrong length for the served checkpoint.
    BadLength = 1,
    /// An input held NaN or Inf.
    NonFinite = 2,
    /// The slot is out of range.
    UnknownSlot = 3,
    /// The request's protocol version differs from the server's.
    ProtocolMismatch = 4,
    /// The slot sent two requests in one batch.
    Duplicate = 5,
    /// The actor process index is out of range.
    UnknownActor = 6,
}

impl Status {
    /// The status of a raw `ActResponse::status`, None for a value no build defines.
    pub fn from_u32(v: u32) -> Option<Status> {
        use Status::*;
        [
            Ok,
            BadLength,
            NonFinite,
            UnknownSlot,
            ProtocolMismatch,
            Duplicate,
            UnknownActor,
        ]
        .into_iter()
        .find(|s| *s as u32 == v)
    }
}

/// The server's answer.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("wt::ActResponse")]
#[repr(C)]
pub struct ActResponse {
    /// A `Status` as u32.
    pub status: u32,
    /// Used entries of `action`.
    pub action_len: u32,
    /// The request's `seq`.
    pub seq: u64,
    /// Version of the weights that computed this answer.
    pub model_version: u64,
    /// Requests in the batch that carried this one.
    pub batch_size: u32,
    /// Used entries of `waypoint`.
    pub waypoint_len: u32,
    /// Microseconds from the server seeing the request to the batch's forward pass starting.
    pub queue_us: u32,
    /// Microseconds of the batch's forward passes (waypoint network and policy).
    pub compute_us: u32,
    /// [`monotonic_ns`] when the server sent it: with the request's `sent_ns`, how long the
    /// answer took to exist, apart from how long the actor took to pick it up.
    pub answered_ns: u64,
    /// The action (the policy's Gaussian mean).
    pub action: [f32; MAX_ACT],
    /// The newest state's waypoint.
    pub waypoint: [f32; MAX_WAYPOINT],
}

impl ActRequest {
    /// A request with `obs` and `target` copied in; None if either exceeds its capacity.
    pub fn new(
        slot: u32,
        actor: u32,
        seq: u64,
        reset: bool,
        obs: &[f32],
        target: &[f32],
    ) -> Option<ActRequest> {
        if obs.len() > MAX_OBS || target.len() > MAX_TARGET {
            return None;
        }
        let mut r = ActRequest {
            protocol: crate::PROTOCOL_VERSION,
            slot,
            seq,
            actor,
            flags: if reset { RESET } else { 0 },
            obs_len: obs.len() as u32,
            target_len: target.len() as u32,
            sent_ns: monotonic_ns(),
            obs: [0.0; MAX_OBS],
            target: [0.0; MAX_TARGET],
        };
        r.obs[..obs.len()].copy_from_slice(obs);
        r.target[..target.len()].copy_from_slice(target);
        Some(r)
    }

    /// The used part of `obs`, clamped to the capacity so a corrupt length cannot overrun.
    pub fn obs(&self) -> &[f32] {
        &self.obs[..(self.obs_len as usize).min(MAX_OBS)]
    }

    /// The used part of `target`.
    pub fn target(&self) -> &[f32] {
        &self.target[..(self.target_len as usize).min(MAX_TARGET)]
    }
}

impl ActResponse {
    /// An empty response with `status` for request `seq`.
    pub fn status(status: Status, seq: u64, model_version: u64) -> ActResponse {
        ActResponse {
            status: status as u32,
            action_len: 0,
            seq,
            model_version,
            batch_size: 0,
            waypoint_len: 0,
            queue_us: 0,
            compute_us: 0,
            answered_ns: 0,
            action: [0.0; MAX_ACT],
            waypoint: [0.0; MAX_WAYPOINT],
        }
    }

    /// The used part of `action`.
    pub fn action(&self) -> &[f32] {
        &self.action[..(self.action_len as usize).min(MAX_ACT)]
    }

    /// The used part of `waypoint`.
    pub fn waypoint(&self) -> &[f32] {
        &self.waypoint[..(self.waypoint_len as usize).min(MAX_WAYPOINT)]
    }
}

#[cfg(test)]
mod registry_fits {
    use super::{MAX_ACT, MAX_OBS, MAX_TARGET};
    use tasks::TaskSpec;

    #[test]
    fn every_registry_task_fits_the_messages() {
        assert!(!TaskSpec::all().is_empty());
        for t in TaskSpec::all() {
            let n = &t.name;
            assert!(t.obs_dim <= MAX_OBS && t.act_dim <= MAX_ACT, "{n}");
            assert!(t.goal_dim().unwrap_or(2) <= MAX_TARGET, "{n}");
        }
    }
}
