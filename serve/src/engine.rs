//! Batched inference for evaluation, the core of the inference server: one context per slot (an
//! actor's environment), each new state's waypoint computed once, then one forward of the policy
//! over every waiting slot's left-padded context.
//!
//! The reference loop (docs/references.md §1) recomputes the waypoints of all k context states every
//! step and repeats the *current* target omega over the whole context. [`WaypointMode::Recompute`]
//! does exactly that; [`WaypointMode::Cached`] keeps each state's waypoint from the step it
//! arrived. For goal tasks omega is constant within an episode, so both give the same actions
//! (tested); for reward tasks whose omega moves (a decremented CRTG), cached waypoints keep the
//! omega of their own step: a named deviation, for speed.
//!
//! Shapes: by default a forward has the batch's own rows and its longest context
//! ([`BatchShape::Dynamic`]). libtorch's kernels round differently per shape, so an action's
//! last bits depend on what shares its batch, and the ant's contacts grow that into another
//! episode. [`Engine::with_fixed_shape`] pads every forward to one shape ([`BatchShape::Fixed`]),
//! which makes each request's action a function of its own context alone (tested).

use std::collections::VecDeque;
use std::num::NonZeroUsize;

use tch::{Device, Kind, Tensor};

use learner::checkpoint::Checkpoint;
use learner::conditioning::manual_waypoint;
use learner::config::Conditioning;
use learner::model::ContextLayout;

/// Defined with the messages (the farm and the server's command line name them too).
pub use control::{BatchShape, Precision, WaypointMode};

fn convert(ckpt: &mut Checkpoint, kind: Kind) {
    if kind == Kind::BFloat16 {
        ckpt.policy_vars.bfloat16();
        if let Some(vs) = ckpt.waypoint_vars.as_mut() {
            vs.bfloat16();
        }
    }
}

/// With [`Precision::Bf16`] batches are padded to a multiple of this many rows...
const BATCH_BUCKET: usize = 8;
/// ...and contexts to a multiple of this many slots (at most the context length): oneDNN, which
/// runs bf16 here, builds and caches a kernel per shape, and with every batch size and context
/// length its cache of 1024 kernels thrashed (bf16 farm throughput fell by about a quarter).
const CONTEXT_BUCKET: usize = 5;

/// The fewest rows of a fixed shape above one: MKL's fp32 products of 2 or 3 rows round a row
/// differently by its place in the batch at inner sizes 13 and 31 (the hopper's and the ant's
/// waypoint-network inputs), not at 32 (libtorch 2.13, AMD EPYC Zen 3); from 4 rows to 69 every
/// row's result was its own.
const MIN_FIXED_ROWS: NonZeroUsize = NonZeroUsize::new(4).expect("4 is not 0");

/// One slot's request: its newest observation and current target.
#[derive(Debug, Clone, Copy)]
pub struct Request<'a> {
    /// The context slot, below the engine's `slots`.
    pub slot: usize,
    /// First step of an episode: the slot's context is cleared first.
    pub reset: bool,
    /// The observation, `obs_dim` values.
    pub obs: &'a [f32],
    /// omega: the goal, or the reward target(s), `target_dim` values.
    pub target: &'a [f32],
}

/// What one request gets back.
#[derive(Debug, Clone, PartialEq)]
pub struct Reply {
    /// The Gaussian mean at the newest slot (unclipped, as the reference; the env clips).
    pub action: Vec<f32>,
    /// The newest state's waypoint (empty for variants without one).
    pub waypoint: Vec<f32>,
}

