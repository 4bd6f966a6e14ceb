//! `wt-actor`: one evaluation actor process. The farm (`wt eval`) starts it; once its envs and
//! services are up it prints `ready` and waits for a line on stdin (the farm's start barrier),
//! then runs episodes against the farm's inference server and prints JSON lines on stdout: one
//! `{"episode": ..}` per episode, then one `{"report": ..}` with its latency histograms, CPU
//! time and peak RSS. It never links libtorch.

use std::io::Write;
use std::process::ExitCode;
use std::time::Duration;

use actors::process::{libtorch_mapped, own_usage, CpuSet};
use actors::rollout::{run, RolloutConfig};
use shm_schema::report::to_pairs;
use clap::Parser;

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
    frame: Option<actors::eval_env::Frame>,
    /// Episodes in all, split over the environments.
    #[arg(long)]
    episodes: usize,
    /// Seed of this actor's first episode (the others count up from it).
    #[arg(long)]
    seed: u64,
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
    /// Seconds without an answer before giving up.
    #[arg(long, default_value_t = 30)]
    timeout_s: u64,
    /// Run only on these CPUs (`taskset -c` syntax, e.g. `1` or `1-3`); default: wherever allowed.
    #[arg(long)]
    cpus: Option<CpuSet>,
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
    let cfg = RolloutConfig {
        run_id: a.run_id,
        actor: a.actor,
        first_slot: a.first_slot,
        envs: a.envs,
        task: a.task,
        frame: a.frame,
        episodes: a.episodes,
        seed: a.seed,
        omega: a.omega,
        crtg_divisor: a.crtg_divisor,
        decrement_crtg: a.decrement_crtg,
        spin: Duration::from_micros(a.spin_us),
        response_timeout: Duration::from_secs(a.timeout_s),
    };
    let barrier = || {
        println!("ready");
        let _ = std::io::stdout().flush();
        let mut go = String::new();
        let _ = std::io::stdin().read_line(&mut go);
    };
    match run(&cfg, barrier) {
        Ok(report) => {
            for e in &report.episodes {
                println!("{}", serde_json::json!({ "episode": e }));
            }
            let (cpu_s, max_rss_kb) = own_usage();
            println!(
                "{}",
                serde_json::json!({ "report": {
                    "actor": cfg.actor,
                    "round_trip_ns": to_pairs(&report.round_trip_ns),
                    "answer_ns": to_pairs(&report.answer_ns),
                    "env_step_ns": to_pairs(&report.env_step_ns),
                    "cpu_s": cpu_s,
                    "work_cpu_s": report.work_cpu_s,
                    "max_rss_kb": max_rss_kb,
                    "libtorch_mapped": libtorch_mapped(),
                }})
            );
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
