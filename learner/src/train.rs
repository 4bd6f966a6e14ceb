//! Training: the waypoint network first (then frozen), then the policy by behaviour cloning,
//! reading top to bottom as seed, data, model and optimiser, loop, validation, checkpoint.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use indicatif::{ProgressBar, ProgressStyle};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::Serialize;
use tch::nn::VarStore;
use tch::{Device, Kind, Tensor};

use crate::checkpoint::{self, DatasetInfo, Sidecar, WaypointInfo, FORMAT_VERSION};
use crate::conditioning::SlotSpec;
use crate::config::RunConfig;
use crate::error::TrainError;
use crate::model::{ContextLayout, Policy, PolicyDims, WaypointNet};
use crate::optim::Adam;
use crate::resume;
use crate::runtime::{device, set_threads};
use crate::sampler::{split_trajectories, Sampler, WaypointBatch, WindowBatch};
use control::Precision;
use datasets::{Dataset, RewardTargets};

/// Samples in the fixed held-out set used for the waypoint network's RMSE.
const WAYPOINT_VAL_SAMPLES: usize = 4096;
/// Windows in the fixed held-out set used for the policy's validation loss.
const POLICY_VAL_WINDOWS: usize = 512;

/// What a training run produced and how fast.
#[derive(Debug, Clone, Serialize)]
pub struct TrainSummary {
    /// The step directory of the final checkpoint.
    pub checkpoint: PathBuf,
    /// Trajectories used for training / held out.
    pub trajectories: (usize, usize),
    /// Waypoint network: held-out RMSE, or None without one.
    pub waypoint_val_rmse: Option<f64>,
    /// Waypoint network steps per second.
    pub waypoint_steps_per_s: Option<f64>,
    /// Policy: final training loss (NLL, running mean over the last log interval).
    pub policy_train_nll: f64,
    /// Policy: held-out NLL.
    pub policy_val_nll: f64,
    /// Policy: held-out mean squared error of the Gaussian mean against the dataset action.
    pub policy_val_action_mse: f64,
    /// Policy steps per second.
    pub policy_steps_per_s: f64,
    /// Share of policy step time spent sampling batches and building their tensors.
    pub policy_sampling_share: f64,
    /// Wall time of the whole run, seconds.
    pub wall_s: f64,
    /// What `train.precision` resolved to, and why.
    pub precision: control::PrecisionDecision,
    /// The machine it trained on.
    pub machine: procs::Machine,
    /// The libtorch it trained with ([`crate::runtime::torch_build`]).
    pub torch: String,
}

/// What `cfg.train.precision` runs as on `machine` and `device`.
pub fn precision_for(
    cfg: &RunConfig,
    machine: &procs::Machine,
    device: Device,
) -> control::PrecisionDecision {
    cfg.train.precision.resolve(machine, device.is_cuda())
}

/// `[B, T, w]` (or `[B, w]` when `t` is None) from a flat vector.
pub fn tensor(v: &[f32], b: usize, t: Option<usize>, w: usize, device: Device) -> Tensor {
    let shape: Vec<i64> = match t {
        Some(t) => vec![b as i64, t as i64, w as i64],
        None => vec![b as i64, w as i64],
    };
    let x = if v.is_empty() {
        Tensor::zeros(&shape, (Kind::Float, Device::Cpu))
    } else {
        Tensor::from_slice(v).view(shape.as_slice())
    };
    x.to_device(device)
}

/// A policy batch on the device, waypoints included.
#[derive(Debug)]
pub struct PolicyInputs {
    /// `[B, k, obs]`.
    pub states: Tensor,
    /// `[B, k, omega]`.
    pub targets: Tensor,
    /// `[B, k, phi]`.
    pub waypoints: Tensor,
    /// `[B, k, act]`.
    pub actions: Tensor,
    /// `[B, k]`.
    pub mask: Tensor,
}

impl PolicyInputs {
    /// Tensors of a sampled batch. phi holds manual waypoints, or nothing until
    /// [`PolicyInputs::fill_waypoints`] runs the frozen waypoint network.
    pub fn from_batch(
        b: &WindowBatch,
        data: &Dataset,
        spec: &SlotSpec,
        device: Device,
    ) -> PolicyInputs {
        let (n, k) = (b.batch, b.context);
        let waypoint_width = if b.waypoints.is_empty() {
            0
        } else {
            spec.waypoint_dim
        };
        PolicyInputs {
            states: tensor(&b.states, n, Some(k), data.obs_dim, device),
            targets: tensor(&b.targets, n, Some(k), spec.target_dim, device),
            waypoints: tensor(&b.waypoints, n, Some(k), waypoint_width, device),
            actions: tensor(&b.actions, n, Some(k), data.act_dim, device),
            mask: Tensor::from_slice(&b.mask)
                .view([n as i64, k as i64])
                .to_device(device),
        }
    }

