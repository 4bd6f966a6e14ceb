//! The supervisor: starts the server and the actors, holds the start barrier, hands each actor
//! its episode seeds, streams episodes to the caller as they end, and restarts what fails.
//!
//! One thread, one `select!` over the children's lines and a 100 ms tick (deadlines, stop
//! requests). What it does with each failure:
//! - an actor that exits before its seeds are done, or misses its start-up deadline or its
//!   heartbeat (hung, or stopped), is killed if need be and restarted with the seeds it had
//!   not finished, up to `farm.max_restarts` times;
//! - a server that exits or stops beating is restarted from the checkpoint under a new run id
//!   (fresh services, its predecessor's files removed), and the actors are restarted against
//!   it with their unfinished seeds: the episodes in flight rerun, the finished ones stand;
//! - an episode is done once its record arrives, from whichever incarnation, and never twice;
//! - SIGINT, SIGTERM ([`crate::signals`]) or [`FarmHandle::stop`] stop every child, and the
//!   outcome says the run was interrupted.
//!
//! Which checkpoints it serves ([`Checkpoints`]) is the supervisor's to decide too: it asks the
//! server for each one on its stdin, so a restarted server starts from the checkpoint being
//! served, and rounds of episodes never straddle two checkpoints.

use std::collections::{HashSet, VecDeque};
use std::path::PathBuf;
use std::process::Command;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use crossbeam_channel::{select, tick, unbounded, Receiver, Sender};
use serde::Serialize;
use control::{from_line, to_line};
use control::{ActorCommand, ActorMessage, ActorReport, EpisodeRecord, PrecisionDecision, ServerCommand, ServerMessage, ServerStats};
use shm_schema::monotonic_ns;

use crate::child::{describe, Child, Event, Log, Role};
use crate::config::FarmConfig;
use crate::cpus::CpuPlan;
use crate::error::{io_at, FarmError};

/// What to evaluate: the checkpoint and how its task is driven. The caller (which can read
/// checkpoints) builds it; the farm itself links neither libtorch nor Python.
#[derive(Debug, Clone)]
pub struct EvalPlan {
    /// The checkpoint's step directory.
    pub checkpoint: PathBuf,
    /// Its training step (the model version its answers carry).
    pub step: u64,
    /// Which checkpoints are served, and when.
    pub checkpoints: Checkpoints,
    /// Task name.
    pub task: String,
    /// AntMaze's coordinate frame (`gymnasium` for data collected in Gymnasium's), if not the default.
    pub frame: Option<String>,
    /// Reward tasks: the initial omega.
    pub omega: Vec<f64>,
    /// Reward tasks: C, the CRTG divisor.
    pub crtg_divisor: f64,
    /// Decrement the CRTG by the rewards (WT and DT style).
    pub decrement_crtg: bool,
    /// The episode seeds to run (a resume passes only those not yet done).
    pub seeds: Vec<u64>,
}

/// Which checkpoints a farm serves.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Checkpoints {
    /// The plan's checkpoint, for the plan's seeds.
    Fixed,
    /// Hot swap as a run trains beside the farm (`farm.hot_swap` in `wt eval`): whenever this
    /// run directory's `checkpoint` link points somewhere new, that checkpoint is loaded and
    /// served from the next batch, mid-episode; each episode records the version of its last
    /// answer.
    FollowLink(PathBuf),
    /// Evaluation during training: the plan's seeds on its checkpoint, then a round for each
    /// checkpoint published with [`FarmHandle::publish`], in order. Every answer of a round
    /// comes from its checkpoint (the next is swapped in only once the round's episodes are
    /// all done). The farm ends once [`FarmHandle::close`] was called and every round is done.
    Rounds,
}

/// A checkpoint to evaluate, and the episode seeds to run on it.
#[derive(Debug, Clone)]
pub struct Round {
    /// Its training step: the model version of its answers.
    pub step: u64,
    /// Its step directory.
    pub checkpoint: PathBuf,
    /// Episode seeds (a resumed round: the ones not done yet).
    pub seeds: Vec<u64>,
}

enum Control {
    /// A round, and when it was published (CLOCK_MONOTONIC ns).
    Publish(Round, u64),
    Close,
}

/// Where the farm's binaries are.
#[derive(Debug, Clone)]
pub struct Binaries {
    /// `wt-server`.
    pub server: PathBuf,
    /// `wt-actor`.
    pub actor: PathBuf,
}

