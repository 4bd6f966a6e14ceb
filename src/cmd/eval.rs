//! `wt eval`: the eval farm. Starts one inference server (`wt serve`) and N actor processes
//! (`wt-actor`), collects their episodes and measurements, reaps every child, and writes
//! `eval/episodes.jsonl`, `eval/summary.json` and `eval/latency.hgrm` atomically.

use std::io::{BufRead, BufReader, Read};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use hdrhistogram::Histogram;
use learner::Checkpoint;
use serde::{Deserialize, Serialize};
use shm_schema::report;

use crate::config::ConfigArgs;

/// `[farm]` in run.toml.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FarmConfig {
    /// Actor processes.
    pub actors: usize,
    /// Environments each actor process steps (its requests are in flight together).
    pub envs_per_actor: usize,
    /// Episodes in all, split across actors.
    pub episodes: usize,
    /// Seed of the first episode; episode i uses seed + i.
    pub seed: u64,
    /// Largest batch the server forms.
    pub max_batch: usize,
    /// Microseconds a batch waits for more requests after its first.
    pub max_wait_us: u64,
    /// `cached` or `recompute`.
    pub waypoints: String,
    /// libtorch threads of the server.
    pub server_threads: usize,
    /// Microseconds an actor spins on its response before blocking.
    pub spin_us: u64,
    /// Microseconds the server polls for the next request after a batch before blocking.
    pub server_spin_us: u64,
    /// Reward tasks: the target return as a D4RL normalised score (paper: 95 on hopper-medium-replay).
    pub return_target: f64,
    /// The server answers zero actions without running the model (IPC benchmark).
    pub null_model: bool,
    /// `fp32` or `bf16` arithmetic in the server.
    pub precision: String,
    /// `split`: the server on `server_threads` CPUs of its own, the actors on the rest, so that
    /// env steps overlap inference instead of preempting it; `shared`: the OS places everything.
    pub placement: String,
    /// Hot swap: the server serves whatever the run's `checkpoint` link points at, as training
    /// saves new checkpoints (`train.save_every`).
    pub hot_swap: bool,
}

/// Which CPUs the server and the actors run on.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Placement {
    /// The server's CPUs (None: not pinned).
    pub server: Option<actors::CpuSet>,
    /// The actors' CPUs (None: not pinned).
    pub actors: Option<actors::CpuSet>,
}

impl Placement {
    /// The placement `farm.placement` names on the CPUs `allowed`. `split` needs more CPUs than
    /// server threads; with fewer it falls back to `shared`.
    pub fn plan(placement: &str, server_threads: usize, allowed: &actors::CpuSet) -> Result<Placement> {
        let shared = Placement { server: None, actors: None };
        match placement {
            "shared" => Ok(shared),
            "split" if allowed.len() > server_threads => {
                let (server, rest) = allowed.cpus().split_at(server_threads);
                Ok(Placement { server: actors::CpuSet::new(server.to_vec()), actors: actors::CpuSet::new(rest.to_vec()) })
            }
            "split" => Ok(shared),
            other => bail!("farm.placement `{other}`: expected `split` or `shared`"),
        }
    }
}

