//! The inference server: one or more serve loops ([`serve_loops`]), each on a thread of its own
//! with its own copy of the weights and its own iceoryx2 request-response service, answering the
//! actors [`shm_schema::loop_of`] gives it. A loop batches every waiting request of its actors
//! into one pass of [`Engine`], routes the replies back per client, and wakes each answered
//! actor. Idle, it blocks on its event listener and uses no CPU (request-response has no wake-up
//! of its own: docs/references.md §4).
//!
//! Several loops let the server's work overlap the actors' on every core: with one loop per core
//! and its actors beside it (`farm.placement = "paired"`), each core runs a chain of its own,
//! inference then env steps, instead of one core's loop waiting on the other core's actors.
//!
//! Hot swap: the supervisor asks for a checkpoint on the server's stdin ([`checkpoint_loader`]
//! reads the commands and loads on a thread of its own); the serve loop swaps it in between two
//! batches and says so ([`ServeEvents::swapped`]). The model version in every reply says which
//! weights answered. Which checkpoint, and when, is the supervisor's choice: as a run's link
//! moves (`wt eval` with `farm.hot_swap`), or between rounds of episodes (a sweep's evaluation
//! during training).
//!
//! Requests queue in arrival order. A batch takes the oldest and closes when it holds
//! `max_batch` requests, when every active slot (one that sent a request in the last two
//! batches) is waiting, or `max_wait` after its oldest request arrived.

use std::collections::VecDeque;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use control::histogram;
use control::Swap;
use hdrhistogram::Histogram;
use iceoryx2::active_request::ActiveRequest;
use iceoryx2::port::listener::{Listener, ListenerWaitError};
use iceoryx2::port::notifier::Notifier;
use iceoryx2::prelude::*;
use shm_schema::{
    ipc_error as ipc, monotonic_ns, node_config, service_name, ActRequest, ActResponse, Service,
    Status, MAX_ACT, MAX_WAYPOINT, PROTOCOL_VERSION, RESET,
};

use crate::engine::{Engine, InferError, Request};
use learner::checkpoint::Checkpoint;
use learner::error::CheckpointError;

/// How often a serving server reports that it is alive.
pub const HEARTBEAT: Duration = Duration::from_secs(1);

/// Server settings (the `[farm]` keys that concern it).
#[derive(Debug, Clone)]
pub struct ServeConfig {
    /// The farm's run id: service names derive from it.
    pub run_id: String,
    /// Actor processes of the farm, all loops together.
    pub actors: usize,
    /// Environment slots (contexts) of each actor: actor `a` owns slots
    /// `a * envs_per_actor .. (a + 1) * envs_per_actor` (its requests in flight at once).
    pub envs_per_actor: usize,
    /// Largest batch.
    pub max_batch: usize,
    /// Longest a batch waits for more requests after its first.
    pub max_wait: Duration,
    /// How long an idle wait blocks before checking for a stop signal.
    pub idle_poll: Duration,
    /// Answer zero actions without running the model: measures the IPC path alone.
    pub null_model: bool,
    /// After a batch, poll for the next request this long before blocking: a wake-up across
    /// cores costs tens of microseconds on a VM (docs/benchmarks.md), so a short spin saves it whenever the
    /// actors answer quickly, and an idle server still ends up blocked.
    pub spin: Duration,
    /// Serve loops in all; each answers the actors [`shm_schema::loop_of`] gives it.
    pub loops: usize,
    /// libtorch threads of each loop.
    pub threads: usize,
}

impl ServeConfig {
    /// Environment slots (contexts) in all.
    pub fn slots(&self) -> usize {
        self.actors * self.envs_per_actor
    }

    /// Actors that loop `serve_loop` answers.
    fn actors_of(&self, serve_loop: usize) -> usize {
        (0..self.actors)
            .filter(|&a| shm_schema::loop_of(a, self.loops) == serve_loop)
            .count()
    }

    /// Environment slots that loop `serve_loop` answers: the most requests one of its batches
    /// can hold.
    pub fn slots_of(&self, serve_loop: usize) -> usize {
        self.actors_of(serve_loop) * self.envs_per_actor
    }
}

