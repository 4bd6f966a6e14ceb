//! One actor process's work: run episodes of one or more evaluation environments, asking the
//! farm's inference server for every action over iceoryx2, and time each round trip.
//!
//! Each episode is handed to the caller as soon as it ends ([`ActorMessage::Episode`]), so the
//! farm loses nothing when this process dies later. An episode whose request the server refuses,
//! or whose environment raises or returns non-finite numbers, is recorded as failed with the
//! reason and the environment goes on to its next seed: one bad episode does not end the actor.
//!
//! Each environment has a slot (its context on the server) and its own request in flight; the
//! actor steps whichever environments have their answers, sending each one's next request as soon
//! as it has stepped, so one process keeps a whole batch's worth of environments busy. Fewer,
//! fatter actors are the point on few cores: 32 single-env processes on one core cost about three
//! times the CPU per step of one (context switches, a cold cache per interpreter).
//!
//! Waiting for an answer spins for `spin` (a wake-up across cores costs tens of microseconds on a
//! VM; docs/farm.md), then blocks on this actor's own wake-up event, so an actor whose server
//! is busy uses no CPU. It spins only while the server answers within `spin` (judged by the
//! last answer's server-side latency): under load an answer takes a batch or two (milliseconds),
//! and spinning would take the core from the actors that have stepping to do.

use std::collections::VecDeque;
use std::time::{Duration, Instant};

use control::histogram::{histogram, record};
use control::split;
use control::{ActorMessage, EnvBackend, EpisodeRecord, TraceStep};
use hdrhistogram::Histogram;
use iceoryx2::pending_response::PendingResponse;
use iceoryx2::port::listener::ListenerWaitError;
use iceoryx2::prelude::*;
use shm_schema::{
    ipc_error as ipc, monotonic_ns, node_config, service_name, ActRequest, ActResponse, Service,
    Status,
};

use envs::eval_env::{EvalEnv, EvalSpec, Frame, TaskKind};
use envs::EnvError;

/// How often a running actor reports that it is alive.
pub const HEARTBEAT: Duration = Duration::from_secs(1);

/// What one actor runs.
#[derive(Debug, Clone)]
pub struct RolloutConfig {
    /// The farm's run id (service names derive from it).
    pub run_id: String,
    /// This actor process's index (its wake-up event).
    pub actor: u32,
    /// The server's serve loop that answers this actor (`shm_schema::loop_of`).
    pub serve_loop: u32,
    /// The slot of this actor's first environment; environment `j` has slot `first_slot + j`.
    pub first_slot: u32,
    /// Environments this actor runs.
    pub envs: usize,
    /// Task name (`tasks::KNOWN_TASKS`).
    pub task: String,
    /// AntMaze: the coordinates the policy was trained in (None: the task's default, D4RL's).
    pub frame: Option<Frame>,
    /// What steps the envs.
    pub env_backend: EnvBackend,
    /// Where episodes are cut, if not at the task's limit.
    pub max_episode_steps: Option<usize>,
    /// Reward tasks: the initial omega ([ARTG, CRTG], or the single entry of a baseline).
    pub omega: Vec<f32>,
    /// Reward tasks: C; the last entry of omega drops by reward / C each step when
    /// `decrement_crtg` is set (the reference's evaluation, WT and DT style alike).
    pub crtg_divisor: f32,
    /// See `crtg_divisor`.
    pub decrement_crtg: bool,
    /// How long to spin on the response before blocking.
    pub spin: Duration,
    /// Wake the server once per pass over the environments, after the pass's last request,
    /// instead of after each: a serve loop on this actor's own CPU then takes the whole pass as
    /// one batch, and is not switched to once per request (`farm.placement = "paired"`).
    pub wake_per_pass: bool,
    /// How long to wait for an answer before declaring the server gone.
    pub response_timeout: Duration,
    /// Record this many first steps of every episode in its record (0: none).
    pub trace_steps: usize,
    /// Faults to inject (tests of the farm's fault handling; see [`Fault`]).
    pub faults: Vec<Fault>,
}

/// A fault injected into one episode, for testing what the farm does with it: `WT_FAULTS`
/// holds a comma-separated list of `KIND@SEED:STEP`, read by `wt-actor`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Fault {
    /// What happens.
    pub kind: FaultKind,
    /// The episode (by its seed).
    pub seed: u64,
    /// The env step (0-based) of that episode at which it happens.
    pub step: usize,
}

/// The kinds of [`Fault`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FaultKind {
    /// The state after that step has NaN in its first entry (as a diverged simulator returns).
    NanObs,
    /// The environment's step raises a Python exception instead of returning.
    Raise,
    /// The embedded Python prints a line on stdout (as a chatty library would) before the step.
    Print,
}