impl Binaries {
    /// Both beside the running executable (as cargo builds them, and as they are installed).
    pub fn beside_current_exe() -> Result<Binaries, FarmError> {
        let exe = std::env::current_exe().map_err(|source| FarmError::Spawn {
            what: "the farm (locating its own binary)".into(),
            source,
        })?;
        let dir = exe.parent().map(PathBuf::from).unwrap_or_default();
        let find = |name: &str| {
            let path = dir.join(name);
            if path.exists() {
                Ok(path)
            } else {
                Err(FarmError::MissingBinary { path })
            }
        };
        Ok(Binaries {
            server: find("wt-server")?,
            actor: find("wt-actor")?,
        })
    }
}

/// What the farm streams while it runs.
#[derive(Debug, Clone)]
pub enum FarmEvent {
    /// An episode ended (completed or failed); each seed once.
    Episode(EpisodeRecord),
    /// A child failed and was restarted.
    Restarted {
        /// `server` or `actor N`.
        who: String,
        /// What happened to it.
        reason: String,
    },
    /// [`Checkpoints::Rounds`]: every episode of a round has ended.
    RoundDone {
        /// The round's step.
        step: u64,
        /// Seconds from handing the actors the round to its last episode's end.
        wall_s: f64,
        /// Env steps of its episodes.
        env_steps: u64,
    },
    /// A checkpoint was not swapped in (it does not load, or does not fit the one served); with
    /// [`Checkpoints::Rounds`] its round is skipped.
    SwapFailed {
        /// The round's step (0 when following a link).
        step: u64,
        /// Its directory.
        dir: String,
        /// Why.
        error: String,
    },
}

/// Restarts, by kind.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize)]
pub struct Restarts {
    /// Of the server.
    pub server: u32,
    /// Of actors, all together.
    pub actors: u32,
}

/// How a farm run ended.
#[derive(Debug, Clone)]
pub struct FarmOutcome {
    /// SIGINT, SIGTERM or [`FarmHandle::stop`] ended it before every seed was done.
    pub interrupted: bool,
    /// Seconds from the start barrier to the last actor's end ([`Checkpoints::Rounds`]: the
    /// rounds' wall times added up, without the waits between them).
    pub wall_s: f64,
    /// When each checkpoint was asked for: published, or seen behind the followed link
    /// (directory, CLOCK_MONOTONIC ns), to set beside the server's swap stamps.
    pub published: Vec<(String, u64)>,
    /// The server's last statistics (of its last incarnation).
    pub server: Option<ServerStats>,
    /// Each actor's last report (of its last incarnation; none for an actor with nothing to run).
    pub actors: Vec<ActorReport>,
    /// Restarts.
    pub restarts: Restarts,
    /// Each restart, with why.
    pub incidents: Vec<String>,
    /// The server's CPUs (`all`: not pinned).
    pub server_cpus: String,
    /// The actors' CPUs.
    pub actor_cpus: String,
    /// How many CPUs the farm may use.
    pub allowed_cpus: usize,
    /// The server's serve loops.
    pub serve_loops: usize,
    /// Every CPU already served another farm, so this farm's server shares one.
    pub cpus_contended: bool,
    /// The machine the farm ran on.
    pub machine: procs::Machine,
    /// What `farm.precision` resolved to on it, and why.
    pub precision: PrecisionDecision,
}

/// A running farm.
pub struct FarmHandle {
    events: Receiver<FarmEvent>,
    control: Sender<Control>,
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<Result<FarmOutcome, FarmError>>>,
}

impl FarmHandle {
    /// Episodes and restarts as they happen; the channel closes when the farm is done.
    pub fn events(&self) -> &Receiver<FarmEvent> {
        &self.events
    }

    /// [`Checkpoints::Rounds`]: evaluate `round` once the rounds before it are done.
    pub fn publish(&self, round: Round) {
        let _ = self.control.send(Control::Publish(round, monotonic_ns()));
    }

    /// [`Checkpoints::Rounds`]: nothing more will be published; the farm ends after the rounds
    /// it has.
    pub fn close(&self) {
        let _ = self.control.send(Control::Close);
    }

    /// Asks the farm to stop its children and end (the outcome says it was interrupted).
    pub fn stop(&self) {
        self.stop.store(true, Ordering::SeqCst);
    }

    /// Waits for the farm to end.
    pub fn wait(mut self) -> Result<FarmOutcome, FarmError> {
        let thread = self.thread.take().expect("joined once");
        thread.join().unwrap_or_else(|_| {
            Err(FarmError::Plan(
                "the farm's supervisor thread panicked".into(),
            ))
        })
    }
}

impl Drop for FarmHandle {
    fn drop(&mut self) {
        if let Some(t) = self.thread.take() {
            self.stop();
            let _ = t.join();
        }
    }
}