/// Errors that stop the server.
#[derive(Debug, thiserror::Error)]
pub enum ServeError {
    /// The run id is unusable.
    #[error(transparent)]
    RunId(#[from] shm_schema::BadRunId),
    /// iceoryx2 refused to create or use a port or service.
    #[error(transparent)]
    Ipc(#[from] shm_schema::IpcError),
    /// A serve loop could not be bound to its CPUs.
    #[error("pinning serve loop {serve_loop} to CPUs {cpus}: {cause}")]
    Pin {
        /// The loop.
        serve_loop: usize,
        /// Its CPUs.
        cpus: procs::CpuSet,
        /// Why.
        cause: std::io::Error,
    },
    /// A serve loop's thread panicked.
    #[error("serve loop {0} ended unexpectedly (it panicked)")]
    LoopLost(usize),
}

/// What the server did; the binary sends it as [`control::ServerStats`] when it stops.
#[derive(Debug, Clone)]
pub struct ServeStats {
    /// Requests answered (errors included).
    pub requests: u64,
    /// Batches run.
    pub batches: u64,
    /// `batch_sizes[n]`: batches of n requests.
    pub batch_sizes: Vec<u64>,
    /// Total microseconds in forward passes.
    pub compute_us: u64,
    /// One batch's forward passes, nanoseconds of wall time.
    pub batch_compute_ns: Histogram<u64>,
    /// The same batches' CPU time on the serve loop's thread, nanoseconds: where it is below the
    /// wall time the loop was descheduled (another process held its core), not computing.
    pub batch_cpu_ns: Histogram<u64>,
    /// Requests refused with an error status.
    pub errors: u64,
    /// Answers that could not be sent: their actor died with the request in flight (the farm
    /// restarts it and reruns the episode), so this is counted, not fatal.
    pub undelivered: u64,
    /// Checkpoints swapped in while serving.
    pub swaps: Vec<Swap>,
    /// Checkpoints that could not be loaded or did not fit, with why.
    pub swap_errors: Vec<String>,
    /// `batches_waited[n]`: requests answered after n batches that had not yet ended when the
    /// request was sent (the one in progress, then those ahead of it); the last entry counts
    /// [`WAITED_MAX`] or more. With FIFO batches a request waits at most
    /// `1 + (slots - 2) / max_batch` of them, whatever the actors do (`farm::summary::
    /// BatchesWaited` checks it; past `WAITED_MAX` the counts cannot tell).
    pub batches_waited: Vec<u64>,
    /// Requests answered by each loop.
    pub requests_by_loop: Vec<u64>,
}

impl ServeStats {
    fn new(max_batch: usize) -> ServeStats {
        ServeStats {
            requests: 0,
            batches: 0,
            batch_sizes: vec![0; max_batch + 1],
            compute_us: 0,
            batch_compute_ns: histogram::histogram(),
            batch_cpu_ns: histogram::histogram(),
            errors: 0,
            undelivered: 0,
            swaps: vec![],
            swap_errors: vec![],
            batches_waited: vec![0; WAITED_MAX + 1],
            requests_by_loop: vec![],
        }
    }

    /// The server's stats from its loops' (in loop order): counts summed, the swaps as the first
    /// loop made them (every loop swaps the same checkpoints).
    fn merged(loops: Vec<ServeStats>) -> ServeStats {
        let mut all = ServeStats::new(loops.first().map_or(0, |s| s.batch_sizes.len() - 1));
        all.swaps = loops.first().map(|s| s.swaps.clone()).unwrap_or_default();
        all.swap_errors = loops
            .first()
            .map(|s| s.swap_errors.clone())
            .unwrap_or_default();
        for s in &loops {
            all.requests += s.requests;
            all.batches += s.batches;
            all.compute_us += s.compute_us;
            all.errors += s.errors;
            all.undelivered += s.undelivered;
            // Same bounds and precision in every loop: adding cannot fail.
            let _ = all.batch_compute_ns.add(&s.batch_compute_ns);
            let _ = all.batch_cpu_ns.add(&s.batch_cpu_ns);
            for (sum, n) in all.batch_sizes.iter_mut().zip(&s.batch_sizes) {
                *sum += n;
            }
            for (sum, n) in all.batches_waited.iter_mut().zip(&s.batches_waited) {
                *sum += n;
            }
            all.requests_by_loop.push(s.requests);
        }
        all
    }
}

/// Batches waited beyond which [`ServeStats::batches_waited`] counts together.
pub const WAITED_MAX: usize = 8;

type Req = ActiveRequest<ipc::Service, ActRequest, (), ActResponse, ()>;

/// What the serve loop tells its owner as it happens (`wt-server` writes each as a control line).
pub trait ServeEvents {
    /// Every service exists: actors may connect.
    fn ready(&mut self);
    /// About every [`HEARTBEAT`], busy or idle, with the requests answered so far (the farm's
    /// supervisor restarts a server that stops beating).
    fn heartbeat(&mut self, requests: u64);
    /// A checkpoint asked for is served from the next batch on.
    fn swapped(&mut self, swap: &Swap);
    /// A checkpoint asked for was not swapped in; the old weights go on answering.
    fn swap_failed(&mut self, dir: &std::path::Path, error: &str);
}

/// A checkpoint [`checkpoint_loader`] read for the serve loop, or why it could not.
pub struct Loaded {
    /// The directory asked for.
    pub dir: std::path::PathBuf,
    /// When the command was read (CLOCK_MONOTONIC ns).
    pub asked_ns: u64,
    /// The checkpoint (the error shared by every loop's copy when the load failed).
    pub checkpoint: Result<Checkpoint, Arc<CheckpointError>>,
}

/// One checkpoint per serve loop from one load: copies in memory for all but the last loop,
/// which takes `loaded` itself ([`Checkpoint::duplicate`]); a failed load fails for every loop.
pub fn copies_per_loop(
    loaded: Result<Checkpoint, CheckpointError>,
    loops: usize,
) -> Vec<Result<Checkpoint, Arc<CheckpointError>>> {
    let loaded = loaded.map_err(Arc::new);
    let mut all: Vec<_> = (1..loops)
        .map(|_| match &loaded {
            Ok(c) => c.duplicate().map_err(Arc::new),
            Err(e) => Err(e.clone()),
        })
        .collect();
    all.push(loaded);
    all
}

/// Reads [`control::ServerCommand`] lines from `commands` on a thread of its own, loads each
/// checkpoint asked for once, and hands every serve loop a copy of its own
/// ([`Checkpoint::duplicate`]: each loop owns its weights), then wakes them through their own events (an idle loop is blocked there). Every
/// copy is queued before any loop is woken, so that a request answered after one loop's swap
/// finds the checkpoint queued at every loop. Ends at end of input (the supervisor is gone; its
/// death signal ends the process).
pub fn checkpoint_loader(
    run_id: &str,
    loops: usize,
    commands: impl std::io::BufRead + Send + 'static,
) -> Vec<std::sync::mpsc::Receiver<Loaded>> {
    let (txs, rxs): (Vec<_>, Vec<_>) = (0..loops).map(|_| std::sync::mpsc::channel()).unzip();
    let run_id = run_id.to_string();
    std::thread::spawn(move || {
        // The wake services exist once the server is ready, which is before any command comes.
        // The node is kept with its ports: a port must not outlive its node.
        let wake = || -> Option<(Node<ipc::Service>, Vec<Notifier<ipc::Service>>)> {
            let node = NodeBuilder::new()
                .config(&node_config(&run_id).ok()?)
                .create::<ipc::Service>()
                .ok()?;
            let mut notifiers = vec![];
            for w in 0..loops {
                let name = service_name(&run_id, Service::ServerWake(w as u32)).ok()?;
                let service = node
                    .service_builder(&name.as_str().try_into().ok()?)
                    .event()
                    .open()
                    .ok()?;
                notifiers.push(service.notifier_builder().create().ok()?);
            }
            Some((node, notifiers))
        };
        let mut notifiers = None;
        for line in commands.lines().map_while(Result::ok) {
            let Some(control::ServerCommand::Load { dir }) = control::from_line(&line) else {
                continue;
            };
            let asked_ns = monotonic_ns();
            let dir = std::path::PathBuf::from(dir);
            let loaded = Checkpoint::load(&dir, tch::Device::Cpu);
            for (tx, checkpoint) in txs.iter().zip(copies_per_loop(loaded, loops)) {
                let loaded = Loaded {
                    dir: dir.clone(),
                    asked_ns,
                    checkpoint,
                };
                if tx.send(loaded).is_err() {
                    return;
                }
            }
            if notifiers.is_none() {
                notifiers = wake();
            }
            for n in notifiers.iter().flat_map(|(_, n)| n) {
                let _ = n.notify();
            }
        }
    });
    rxs
}

/// What a serve loop tells [`serve_loops`], which speaks for the server.
enum LoopEvent {
    Ready,
    Heartbeat(u64),
    Swapped(Swap),
    SwapFailed(std::path::PathBuf, String),
    Ended(Box<Result<ServeStats, ServeError>>),
}

/// A serve loop's [`ServeEvents`], sent to [`serve_loops`].
struct ToServer {
    serve_loop: usize,
    tx: std::sync::mpsc::Sender<(usize, LoopEvent)>,
}

impl ToServer {
    fn send(&self, e: LoopEvent) {
        // The receiver lives as long as the server answers.
        let _ = self.tx.send((self.serve_loop, e));
    }
}

impl ServeEvents for ToServer {
    fn ready(&mut self) {
        self.send(LoopEvent::Ready);
    }
    fn heartbeat(&mut self, requests: u64) {
        self.send(LoopEvent::Heartbeat(requests));
    }
    fn swapped(&mut self, swap: &Swap) {
        self.send(LoopEvent::Swapped(swap.clone()));
    }
    fn swap_failed(&mut self, dir: &std::path::Path, error: &str) {
        self.send(LoopEvent::SwapFailed(dir.to_path_buf(), error.to_string()));
    }
}

/// Serves with one loop per engine (`cfg.loops` of them, `loads` from [`checkpoint_loader`]),
/// loop `w` on a thread of its own, bound to `pins[w]` where given, with `cfg.threads` libtorch
/// threads (an OpenMP setting of each thread, so each loop sets its own). To `events` the loops
/// are one server: ready once every loop's services exist, a heartbeat once every loop has beaten
/// since the last, a swap once every loop has made it (or failed, if any failed). Ends, with the
/// loops' stats together, when every loop has ended (SIGINT or SIGTERM); the first loop that
/// fails ends the server with its error.
pub fn serve_loops(
    engines: Vec<Engine>,
    cfg: &ServeConfig,
    model_version: u64,
    loads: Vec<std::sync::mpsc::Receiver<Loaded>>,
    pins: Vec<Option<procs::CpuSet>>,
    events: &mut impl ServeEvents,
) -> Result<ServeStats, ServeError> {
    let loops = engines.len();
    let (tx, rx) = std::sync::mpsc::channel();
    let stop = Arc::new(AtomicBool::new(false));
    let mut pins = pins.into_iter();
    for (serve_loop, (mut engine, loads)) in engines.into_iter().zip(loads).enumerate() {
        let (cfg, pin, stop) = (cfg.clone(), pins.next().flatten(), stop.clone());
        let mut to_server = ToServer {
            serve_loop,
            tx: tx.clone(),
        };
        std::thread::spawn(move || {
            // A panicking loop still reports, so the server ends with its error instead of
            // waiting on it (the other loops keep the channel open).
            let served = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                if let Some(cpus) = pin {
                    cpus.pin_current_thread().map_err(|cause| ServeError::Pin {
                        serve_loop,
                        cpus: cpus.clone(),
                        cause,
                    })?;
                }
                learner::runtime::set_threads(cfg.threads);
                serve(
                    &mut engine,
                    &cfg,
                    serve_loop,
                    model_version,
                    &loads,
                    &stop,
                    &mut to_server,
                )
            }))
            .unwrap_or(Err(ServeError::LoopLost(serve_loop)));
            to_server.send(LoopEvent::Ended(Box::new(served)));
        });
    }
    drop(tx);
    let mut ready = 0;
    let mut beats: Vec<Option<u64>> = vec![None; loops];
    // Per checkpoint directory asked for: the loops that swapped it, and the first failure.
    let mut swaps: Vec<SwapTally> = vec![];
    let mut ended: Vec<Option<ServeStats>> = (0..loops).map(|_| None).collect();
    while ended.iter().any(Option::is_none) {
        let Ok((w, event)) = rx.recv() else {
            let lost = ended.iter().position(Option::is_none).unwrap_or(0);
            return Err(ServeError::LoopLost(lost));
        };
        match event {
            LoopEvent::Ready => {
                ready += 1;
                if ready == loops {
                    events.ready();
                }
            }
            LoopEvent::Heartbeat(requests) => {
                beats[w] = Some(requests);
                if beats.iter().all(Option::is_some) {
                    events.heartbeat(beats.iter().flatten().sum());
                    beats.fill(None);
                }
            }
            LoopEvent::Swapped(swap) => {
                let dir = std::path::PathBuf::from(&swap.dir);
                tally_swap(&mut swaps, dir, Ok(swap), loops, events);
            }
            LoopEvent::SwapFailed(dir, error) => {
                tally_swap(&mut swaps, dir, Err(error), loops, events);
            }
            LoopEvent::Ended(stats) => ended[w] = Some((*stats)?),
        }
    }
    Ok(ServeStats::merged(ended.into_iter().flatten().collect()))
}