/// A request the engine refused; the rest of its batch is served. (Fields are named by the messages.)
#[allow(missing_docs)]
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum InferError {
    /// The slot is out of range.
    #[error("slot {slot} is unknown (this engine serves slots 0..{max})")]
    UnknownSlot { slot: usize, max: usize },
    /// An input has the wrong length.
    #[error("slot {slot}: {field} has {got} values, the checkpoint expects {expected}")]
    Length {
        slot: usize,
        field: &'static str,
        expected: usize,
        got: usize,
    },
    /// An input holds NaN or Inf.
    #[error("slot {slot}: {field} holds a non-finite value")]
    NonFinite { slot: usize, field: &'static str },
    /// The same slot appears twice in one batch.
    #[error("slot {slot} sent two requests in one batch")]
    Duplicate { slot: usize },
}

#[derive(Debug, Default, Clone)]
struct Context {
    states: VecDeque<Vec<f32>>,
    waypoints: VecDeque<Vec<f32>>,
    /// The action taken at each context slot (read only with action tokens).
    actions: VecDeque<Vec<f32>>,
}

/// A checkpoint that cannot replace the one being served: it computes something else.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{dir}: cannot replace the served checkpoint: their {what} differ")]
pub struct SwapError {
    /// The refused checkpoint.
    pub dir: std::path::PathBuf,
    /// Which sizes differ.
    pub what: &'static str,
}

/// The engine: a checkpoint plus per-slot contexts.
#[derive(Debug)]
pub struct Engine {
    ckpt: Checkpoint,
    mode: WaypointMode,
    contexts: Vec<Context>,
    device: Device,
    kind: Kind,
    /// [`BatchShape::Fixed`]: every forward has this many rows and the full context.
    fixed_rows: Option<NonZeroUsize>,
}

impl Engine {
    /// An engine serving slots `0..slots` with a loaded checkpoint, in `precision`.
    pub fn new(
        mut ckpt: Checkpoint,
        mode: WaypointMode,
        precision: Precision,
        slots: usize,
        device: Device,
    ) -> Engine {
        convert(&mut ckpt, learner::model::matmul_kind(precision));
        Engine {
            ckpt,
            mode,
            contexts: vec![Context::default(); slots],
            device,
            kind: learner::model::matmul_kind(precision),
            fixed_rows: None,
        }
    }

    /// Pads every forward from now on to `rows` rows and the full context ([`BatchShape::Fixed`]),
    /// so that a request's action and waypoint depend on its own context only, whatever shares
    /// its batch. A batch of more than `rows` requests runs as several forwards. The server gives
    /// each loop its largest batch: `farm.max_batch`, or fewer where the loop has fewer slots.
    /// Two or three rows are padded to [`MIN_FIXED_ROWS`].
    pub fn with_fixed_shape(mut self, rows: NonZeroUsize) -> Engine {
        self.fixed_rows = Some(match rows.get() {
            1 => rows,
            _ => rows.max(MIN_FIXED_ROWS),
        });
        self
    }

    /// With bf16, runs one forward of every shape a batch of at most `max_batch` rows can take
    /// (the fixed shape, or rows a multiple of [`BATCH_BUCKET`] and context slots a multiple of
    /// [`CONTEXT_BUCKET`]), on zero states in slots that are cleared again after, so that oneDNN
    /// builds each shape's kernels before the first request rather than inside a served batch:
    /// in a short farm run those first batches were the answer latency's p99. fp32 (MKL, no
    /// kernels built per shape) is left alone. Contexts and actions served after it are as on an
    /// engine that never warmed up (tested).
    pub fn warm_up(&mut self, max_batch: usize) {
        if self.kind != Kind::BFloat16 {
            return;
        }
        let d = self.ckpt.sidecar.policy;
        let rows = max_batch.min(self.contexts.len());
        let (obs, target) = (vec![0.0f32; d.obs_dim], vec![0.0f32; d.target_dim]);
        // The shapes `forward` makes: its one fixed shape, or those of its bucketing.
        let (lengths, batches) = match self.fixed_rows {
            Some(_) => (vec![d.context], vec![1]),
            None => (
                self.largest_of_each_bucket(d.context, CONTEXT_BUCKET, d.context),
                self.largest_of_each_bucket(rows, BATCH_BUCKET, usize::MAX),
            ),
        };
        for &t in &lengths {
            for &b in &batches {
                for ctx in &mut self.contexts[..b] {
                    *ctx = Context {
                        states: vec![obs.clone(); t - 1].into(),
                        waypoints: vec![vec![0.0; d.waypoint_dim]; t - 1].into(),
                        actions: vec![vec![0.0; d.act_dim]; t - 1].into(),
                    };
                }
                let requests: Vec<Request> = (0..b)
                    .map(|slot| Request {
                        slot,
                        reset: false,
                        obs: &obs,
                        target: &target,
                    })
                    .collect();
                let requests: Vec<&Request> = requests.iter().collect();
                self.forward(&requests);
            }
        }
        self.contexts.fill(Context::default());
    }

    /// Serves `ckpt` from the next batch on (hot swap). Contexts carry over: their states and
    /// actions are the episodes' own, and a cached waypoint keeps the value the old network gave
    /// it until its state leaves the context (k steps). Refused unless task, reward scale,
    /// sizes, slot layout and waypoint network match the served checkpoint's.
    pub fn swap(&mut self, mut ckpt: Checkpoint) -> Result<(), SwapError> {
        let (old, new) = (&self.ckpt.sidecar, &ckpt.sidecar);
        let what = if old.task != new.task {
            Some("tasks")
        } else if old.reward_scale != new.reward_scale {
            Some("reward scales (C)")
        } else if old.policy != new.policy {
            Some("policy sizes")
        } else if old.slots != new.slots {
            Some("token slots")
        } else if old.waypoint.as_ref().map(|w| w.dims) != new.waypoint.as_ref().map(|w| w.dims) {
            Some("waypoint network sizes")
        } else {
            None
        };
        if let Some(what) = what {
            return Err(SwapError {
                dir: ckpt.dir.clone(),
                what,
            });
        }
        convert(&mut ckpt, self.kind);
        self.ckpt = ckpt;
        Ok(())
    }

    /// The checkpoint served.
    pub fn checkpoint(&self) -> &Checkpoint {
        &self.ckpt
    }

    /// Of the sizes `1..=up_to`, the largest that [`bucket`](Self::bucket) gives each shape.
    fn largest_of_each_bucket(&self, up_to: usize, bucket: usize, max: usize) -> Vec<usize> {
        (1..=up_to)
            .filter(|&n| {
                n == up_to || self.bucket(n, bucket, max) != self.bucket(n + 1, bucket, max)
            })
            .collect()
    }

    /// `n` rounded up to a multiple of `bucket` (but not past `max`) where shapes are bucketed.
    fn bucket(&self, n: usize, bucket: usize, max: usize) -> usize {
        if self.kind == Kind::BFloat16 {
            n.next_multiple_of(bucket).min(max).max(n)
        } else {
            n
        }
    }

    /// The `[B, T]` of a forward of `rows` requests whose longest context has `longest` states.
    fn padded_shape(&self, rows: usize, longest: usize) -> (usize, usize) {
        let k = self.ckpt.sidecar.policy.context;
        match self.fixed_rows {
            Some(fixed) => (fixed.get(), k),
            None => (
                self.bucket(rows, BATCH_BUCKET, usize::MAX),
                self.bucket(longest, CONTEXT_BUCKET, k),
            ),
        }
    }

    fn check(&self, r: &Request, seen: &mut [bool]) -> Result<(), InferError> {
        let d = self.ckpt.sidecar.policy;
        if r.slot >= self.contexts.len() {
            return Err(InferError::UnknownSlot {
                slot: r.slot,
                max: self.contexts.len(),
            });
        }
        if std::mem::replace(&mut seen[r.slot], true) {
            return Err(InferError::Duplicate { slot: r.slot });
        }
        for (field, v, expected) in [
            ("observation", r.obs, d.obs_dim),
            ("target", r.target, d.target_dim),
        ] {
            if v.len() != expected {
                return Err(InferError::Length {
                    slot: r.slot,
                    field,
                    expected,
                    got: v.len(),
                });
            }
            if v.iter().any(|x| !x.is_finite()) {
                return Err(InferError::NonFinite {
                    slot: r.slot,
                    field,
                });
            }
        }
        Ok(())
    }

    /// Serves one batch: every valid request gets an action; an invalid one gets its error and
    /// leaves its slot's context untouched.
    pub fn act(&mut self, requests: &[Request]) -> Vec<Result<Reply, InferError>> {
        let mut seen = vec![false; self.contexts.len()];
        let verdicts: Vec<Result<(), InferError>> =
            requests.iter().map(|r| self.check(r, &mut seen)).collect();
        let valid: Vec<&Request> = requests
            .iter()
            .zip(&verdicts)
            .filter(|(_, v)| v.is_ok())
            .map(|(r, _)| r)
            .collect();
        let per_forward = self
            .fixed_rows
            .map_or(valid.len(), NonZeroUsize::get)
            .max(1);
        let mut replies = valid
            .chunks(per_forward)
            .flat_map(|chunk| self.forward(chunk))
            .collect::<Vec<_>>()
            .into_iter();
        verdicts
            .into_iter()
            .map(|v| v.map(|()| replies.next().expect("one reply per valid request")))
            .collect()
    }

    fn forward(&mut self, requests: &[&Request]) -> Vec<Reply> {
        let d = self.ckpt.sidecar.policy;
        let k = d.context;
        // --- contexts: admit the new states (the oldest leaves a full context) ---
        for r in requests {
            let ctx = &mut self.contexts[r.slot];
            if r.reset {
                *ctx = Context::default();
            }
            if ctx.states.len() == k {
                ctx.states.pop_front();
                ctx.waypoints.pop_front();
                ctx.actions.pop_front();
            }
            ctx.states.push_back(r.obs.to_vec());
            ctx.actions.push_back(vec![0.0; d.act_dim]);
        }
        // Each request's omega as the checkpoint was trained to read it, for both networks.
        let omegas: Vec<Vec<f32>> = requests
            .iter()
            .map(|r| {
                let mut omega = r.target.to_vec();
                self.ckpt.sidecar.slots.mask_goal(&mut omega);
                omega
            })
            .collect();
        self.update_waypoints(requests, &omegas);

        // --- one left-padded batch: [B, T, .] with T the longest context ---
        // With padded shapes the batch gains dummy rows (one zero state each, never read).
        let longest = requests
            .iter()
            .map(|r| self.contexts[r.slot].states.len())
            .max()
            .unwrap_or(1);
        let (b, t) = self.padded_shape(requests.len(), longest);
        let (wd, td) = (d.waypoint_dim, d.target_dim);
        let mut states = vec![0.0f32; b * t * d.obs_dim];
        let mut targets = vec![0.0f32; b * t * td];
        let mut waypoints = vec![0.0f32; b * t * wd];
        let mut actions = vec![0.0f32; b * t * d.act_dim];
        let mut lengths = Vec::with_capacity(b);
        for (i, (r, omega)) in requests.iter().zip(&omegas).enumerate() {
            let ctx = &self.contexts[r.slot];
            let pad = t - ctx.states.len();
            for (j, s) in ctx.states.iter().enumerate() {
                let slot = i * t + pad + j;
                states[slot * d.obs_dim..(slot + 1) * d.obs_dim].copy_from_slice(s);
                // The current omega at every slot, as the reference's `[global_goal] * len(obs)`.
                targets[slot * td..(slot + 1) * td].copy_from_slice(omega);
                waypoints[slot * wd..(slot + 1) * wd].copy_from_slice(&ctx.waypoints[j]);
                actions[slot * d.act_dim..(slot + 1) * d.act_dim].copy_from_slice(&ctx.actions[j]);
            }
            lengths.push(ctx.states.len() as i64);
        }
        lengths.resize(b, 1);
        let (dev, kind) = (self.device, self.kind);
        let tensor =
            |v: &[f32], w: usize| learner::train::tensor(v, b, Some(t), w, dev).to_kind(kind);
        let lengths = Tensor::from_slice(&lengths).to_device(dev);
        let mean = tch::no_grad(|| {
            self.ckpt.policy.forward_last(
                &tensor(&states, d.obs_dim),
                &tensor(&targets, td),
                &tensor(&waypoints, wd),
                &tensor(&actions, d.act_dim),
                &ContextLayout::LeftPadded { lengths: &lengths },
            )
        });
        let last: Vec<f32> = Vec::try_from(
            mean.to_device(Device::Cpu)
                .to_kind(Kind::Float)
                .contiguous()
                .view([-1]),
        )
        .expect("float actions");

        requests
            .iter()
            .enumerate()
            .map(|(i, r)| {
                let action = last[i * d.act_dim..(i + 1) * d.act_dim].to_vec();
                let ctx = &mut self.contexts[r.slot];
                *ctx.actions.back_mut().expect("just pushed") = action.clone();
                Reply {
                    action,
                    waypoint: ctx.waypoints.back().cloned().unwrap_or_default(),
                }
            })
            .collect()
    }

    /// Gives every context a waypoint per state: the new state's only (cached), or all of them
    /// with the current omega (recompute); `omegas[i]` is request i's.
    fn update_waypoints(&mut self, requests: &[&Request], omegas: &[Vec<f32>]) {
        let slots = &self.ckpt.sidecar.slots;
        let wd = slots.waypoint_dim;
        match (&self.ckpt.waypoint, slots.variant) {
            (Some(net), _) => {
                let obs_dim = self.ckpt.sidecar.policy.obs_dim;
                let td = slots.target_dim;
                let (mut s, mut g, mut counts) = (vec![], vec![], vec![]);
                for (r, omega) in requests.iter().zip(omegas) {
                    let ctx = &self.contexts[r.slot];
                    let fresh: Vec<&Vec<f32>> = match self.mode {
                        WaypointMode::Cached => ctx.states.back().into_iter().collect(),
                        WaypointMode::Recompute => ctx.states.iter().collect(),
                    };
                    counts.push(fresh.len());
                    for st in fresh {
                        s.extend_from_slice(st);
                        g.extend_from_slice(omega);
                    }
                }
                let n = match (self.fixed_rows, self.mode) {
                    (Some(rows), WaypointMode::Cached) => rows.get(),
                    (Some(rows), WaypointMode::Recompute) => {
                        rows.get() * self.ckpt.sidecar.policy.context
                    }
                    (None, _) => {
                        self.bucket(counts.iter().sum::<usize>(), BATCH_BUCKET, usize::MAX)
                    }
                };
                s.resize(n * obs_dim, 0.0);
                g.resize(n * td, 0.0);
                let (dev, kind) = (self.device, self.kind);
                let input =
                    |v: &[f32], w: usize| learner::train::tensor(v, n, None, w, dev).to_kind(kind);
                let out = tch::no_grad(|| net.forward(&input(&s, obs_dim), &input(&g, td)));
                let out: Vec<f32> = Vec::try_from(
                    out.to_device(Device::Cpu)
                        .to_kind(Kind::Float)
                        .contiguous()
                        .view([-1]),
                )
                .expect("float waypoints");
                let mut rows = out.chunks(wd);
                for (r, c) in requests.iter().zip(counts) {
                    let ctx = &mut self.contexts[r.slot];
                    if self.mode == WaypointMode::Recompute {
                        ctx.waypoints.clear();
                    }
                    ctx.waypoints
                        .extend(rows.by_ref().take(c).map(<[f32]>::to_vec));
                }
            }
            (None, Conditioning::ManualWaypoints) => {
                let g = slots.goal_dim.expect("manual waypoints are for goal tasks");
                for (r, omega) in requests.iter().zip(omegas) {
                    let ctx = &mut self.contexts[r.slot];
                    let mut phi = vec![0.0; wd];
                    manual_waypoint(
                        &slots.manual_waypoints,
                        &ctx.states.back().expect("just pushed")[..g],
                        omega,
                        &mut phi,
                    );
                    ctx.waypoints.push_back(phi);
                }
            }
            (None, _) => {
                for r in requests {
                    self.contexts[r.slot].waypoints.push_back(vec![]);
                }
            }
        }
    }
}
