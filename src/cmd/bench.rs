//! `wt bench train`: the tch training step against the same model in PyTorch (the venv's),
//! same batch, same threads, side by side in one run, with tch's step in bf16 mixed precision
//! (`train.precision`) beside it, plus the share of a step spent sampling.

use std::path::PathBuf;
use std::process::Command as Process;
use std::time::Instant;

use anyhow::{bail, Context, Result};
use control::{Precision, PrecisionChoice};
use datasets::Dataset;
use learner::model::{Policy, PolicyDims, WaypointNet};
use learner::runtime::{device, set_threads};
use learner::sampler::Sampler;
use learner::train::{policy_step, PolicyInputs};
use rand::SeedableRng;
use tch::nn;

use crate::config::ConfigArgs;

/// `wt bench` subcommands.
#[derive(Debug, clap::Subcommand)]
pub enum Command {
    /// Policy training steps/s: tch vs PyTorch on the same model, batch and threads.
    Train(TrainArgs),
    /// Inference time per batch size: one `Engine::act` over full contexts, as the server runs it.
    Infer(InferArgs),
}

/// `wt bench infer` arguments.
#[derive(Debug, clap::Args)]
pub struct InferArgs {
    /// A checkpoint or run directory.
    #[arg(long)]
    checkpoint: PathBuf,
    /// Batch sizes, comma-separated.
    // A string parsed here rather than clap's Vec<usize>: an empty or zero entry is then an
    // `error:` naming the flag with exit 1, like every other bad value of these flags.
    #[arg(long, default_value = "1,2,4,8,16,32,64,128")]
    batches: String,
    /// libtorch threads.
    #[arg(long, default_value_t = 1)]
    threads: usize,
    /// Timed calls per batch size.
    #[arg(long, default_value_t = 30)]
    iters: usize,
    /// `cached` or `recompute`.
    #[arg(long, default_value = "cached")]
    waypoints: String,
    /// `auto` (bf16 where the hardware runs it natively, else fp32), `fp32` or `bf16`; with bf16
    /// the action error against fp32 is printed too.
    #[arg(long, default_value = "auto")]
    precision: String,
}

/// `wt bench train` arguments.
#[derive(Debug, clap::Args)]
pub struct TrainArgs {
    #[command(flatten)]
    config: ConfigArgs,
    /// Dataset to sample from (overrides `data.path`).
    #[arg(long)]
    data: Option<PathBuf>,
    /// Timed steps per side.
    #[arg(long, default_value_t = 10)]
    steps: usize,
    /// Untimed steps first.
    #[arg(long, default_value_t = 2)]
    warmup: usize,
    /// `auto` (fp32, and bf16 beside it where the hardware runs bf16 natively), `fp32` (fp32
    /// alone) or `bf16` (fp32 and bf16, whatever the hardware).
    #[arg(long, default_value = "auto")]
    precision: String,
    /// Leave out the PyTorch step.
    #[arg(long)]
    no_pytorch: bool,
    /// One JSON object on stdout instead of the table (steps/s by precision, the machine).
    #[arg(long)]
    json: bool,
}

/// Runs a benchmark.
pub fn run(cmd: Command) -> Result<()> {
    match cmd {
        Command::Train(a) => bench_train(a),
        Command::Infer(a) => bench_infer(a),
    }
}

/// The median, or None for no values (callers say which flag or input left them empty).
fn median(v: &mut [f64]) -> Option<f64> {
    quantile(v, 0.5)
}

/// The value a share `q` of `v` lies below (the upper median for q = 0.5), or None for no values.
fn quantile(v: &mut [f64], q: f64) -> Option<f64> {
    v.sort_by(f64::total_cmp);
    v.get(((v.len() as f64 * q) as usize).min(v.len().saturating_sub(1)))
        .copied()
}

