//! `wt-server`: the farm's inference server. The farm starts it; it writes
//! [`ServerMessage`] lines on stdout: `ready` once its services exist, a heartbeat about every
//! second, `swapped` (or `swap_failed`) for each checkpoint the farm asks for on its stdin
//! (`ServerCommand::Load`), and its statistics after SIGTERM. Its own binary, so that it links libtorch and not
//! libpython (the actors do the opposite).

use std::io::Write;
use std::num::NonZeroUsize;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Duration;

use anyhow::{Context, Result};
use clap::Parser;
use control::histogram;
use control::to_line;
use control::{BatchShape, Precision, ServerMessage, ServerStats, Swap, WaypointMode};
use learner::Checkpoint;
use serve::server::{checkpoint_loader, copies_per_loop, serve_loops, ServeConfig, ServeEvents};
use serve::Engine;

/// The eval farm's inference server.
#[derive(Debug, Parser)]
#[command(name = "wt-server", version)]
struct Args {
    /// A checkpoint directory or a run directory.
    #[arg(long)]
    checkpoint: PathBuf,
    /// The farm's run id (service names derive from it).
    #[arg(long)]
    run_id: String,
    /// Actor processes.
    #[arg(long)]
    actors: usize,
    /// Environments of each actor process.
    #[arg(long, default_value_t = 1)]
    envs_per_actor: usize,
    /// Largest batch.
    #[arg(long, default_value_t = 64)]
    max_batch: usize,
    /// Microseconds a batch waits for more requests after its first.
    #[arg(long, default_value_t = 200)]
    max_wait_us: u64,
    /// `cached` (each state's waypoint once) or `recompute` (all context states every step, as
    /// the reference loop).
    #[arg(long, default_value = "cached")]
    waypoints: WaypointMode,
    /// libtorch threads of each serve loop.
    #[arg(long, default_value_t = 1)]
    threads: usize,
    /// Serve loops, each with its own weights, answering actors `w, w + loops, ...`.
    #[arg(long, default_value_t = 1)]
    loops: usize,
    /// Answer zero actions without running the model (measures the IPC path alone).
    #[arg(long)]
    null_model: bool,
    /// bf16: build no kernels before `ready`; oneDNN then builds each shape's inside the first
    /// batch of that shape.
    #[arg(long)]
    no_warm_up: bool,
    /// Microseconds to poll for the next request after a batch before blocking.
    #[arg(long, default_value_t = 1500)]
    spin_us: u64,
    /// `fp32`, or `bf16` (weights and activations in bfloat16).
    #[arg(long, default_value = "fp32")]
    precision: Precision,
    /// `dynamic` (each batch's own rows and longest context) or `fixed` (every forward padded
    /// to the loop's largest batch and the full context: answers that repeat bit for bit).
    #[arg(long, default_value = "dynamic")]
    batch_shape: BatchShape,
    /// Run only on these CPUs (`taskset -c` syntax, e.g. `0`); default: wherever allowed.
    #[arg(long)]
    cpus: Option<procs::CpuSet>,
    /// Bind serve loop `w` to the `w`-th of these CPUs (round robin), e.g. `0,1`.
    #[arg(long)]
    loop_cpus: Option<procs::CpuSet>,
}

fn send(msg: &ServerMessage) {
    let mut out = std::io::stdout().lock();
    // A closed stdout means the farm is gone; its death signal ends this process.
    let _ = writeln!(out, "{}", to_line(msg));
    let _ = out.flush();
}

/// The serve loop's events as control lines on stdout.
struct Lines {
    cpu_at_ready: f64,
}

impl ServeEvents for Lines {
    fn ready(&mut self) {
        self.cpu_at_ready = procs::own_usage().0;
        send(&ServerMessage::Ready);
    }
    fn heartbeat(&mut self, requests: u64) {
        send(&ServerMessage::Heartbeat { requests });
    }
    fn swapped(&mut self, swap: &Swap) {
        send(&ServerMessage::Swapped(swap.clone()));
    }
    fn swap_failed(&mut self, dir: &Path, error: &str) {
        send(&ServerMessage::SwapFailed {
            dir: dir.display().to_string(),
            error: error.to_string(),
        });
    }
}