/// The farm.
pub struct Farm;

impl Farm {
    /// Starts a farm evaluating `plan` under `config`. `log` receives the children's stderr and
    /// stray output as they run.
    pub fn start(
        config: FarmConfig,
        plan: EvalPlan,
        binaries: Binaries,
        log: Option<PathBuf>,
    ) -> Result<FarmHandle, FarmError> {
        config.check()?;
        let log: Log = match &log {
            Some(path) => Some(Arc::new(Mutex::new(
                std::fs::File::create(path).map_err(io_at(path))?,
            ))),
            None => None,
        };
        // Only errors (IOX2_LOG_LEVEL overrides): the default-config notice is noise here.
        iceoryx2::prelude::set_log_level_from_env_or(iceoryx2::prelude::LogLevel::Error);
        // What SIGKILLed farms left behind: nobody else will remove it.
        crate::shm::remove_stale();
        let cpus = CpuPlan::new(&config, procs::CpuSet::allowed());
        let machine = procs::Machine::detect();
        let precision = config.server_precision(&machine);
        let nanos = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.subsec_nanos())
            .unwrap_or(0);
        let (out, events) = unbounded();
        let (control, control_rx) = unbounded();
        let stop = Arc::new(AtomicBool::new(false));
        let rounds = plan.checkpoints == Checkpoints::Rounds;
        let actors = control::split(&plan.seeds, config.actors)
            .into_iter()
            .map(|seeds| ActorState {
                finished: seeds.is_empty() && !rounds,
                seeds,
                done: HashSet::new(),
                child: None,
                restarts: 0,
                report: None,
                finish_sent: false,
            })
            .collect();
        let (tx, rx) = unbounded();
        let serving = Serving {
            step: plan.step,
            dir: plan.checkpoint.clone(),
        };
        let sup = Supervisor {
            machine,
            precision,
            run_id: crate::shm::run_id(nanos, 0),
            cfg: config,
            plan,
            bins: binaries,
            cpus,
            nanos,
            generation: 0,
            next_id: 0,
            tx,
            out,
            log,
            stop: stop.clone(),
            server: None,
            server_restarts: 0,
            server_stats: None,
            server_stopping: false,
            actors,
            barrier_at: None,
            ended_at: None,
            incidents: vec![],
            interrupted: false,
            serving,
            phase: Phase::Running {
                started: None,
                env_steps: 0,
            },
            queue: VecDeque::new(),
            closed: false,
            rounds_wall_s: 0.0,
            published: vec![],
            link: LinkState::default(),
        };
        let thread = std::thread::Builder::new()
            .name("farm-supervisor".into())
            // The children's death signal is tied to this thread: it lives as long as they do.
            .spawn(move || sup.run(rx, control_rx))
            .map_err(|source| FarmError::Spawn {
                what: "the supervisor thread".into(),
                source,
            })?;
        Ok(FarmHandle {
            events,
            control,
            stop,
            thread: Some(thread),
        })
    }
}

struct ActorState {
    seeds: Vec<u64>,
    done: HashSet<u64>,
    child: Option<Child>,
    restarts: u32,
    finished: bool,
    report: Option<ActorReport>,
    /// `finish` is in its stdin: once its seeds are done it reports and exits.
    finish_sent: bool,
}

impl ActorState {
    fn remaining(&self) -> Vec<u64> {
        self.seeds
            .iter()
            .copied()
            .filter(|s| !self.done.contains(s))
            .collect()
    }
}

struct Supervisor {
    cfg: FarmConfig,
    machine: procs::Machine,
    precision: PrecisionDecision,
    plan: EvalPlan,
    bins: Binaries,
    cpus: CpuPlan,
    nanos: u32,
    generation: u32,
    run_id: String,
    next_id: u64,
    tx: Sender<Event>,
    out: Sender<FarmEvent>,
    log: Log,
    stop: Arc<AtomicBool>,
    server: Option<Child>,
    server_restarts: u32,
    server_stats: Option<ServerStats>,
    /// SIGTERM sent to the server: its exit is the end, not a failure.
    server_stopping: bool,
    actors: Vec<ActorState>,
    barrier_at: Option<Instant>,
    ended_at: Option<Instant>,
    incidents: Vec<String>,
    interrupted: bool,
    /// The checkpoint the server answers with (a restarted server starts from it).
    serving: Serving,
    phase: Phase,
    /// Rounds published and not yet started.
    queue: VecDeque<Round>,
    /// Nothing more will be published.
    closed: bool,
    rounds_wall_s: f64,
    published: Vec<(String, u64)>,
    link: LinkState,
}