impl std::str::FromStr for Fault {
    type Err = String;

    fn from_str(s: &str) -> Result<Fault, String> {
        let bad = || {
            format!("fault `{s}`: expected KIND@SEED:STEP with KIND `nan_obs`, `raise` or `print`, e.g. `nan_obs@1003:5`")
        };
        let (kind, at) = s.trim().split_once('@').ok_or_else(bad)?;
        let (seed, step) = at.split_once(':').ok_or_else(bad)?;
        let kind = match kind {
            "nan_obs" => FaultKind::NanObs,
            "raise" => FaultKind::Raise,
            "print" => FaultKind::Print,
            _ => return Err(bad()),
        };
        Ok(Fault {
            kind,
            seed: seed.parse().map_err(|_| bad())?,
            step: step.parse().map_err(|_| bad())?,
        })
    }
}

/// Errors that stop an actor (an episode's own failure does not: it is recorded and skipped).
#[derive(Debug, thiserror::Error)]
pub enum RolloutError {
    /// An environment could not be built.
    #[error(transparent)]
    Env(#[from] EnvError),
    /// The run id is unusable.
    #[error(transparent)]
    RunId(#[from] shm_schema::BadRunId),
    /// iceoryx2 failed.
    #[error(transparent)]
    Ipc(#[from] shm_schema::IpcError),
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
    /// An observation or target does not fit the message (the task's spec and the message
    /// capacities disagree: a build error, not a bad episode).
    #[error(
        "slot {slot}: observation or target too large for the message ({obs} / {target} values)"
    )]
    TooLarge {
        /// The environment's slot.
        slot: u32,
        /// Observation width.
        obs: usize,
        /// Target width.
        target: usize,
    },
    /// The start barrier ended without work: the farm closed this actor's stdin.
    #[error("actor {actor}: the farm sent no work (its stdin closed at the start barrier)")]
    NoWork {
        /// Actor index.
        actor: u32,
    },
}

/// What an actor measured, apart from its episodes (sent as they end).
#[derive(Debug, Clone)]
pub struct RolloutReport {
    /// Round trip per request, nanoseconds: from sending the request to this actor reading the
    /// answer (with several environments, after stepping those answered before it).
    pub round_trip_ns: Histogram<u64>,
    /// From sending the request to the server sending the answer, nanoseconds.
    pub answer_ns: Histogram<u64>,
    /// Environment step, nanoseconds.
    pub env_step_ns: Histogram<u64>,
    /// CPU seconds from the start barrier to the last episode's end (start-up excluded).
    pub work_cpu_s: f64,
    /// Where the time went (the Python parts are filled in from the envs at the end).
    pub times: control::ActorTimes,
}

type Pending = PendingResponse<ipc::Service, ActRequest, (), ActResponse, ()>;
type Client = iceoryx2::port::client::Client<ipc::Service, ActRequest, (), ActResponse, ()>;

/// One environment and where its episode stands.
struct ActorEnv {
    env: EvalEnv,
    slot: u32,
    /// Seeds of the episodes still to start, in order.
    seeds: VecDeque<u64>,
    seed: u64,
    state: Vec<f32>,
    omega: Vec<f32>,
    goal_task: bool,
    first_step: bool,
    seq: u64,
    model_version: u64,
    trace: Vec<TraceStep>,
    /// The request in flight (it carries its send time); None once every episode is done.
    pending: Option<Pending>,
}

/// What became of an env's answer.
enum Outcome {
    /// The episode goes on: send the next request.
    Continue,
    /// The episode ended (recorded): start the next one.
    Ended(EpisodeRecord),
}

impl ActorEnv {
    /// Resets for the next episode; false when none is left. An environment that fails to reset
    /// fails that episode, and the next seed is tried.
    fn start_episode(&mut self, cfg: &RolloutConfig, emit: &mut impl FnMut(ActorMessage)) -> bool {
        while let Some(seed) = self.seeds.pop_front() {
            self.seed = seed;
            self.trace.clear();
            self.model_version = 0;
            match self.env.reset(seed) {
                Ok(first) => {
                    self.goal_task = first.goal.is_some();
                    self.state = first.state;
                    self.omega = first.goal.unwrap_or_else(|| cfg.omega.clone());
                    self.first_step = true;
                    return true;
                }
                Err(e) => emit(ActorMessage::Episode(
                    self.failed(cfg, format!("reset: {e}")),
                )),
            }
        }
        false
    }

