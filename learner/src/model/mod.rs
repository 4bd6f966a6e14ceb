//! The networks, declared like tch-rs's min-gpt: a `Copy` config struct and a constructor taking
//! an `nn::Path`, so `VarStore` names (and the safetensors keys) mirror the code.
//!
//! - [`waypoint`]: the goal / reward waypoint network (an MLP with a residual output).
//! - [`policy`]: the Waypoint Transformer policy (GPT-2 style, one token per timestep).
//! - [`matmuls`]: the matrix products of an evaluation step, counted from the sizes.

pub mod matmuls;
pub mod policy;
pub mod waypoint;

pub use matmuls::MatMul;
pub use policy::{ContextLayout, Policy, PolicyDims};
pub use waypoint::{Residual, WaypointNet, WaypointNetDims};

use control::Precision;
use tch::{nn, Kind, Tensor};

/// The tensor kind of a precision: what a network's Linear layers multiply in under
/// `train.precision`, and what the server's weights are under `farm.precision`.
pub fn matmul_kind(precision: Precision) -> Kind {
    match precision {
        Precision::Fp32 => Kind::Float,
        Precision::Bf16 => Kind::BFloat16,
    }
}

/// `x` through `layer` with the product in `kind`, autocast's rule for matmuls (tch's
/// `autocast` is CUDA-only): with bfloat16 and fp32 weights, bfloat16 copies of the input and
/// weights are multiplied and the result stays bfloat16 for the elementwise ops after it;
/// adding it to an fp32 tensor (a residual, the position embedding) promotes back to fp32, so
/// layer norms, softmax and the loss see fp32, and gradients reach the fp32 weights through the
/// casts. Weights already in bfloat16 (the server's `farm.precision`) run as they are.
fn mixed_linear(x: &Tensor, layer: &nn::Linear, kind: Kind) -> Tensor {
    if kind == Kind::Float || layer.ws.kind() != Kind::Float {
        return x.apply(layer);
    }
    x.to_kind(kind).linear(
        &layer.ws.to_kind(kind),
        layer.bs.as_ref().map(|b| b.to_kind(kind)),
    )
}