/// `--batches`: comma-separated batch sizes, each at least 1.
fn parse_batches(s: &str) -> Result<Vec<usize>> {
    if s.trim().is_empty() {
        bail!("--batches is empty: give comma-separated batch sizes, e.g. 1,8,32");
    }
    s.split(',')
        .map(|entry| match entry.trim() {
            "" => bail!("--batches `{s}` has an empty entry"),
            e => match e.parse::<usize>() {
                Ok(b) if b >= 1 => Ok(b),
                _ => {
                    bail!("--batches `{s}`: `{e}` is not a batch size (a whole number, at least 1)")
                }
            },
        })
        .collect()
}

fn bench_train(args: TrainArgs) -> Result<()> {
    if args.steps == 0 {
        bail!("--steps must be at least 1");
    }
    let choice: PrecisionChoice = args.precision.parse().context("--precision")?;
    let mut resolved = args.config.resolve()?;
    match args.data.clone() {
        Some(d) => resolved.set_data_path(d),
        // The default data as `wt run` makes it: generated when missing or stale.
        None => {
            super::data::ensure_dataset(&resolved)?;
        }
    }
    let cfg = &resolved.run;
    set_threads(cfg.runtime.threads);
    let device = device(cfg.runtime.device)?;
    let machine = procs::Machine::detect();
    let decision = choice.resolve(&machine, device.is_cuda());
    if let Some(w) = &decision.warning {
        eprintln!("warning: --precision: {w}");
    }
    // fp32 always, as the yardstick; bf16 beside it where the choice resolves to it.
    let precisions: Vec<Precision> = match decision.precision {
        Precision::Fp32 => vec![Precision::Fp32],
        Precision::Bf16 => vec![Precision::Fp32, Precision::Bf16],
    };
    let data = Dataset::open(
        &learner::config::resolve_path(&cfg.data.path),
        Some(cfg.data.task.as_str()),
    )?;
    let trajectories = data.trajectories()?;
    let (spec, rewards) = learner::train::slots_and_rewards(cfg, &data, &trajectories)?;
    let sampler = Sampler::new(&data, trajectories.ranges.clone(), &spec, rewards.as_ref());
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(cfg.train.seed);
    tch::manual_seed(cfg.train.seed as i64);

    let waypoint_vars = nn::VarStore::new(device);
    let mut waypoint = spec
        .waypoint_dims(data.obs_dim, &cfg.waypoint)
        .map(|dims| WaypointNet::new(&(waypoint_vars.root() / "waypoint"), dims));
    // The waypoint network's own training step (fp32, as `wt train` runs it).
    let waypoint_step = match &waypoint {
        Some(net) => {
            let w = &cfg.waypoint;
            let mut opt = learner::optim::Adam::new(&waypoint_vars, w.lr);
            let mut times = vec![];
            for i in 0..args.warmup + args.steps {
                let t0 = Instant::now();
                let b = sampler.waypoint_batch(w.batch, w.horizon, w.label_clamp, &mut rng);
                learner::train::waypoint_step(net, &mut opt, &b, &spec, data.obs_dim, device);
                if i >= args.warmup {
                    times.push(t0.elapsed().as_secs_f64());
                }
            }
            median(&mut times)
        }
        None => None,
    };
    let dims = PolicyDims::new(
        &cfg.policy,
        data.obs_dim,
        spec.target_dim,
        spec.waypoint_dim,
        data.act_dim,
    );
    let policy_vars = nn::VarStore::new(device);
    let mut policy = Policy::new(
        &(policy_vars.root() / "policy"),
        dims,
        cfg.policy.dropout,
        cfg.policy.init,
    );
    let mut opt = learner::optim::Adam::new(&policy_vars, cfg.train.lr);

    // The precisions step by step in turn, so that each sees the same machine; one model and
    // optimiser, since only the time is kept.
    let (mut sample_s, mut step_s) = (vec![], vec![vec![]; precisions.len()]);
    for i in 0..args.warmup + args.steps {
        for (p, &precision) in precisions.iter().enumerate() {
            policy.set_matmul_precision(precision);
            if let Some(w) = waypoint.as_mut() {
                w.set_matmul_precision(precision);
            }
            let t0 = Instant::now();
            let batch = sampler.windows(cfg.train.batch, cfg.policy.context, &mut rng);
            let mut inputs = PolicyInputs::from_batch(&batch, &data, &spec, device);
            let t1 = Instant::now();
            inputs.fill_waypoints(waypoint.as_ref());
            policy_step(&policy, &mut opt, &inputs);
            if i >= args.warmup {
                if p == 0 {
                    sample_s.push((t1 - t0).as_secs_f64());
                }
                step_s[p].push(t0.elapsed().as_secs_f64());
            }
        }
    }
    let steps: Vec<f64> = step_s
        .iter_mut()
        .map(|v| median(v).context("no timed step (--steps)"))
        .collect::<Result<_>>()?;
    let sampling_share = sample_s.iter().sum::<f64>() / step_s[0].iter().sum::<f64>();
    let torch_step = if args.no_pytorch {
        None
    } else {
        Some(pytorch_step(cfg, &dims, waypoint.as_ref(), &args)?)
    };
    let params: i64 = policy_vars
        .trainable_variables()
        .iter()
        .map(|t| t.numel() as i64)
        .sum();
    if args.json {
        let per_s = |p: Precision| {
            precisions
                .iter()
                .position(|&q| q == p)
                .map(|i| 1.0 / steps[i])
        };
        let report = serde_json::json!({
            "machine": machine,
            "torch": learner::runtime::torch_build(),
            "threads": cfg.runtime.threads,
            "precision": decision,
            "policy_steps_per_s": {"fp32": per_s(Precision::Fp32), "bf16": per_s(Precision::Bf16)},
            "policy_steps_per_s_chosen": 1.0 / steps[steps.len() - 1],
            "waypoint_steps_per_s": waypoint_step.map(|s| 1.0 / s),
            "pytorch_steps_per_s": torch_step.map(|s| 1.0 / s),
            "sampling_share": sampling_share,
        });
        println!("{report}");
        return Ok(());
    }
    println!("machine: {}", machine.describe());
    println!("torch: {}", learner::runtime::torch_build());
    println!("precision: {decision}");
    println!(
        "policy training step, batch {} x context {}, {} parameters, {} threads, {:?}",
        cfg.train.batch, cfg.policy.context, params, cfg.runtime.threads, device
    );
    println!("{:<28}{:>12}{:>12}", "", "median s", "steps/s");
    let row = |name: &str, s: f64| println!("{name:<28}{s:>12.4}{:>12.2}", 1.0 / s);
    row("tch (wt, incl. sampling)", steps[0]);
    if let Some(&bf16) = steps.get(1) {
        row("tch, train.precision bf16", bf16);
    } else {
        println!(
            "(no bf16 row: {}; --precision bf16 times it anyway)",
            decision.reason
        );
    }
    if let Some(t) = torch_step {
        row("PyTorch fp32", t);
        println!("ratio tch/PyTorch step time  {:.3}", steps[0] / t);
    }
    if let Some(&bf16) = steps.get(1) {
        println!("speed-up of bf16 over fp32   {:.2}x", steps[0] / bf16);
    }
    if let Some(w) = waypoint_step {
        println!(
            "waypoint network step        {w:.4} s ({:.1} steps/s, batch {})",
            1.0 / w,
            cfg.waypoint.batch
        );
    }
    println!(
        "sampling share of tch step   {:.2}%",
        100.0 * sampling_share
    );
    Ok(())
}

