//! One actor process's work: run episodes of one or more evaluation environments, asking the
//! farm's inference server for every action over iceoryx2, and time each round trip.
//!
//! Each environment has a slot (its context on the server) and its own request in flight; the
//! actor steps whichever environments have their answers, sending each one's next request as soon
//! as it has stepped, so one process keeps a whole batch's worth of environments busy. Fewer,
//! fatter actors are the point on few cores: 32 single-env processes on one core cost about three
//! times the CPU per step of one (context switches, a cold cache per interpreter).
//!
//! Waiting for an answer spins for `spin` (a wake-up across cores costs about 45 us on this VM:
//! reference-notes §5), then blocks on this actor's own wake-up event, so an actor whose server
//! is busy uses no CPU. It spins only while the server answers within `spin` (judged by the
//! last answer's server-side latency): under load an answer takes a batch or two (milliseconds),
//! and spinning would take the core from the actors that have stepping to do.

use std::time::{Duration, Instant};

use hdrhistogram::Histogram;
use iceoryx2::pending_response::PendingResponse;
use iceoryx2::port::listener::ListenerWaitError;
use iceoryx2::prelude::*;
use serde::Serialize;
use shm_schema::report::{histogram, record};
use shm_schema::{ipc_error as ipc, monotonic_ns, service_name, ActRequest, ActResponse, Service, Status};

use crate::eval_env::{EvalEnv, EvalSpec, Frame, TaskKind};
use crate::error::EnvError;

/// What one actor runs.
#[derive(Debug, Clone)]
pub struct RolloutConfig {
    /// The farm's run id (service names derive from it).
    pub run_id: String,
    /// This actor process's index (its wake-up event).
    pub actor: u32,
    /// The slot of this actor's first environment; environment `j` has slot `first_slot + j`.
    pub first_slot: u32,
    /// Environments this actor runs.
    pub envs: usize,
    /// Task name (`shm_schema::KNOWN_TASKS`).
    pub task: String,
    /// AntMaze: the coordinates the policy was trained in (None: the task's default, D4RL's).
    pub frame: Option<Frame>,
    /// Episodes in all, split over the environments: environment `j` runs
    /// `episodes / envs` (one more for `j < episodes % envs`), with consecutive seeds.
    pub episodes: usize,
    /// Seed of this actor's first episode; each episode's seed is one more than the last's.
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

impl RolloutConfig {
    /// `(episodes, first seed)` of each environment that has any episodes to run.
    pub fn shares(&self) -> Vec<(usize, u64)> {
        split(self.episodes, self.envs.max(1), self.seed).into_iter().filter(|&(n, _)| n > 0).collect()
    }
}

/// Splits `total` episodes over `parts` as evenly as possible, the earlier parts taking the
/// remainder, with consecutive seeds from `seed`: `(episodes, first seed)` per part. The farm
/// splits over actors with it, and each actor over its environments.
pub fn split(total: usize, parts: usize, seed: u64) -> Vec<(usize, u64)> {
    let mut next = seed;
    (0..parts)
        .map(|i| {
            let n = total / parts + usize::from(i < total % parts);
            let share = (n, next);
            next += n as u64;
            share
        })
        .collect()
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
    #[error("slot {slot}: the server refused request {seq}: {status}")]
    Refused {
        /// The environment's slot.
        slot: u32,
        /// Request number.
        seq: u64,
        /// The status, as text.
        status: String,
    },
    /// No answer in time.
    #[error("actor {actor}: no answer from the server within {timeout:?} (is it running?)")]
    Timeout {
        /// Actor index.
        actor: u32,
        /// The timeout.
        timeout: Duration,
    },
    /// SIGINT or SIGTERM arrived.
    #[error("actor {actor}: interrupted")]
    Interrupted {
        /// Actor index.
        actor: u32,
    },
    /// An observation or target does not fit the message.
    #[error("slot {slot}: observation or target too large for the message ({obs} / {target} values)")]
    TooLarge {
        /// The environment's slot.
        slot: u32,
        /// Observation width.
        obs: usize,
        /// Target width.
        target: usize,
    },
}


/// One finished episode.
#[derive(Debug, Clone, Serialize)]
pub struct EpisodeRecord {
    /// Actor index.
    pub actor: u32,
    /// The environment's slot.
    pub slot: u32,
    /// Episode index within its environment.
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
    /// Round trip per request, nanoseconds: from sending the request to this actor reading the
    /// answer (with several environments, after stepping those answered before it).
    pub round_trip_ns: Histogram<u64>,
    /// From sending the request to the server sending the answer, nanoseconds.
    pub answer_ns: Histogram<u64>,
    /// Environment step, nanoseconds.
    pub env_step_ns: Histogram<u64>,
    /// CPU seconds from the start barrier to the last episode's end (start-up excluded).
    pub work_cpu_s: f64,
}

type Pending = PendingResponse<ipc::Service, ActRequest, (), ActResponse, ()>;

/// One environment and where its episode stands.
struct Lane {
    env: EvalEnv,
    slot: u32,
    /// Seeds of the episodes still to start, in order.
    seeds: std::ops::Range<u64>,
    episode: usize,
    seed: u64,
    state: Vec<f32>,
    omega: Vec<f32>,
    goal_task: bool,
    first_step: bool,
    seq: u64,
    model_version: u64,
    /// The request in flight (it carries its send time); None once every episode is done.
    pending: Option<Pending>,
}

impl Lane {
    /// Resets for the next episode; false when none is left.
    fn start_episode(&mut self, cfg: &RolloutConfig) -> Result<bool, RolloutError> {
        let Some(seed) = self.seeds.next() else { return Ok(false) };
        let first = self.env.reset(seed)?;
        self.seed = seed;
        self.goal_task = first.goal.is_some();
        self.state = first.state;
        self.omega = first.goal.unwrap_or_else(|| cfg.omega.clone());
        self.first_step = true;
        Ok(true)
    }

