//! The supervisor's decisions, kept apart from its processes: which seeds each actor still owes,
//! the start barrier, rounds of checkpoints, restarts and deadlines.
//!
//! [`FarmState`] is told what happened (a child's message, a child's exit, a published round,
//! a tick of the clock), each with the instant it happened, and answers with the [`Action`]s the
//! supervisor carries out on its processes, in order. It reads no clock, spawns nothing and
//! writes to no pipe, so each of its paths is tested below without a process.
//!
//! Children are known by incarnation: every start gets a fresh id, and whatever arrives from an
//! id that is no longer current (the lines and the exit of a child that was replaced) changes
//! nothing, except an episode, which is done whichever incarnation ran it, and never twice.

use std::collections::{HashSet, VecDeque};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use control::{ActorCommand, ActorMessage, ActorReport, ServerMessage, ServerStats};

use crate::child::Role;
use crate::config::FarmConfig;
use crate::error::FarmError;
use crate::supervisor::{Checkpoints, EvalPlan, FarmEvent, Restarts, Round};

/// What the supervisor is to do to its processes.
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum Action {
    /// Start the server as incarnation `id`, serving `checkpoint`.
    StartServer { id: u64, checkpoint: PathBuf },
    /// The server died: kill every actor, remove the run's shared memory, take a new run id
    /// (fresh services) and start the server as incarnation `id`, serving `checkpoint`.
    RestartServer { id: u64, checkpoint: PathBuf },
    /// Start actor `actor` as incarnation `id` with `envs` environments.
    StartActor { actor: usize, id: u64, envs: usize },
    /// Write `command` to the actor's stdin.
    Tell { actor: usize, command: ActorCommand },
    /// Record that `dir` was asked for now; `send`: write `load` to the server (a server that
    /// is not ready yet is asked once it is).
    Load { dir: PathBuf, send: bool },
    /// SIGKILL the child: it missed a deadline (the reason is kept for its exit).
    Kill(Role),
    /// SIGTERM the server: every actor is done, and its stats line and exit end the farm.
    StopServer,
    /// SIGTERM every child: the farm was interrupted.
    Terminate,
    /// Hand this to the caller.
    Emit(FarmEvent),
    /// The farm is over.
    End,
}

/// The deadlines and limits of `[farm]` that the decisions need.
struct Limits {
    actors: usize,
    episodes: usize,
    envs_per_actor: usize,
    max_restarts: u32,
    startup: Duration,
    heartbeat: Duration,
}

/// One start of a child.
struct Incarnation {
    id: u64,
    started: Instant,
    last_beat: Instant,
    ready: bool,
    /// Why it was killed, if a deadline killed it.
    killed_because: Option<String>,
}

impl Incarnation {
    fn new(id: u64, now: Instant) -> Incarnation {
        Incarnation {
            id,
            started: now,
            last_beat: now,
            ready: false,
            killed_because: None,
        }
    }

    /// Why it is to be killed now, if a deadline has passed. `beats`: it is expected to send
    /// heartbeats (a child waiting for work sends none).
    fn overdue(&self, now: Instant, limits: &Limits, beats: bool) -> Option<String> {
        if self.killed_because.is_some() {
            return None;
        }
        let silent = now.saturating_duration_since(self.last_beat);
        if !self.ready && now.saturating_duration_since(self.started) > limits.startup {
            Some(format!(
                "not ready within farm.startup_timeout_s = {} s",
                limits.startup.as_secs_f64()
            ))
        } else if self.ready && beats && silent > limits.heartbeat {
            Some(format!(
                "no heartbeat for {:.1} s (hung or stopped; farm.heartbeat_timeout_s = {})",
                silent.as_secs_f64(),
                limits.heartbeat.as_secs_f64()
            ))
        } else {
            None
        }
    }
}

struct ActorState {
    /// Its share of the current round (with one checkpoint: of the whole run).
    seeds: Vec<u64>,
    done: HashSet<u64>,
    child: Option<Incarnation>,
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

/// Everything the supervisor knows about its farm, and every decision it takes.
pub(crate) struct FarmState {
    limits: Limits,
    /// [`Checkpoints::Rounds`].
    rounds: bool,
    next_id: u64,
    server: Option<Incarnation>,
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
    link: LinkState,
}

/// Seconds of `[farm]` as a deadline; one too large for a `Duration` never passes.
fn seconds(s: f64) -> Duration {
    Duration::try_from_secs_f64(s).unwrap_or(Duration::MAX)
}

impl FarmState {
    /// A farm about to run `plan` under `cfg` (whose checks it has passed).
    pub fn new(cfg: &FarmConfig, plan: &EvalPlan) -> FarmState {
        let rounds = plan.checkpoints == Checkpoints::Rounds;
        let actors = control::split(&plan.seeds, cfg.actors)
            .into_iter()
            .map(|seeds| ActorState {
                // Rounds: an actor without a share of the first round has some of the next.
                finished: seeds.is_empty() && !rounds,
                seeds,
                done: HashSet::new(),
                child: None,
                restarts: 0,
                report: None,
                finish_sent: false,
            })
            .collect();
        FarmState {
            limits: Limits {
                actors: cfg.actors,
                episodes: cfg.episodes,
                envs_per_actor: cfg.envs_per_actor,
                max_restarts: cfg.max_restarts,
                startup: seconds(cfg.startup_timeout_s),
                heartbeat: seconds(cfg.heartbeat_timeout_s),
            },
            rounds,
            next_id: 0,
            server: None,
            server_restarts: 0,
            server_stats: None,
            server_stopping: false,
            actors,
            barrier_at: None,
            ended_at: None,
            incidents: vec![],
            interrupted: false,
            serving: Serving {
                step: plan.step,
                dir: plan.checkpoint.clone(),
            },
            phase: Phase::Running {
                started: None,
                env_steps: 0,
            },
            queue: VecDeque::new(),
            closed: false,
            rounds_wall_s: 0.0,
            link: LinkState::default(),
        }
    }

    /// The first actions: start the server, or end at once when no actor has anything to run.
    pub fn begin(&mut self, now: Instant) -> Vec<Action> {
        if self.actors.iter().all(|a| a.finished) {
            return vec![Action::End];
        }
        let id = self.new_incarnation(Role::Server, now);
        vec![Action::StartServer {
            id,
            checkpoint: self.serving.dir.clone(),
        }]
    }

    /// Whether `id` is `role`'s current incarnation.
    pub fn is_current(&self, role: Role, id: u64) -> bool {
        self.incarnation(role).is_some_and(|c| c.id == id)
    }

    /// `role`'s process is started: its deadlines count from `at`.
    pub fn spawned(&mut self, role: Role, at: Instant) {
        if let Some(c) = self.incarnation_mut(role) {
            c.started = at;
            c.last_beat = at;
        }
    }