/// A checkpoint asked for, as the loops report it: how many have, the last swap, the first error.
struct SwapTally {
    dir: std::path::PathBuf,
    reported: usize,
    swap: Option<Swap>,
    error: Option<String>,
}

/// Counts one loop's swap of `dir`; once every loop has reported it, tells `events`: swapped,
/// with the last loop's stamps (from then on the whole server serves it), or the first failure.
fn tally_swap(
    swaps: &mut Vec<SwapTally>,
    dir: std::path::PathBuf,
    outcome: Result<Swap, String>,
    loops: usize,
    events: &mut impl ServeEvents,
) {
    let i = swaps.iter().position(|t| t.dir == dir).unwrap_or_else(|| {
        swaps.push(SwapTally {
            dir,
            reported: 0,
            swap: None,
            error: None,
        });
        swaps.len() - 1
    });
    let tally = &mut swaps[i];
    tally.reported += 1;
    match outcome {
        Ok(swap) => tally.swap = Some(swap),
        Err(e) => {
            tally.error.get_or_insert(e);
        }
    }
    if tally.reported == loops {
        let tally = swaps.swap_remove(i);
        match (tally.error, tally.swap) {
            (None, Some(swap)) => events.swapped(&swap),
            (error, _) => events.swap_failed(&tally.dir, error.as_deref().unwrap_or("not swapped")),
        }
    }
}