fn run(args: Args) -> Result<()> {
    anyhow::ensure!(
        args.actors >= 1 && args.envs_per_actor >= 1 && args.max_batch >= 1,
        "--actors, --envs-per-actor and --max-batch must be at least 1"
    );
    anyhow::ensure!(args.threads >= 1, "--threads must be at least 1");
    anyhow::ensure!(
        (1..=args.actors).contains(&args.loops),
        "--loops must be 1 to --actors ({})",
        args.actors
    );
    // Before libtorch starts its thread pool, so every thread of the server is bound.
    if let Some(cpus) = &args.cpus {
        cpus.pin_current_thread()
            .with_context(|| format!("pinning wt-server to CPUs {cpus}"))?;
    }
    learner::runtime::set_threads(args.threads);
    let ckpt = Checkpoint::load(&args.checkpoint, tch::Device::Cpu)
        .with_context(|| format!("loading checkpoint {}", args.checkpoint.display()))?;
    ckpt.sidecar.check_task_env(&ckpt.dir)?;
    let version = ckpt.sidecar.step as u64;
    let cfg = ServeConfig {
        run_id: args.run_id,
        actors: args.actors,
        envs_per_actor: args.envs_per_actor,
        max_batch: args.max_batch,
        max_wait: Duration::from_micros(args.max_wait_us),
        // Short enough for a heartbeat a second, long enough that an idle server costs nothing.
        idle_poll: Duration::from_millis(250),
        null_model: args.null_model,
        spin: Duration::from_micros(args.spin_us),
        loops: args.loops,
        threads: args.threads,
    };
    // Each loop its own copy of the weights: libtorch modules are not shared across threads here.
    let mut engines = vec![];
    for (serve_loop, ckpt) in copies_per_loop(Ok(ckpt), args.loops)
        .into_iter()
        .enumerate()
    {
        let mut engine = Engine::new(
            ckpt.context("copying the checkpoint for a serve loop")?,
            args.waypoints,
            args.precision,
            cfg.slots(),
            tch::Device::Cpu,
        );
        if args.batch_shape == BatchShape::Fixed {
            let rows = cfg.max_batch.min(cfg.slots_of(serve_loop));
            engine = engine
                .with_fixed_shape(NonZeroUsize::new(rows).context("a serve loop with no slots")?);
        }
        // Before `ready`, so that kernels are built outside the farm's measured run.
        if !args.no_warm_up {
            engine.warm_up(cfg.max_batch);
        }
        engines.push(engine);
    }
    let pins = (0..args.loops)
        .map(|w| args.loop_cpus.as_ref().map(|cpus| cpus.nth(w)))
        .collect();
    let loads = checkpoint_loader(
        &cfg.run_id,
        args.loops,
        std::io::BufReader::new(std::io::stdin()),
    );
    let mut lines = Lines { cpu_at_ready: 0.0 };
    let s = serve_loops(engines, &cfg, version, loads, pins, &mut lines)?;
    let cpu_at_ready = lines.cpu_at_ready;
    let (cpu_s, max_rss_kb) = procs::own_usage();
    send(&ServerMessage::Stats(ServerStats {
        requests: s.requests,
        errors: s.errors,
        undelivered: s.undelivered,
        batches: s.batches,
        batch_sizes: s
            .batch_sizes
            .iter()
            .enumerate()
            .filter(|&(_, &c)| c > 0)
            .map(|(n, &c)| (n, c))
            .collect(),
        compute_us: s.compute_us,
        batch_compute_ns: histogram::to_pairs(&s.batch_compute_ns),
        batch_cpu_ns: histogram::to_pairs(&s.batch_cpu_ns),
        swaps: s.swaps,
        swap_errors: s.swap_errors,
        cpu_s,
        work_cpu_s: cpu_s - cpu_at_ready,
        max_rss_kb,
        batches_waited: s.batches_waited,
        requests_by_loop: s.requests_by_loop,
    }));
    Ok(())
}

fn main() -> ExitCode {
    match run(Args::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