struct Serving {
    step: u64,
    dir: PathBuf,
}

/// Where the current round stands ([`Checkpoints::Rounds`]; the other kinds stay `Running`).
enum Phase {
    /// Its seeds are with the actors (`started`: when they got them).
    Running {
        started: Option<Instant>,
        env_steps: u64,
    },
    /// Its checkpoint is loading in the server.
    Loading(Round),
    /// Done, with nothing published after it yet.
    Idle,
}

/// [`Checkpoints::FollowLink`]: the load in flight, and a target that failed (not asked again).
#[derive(Default)]
struct LinkState {
    loading: Option<PathBuf>,
    failed: Option<PathBuf>,
}

const GRACE: Duration = Duration::from_secs(5);

impl Supervisor {
    fn run(
        mut self,
        rx: Receiver<Event>,
        control: Receiver<Control>,
    ) -> Result<FarmOutcome, FarmError> {
        let result = self.supervise(&rx, &control);
        self.kill_all();
        crate::shm::remove_run(&self.run_id);
        result
    }

    fn supervise(
        &mut self,
        rx: &Receiver<Event>,
        control: &Receiver<Control>,
    ) -> Result<FarmOutcome, FarmError> {
        if self.actors.iter().all(|a| a.finished) {
            return Ok(self.outcome());
        }
        self.start_server()?;
        let ticker = tick(Duration::from_millis(100));
        let mut control = Some(control);
        loop {
            select! {
                recv(control.unwrap_or(&crossbeam_channel::never())) -> c => match c {
                    Ok(Control::Publish(round, at)) => self.on_publish(round, at),
                    Ok(Control::Close) => self.on_close(),
                    // The handle is gone: nothing more can be published.
                    Err(_) => {
                        control = None;
                        self.on_close();
                    }
                },
                recv(rx) -> ev => match ev {
                    Ok(Event::Line { role, id, line }) => self.on_line(role, id, &line)?,
                    Ok(Event::Eof { role, id }) => {
                        if self.on_eof(role, id)? {
                            return Ok(self.outcome());
                        }
                    }
                    Err(_) => unreachable!("the supervisor holds a sender"),
                },
                recv(ticker) -> _ => self.on_tick(),
            }
        }
    }

    fn outcome(&self) -> FarmOutcome {
        let wall_s = match (self.barrier_at, self.ended_at) {
            _ if self.rounds() => self.rounds_wall_s,
            (Some(a), Some(b)) => (b - a).as_secs_f64(),
            (Some(a), None) => a.elapsed().as_secs_f64(),
            _ => 0.0,
        };
        let cpus = |c: &Option<procs::CpuSet>| c.as_ref().map_or("all".into(), ToString::to_string);
        FarmOutcome {
            interrupted: self.interrupted,
            wall_s,
            published: self.published.clone(),
            server: self.server_stats.clone(),
            actors: self
                .actors
                .iter()
                .filter_map(|a| a.report.clone())
                .collect(),
            restarts: Restarts {
                server: self.server_restarts,
                actors: self.actors.iter().map(|a| a.restarts).sum(),
            },
            incidents: self.incidents.clone(),
            server_cpus: if self.cpus.paired {
                format!("{}, loop w on the w-th", self.cpus.allowed)
            } else {
                cpus(&self.cpus.server)
            },
            actor_cpus: if self.cpus.paired {
                "each beside its loop".into()
            } else {
                cpus(&self.cpus.actors)
            },
            allowed_cpus: self.cpus.allowed.len(),
            serve_loops: self.cpus.loops,
            cpus_contended: self.cpus.contended,
            machine: self.machine.clone(),
            precision: self.precision.clone(),
        }
    }

    fn rounds(&self) -> bool {
        self.plan.checkpoints == Checkpoints::Rounds
    }

    fn id(&mut self) -> u64 {
        self.next_id += 1;
        self.next_id
    }

