//! One actor process's work: run episodes of one evaluation environment, asking the farm's
//! inference server for every action over iceoryx2, and time each round trip.
//!
//! Waiting for an answer spins for `spin` (a wake-up across cores costs about 45 us on this VM:
//! reference-notes §5), then blocks on this actor's own wake-up event, so an actor whose server
//! is busy uses no CPU.

use std::time::{Duration, Instant};

use hdrhistogram::Histogram;
use iceoryx2::port::listener::ListenerWaitError;
use iceoryx2::prelude::*;
use serde::Serialize;
use shm_schema::{ipc_error as ipc, service_name, ActRequest, ActResponse, Service, Status};

use crate::eval_env::{EvalEnv, EvalSpec};
use crate::error::EnvError;

/// What one actor runs.
#[derive(Debug, Clone)]
pub struct RolloutConfig {
    /// The farm's run id (service names derive from it).
    pub run_id: String,
    /// This actor's slot.
    pub actor: u32,
    /// Task name (`learner::task::KNOWN_TASKS`).
    pub task: String,
    /// Episodes to run.
    pub episodes: usize,
    /// Episode `e` resets with seed `seed + e`.
    pub seed: u64,
    /// Reward tasks: the initial omega ([ARTG, CRTG], or the single entry of a baseline).
    pub omega: Vec<f32>,
    /// Reward tasks: C; the last entry of omega drops by reward / C each step when
    /// `decrement_crtg` is set (the reference's evaluation, WT and DT style alike).
    pub crtg_divisor: f32,
    /// See `crtg_divisor`.
    pub decrement_crtg: bool,
    /// How long to spin on the response before blocking.
    pub spin: Duration,
    /// How long to wait for an answer before declaring the server gone.
    pub response_timeout: Duration,
}

