//! The Waypoint Transformer policy pi(a_t | s_{t-k..t}, omega, Phi_{t-k..t}) (paper §5), as the
//! reference code builds it (docs/references.md §1; where it differs from the paper, it wins):
//!
//! ```text
//! token_t = Tanh(Linear(cat(s_t, omega_t, phi_t)))            [B, T, C]
//! x       = token + pos_emb[slot]                              (learned, zero-init, no timestep embedding)
//! x       = x + attn(ln1(x)); x = x + mlp(ln2(x))   (x layers)  pre-LN GPT-2 blocks, causal
//! h       = ReLU(Linear(Tanh(Linear(ln_f(x)))))                [B, T, head[1]]
//! a_t     ~ N(Linear(h), exp(log_std))                         log_std state-independent
//! ```
//! With `action_tokens` (the paper's ablation, DT style) the sequence interleaves
//! `[x_0, e(a_0), x_1, e(a_1), ..]` and actions are predicted from the state tokens.

use control::Precision;
use serde::{Deserialize, Serialize};
use tch::nn;
use tch::{Kind, Tensor};

use crate::config::{PolicyConfig, PolicyInit};

/// Sizes of a policy; recorded in the checkpoint sidecar so a server can check a task against it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct PolicyDims {
    /// State width.
    pub obs_dim: usize,
    /// Global target (omega) width; 0 where the variant has none.
    pub target_dim: usize,
    /// Waypoint (phi) width; 0 where the variant has none.
    pub waypoint_dim: usize,
    /// Action width.
    pub act_dim: usize,
    /// Context length k.
    pub context: usize,
    /// Embedding width.
    pub embed: usize,
    /// Transformer blocks.
    pub layers: usize,
    /// Attention heads.
    pub heads: usize,
    /// Head widths.
    pub head: [usize; 2],
    /// Interleaved action tokens.
    pub action_tokens: bool,
}

impl PolicyDims {
    /// Sizes from the config and the task's widths.
    pub fn new(
        cfg: &PolicyConfig,
        obs_dim: usize,
        target_dim: usize,
        waypoint_dim: usize,
        act_dim: usize,
    ) -> PolicyDims {
        PolicyDims {
            obs_dim,
            target_dim,
            waypoint_dim,
            act_dim,
            context: cfg.context,
            embed: cfg.embed,
            layers: cfg.layers,
            heads: cfg.heads,
            head: cfg.head,
            action_tokens: cfg.action_tokens,
        }
    }

    fn token_in(&self) -> usize {
        self.obs_dim + self.target_dim + self.waypoint_dim
    }

    fn max_positions(&self) -> usize {
        // 21 slots as in the reference (k + 1); twice that with interleaved action tokens.
        if self.action_tokens {
            2 * (self.context + 1)
        } else {
            self.context + 1
        }
    }
}

/// How the rows of a batch sit in their `T` slots.
#[derive(Debug)]
pub enum ContextLayout<'a> {
    /// Training windows: left padding is attended to like any token, positions are slot indices
    /// (the reference code's training; padding only leaves the loss through the mask).
    Slots,
    /// Evaluation contexts of different lengths, left-padded to `T`: padding is masked out of
    /// attention and each row's oldest real token gets position 0, so a padded row computes what
    /// the reference code's unpadded batch-1 forward computes. `lengths: [B] int64`.
    LeftPadded {
        /// Real rows per context, `[B]` int64.
        lengths: &'a Tensor,
    },
}

#[derive(Debug)]
struct Block {
    ln1: nn::LayerNorm,
    query: nn::Linear,
    key: nn::Linear,
    value: nn::Linear,
    proj: nn::Linear,
    ln2: nn::LayerNorm,
    fc: nn::Linear,
    fc_proj: nn::Linear,
}

/// The policy network.
#[derive(Debug)]
pub struct Policy {
    embed: nn::Linear,
    action_embed: Option<nn::Linear>,
    pos_emb: Tensor,
    blocks: Vec<Block>,
    ln_f: nn::LayerNorm,
    head1: nn::Linear,
    head2: nn::Linear,
    mean: nn::Linear,
    log_std: Tensor,
    dims: PolicyDims,
    dropout: f64,
    /// Kind the Linear layers multiply in when the weights are fp32 (`train.precision`).
    matmul: Kind,
}