    /// A message from incarnation `id` of the server.
    pub fn on_server(&mut self, id: u64, msg: ServerMessage, now: Instant) -> Vec<Action> {
        let mut acts = vec![];
        let Some(server) = self.server.as_mut().filter(|s| s.id == id) else {
            return acts;
        };
        server.last_beat = now;
        match msg {
            ServerMessage::Ready => {
                server.ready = true;
                // A server restarted while loading: ask again.
                if let Phase::Loading(r) = &self.phase {
                    let dir = r.checkpoint.clone();
                    acts.push(self.load(dir));
                }
                self.link.loading = None;
                for i in 0..self.actors.len() {
                    if !self.actors[i].finished && self.actors[i].child.is_none() {
                        acts.push(self.start_actor(i, now));
                    }
                }
            }
            ServerMessage::Heartbeat { .. } => {}
            ServerMessage::Swapped(swap) => {
                self.on_swapped(swap.step, PathBuf::from(swap.dir), now, &mut acts)
            }
            ServerMessage::SwapFailed { dir, error } => {
                self.on_swap_failed(PathBuf::from(dir), error, now, &mut acts)
            }
            ServerMessage::Stats(s) => self.server_stats = Some(s),
        }
        acts
    }

    /// A message from incarnation `id` of actor `i`.
    pub fn on_actor(&mut self, i: usize, id: u64, msg: ActorMessage, now: Instant) -> Vec<Action> {
        let mut acts = vec![];
        let Some(a) = self.actors.get_mut(i) else {
            return acts;
        };
        // An episode that ended is done, whichever incarnation ran it: the lines of a killed
        // actor that were already in the pipe still count, once.
        if let ActorMessage::Episode(r) = msg {
            if a.seeds.contains(&r.seed) && a.done.insert(r.seed) {
                if let Phase::Running { env_steps, .. } = &mut self.phase {
                    *env_steps += r.length as u64;
                }
                acts.push(Action::Emit(FarmEvent::Episode(r)));
                self.round_done_if_complete(now, &mut acts);
            }
            if let Some(c) = self.actors[i].child.as_mut().filter(|c| c.id == id) {
                c.last_beat = now;
            }
            return acts;
        }
        let Some(child) = a.child.as_mut().filter(|c| c.id == id) else {
            return acts;
        };
        child.last_beat = now;
        match msg {
            ActorMessage::Ready => {
                child.ready = true;
                if self.barrier_at.is_some() {
                    self.hand_out(i, now, &mut acts);
                } else {
                    self.release_barrier_if_all_ready(now, &mut acts);
                }
            }
            ActorMessage::Report(r) => a.report = Some(r),
            ActorMessage::Heartbeat { .. } | ActorMessage::Episode(_) => {}
        }
        acts
    }

    /// Incarnation `id` of the server exited (`status`: how, as [`crate::child::describe`]
    /// says it). `stderr` gives the end of its stderr, read only where a decision needs it.
    pub fn server_exited(
        &mut self,
        id: u64,
        status: &str,
        stderr: impl Fn() -> String,
        now: Instant,
    ) -> Result<Vec<Action>, FarmError> {
        if !self.is_current(Role::Server, id) {
            return Ok(vec![]);
        }
        let Some(server) = self.server.take() else {
            return Ok(vec![]);
        };
        if self.server_stopping || self.interrupted {
            let gone = self.actors.iter().all(|a| a.child.is_none());
            return Ok(if gone { vec![Action::End] } else { vec![] });
        }
        let reason = server
            .killed_because
            .unwrap_or_else(|| format!("exited with {status}"));
        self.restart_server(reason, stderr, now)
    }

    /// Incarnation `id` of actor `i` exited; as [`FarmState::server_exited`].
    pub fn actor_exited(
        &mut self,
        i: usize,
        id: u64,
        status: &str,
        stderr: impl Fn() -> String,
        now: Instant,
    ) -> Result<Vec<Action>, FarmError> {
        let role = Role::Actor(i as u32);
        if !self.is_current(role, id) {
            return Ok(vec![]);
        }
        let mut acts = vec![];
        let interrupted = self.interrupted;
        let a = &mut self.actors[i];
        let Some(child) = a.child.take() else {
            return Ok(acts);
        };
        if (a.finish_sent && a.remaining().is_empty()) || interrupted {
            a.finished = true;
        } else {
            let left = a.remaining().len();
            let killed = child.killed_because.is_some();
            let reason = child
                .killed_because
                .unwrap_or_else(|| format!("exited with {status} with {left} episodes left"));
            // Never ready and saying why (a bad task, a missing venv): a restart would fail the
            // same way.
            let said_why = !child.ready && !killed && stderr().contains("error:");
            if a.restarts >= self.limits.max_restarts || said_why {
                return Err(FarmError::ChildFailed {
                    who: role.to_string(),
                    restarts: a.restarts,
                    reason,
                    stderr: stderr(),
                });
            }
            a.restarts += 1;
            acts.push(self.note(&role.to_string(), reason));
            if self.server.as_ref().is_some_and(|s| s.ready) {
                acts.push(self.start_actor(i, now));
            }
        }
        if self.actors.iter().all(|a| a.finished) {
            self.ended_at.get_or_insert(now);
            if self.interrupted {
                if self.server.is_none() {
                    acts.push(Action::End);
                }
                return Ok(acts);
            }
            self.stop_server_if_all_finished(now, &mut acts);
        }
        Ok(acts)
    }

    /// [`Checkpoints::Rounds`]: `round` was published; it runs once the rounds before it are
    /// done.
    pub fn publish(&mut self, round: Round, now: Instant) -> Vec<Action> {
        let mut acts = vec![];
        self.queue.push_back(round);
        if matches!(self.phase, Phase::Idle) {
            self.next_round(now, &mut acts);
        }
        acts
    }

    /// [`Checkpoints::Rounds`]: nothing more will be published.
    pub fn close(&mut self, now: Instant) -> Vec<Action> {
        let mut acts = vec![];
        self.closed = true;
        if matches!(self.phase, Phase::Idle) {
            self.next_round(now, &mut acts);
        }
        acts
    }

    /// A stop was asked for (a signal, [`crate::FarmHandle::stop`]): every child is told to
    /// stop, and none is restarted.
    pub fn interrupt(&mut self, now: Instant) -> Vec<Action> {
        if self.interrupted {
            return vec![];
        }
        self.interrupted = true;
        self.ended_at.get_or_insert(now);
        vec![Action::Terminate]
    }

    /// The clock reached `now`: each child past a deadline is killed (and restarted on its
    /// exit, with the deadline as its reason).
    pub fn tick(&mut self, now: Instant) -> Vec<Action> {
        let mut acts = vec![];
        let limits = &self.limits;
        if let Some(s) = self.server.as_mut().filter(|_| !self.server_stopping) {
            if let Some(why) = s.overdue(now, limits, true) {
                s.killed_because = Some(why);
                acts.push(Action::Kill(Role::Server));
            }
        }
        // An actor waiting at the barrier sends no heartbeat: its deadline is the start-up one.
        let barrier_open = self.barrier_at.is_some();
        for (i, a) in self.actors.iter_mut().enumerate() {
            // An actor between rounds waits for work and sends no heartbeat.
            let busy = !a.remaining().is_empty() || a.finish_sent;
            let Some(c) = a.child.as_mut() else {
                continue;
            };
            if let Some(why) = c.overdue(now, limits, barrier_open && busy) {
                c.killed_because = Some(why);
                acts.push(Action::Kill(Role::Actor(i as u32)));
            }
        }
        acts
    }