/// Serve loop `serve_loop`: serves its actors until the process gets SIGINT or SIGTERM (iceoryx2's
/// signal handling), swapping in the checkpoints that arrive on `loads` between batches.
fn serve(
    engine: &mut Engine,
    cfg: &ServeConfig,
    serve_loop: usize,
    mut model_version: u64,
    loads: &std::sync::mpsc::Receiver<Loaded>,
    stop: &AtomicBool,
    events: &mut impl ServeEvents,
) -> Result<ServeStats, ServeError> {
    let Ports {
        node,
        server,
        listener,
    } = Ports::open(cfg, serve_loop)?;
    let mut actor_wake: Vec<Option<Notifier<ipc::Service>>> =
        (0..cfg.actors).map(|_| None).collect();
    let started = Instant::now();
    events.ready();

    let mut stats = ServeStats::new(cfg.max_batch);
    // When the last batches ended (CLOCK_MONOTONIC ns), newest last: a request sent before one
    // of these ended waited for it.
    let mut batch_ends: VecDeque<u64> = VecDeque::with_capacity(WAITED_MAX);
    // The batch a slot last sent in: slots whose episodes are done drop out of "every active
    // slot is waiting" after two batches, instead of holding every later batch for max_wait.
    let mut last_batch: Vec<Option<u64>> = vec![None; cfg.slots()];
    // Every received request waits here in arrival order, and batches take the oldest: taking
    // them straight from `Server::receive`, which scans clients from index 0, would starve the
    // high-index actors whenever `max_batch` is below the number of actors.
    let mut queue: VecDeque<(Req, Instant)> = VecDeque::with_capacity(cfg.slots() + cfg.actors);
    let mut batch: Vec<(Req, Instant)> = Vec::with_capacity(cfg.max_batch);
    let mut just_served = false;
    let mut last_beat = Instant::now();
    // iceoryx2 hands a SIGTERM to the first loop that asks: that loop tells the others.
    while !stop.load(Ordering::Relaxed) && node.wait(Duration::ZERO).is_ok() {
        if last_beat.elapsed() >= HEARTBEAT {
            events.heartbeat(stats.requests);
            last_beat = Instant::now();
        }
        // Between batches: swap in a checkpoint the loader has read.
        swap_in(
            engine,
            loads,
            started,
            &mut model_version,
            &mut stats,
            events,
        );
        if queue.is_empty() && !wait_for_requests(&server, &listener, cfg, just_served)? {
            break;
        }
        receive_all(&server, &mut queue)?;
        let Some(&(_, oldest)) = queue.front() else {
            just_served = false;
            continue;
        };
        // The batch closes at max_batch, when every active slot is waiting, or max_wait after
        // its oldest request arrived.
        let deadline = oldest + cfg.max_wait;
        let active = last_batch
            .iter()
            .flatten()
            .filter(|&&b| b + 2 >= stats.batches)
            .count()
            .max(1);
        while queue.len() < cfg.max_batch && queue.len() < active && Instant::now() < deadline {
            match listener.timed_wait(|_| {}, deadline.saturating_duration_since(Instant::now())) {
                Err(ListenerWaitError::InterruptSignal) => break,
                other => other.map_err(ipc("batch wait"))?,
            };
            receive_all(&server, &mut queue)?;
        }
        let n = queue.len().min(cfg.max_batch);
        batch.extend(queue.drain(..n));
        for (r, _) in &batch {
            if let Some(b) = last_batch.get_mut(r.slot as usize) {
                *b = Some(stats.batches);
            }
            let waited = batch_ends.iter().filter(|&&end| end > r.sent_ns).count();
            stats.batches_waited[waited.min(WAITED_MAX)] += 1;
        }
        let ended_ns = run_batch(
            engine,
            &mut batch,
            model_version,
            &mut stats,
            &node,
            (cfg, serve_loop),
            &mut actor_wake,
        )?;
        if batch_ends.len() == WAITED_MAX {
            batch_ends.pop_front();
        }
        batch_ends.push_back(ended_ns);
        if let Some(swap) = stats.swaps.last_mut().filter(|s| s.first_answer_ns == 0) {
            swap.first_answer_ns = monotonic_ns();
        }
        just_served = true;
    }
    stop.store(true, Ordering::Relaxed);
    Ok(stats)
}