fn linear(p: nn::Path, i: usize, o: usize, init: PolicyInit, gain: f64) -> nn::Linear {
    let ws_init = match init {
        PolicyInit::Reference => nn::Init::Orthogonal { gain },
        PolicyInit::Gpt2 => nn::Init::Randn {
            mean: 0.0,
            stdev: 0.02,
        },
    };
    nn::linear(
        p,
        i as i64,
        o as i64,
        nn::LinearConfig {
            ws_init,
            bs_init: Some(nn::Init::Const(0.0)),
            bias: true,
        },
    )
}

impl Policy {
    /// Builds the policy under `p`. `init` picks the reference (orthogonal) or minGPT init.
    pub fn new(p: &nn::Path, dims: PolicyDims, dropout: f64, init: PolicyInit) -> Policy {
        let c = dims.embed;
        let g = 2f64.sqrt(); // SB3's gain for every shared Linear
        let ln = |p: nn::Path| nn::layer_norm(p, vec![c as i64], Default::default());
        let blocks = (0..dims.layers)
            .map(|i| {
                let b = p / "blocks" / i;
                Block {
                    ln1: ln(&b / "ln1"),
                    query: linear(&b / "attn" / "query", c, c, init, g),
                    key: linear(&b / "attn" / "key", c, c, init, g),
                    value: linear(&b / "attn" / "value", c, c, init, g),
                    proj: linear(&b / "attn" / "proj", c, c, init, g),
                    ln2: ln(&b / "ln2"),
                    fc: linear(&b / "mlp" / "fc", c, 4 * c, init, g),
                    fc_proj: linear(&b / "mlp" / "proj", 4 * c, c, init, g),
                }
            })
            .collect();
        Policy {
            embed: linear(p / "embed", dims.token_in(), c, init, g),
            action_embed: dims
                .action_tokens
                .then(|| linear(p / "action_embed", dims.act_dim, c, init, g)),
            pos_emb: p.zeros("pos_emb", &[1, dims.max_positions() as i64, c as i64]),
            blocks,
            ln_f: ln(p / "ln_f"),
            head1: linear(p / "head1", c, dims.head[0], init, g),
            head2: linear(p / "head2", dims.head[0], dims.head[1], init, g),
            mean: linear(p / "mean", dims.head[1], dims.act_dim, init, 0.01),
            log_std: p.zeros("log_std", &[dims.act_dim as i64]),
            dims,
            dropout,
            matmul: Kind::Float,
        }
    }

    /// Mixed precision for fp32 weights (`train.precision`): with bf16, every Linear layer
    /// multiplies in bfloat16 and the activations between two of them stay bfloat16
    /// ([`super::mixed_linear`]); residual sums, layer norms, softmax, the Gaussian mean, the loss
    /// and the optimiser are fp32.
    pub fn set_matmul_precision(&mut self, precision: Precision) {
        self.matmul = super::matmul_kind(precision);
    }

    /// `x` through `layer`, in the kind [`Policy::set_matmul_precision`] chose.
    fn lin(&self, x: &Tensor, layer: &nn::Linear) -> Tensor {
        super::mixed_linear(x, layer, self.matmul)
    }

    /// Sizes.
    pub fn dims(&self) -> PolicyDims {
        self.dims
    }

    /// The state-independent log standard deviation, `[act_dim]`.
    pub fn log_std(&self) -> &Tensor {
        &self.log_std
    }

    /// Gaussian means for every slot: `states [B,T,obs]`, `targets [B,T,omega]`,
    /// `waypoints [B,T,phi]`, `actions [B,T,act]` (read only with action tokens; the action of
    /// the last slot is never seen) -> `[B,T,act]`.
    pub fn forward_t(
        &self,
        states: &Tensor,
        targets: &Tensor,
        waypoints: &Tensor,
        actions: &Tensor,
        layout: &ContextLayout,
        train: bool,
    ) -> Tensor {
        self.head(&self.trunk(states, targets, waypoints, actions, layout, train))
    }