    /// phi = W(s_t, omega) at every slot, padding included (as the reference code does).
    pub fn fill_waypoints(&mut self, net: Option<&WaypointNet>) {
        if let Some(net) = net {
            self.waypoints = tch::no_grad(|| net.forward(&self.states, &self.targets));
        }
    }
}

/// One behaviour-cloning step: masked Gaussian NLL of the dataset actions at every slot, then
/// Adam. Returns the loss.
pub fn policy_step(policy: &Policy, opt: &mut Adam, inputs: &PolicyInputs) -> f64 {
    let mean = policy.forward_t(
        &inputs.states,
        &inputs.targets,
        &inputs.waypoints,
        &inputs.actions,
        &ContextLayout::Slots,
        true,
    );
    let loss = policy.nll(&mean, &inputs.actions, &inputs.mask);
    opt.backward_step(&loss);
    scalar(&loss)
}

/// One waypoint-network step: MSE of its prediction against the K-step labels, then Adam.
/// Returns the loss.
pub fn waypoint_step(
    net: &WaypointNet,
    opt: &mut Adam,
    batch: &WaypointBatch,
    spec: &SlotSpec,
    obs_dim: usize,
    device: Device,
) -> f64 {
    let (s, t, l) = waypoint_tensors(batch, spec, obs_dim, device);
    let loss = (net.forward(&s, &t) - l).square().mean(Kind::Float);
    opt.backward_step(&loss);
    scalar(&loss)
}

/// `train.jsonl`, and the same numbers as TensorBoard scalars (`policy/nll`, `waypoint/val_rmse`).
struct Log {
    out: BufWriter<File>,
    path: PathBuf,
    events: tb_events::EventWriter,
}

impl Log {
    /// The run directory whose `train.jsonl` this is.
    fn run_dir(&self) -> &Path {
        self.path.parent().unwrap_or(&self.path)
    }

    /// `train.jsonl` and an event file in `tensorboard`: new, or, resuming at `(bytes, step)`,
    /// the log cut back to the bytes it had at that point and a TensorBoard session restarted at
    /// the next step (TensorBoard then drops what the killed run logged past it).
    fn open(
        run_dir: &Path,
        tensorboard: &Path,
        resume_at: Option<(u64, usize)>,
    ) -> Result<Log, TrainError> {
        let path = run_dir.join("train.jsonl");
        let io = |cause| TrainError::Io {
            path: path.clone(),
            cause,
        };
        let file = match resume_at {
            None => File::create(&path).map_err(io)?,
            Some((bytes, _)) => {
                let f = std::fs::OpenOptions::new()
                    .append(true)
                    .open(&path)
                    .map_err(io)?;
                f.set_len(bytes).map_err(io)?;
                f
            }
        };
        let mut events = tb_events::EventWriter::create(tensorboard, "train")?;
        if let Some((_, step)) = resume_at {
            events.session_start(step as u64 + 1)?;
        }
        Ok(Log {
            out: BufWriter::new(file),
            path,
            events,
        })
    }

    /// Bytes written so far (all flushed: every line is).
    fn bytes(&self) -> Result<u64, TrainError> {
        self.out
            .get_ref()
            .metadata()
            .map(|m| m.len())
            .map_err(|cause| TrainError::Io {
                path: self.path.clone(),
                cause,
            })
    }

    fn line(&mut self, value: serde_json::Value) -> Result<(), TrainError> {
        let io = |source| TrainError::Io {
            path: self.path.clone(),
            cause: source,
        };
        writeln!(self.out, "{value}").map_err(io)?;
        self.out.flush().map_err(|source| TrainError::Io {
            path: self.path.clone(),
            cause: source,
        })?;
        for (model, step, key, x) in log_metrics(&value) {
            self.events.scalar(&format!("{model}/{key}"), step, x)?;
        }
        Ok(())
    }
}

/// The numbers of one `train.jsonl` line as (model, step, metric, value); none for a line
/// without a model and step (the header naming the machine).
pub fn log_metrics(line: &serde_json::Value) -> Vec<(&str, u64, &str, f64)> {
    let (Some(model), Some(step)) = (line["model"].as_str(), line["step"].as_u64()) else {
        return vec![];
    };
    line.as_object()
        .into_iter()
        .flatten()
        .filter(|(key, _)| *key != "step")
        .filter_map(|(key, v)| Some((model, step, key.as_str(), v.as_f64()?)))
        .collect()
}

