//! The supervisor: starts the server and the actors, holds the start barrier, hands each actor
//! its episode seeds, streams episodes to the caller as they end, and restarts what fails.
//!
//! One thread, one `select!` over the children's lines, the handle's rounds and a 100 ms tick
//! (deadlines, stop requests). The thread owns the processes and does what it is told by the
//! farm's state (`crate::state`), which takes every decision without touching a process. What
//! they do with each failure:
//! - an actor that exits before its seeds are done, or misses its start-up deadline or its
//!   heartbeat (hung, or stopped), is killed if need be and restarted with the seeds it had
//!   not finished, up to `farm.max_restarts` times;
//! - a server that exits or stops beating is restarted from the checkpoint under a new run id
//!   (fresh services, its predecessor's files removed), and the actors are restarted against
//!   it with their unfinished seeds: the episodes in flight rerun, the finished ones stand;
//! - an episode is done once its record arrives, from whichever incarnation, and never twice;
//! - SIGINT, SIGTERM ([`procs::signals`]) or [`FarmHandle::stop`] stop every child, and the
//!   outcome says the run was interrupted.
//!
//! Which checkpoints it serves ([`Checkpoints`]) is the supervisor's to decide too: it asks the
//! server for each one on its stdin, so a restarted server starts from the checkpoint being
//! served, and rounds of episodes never straddle two checkpoints.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use control::{from_line, to_line};
use control::{
    ActorMessage, ActorReport, EpisodeRecord, PrecisionDecision, ServerCommand, ServerMessage,
    ServerStats,
};
use crossbeam_channel::{select, tick, unbounded, Receiver, Sender};
use serde::Serialize;
use shm_schema::monotonic_ns;

use crate::child::{describe, Child, Event, Log, Role};
use crate::config::{AutoOr, FarmConfig};
use crate::cpus::CpuPlan;
use crate::error::{io_at, FarmError};
use crate::state::{Action, FarmState};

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
        let exe = std::env::current_exe().map_err(|cause| FarmError::Spawn {
            what: "the farm (locating its own binary)".into(),
            cause,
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
#[derive(Debug, Clone, PartialEq)]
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
        let (tx, rx) = unbounded();
        let sup = Supervisor {
            state: FarmState::new(&config, &plan),
            actors: (0..config.actors).map(|_| None).collect(),
            machine,
            precision,
            run_id: crate::shm::run_id(nanos, 0),
            cfg: config,
            plan,
            bins: binaries,
            cpus,
            nanos,
            generation: 0,
            tx,
            out,
            log,
            stop: stop.clone(),
            server: None,
            published: vec![],
        };
        let thread = std::thread::Builder::new()
            .name("farm-supervisor".into())
            // The children's death signal is tied to this thread: it lives as long as they do.
            .spawn(move || sup.run(rx, control_rx))
            .map_err(|cause| FarmError::Spawn {
                what: "the supervisor thread".into(),
                cause,
            })?;
        Ok(FarmHandle {
            events,
            control,
            stop,
            thread: Some(thread),
        })
    }
}