/// The median step time of the same policy step in PyTorch (the venv's), same batch and threads.
fn pytorch_step(
    cfg: &learner::config::RunConfig,
    dims: &PolicyDims,
    waypoint: Option<&WaypointNet>,
    args: &TrainArgs,
) -> Result<f64> {
    let spec_json = serde_json::json!({
        "policy": dims,
        "dropout": cfg.policy.dropout,
        "waypoint": waypoint.map(|w| w.dims()),
        "batch": cfg.train.batch,
        "lr": cfg.train.lr,
        "threads": cfg.runtime.threads,
        "steps": args.steps,
        "warmup": args.warmup,
        "seed": cfg.train.seed,
    });
    let script = super::python_dir().join("bench_train.py");
    let out = Process::new(super::venv_python()?)
        .arg(&script)
        .arg(spec_json.to_string())
        .output()
        .with_context(|| format!("running {}", script.display()))?;
    if !out.status.success() {
        bail!(
            "{} failed:\n{}",
            script.display(),
            String::from_utf8_lossy(&out.stderr)
        );
    }
    let torch: serde_json::Value = serde_json::from_slice(&out.stdout)
        .with_context(|| format!("reading the JSON {} printed", script.display()))?;
    let mut torch_steps: Vec<f64> = torch["step_s"]
        .as_array()
        .context("step_s")?
        .iter()
        .filter_map(|v| v.as_f64())
        .collect();
    median(&mut torch_steps).with_context(|| format!("{} printed no step times", script.display()))
}