/// One serve loop's iceoryx2 ports: its node, the server of its act service, and the listener of
/// its wake-up events.
struct Ports {
    node: Node<ipc::Service>,
    server: iceoryx2::port::server::Server<ipc::Service, ActRequest, (), ActResponse, ()>,
    listener: Listener<ipc::Service>,
}

impl Ports {
    fn open(cfg: &ServeConfig, serve_loop: usize) -> Result<Ports, ServeError> {
        // Only errors by default (IOX2_LOG_LEVEL overrides): the default-config notice is noise here.
        set_log_level_from_env_or(LogLevel::Error);
        let node = NodeBuilder::new()
            .config(&node_config(&cfg.run_id)?)
            .create::<ipc::Service>()
            .map_err(ipc("node"))?;
        let act_name = service_name(&cfg.run_id, Service::Act(serve_loop as u32))?;
        let actors = cfg.actors_of(serve_loop);
        let act = node
            .service_builder(&act_name.as_str().try_into().map_err(ipc("service name"))?)
            .request_response::<ActRequest, ActResponse>()
            .max_servers(1)
            // Room for each actor's restarted successor while the dead one's port is not yet
            // cleaned up (iceoryx2 notices dead nodes only when someone looks).
            .max_clients(2 * actors)
            .max_nodes(2 * actors + 2)
            // Off: a closed upstream issue reports stale requests leaking responses with it on.
            .enable_fire_and_forget_requests(false)
            // One request per environment of the actor, and one spare.
            .max_active_requests_per_client(cfg.envs_per_actor + 1)
            .open_or_create()
            .map_err(ipc("act service"))?;
        let server = act.server_builder().create().map_err(ipc("server port"))?;
        // Every actor and a restarted successor of each, and the checkpoint loader.
        let wake = event_service(
            &node,
            &service_name(&cfg.run_id, Service::ServerWake(serve_loop as u32))?,
            2 * actors + 1,
        )?;
        let listener: Listener<ipc::Service> = wake
            .listener_builder()
            .create()
            .map_err(ipc("server-wake listener"))?;
        Ok(Ports {
            node,
            server,
            listener,
        })
    }
}

