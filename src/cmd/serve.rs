//! `wt serve`: the farm's inference server. `wt eval` starts it; it prints `ready` once its
//! services exist, serves until SIGTERM, then prints its statistics as one JSON line.

use std::path::PathBuf;
use std::time::Duration;

use anyhow::{Context, Result};
use learner::infer::{Engine, Precision, WaypointMode};
use learner::serve::{serve, ServeConfig};
use learner::Checkpoint;

/// `wt serve` arguments.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// A checkpoint directory or a run directory.
    #[arg(long)]
    pub checkpoint: PathBuf,
    /// The farm's run id (service names derive from it).
    #[arg(long)]
    pub run_id: String,
    /// Actor processes.
    #[arg(long)]
    pub actors: usize,
    /// Environments of each actor process.
    #[arg(long, default_value_t = 1)]
    pub envs_per_actor: usize,
    /// Largest batch.
    #[arg(long, default_value_t = 64)]
    pub max_batch: usize,
    /// Microseconds a batch waits for more requests after its first.
    #[arg(long, default_value_t = 200)]
    pub max_wait_us: u64,
    /// `cached` (each state's waypoint once) or `recompute` (all context states every step, as
    /// the reference loop).
    #[arg(long, default_value = "cached")]
    pub waypoints: String,
    /// libtorch threads of the server.
    #[arg(long, default_value_t = 1)]
    pub threads: usize,
    /// Answer zero actions without running the model (measures the IPC path alone).
    #[arg(long)]
    pub null_model: bool,
    /// Microseconds to poll for the next request after a batch before blocking.
    #[arg(long, default_value_t = 1500)]
    pub spin_us: u64,
    /// `fp32`, or `bf16` (weights and activations in bfloat16).
    #[arg(long, default_value = "fp32")]
    pub precision: String,
    /// Run only on these CPUs (`taskset -c` syntax, e.g. `0`); default: wherever allowed.
    #[arg(long)]
    pub cpus: Option<actors::CpuSet>,
    /// Hot swap: serve whatever this run directory's `checkpoint` link points at, as it changes.
    #[arg(long)]
    pub watch: Option<PathBuf>,
}

/// The precision a `--precision` / `farm.precision` value names.
pub fn precision(s: &str) -> Result<Precision> {
    match s {
        "fp32" => Ok(Precision::Fp32),
        "bf16" => Ok(Precision::Bf16),
        other => anyhow::bail!("precision `{other}`: expected `fp32` or `bf16`"),
    }
}

/// The waypoint mode a `--waypoints` / `farm.waypoints` value names.
pub fn waypoint_mode(s: &str) -> Result<WaypointMode> {
    match s {
        "cached" => Ok(WaypointMode::Cached),
        "recompute" => Ok(WaypointMode::Recompute),
        other => anyhow::bail!("waypoints `{other}`: expected `cached` or `recompute`"),
    }
}

/// Runs the server.
pub fn run(args: Args) -> Result<()> {
    let mode = waypoint_mode(&args.waypoints)?;
    let precision = precision(&args.precision)?;
    anyhow::ensure!(args.actors >= 1 && args.envs_per_actor >= 1 && args.max_batch >= 1, "--actors, --envs-per-actor and --max-batch must be at least 1");
    if let Some(run) = &args.watch {
        std::fs::read_link(run.join("checkpoint")).with_context(|| format!("--watch {}: no `checkpoint` link to follow there", run.display()))?;
    }
    // Before libtorch starts its thread pool, so every thread of the server is bound.
    if let Some(cpus) = &args.cpus {
        cpus.pin_current_thread().with_context(|| format!("pinning wt serve to CPUs {cpus}"))?;
    }
    learner::train::set_threads(args.threads);
    let ckpt = Checkpoint::load(&args.checkpoint, tch::Device::Cpu).with_context(|| format!("loading checkpoint {}", args.checkpoint.display()))?;
    let version = ckpt.sidecar.step as u64;
    let cfg = ServeConfig {
        run_id: args.run_id,
        actors: args.actors,
        slots_per_actor: args.envs_per_actor,
        max_batch: args.max_batch,
        max_wait: Duration::from_micros(args.max_wait_us),
        idle_poll: Duration::from_secs(1),
        null_model: args.null_model,
        spin: Duration::from_micros(args.spin_us),
        watch: args.watch,
        watch_interval: Duration::from_millis(250),
    };
    let mut engine = Engine::new(ckpt, mode, precision, cfg.slots(), tch::Device::Cpu);
    // `ready` goes out once the services exist: the farm starts actors only then.
    let mut cpu_at_ready = 0.0;
    let stats = serve(&mut engine, &cfg, version, || {
        cpu_at_ready = actors::process::own_usage().0;
        println!("ready")
    })?;
    let (cpu_s, max_rss_kb) = actors::process::own_usage();
    println!("{}", serde_json::json!({ "server": stats, "cpu_s": cpu_s, "work_cpu_s": cpu_s - cpu_at_ready, "max_rss_kb": max_rss_kb }));
    Ok(())
}