fn progress(show: bool, steps: usize, prefix: &str) -> ProgressBar {
    if !show {
        return ProgressBar::hidden();
    }
    let bar = ProgressBar::new(steps as u64);
    let style = ProgressStyle::with_template(
        "{prefix:>9} [{bar:30}] {pos}/{len} {per_sec} eta {eta} {msg}",
    )
    .expect("template")
    .progress_chars("=> ");
    bar.set_style(style);
    bar.set_prefix(prefix.to_string());
    bar
}

fn scalar(t: &Tensor) -> f64 {
    t.double_value(&[])
}

/// Trains the waypoint network (where the variant has one) and then the policy on `data`,
/// writing `train.jsonl` and checkpoints into `run_dir`.
pub fn train(
    cfg: &RunConfig,
    data: &Dataset,
    run_dir: &Path,
    show_progress: bool,
) -> Result<TrainSummary, TrainError> {
    train_with(
        cfg,
        data,
        run_dir,
        TrainOptions {
            progress: show_progress,
            ..TrainOptions::default()
        },
    )
}

/// What is called with each checkpoint's step and directory as it is saved.
pub type CheckpointHook<'a> = dyn FnMut(usize, &Path) + 'a;

/// Asked after every training step whether to stop there.
pub type StopHook = fn() -> bool;

/// How a training run reports, and whether it resumes.
#[derive(Default)]
pub struct TrainOptions<'a> {
    /// Progress bars, and the machine and precision lines, on stderr.
    pub progress: bool,
    /// The folder of its TensorBoard event file (a run, to TensorBoard); None:
    /// `<run_dir>/tensorboard`.
    pub tensorboard: Option<PathBuf>,
    /// Each checkpoint (its step and directory) as soon as it is saved (`train.save_every`, and
    /// the last): a farm evaluating during training publishes it.
    pub on_checkpoint: Option<&'a mut CheckpointHook<'a>>,
    /// Go on from `run_dir`'s resume point (`train.resume_every`) where there is one.
    pub resume: bool,
    /// Asked after every step: `true` ends the training with [`TrainError::Interrupted`], after
    /// a resume point at that policy step, so that a stop (SIGTERM from a scheduler, Ctrl-C)
    /// loses nothing of the policy's training.
    pub stop: Option<StopHook>,
}

/// libtorch's generator for the dropout masks of policy step `step`: a function of the seed and
/// the step alone, so that a resumed training draws the masks an uninterrupted one would.
fn dropout_seed(seed: u64, step: usize) -> i64 {
    (seed ^ (step as u64).wrapping_mul(0x9e37_79b9_7f4a_7c15)) as i64
}