    /// The Gaussian mean of the last slot only, `[B, act]`: what evaluation acts on. Exact, and
    /// cheaper than `forward_t(..).select(1, T - 1)`: the head runs on one token per row, and so
    /// does the last block past its keys and values (its other outputs feed nothing); at the
    /// paper's size that cuts about a third of the policy's multiply-adds.
    pub fn forward_last(
        &self,
        states: &Tensor,
        targets: &Tensor,
        waypoints: &Tensor,
        actions: &Tensor,
        layout: &ContextLayout,
    ) -> Tensor {
        let (x, bias, per_step) = self.embed_tokens(states, targets, waypoints, actions, layout);
        let (last_block, earlier) = self
            .blocks
            .split_last()
            .expect("a policy has at least one block");
        let x = earlier
            .iter()
            .fold(x, |x, blk| self.block(blk, x, &bias, false));
        // The last state token: the final slot, or the one before it with interleaved actions.
        let query = x.size()[1] - per_step;
        let x_last = x.narrow(1, query, 1); // [B, 1, C]
        let attended = self.attention_rows(
            last_block,
            &x.apply(&last_block.ln1),
            (query, 1),
            &bias.narrow(2, query, 1),
            false,
        );
        let x_last = x_last + attended;
        let x_last = &x_last + self.mlp(last_block, &x_last, false);
        self.head(&x_last.squeeze_dim(1))
    }

    /// ln_f and the Gaussian-mean head: `[.., C]` -> `[.., act]`.
    fn head(&self, x: &Tensor) -> Tensor {
        let h = self.lin(&x.apply(&self.ln_f), &self.head1).tanh();
        let h = self.lin(&h, &self.head2).relu();
        self.lin(&h, &self.mean).to_kind(Kind::Float)
    }

    /// Embedding and transformer blocks: the state tokens' outputs `[B, T, C]`.
    fn trunk(
        &self,
        states: &Tensor,
        targets: &Tensor,
        waypoints: &Tensor,
        actions: &Tensor,
        layout: &ContextLayout,
        train: bool,
    ) -> Tensor {
        let (b, t, _) = states.size3().expect("states are [B, T, obs]");
        let (x, bias, per_step) = self.embed_tokens(states, targets, waypoints, actions, layout);
        let x = self
            .blocks
            .iter()
            .fold(x, |x, blk| self.block(blk, x, &bias, train));
        if per_step == 2 {
            return x.view([b, t, 2, self.dims.embed as i64]).select(2, 0); // state tokens predict the actions
        }
        x
    }

    /// The token sequence with positions `[B, S, C]`, its attention bias (see
    /// [`Policy::positions_and_bias`]) and the tokens per step (2 with interleaved actions).
    fn embed_tokens(
        &self,
        states: &Tensor,
        targets: &Tensor,
        waypoints: &Tensor,
        actions: &Tensor,
        layout: &ContextLayout,
    ) -> (Tensor, Tensor, i64) {
        let (b, t, _) = states.size3().expect("states are [B, T, obs]");
        let c = self.dims.embed as i64;
        let tokens = self
            .lin(&Tensor::cat(&[states, targets, waypoints], -1), &self.embed)
            .tanh(); // [B, T, C]
        let (x, seq, per_step) = match &self.action_embed {
            None => (tokens, t, 1),
            Some(ae) => {
                let a = self.lin(actions, ae).tanh(); // [B, T, C]
                (Tensor::stack(&[tokens, a], 2).view([b, 2 * t, c]), 2 * t, 2) // [B, 2T, C]
            }
        };
        let (positions, bias) = self.positions_and_bias(b, t, seq, per_step, layout, x.device());
        (x + positions, bias, per_step)
    }

    /// One pre-LN block over every token.
    fn block(&self, blk: &Block, x: Tensor, bias: &Tensor, train: bool) -> Tensor {
        let s = x.size()[1];
        let x = &x + self.attention_rows(blk, &x.apply(&blk.ln1), (0, s), bias, train);
        // Not `x += ..`: an in-place add would overwrite the input ln2 saved for backward.
        &x + self.mlp(blk, &x, train)
    }

    fn mlp(&self, blk: &Block, x: &Tensor, train: bool) -> Tensor {
        let h = self.lin(&x.apply(&blk.ln2), &blk.fc).gelu("none");
        self.lin(&h, &blk.fc_proj).dropout(self.dropout, train)
    }