    /// [`Checkpoints::FollowLink`]: whether to look where the link points (no load is in
    /// flight, and the server is ready to be asked).
    pub fn may_follow_link(&self) -> bool {
        self.link.loading.is_none() && self.server.as_ref().is_some_and(|s| s.ready)
    }

    /// The checkpoint being served.
    pub fn serving_dir(&self) -> &Path {
        &self.serving.dir
    }

    /// [`Checkpoints::FollowLink`]: the link points at `target`, which is not being served.
    pub fn follow(&mut self, target: PathBuf) -> Vec<Action> {
        if self.link.failed.as_ref() == Some(&target) {
            return vec![];
        }
        self.link.loading = Some(target.clone());
        vec![self.load(target)]
    }

    /// Stopped by [`FarmState::interrupt`].
    pub fn interrupted(&self) -> bool {
        self.interrupted
    }

    /// Seconds from the start barrier to the last actor's end (or to `now`, if not over);
    /// rounds: their wall times added up.
    pub fn wall_s(&self, now: Instant) -> f64 {
        if self.rounds {
            return self.rounds_wall_s;
        }
        match (self.barrier_at, self.ended_at) {
            (Some(a), Some(b)) => b.saturating_duration_since(a).as_secs_f64(),
            (Some(a), None) => now.saturating_duration_since(a).as_secs_f64(),
            _ => 0.0,
        }
    }

    /// Restarts so far.
    pub fn restarts(&self) -> Restarts {
        Restarts {
            server: self.server_restarts,
            actors: self.actors.iter().map(|a| a.restarts).sum(),
        }
    }

    /// Each restart and failed swap, with why.
    pub fn incidents(&self) -> &[String] {
        &self.incidents
    }

    /// The server's last statistics.
    pub fn server_stats(&self) -> Option<&ServerStats> {
        self.server_stats.as_ref()
    }

    /// Each actor's last report (none for an actor that sent none).
    pub fn reports(&self) -> impl Iterator<Item = &ActorReport> {
        self.actors.iter().filter_map(|a| a.report.as_ref())
    }

    fn incarnation(&self, role: Role) -> Option<&Incarnation> {
        match role {
            Role::Server => self.server.as_ref(),
            Role::Actor(i) => self.actors.get(i as usize)?.child.as_ref(),
        }
    }

    fn incarnation_mut(&mut self, role: Role) -> Option<&mut Incarnation> {
        match role {
            Role::Server => self.server.as_mut(),
            Role::Actor(i) => self.actors.get_mut(i as usize)?.child.as_mut(),
        }
    }

    /// A fresh incarnation of `role`, current from now on.
    fn new_incarnation(&mut self, role: Role, now: Instant) -> u64 {
        self.next_id += 1;
        let c = Some(Incarnation::new(self.next_id, now));
        match role {
            Role::Server => self.server = c,
            Role::Actor(i) => self.actors[i as usize].child = c,
        }
        self.next_id
    }

    fn start_actor(&mut self, i: usize, now: Instant) -> Action {
        let l = &self.limits;
        // Rounds: envs for a whole share of the episodes, whatever is left of this round.
        let work = if self.rounds {
            l.episodes.div_ceil(l.actors.max(1))
        } else {
            self.actors[i].remaining().len()
        };
        let envs = l.envs_per_actor.min(work.max(1));
        let id = self.new_incarnation(Role::Actor(i as u32), now);
        Action::StartActor { actor: i, id, envs }
    }

    fn load(&self, dir: PathBuf) -> Action {
        let send = self.server.as_ref().is_some_and(|s| s.ready);
        Action::Load { dir, send }
    }

    fn note(&mut self, who: &str, reason: String) -> Action {
        self.incidents.push(format!("{who}: {reason}"));
        Action::Emit(FarmEvent::Restarted {
            who: who.to_string(),
            reason,
        })
    }

    /// Gives actor `i` what is left of its share of the round; with one checkpoint, `finish`
    /// goes with it (it is read once the seeds are done).
    fn hand_out(&mut self, i: usize, now: Instant, acts: &mut Vec<Action>) {
        let rounds = self.rounds;
        let a = &mut self.actors[i];
        let seeds = a.remaining();
        let Some(c) = a.child.as_mut().filter(|c| c.ready) else {
            return;
        };
        // Its heartbeat deadline starts now: an actor waiting for work sends none.
        c.last_beat = now;
        acts.push(Action::Tell {
            actor: i,
            command: ActorCommand::Run { seeds },
        });
        if !rounds || a.finish_sent {
            acts.push(Action::Tell {
                actor: i,
                command: ActorCommand::Finish,
            });
            a.finish_sent = true;
        }
    }

    /// All at once, so that start-up stays out of the measured throughput.
    fn release_barrier_if_all_ready(&mut self, now: Instant, acts: &mut Vec<Action>) {
        let waiting = |a: &ActorState| !a.finished && a.child.as_ref().is_none_or(|c| !c.ready);
        if self.actors.iter().any(waiting) {
            return;
        }
        self.barrier_at = Some(now);
        if let Phase::Running { started, .. } = &mut self.phase {
            *started = Some(now);
        }
        for i in 0..self.actors.len() {
            self.hand_out(i, now, acts);
        }
        self.round_done_if_complete(now, acts);
    }

    /// Rounds: the round in progress is over when every actor's share is done.
    fn round_done_if_complete(&mut self, now: Instant, acts: &mut Vec<Action>) {
        let Phase::Running {
            started: Some(started),
            env_steps,
        } = self.phase
        else {
            return;
        };
        if !self.rounds || self.actors.iter().any(|a| !a.remaining().is_empty()) {
            return;
        }
        let wall_s = now.saturating_duration_since(started).as_secs_f64();
        self.rounds_wall_s += wall_s;
        acts.push(Action::Emit(FarmEvent::RoundDone {
            step: self.serving.step,
            wall_s,
            env_steps,
        }));
        self.phase = Phase::Idle;
        self.next_round(now, acts);
    }

    /// Rounds: load the next published checkpoint, or, once closed, let the actors finish.
    fn next_round(&mut self, now: Instant, acts: &mut Vec<Action>) {
        if let Some(round) = self.queue.pop_front() {
            let dir = round.checkpoint.clone();
            self.phase = Phase::Loading(round);
            acts.push(self.load(dir));
        } else if self.closed {
            self.phase = Phase::Idle;
            for (i, a) in self.actors.iter_mut().enumerate() {
                a.finish_sent = true;
                match a.child {
                    Some(_) => acts.push(Action::Tell {
                        actor: i,
                        command: ActorCommand::Finish,
                    }),
                    None => a.finished = true,
                }
            }
            self.stop_server_if_all_finished(now, acts);
        } else {
            self.phase = Phase::Idle;
        }
    }

