//! Adam, as PyTorch's `torch.optim.Adam` computes it (no weight decay, no AMSGrad), over a
//! VarStore's trainable variables, with its state in plain tensors: a training that resumes
//! from a save continues with the very moments it stopped with. libtorch's own optimizer (what
//! `tch::nn::Adam` wraps) keeps its state out of reach, so a resumed run could not match an
//! uninterrupted one.

use std::collections::HashMap;

use tch::nn::VarStore;
use tch::Tensor;

/// Adam over a fixed set of variables.
pub struct Adam {
    lr: f64,
    beta1: f64,
    beta2: f64,
    eps: f64,
    steps: u64,
    /// (name, variable, first moment, second moment), by name.
    vars: Vec<(String, Tensor, Tensor, Tensor)>,
}

impl Adam {
    /// PyTorch's defaults (betas 0.9 and 0.999, eps 1e-8) at learning rate `lr`, over every
    /// trainable variable of `vs`.
    pub fn new(vs: &VarStore, lr: f64) -> Adam {
        let mut vars: Vec<(String, Tensor)> = vs
            .variables()
            .into_iter()
            .filter(|(_, t)| t.requires_grad())
            .collect();
        vars.sort_by(|a, b| a.0.cmp(&b.0));
        Adam {
            lr,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
            steps: 0,
            vars: vars
                .into_iter()
                .map(|(name, t)| {
                    let (m, v) = (t.zeros_like(), t.zeros_like());
                    (name, t, m, v)
                })
                .collect(),
        }
    }

    /// Steps taken so far.
    pub fn steps(&self) -> u64 {
        self.steps
    }

    /// Clears the gradients, back-propagates `loss` and takes one step.
    pub fn backward_step(&mut self, loss: &Tensor) {
        for (_, t, _, _) in &mut self.vars {
            t.zero_grad();
        }
        loss.backward();
        self.steps += 1;
        let bias1 = 1.0 - self.beta1.powf(self.steps as f64);
        let bias2_sqrt = (1.0 - self.beta2.powf(self.steps as f64)).sqrt();
        let step_size = self.lr / bias1;
        tch::no_grad(|| {
            for (_, p, m, v) in &mut self.vars {
                let g = p.grad();
                if !g.defined() {
                    continue;
                }
                let _ = m.lerp_(&g, 1.0 - self.beta1);
                let _ = v.g_mul_scalar_(self.beta2);
                let _ = v.addcmul_(&(&g * (1.0 - self.beta2)), &g);
                let denom = (v.sqrt() / bias2_sqrt) + self.eps;
                let _ = p.addcdiv_(&(&*m * -step_size), &denom);
            }
        });
    }

    /// The moments as named tensors (`adam.m.<variable>`, `adam.v.<variable>`), to save.
    pub fn state(&self) -> Vec<(String, Tensor)> {
        self.vars
            .iter()
            .flat_map(|(name, _, m, v)| {
                [
                    (format!("adam.m.{name}"), m.shallow_clone()),
                    (format!("adam.v.{name}"), v.shallow_clone()),
                ]
            })
            .collect()
    }

    /// Takes the moments back from `saved` (as [`Adam::state`] named them) after `steps` steps.
    /// Err names the first moment missing or of the wrong shape.
    pub fn load_state(
        &mut self,
        saved: &HashMap<String, Tensor>,
        steps: u64,
    ) -> Result<(), String> {
        for (name, p, m, v) in &mut self.vars {
            for (kind, dst) in [("m", &mut *m), ("v", &mut *v)] {
                let key = format!("adam.{kind}.{name}");
                let src = saved
                    .get(&key)
                    .ok_or_else(|| format!("no tensor `{key}`"))?;
                if src.size() != p.size() {
                    return Err(format!(
                        "`{key}` has shape {:?}, the variable {:?}",
                        src.size(),
                        p.size()
                    ));
                }
                tch::no_grad(|| dst.copy_(src));
            }
        }
        self.steps = steps;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tch::{nn, nn::Module, nn::OptimizerConfig, Device, Kind};

    fn problem(seed: i64) -> (VarStore, nn::Linear, Tensor, Tensor) {
        tch::manual_seed(seed);
        let vs = VarStore::new(Device::Cpu);
        let lin = nn::linear(vs.root() / "lin", 5, 3, Default::default());
        let x = Tensor::randn([16, 5], (Kind::Float, Device::Cpu));
        let y = Tensor::randn([16, 3], (Kind::Float, Device::Cpu));
        (vs, lin, x, y)
    }

    /// A second model with `src`'s weights. Copied rather than re-seeded: the seed is global to
    /// the process, and tests running beside this one draw from it too.
    fn twin(src: &VarStore) -> (VarStore, nn::Linear) {
        let mut vs = VarStore::new(Device::Cpu);
        let lin = nn::linear(vs.root() / "lin", 5, 3, Default::default());
        vs.copy(src).unwrap();
        (vs, lin)
    }

    fn loss(lin: &nn::Linear, x: &Tensor, y: &Tensor) -> Tensor {
        (lin.forward(x) - y).square().mean(Kind::Float)
    }

    #[test]
    fn follows_libtorchs_adam() {
        let (vs_a, lin_a, x, y) = problem(3);
        let (vs_b, lin_b) = twin(&vs_a);
        let mut ours = Adam::new(&vs_a, 1e-2);
        let mut theirs = nn::Adam::default().build(&vs_b, 1e-2).unwrap();
        for _ in 0..50 {
            ours.backward_step(&loss(&lin_a, &x, &y));
            theirs.backward_step(&loss(&lin_b, &x, &y));
        }
        let diff = (&lin_a.ws - &lin_b.ws).abs().max().double_value(&[]);
        assert!(diff < 1e-5, "weights apart by {diff}");
        assert_eq!(ours.steps(), 50);
    }

    #[test]
    fn a_state_taken_back_continues_exactly() {
        let (vs_a, lin_a, x, y) = problem(4);
        let (vs_b, lin_b) = twin(&vs_a);
        let mut straight = Adam::new(&vs_a, 1e-2);
        for _ in 0..20 {
            straight.backward_step(&loss(&lin_a, &x, &y));
        }
        let mut first = Adam::new(&vs_b, 1e-2);
        for _ in 0..8 {
            first.backward_step(&loss(&lin_b, &x, &y));
        }
        let saved: HashMap<String, Tensor> = first
            .state()
            .into_iter()
            .map(|(k, t)| (k, t.copy()))
            .collect();
        let weights = (lin_b.ws.copy(), lin_b.bs.as_ref().unwrap().copy());
        // A fresh model and optimiser, given the weights and the moments back.
        let (vs_c, lin_c, _, _) = problem(99);
        tch::no_grad(|| {
            let mut w = lin_c.ws.shallow_clone();
            w.copy_(&weights.0);
            let mut b = lin_c.bs.as_ref().unwrap().shallow_clone();
            b.copy_(&weights.1);
        });
        let mut resumed = Adam::new(&vs_c, 1e-2);
        resumed.load_state(&saved, first.steps()).unwrap();
        for _ in 0..12 {
            resumed.backward_step(&loss(&lin_c, &x, &y));
        }
        assert!(lin_a.ws.equal(&lin_c.ws), "the same weights to the bit");
        let mut missing: HashMap<String, Tensor> = saved
            .iter()
            .map(|(k, t)| (k.clone(), t.shallow_clone()))
            .collect();
        missing.remove("adam.v.lin.weight");
        let e = Adam::new(&vs_c, 1e-2).load_state(&missing, 8).unwrap_err();
        assert!(e.contains("adam.v.lin.weight"), "{e}");
    }
}