    fn start_server(&mut self) -> Result<(), FarmError> {
        let c = &self.cfg;
        let mut cmd = Command::new(&self.bins.server);
        cmd.arg("--checkpoint").arg(&self.serving.dir);
        cmd.args([
            "--run-id",
            &self.run_id,
            "--actors",
            &c.actors.to_string(),
            "--envs-per-actor",
            &c.envs_per_actor.to_string(),
        ]);
        cmd.args([
            "--max-batch",
            &c.max_batch.to_string(),
            "--max-wait-us",
            &c.batching().max_wait_us.to_string(),
        ]);
        cmd.args([
            "--waypoints",
            c.waypoints.as_str(),
            "--threads",
            &c.server_threads.to_string(),
            "--workers",
            &self.cpus.loops.to_string(),
        ]);
        cmd.args([
            "--spin-us",
            &c.batching().server_spin_us.to_string(),
            "--precision",
            self.precision.precision.as_str(),
        ]);
        if c.null_model {
            cmd.arg("--null-model");
        }
        if !c.server_warm_up {
            cmd.arg("--no-warm-up");
        }
        // Read by libgomp when libtorch starts its pool, so it must be in the environment.
        cmd.env("GOMP_SPINCOUNT", c.server_omp_spincount.to_string());
        if let Some(cpus) = &self.cpus.server {
            cmd.args(["--cpus", &cpus.to_string()]);
        }
        if self.cpus.paired {
            cmd.args(["--worker-cpus", &self.cpus.allowed.to_string()]);
        }
        let id = self.id();
        self.server = Some(Child::spawn(
            cmd,
            Role::Server,
            id,
            self.tx.clone(),
            self.log.clone(),
        )?);
        Ok(())
    }

    fn start_actor(&mut self, i: usize) -> Result<(), FarmError> {
        let c = &self.cfg;
        // Rounds: envs for a whole share of the episodes, whatever is left of this round.
        let work = if self.rounds() {
            c.episodes.div_ceil(c.actors.max(1))
        } else {
            self.actors[i].remaining().len()
        };
        let envs = c.envs_per_actor.min(work.max(1));
        let mut cmd = Command::new(&self.bins.actor);
        cmd.args([
            "--run-id",
            &self.run_id,
            "--actor",
            &i.to_string(),
            "--worker",
            &shm_schema::worker_of(i, self.cpus.loops).to_string(),
            "--task",
            &self.plan.task,
        ]);
        cmd.args([
            "--first-slot",
            &(i * c.envs_per_actor).to_string(),
            "--envs",
            &envs.to_string(),
        ]);
        cmd.args([
            "--crtg-divisor",
            &self.plan.crtg_divisor.to_string(),
            "--spin-us",
            &c.batching().actor_spin_us.to_string(),
        ]);
        cmd.args([
            "--timeout-s",
            &c.answer_timeout_s.to_string(),
            "--trace-steps",
            &c.trace_steps.to_string(),
            "--env-backend",
            c.env_backend.as_str(),
        ]);
        if let Some(cpus) = self.cpus.actor_cpus(i) {
            cmd.args(["--cpus", &cpus.to_string()]);
        }
        if let Some(f) = &self.plan.frame {
            cmd.args(["--frame", f]);
        }
        if !self.plan.omega.is_empty() {
            cmd.arg(format!(
                "--omega={}",
                self.plan
                    .omega
                    .iter()
                    .map(|x| x.to_string())
                    .collect::<Vec<_>>()
                    .join(",")
            ));
        }
        if self.plan.decrement_crtg {
            cmd.arg("--decrement-crtg");
        }
        if c.batching().wake_per_pass {
            cmd.arg("--wake-per-pass");
        }
        let id = self.id();
        self.actors[i].child = Some(Child::spawn(
            cmd,
            Role::Actor(i as u32),
            id,
            self.tx.clone(),
            self.log.clone(),
        )?);
        Ok(())
    }

    fn is_current(&self, role: Role, id: u64) -> bool {
        let child = match role {
            Role::Server => self.server.as_ref(),
            Role::Actor(i) => self.actors.get(i as usize).and_then(|a| a.child.as_ref()),
        };
        child.is_some_and(|c| c.id == id)
    }

