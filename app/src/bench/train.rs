//! `wt bench train`: the tch training step against the same model in PyTorch (the venv's),
//! same batch, same threads, side by side in one run, with tch's step in bf16 mixed precision
//! (`train.precision`) beside it, plus the share of a step spent sampling.

use std::path::PathBuf;
use std::process::Command as Process;
use std::time::Instant;

use anyhow::{bail, Context, Result};
use control::{Precision, PrecisionChoice};
use datasets::Dataset;
use learner::model::{PolicyDims, WaypointNet};
use learner::runtime::{device, set_threads};
use learner::sampler::Sampler;
use learner::train::{policy_step, PolicyInputs};
use rand::SeedableRng;
use tch::nn;

use super::median;
use crate::ConfigRequest;

/// What `wt bench train` times.
#[derive(Debug, Clone)]
pub struct TrainBench {
    /// The config (model, batch, threads, data).
    pub config: ConfigRequest,
    /// Dataset to sample from (overrides `data.path`).
    pub data: Option<PathBuf>,
    /// Timed steps per side.
    pub steps: usize,
    /// Untimed steps first.
    pub warmup: usize,
    /// fp32 always; bf16 beside it where this resolves to bf16.
    pub precision: PrecisionChoice,
    /// Leave out the PyTorch step.
    pub pytorch: bool,
    /// One JSON object on stdout instead of the table.
    pub json: bool,
}

/// Runs `wt bench train`, printing its table (or JSON).
pub fn train(args: &TrainBench) -> Result<()> {
    if args.steps == 0 {
        bail!("--steps must be at least 1");
    }
    let choice = args.precision;
    let mut resolved = args.config.resolve()?;
    match args.data.clone() {
        Some(d) => resolved.set_data_path(d),
        // The default data as `wt run` makes it: generated when missing or stale.
        None => {
            crate::data::ensure_dataset(&resolved)?;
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
        cfg.data.task,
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
    let dims = learner::train::policy_dims(cfg, &data, &spec);
    let (policy_vars, mut policy, mut opt) =
        learner::train::new_policy(cfg, dims, device, Precision::Fp32);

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
    let torch_step = if args.pytorch {
        Some(pytorch_step(cfg, &dims, waypoint.as_ref(), args)?)
    } else {
        None
    };
    let params: i64 = policy_vars
        .trainable_variables()
        .iter()
        .map(|t| t.numel() as i64)
        .sum();
    let times = StepTimes {
        precisions,
        steps,
        waypoint_step,
        torch_step,
        sampling_share,
        params,
    };
    if args.json {
        println!("{}", times.json(cfg, &machine, &decision));
    } else {
        times.print(cfg, &machine, &decision, device);
    }
    Ok(())
}

/// The median step times, one per precision timed, beside PyTorch's and the waypoint network's.
struct StepTimes {
    precisions: Vec<Precision>,
    /// Seconds per policy step, by `precisions`.
    steps: Vec<f64>,
    waypoint_step: Option<f64>,
    torch_step: Option<f64>,
    sampling_share: f64,
    params: i64,
}

impl StepTimes {
    /// Steps/s by precision, the machine and the decision, as one JSON object.
    fn json(
        &self,
        cfg: &learner::config::RunConfig,
        machine: &procs::Machine,
        decision: &control::PrecisionDecision,
    ) -> serde_json::Value {
        let per_s = |p: Precision| {
            self.precisions
                .iter()
                .position(|&q| q == p)
                .map(|i| 1.0 / self.steps[i])
        };
        serde_json::json!({
            "machine": machine,
            "torch": learner::runtime::torch_build(),
            "threads": cfg.runtime.threads,
            "precision": decision,
            "policy_steps_per_s": {"fp32": per_s(Precision::Fp32), "bf16": per_s(Precision::Bf16)},
            "policy_steps_per_s_chosen": 1.0 / self.steps[self.steps.len() - 1],
            "waypoint_steps_per_s": self.waypoint_step.map(|s| 1.0 / s),
            "pytorch_steps_per_s": self.torch_step.map(|s| 1.0 / s),
            "sampling_share": self.sampling_share,
        })
    }

    /// The table.
    fn print(
        &self,
        cfg: &learner::config::RunConfig,
        machine: &procs::Machine,
        decision: &control::PrecisionDecision,
        device: tch::Device,
    ) {
        let (steps, params) = (&self.steps, self.params);
        let (torch_step, waypoint_step, sampling_share) =
            (self.torch_step, self.waypoint_step, self.sampling_share);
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
    }
}

/// The median step time of the same policy step in PyTorch (the venv's), same batch and threads.
fn pytorch_step(
    cfg: &learner::config::RunConfig,
    dims: &PolicyDims,
    waypoint: Option<&WaypointNet>,
    args: &TrainBench,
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
    let script = crate::python::python_dir().join("bench_train.py");
    let out = Process::new(crate::python::venv_python()?)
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