/// [`train`], as `opts` asks.
pub fn train_with(
    cfg: &RunConfig,
    data: &Dataset,
    run_dir: &Path,
    opts: TrainOptions,
) -> Result<TrainSummary, TrainError> {
    let started = Instant::now();
    let Session {
        device,
        mut rng,
        resumed,
        config_sha256,
        mut log,
        machine,
        precision,
        torch,
    } = Session::open(cfg, run_dir, &opts)?;

    // --- data: whole trajectories split into train / validation ---
    let Split {
        trajectories,
        train_idx,
        val_idx,
        spec,
        rewards,
    } = Split::new(cfg, data, &mut rng)?;
    let (train_set, val_set) = Split::samplers(
        data,
        &trajectories,
        (&train_idx, &val_idx),
        &spec,
        rewards.as_ref(),
    );

    // --- the waypoint network, trained first and then frozen (or taken from the resume point) ---
    let mut waypoint = match spec.waypoint_dims(data.obs_dim, &cfg.waypoint) {
        None => None,
        Some(dims) => Some(Frozen::train_or_restore(
            cfg,
            dims,
            device,
            (&train_set, &val_set),
            &resumed,
            run_dir,
            (&mut rng, &mut log, opts.progress, opts.stop),
        )?),
    };
    let waypoint_stats = waypoint.as_ref().and_then(|w| w.stats);

    // --- the policy ---
    let dims = policy_dims(cfg, data, &spec);
    let matmul = precision.precision;
    let (policy_vars, mut policy, mut opt) = new_policy(cfg, dims, device, matmul);
    let k = cfg.policy.context;
    let val_batch = val_set.windows(
        POLICY_VAL_WINDOWS,
        k,
        &mut ChaCha8Rng::seed_from_u64(cfg.train.seed ^ 0x5eed_0002),
    );
    let mut val_inputs = PolicyInputs::from_batch(&val_batch, data, &spec, device);
    val_inputs.fill_waypoints(waypoint.as_ref().map(|w| &w.net));
    // Validation's waypoints above are fp32; the training steps' follow train.precision.
    if let Some(w) = waypoint.as_mut() {
        w.net.set_matmul_precision(matmul);
    }
    let waypoint_vars = waypoint.as_ref().map(|w| &w.vars);
    let mut at = match &resumed {
        Some((point, tensors)) => {
            restore(point, tensors, run_dir, &policy_vars, &mut opt, &mut rng)?
        }
        None => LoopState::default(),
    };
    let sidecar_at = SidecarAt {
        cfg,
        data,
        spec: &spec,
        dims,
        waypoint: waypoint.as_ref(),
        reward_scale: rewards.as_ref().map(|r| r.scale),
        // It hashes every value: taken once, not at every save.
        dataset: dataset_info(data, trajectories.len()),
    };
    let mut on_checkpoint = opts.on_checkpoint;
    let mut saved = |step: usize, dir: &Path| {
        if let Some(f) = on_checkpoint.as_mut() {
            f(step, dir);
        }
    };
    let run = PolicyLoop {
        cfg,
        data,
        spec: &spec,
        device,
        train_set: &train_set,
        val_inputs: &val_inputs,
        waypoint: waypoint.as_ref(),
        policy_vars: &policy_vars,
        sidecar_at: &sidecar_at,
        run_dir,
        config_sha256: &config_sha256,
        matmul,
        progress: opts.progress,
        stop: opts.stop,
    };
    let loop_s = run.run(
        &mut policy,
        &mut opt,
        &mut at,
        &mut rng,
        &mut log,
        &mut saved,
    )?;

    // --- checkpoint ---
    let steps = cfg.train.steps;
    let checkpoint = checkpoint::save(run_dir, sidecar_at.at(steps), &policy_vars, waypoint_vars)?;
    saved(steps, &checkpoint);
    // Done: nothing is left to resume, and the point's weights are the checkpoint's.
    resume::remove(run_dir)?;
    let total = (at.sampling + at.stepping).as_secs_f64();
    Ok(TrainSummary {
        checkpoint,
        trajectories: (train_idx.len(), val_idx.len()),
        waypoint_val_rmse: waypoint_stats.map(|s| s.0),
        waypoint_steps_per_s: waypoint_stats.map(|s| s.1),
        policy_train_nll: at.last_nll,
        policy_val_nll: at.val.0,
        policy_val_action_mse: at.val.1,
        policy_steps_per_s: steps as f64 / loop_s,
        policy_sampling_share: if total > 0.0 {
            at.sampling.as_secs_f64() / total
        } else {
            0.0
        },
        wall_s: started.elapsed().as_secs_f64(),
        precision,
        machine,
        torch,
    })
}

/// The policy's loop from `at` to `train.steps`: a step, its log and validation lines, and the
/// checkpoints and resume points on their schedules. Returns the loop's seconds in all (with
/// those before a resume).
struct PolicyLoop<'a> {
    cfg: &'a RunConfig,
    data: &'a Dataset,
    spec: &'a SlotSpec,
    device: Device,
    train_set: &'a Sampler<'a>,
    val_inputs: &'a PolicyInputs,
    waypoint: Option<&'a Frozen>,
    policy_vars: &'a VarStore,
    sidecar_at: &'a SidecarAt<'a>,
    run_dir: &'a Path,
    config_sha256: &'a str,
    matmul: control::Precision,
    progress: bool,
    stop: Option<StopHook>,
}