    fn on_line(&mut self, role: Role, id: u64, line: &str) -> Result<(), FarmError> {
        match role {
            Role::Server => {
                if !self.is_current(role, id) {
                    return Ok(());
                }
                let Some(msg) = from_line::<ServerMessage>(line) else {
                    return Ok(());
                };
                let server = self.server.as_mut().expect("current");
                server.last_beat = Instant::now();
                match msg {
                    ServerMessage::Ready => {
                        server.ready = true;
                        // A server restarted while loading: ask again.
                        if let Phase::Loading(r) = &self.phase {
                            let dir = r.checkpoint.clone();
                            self.load(&dir);
                        }
                        self.link.loading = None;
                        for i in 0..self.actors.len() {
                            if !self.actors[i].finished && self.actors[i].child.is_none() {
                                self.start_actor(i)?;
                            }
                        }
                    }
                    ServerMessage::Heartbeat { .. } => {}
                    ServerMessage::Swapped(swap) => {
                        self.on_swapped(swap.step, PathBuf::from(swap.dir))
                    }
                    ServerMessage::SwapFailed { dir, error } => {
                        self.on_swap_failed(PathBuf::from(dir), error)
                    }
                    ServerMessage::Stats(s) => self.server_stats = Some(s),
                }
            }
            Role::Actor(i) => {
                let i = i as usize;
                let Some(msg) = from_line::<ActorMessage>(line) else {
                    return Ok(());
                };
                // An episode that ended is done, whichever incarnation ran it: the lines of a
                // killed actor that were already in the pipe still count, once.
                if let ActorMessage::Episode(r) = msg {
                    let a = &mut self.actors[i];
                    if a.seeds.contains(&r.seed) && a.done.insert(r.seed) {
                        if let Phase::Running { env_steps, .. } = &mut self.phase {
                            *env_steps += r.length as u64;
                        }
                        let _ = self.out.send(FarmEvent::Episode(r));
                        self.round_done_if_complete();
                    }
                    if let Some(c) = self.actors[i].child.as_mut().filter(|c| c.id == id) {
                        c.last_beat = Instant::now();
                    }
                    return Ok(());
                }
                if !self.is_current(role, id) {
                    return Ok(());
                }
                let a = &mut self.actors[i];
                let child = a.child.as_mut().expect("current");
                child.last_beat = Instant::now();
                match msg {
                    ActorMessage::Ready => {
                        child.ready = true;
                        if self.barrier_at.is_some() {
                            self.hand_out(i);
                        } else {
                            self.release_barrier_if_all_ready();
                        }
                    }
                    ActorMessage::Report(r) => a.report = Some(r),
                    ActorMessage::Heartbeat { .. } | ActorMessage::Episode(_) => {}
                }
            }
        }
        Ok(())
    }

    /// Gives actor `i` what is left of its share of the round; with one checkpoint, `finish`
    /// goes with it (it is read once the seeds are done).
    fn hand_out(&mut self, i: usize) {
        let rounds = self.rounds();
        let a = &mut self.actors[i];
        let seeds = a.remaining();
        let Some(c) = a.child.as_mut().filter(|c| c.ready) else {
            return;
        };
        // Its heartbeat deadline starts now: an actor waiting for work sends none.
        c.last_beat = Instant::now();
        c.tell(&to_line(&ActorCommand::Run { seeds }));
        if !rounds || a.finish_sent {
            c.tell(&to_line(&ActorCommand::Finish));
            a.finish_sent = true;
        }
    }

    /// All at once, so that start-up stays out of the measured throughput.
    fn release_barrier_if_all_ready(&mut self) {
        let waiting = |a: &ActorState| !a.finished && a.child.as_ref().is_none_or(|c| !c.ready);
        if self.actors.iter().any(waiting) {
            return;
        }
        self.barrier_at = Some(Instant::now());
        if let Phase::Running { started, .. } = &mut self.phase {
            *started = Some(Instant::now());
        }
        for i in 0..self.actors.len() {
            self.hand_out(i);
        }
        self.round_done_if_complete();
    }

    fn load(&mut self, dir: &std::path::Path) {
        self.published
            .push((dir.display().to_string(), monotonic_ns()));
        if let Some(s) = self.server.as_mut().filter(|s| s.ready) {
            s.tell(&to_line(&ServerCommand::Load {
                dir: dir.display().to_string(),
            }));
        }
    }

    fn on_publish(&mut self, round: Round, at: u64) {
        self.published
            .push((round.checkpoint.display().to_string(), at));
        self.queue.push_back(round);
        if matches!(self.phase, Phase::Idle) {
            self.next_round();
        }
    }

    fn on_close(&mut self) {
        self.closed = true;
        if matches!(self.phase, Phase::Idle) {
            self.next_round();
        }
    }

    /// Rounds: the round in progress is over when every actor's share is done.
    fn round_done_if_complete(&mut self) {
        let Phase::Running {
            started: Some(started),
            env_steps,
        } = self.phase
        else {
            return;
        };
        if !self.rounds() || self.actors.iter().any(|a| !a.remaining().is_empty()) {
            return;
        }
        let wall_s = started.elapsed().as_secs_f64();
        self.rounds_wall_s += wall_s;
        let _ = self.out.send(FarmEvent::RoundDone {
            step: self.serving.step,
            wall_s,
            env_steps,
        });
        self.phase = Phase::Idle;
        self.next_round();
    }