/// Errors that stop an actor.
#[derive(Debug, thiserror::Error)]
pub enum RolloutError {
    /// The environment failed.
    #[error(transparent)]
    Env(#[from] EnvError),
    /// The run id is unusable.
    #[error(transparent)]
    RunId(#[from] shm_schema::BadRunId),
    /// iceoryx2 failed.
    #[error(transparent)]
    Ipc(#[from] shm_schema::IpcError),
    /// The server answered with an error status.
    #[error("actor {actor}: the server refused request {seq}: {status}")]
    Refused {
        /// Actor slot.
        actor: u32,
        /// Request number.
        seq: u64,
        /// The status, as text.
        status: String,
    },
    /// No answer in time.
    #[error("actor {actor}: no answer from the server within {timeout:?} (is it running?)")]
    Timeout {
        /// Actor slot.
        actor: u32,
        /// The timeout.
        timeout: Duration,
    },
    /// SIGINT or SIGTERM arrived.
    #[error("actor {actor}: interrupted")]
    Interrupted {
        /// Actor slot.
        actor: u32,
    },
    /// An observation or target does not fit the message.
    #[error("actor {actor}: observation or target too large for the message ({obs} / {target} values)")]
    TooLarge {
        /// Actor slot.
        actor: u32,
        /// Observation width.
        obs: usize,
        /// Target width.
        target: usize,
    },
}


/// One finished episode.
#[derive(Debug, Clone, Serialize)]
pub struct EpisodeRecord {
    /// Actor slot.
    pub actor: u32,
    /// Episode index within this actor.
    pub episode: usize,
    /// Reset seed.
    pub seed: u64,
    /// Undiscounted return.
    #[serde(rename = "return")]
    pub ret: f64,
    /// Normalised score (D4RL refs; success x 100 for maze tasks).
    pub score: f64,
    /// Success (goal reached; for locomotion: not terminated early).
    pub success: bool,
    /// Steps.
    pub length: usize,
    /// Model version of the last answer.
    pub model_version: u64,
}

/// Everything an actor measured.
#[derive(Debug, Clone)]
pub struct ActorReport {
    /// Episodes.
    pub episodes: Vec<EpisodeRecord>,
    /// Round trip per request, nanoseconds.
    pub round_trip_ns: Histogram<u64>,
    /// Environment step, nanoseconds.
    pub env_step_ns: Histogram<u64>,
}

fn histogram() -> Histogram<u64> {
    Histogram::new_with_bounds(1, 600_000_000_000, 3).expect("valid bounds")
}

/// Runs `cfg.episodes` episodes against the farm's server. `ready` runs once the environment
/// exists and the services are open, before the first episode: the farm uses it as a start
/// barrier, so that start-up (Python, MuJoCo, the env) stays out of the throughput it measures.
pub fn run(cfg: &RolloutConfig, ready: impl FnOnce()) -> Result<ActorReport, RolloutError> {
    let mut env = EvalEnv::new(EvalSpec::for_task(&cfg.task)?)?;
    // Only errors by default (IOX2_LOG_LEVEL overrides): the default-config notice is noise here.
    set_log_level_from_env_or(LogLevel::Error);
    let node = NodeBuilder::new().create::<ipc::Service>().map_err(ipc("node"))?;
    let act = node
        .service_builder(&service_name(&cfg.run_id, Service::Act)?.as_str().try_into().map_err(ipc("service name"))?)
        .request_response::<ActRequest, ActResponse>()
        .open()
        .map_err(ipc("opening the act service (is the server running?)"))?;
    let client = act.client_builder().create().map_err(ipc("client port"))?;
    let server_wake = node
        .service_builder(&service_name(&cfg.run_id, Service::ServerWake)?.as_str().try_into().map_err(ipc("service name"))?)
        .event()
        .open()
        .map_err(ipc("opening server-wake"))?
        .notifier_builder()
        .create()
        .map_err(ipc("server-wake notifier"))?;
    let own_wake = node
        .service_builder(&service_name(&cfg.run_id, Service::ActorWake(cfg.actor))?.as_str().try_into().map_err(ipc("service name"))?)
        .event()
        .max_notifiers(2)
        .max_listeners(2)
        .open_or_create()
        .map_err(ipc("actor-wake service"))?
        .listener_builder()
        .create()
        .map_err(ipc("actor-wake listener"))?;

    ready();
    let mut report = ActorReport { episodes: vec![], round_trip_ns: histogram(), env_step_ns: histogram() };
    let mut seq = 0u64;
    for episode in 0..cfg.episodes {
        let seed = cfg.seed + episode as u64;
        let first = env.reset(seed)?;
        let goal_task = first.goal.is_some();
        let mut state = first.state;
        let mut omega = first.goal.unwrap_or_else(|| cfg.omega.clone());
        let mut model_version = 0;
        for step in 0.. {
            let request = ActRequest::new(cfg.actor, seq, step == 0, &state, &omega)
                .ok_or(RolloutError::TooLarge { actor: cfg.actor, obs: state.len(), target: omega.len() })?;
            let sent = Instant::now();
            let pending = client.send_copy(request).map_err(ipc("send request"))?;
            server_wake.notify().map_err(ipc("server-wake notify"))?;
            let response = loop {
                if let Some(r) = pending.receive().map_err(ipc("receive"))? {
                    break *r;
                }
                if sent.elapsed() < cfg.spin {
                    std::hint::spin_loop();
                    continue;
                }
                if sent.elapsed() > cfg.response_timeout || node.wait(Duration::ZERO).is_err() {
                    return Err(RolloutError::Timeout { actor: cfg.actor, timeout: cfg.response_timeout });
                }
                match own_wake.timed_wait(|_| {}, Duration::from_millis(50)) {
                    Err(ListenerWaitError::InterruptSignal) => return Err(RolloutError::Interrupted { actor: cfg.actor }),
                    other => other.map_err(ipc("wait"))?,
                };
            };
            let _ = report.round_trip_ns.record((sent.elapsed().as_nanos() as u64).max(1));
            seq += 1;
            if response.status != Status::Ok as u32 {
                let status = Status::from_u32(response.status).map(|s| format!("{s:?}")).unwrap_or_else(|| format!("unknown status {}", response.status));
                return Err(RolloutError::Refused { actor: cfg.actor, seq: response.seq, status });
            }
            model_version = response.model_version;
            let t = Instant::now();
            let out = env.step(response.action())?;
            let _ = report.env_step_ns.record((t.elapsed().as_nanos() as u64).max(1));
            if cfg.decrement_crtg && !goal_task {
                if let Some(last) = omega.last_mut() {
                    *last -= out.reward as f32 / cfg.crtg_divisor;
                }
            }
            state = out.state;
            if out.done {
                break;
            }
        }
        let stats = env.episode();
        report.episodes.push(EpisodeRecord {
            actor: cfg.actor,
            episode,
            seed,
            ret: stats.episode_return,
            score: stats.score,
            success: stats.success,
            length: stats.length,
            model_version,
        });
    }
    Ok(report)
}

/// Whether libtorch is mapped into this process (an actor must never load it).
pub fn libtorch_mapped() -> bool {
    std::fs::read_to_string("/proc/self/maps").map(|m| m.contains("libtorch")).unwrap_or(false)
}

/// This process's CPU seconds (user + system) and peak resident set in KiB.
///
/// The peak comes from `/proc/self/status` (VmHWM), not `getrusage`: Linux carries `ru_maxrss`
/// across `execve`, so a child of a large parent (the main job after training) would report the
/// parent's peak as its own.
pub fn own_usage() -> (f64, u64) {
    // SAFETY: getrusage only writes the struct we hand it.
    let mut u: libc::rusage = unsafe { std::mem::zeroed() };
    unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut u) };
    let secs = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
    let hwm_kb = std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| s.lines().find_map(|l| l.strip_prefix("VmHWM:").and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())))
        .unwrap_or(0);
    (secs(u.ru_utime) + secs(u.ru_stime), hwm_kb)
}