    fn send(&mut self, cfg: &RolloutConfig, client: &Client) -> Result<(), RolloutError> {
        let request = ActRequest::new(
            self.slot,
            cfg.actor,
            self.seq,
            self.first_step,
            &self.state,
            &self.omega,
        )
        .ok_or(RolloutError::TooLarge {
            slot: self.slot,
            obs: self.state.len(),
            target: self.omega.len(),
        })?;
        self.pending = Some(client.send_copy(request).map_err(ipc("send request"))?);
        self.first_step = false;
        self.seq += 1;
        Ok(())
    }

    /// The record of the current episode, failed with `reason`.
    fn failed(&mut self, cfg: &RolloutConfig, reason: String) -> EpisodeRecord {
        let stats = self.env.episode();
        let finite = |x: f64| x.is_finite().then_some(x);
        EpisodeRecord {
            actor: cfg.actor,
            slot: self.slot,
            seed: self.seed,
            ret: finite(stats.episode_return),
            score: finite(stats.score),
            success: false,
            length: stats.length,
            model_version: self.model_version,
            error: Some(reason),
            trace: (cfg.trace_steps > 0).then(|| std::mem::take(&mut self.trace)),
        }
    }

    /// Acts on an answer: steps the env, and says whether the episode ended.
    fn step(
        &mut self,
        cfg: &RolloutConfig,
        response: &ActResponse,
        report: &mut RolloutReport,
    ) -> Outcome {
        if response.status != Status::Ok as u32 {
            let status = Status::from_u32(response.status)
                .map(|s| format!("{s:?}"))
                .unwrap_or_else(|| format!("unknown status {}", response.status));
            return Outcome::Ended(self.failed(
                cfg,
                format!(
                    "slot {}: the server refused request {}: {status}",
                    self.slot, response.seq
                ),
            ));
        }
        self.model_version = response.model_version;
        let step_index = self.env.episode().length;
        if self.trace.len() < cfg.trace_steps {
            self.trace.push(TraceStep {
                state: self.state.clone(),
                target: self.omega.clone(),
                action: response.action().to_vec(),
                waypoint: response.waypoint().to_vec(),
            });
        }
        let fault = cfg
            .faults
            .iter()
            .find(|f| f.seed == self.seed && f.step == step_index)
            .map(|f| f.kind);
        if fault == Some(FaultKind::Print) {
            stray_print();
        }
        let t = Instant::now();
        let out = match fault {
            Some(FaultKind::Raise) => Err(injected_exception(&self.env.spec().env_id)),
            _ => self.env.step(response.action()),
        };
        let took = t.elapsed().as_nanos() as u64;
        record(&mut report.env_step_ns, took);
        report.times.steps += 1;
        report.times.layout_ns += took;
        let mut out = match out {
            Ok(out) => out,
            Err(e) => {
                return Outcome::Ended(
                    self.failed(cfg, format!("environment step {step_index}: {e}")),
                )
            }
        };
        if fault == Some(FaultKind::NanObs) {
            if let Some(x) = out.state.first_mut() {
                *x = f32::NAN;
            }
        }
        if !out.reward.is_finite() {
            return Outcome::Ended(self.failed(
                cfg,
                format!(
                    "environment step {step_index}: reward {} is not finite",
                    out.reward
                ),
            ));
        }
        if cfg.decrement_crtg && !self.goal_task {
            if let Some(last) = self.omega.last_mut() {
                *last -= out.reward as f32 / cfg.crtg_divisor;
            }
        }
        self.state = out.state;
        if !out.done {
            return Outcome::Continue;
        }
        let stats = self.env.episode();
        Outcome::Ended(EpisodeRecord {
            actor: cfg.actor,
            slot: self.slot,
            seed: self.seed,
            ret: Some(stats.episode_return),
            score: Some(stats.score),
            success: stats.success,
            length: stats.length,
            model_version: self.model_version,
            error: None,
            trace: (cfg.trace_steps > 0).then(|| std::mem::take(&mut self.trace)),
        })
    }
}

/// A real Python exception, raised and caught through the same pyo3 path as the env's own.
fn injected_exception(env_id: &str) -> EnvError {
    use pyo3::prelude::*;
    let message = Python::attach(|py| {
        match py.run(
            c"raise RuntimeError('injected fault (WT_FAULTS)')",
            None,
            None,
        ) {
            Err(e) => e.to_string(),
            Ok(()) => "injected fault".to_string(),
        }
    });
    EnvError::Python {
        context: format!("{env_id}: step"),
        message,
    }
}

/// A line on stdout from Python itself, flushed, where the control lines go too.
fn stray_print() {
    use pyo3::prelude::*;
    Python::attach(|py| {
        let _ = py.run(
            c"import sys; print('a stray line from python (WT_FAULTS)'); sys.stdout.flush()",
            None,
            None,
        );
    });
}

/// Runs episodes over `cfg.envs` environments against the farm's server, in rounds. `next` is
/// first called once the environments exist and the services are open: that is the farm's
/// start barrier, so that start-up (Python, MuJoCo, the envs) stays out of the throughput it
/// measures. It returns the episode seeds of a round, and is called again when they are all
/// done; None ends the run (at the barrier: the farm is gone). `emit` gets every episode as it
/// ends and a heartbeat about every [`HEARTBEAT`] while a round runs.
pub fn run(
    cfg: &RolloutConfig,
    mut next: impl FnMut() -> Option<Vec<u64>>,
    mut emit: impl FnMut(ActorMessage),
) -> Result<RolloutReport, RolloutError> {
    let mut spec = EvalSpec::for_task(&cfg.task)?;
    if let (Some(f), TaskKind::AntMaze { frame, .. }) = (cfg.frame, &mut spec.kind) {
        *frame = f;
    }
    spec.backend = cfg.env_backend;
    if let Some(n) = cfg.max_episode_steps {
        spec.set_max_episode_steps(n);
    }
    let mut actor_envs = Vec::new();
    for j in 0..cfg.envs.max(1) {
        actor_envs.push(ActorEnv {
            env: EvalEnv::new(spec.clone())?,
            slot: cfg.first_slot + j as u32,
            seeds: VecDeque::new(),
            seed: 0,
            state: vec![],
            omega: vec![],
            goal_task: false,
            first_step: true,
            seq: 0,
            model_version: 0,
            trace: vec![],
            pending: None,
        });
    }
    // Only errors by default (IOX2_LOG_LEVEL overrides): the default-config notice is noise here.
    set_log_level_from_env_or(LogLevel::Error);
    let node = NodeBuilder::new()
        .config(&node_config(&cfg.run_id)?)
        .create::<ipc::Service>()
        .map_err(ipc("node"))?;
    let act = node
        .service_builder(
            &service_name(&cfg.run_id, Service::Act(cfg.serve_loop))?
                .as_str()
                .try_into()
                .map_err(ipc("service name"))?,
        )
        .request_response::<ActRequest, ActResponse>()
        .open()
        .map_err(ipc("opening the act service (is the server running?)"))?;
    let client = act.client_builder().create().map_err(ipc("client port"))?;
    let server_wake = node
        .service_builder(
            &service_name(&cfg.run_id, Service::ServerWake(cfg.serve_loop))?
                .as_str()
                .try_into()
                .map_err(ipc("service name"))?,
        )
        .event()
        .open()
        .map_err(ipc("opening server-wake"))?
        .notifier_builder()
        .create()
        .map_err(ipc("server-wake notifier"))?;
    // Sized as the server sizes it (`serve::server`): room for a restarted actor's listener
    // beside its dead predecessor's.
    let own_wake = node
        .service_builder(
            &service_name(&cfg.run_id, Service::ActorWake(cfg.actor))?
                .as_str()
                .try_into()
                .map_err(ipc("service name"))?,
        )
        .event()
        .max_notifiers(3)
        .max_listeners(3)
        .max_nodes(4)
        .open_or_create()
        .map_err(ipc("actor-wake service"))?
        .listener_builder()
        .create()
        .map_err(ipc("actor-wake listener"))?;

    let mut seeds = next().ok_or(RolloutError::NoWork { actor: cfg.actor })?;
    let cpu_at_start = procs::own_usage().0;
    let mut report = RolloutReport {
        round_trip_ns: histogram(),
        answer_ns: histogram(),
        env_step_ns: histogram(),
        work_cpu_s: 0.0,
        times: Default::default(),
    };
    loop {
        run_round(
            cfg,
            &mut actor_envs,
            &seeds,
            &client,
            &server_wake,
            &own_wake,
            &node,
            &mut report,
            &mut emit,
        )?;
        match next() {
            Some(s) => seeds = s,
            None => break,
        }
    }
    report.work_cpu_s = procs::own_usage().0 - cpu_at_start;
    // The env step's wall time, less what the Python env spent inside and around its call.
    for actor_env in &actor_envs {
        let t = actor_env.env.step_times();
        report.times.python_step_ns += t.python_ns;
        report.times.python_step_cpu_ns += t.python_cpu_ns;
        report.times.convert_ns += t.convert_ns;
    }
    let t = &mut report.times;
    t.layout_ns = t.layout_ns.saturating_sub(t.python_step_ns + t.convert_ns);
    Ok(report)
}

/// One round: `seeds` over the envs, until every episode has ended.
#[allow(clippy::too_many_arguments)]
fn run_round(
    cfg: &RolloutConfig,
    actor_envs: &mut [ActorEnv],
    seeds: &[u64],
    client: &Client,
    server_wake: &iceoryx2::port::notifier::Notifier<ipc::Service>,
    own_wake: &iceoryx2::port::listener::Listener<ipc::Service>,
    node: &Node<ipc::Service>,
    report: &mut RolloutReport,
    emit: &mut impl FnMut(ActorMessage),
) -> Result<(), RolloutError> {
    let shares = split(seeds, actor_envs.len());
    for (actor_env, share) in actor_envs.iter_mut().zip(shares) {
        actor_env.seeds = share.into();
    }
    let ns = |t: Instant| t.elapsed().as_nanos() as u64;
    for actor_env in actor_envs.iter_mut() {
        let t = Instant::now();
        let started = actor_env.start_episode(cfg, emit);
        report.times.reset_ns += ns(t);
        if started {
            actor_env.send(cfg, client)?;
        }
    }
    server_wake.notify().map_err(ipc("server-wake notify"))?;
    // How long the server took to produce the last answer (request sent to answer sent): the
    // actor's own wake-up delay is not in it, so one slow wake cannot stop the spinning for good.
    let mut last_answer = Duration::ZERO;
    let mut waiting_since = Instant::now();
    let (mut steps, mut last_beat) = (0u64, Instant::now());
    while actor_envs.iter().any(|l| l.pending.is_some()) {
        if last_beat.elapsed() >= HEARTBEAT {
            emit(ActorMessage::Heartbeat { steps });
            last_beat = Instant::now();
        }
        let (mut answered, mut sent) = (false, false);
        // The whole pass, less the env steps and resets in it: iceoryx2's share.
        let (pass, mut in_env) = (Instant::now(), 0u64);
        for actor_env in actor_envs.iter_mut() {
            let Some(pending) = &actor_env.pending else {
                continue;
            };
            let Some(response) = pending.receive().map_err(ipc("receive"))? else {
                continue;
            };
            let response = *response;
            // Both from the request's own send stamp (CLOCK_MONOTONIC, as the server's).
            let sent_ns = pending.payload().sent_ns;
            record(
                &mut report.round_trip_ns,
                monotonic_ns().saturating_sub(sent_ns),
            );
            let answer_ns = response.answered_ns.saturating_sub(sent_ns).max(1);
            record(&mut report.answer_ns, answer_ns);
            last_answer = Duration::from_nanos(answer_ns);
            actor_env.pending = None;
            steps += 1;
            let t = Instant::now();
            let go_on = match actor_env.step(cfg, &response, report) {
                Outcome::Continue => true,
                Outcome::Ended(record) => {
                    emit(ActorMessage::Episode(record));
                    let r = Instant::now();
                    let started = actor_env.start_episode(cfg, emit);
                    report.times.reset_ns += ns(r);
                    started
                }
            };
            in_env += ns(t);
            if go_on {
                actor_env.send(cfg, client)?;
                if !cfg.wake_per_pass {
                    server_wake.notify().map_err(ipc("server-wake notify"))?;
                }
                sent = true;
            }
            answered = true;
        }
        if sent && cfg.wake_per_pass {
            server_wake.notify().map_err(ipc("server-wake notify"))?;
        }
        report.times.ipc_ns += ns(pass).saturating_sub(in_env);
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
            return Err(RolloutError::Timeout {
                actor: cfg.actor,
                timeout: cfg.response_timeout,
            });
        }
        let t = Instant::now();
        let woke = own_wake.timed_wait(|_| {}, Duration::from_millis(50));
        report.times.blocked_ns += ns(t);
        match woke {
            Err(ListenerWaitError::InterruptSignal) => {
                return Err(RolloutError::Interrupted { actor: cfg.actor })
            }
            other => other.map_err(ipc("wait"))?,
        };
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn faults_parse_and_bad_ones_say_the_form() {
        assert_eq!(
            "nan_obs@1003:5".parse::<Fault>(),
            Ok(Fault {
                kind: FaultKind::NanObs,
                seed: 1003,
                step: 5
            })
        );
        assert_eq!(
            "raise@7:0".parse::<Fault>().map(|f| f.kind),
            Ok(FaultKind::Raise)
        );
        for bad in ["nan_obs", "boom@1:2", "raise@x:1", "raise@1"] {
            assert!(
                bad.parse::<Fault>().unwrap_err().contains("KIND@SEED:STEP"),
                "{bad}"
            );
        }
    }
}