    /// Rounds: load the next published checkpoint, or, once closed, let the actors finish.
    fn next_round(&mut self) {
        if let Some(round) = self.queue.pop_front() {
            let dir = round.checkpoint.clone();
            self.phase = Phase::Loading(round);
            self.load(&dir);
        } else if self.closed {
            self.phase = Phase::Idle;
            for i in 0..self.actors.len() {
                let a = &mut self.actors[i];
                a.finish_sent = true;
                match a.child.as_mut() {
                    Some(c) => {
                        c.tell(&to_line(&ActorCommand::Finish));
                    }
                    None => a.finished = true,
                }
            }
            self.stop_server_if_all_finished();
        } else {
            self.phase = Phase::Idle;
        }
    }

    fn on_swapped(&mut self, step: u64, dir: PathBuf) {
        match std::mem::replace(&mut self.phase, Phase::Idle) {
            Phase::Loading(round) if round.checkpoint == dir => {
                if round.step != step {
                    self.incidents.push(format!(
                        "{} was published as step {} but is step {step}",
                        dir.display(),
                        round.step
                    ));
                }
                self.serving = Serving { step, dir };
                let shares = control::split(&round.seeds, self.actors.len());
                for (a, seeds) in self.actors.iter_mut().zip(shares) {
                    a.seeds = seeds;
                    a.done.clear();
                }
                self.phase = Phase::Running {
                    started: Some(Instant::now()),
                    env_steps: 0,
                };
                for i in 0..self.actors.len() {
                    self.hand_out(i);
                }
                self.round_done_if_complete();
            }
            other => {
                // Following a link (or a stale answer): serve on.
                self.phase = other;
                self.link.loading = None;
                self.serving = Serving { step, dir };
            }
        }
    }

    fn on_swap_failed(&mut self, dir: PathBuf, error: String) {
        let step = match &self.phase {
            Phase::Loading(r) if r.checkpoint == dir => r.step,
            _ => 0,
        };
        self.incidents
            .push(format!("swap to {} failed: {error}", dir.display()));
        let _ = self.out.send(FarmEvent::SwapFailed {
            step,
            dir: dir.display().to_string(),
            error,
        });
        if matches!(self.phase, Phase::Loading(_)) {
            self.next_round();
        } else {
            self.link = LinkState {
                loading: None,
                failed: Some(dir),
            };
        }
    }

    /// Every actor is done: SIGTERM the server, whose stats line and exit end the farm.
    fn stop_server_if_all_finished(&mut self) {
        if !self.actors.iter().all(|a| a.finished) {
            return;
        }
        self.ended_at.get_or_insert_with(Instant::now);
        if let Some(s) = self.server.as_ref().filter(|_| !self.interrupted) {
            self.server_stopping = true;
            s.signal(libc::SIGTERM);
        }
    }

    /// A child's stdout closed. True when the farm is done.
    fn on_eof(&mut self, role: Role, id: u64) -> Result<bool, FarmError> {
        if !self.is_current(role, id) {
            return Ok(false);
        }
        match role {
            Role::Server => {
                let mut server = self.server.take().expect("current");
                let status = server.reap(GRACE);
                if self.server_stopping || self.interrupted {
                    return Ok(self.actors.iter().all(|a| a.child.is_none()));
                }
                let reason = server
                    .killed_because
                    .clone()
                    .unwrap_or_else(|| format!("exited with {}", describe(status)));
                self.restart_server(reason, server.stderr_tail())?;
            }
            Role::Actor(i) => {
                let i = i as usize;
                let mut child = self.actors[i].child.take().expect("current");
                let status = child.reap(GRACE);
                let a = &mut self.actors[i];
                if (a.finish_sent && a.remaining().is_empty()) || self.interrupted {
                    a.finished = true;
                } else {
                    let left = a.remaining().len();
                    let reason = child.killed_because.clone().unwrap_or_else(|| {
                        format!("exited with {} with {left} episodes left", describe(status))
                    });
                    // Never ready and saying why (a bad task, a missing venv): a restart would fail
                    // the same way.
                    let said_why = !child.ready
                        && child.killed_because.is_none()
                        && child.stderr_tail().contains("error:");
                    if a.restarts >= self.cfg.max_restarts || said_why {
                        return Err(FarmError::ChildFailed {
                            who: child.role.to_string(),
                            restarts: a.restarts,
                            reason,
                            stderr: child.stderr_tail(),
                        });
                    }
                    a.restarts += 1;
                    self.note(&child.role.to_string(), reason);
                    if self.server.as_ref().is_some_and(|s| s.ready) {
                        self.start_actor(i)?;
                    }
                }
                if self.actors.iter().all(|a| a.finished) {
                    self.ended_at.get_or_insert_with(Instant::now);
                    if self.interrupted {
                        return Ok(self.server.is_none());
                    }
                    self.stop_server_if_all_finished();
                }
            }
        }
        Ok(false)
    }