    fn on_swapped(&mut self, step: u64, dir: PathBuf, now: Instant, acts: &mut Vec<Action>) {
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
                    started: Some(now),
                    env_steps: 0,
                };
                for i in 0..self.actors.len() {
                    self.hand_out(i, now, acts);
                }
                self.round_done_if_complete(now, acts);
            }
            other => {
                // Following a link (or a stale answer): serve on.
                self.phase = other;
                self.link.loading = None;
                self.serving = Serving { step, dir };
            }
        }
    }

    fn on_swap_failed(
        &mut self,
        dir: PathBuf,
        error: String,
        now: Instant,
        acts: &mut Vec<Action>,
    ) {
        let step = match &self.phase {
            Phase::Loading(r) if r.checkpoint == dir => r.step,
            _ => 0,
        };
        self.incidents
            .push(format!("swap to {} failed: {error}", dir.display()));
        acts.push(Action::Emit(FarmEvent::SwapFailed {
            step,
            dir: dir.display().to_string(),
            error,
        }));
        if matches!(self.phase, Phase::Loading(_)) {
            self.next_round(now, acts);
        } else {
            self.link = LinkState {
                loading: None,
                failed: Some(dir),
            };
        }
    }

    /// Every actor is done: the server is stopped, and its stats line and exit end the farm.
    fn stop_server_if_all_finished(&mut self, now: Instant, acts: &mut Vec<Action>) {
        if !self.actors.iter().all(|a| a.finished) {
            return;
        }
        self.ended_at.get_or_insert(now);
        if self.server.is_some() && !self.interrupted {
            self.server_stopping = true;
            acts.push(Action::StopServer);
        }
    }

    /// A new server under a new run id; the actors, killed with the old one's services, start
    /// again against it once it is ready.
    fn restart_server(
        &mut self,
        reason: String,
        stderr: impl Fn() -> String,
        now: Instant,
    ) -> Result<Vec<Action>, FarmError> {
        let before_barrier = self.barrier_at.is_none();
        if self.server_restarts >= self.limits.max_restarts
            || before_barrier && self.server_restarts > 0
        {
            return Err(FarmError::ChildFailed {
                who: "server".into(),
                restarts: self.server_restarts,
                reason,
                stderr: stderr(),
            });
        }
        if before_barrier {
            let stderr = stderr();
            if stderr.contains("error:") {
                // It failed before serving anything, saying why (a bad checkpoint, a bad flag):
                // another start would fail the same way.
                return Err(FarmError::ChildFailed {
                    who: "server".into(),
                    restarts: 0,
                    reason,
                    stderr,
                });
            }
        }
        self.server_restarts += 1;
        let mut acts = vec![self.note("server", reason)];
        for a in &mut self.actors {
            a.child = None;
        }
        let id = self.new_incarnation(Role::Server, now);
        acts.push(Action::RestartServer {
            id,
            checkpoint: self.serving.dir.clone(),
        });
        Ok(acts)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use control::{EpisodeRecord, Swap};

    fn config(actors: usize, episodes: usize, max_restarts: u32) -> FarmConfig {
        let mut c = crate::config::tests::embedded();
        c.actors = actors;
        c.episodes = episodes;
        c.envs_per_actor = 4;
        c.max_restarts = max_restarts;
        c.startup_timeout_s = 10.0;
        c.heartbeat_timeout_s = 10.0;
        c
    }

    fn plan(seeds: Vec<u64>, checkpoints: Checkpoints) -> EvalPlan {
        EvalPlan {
            checkpoint: "/run/step-0".into(),
            step: 0,
            checkpoints,
            task: "hopper-medium".into(),
            frame: None,
            omega: vec![],
            crtg_divisor: 1.0,
            decrement_crtg: false,
            seeds,
        }
    }

    fn round(step: u64, seeds: Vec<u64>) -> Round {
        Round {
            step,
            checkpoint: format!("/run/step-{step}").into(),
            seeds,
        }
    }

    fn episode(actor: u32, seed: u64, length: usize) -> ActorMessage {
        ActorMessage::Episode(EpisodeRecord {
            actor,
            slot: 0,
            seed,
            ret: Some(1.0),
            score: Some(1.0),
            success: true,
            length,
            model_version: 0,
            error: None,
            trace: None,
        })
    }

    fn swapped(step: u64) -> ServerMessage {
        ServerMessage::Swapped(Swap {
            step,
            dir: format!("/run/step-{step}"),
            after_s: 0.0,
            asked_ns: 0,
            swapped_ns: 0,
            first_answer_ns: 0,
        })
    }

    fn run(actor: usize, seeds: &[u64]) -> Action {
        Action::Tell {
            actor,
            command: ActorCommand::Run {
                seeds: seeds.to_vec(),
            },
        }
    }

    fn finish(actor: usize) -> Action {
        Action::Tell {
            actor,
            command: ActorCommand::Finish,
        }
    }

    fn load(step: u64, send: bool) -> Action {
        Action::Load {
            dir: format!("/run/step-{step}").into(),
            send,
        }
    }

    fn restarted(who: &str, reason: &str) -> Action {
        Action::Emit(FarmEvent::Restarted {
            who: who.into(),
            reason: reason.into(),
        })
    }

    fn round_done(step: u64, wall_s: f64, env_steps: u64) -> Action {
        Action::Emit(FarmEvent::RoundDone {
            step,
            wall_s,
            env_steps,
        })
    }

    fn emitted_seeds(acts: &[Action]) -> Vec<u64> {
        acts.iter()
            .filter_map(|a| match a {
                Action::Emit(FarmEvent::Episode(r)) => Some(r.seed),
                _ => None,
            })
            .collect()
    }

    fn started_actors(acts: &[Action]) -> Vec<usize> {
        acts.iter()
            .filter_map(|a| match a {
                Action::StartActor { actor, .. } => Some(*actor),
                _ => None,
            })
            .collect()
    }

    /// A farm's state with a clock of its own (seconds after `t0`), and each child's current
    /// incarnation as the actions started it: what the supervisor would pass in.
    struct Harness {
        state: FarmState,
        t0: Instant,
        server: u64,
        actors: Vec<u64>,
    }

    impl Harness {
        fn new(cfg: FarmConfig, plan: EvalPlan) -> Harness {
            Harness {
                state: FarmState::new(&cfg, &plan),
                t0: Instant::now(),
                server: 0,
                actors: vec![0; cfg.actors],
            }
        }

        fn at(&self, s: f64) -> Instant {
            self.t0 + Duration::from_secs_f64(s)
        }

        fn track(&mut self, acts: Vec<Action>) -> Vec<Action> {
            for a in &acts {
                match a {
                    Action::StartServer { id, .. } | Action::RestartServer { id, .. } => {
                        self.server = *id
                    }
                    Action::StartActor { actor, id, .. } => self.actors[*actor] = *id,
                    _ => {}
                }
            }
            acts
        }

        fn begin(&mut self, t: f64) -> Vec<Action> {
            let acts = self.state.begin(self.at(t));
            self.track(acts)
        }

        fn server(&mut self, msg: ServerMessage, t: f64) -> Vec<Action> {
            let acts = self.state.on_server(self.server, msg, self.at(t));
            self.track(acts)
        }

        fn actor(&mut self, i: usize, msg: ActorMessage, t: f64) -> Vec<Action> {
            let acts = self.state.on_actor(i, self.actors[i], msg, self.at(t));
            self.track(acts)
        }

        fn tick(&mut self, t: f64) -> Vec<Action> {
            self.state.tick(self.at(t))
        }

        fn actor_exits(
            &mut self,
            i: usize,
            status: &str,
            stderr: &str,
            t: f64,
        ) -> Result<Vec<Action>, FarmError> {
            let now = self.at(t);
            let acts =
                self.state
                    .actor_exited(i, self.actors[i], status, || stderr.to_string(), now)?;
            Ok(self.track(acts))
        }

        fn server_exits(
            &mut self,
            status: &str,
            stderr: &str,
            t: f64,
        ) -> Result<Vec<Action>, FarmError> {
            let now = self.at(t);
            let acts = self
                .state
                .server_exited(self.server, status, || stderr.to_string(), now)?;
            Ok(self.track(acts))
        }

        /// The server started at 0 and ready at 1 (starting the actors with work), each of
        /// those ready at 2: what the last one's `ready` set off (the barrier's release).
        fn running(&mut self) -> Vec<Action> {
            self.begin(0.0);
            let started = started_actors(&self.server(ServerMessage::Ready, 1.0));
            assert!(!started.is_empty(), "no actor was started");
            let mut last = vec![];
            for i in started {
                last = self.actor(i, ActorMessage::Ready, 2.0);
            }
            last
        }
    }

    #[test]
    fn an_actor_that_dies_mid_round_is_restarted_with_exactly_its_unfinished_seeds() {
        let mut h = Harness::new(
            config(2, 6, 2),
            plan((100..106).collect(), Checkpoints::Fixed),
        );
        assert_eq!(
            h.begin(0.0),
            [Action::StartServer {
                id: 1,
                checkpoint: "/run/step-0".into()
            }]
        );
        assert_eq!(
            h.server(ServerMessage::Ready, 1.0),
            [
                Action::StartActor {
                    actor: 0,
                    id: 2,
                    envs: 3
                },
                Action::StartActor {
                    actor: 1,
                    id: 3,
                    envs: 3
                },
            ]
        );
        assert_eq!(h.actor(0, ActorMessage::Ready, 2.0), []);
        assert_eq!(
            h.actor(1, ActorMessage::Ready, 2.0),
            [
                run(0, &[100, 101, 102]),
                finish(0),
                run(1, &[103, 104, 105]),
                finish(1)
            ]
        );
        let mut seen = vec![];
        seen.extend(emitted_seeds(&h.actor(0, episode(0, 100, 10), 3.0)));
        seen.extend(emitted_seeds(&h.actor(0, episode(0, 102, 10), 3.0)));
        let old = h.actors[0];
        assert_eq!(
            h.actor_exits(0, "signal 9 (SIGKILL)", "", 4.0).unwrap(),
            [
                restarted(
                    "actor 0",
                    "exited with signal 9 (SIGKILL) with 1 episodes left"
                ),
                Action::StartActor {
                    actor: 0,
                    id: 4,
                    envs: 1
                },
            ]
        );
        // What the dead incarnation left in its pipe: an episode already counted, and a ready
        // that must not hand it work.
        assert_eq!(h.state.on_actor(0, old, episode(0, 102, 10), h.at(4.0)), []);
        assert_eq!(h.state.on_actor(0, old, ActorMessage::Ready, h.at(4.0)), []);
        assert_eq!(
            h.actor(0, ActorMessage::Ready, 5.0),
            [run(0, &[101]), finish(0)]
        );
        seen.extend(emitted_seeds(&h.actor(0, episode(0, 101, 10), 6.0)));
        for seed in 103..106 {
            seen.extend(emitted_seeds(&h.actor(1, episode(1, seed, 10), 6.0)));
        }
        seen.sort_unstable();
        assert_eq!(seen, (100..106).collect::<Vec<_>>(), "each seed once");
        assert_eq!(h.actor_exits(0, "exit code 0", "", 7.0).unwrap(), []);
        assert_eq!(
            h.actor_exits(1, "exit code 0", "", 7.0).unwrap(),
            [Action::StopServer]
        );
        assert_eq!(
            h.state.restarts(),
            Restarts {
                server: 0,
                actors: 1
            }
        );
        assert_eq!(
            h.state.incidents(),
            ["actor 0: exited with signal 9 (SIGKILL) with 1 episodes left"]
        );
        assert_eq!(
            h.server_exits("exit code 0", "", 8.0).unwrap(),
            [Action::End]
        );
        assert_eq!(
            h.state.wall_s(h.at(100.0)),
            5.0,
            "barrier at 2, last actor at 7"
        );
    }

    #[test]
    fn episodes_a_killed_actor_had_in_its_pipe_count_and_are_not_rerun() {
        let mut h = Harness::new(config(1, 3, 1), plan(vec![0, 1, 2], Checkpoints::Fixed));
        assert_eq!(h.running(), [run(0, &[0, 1, 2]), finish(0)]);
        let old = h.actors[0];
        h.actor_exits(0, "signal 9 (SIGKILL)", "", 3.0).unwrap();
        let late = h.state.on_actor(0, old, episode(0, 1, 10), h.at(3.0));
        assert_eq!(emitted_seeds(&late), [1]);
        assert_eq!(
            h.actor(0, ActorMessage::Ready, 4.0),
            [run(0, &[0, 2]), finish(0)]
        );
        assert!(emitted_seeds(&h.actor(0, episode(0, 1, 10), 5.0)).is_empty());
    }

    #[test]
    fn an_actor_failing_more_often_than_max_restarts_allows_gives_up_naming_it() {
        let mut h = Harness::new(config(2, 4, 1), plan((0..4).collect(), Checkpoints::Fixed));
        h.running();
        let acts = h.actor_exits(1, "exit code 1", "", 3.0).unwrap();
        assert_eq!(started_actors(&acts), [1], "{acts:?}");
        assert_eq!(
            h.actor(1, ActorMessage::Ready, 4.0),
            [run(1, &[2, 3]), finish(1)]
        );
        let e = h.actor_exits(1, "exit code 1", "Traceback: boom", 5.0);
        let Err(FarmError::ChildFailed {
            who,
            restarts,
            reason,
            stderr,
        }) = e
        else {
            panic!("{e:?}");
        };
        assert_eq!(who, "actor 1");
        assert_eq!(restarts, 1);
        assert_eq!(reason, "exited with exit code 1 with 2 episodes left");
        assert_eq!(stderr, "Traceback: boom");
    }

    #[test]
    fn an_actor_that_says_why_before_it_is_ready_is_not_restarted() {
        let mut h = Harness::new(config(2, 4, 3), plan((0..4).collect(), Checkpoints::Fixed));
        h.begin(0.0);
        h.server(ServerMessage::Ready, 1.0);
        // Silent about why: perhaps a fluke, so it gets another start.
        let acts = h.actor_exits(1, "signal 11 (SIGSEGV)", "", 2.0).unwrap();
        assert_eq!(started_actors(&acts), [1], "{acts:?}");
        let e = h.actor_exits(0, "exit code 1", "error: unknown task", 2.0);
        let Err(FarmError::ChildFailed {
            who,
            restarts,
            reason,
            ..
        }) = e
        else {
            panic!("{e:?}");
        };
        assert_eq!((who.as_str(), restarts), ("actor 0", 0));
        assert_eq!(reason, "exited with exit code 1 with 2 episodes left");
    }

    #[test]
    fn a_server_that_dies_after_the_barrier_is_restarted_and_the_actors_rerun_what_they_had_left() {
        let mut h = Harness::new(config(2, 4, 1), plan((0..4).collect(), Checkpoints::Fixed));
        h.running();
        h.actor(0, episode(0, 0, 10), 3.0);
        h.actor(1, episode(1, 2, 10), 3.0);
        let old = h.actors.clone();
        let acts = h.server_exits("signal 9 (SIGKILL)", "", 4.0).unwrap();
        assert_eq!(
            acts,
            [
                restarted("server", "exited with signal 9 (SIGKILL)"),
                Action::RestartServer {
                    id: 4,
                    checkpoint: "/run/step-0".into()
                },
            ]
        );
        assert!(!old.is_empty());
        for (i, &id) in old.iter().enumerate() {
            assert!(!h.state.is_current(Role::Actor(i as u32), id), "actor {i}");
            // The supervisor killed it with the server: its exit is no failure of its own.
            assert_eq!(
                h.state
                    .actor_exited(i, id, "signal 9 (SIGKILL)", String::new, h.at(4.0))
                    .unwrap(),
                []
            );
        }
        assert_eq!(h.tick(5.0), [], "the old actors' deadlines went with them");
        let acts = h.server(ServerMessage::Ready, 5.0);
        assert_eq!(started_actors(&acts), [0, 1], "{acts:?}");
        assert_eq!(
            h.actor(0, ActorMessage::Ready, 6.0),
            [run(0, &[1]), finish(0)]
        );
        assert_eq!(
            h.actor(1, ActorMessage::Ready, 6.0),
            [run(1, &[3]), finish(1)]
        );
        assert_eq!(
            h.state.restarts(),
            Restarts {
                server: 1,
                actors: 0
            }
        );
        let e = h.server_exits("exit code 1", "panicked", 7.0);
        let Err(FarmError::ChildFailed {
            who,
            restarts,
            stderr,
            ..
        }) = e
        else {
            panic!("{e:?}");
        };
        assert_eq!(
            (who.as_str(), restarts, stderr.as_str()),
            ("server", 1, "panicked")
        );
    }

    #[test]
    fn a_server_that_fails_before_the_barrier_is_restarted_once_unless_it_said_why() {
        let mut h = Harness::new(config(2, 4, 5), plan((0..4).collect(), Checkpoints::Fixed));
        h.begin(0.0);
        let e = h.server_exits("exit code 1", "error: no checkpoint at /run/step-0", 1.0);
        assert!(
            matches!(&e, Err(FarmError::ChildFailed { restarts: 0, .. })),
            "{e:?}"
        );

        let mut h = Harness::new(config(2, 4, 5), plan((0..4).collect(), Checkpoints::Fixed));
        h.begin(0.0);
        let acts = h.server_exits("signal 9 (SIGKILL)", "", 1.0).unwrap();
        assert!(
            matches!(acts.last(), Some(Action::RestartServer { .. })),
            "{acts:?}"
        );
        // Twice before serving anything: it will not start, whatever max_restarts allows.
        let e = h.server_exits("signal 9 (SIGKILL)", "", 2.0);
        assert!(
            matches!(&e, Err(FarmError::ChildFailed { restarts: 1, .. })),
            "{e:?}"
        );
    }

    #[test]
    fn a_server_restarted_while_loading_a_round_is_asked_for_it_again() {
        let mut h = Harness::new(config(1, 2, 1), plan(vec![0], Checkpoints::Rounds));
        h.running();
        assert_eq!(h.state.publish(round(100, vec![5]), h.at(3.0)), []);
        let acts = h.actor(0, episode(0, 0, 10), 4.0);
        assert_eq!(acts.last(), Some(&load(100, true)), "{acts:?}");
        h.server_exits("signal 9 (SIGKILL)", "", 5.0).unwrap();
        let acts = h.server(ServerMessage::Ready, 6.0);
        assert_eq!(acts[0], load(100, true), "{acts:?}");
        assert_eq!(started_actors(&acts), [0]);
        // Nothing of the round until it is swapped in: what it is handed is its old share's rest.
        assert_eq!(h.actor(0, ActorMessage::Ready, 7.0), [run(0, &[])]);
        assert_eq!(h.server(swapped(100), 8.0), [run(0, &[5])]);
    }

    #[test]
    fn the_start_barrier_releases_only_when_every_actor_with_work_is_ready() {
        // One checkpoint: an actor without seeds is not even started.
        let mut h = Harness::new(config(3, 3, 1), plan(vec![7, 8], Checkpoints::Fixed));
        h.begin(0.0);
        assert_eq!(started_actors(&h.server(ServerMessage::Ready, 1.0)), [0, 1]);
        assert_eq!(h.actor(0, ActorMessage::Ready, 2.0), []);
        assert_eq!(h.actor(0, ActorMessage::Heartbeat { steps: 0 }, 2.5), []);
        assert_eq!(
            h.actor(1, ActorMessage::Ready, 3.0),
            [run(0, &[7]), finish(0), run(1, &[8]), finish(1)]
        );
        assert_eq!(
            h.state.wall_s(h.at(4.0)),
            1.0,
            "the clock starts at the barrier"
        );

        // Rounds: every actor has a share of the next round, so every one is waited for, and
        // has envs for a whole share of the episodes.
        let mut h = Harness::new(config(3, 9, 1), plan(vec![7, 8], Checkpoints::Rounds));
        h.begin(0.0);
        let acts = h.server(ServerMessage::Ready, 1.0);
        assert_eq!(started_actors(&acts), [0, 1, 2]);
        assert!(
            acts.iter()
                .all(|a| matches!(a, Action::StartActor { envs: 3, .. })),
            "{acts:?}"
        );
        assert_eq!(h.actor(0, ActorMessage::Ready, 2.0), []);
        assert_eq!(h.actor(1, ActorMessage::Ready, 2.0), []);
        assert_eq!(
            h.actor(2, ActorMessage::Ready, 3.0),
            [run(0, &[7]), run(1, &[8]), run(2, &[])]
        );
    }

    #[test]
    fn a_round_is_done_only_once_every_seed_of_it_has_an_episode() {
        let mut p = plan(vec![10, 11, 12, 13], Checkpoints::Rounds);
        p.step = 5;
        let mut h = Harness::new(config(2, 4, 1), p);
        assert_eq!(h.running(), [run(0, &[10, 11]), run(1, &[12, 13])]);
        assert_eq!(emitted_seeds(&h.actor(0, episode(0, 10, 100), 2.5)), [10]);
        assert_eq!(emitted_seeds(&h.actor(1, episode(1, 12, 50), 2.5)), [12]);
        assert_eq!(h.actor(1, episode(1, 12, 50), 2.6), [], "twice");
        assert_eq!(h.actor(1, episode(1, 99, 50), 2.6), [], "not in the round");
        assert_eq!(
            h.actor(0, episode(0, 13, 50), 2.6),
            [],
            "another actor's seed"
        );
        assert_eq!(emitted_seeds(&h.actor(0, episode(0, 11, 25), 3.0)), [11]);
        let acts = h.actor(1, episode(1, 13, 10), 3.5);
        assert_eq!(emitted_seeds(&acts), [13]);
        assert_eq!(acts[1..], [round_done(5, 1.5, 185)]);
        assert_eq!(h.state.wall_s(h.at(10.0)), 1.5);
    }

    #[test]
    fn published_rounds_run_in_order_each_actor_taking_its_share_in_order() {
        let mut h = Harness::new(config(2, 5, 1), plan(vec![0, 1], Checkpoints::Rounds));
        h.running();
        let first = round(100, (10..15).collect());
        let shares = control::split(&first.seeds, 2);
        assert_eq!(
            h.state.publish(first, h.at(2.1)),
            [],
            "queued behind the first"
        );
        assert_eq!(h.state.publish(round(200, vec![20, 21, 22]), h.at(2.2)), []);
        h.actor(0, episode(0, 0, 10), 3.0);
        let acts = h.actor(1, episode(1, 1, 10), 3.0);
        assert_eq!(acts[1..], [round_done(0, 1.0, 20), load(100, true)]);
        // An answer for the link (none is followed) or a stale one starts no round.
        assert_eq!(h.server(swapped(300), 3.5), []);
        assert_eq!(h.state.serving_dir(), Path::new("/run/step-300"));
        assert_eq!(
            h.server(swapped(100), 4.0),
            [run(0, &shares[0]), run(1, &shares[1])]
        );
        assert_eq!(shares, [vec![10, 11, 12], vec![13, 14]]);
        assert_eq!(h.actor(0, episode(0, 0, 10), 4.5), [], "the last round's");
        let mut acts = vec![];
        for (i, share) in shares.iter().enumerate() {
            assert!(!share.is_empty());
            for &seed in share {
                acts = h.actor(i, episode(i as u32, seed, 2), 5.0);
            }
        }
        assert_eq!(acts[1..], [round_done(100, 1.0, 10), load(200, true)]);
        assert_eq!(
            h.server(swapped(200), 6.0),
            [run(0, &[20, 21]), run(1, &[22])]
        );
        // Closed while a round runs: the actors finish once it is done.
        assert_eq!(h.state.close(h.at(6.5)), []);
        h.actor(0, episode(0, 20, 1), 7.0);
        h.actor(0, episode(0, 21, 1), 7.0);
        let acts = h.actor(1, episode(1, 22, 1), 7.5);
        assert_eq!(acts[1..], [round_done(200, 1.5, 3), finish(0), finish(1)]);
        assert_eq!(
            h.state.wall_s(h.at(9.0)),
            3.5,
            "the rounds' wall times added up"
        );
        assert!(h.state.incidents().is_empty(), "{:?}", h.state.incidents());
    }

    #[test]
    fn a_checkpoint_that_is_not_the_step_it_was_published_as_is_an_incident() {
        let mut h = Harness::new(config(1, 1, 1), plan(vec![0], Checkpoints::Rounds));
        h.running();
        h.actor(0, episode(0, 0, 1), 3.0);
        h.state.publish(round(100, vec![1]), h.at(4.0));
        let mut m = swapped(101);
        if let ServerMessage::Swapped(s) = &mut m {
            s.dir = "/run/step-100".into();
        }
        assert_eq!(h.server(m, 5.0), [run(0, &[1])]);
        assert_eq!(
            h.state.incidents(),
            ["/run/step-100 was published as step 100 but is step 101"]
        );
        let acts = h.actor(0, episode(0, 1, 1), 6.0);
        assert_eq!(acts[1..], [round_done(101, 1.0, 1)], "named by what it is");
    }

    #[test]
    fn closing_with_no_rounds_left_finishes_the_actors_then_stops_the_server() {
        let mut h = Harness::new(config(2, 2, 1), plan(vec![0, 1], Checkpoints::Rounds));
        h.running();
        h.actor(0, episode(0, 0, 10), 3.0);
        let acts = h.actor(1, episode(1, 1, 10), 3.0);
        assert_eq!(acts[1..], [round_done(0, 1.0, 20)]);
        h.server(ServerMessage::Heartbeat { requests: 1 }, 20.0);
        assert_eq!(h.tick(21.0), [], "actors between rounds send no heartbeat");
        assert_eq!(h.state.close(h.at(22.0)), [finish(0), finish(1)]);
        assert_eq!(h.actor_exits(0, "exit code 0", "", 23.0).unwrap(), []);
        assert_eq!(
            h.actor_exits(1, "exit code 0", "", 23.0).unwrap(),
            [Action::StopServer]
        );
        assert_eq!(h.tick(100.0), [], "a stopping server is not late");
        h.server(ServerMessage::Stats(stats()), 100.0);
        assert_eq!(
            h.server_exits("exit code 0", "", 101.0).unwrap(),
            [Action::End]
        );
        assert_eq!(h.state.restarts(), Restarts::default());
        assert_eq!(h.state.server_stats(), Some(&stats()));
    }

    fn stats() -> ServerStats {
        ServerStats {
            requests: 20,
            errors: 0,
            undelivered: 0,
            batches: 10,
            batch_sizes: vec![(2, 10)],
            compute_us: 5,
            batch_compute_ns: vec![],
            batch_cpu_ns: vec![],
            swaps: vec![],
            swap_errors: vec![],
            cpu_s: 1.0,
            work_cpu_s: 1.0,
            max_rss_kb: 1,
            batches_waited: vec![],
            requests_by_loop: vec![20],
        }
    }

    /// Rounds: the round done, then the server dies, taking the actors with it.
    fn idle_with_the_server_restarting() -> Harness {
        let mut h = Harness::new(config(2, 2, 1), plan(vec![0, 1], Checkpoints::Rounds));
        h.running();
        h.actor(0, episode(0, 0, 10), 3.0);
        let acts = h.actor(1, episode(1, 1, 10), 3.0);
        assert_eq!(acts[1..], [round_done(0, 1.0, 20)]);
        let acts = h.server_exits("signal 9 (SIGKILL)", "", 4.0).unwrap();
        assert!(
            matches!(acts.last(), Some(Action::RestartServer { .. })),
            "{acts:?}"
        );
        h
    }

    #[test]
    fn closing_while_the_server_restarts_finishes_the_actors_without_a_process() {
        let mut h = idle_with_the_server_restarting();
        assert_eq!(h.state.close(h.at(5.0)), [Action::StopServer]);
        assert_eq!(h.server(ServerMessage::Ready, 5.5), [], "none to start");
        assert_eq!(
            h.server_exits("signal 15 (SIGTERM)", "", 6.0).unwrap(),
            [Action::End]
        );
    }

    #[test]
    fn closing_after_an_interrupt_leaves_the_server_to_the_interrupt() {
        let mut h = idle_with_the_server_restarting();
        assert_eq!(h.state.interrupt(h.at(5.0)), [Action::Terminate]);
        assert_eq!(h.state.close(h.at(5.5)), []);
        assert_eq!(
            h.server_exits("signal 15 (SIGTERM)", "", 6.0).unwrap(),
            [Action::End]
        );
    }

    #[test]
    fn a_checkpoint_that_fails_to_load_skips_its_round() {
        let mut h = Harness::new(config(1, 2, 1), plan(vec![0], Checkpoints::Rounds));
        h.running();
        h.state.publish(round(100, vec![1]), h.at(2.5));
        h.state.publish(round(200, vec![2]), h.at(2.5));
        let acts = h.actor(0, episode(0, 0, 1), 3.0);
        assert_eq!(acts.last(), Some(&load(100, true)));
        let failed = ServerMessage::SwapFailed {
            dir: "/run/step-100".into(),
            error: "sizes differ".into(),
        };
        assert_eq!(
            h.server(failed, 4.0),
            [
                Action::Emit(FarmEvent::SwapFailed {
                    step: 100,
                    dir: "/run/step-100".into(),
                    error: "sizes differ".into()
                }),
                load(200, true),
            ]
        );
        assert_eq!(
            h.state.incidents(),
            ["swap to /run/step-100 failed: sizes differ"]
        );
        assert_eq!(h.server(swapped(200), 5.0), [run(0, &[2])]);
    }

    #[test]
    fn a_child_not_ready_in_time_is_killed_and_restarted_with_the_deadline_as_reason() {
        let mut h = Harness::new(config(2, 4, 2), plan((0..4).collect(), Checkpoints::Fixed));
        h.begin(0.0);
        // The deadline counts from the process's start, not from the decision to start it.
        h.state.spawned(Role::Server, h.at(1.0));
        assert_eq!(h.tick(10.5), []);
        assert_eq!(h.tick(11.5), [Action::Kill(Role::Server)]);
        assert_eq!(h.tick(12.0), [], "killed once");
        // Killed by the supervisor, so not a server that said why, whatever its stderr says.
        let acts = h.server_exits("signal 9 (SIGKILL)", "", 12.5).unwrap();
        assert_eq!(
            acts[0],
            restarted("server", "not ready within farm.startup_timeout_s = 10 s")
        );

        h.server(ServerMessage::Ready, 13.0);
        h.actor(0, ActorMessage::Ready, 14.0);
        h.server(ServerMessage::Heartbeat { requests: 0 }, 20.0);
        // Actor 0 waits at the barrier, silent but not late; actor 1 never got ready.
        assert_eq!(h.tick(23.5), [Action::Kill(Role::Actor(1))]);
        let acts = h
            .actor_exits(1, "signal 9 (SIGKILL)", "error: would not matter", 24.0)
            .unwrap();
        assert_eq!(
            acts[0],
            restarted("actor 1", "not ready within farm.startup_timeout_s = 10 s")
        );
        assert_eq!(started_actors(&acts), [1]);
    }

    #[test]
    fn a_child_that_stops_beating_is_killed_and_restarted_with_the_deadline_as_reason() {
        let mut h = Harness::new(config(2, 4, 2), plan((0..4).collect(), Checkpoints::Fixed));
        h.running();
        h.actor(0, ActorMessage::Heartbeat { steps: 9 }, 5.0);
        h.actor(1, ActorMessage::Heartbeat { steps: 9 }, 11.0);
        h.server(ServerMessage::Heartbeat { requests: 9 }, 11.0);
        assert_eq!(h.tick(15.0), []);
        assert_eq!(h.tick(15.5), [Action::Kill(Role::Actor(0))]);
        let acts = h.actor_exits(0, "signal 9 (SIGKILL)", "", 16.0).unwrap();
        assert_eq!(
            acts[0],
            restarted(
                "actor 0",
                "no heartbeat for 10.5 s (hung or stopped; farm.heartbeat_timeout_s = 10)"
            )
        );
        assert_eq!(started_actors(&acts), [0]);
        assert_eq!(
            h.tick(21.5),
            [Action::Kill(Role::Server), Action::Kill(Role::Actor(1))]
        );
    }

    #[test]
    fn an_interrupt_stops_every_child_restarts_none_and_ends_once_all_are_gone() {
        let mut h = Harness::new(config(2, 4, 2), plan((0..4).collect(), Checkpoints::Fixed));
        h.running();
        assert_eq!(h.state.interrupt(h.at(3.0)), [Action::Terminate]);
        assert_eq!(h.state.interrupt(h.at(3.5)), [], "once");
        assert_eq!(
            h.actor_exits(0, "signal 15 (SIGTERM)", "", 4.0).unwrap(),
            []
        );
        assert_eq!(h.server_exits("signal 15 (SIGTERM)", "", 4.0).unwrap(), []);
        assert_eq!(
            h.actor_exits(1, "signal 15 (SIGTERM)", "", 5.0).unwrap(),
            [Action::End]
        );
        assert!(h.state.interrupted());
        assert_eq!(h.state.restarts(), Restarts::default());
        assert_eq!(h.state.wall_s(h.at(9.0)), 1.0, "to the interrupt");
    }

    #[test]
    fn nothing_to_run_ends_at_once() {
        let mut h = Harness::new(config(2, 2, 1), plan(vec![], Checkpoints::Fixed));
        assert_eq!(h.begin(0.0), [Action::End]);
    }

    #[test]
    fn a_followed_link_loads_each_new_target_once_and_not_one_that_failed() {
        let p = plan(vec![0, 1], Checkpoints::FollowLink("/run".into()));
        let mut h = Harness::new(config(1, 2, 1), p);
        h.begin(0.0);
        assert!(!h.state.may_follow_link(), "the server is not ready");
        h.server(ServerMessage::Ready, 1.0);
        assert!(h.state.may_follow_link());
        assert_eq!(h.state.follow("/run/step-9".into()), [load(9, true)]);
        assert!(!h.state.may_follow_link(), "one load at a time");
        assert_eq!(h.server(swapped(9), 2.0), []);
        assert_eq!(h.state.serving_dir(), Path::new("/run/step-9"));
        assert_eq!(h.state.follow("/run/step-10".into()), [load(10, true)]);
        let failed = ServerMessage::SwapFailed {
            dir: "/run/step-10".into(),
            error: "corrupt".into(),
        };
        assert_eq!(
            h.server(failed, 3.0),
            [Action::Emit(FarmEvent::SwapFailed {
                step: 0,
                dir: "/run/step-10".into(),
                error: "corrupt".into()
            })]
        );
        assert!(h.state.may_follow_link());
        assert_eq!(h.state.follow("/run/step-10".into()), []);
        assert_eq!(h.state.follow("/run/step-11".into()), [load(11, true)]);
    }
}
