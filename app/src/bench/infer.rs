//! `wt bench infer`: one `Engine::act` over full contexts per batch size, as the server runs it,
//! against the same matrix products timed on their own.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{bail, Context, Result};
use control::{Precision, PrecisionChoice};
use learner::runtime::set_threads;

use super::{median, quantile};

/// What `wt bench infer` times.
#[derive(Debug, Clone)]
pub struct InferBench {
    /// A checkpoint or run directory.
    pub checkpoint: PathBuf,
    /// Batch sizes, each at least 1.
    pub batches: Vec<usize>,
    /// libtorch threads.
    pub threads: usize,
    /// Timed calls per batch size.
    pub iters: usize,
    /// Waypoints cached per state or recomputed over the context.
    pub waypoints: control::WaypointMode,
    /// The engine's precision; with bf16 the action error against fp32 is printed too.
    pub precision: PrecisionChoice,
}

/// Runs `wt bench infer`, printing a row per batch size.
pub fn infer(args: &InferBench) -> Result<()> {
    use serve::{Engine, Request};
    // Checked before loading anything: each would otherwise panic (an empty median, a zero-sized
    // engine) or time nothing.
    let batches = &args.batches;
    if batches.is_empty() || batches.contains(&0) {
        bail!("--batches: give batch sizes of at least 1, e.g. 1,8,32");
    }
    if args.iters == 0 {
        bail!("--iters must be at least 1: the median of no timed call is undefined");
    }
    if args.threads == 0 {
        bail!("--threads must be at least 1");
    }
    let mode = args.waypoints;
    let machine = procs::Machine::detect();
    let decision = args.precision.resolve(&machine, false);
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
        args.threads,
        args.waypoints.as_str(),
        precision,
        d.context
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
    for &b in batches {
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