    fn note(&mut self, who: &str, reason: String) {
        self.incidents.push(format!("{who}: {reason}"));
        let _ = self.out.send(FarmEvent::Restarted {
            who: who.to_string(),
            reason,
        });
    }

    /// A new server under a new run id, and every unfinished actor restarted against it.
    fn restart_server(&mut self, reason: String, stderr: String) -> Result<(), FarmError> {
        if self.server_restarts >= self.cfg.max_restarts
            || self.barrier_at.is_none() && self.server_restarts > 0
        {
            return Err(FarmError::ChildFailed {
                who: "server".into(),
                restarts: self.server_restarts,
                reason,
                stderr,
            });
        }
        if self.barrier_at.is_none() && stderr.contains("error:") {
            // It failed before serving anything, saying why (a bad checkpoint, a bad flag):
            // another start would fail the same way.
            return Err(FarmError::ChildFailed {
                who: "server".into(),
                restarts: 0,
                reason,
                stderr,
            });
        }
        self.server_restarts += 1;
        self.note("server", reason);
        for a in &mut self.actors {
            if let Some(mut c) = a.child.take() {
                c.signal(libc::SIGKILL);
                c.reap(GRACE);
            }
        }
        crate::shm::remove_run(&self.run_id);
        self.generation += 1;
        self.run_id = crate::shm::run_id(self.nanos, self.generation);
        self.start_server()
    }

    fn on_tick(&mut self) {
        if !self.interrupted && (self.stop.load(Ordering::SeqCst) || crate::signals::interrupted())
        {
            self.interrupted = true;
            self.ended_at.get_or_insert_with(Instant::now);
            for c in self
                .actors
                .iter()
                .filter_map(|a| a.child.as_ref())
                .chain(self.server.as_ref())
            {
                c.signal(libc::SIGTERM);
            }
        }
        let startup = Duration::from_secs_f64(self.cfg.startup_timeout_s);
        let heartbeat = Duration::from_secs_f64(self.cfg.heartbeat_timeout_s);
        // An actor waiting at the barrier sends no heartbeat: its deadline is the start-up one.
        let barrier_open = self.barrier_at.is_some();
        let check = |c: &mut Child, beats: bool| {
            if c.killed_because.is_some() {
                return;
            }
            if !c.ready && c.started.elapsed() > startup {
                c.kill_because(format!(
                    "not ready within farm.startup_timeout_s = {} s",
                    startup.as_secs_f64()
                ));
            } else if c.ready && beats && c.last_beat.elapsed() > heartbeat {
                c.kill_because(format!(
                    "no heartbeat for {:.1} s (hung or stopped; farm.heartbeat_timeout_s = {})",
                    c.last_beat.elapsed().as_secs_f64(),
                    heartbeat.as_secs_f64()
                ));
            }
        };
        if let Some(s) = self.server.as_mut() {
            if !self.server_stopping {
                check(s, true);
            }
        }
        for a in &mut self.actors {
            // An actor between rounds waits for work and sends no heartbeat.
            let busy = !a.remaining().is_empty() || a.finish_sent;
            if let Some(c) = a.child.as_mut() {
                check(c, barrier_open && busy);
            }
        }
        self.follow_link();
    }

    /// [`Checkpoints::FollowLink`]: ask for the link's target when it moves.
    fn follow_link(&mut self) {
        let Checkpoints::FollowLink(run) = &self.plan.checkpoints else {
            return;
        };
        if self.link.loading.is_some() || !self.server.as_ref().is_some_and(|s| s.ready) {
            return;
        }
        let resolve = |p: PathBuf| p.canonicalize().unwrap_or(p);
        let Ok(target) = std::fs::read_link(run.join("checkpoint")).map(|t| resolve(run.join(t)))
        else {
            return;
        };
        if target == resolve(self.serving.dir.clone()) || self.link.failed.as_ref() == Some(&target)
        {
            return;
        }
        self.link.loading = Some(target.clone());
        self.published
            .push((target.display().to_string(), monotonic_ns()));
        self.load(&target);
    }

    fn kill_all(&mut self) {
        for c in self
            .actors
            .iter_mut()
            .filter_map(|a| a.child.as_mut())
            .chain(self.server.as_mut())
        {
            c.signal(libc::SIGKILL);
            c.reap(GRACE);
        }
    }
}