/// Swaps in each checkpoint the loader has read since the last call, in order.
fn swap_in(
    engine: &mut Engine,
    loads: &std::sync::mpsc::Receiver<Loaded>,
    started: Instant,
    model_version: &mut u64,
    stats: &mut ServeStats,
    events: &mut impl ServeEvents,
) {
    for Loaded {
        dir,
        asked_ns,
        checkpoint,
    } in loads.try_iter()
    {
        match checkpoint.map_err(|e| e.to_string()).and_then(|c| {
            let step = c.sidecar.step as u64;
            engine.swap(c).map(|()| step).map_err(|e| e.to_string())
        }) {
            Ok(step) => {
                *model_version = step;
                let swap = Swap {
                    step,
                    dir: dir.display().to_string(),
                    after_s: started.elapsed().as_secs_f64(),
                    asked_ns,
                    swapped_ns: monotonic_ns(),
                    first_answer_ns: 0,
                };
                events.swapped(&swap);
                stats.swaps.push(swap);
            }
            Err(e) => {
                events.swap_failed(&dir, &e);
                stats.swap_errors.push(format!("{}: {e}", dir.display()));
            }
        }
    }
}

/// With nothing queued: a short spin right after a batch (an idle wait that timed out does not
/// spin again), then a block until an actor notifies, so that an idle loop uses no CPU. False
/// on SIGINT or SIGTERM (the farm's way to end the server).
fn wait_for_requests(
    server: &iceoryx2::port::server::Server<ipc::Service, ActRequest, (), ActResponse, ()>,
    listener: &Listener<ipc::Service>,
    cfg: &ServeConfig,
    just_served: bool,
) -> Result<bool, ServeError> {
    let spin_start = Instant::now();
    let spin = if just_served {
        cfg.spin
    } else {
        Duration::ZERO
    };
    while !server.has_requests().map_err(ipc("poll"))? && spin_start.elapsed() < spin {
        std::hint::spin_loop();
    }
    let waited = if server.has_requests().map_err(ipc("poll"))? {
        listener.try_wait(|_| {})
    } else {
        listener.timed_wait(|_| {}, cfg.idle_poll)
    };
    match waited {
        Err(ListenerWaitError::InterruptSignal) => Ok(false),
        other => Ok(other.map(|_| true).map_err(ipc("idle wait"))?),
    }
}