impl PolicyLoop<'_> {
    fn run(
        &self,
        policy: &mut Policy,
        opt: &mut Adam,
        at: &mut LoopState,
        rng: &mut ChaCha8Rng,
        log: &mut Log,
        saved: &mut dyn FnMut(usize, &Path),
    ) -> Result<f64, TrainError> {
        let k = self.cfg.policy.context;
        let bar = progress(self.progress, self.cfg.train.steps, "policy");
        bar.set_position(at.step as u64);
        let loop_start = Instant::now();
        for step in at.step + 1..=self.cfg.train.steps {
            tch::manual_seed(dropout_seed(self.cfg.train.seed, step));
            let t0 = Instant::now();
            let batch = self.train_set.windows(self.cfg.train.batch, k, rng);
            let mut inputs = PolicyInputs::from_batch(&batch, self.data, self.spec, self.device);
            let t1 = Instant::now();
            inputs.fill_waypoints(self.waypoint.map(|w| &w.net));
            let value = policy_step(policy, opt, &inputs);
            at.sampling += t1 - t0;
            at.stepping += t1.elapsed();
            if !value.is_finite() {
                return Err(TrainError::Diverged {
                    model: "policy".into(),
                    step,
                    lr_key: "train.lr",
                    lr: self.cfg.train.lr,
                });
            }
            at.step = step;
            at.running += value;
            at.count += 1;
            bar.inc(1);
            if step % self.cfg.train.log_every == 0 || step == self.cfg.train.steps {
                at.last_nll = at.running / at.count as f64;
                let sps = (step - at.first) as f64 / loop_start.elapsed().as_secs_f64();
                bar.set_message(format!("nll {:.4}", at.last_nll));
                log.line(serde_json::json!({"model": "policy", "step": step, "nll": at.last_nll, "steps_per_s": sps}))?;
                (at.running, at.count) = (0.0, 0);
            }
            if step == self.cfg.train.steps
                || (self.cfg.train.val_every > 0 && step % self.cfg.train.val_every == 0)
            {
                // In fp32 whatever train.precision, so that runs at either precision compare.
                policy.set_matmul_precision(control::Precision::Fp32);
                at.val = policy_validation(policy, self.val_inputs);
                policy.set_matmul_precision(self.matmul);
                log.line(serde_json::json!({"model": "policy", "step": step, "val_nll": at.val.0, "val_action_mse": at.val.1}))?;
            }
            if step == self.cfg.train.steps {
                break;
            }
            let checkpoint_now =
                self.cfg.train.save_every > 0 && step % self.cfg.train.save_every == 0;
            if checkpoint_now {
                let dir = checkpoint::save(
                    self.run_dir,
                    self.sidecar_at.at(step),
                    self.policy_vars,
                    self.waypoint.map(|w| &w.vars),
                )?;
                saved(step, &dir);
            }
            let stop = self.stop.is_some_and(|stop| stop());
            // A resume point with every checkpoint, so that none is ahead of it.
            if checkpoint_now
                || stop
                || (self.cfg.train.resume_every > 0 && step % self.cfg.train.resume_every == 0)
            {
                let mut tensors: Vec<(String, Tensor)> =
                    self.policy_vars.variables().into_iter().collect();
                if let Some(w) = self.waypoint {
                    tensors.extend(w.vars.variables());
                }
                tensors.extend(opt.state());
                let elapsed = loop_start.elapsed().as_secs_f64();
                let point = at.point(
                    self.config_sha256,
                    rng,
                    log.bytes()?,
                    elapsed,
                    self.waypoint.and_then(|w| w.stats),
                );
                resume::save(self.run_dir, point, &tensors)?;
            }
            if stop {
                bar.finish_and_clear();
                return Err(TrainError::Interrupted {
                    path: self.run_dir.into(),
                    model: "policy",
                    step,
                    saved: true,
                });
            }
        }
        bar.finish_and_clear();
        Ok(at.loop_s + loop_start.elapsed().as_secs_f64())
    }
}

/// What a training opens before it reads its data: libtorch's threads and device, the seeded
/// generator, the resume point it goes on from (checked against the config), its log, and the
/// precision resolved on this machine.
struct Session {
    device: Device,
    rng: ChaCha8Rng,
    resumed: Option<(resume::ResumePoint, resume::Tensors)>,
    config_sha256: String,
    log: Log,
    machine: procs::Machine,
    precision: control::PrecisionDecision,
    torch: String,
}

impl Session {
    fn open(cfg: &RunConfig, run_dir: &Path, opts: &TrainOptions) -> Result<Session, TrainError> {
        // More libtorch threads than the CPUs this process may use (`taskset`, a cpuset) only
        // contend for them: OpenMP's threads spin between ops on a shared core.
        let allowed = procs::CpuSet::allowed().len().max(1);
        let threads = cfg.runtime.threads.min(allowed);
        if threads < cfg.runtime.threads {
            eprintln!(
                "note: runtime.threads = {} but this process may use {allowed} CPU(s): training with {threads} thread(s)",
                cfg.runtime.threads
            );
        }
        set_threads(threads);
        let device = device(cfg.runtime.device)?;
        tch::manual_seed(cfg.train.seed as i64);
        let rng = ChaCha8Rng::seed_from_u64(cfg.train.seed);
        std::fs::create_dir_all(run_dir).map_err(|source| TrainError::Io {
            path: run_dir.into(),
            cause: source,
        })?;
        let resumed = if opts.resume {
            resume::load(run_dir)?
        } else {
            None
        };
        let config_sha256 = resume::config_sha256(cfg);
        if resumed
            .as_ref()
            .is_some_and(|(point, _)| point.config_sha256 != config_sha256)
        {
            return Err(TrainError::Resume {
                path: run_dir.into(),
                reason: "its resume point was trained with another config (run.resolved.toml holds that one)".into(),
            });
        }
        let tensorboard = opts
            .tensorboard
            .clone()
            .unwrap_or_else(|| run_dir.join("tensorboard"));
        let mut log = Log::open(
            run_dir,
            &tensorboard,
            resumed.as_ref().map(|(p, _)| (p.log_bytes, p.step)),
        )?;
        let machine = procs::Machine::detect();
        let precision = precision_for(cfg, &machine, device);
        let torch = crate::runtime::torch_build();
        if let Some(warning) = &precision.warning {
            eprintln!("warning: train.precision: {warning}");
        }
        if opts.progress {
            eprintln!("machine: {}; {torch}", machine.describe());
            eprintln!("train.precision: {precision}");
            if let Some((p, _)) = &resumed {
                eprintln!("resuming at policy step {} of {}", p.step, cfg.train.steps);
            }
        }
        if resumed.is_none() {
            log.line(
                serde_json::json!({"machine": machine, "torch": torch, "precision": precision}),
            )?;
        }
        Ok(Session {
            device,
            rng,
            resumed,
            config_sha256,
            log,
            machine,
            precision,
            torch,
        })
    }
}