    /// Position embeddings `[B|1, S, C]` and the attention bias `[B|1, 1, S, S]`: fp32, 0 where a
    /// query may attend, -inf where it may not. Added to the scores it masks them exactly as the
    /// reference's `masked_fill` does (x + 0 = x, x + -inf = -inf), but it is built once per
    /// forward at one head's size instead of filled into every block's `[B, H, S, S]` scores,
    /// and the sum is already the fp32 the softmax runs in (docs/benchmarks.md: what it saves).
    fn positions_and_bias(
        &self,
        b: i64,
        t: i64,
        seq: i64,
        per_step: i64,
        layout: &ContextLayout,
        device: tch::Device,
    ) -> (Tensor, Tensor) {
        let causal_blocked = Tensor::ones([seq, seq], (Kind::Bool, device)).triu(1); // [S, S]
        let (positions, blocked) = match layout {
            ContextLayout::Slots => (
                self.pos_emb.narrow(1, 0, seq),
                causal_blocked.view([1, 1, seq, seq]),
            ),
            ContextLayout::LeftPadded { lengths } => {
                let pad = (Tensor::full([b], t, (Kind::Int64, device)) - *lengths) * per_step; // [B]
                let slot = Tensor::arange(seq, (Kind::Int64, device)).view([1, seq]); // [1, S]
                let pos = (&slot - pad.view([b, 1])).clamp_min(0); // [B, S]
                let positions = self
                    .pos_emb
                    .squeeze_dim(0)
                    .index_select(0, &pos.view([-1]))
                    .view([b, seq, -1]);
                let key_pad = slot.lt_tensor(&pad.view([b, 1])); // [B, S]
                let eye = Tensor::eye(seq, (Kind::Bool, device));
                // A padded query may see itself, so its softmax row is never empty (its output
                // is unused).
                let blocked = causal_blocked
                    .view([1, seq, seq])
                    .logical_or(&key_pad.view([b, 1, seq]))
                    .logical_and(&eye.logical_not());
                (positions, blocked.view([b, 1, seq, seq]))
            }
        };
        let bias = Tensor::zeros(blocked.size(), (Kind::Float, device))
            .masked_fill(&blocked, f64::NEG_INFINITY);
        (positions, bias)
    }

    /// Causal self-attention for the `n` queries at rows `from..from + n` of `x [B, S, C]` against
    /// every row: `[B, n, C]`. `bias` holds the attention bias rows of those queries.
    fn attention_rows(
        &self,
        blk: &Block,
        x: &Tensor,
        (from, n): (i64, i64),
        bias: &Tensor,
        train: bool,
    ) -> Tensor {
        let (b, s, c) = x.size3().expect("[B, S, C]");
        let h = self.dims.heads as i64;
        let split = |t: Tensor| t.view([b, -1, h, c / h]).transpose(1, 2); // [B, H, rows, C/H]
        let rows = if (from, n) == (0, s) {
            x.shallow_clone()
        } else {
            x.narrow(1, from, n)
        };
        let q = split(self.lin(&rows, &blk.query));
        let k = split(self.lin(x, &blk.key));
        let v = split(self.lin(x, &blk.value));
        // The fp32 bias makes the sum fp32 whatever the model's precision: more exact, and with
        // bf16 weights faster too (libtorch's bf16 softmax is slower than a float one plus the
        // casts).
        let att = (q.matmul(&k.transpose(-2, -1)) * (1.0 / ((c / h) as f64).sqrt()) + bias) // [B, H, rows, S]
            .softmax(-1, Kind::Float)
            .to_kind(q.kind())
            .dropout(self.dropout, train);
        let y = att.matmul(&v).transpose(1, 2).contiguous().view([b, n, c]);
        self.lin(&y, &blk.proj).dropout(self.dropout, train)
    }

    /// Log-density of `actions` under N(mean, exp(log_std)), summed over action dims: `[B, T]`.
    pub fn log_prob(&self, mean: &Tensor, actions: &Tensor) -> Tensor {
        let log_std = &self.log_std;
        let z = (actions - mean) / log_std.exp();
        (z.square() * -0.5 - log_std - 0.5 * (2.0 * std::f64::consts::PI).ln()).sum_dim_intlist(
            -1,
            false,
            Kind::Float,
        )
    }