fn event_service(
    node: &Node<ipc::Service>,
    name: &str,
    actors: usize,
) -> Result<iceoryx2::service::port_factory::event::PortFactory<ipc::Service>, ServeError> {
    Ok(node
        .service_builder(&name.try_into().map_err(ipc("service name"))?)
        .event()
        .max_notifiers(actors + 1)
        .max_listeners(actors + 1)
        .max_nodes(actors + 2)
        .open_or_create()
        .map_err(ipc("event service"))?)
}

fn receive_all(
    server: &iceoryx2::port::server::Server<ipc::Service, ActRequest, (), ActResponse, ()>,
    queue: &mut VecDeque<(Req, Instant)>,
) -> Result<(), ServeError> {
    while let Some(r) = server.receive().map_err(ipc("receive"))? {
        queue.push_back((r, Instant::now()));
    }
    Ok(())
}

fn status_of(e: &InferError) -> Status {
    match e {
        InferError::UnknownSlot { .. } => Status::UnknownSlot,
        InferError::Length { .. } => Status::BadLength,
        InferError::NonFinite { .. } => Status::NonFinite,
        InferError::Duplicate { .. } => Status::Duplicate,
    }
}

/// Answers `batch` and wakes the actors it answered; returns when the batch ended
/// (CLOCK_MONOTONIC ns, stamped before the wake-ups).
fn run_batch(
    engine: &mut Engine,
    batch: &mut Vec<(Req, Instant)>,
    model_version: u64,
    stats: &mut ServeStats,
    node: &Node<ipc::Service>,
    (cfg, serve_loop): (&ServeConfig, usize),
    actor_wake: &mut [Option<Notifier<ipc::Service>>],
) -> Result<u64, ServeError> {
    let started = Instant::now();
    let started_cpu = procs::thread_cpu_ns();
    // Requests the engine never sees: another protocol, or an actor that cannot be woken.
    let refusal = |r: &ActRequest| {
        if r.protocol != PROTOCOL_VERSION {
            Some(Status::ProtocolMismatch)
        } else if r.actor as usize >= cfg.actors
            || shm_schema::loop_of(r.actor as usize, cfg.loops) != serve_loop
        {
            // Not this loop's actor: its answer would come from another copy of the weights,
            // and its wake-up from the wrong loop.
            Some(Status::UnknownActor)
        } else if r.slot as usize / cfg.envs_per_actor != r.actor as usize {
            // Actor a owns slots a * envs_per_actor ..: another's would mix two contexts.
            Some(Status::UnknownSlot)
        } else {
            None
        }
    };
    let (current, refused): (Vec<usize>, Vec<usize>) =
        (0..batch.len()).partition(|&i| refusal(&batch[i].0).is_none());
    let requests: Vec<Request> = current
        .iter()
        .map(|&i| {
            let r = &*batch[i].0;
            Request {
                slot: r.slot as usize,
                reset: r.flags & RESET != 0,
                obs: r.obs(),
                target: r.target(),
            }
        })
        .collect();
    let replies = if cfg.null_model {
        let act_dim = engine.checkpoint().sidecar.policy.act_dim;
        requests
            .iter()
            .map(|_| {
                Ok(crate::engine::Reply {
                    action: vec![0.0; act_dim],
                    waypoint: vec![],
                })
            })
            .collect()
    } else {
        engine.act(&requests)
    };
    let compute = started.elapsed();
    let compute_cpu_ns = procs::thread_cpu_ns().saturating_sub(started_cpu);
    let compute_us = compute.as_micros() as u32;
    stats.batches += 1;
    stats.batch_sizes[batch.len().min(cfg.max_batch)] += 1;
    stats.compute_us += compute_us as u64;
    histogram::record(&mut stats.batch_compute_ns, compute.as_nanos() as u64);
    histogram::record(&mut stats.batch_cpu_ns, compute_cpu_ns);
    let mut answers: Vec<(usize, ActResponse)> = Vec::with_capacity(batch.len());
    for (&i, reply) in current.iter().zip(replies) {
        let (r, arrived) = (&batch[i].0, batch[i].1);
        let mut resp = match reply {
            Ok(reply) if reply.action.len() <= MAX_ACT && reply.waypoint.len() <= MAX_WAYPOINT => {
                let mut resp = ActResponse::status(Status::Ok, r.seq, model_version);
                resp.action_len = reply.action.len() as u32;
                resp.action[..reply.action.len()].copy_from_slice(&reply.action);
                resp.waypoint_len = reply.waypoint.len() as u32;
                resp.waypoint[..reply.waypoint.len()].copy_from_slice(&reply.waypoint);
                resp
            }
            Ok(_) => ActResponse::status(Status::BadLength, r.seq, model_version),
            Err(e) => ActResponse::status(status_of(&e), r.seq, model_version),
        };
        resp.batch_size = batch.len() as u32;
        resp.queue_us = started.saturating_duration_since(arrived).as_micros() as u32;
        resp.compute_us = compute_us;
        answers.push((i, resp));
    }
    for &i in &refused {
        let r = &batch[i].0;
        answers.push((
            i,
            ActResponse::status(
                refusal(r).unwrap_or(Status::ProtocolMismatch),
                r.seq,
                model_version,
            ),
        ));
    }
    let mut answered = vec![false; cfg.actors];
    for (i, resp) in answers {
        let r = &batch[i].0;
        stats.requests += 1;
        stats.errors += (resp.status != Status::Ok as u32) as u64;
        let mut resp = resp;
        resp.answered_ns = monotonic_ns();
        if r.send_copy(resp).is_err() {
            stats.undelivered += 1;
            continue;
        }
        if let Some(a) = answered.get_mut(r.actor as usize) {
            *a = true;
        }
    }
    // The batch's end, before any wake-up: a woken actor on this loop's CPU can run (and send
    // its next request) before this loop runs again.
    let ended_ns = monotonic_ns();
    // One wake-up per actor, however many of its environments the batch answered.
    for actor in (0..cfg.actors).filter(|&a| answered[a]) {
        if actor_wake[actor].is_none() {
            let svc = event_service(
                node,
                &service_name(&cfg.run_id, Service::ActorWake(actor as u32))?,
                2,
            )?;
            actor_wake[actor] = Some(
                svc.notifier_builder()
                    .create()
                    .map_err(ipc("actor-wake notifier"))?,
            );
        }
        if let Some(n) = &actor_wake[actor] {
            // A dead actor's listener may be gone; its successor opens the service anew.
            let _ = n.notify();
        }
    }
    batch.clear();
    Ok(ended_ns)
}