/// `wt eval` arguments.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// A run directory or checkpoint directory.
    #[arg(long)]
    pub checkpoint: PathBuf,
    /// Actor processes (overrides farm.actors).
    #[arg(long)]
    pub actors: Option<usize>,
    /// Episodes in all (overrides farm.episodes).
    #[arg(long)]
    pub episodes: Option<usize>,
    #[command(flatten)]
    pub config: ConfigArgs,
    /// Where `eval/` goes (default: the checkpoint's run directory).
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// The table `wt eval` prints, and `summary.json`.
#[derive(Debug, Clone, Serialize)]
pub struct Summary {
    /// Task.
    pub task: String,
    /// Episodes.
    pub episodes: usize,
    /// Mean normalised score.
    pub score_mean: f64,
    /// Its standard deviation over episodes.
    pub score_std: f64,
    /// Share of successful episodes.
    pub success_rate: f64,
    /// Environment steps of all actors per second of wall time.
    pub steps_per_s: f64,
    /// Round trip percentiles, microseconds: request sent to answer read by the actor.
    pub latency_us: serde_json::Value,
    /// Request sent to answer sent by the server, microseconds (the round trip without the
    /// actor's own delay in reading it while it steps its other environments).
    pub answer_latency_us: serde_json::Value,
    /// One batch's forward passes in the server, microseconds.
    pub batch_compute_us: serde_json::Value,
    /// p99 of the round trip and of the answer latency over the median batch compute time.
    pub p99_over_median_batch: serde_json::Value,
    /// Environment step percentiles, microseconds.
    pub env_step_us: serde_json::Value,
    /// Actor processes.
    pub actors: usize,
    /// Environments each actor process steps (its requests are in flight together).
    pub envs_per_actor: usize,
    /// `[batch size, batches]`.
    pub batch_sizes: Vec<(usize, u64)>,
    /// Per process: CPU seconds and peak RSS.
    pub processes: Vec<serde_json::Value>,
    /// Share of all cores' time idle while the farm ran (from /proc/stat).
    pub cores_idle_share: f64,
    /// CPU microseconds per env step after start-up: the server's, and all actors' together.
    pub cpu_us_per_step: serde_json::Value,
    /// Share of the rollouts' wall time the server spent in forward passes: near 1, the server
    /// is what limits throughput; well below, the actors are.
    pub server_compute_share: f64,
    /// Wall time of the rollouts from the start barrier, seconds (start-up excluded).
    pub wall_s: f64,
    /// The server's CPUs (`all`: not pinned).
    pub server_cpus: String,
    /// The actors' CPUs (`all`: not pinned).
    pub actor_cpus: String,
    /// Checkpoints swapped in while the farm ran (`farm.hot_swap`): `{step, dir, after_s}`.
    pub swaps: serde_json::Value,
    /// Checkpoints the server could not load or would not serve, with why.
    pub swap_errors: serde_json::Value,
    /// Farm settings used.
    pub farm: FarmConfig,
}

fn cpu_times() -> Option<(u64, u64)> {
    let stat = std::fs::read_to_string("/proc/stat").ok()?;
    let line = stat.lines().next()?;
    let v: Vec<u64> = line.split_whitespace().skip(1).filter_map(|x| x.parse().ok()).collect();
    let idle = v.get(3)? + v.get(4).copied().unwrap_or(0);
    Some((idle, v.iter().sum()))
}

fn percentiles_us(h: &Histogram<u64>) -> serde_json::Value {
    let us = |q: f64| h.value_at_quantile(q) as f64 / 1000.0;
    serde_json::json!({ "p50": us(0.5), "p90": us(0.9), "p99": us(0.99), "p999": us(0.999), "max": h.max() as f64 / 1000.0 })
}

/// HdrHistogram's percentile-distribution text (values in microseconds).
fn hgrm(h: &Histogram<u64>) -> String {
    let mut s = format!("{:>12} {:>14} {:>10} {:>14}\n\n", "Value", "Percentile", "TotalCount", "1/(1-Percentile)");
    for v in h.iter_quantiles(1) {
        let q = v.quantile_iterated_to();
        let inv = if q < 1.0 { format!("{:.2}", 1.0 / (1.0 - q)) } else { "inf".into() };
        s += &format!("{:>12.3} {:>14.12} {:>10} {:>14}\n", v.value_iterated_to() as f64 / 1000.0, q, h.count_between(0, v.value_iterated_to()), inv);
    }
    s += &format!("#[Mean = {:.3}, StdDeviation = {:.3}]\n#[Max = {:.3}, Total count = {}]\n", h.mean() / 1000.0, h.stdev() / 1000.0, h.max() as f64 / 1000.0, h.len());
    s
}

struct Farm {
    server: Child,
    actors: Vec<Child>,
}