/// A dataset's whole trajectories split into train and validation, with what the slots of a
/// token hold for this task and variant, and the reward targets of a reward task.
struct Split {
    trajectories: datasets::Trajectories,
    train_idx: Vec<usize>,
    val_idx: Vec<usize>,
    spec: SlotSpec,
    rewards: Option<RewardTargets>,
}

impl Split {
    /// Samplers over the training and the validation trajectories; with nothing held out
    /// (data.val_fraction = 0) validation falls back to the training set.
    fn samplers<'a>(
        data: &'a Dataset,
        trajectories: &datasets::Trajectories,
        (train_idx, val_idx): (&[usize], &[usize]),
        spec: &'a SlotSpec,
        rewards: Option<&'a RewardTargets>,
    ) -> (Sampler<'a>, Sampler<'a>) {
        let ranges = |idx: &[usize]| {
            idx.iter()
                .map(|&i| trajectories.ranges[i].clone())
                .collect()
        };
        let val = if val_idx.is_empty() {
            train_idx
        } else {
            val_idx
        };
        (
            Sampler::new(data, ranges(train_idx), spec, rewards),
            Sampler::new(data, ranges(val), spec, rewards),
        )
    }

    fn new(cfg: &RunConfig, data: &Dataset, rng: &mut ChaCha8Rng) -> Result<Split, TrainError> {
        let trajectories = data.trajectories()?;
        let (train_idx, val_idx) =
            split_trajectories(trajectories.len(), cfg.data.val_fraction, rng);
        let (spec, rewards) = slots_and_rewards(cfg, data, &trajectories)?;
        Ok(Split {
            trajectories,
            train_idx,
            val_idx,
            spec,
            rewards,
        })
    }
}

/// What a checkpoint records of the data it was trained on.
fn dataset_info(data: &Dataset, trajectories: usize) -> DatasetInfo {
    DatasetInfo {
        path: data.source.clone(),
        fingerprint: data.fingerprint(),
        transitions: data.len(),
        trajectories,
        format: Some(data.format),
        frame: data.frame,
    }
}

/// A fresh policy in `matmul` precision, its variables and its optimiser.
/// The policy's sizes for `data` under the slots `spec`.
pub fn policy_dims(cfg: &RunConfig, data: &Dataset, spec: &SlotSpec) -> PolicyDims {
    PolicyDims::new(
        &cfg.policy,
        data.obs_dim,
        spec.target_dim,
        spec.waypoint_dim,
        data.act_dim,
    )
}

/// A fresh policy (its matrix products in `matmul`) in a store of its own, with its optimiser.
pub fn new_policy(
    cfg: &RunConfig,
    dims: PolicyDims,
    device: Device,
    matmul: Precision,
) -> (VarStore, Policy, Adam) {
    let vars = VarStore::new(device);
    let mut policy = Policy::new(
        &(vars.root() / "policy"),
        dims,
        cfg.policy.dropout,
        cfg.policy.init,
    );
    policy.set_matmul_precision(matmul);
    let opt = Adam::new(&vars, cfg.train.lr);
    (vars, policy, opt)
}

/// What the slots of a token hold for `data`'s task and the configured variant, and the reward
/// targets of a reward task.
pub fn slots_and_rewards(
    cfg: &RunConfig,
    data: &Dataset,
    trajectories: &datasets::Trajectories,
) -> Result<(SlotSpec, Option<RewardTargets>), TrainError> {
    let spec = SlotSpec::for_policy(&data.task, data.obs_dim, &cfg.policy)?;
    let rewards = spec
        .goal_dim
        .is_none()
        .then(|| RewardTargets::compute(data, trajectories));
    Ok((spec, rewards))
}

/// The trained, frozen waypoint network, and its held-out RMSE and steps/s.
struct Frozen {
    net: WaypointNet,
    vars: VarStore,
    stats: Option<(f64, f64)>,
}

