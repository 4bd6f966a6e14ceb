//! The networks, declared like tch-rs's min-gpt: a `Copy` config struct and a constructor taking
//! an `nn::Path`, so `VarStore` names (and the safetensors keys) mirror the code.
//!
//! - [`waypoint`]: the goal / reward waypoint network (an MLP with a residual output).
//! - [`policy`]: the Waypoint Transformer policy (GPT-2 style, one token per timestep).

pub mod policy;
pub mod waypoint;

pub use policy::{ContextLayout, Policy, PolicyDims};
pub use waypoint::{Residual, WaypointNet, WaypointNetDims};