    fn send(&mut self, cfg: &RolloutConfig, client: &iceoryx2::port::client::Client<ipc::Service, ActRequest, (), ActResponse, ()>) -> Result<(), RolloutError> {
        let request = ActRequest::new(self.slot, cfg.actor, self.seq, self.first_step, &self.state, &self.omega)
            .ok_or(RolloutError::TooLarge { slot: self.slot, obs: self.state.len(), target: self.omega.len() })?;
        self.pending = Some(client.send_copy(request).map_err(ipc("send request"))?);
        self.first_step = false;
        self.seq += 1;
        Ok(())
    }

    /// Acts on an answer: steps the env, and records the episode when it ends (then true).
    fn step(&mut self, cfg: &RolloutConfig, response: &ActResponse, report: &mut ActorReport) -> Result<bool, RolloutError> {
        if response.status != Status::Ok as u32 {
            let status = Status::from_u32(response.status).map(|s| format!("{s:?}")).unwrap_or_else(|| format!("unknown status {}", response.status));
            return Err(RolloutError::Refused { slot: self.slot, seq: response.seq, status });
        }
        self.model_version = response.model_version;
        let t = Instant::now();
        let out = self.env.step(response.action())?;
        record(&mut report.env_step_ns, t.elapsed().as_nanos() as u64);
        if cfg.decrement_crtg && !self.goal_task {
            if let Some(last) = self.omega.last_mut() {
                *last -= out.reward as f32 / cfg.crtg_divisor;
            }
        }
        self.state = out.state;
        if out.done {
            let stats = self.env.episode();
            report.episodes.push(EpisodeRecord {
                actor: cfg.actor,
                slot: self.slot,
                episode: self.episode,
                seed: self.seed,
                ret: stats.episode_return,
                score: stats.score,
                success: stats.success,
                length: stats.length,
                model_version: self.model_version,
            });
            self.episode += 1;
        }
        Ok(out.done)
    }
}

/// Runs `cfg.episodes` episodes over `cfg.envs` environments against the farm's server. `ready`
/// runs once the environments exist and the services are open, before the first episode: the
/// farm uses it as a start barrier, so that start-up (Python, MuJoCo, the envs) stays out of the
/// throughput it measures.
pub fn run(cfg: &RolloutConfig, ready: impl FnOnce()) -> Result<ActorReport, RolloutError> {
    let mut spec = EvalSpec::for_task(&cfg.task)?;
    if let (Some(f), TaskKind::AntMaze { frame, .. }) = (cfg.frame, &mut spec.kind) {
        *frame = f;
    }
    let mut lanes = Vec::new();
    for (j, (n, seed)) in cfg.shares().into_iter().enumerate() {
        lanes.push(Lane {
            env: EvalEnv::new(spec.clone())?,
            slot: cfg.first_slot + j as u32,
            seeds: seed..seed + n as u64,
            episode: 0,
            seed,
            state: vec![],
            omega: vec![],
            goal_task: false,
            first_step: true,
            seq: 0,
            model_version: 0,
            pending: None,
        });
    }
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
    let cpu_at_start = crate::process::own_usage().0;
    let mut report = ActorReport { episodes: vec![], round_trip_ns: histogram(), answer_ns: histogram(), env_step_ns: histogram(), work_cpu_s: 0.0 };
    for lane in &mut lanes {
        if lane.start_episode(cfg)? {
            lane.send(cfg, &client)?;
        }
    }
    server_wake.notify().map_err(ipc("server-wake notify"))?;
    // How long the server took to produce the last answer (request sent to answer sent): the
    // actor's own wake-up delay is not in it, so one slow wake cannot stop the spinning for good.
    let mut last_answer = Duration::ZERO;
    let mut waiting_since = Instant::now();
    while lanes.iter().any(|l| l.pending.is_some()) {
        let mut answered = false;
        for lane in &mut lanes {
            let Some(pending) = &lane.pending else { continue };
            let Some(response) = pending.receive().map_err(ipc("receive"))? else { continue };
            let response = *response;
            // Both from the request's own send stamp (CLOCK_MONOTONIC, as the server's).
            let sent_ns = pending.payload().sent_ns;
            record(&mut report.round_trip_ns, monotonic_ns().saturating_sub(sent_ns));
            let answer_ns = response.answered_ns.saturating_sub(sent_ns).max(1);
            record(&mut report.answer_ns, answer_ns);
            last_answer = Duration::from_nanos(answer_ns);
            lane.pending = None;
            let episode_over = lane.step(cfg, &response, &mut report)?;
            if !episode_over || lane.start_episode(cfg)? {
                lane.send(cfg, &client)?;
                server_wake.notify().map_err(ipc("server-wake notify"))?;
            }
            answered = true;
        }
        if answered {
            waiting_since = Instant::now();
            continue;
        }
        // Nothing answered: spin while answers are quick, else block until the server wakes us.
        if last_answer <= cfg.spin && waiting_since.elapsed() < cfg.spin {
            std::hint::spin_loop();
            continue;
        }
        if node.wait(Duration::ZERO).is_err() {
            return Err(RolloutError::Interrupted { actor: cfg.actor });
        }
        if waiting_since.elapsed() > cfg.response_timeout {
            return Err(RolloutError::Timeout { actor: cfg.actor, timeout: cfg.response_timeout });
        }
        match own_wake.timed_wait(|_| {}, Duration::from_millis(50)) {
            Err(ListenerWaitError::InterruptSignal) => return Err(RolloutError::Interrupted { actor: cfg.actor }),
            other => other.map_err(ipc("wait"))?,
        };
    }
    report.work_cpu_s = crate::process::own_usage().0 - cpu_at_start;
    Ok(report)
}