    /// The masked negative log-likelihood over all slots (docs/references.md §1): `mask [B, T]` is 1
    /// on real rows.
    pub fn nll(&self, mean: &Tensor, actions: &Tensor, mask: &Tensor) -> Tensor {
        -(self.log_prob(mean, actions) * mask).sum(Kind::Float)
            / mask.sum(Kind::Float).clamp_min(1.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::{Conditioning, PolicyConfig};
    use tch::{nn::VarStore, Device};

    fn cfg(action_tokens: bool) -> PolicyConfig {
        PolicyConfig {
            conditioning: Conditioning::WaypointNet,
            manual_waypoints: vec![],
            context: 5,
            embed: 16,
            layers: 2,
            heads: 4,
            dropout: 0.15,
            head: [12, 20],
            action_tokens,
            init: PolicyInit::Reference,
            goal_robot: Default::default(),
        }
    }

    fn inputs(b: i64, t: i64) -> (Tensor, Tensor, Tensor, Tensor) {
        let o = (Kind::Float, Device::Cpu);
        (
            Tensor::randn([b, t, 4], o),
            Tensor::randn([b, t, 2], o),
            Tensor::randn([b, t, 2], o),
            Tensor::randn([b, t, 3], o),
        )
    }

    fn build(action_tokens: bool) -> (VarStore, Policy) {
        tch::manual_seed(1);
        let vs = VarStore::new(Device::Cpu);
        let c = cfg(action_tokens);
        let p = Policy::new(
            &vs.root(),
            PolicyDims::new(&c, 4, 2, 2, 3),
            c.dropout,
            c.init,
        );
        // give the zero-initialised position embedding some content so positions matter
        tch::no_grad(|| {
            p.pos_emb
                .shallow_clone()
                .copy_(&(Tensor::randn_like(&p.pos_emb) * 0.5))
        });
        (vs, p)
    }

    #[test]
    fn output_shape_and_parameter_count() {
        let (vs, p) = build(false);
        let (s, g, w, a) = inputs(3, 5);
        assert_eq!(
            p.forward_t(&s, &g, &w, &a, &ContextLayout::Slots, false)
                .size(),
            vec![3, 5, 3]
        );
        let n: i64 = vs
            .trainable_variables()
            .iter()
            .map(|t| t.numel() as i64)
            .sum();
        let c = 16;
        let block = 2 * c + 4 * (c * c + c) + 2 * c + (c * 4 * c + 4 * c) + (4 * c * c + c);
        let expected = (8 * c + c)
            + 6 * c
            + 2 * block
            + 2 * c
            + (c * 12 + 12)
            + (12 * 20 + 20)
            + (20 * 3 + 3)
            + 3;
        assert_eq!(n, expected);
    }

    #[test]
    fn causal_changing_a_later_step_leaves_earlier_outputs() {
        for action_tokens in [false, true] {
            let (_vs, p) = build(action_tokens);
            let (s, g, w, a) = inputs(2, 5);
            let y = p.forward_t(&s, &g, &w, &a, &ContextLayout::Slots, false);
            let s2 = s.copy();
            let _ = s2.narrow(1, 3, 1).fill_(7.0);
            let a2 = a.copy();
            let _ = a2.narrow(1, 2, 1).fill_(-3.0); // a_2 may only influence slots 3 and 4
            let y2 = p.forward_t(&s2, &g, &w, &a2, &ContextLayout::Slots, false);
            let diff = (&y - &y2).abs().amax([0, 2], false); // per slot
            let d: Vec<f32> = diff.try_into().unwrap();
            assert!(
                d[0] < 1e-6 && d[1] < 1e-6 && d[2] < 1e-6,
                "{action_tokens}: {d:?}"
            );
            assert!(d[3] > 1e-4, "{action_tokens}: {d:?}");
        }
    }

    #[test]
    fn left_padded_rows_match_their_unpadded_forward() {
        for action_tokens in [false, true] {
            let (_vs, p) = build(action_tokens);
            let (s, g, w, a) = inputs(1, 3);
            let alone = p
                .forward_t(&s, &g, &w, &a, &ContextLayout::Slots, false)
                .select(1, 2);
            let pad = |x: &Tensor| {
                Tensor::cat(
                    &[
                        Tensor::randn([1, 2, x.size()[2]], (Kind::Float, Device::Cpu)) * 9.0,
                        x.shallow_clone(),
                    ],
                    1,
                )
            };
            let lengths = Tensor::from_slice(&[3i64]);
            let padded = p
                .forward_t(
                    &pad(&s),
                    &pad(&g),
                    &pad(&w),
                    &pad(&a),
                    &ContextLayout::LeftPadded { lengths: &lengths },
                    false,
                )
                .select(1, 4);
            let err = f64::try_from((alone - padded).abs().max()).unwrap();
            assert!(err < 1e-5, "{action_tokens}: {err}");
        }
    }

    #[test]
    fn bf16_mixed_precision_keeps_fp32_weights_and_gradients_near_the_fp32_ones() {
        for action_tokens in [false, true] {
            let (vs, mut p) = build(action_tokens);
            let (s, g, w, a) = inputs(3, 5);
            let mask = Tensor::ones([3, 5], (Kind::Float, Device::Cpu));
            let mut run = |precision| {
                p.set_matmul_precision(precision);
                for v in vs.trainable_variables() {
                    let mut grad = v.grad();
                    if grad.defined() {
                        let _ = grad.zero_();
                    }
                }
                let mean = p.forward_t(&s, &g, &w, &a, &ContextLayout::Slots, false);
                p.nll(&mean, &a, &mask).backward();
                let grads: Vec<Tensor> = vs
                    .trainable_variables()
                    .iter()
                    .map(|v| v.grad().copy())
                    .collect();
                (mean, grads)
            };
            let (mean32, grads32) = run(Precision::Fp32);
            let (mean16, grads16) = run(Precision::Bf16);
            assert_eq!(mean16.kind(), Kind::Float);
            assert!(vs
                .trainable_variables()
                .iter()
                .all(|v| v.kind() == Kind::Float));
            // bfloat16 keeps 8 bits of mantissa: a relative error of a few 1e-3 per product.
            let rel = |x: &Tensor, y: &Tensor| {
                f64::try_from((x - y).norm()).unwrap() / f64::try_from(y.norm()).unwrap().max(1e-12)
            };
            assert!(
                rel(&mean16, &mean32) < 3e-2,
                "means {}",
                rel(&mean16, &mean32)
            );
            assert!(rel(&mean16, &mean32) > 0.0, "the products did run in bf16");
            // All gradients together within a few percent (a single small tensor, such as the
            // position embedding's, can carry bfloat16's rounding far more visibly).
            let flat = |g: &[Tensor]| {
                Tensor::cat(&g.iter().map(|t| t.flatten(0, -1)).collect::<Vec<_>>(), 0)
            };
            let all = rel(&flat(&grads16), &flat(&grads32));
            assert!(all < 0.05, "all gradients: {all}");
            // Back to fp32, the very same numbers.
            let (again, _) = run(Precision::Fp32);
            assert_eq!(f64::try_from((again - mean32).abs().max()).unwrap(), 0.0);
        }
    }

    #[test]
    fn forward_last_is_the_last_slot_of_forward_t() {
        for action_tokens in [false, true] {
            let (_vs, p) = build(action_tokens);
            let (s, g, w, a) = inputs(3, 5);
            let lengths = Tensor::from_slice(&[5i64, 2, 1]);
            let layout = ContextLayout::LeftPadded { lengths: &lengths };
            let all = p.forward_t(&s, &g, &w, &a, &layout, false).select(1, 4);
            let last = p.forward_last(&s, &g, &w, &a, &layout);
            assert!(f64::try_from((all - last).abs().max()).unwrap() < 1e-6);
        }
    }

    #[test]
    fn nll_ignores_masked_slots_and_is_the_gaussian_density() {
        let (_vs, p) = build(false);
        let mean = Tensor::zeros([1, 2, 3], (Kind::Float, Device::Cpu));
        let acts = Tensor::from_slice(&[0.0f32, 0.0, 0.0, 5.0, 5.0, 5.0]).view([1, 2, 3]);
        let mask = Tensor::from_slice(&[1.0f32, 0.0]).view([1, 2]);
        let nll = f64::try_from(p.nll(&mean, &acts, &mask)).unwrap();
        let expected = 3.0 * 0.5 * (2.0 * std::f64::consts::PI).ln();
        assert!((nll - expected).abs() < 1e-5, "{nll} vs {expected}");
    }
}
