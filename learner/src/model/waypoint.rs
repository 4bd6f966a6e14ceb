//! The waypoint network W(s_t, omega) (paper §4; docs/references.md §1):
//! `out = residual(s, omega) + MLP(cat(s, omega))`, MLP = Linear(in, h), ReLU, (layers - 1) x
//! (Linear(h, h), ReLU), Linear(h, out). The goal network predicts `s_{t+K}[..out]` with the
//! residual `s[..out]`; the reward network predicts [ARTG_t, CRTG_t] with the residual omega.
//! Input shapes: `states [.., obs_dim]`, `targets [.., target_dim]`, any leading dims.

use serde::{Deserialize, Serialize};
use tch::nn;
use tch::{Kind, Tensor};

/// What the network's output is added to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Residual {
    /// The first `out_dim` entries of the state (goal waypoints).
    StatePrefix,
    /// The target omega itself (reward waypoints: out_dim == target_dim).
    Target,
}

/// Sizes of a waypoint network; recorded in the checkpoint sidecar.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct WaypointNetDims {
    /// State width.
    pub obs_dim: usize,
    /// Target (omega) width.
    pub target_dim: usize,
    /// Output (waypoint) width.
    pub out_dim: usize,
    /// Hidden width.
    pub hidden: usize,
    /// Hidden layers.
    pub layers: usize,
    /// Residual kind.
    pub residual: Residual,
}

/// The waypoint MLP.
#[derive(Debug)]
pub struct WaypointNet {
    hidden: Vec<nn::Linear>,
    out: nn::Linear,
    dims: WaypointNetDims,
    /// Kind the Linear layers multiply in ([`WaypointNet::set_matmul_precision`]).
    matmul: Kind,
}

impl WaypointNet {
    /// Builds the network under `p` with PyTorch's default Linear init (the reference code's).
    pub fn new(p: &nn::Path, dims: WaypointNetDims) -> WaypointNet {
        let mut width = dims.obs_dim + dims.target_dim;
        let hidden = (0..dims.layers)
            .map(|i| {
                let l = nn::linear(
                    p / "layers" / i,
                    width as i64,
                    dims.hidden as i64,
                    Default::default(),
                );
                width = dims.hidden;
                l
            })
            .collect();
        let out = nn::linear(
            p / "out",
            width as i64,
            dims.out_dim as i64,
            Default::default(),
        );
        WaypointNet {
            hidden,
            out,
            dims,
            matmul: Kind::Float,
        }
    }

    /// Mixed precision for fp32 weights: with bf16 its Linear layers multiply in bfloat16
    /// ([`super::mixed_linear`]). Training sets it for the frozen network's passes in the policy
    /// loop under `train.precision = "bf16"`; its own training and validation stay fp32.
    pub fn set_matmul_precision(&mut self, precision: control::Precision) {
        self.matmul = super::matmul_kind(precision);
    }

    /// Sizes.
    pub fn dims(&self) -> WaypointNetDims {
        self.dims
    }

    /// W(s, omega): `[.., obs_dim]`, `[.., target_dim]` -> `[.., out_dim]`.
    pub fn forward(&self, states: &Tensor, targets: &Tensor) -> Tensor {
        let mut x = Tensor::cat(&[states, targets], -1);
        for l in &self.hidden {
            x = super::mixed_linear(&x, l, self.matmul).relu();
        }
        let residual = match self.dims.residual {
            Residual::StatePrefix => states.narrow(-1, 0, self.dims.out_dim as i64),
            Residual::Target => targets.shallow_clone(),
        };
        residual + super::mixed_linear(&x, &self.out, self.matmul).to_kind(Kind::Float)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tch::{Device, Kind};

    fn dims(residual: Residual) -> WaypointNetDims {
        WaypointNetDims {
            obs_dim: 4,
            target_dim: 2,
            out_dim: 2,
            hidden: 16,
            layers: 3,
            residual,
        }
    }

    #[test]
    fn shapes_and_parameter_count() {
        let vs = nn::VarStore::new(Device::Cpu);
        let net = WaypointNet::new(&vs.root(), dims(Residual::StatePrefix));
        let y = net.forward(
            &Tensor::zeros([5, 7, 4], (Kind::Float, Device::Cpu)),
            &Tensor::zeros([5, 7, 2], (Kind::Float, Device::Cpu)),
        );
        assert_eq!(y.size(), vec![5, 7, 2]);
        let n: i64 = vs
            .trainable_variables()
            .iter()
            .map(|t| t.numel() as i64)
            .sum();
        assert_eq!(n, (6 * 16 + 16) + 2 * (16 * 16 + 16) + (16 * 2 + 2));
    }

    #[test]
    fn residual_is_the_state_prefix_or_the_target() {
        let vs = nn::VarStore::new(Device::Cpu);
        let goal = WaypointNet::new(&(vs.root() / "g"), dims(Residual::StatePrefix));
        let reward = WaypointNet::new(&(vs.root() / "r"), dims(Residual::Target));
        tch::no_grad(|| {
            for l in goal
                .hidden
                .iter()
                .chain([&goal.out])
                .chain(reward.hidden.iter())
                .chain([&reward.out])
            {
                let _ = l.ws.shallow_clone().zero_();
                let _ = l.bs.as_ref().unwrap().shallow_clone().zero_();
            }
        });
        let s = Tensor::from_slice(&[1.0f32, 2.0, 3.0, 4.0]).view([1, 4]);
        let w = Tensor::from_slice(&[9.0f32, 8.0]).view([1, 2]);
        assert_eq!(
            Vec::<f32>::try_from(goal.forward(&s, &w).view([-1])).unwrap(),
            vec![1.0, 2.0]
        );
        assert_eq!(
            Vec::<f32>::try_from(reward.forward(&s, &w).view([-1])).unwrap(),
            vec![9.0, 8.0]
        );
    }
}