fn bench_infer(args: InferArgs) -> Result<()> {
    use serve::{Engine, Request};
    // Checked before loading anything: each would otherwise panic (an empty median, a zero-sized
    // engine) or time nothing.
    let batches = parse_batches(&args.batches)?;
    if args.iters == 0 {
        bail!("--iters must be at least 1: the median of no timed call is undefined");
    }
    if args.threads == 0 {
        bail!("--threads must be at least 1");
    }
    let mode: control::WaypointMode = args.waypoints.parse().context("--waypoints")?;
    let choice: PrecisionChoice = args.precision.parse().context("--precision")?;
    let machine = procs::Machine::detect();
    let decision = choice.resolve(&machine, false);
    if let Some(w) = &decision.warning {
        eprintln!("warning: --precision: {w}");
    }
    let precision = decision.precision;
    set_threads(args.threads);
    let max = batches.iter().copied().max().unwrap_or(1);
    let load = || learner::Checkpoint::load(&args.checkpoint, tch::Device::Cpu);
    let ckpt = load()?;
    let d = ckpt.sidecar.policy;
    let waypoint = ckpt.sidecar.waypoint.as_ref().map(|w| w.dims);
    let mut engine = Engine::new(ckpt, mode, precision, max, tch::Device::Cpu);
    let mut reference = Engine::new(load()?, mode, Precision::Fp32, max, tch::Device::Cpu);
    let obs: Vec<Vec<f32>> = (0..max)
        .map(|a| (0..d.obs_dim).map(|j| ((a + j) % 7) as f32 * 0.1).collect())
        .collect();
    let target = vec![0.5f32; d.target_dim];
    println!("machine: {}", machine.describe());
    println!("torch: {}", learner::runtime::torch_build());
    println!("precision: {decision}");
    println!(
        "inference per batch, {} threads, waypoints {}, {}, full {}-step contexts",
        args.threads, args.waypoints, precision, d.context
    );
    // The tails tell a heavy-tailed batch apart from a descheduled one: a call's CPU time on
    // this thread (the server's serve loop measures the same, `batch_cpu_us`) against its wall.
    // Achieved: the step's matrix-product FLOPs over its median time. Attainable: the same
    // products timed one by one on their own (same shapes, precision and threads).
    println!(
        "{:>6} {:>12} {:>14} {:>22} {:>9} {:>9} {:>9} {:>11} {:>9} {:>11} {:>7}",
        "batch",
        "ms/batch",
        "us/env step",
        "max |action - fp32|",
        "p99 ms",
        "cpu p50",
        "cpu p99",
        "MFLOP/step",
        "GFLOP/s",
        "GEMM GFLOP/s",
        "ratio"
    );
    let mut gemm = GemmTimes::new(precision, args.iters);
    for &b in &batches {
        let requests: Vec<Request> = (0..b)
            .map(|a| Request {
                slot: a,
                reset: false,
                obs: &obs[a],
                target: &target,
            })
            .collect();
        let mut error = 0.0f32;
        for _ in 0..d.context {
            // fill every context to k states; compare each answer with fp32's
            for (x, y) in engine.act(&requests).iter().zip(reference.act(&requests)) {
                if let (Ok(x), Ok(y)) = (x, y) {
                    error = x
                        .action
                        .iter()
                        .zip(&y.action)
                        .map(|(p, q)| (p - q).abs())
                        .fold(error, f32::max);
                }
            }
        }
        let (mut times, mut cpu): (Vec<f64>, Vec<f64>) = (0..args.iters)
            .map(|_| {
                let (t, c) = (Instant::now(), procs::thread_cpu_ns());
                engine.act(&requests);
                (
                    t.elapsed().as_secs_f64(),
                    procs::thread_cpu_ns().saturating_sub(c) as f64 * 1e-9,
                )
            })
            .unzip();
        let m = median(&mut times).context("no timed call (--iters)")?;
        let p99 = quantile(&mut times, 0.99).unwrap_or(m);
        let (cpu50, cpu99) = (
            median(&mut cpu).unwrap_or(m),
            quantile(&mut cpu, 0.99).unwrap_or(m),
        );
        let mut products = d.forward_last_matmuls(b, d.context);
        if let Some(w) = &waypoint {
            // Cached: the new state's waypoint; recompute: every context state's.
            let states = match mode {
                control::WaypointMode::Cached => b,
                control::WaypointMode::Recompute => b * d.context,
            };
            products.extend(w.forward_matmuls(states));
        }
        let flops = learner::model::matmuls::flops(&products);
        let attainable = flops / gemm.time(&products)?;
        println!(
            "{:>6} {:>12.3} {:>14.1} {:>22.2e} {:>9.3} {:>9.3} {:>9.3} {:>11.2} {:>9.1} {:>11.1} {:>6.0}%",
            b,
            m * 1e3,
            m * 1e6 / b as f64,
            error,
            p99 * 1e3,
            cpu50 * 1e3,
            cpu99 * 1e3,
            flops / b as f64 * 1e-6,
            flops / m * 1e-9,
            attainable * 1e-9,
            100.0 * (flops / m) / attainable
        );
    }
    Ok(())
}