impl Frozen {
    /// Trained on `sets` (train, validation), or its weights and stats from the resume point.
    fn train_or_restore(
        cfg: &RunConfig,
        dims: crate::model::WaypointNetDims,
        device: Device,
        sets: (&Sampler, &Sampler),
        resumed: &Option<(resume::ResumePoint, resume::Tensors)>,
        run_dir: &Path,
        (rng, log, progress, stop): (&mut ChaCha8Rng, &mut Log, bool, Option<StopHook>),
    ) -> Result<Frozen, TrainError> {
        let mut vars = VarStore::new(device);
        let net = WaypointNet::new(&(vars.root() / "waypoint"), dims);
        let stats = match resumed {
            Some((point, tensors)) => {
                copy_vars(&vars, tensors, run_dir)?;
                point.waypoint_stats
            }
            None => Some(train_waypoint_net(
                cfg, &net, &vars, sets.0, sets.1, rng, log, device, progress, stop,
            )?),
        };
        vars.freeze();
        Ok(Frozen { net, vars, stats })
    }
}

/// The policy's weights, Adam's state and the sampler's position from a resume point.
fn restore(
    point: &resume::ResumePoint,
    tensors: &resume::Tensors,
    run_dir: &Path,
    policy_vars: &VarStore,
    opt: &mut Adam,
    rng: &mut ChaCha8Rng,
) -> Result<LoopState, TrainError> {
    copy_vars(policy_vars, tensors, run_dir)?;
    opt.load_state(tensors, point.step as u64)
        .map_err(|reason| TrainError::Resume {
            path: run_dir.into(),
            reason,
        })?;
    let word_pos = point.rng_word_pos.parse().map_err(|_| TrainError::Resume {
        path: run_dir.into(),
        reason: format!("rng_word_pos `{}` is not a number", point.rng_word_pos),
    })?;
    rng.set_word_pos(word_pos);
    Ok(LoopState::from_point(point))
}

/// What every checkpoint of a run records; [`SidecarAt::at`] adds the policy step it is saved at.
struct SidecarAt<'a> {
    cfg: &'a RunConfig,
    data: &'a Dataset,
    spec: &'a SlotSpec,
    dims: PolicyDims,
    waypoint: Option<&'a Frozen>,
    reward_scale: Option<datasets::trajectories::RewardScale>,
    dataset: DatasetInfo,
}

impl SidecarAt<'_> {
    fn at(&self, step: usize) -> Sidecar {
        let cfg = self.cfg;
        Sidecar {
            format_version: FORMAT_VERSION,
            task: self.data.task.clone(),
            slots: self.spec.clone(),
            policy: self.dims,
            policy_dropout: cfg.policy.dropout,
            policy_init: cfg.policy.init,
            policy_sha256: String::new(),
            waypoint: self.waypoint.map(|w| WaypointInfo {
                dims: w.net.dims(),
                horizon: cfg.waypoint.horizon,
                val_rmse: w.stats.map(|s| s.0).unwrap_or(f64::NAN),
                sha256: String::new(),
            }),
            reward_scale: self.reward_scale,
            dataset: self.dataset.clone(),
            step,
            config: cfg.clone(),
        }
    }
}

/// Where the policy loop stands: what a resume point saves of it.
#[derive(Default)]
struct LoopState {
    /// Steps done.
    step: usize,
    /// The step this process started from (0, or the resume point's).
    first: usize,
    running: f64,
    count: usize,
    last_nll: f64,
    val: (f64, f64),
    sampling: Duration,
    stepping: Duration,
    /// The loop's wall seconds before this process.
    loop_s: f64,
}

impl LoopState {
    fn from_point(p: &resume::ResumePoint) -> LoopState {
        LoopState {
            step: p.step,
            first: p.step,
            running: p.running.0,
            count: p.running.1,
            last_nll: p.running.2,
            val: p.val,
            sampling: Duration::from_secs_f64(p.sampling_s),
            stepping: Duration::from_secs_f64(p.stepping_s),
            loop_s: p.loop_s,
        }
    }

    fn point(
        &self,
        config_sha256: &str,
        rng: &ChaCha8Rng,
        log_bytes: u64,
        loop_s: f64,
        waypoint_stats: Option<(f64, f64)>,
    ) -> resume::ResumePoint {
        resume::ResumePoint {
            step: self.step,
            config_sha256: config_sha256.to_string(),
            rng_word_pos: rng.get_word_pos().to_string(),
            log_bytes,
            running: (self.running, self.count, self.last_nll),
            val: self.val,
            sampling_s: self.sampling.as_secs_f64(),
            stepping_s: self.stepping.as_secs_f64(),
            loop_s: self.loop_s + loop_s,
            waypoint_stats,
            tensors: String::new(),
        }
    }
}