impl Farm {
    /// Ends every child still running and reaps them all, so none is left a zombie.
    fn shutdown(&mut self) {
        for c in self.actors.iter_mut().chain(std::iter::once(&mut self.server)) {
            if matches!(c.try_wait(), Ok(None)) {
                // SAFETY: kill on our own child's pid.
                unsafe { libc::kill(c.id() as i32, libc::SIGTERM) };
            }
        }
        let deadline = Instant::now() + Duration::from_secs(5);
        for c in self.actors.iter_mut().chain(std::iter::once(&mut self.server)) {
            while matches!(c.try_wait(), Ok(None)) && Instant::now() < deadline {
                std::thread::sleep(Duration::from_millis(20));
            }
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

impl Drop for Farm {
    fn drop(&mut self) {
        self.shutdown();
    }
}

fn sibling_binary(name: &str) -> Result<PathBuf> {
    let exe = std::env::current_exe().context("locating the wt binary")?;
    let path = exe.parent().map(|d| d.join(name)).context("the wt binary has no folder")?;
    anyhow::ensure!(path.exists(), "{} not found beside {} (build it: cargo build --release --bins)", path.display(), exe.display());
    Ok(path)
}

/// Runs the farm and writes its outputs; returns the summary.
pub fn eval(checkpoint: &Path, farm: &FarmConfig, out: Option<&Path>) -> Result<(PathBuf, Summary)> {
    anyhow::ensure!(farm.actors >= 1, "farm.actors must be at least 1");
    anyhow::ensure!(farm.envs_per_actor >= 1, "farm.envs_per_actor must be at least 1");
    anyhow::ensure!(farm.episodes >= farm.actors, "farm.episodes ({}) must be at least farm.actors ({})", farm.episodes, farm.actors);
    super::serve::waypoint_mode(&farm.waypoints).context("farm.waypoints")?;
    super::serve::precision(&farm.precision).context("farm.precision")?;
    let placement = Placement::plan(&farm.placement, farm.server_threads.max(1), &actors::CpuSet::allowed())?;
    let (step_dir, side) = Checkpoint::read_sidecar(checkpoint).with_context(|| format!("reading checkpoint {}", checkpoint.display()))?;
    // <run>/checkpoint is a symlink to <run>/checkpoints/step-N: resolve it to find <run>.
    let step_dir = step_dir.canonicalize().with_context(|| format!("resolving {}", step_dir.display()))?;
    let checkpoint_run = step_dir.parent().and_then(Path::parent).map(Path::to_path_buf).unwrap_or_else(|| step_dir.clone());
    if farm.hot_swap && std::fs::read_link(checkpoint_run.join("checkpoint")).is_err() {
        bail!("farm.hot_swap: {} has no `checkpoint` link to watch (give a run directory's checkpoint)", checkpoint_run.display());
    }
    let run_dir = out.map(Path::to_path_buf).unwrap_or_else(|| checkpoint_run.clone());
    let task = side.task.clone();
    let goal_task = side.slots.goal_dim.is_some();
    // Reward tasks: omega from the target return, as the reference's evaluation builds it.
    let target_return = task.ref_min + (task.ref_max - task.ref_min) * farm.return_target / 100.0;
    let c = side.reward_scale.map(|s| s.crtg_divisor).unwrap_or(1.0);
    let artg = target_return / task.max_episode_steps as f64;
    let crtg = target_return / c as f64;
    use learner::config::ConditioningVariant::*;
    let omega: Vec<f64> = match side.slots.variant {
        _ if goal_task => vec![],
        WaypointNet => vec![artg, crtg],
        ConstantArtg => vec![artg],
        _ => vec![crtg],
    };
    let decrement = !goal_task && side.slots.variant != ConstantArtg;
    // Minari's AntMaze data are in Gymnasium's coordinates, D4RL's in its mirrored frame.
    let frame = (task.name.starts_with("antmaze") && side.dataset.format == Some(learner::data::Format::Minari)).then_some("gymnasium");
    // Unique per farm on this machine: pid plus wall-clock nanoseconds.
    let nanos = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.subsec_nanos()).unwrap_or(0);
    let run_id = format!("wt{}-{nanos}", std::process::id());

    let server = Command::new(std::env::current_exe()?)
        .args(["serve", "--checkpoint"])
        .arg(&step_dir)
        .args(["--run-id", &run_id, "--actors", &farm.actors.to_string(), "--envs-per-actor", &farm.envs_per_actor.to_string()])
        .args(["--max-batch", &farm.max_batch.to_string()])
        .args(["--max-wait-us", &farm.max_wait_us.to_string(), "--waypoints", &farm.waypoints, "--threads", &farm.server_threads.to_string()])
        .args(["--spin-us", &farm.server_spin_us.to_string(), "--precision", &farm.precision])
        .args(farm.null_model.then_some("--null-model"))
        .args(placement.server.iter().flat_map(|c| ["--cpus".to_string(), c.to_string()]))
        .args(farm.hot_swap.then(|| ["--watch".as_ref(), checkpoint_run.as_os_str()]).into_iter().flatten())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .context("starting wt serve")?;
    let mut farm_procs = Farm { server, actors: vec![] };
    let mut server_out = BufReader::new(farm_procs.server.stdout.take().context("server stdout")?);
    let mut line = String::new();
    server_out.read_line(&mut line).context("reading the server's ready line")?;
    if line.trim() != "ready" {
        let mut err = String::new();
        if let Some(mut e) = farm_procs.server.stderr.take() {
            let _ = e.read_to_string(&mut err);
        }
        bail!("the inference server did not start: {}", err.trim());
    }

    let actor_bin = sibling_binary("wt-actor")?;
    let omega_arg = omega.iter().map(|x| format!("{x}")).collect::<Vec<_>>().join(",");
    for (i, (n, seed)) in actors::rollout::split(farm.episodes, farm.actors, farm.seed).into_iter().enumerate() {
        let mut cmd = Command::new(&actor_bin);
        cmd.args(["--run-id", &run_id, "--actor", &i.to_string(), "--task", &task.name, "--episodes", &n.to_string()])
            .args(["--first-slot", &(i * farm.envs_per_actor).to_string(), "--envs", &farm.envs_per_actor.to_string()])
            .args(["--seed", &seed.to_string(), "--crtg-divisor", &c.to_string(), "--spin-us", &farm.spin_us.to_string()])
            .args(placement.actors.iter().flat_map(|c| ["--cpus".to_string(), c.to_string()]))
            .args(frame.iter().flat_map(|f| ["--frame", f]))
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped());
        if !omega_arg.is_empty() {
            cmd.arg(format!("--omega={omega_arg}"));
        }
        if decrement {
            cmd.arg("--decrement-crtg");
        }
        farm_procs.actors.push(cmd.spawn().with_context(|| format!("starting {}", actor_bin.display()))?);
    }

    // Start barrier: every actor reports `ready` (env built, services open), then all start at
    // once, so that start-up stays out of the measured throughput. Each actor's stdout is then
    // read on its own thread (a full pipe would stall it).
    let (ready_tx, ready_rx) = std::sync::mpsc::channel();
    let readers: Vec<_> = farm_procs
        .actors
        .iter_mut()
        .map(|c| {
            let out = c.stdout.take().expect("piped");
            let ready_tx = ready_tx.clone();
            std::thread::spawn(move || {
                let mut lines = BufReader::new(out).lines().map_while(Result::ok);
                if lines.next().as_deref() == Some("ready") {
                    let _ = ready_tx.send(());
                }
                lines.collect::<Vec<String>>()
            })
        })
        .collect();
    drop(ready_tx);
    let mut ready = 0;
    while ready < farm.actors {
        match ready_rx.recv_timeout(Duration::from_millis(50)) {
            Ok(()) => ready += 1,
            Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => break,
            Err(std::sync::mpsc::RecvTimeoutError::Timeout) => {}
        }
        if let Some(status) = farm_procs.server.try_wait()? {
            bail!("the inference server exited while the actors were starting ({status})");
        }
        if let Some((i, status)) = farm_procs.actors.iter_mut().enumerate().find_map(|(i, c)| c.try_wait().ok().flatten().map(|s| (i, s))) {
            let mut err = String::new();
            if let Some(mut e) = farm_procs.actors[i].stderr.take() {
                let _ = e.read_to_string(&mut err);
            }
            bail!("actor {i} failed before starting ({status}): {}", err.trim());
        }
    }
    let idle0 = cpu_times();
    let started = Instant::now();
    for c in &mut farm_procs.actors {
        use std::io::Write;
        if let Some(mut stdin) = c.stdin.take() {
            // An actor that died since it was ready is reported, with its stderr, just below.
            let _ = stdin.write_all(b"go\n");
        }
    }
    let mut done = vec![false; farm.actors];
    while done.iter().any(|d| !d) {
        // The server first: its death makes actors fail too, and it is the cause to report.
        if let Some(status) = farm_procs.server.try_wait()? {
            bail!("the inference server exited while actors were running ({status})");
        }
        for (i, c) in farm_procs.actors.iter_mut().enumerate() {
            if done[i] {
                continue;
            }
            if let Some(status) = c.try_wait()? {
                if !status.success() {
                    let mut err = String::new();
                    if let Some(mut e) = c.stderr.take() {
                        let _ = e.read_to_string(&mut err);
                    }
                    bail!("actor {i} failed ({status}): {}", err.trim());
                }
                done[i] = true;
            }
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let wall_s = started.elapsed().as_secs_f64();
    let idle1 = cpu_times();

    // Stop the server: it prints its statistics and exits.
    // SAFETY: kill on our own child's pid.
    unsafe { libc::kill(farm_procs.server.id() as i32, libc::SIGTERM) };
    let mut rest = String::new();
    server_out.read_to_string(&mut rest).context("reading the server's statistics")?;
    let status = farm_procs.server.wait()?;
    anyhow::ensure!(status.success(), "the inference server failed at shutdown ({status})");
    let server_stats: serde_json::Value = rest.lines().rev().find_map(|l| serde_json::from_str(l).ok()).context("the server printed no statistics")?;

    let mut episodes = vec![];
    let mut round_trip = report::histogram();
    let mut env_step = report::histogram();
    let mut answer = report::histogram();
    let mut processes = vec![serde_json::json!({"process": "server", "cpu_s": server_stats["cpu_s"], "work_cpu_s": server_stats["work_cpu_s"], "max_rss_kb": server_stats["max_rss_kb"]})];
    for r in readers {
        for l in r.join().map_err(|_| anyhow::anyhow!("an actor's reader thread panicked"))? {
            let v: serde_json::Value = serde_json::from_str(&l).with_context(|| format!("an actor printed a line that is not JSON: {l}"))?;
            if let Some(e) = v.get("episode") {
                episodes.push(e.clone());
            } else if let Some(rep) = v.get("report") {
                report::add_pairs(&mut round_trip, &rep["round_trip_ns"]);
                report::add_pairs(&mut env_step, &rep["env_step_ns"]);
                report::add_pairs(&mut answer, &rep["answer_ns"]);
                processes.push(serde_json::json!({"process": format!("actor {}", rep["actor"]), "cpu_s": rep["cpu_s"], "work_cpu_s": rep["work_cpu_s"], "max_rss_kb": rep["max_rss_kb"], "libtorch_mapped": rep["libtorch_mapped"]}));
            }
        }
    }
    anyhow::ensure!(episodes.len() == farm.episodes, "expected {} episodes, actors reported {}", farm.episodes, episodes.len());
    let scores: Vec<f64> = episodes.iter().filter_map(|e| e["score"].as_f64()).collect();
    let mean = scores.iter().sum::<f64>() / scores.len() as f64;
    let std = (scores.iter().map(|s| (s - mean).powi(2)).sum::<f64>() / scores.len() as f64).sqrt();
    let steps: u64 = episodes.iter().filter_map(|e| e["length"].as_u64()).sum();
    let successes = episodes.iter().filter(|e| e["success"].as_bool() == Some(true)).count();
    let batch_sizes = server_stats["server"]["batch_sizes"]
        .as_array()
        .map(|a| a.iter().enumerate().filter_map(|(n, c)| c.as_u64().filter(|&c| c > 0).map(|c| (n, c))).collect())
        .unwrap_or_default();
    let cores_idle_share = match (idle0, idle1) {
        (Some((i0, t0)), Some((i1, t1))) if t1 > t0 => (i1 - i0) as f64 / (t1 - t0) as f64,
        _ => f64::NAN,
    };
    let work_cpu_us = |actor: bool| -> f64 {
        processes.iter().filter(|p| p["process"].as_str().is_some_and(|n| n.starts_with("actor") == actor)).filter_map(|p| p["work_cpu_s"].as_f64()).sum::<f64>() * 1e6 / steps.max(1) as f64
    };
    let cpu_us_per_step = serde_json::json!({ "server": work_cpu_us(false), "actors": work_cpu_us(true) });
    let mut batch_compute = report::histogram();
    report::add_pairs(&mut batch_compute, &server_stats["server"]["batch_compute_ns"]);
    let median_batch = batch_compute.value_at_quantile(0.5) as f64;
    let p99_over_median_batch = serde_json::json!({
        "round_trip": round_trip.value_at_quantile(0.99) as f64 / median_batch,
        "answer": answer.value_at_quantile(0.99) as f64 / median_batch,
    });
    let server_compute_share = server_stats["server"]["compute_us"].as_f64().unwrap_or(f64::NAN) * 1e-6 / wall_s;
    let summary = Summary {
        task: task.name.clone(),
        episodes: episodes.len(),
        score_mean: mean,
        score_std: std,
        success_rate: successes as f64 / episodes.len() as f64,
        steps_per_s: steps as f64 / wall_s,
        latency_us: percentiles_us(&round_trip),
        answer_latency_us: percentiles_us(&answer),
        batch_compute_us: percentiles_us(&batch_compute),
        p99_over_median_batch,
        env_step_us: percentiles_us(&env_step),
        actors: farm.actors,
        envs_per_actor: farm.envs_per_actor,
        batch_sizes,
        processes,
        cores_idle_share,
        cpu_us_per_step,
        server_compute_share,
        wall_s,
        swaps: server_stats["server"]["swaps"].clone(),
        swap_errors: server_stats["server"]["swap_errors"].clone(),
        server_cpus: placement.server.as_ref().map_or("all".into(), ToString::to_string),
        actor_cpus: placement.actors.as_ref().map_or("all".into(), ToString::to_string),
        farm: farm.clone(),
    };

    let dir = run_dir.join("eval");
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    let lines: String = episodes.iter().map(|e| format!("{e}\n")).collect();
    learner::fs::write_atomic(&dir.join("episodes.jsonl"), lines.as_bytes())?;
    learner::fs::write_atomic(&dir.join("summary.json"), serde_json::to_string_pretty(&summary)?.as_bytes())?;
    learner::fs::write_atomic(&dir.join("latency.hgrm"), hgrm(&round_trip).as_bytes())?;
    Ok((dir, summary))
}

/// `2.5x`, or `-` where there is no ratio (no batch was timed).
fn ratio(v: &serde_json::Value) -> String {
    v.as_f64().filter(|r| r.is_finite()).map_or("-".into(), |r| format!("{r:.1}x"))
}

/// The table printed after a farm run.
pub fn summary_text(dir: &Path, s: &Summary) -> String {
    let l = &s.latency_us;
    let mut t = format!(
        "eval                 {} ({} episodes, {} actors x {} envs, waypoints {})\nscore                {:.1} ± {:.1}\nsuccess rate         {:.1}%\nenv steps/s          {:.0}\nround trip (us)      p50 {:.1}  p90 {:.1}  p99 {:.1}  p99.9 {:.1}  max {:.1}\nanswered (us)        p50 {:.1}  p99 {:.1}  (request sent to answer sent)\nbatch compute (us)   p50 {:.0}  p99 {:.0}  (p99 / median batch: round trip {}, answered {})\nenv step (us)        p50 {:.1}\ncores idle           {:.1}% (server on CPUs {}, actors on {})\ncpu per env step     server {:.0} us, actors {:.0} us (server computing {:.0}% of the time)\nbatch sizes          {}\n",
        dir.display(), s.episodes, s.actors, s.envs_per_actor, s.farm.waypoints, s.score_mean, s.score_std, 100.0 * s.success_rate, s.steps_per_s,
        l["p50"].as_f64().unwrap_or(f64::NAN), l["p90"].as_f64().unwrap_or(f64::NAN), l["p99"].as_f64().unwrap_or(f64::NAN),
        l["p999"].as_f64().unwrap_or(f64::NAN), l["max"].as_f64().unwrap_or(f64::NAN),
        s.answer_latency_us["p50"].as_f64().unwrap_or(f64::NAN), s.answer_latency_us["p99"].as_f64().unwrap_or(f64::NAN),
        s.batch_compute_us["p50"].as_f64().unwrap_or(f64::NAN), s.batch_compute_us["p99"].as_f64().unwrap_or(f64::NAN),
        ratio(&s.p99_over_median_batch["round_trip"]), ratio(&s.p99_over_median_batch["answer"]),
        s.env_step_us["p50"].as_f64().unwrap_or(f64::NAN),
        100.0 * s.cores_idle_share,
        s.server_cpus,
        s.actor_cpus,
        s.cpu_us_per_step["server"].as_f64().unwrap_or(f64::NAN),
        s.cpu_us_per_step["actors"].as_f64().unwrap_or(f64::NAN),
        100.0 * s.server_compute_share,
        s.batch_sizes.iter().map(|(n, c)| format!("{n}:{c}")).collect::<Vec<_>>().join(" ")
    );
    for w in s.swaps.as_array().into_iter().flatten() {
        t += &format!("hot swap             step {} after {:.1} s\n", w["step"], w["after_s"].as_f64().unwrap_or(f64::NAN));
    }
    for e in s.swap_errors.as_array().into_iter().flatten() {
        t += &format!("hot swap refused     {}\n", e.as_str().unwrap_or("?"));
    }
    for p in &s.processes {
        t += &format!(
            "{:<20} cpu {:.2} s ({:.2} s after start-up), peak RSS {:.0} MB\n",
            p["process"].as_str().unwrap_or("?"),
            p["cpu_s"].as_f64().unwrap_or(f64::NAN),
            p["work_cpu_s"].as_f64().unwrap_or(f64::NAN),
            p["max_rss_kb"].as_f64().unwrap_or(f64::NAN) / 1024.0
        );
    }
    t
}

/// `[farm]` of a resolved config, with the command line's overrides.
pub fn farm_config(resolved: &crate::config::Resolved, actors: Option<usize>, episodes: Option<usize>) -> Result<FarmConfig> {
    let section = resolved.table.get("farm").cloned().with_context(|| format!("{}: missing section [farm]", resolved.origin))?;
    let mut farm: FarmConfig = section.try_into().map_err(|e: toml::de::Error| anyhow::anyhow!("{}: [farm]: {}", resolved.origin, e.message()))?;
    if let Some(a) = actors {
        farm.actors = a;
    }
    if let Some(e) = episodes {
        farm.episodes = e;
    }
    Ok(farm)
}

/// Runs `wt eval`.
pub fn run(args: Args) -> Result<()> {
    let resolved = args.config.resolve()?;
    let farm = farm_config(&resolved, args.actors, args.episodes)?;
    let (dir, summary) = eval(&args.checkpoint, &farm, args.out.as_deref())?;
    print!("{}", summary_text(&dir, &summary));
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::Placement;
    use actors::CpuSet;

    #[test]
    fn split_gives_the_server_its_own_cpus_when_there_are_enough() {
        let four: CpuSet = "0-3".parse().unwrap();
        let p = Placement::plan("split", 1, &four).unwrap();
        assert_eq!((p.server.unwrap().to_string(), p.actors.unwrap().to_string()), ("0".into(), "1-3".into()));
        let p = Placement::plan("split", 2, &four).unwrap();
        assert_eq!((p.server.unwrap().to_string(), p.actors.unwrap().to_string()), ("0-1".into(), "2-3".into()));
        // two server threads on two CPUs leave none for the actors: everything is shared
        let two: CpuSet = "0-1".parse().unwrap();
        assert_eq!(Placement::plan("split", 2, &two).unwrap(), Placement { server: None, actors: None });
        assert_eq!(Placement::plan("shared", 1, &four).unwrap(), Placement { server: None, actors: None });
        let e = Placement::plan("pinned", 1, &four).unwrap_err().to_string();
        assert!(e.contains("farm.placement") && e.contains("`pinned`"), "{e}");
    }
}