/// The process side: it owns the children, the channels and the clock, feeds what happens to
/// the [`FarmState`] and carries out the [`Action`]s it answers with.
struct Supervisor {
    state: FarmState,
    cfg: FarmConfig,
    machine: procs::Machine,
    precision: PrecisionDecision,
    plan: EvalPlan,
    bins: Binaries,
    cpus: CpuPlan,
    nanos: u32,
    generation: u32,
    run_id: String,
    tx: Sender<Event>,
    out: Sender<FarmEvent>,
    log: Log,
    stop: Arc<AtomicBool>,
    server: Option<Child>,
    actors: Vec<Option<Child>>,
    published: Vec<(String, u64)>,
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
        let begin = self.state.begin(Instant::now());
        if self.execute(begin)? {
            return Ok(self.outcome());
        }
        let ticker = tick(Duration::from_millis(100));
        let mut control = Some(control);
        loop {
            let actions = select! {
                recv(control.unwrap_or(&crossbeam_channel::never())) -> c => match c {
                    Ok(Control::Publish(round, at)) => {
                        self.published
                            .push((round.checkpoint.display().to_string(), at));
                        self.state.publish(round, Instant::now())
                    }
                    Ok(Control::Close) => self.state.close(Instant::now()),
                    // The handle is gone: nothing more can be published.
                    Err(_) => {
                        control = None;
                        self.state.close(Instant::now())
                    }
                },
                recv(rx) -> ev => match ev {
                    Ok(Event::Line { role, id, line }) => self.on_line(role, id, &line),
                    Ok(Event::Eof { role, id }) => self.on_eof(role, id)?,
                    Err(_) => unreachable!("the supervisor holds a sender"),
                },
                recv(ticker) -> _ => self.on_tick(),
            };
            if self.execute(actions)? {
                return Ok(self.outcome());
            }
        }
    }

    fn outcome(&self) -> FarmOutcome {
        let cpus = |c: &Option<procs::CpuSet>| c.as_ref().map_or("all".into(), ToString::to_string);
        FarmOutcome {
            interrupted: self.state.interrupted(),
            wall_s: self.state.wall_s(Instant::now()),
            published: self.published.clone(),
            server: self.state.server_stats().cloned(),
            actors: self.state.reports().cloned().collect(),
            restarts: self.state.restarts(),
            incidents: self.state.incidents().to_vec(),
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

    /// Carries out `actions` in order; true once the farm is over.
    fn execute(&mut self, actions: Vec<Action>) -> Result<bool, FarmError> {
        for action in actions {
            match action {
                Action::StartServer { id, checkpoint } => self.start_server(id, &checkpoint)?,
                Action::RestartServer { id, checkpoint } => {
                    for slot in &mut self.actors {
                        if let Some(mut c) = slot.take() {
                            c.signal(libc::SIGKILL);
                            c.reap(GRACE);
                        }
                    }
                    crate::shm::remove_run(&self.run_id);
                    self.generation += 1;
                    self.run_id = crate::shm::run_id(self.nanos, self.generation);
                    self.start_server(id, &checkpoint)?;
                }
                Action::StartActor { actor, id, envs } => self.start_actor(actor, id, envs)?,
                Action::Tell { actor, command } => {
                    if let Some(c) = self.actors.get_mut(actor).and_then(Option::as_mut) {
                        c.tell(&to_line(&command));
                    }
                }
                Action::Load { dir, send } => {
                    let dir = dir.display().to_string();
                    self.published.push((dir.clone(), monotonic_ns()));
                    if let Some(s) = self.server.as_mut().filter(|_| send) {
                        s.tell(&to_line(&ServerCommand::Load { dir }));
                    }
                }
                Action::Kill(role) => {
                    if let Some(c) = self.child(role) {
                        c.signal(libc::SIGKILL);
                    }
                }
                Action::StopServer => {
                    if let Some(s) = &self.server {
                        s.signal(libc::SIGTERM);
                    }
                }
                Action::Terminate => {
                    for c in self.actors.iter().flatten().chain(self.server.as_ref()) {
                        c.signal(libc::SIGTERM);
                    }
                }
                Action::Emit(event) => {
                    let _ = self.out.send(event);
                }
                Action::End => return Ok(true),
            }
        }
        Ok(false)
    }

    fn child(&mut self, role: Role) -> Option<&mut Child> {
        match role {
            Role::Server => self.server.as_mut(),
            Role::Actor(i) => self.actors.get_mut(i as usize)?.as_mut(),
        }
    }

    fn start_server(&mut self, id: u64, checkpoint: &Path) -> Result<(), FarmError> {
        let c = &self.cfg;
        let mut cmd = Command::new(&self.bins.server);
        cmd.arg("--checkpoint").arg(checkpoint);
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
            "--loops",
            &self.cpus.loops.to_string(),
        ]);
        cmd.args([
            "--spin-us",
            &c.batching().server_spin_us.to_string(),
            "--precision",
            self.precision.precision.as_str(),
            "--batch-shape",
            c.batch_shape.as_str(),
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
            cmd.args(["--loop-cpus", &self.cpus.allowed.to_string()]);
        }
        let child = Child::spawn(cmd, Role::Server, id, self.tx.clone(), self.log.clone())?;
        self.server = Some(child);
        self.state.spawned(Role::Server, Instant::now());
        Ok(())
    }

    fn start_actor(&mut self, i: usize, id: u64, envs: usize) -> Result<(), FarmError> {
        let c = &self.cfg;
        let mut cmd = Command::new(&self.bins.actor);
        cmd.args([
            "--run-id",
            &self.run_id,
            "--actor",
            &i.to_string(),
            "--serve-loop",
            &shm_schema::loop_of(i, self.cpus.loops).to_string(),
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
        if let AutoOr::Value(n) = c.max_episode_steps {
            cmd.args(["--max-episode-steps", &n.to_string()]);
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
        let role = Role::Actor(i as u32);
        let child = Child::spawn(cmd, role, id, self.tx.clone(), self.log.clone())?;
        self.actors[i] = Some(child);
        self.state.spawned(role, Instant::now());
        Ok(())
    }

    fn on_line(&mut self, role: Role, id: u64, line: &str) -> Vec<Action> {
        match role {
            Role::Server => from_line::<ServerMessage>(line)
                .map(|msg| self.state.on_server(id, msg, Instant::now()))
                .unwrap_or_default(),
            Role::Actor(i) => from_line::<ActorMessage>(line)
                .map(|msg| self.state.on_actor(i as usize, id, msg, Instant::now()))
                .unwrap_or_default(),
        }
    }

    /// A child's stdout closed: it is reaped, and what its exit means is the state's to say.
    fn on_eof(&mut self, role: Role, id: u64) -> Result<Vec<Action>, FarmError> {
        if !self.state.is_current(role, id) {
            return Ok(vec![]);
        }
        let slot = match role {
            Role::Server => Some(&mut self.server),
            Role::Actor(i) => self.actors.get_mut(i as usize),
        };
        let Some(mut child) = slot.and_then(Option::take) else {
            return Ok(vec![]);
        };
        let status = describe(child.reap(GRACE));
        let stderr = || child.stderr_tail();
        let now = Instant::now();
        match role {
            Role::Server => self.state.server_exited(id, &status, stderr, now),
            Role::Actor(i) => self
                .state
                .actor_exited(i as usize, id, &status, stderr, now),
        }
    }

    fn on_tick(&mut self) -> Vec<Action> {
        let mut actions = vec![];
        if self.stop.load(Ordering::SeqCst) || procs::signals::interrupted() {
            actions = self.state.interrupt(Instant::now());
        }
        actions.extend(self.state.tick(Instant::now()));
        actions.extend(self.follow_link());
        actions
    }

    /// [`Checkpoints::FollowLink`]: ask for the link's target when it moves.
    fn follow_link(&mut self) -> Vec<Action> {
        let Checkpoints::FollowLink(run) = &self.plan.checkpoints else {
            return vec![];
        };
        if !self.state.may_follow_link() {
            return vec![];
        }
        let resolve = |p: PathBuf| p.canonicalize().unwrap_or(p);
        let Ok(target) = std::fs::read_link(run.join("checkpoint")).map(|t| resolve(run.join(t)))
        else {
            return vec![];
        };
        if target == resolve(self.state.serving_dir().to_path_buf()) {
            return vec![];
        }
        self.state.follow(target)
    }

    fn kill_all(&mut self) {
        for c in self.actors.iter_mut().flatten().chain(self.server.as_mut()) {
            c.signal(libc::SIGKILL);
            c.reap(GRACE);
        }
    }
}