/// Copies `tensors` (a resume point's, by variable name) into `vs`'s variables.
fn copy_vars(
    vs: &VarStore,
    tensors: &std::collections::HashMap<String, Tensor>,
    run_dir: &Path,
) -> Result<(), TrainError> {
    for (name, mut var) in vs.variables() {
        let src = tensors.get(&name).ok_or_else(|| TrainError::Resume {
            path: run_dir.into(),
            reason: format!("its resume point has no tensor `{name}`"),
        })?;
        if src.size() != var.size() {
            return Err(TrainError::Resume {
                path: run_dir.into(),
                reason: format!(
                    "`{name}` has shape {:?} there, {:?} here",
                    src.size(),
                    var.size()
                ),
            });
        }
        tch::no_grad(|| var.copy_(src));
    }
    Ok(())
}

/// (NLL, action MSE) on the held-out windows, dropout off.
fn policy_validation(policy: &Policy, v: &PolicyInputs) -> (f64, f64) {
    tch::no_grad(|| {
        let mean = policy.forward_t(
            &v.states,
            &v.targets,
            &v.waypoints,
            &v.actions,
            &ContextLayout::Slots,
            false,
        );
        let nll = scalar(&policy.nll(&mean, &v.actions, &v.mask));
        let sq = (&mean - &v.actions)
            .square()
            .mean_dim(-1, false, Kind::Float);
        let mse = scalar(&((sq * &v.mask).sum(Kind::Float) / v.mask.sum(Kind::Float)));
        (nll, mse)
    })
}

fn waypoint_tensors(
    b: &WaypointBatch,
    spec: &SlotSpec,
    obs_dim: usize,
    device: Device,
) -> (Tensor, Tensor, Tensor) {
    let n = b.states.len() / obs_dim;
    (
        tensor(&b.states, n, None, obs_dim, device),
        tensor(&b.targets, n, None, spec.target_dim, device),
        tensor(&b.labels, n, None, spec.waypoint_dim, device),
    )
}

/// Trains the waypoint network with MSE; returns (held-out RMSE, steps/s).
#[allow(clippy::too_many_arguments)]
fn train_waypoint_net(
    cfg: &RunConfig,
    net: &WaypointNet,
    vs: &VarStore,
    train_set: &Sampler,
    val_set: &Sampler,
    rng: &mut ChaCha8Rng,
    log: &mut Log,
    device: Device,
    show_progress: bool,
    stop: Option<StopHook>,
) -> Result<(f64, f64), TrainError> {
    let w = &cfg.waypoint;
    let obs_dim = net.dims().obs_dim;
    let spec = train_set.spec();
    let mut opt = Adam::new(vs, w.lr);
    let val = val_set.waypoint_batch(
        WAYPOINT_VAL_SAMPLES,
        w.horizon,
        w.label_clamp,
        &mut ChaCha8Rng::seed_from_u64(cfg.train.seed ^ 0x5eed_0001),
    );
    let (vs_, vt, vl) = waypoint_tensors(&val, spec, obs_dim, device);
    let rmse = || {
        tch::no_grad(|| scalar(&(net.forward(&vs_, &vt) - &vl).square().mean(Kind::Float)).sqrt())
    };
    let bar = progress(show_progress, w.steps, "waypoint");
    let start = Instant::now();
    let mut running = 0.0;
    let mut count = 0;
    for step in 1..=w.steps {
        let b = train_set.waypoint_batch(w.batch, w.horizon, w.label_clamp, rng);
        let value = waypoint_step(net, &mut opt, &b, spec, obs_dim, device);
        if !value.is_finite() {
            return Err(TrainError::Diverged {
                model: "waypoint".into(),
                step,
                lr_key: "waypoint.lr",
                lr: w.lr,
            });
        }
        running += value;
        count += 1;
        bar.inc(1);
        if step % cfg.train.log_every == 0 || step == w.steps {
            let sps = step as f64 / start.elapsed().as_secs_f64();
            bar.set_message(format!("mse {:.4}", running / count as f64));
            log.line(serde_json::json!({"model": "waypoint", "step": step, "mse": running / count as f64, "steps_per_s": sps}))?;
            (running, count) = (0.0, 0);
        }
        if step == w.steps || (cfg.train.val_every > 0 && step % cfg.train.val_every == 0) {
            log.line(serde_json::json!({"model": "waypoint", "step": step, "val_rmse": rmse()}))?;
        }
        if step < w.steps && stop.is_some_and(|stop| stop()) {
            bar.finish_and_clear();
            // Resume points hold the policy's loop; the waypoint network is short to train again.
            return Err(TrainError::Interrupted {
                path: log.run_dir().into(),
                model: "waypoint",
                step,
                saved: false,
            });
        }
    }
    bar.finish_and_clear();
    Ok((rmse(), w.steps as f64 / start.elapsed().as_secs_f64()))
}