/// The median time of each matrix-product shape on its own, measured once per shape.
struct GemmTimes {
    kind: tch::Kind,
    iters: usize,
    seconds: std::collections::HashMap<(usize, usize, usize, usize), f64>,
}

impl GemmTimes {
    fn new(precision: Precision, iters: usize) -> GemmTimes {
        GemmTimes {
            kind: learner::model::matmul_kind(precision),
            iters: iters.max(20),
            seconds: Default::default(),
        }
    }

    /// Seconds for all of `products`, each timed alone.
    fn time(&mut self, products: &[learner::model::MatMul]) -> Result<f64> {
        let mut total = 0.0;
        for p in products {
            let key = (p.m, p.k, p.n, p.count);
            let seconds = match self.seconds.get(&key) {
                Some(&s) => s,
                None => {
                    let s = self.measure(p)?;
                    self.seconds.insert(key, s);
                    s
                }
            };
            total += seconds;
        }
        Ok(total)
    }

    fn measure(&self, p: &learner::model::MatMul) -> Result<f64> {
        let shape = |rows: usize, cols: usize| -> Vec<i64> {
            if p.count == 1 {
                vec![rows as i64, cols as i64]
            } else {
                vec![p.count as i64, rows as i64, cols as i64]
            }
        };
        let opts = (self.kind, tch::Device::Cpu);
        let a = tch::Tensor::randn(shape(p.m, p.k), opts);
        let b = tch::Tensor::randn(shape(p.k, p.n), opts);
        let _warm = a.matmul(&b);
        let mut times: Vec<f64> = (0..self.iters)
            .map(|_| {
                let t = Instant::now();
                let _ = a.matmul(&b);
                t.elapsed().as_secs_f64()
            })
            .collect();
        median(&mut times).context("no timed product")
    }
}
