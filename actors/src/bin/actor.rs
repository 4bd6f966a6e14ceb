//! `wt-actor`: one evaluation actor process. The farm starts it and talks to it in
//! `control` lines: once its envs and services are up it writes `ready` and waits
//! for `run` on stdin (the farm's start barrier, with the episode seeds); then it runs them
//! against the farm's inference server and writes each episode as it ends and a heartbeat about
//! every second. Then it reads the next command: another `run` (the next round), or `finish`,
//! after which it writes a last `report` with its latency histograms, CPU time and peak RSS and
//! exits. Closed stdin means the farm is gone: it exits. It never links libtorch.

use std::io::{BufRead, Write};
use std::process::ExitCode;
use std::time::Duration;

use actors::rollout::{run, Fault, RolloutConfig};
use clap::Parser;
use control::histogram::to_pairs;
use control::{from_line, to_line};
use control::{ActorCommand, ActorMessage, ActorReport};
use procs::{libtorch_mapped, own_usage, CpuSet};

/// One evaluation actor.
#[derive(Debug, Parser)]
#[command(name = "wt-actor", version)]
struct Args {
    /// The farm's run id.
    #[arg(long)]
    run_id: String,
    /// This actor process's index.
    #[arg(long)]
    actor: u32,
    /// The server's serve loop that answers this actor.
    #[arg(long, default_value_t = 0)]
    serve_loop: u32,
    /// The slot of this actor's first environment (the rest follow it).
    #[arg(long)]
    first_slot: u32,
    /// Environments this actor runs.
    #[arg(long, default_value_t = 1)]
    envs: usize,
    /// Task name, e.g. hopper or pointmaze-large.
    #[arg(long)]
    task: String,
    /// AntMaze: `d4rl` (the default; D4RL files) or `gymnasium` (data collected in Gymnasium's
    /// coordinates, such as Minari's).
    #[arg(long)]
    frame: Option<envs::eval_env::Frame>,
    /// Reward tasks: the initial omega, comma-separated.
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    omega: Vec<f32>,
    /// Reward tasks: C, the CRTG divisor.
    #[arg(long, default_value_t = 1.0)]
    crtg_divisor: f32,
    /// Decrement omega's last entry by reward / C each step.
    #[arg(long)]
    decrement_crtg: bool,
    /// Microseconds to spin on a response before blocking.
    #[arg(long, default_value_t = 50)]
    spin_us: u64,
    /// Wake the server once per pass over the envs instead of after each request.
    #[arg(long)]
    wake_per_pass: bool,
    /// Seconds without an answer before giving up.
    #[arg(long, default_value_t = 30.0)]
    timeout_s: f64,
    /// Record this many first steps of each episode (state, target, action, waypoint).
    #[arg(long, default_value_t = 0)]
    trace_steps: usize,
    /// Cut episodes after this many steps (default: the task's limit).
    #[arg(long)]
    max_episode_steps: Option<usize>,
    /// What steps the envs: `gymnasium` (`env.step`) or `mujoco` (`mj_step` from Rust).
    #[arg(long, default_value = "gymnasium")]
    env_backend: control::EnvBackend,
    /// Run only on these CPUs (`taskset -c` syntax, e.g. `1` or `1-3`); default: wherever allowed.
    #[arg(long)]
    cpus: Option<CpuSet>,
}

fn send(msg: &ActorMessage) {
    let mut out = std::io::stdout().lock();
    // A closed stdout means the farm is gone; its death signal ends this process.
    let _ = writeln!(out, "{}", to_line(msg));
    let _ = out.flush();
}

/// `WT_FAULTS`: faults to inject, for the farm's fault tests (see `actors::rollout::Fault`).
fn faults() -> Result<Vec<Fault>, String> {
    let Ok(text) = std::env::var("WT_FAULTS") else {
        return Ok(vec![]);
    };
    text.split(',')
        .filter(|f| !f.trim().is_empty())
        .map(|f| f.parse().map_err(|e| format!("WT_FAULTS: {e}")))
        .collect()
}

fn main() -> ExitCode {
    let a = Args::parse();
    // Before anything starts a thread (Python, iceoryx2), so the whole process is bound.
    if let Some(cpus) = &a.cpus {
        if let Err(e) = cpus.pin_current_thread() {
            eprintln!("error: cannot pin wt-actor to CPUs {cpus}: {e}");
            return ExitCode::FAILURE;
        }
    }
    let faults = match faults() {
        Ok(f) => f,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::FAILURE;
        }
    };
    let cfg = RolloutConfig {
        run_id: a.run_id,
        actor: a.actor,
        serve_loop: a.serve_loop,
        first_slot: a.first_slot,
        envs: a.envs,
        task: a.task,
        frame: a.frame,
        env_backend: a.env_backend,
        max_episode_steps: a.max_episode_steps,
        omega: a.omega,
        crtg_divisor: a.crtg_divisor,
        decrement_crtg: a.decrement_crtg,
        spin: Duration::from_micros(a.spin_us),
        wake_per_pass: a.wake_per_pass,
        // Longer than a Duration holds: never.
        response_timeout: Duration::try_from_secs_f64(a.timeout_s).unwrap_or(Duration::MAX),
        trace_steps: a.trace_steps,
        faults,
    };
    let mut at_barrier = true;
    let next = || {
        if std::mem::take(&mut at_barrier) {
            send(&ActorMessage::Ready);
        }
        let mut line = String::new();
        // EOF or a line that is not a command: the farm is gone or confused; either way, no work.
        std::io::stdin()
            .lock()
            .read_line(&mut line)
            .ok()
            .filter(|&n| n > 0)?;
        match from_line::<ActorCommand>(&line)? {
            ActorCommand::Run { seeds } => Some(seeds),
            ActorCommand::Finish => None,
        }
    };
    match run(&cfg, next, |m| send(&m)) {
        Ok(r) => {
            let (cpu_s, max_rss_kb) = own_usage();
            send(&ActorMessage::Report(ActorReport {
                actor: cfg.actor,
                round_trip_ns: to_pairs(&r.round_trip_ns),
                answer_ns: to_pairs(&r.answer_ns),
                env_step_ns: to_pairs(&r.env_step_ns),
                cpu_s,
                work_cpu_s: r.work_cpu_s,
                max_rss_kb,
                libtorch_mapped: libtorch_mapped(),
                times: r.times,
            }));
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
