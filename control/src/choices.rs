//! The settings that the control lines carry and that config keys and flags name: the served
//! model's arithmetic ([`Precision`], and [`PrecisionChoice`] with `auto` resolved against the
//! machine), how waypoints are computed, how batches are shaped, and what steps the
//! environments. Each parses from and prints as its config name.

use serde::{Deserialize, Serialize};

/// The arithmetic of the served model (`farm.precision`, `wt-server --precision`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Precision {
    /// The checkpoint's float32 weights.
    Fp32,
    /// Weights and activations in bfloat16; inputs and outputs stay float32. A speed option:
    /// `wt bench infer` measures its action error against fp32.
    Bf16,
}

/// A precision as a config key or flag asks for it (`train.precision`, `farm.precision`, `wt bench
/// --precision`): one of the two, or `auto`, which takes bf16 only where the hardware runs it
/// natively ([`PrecisionChoice::resolve`]).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PrecisionChoice {
    /// bf16 on a CUDA device or a CPU with AVX512_BF16 or AMX-BF16, fp32 everywhere else.
    #[default]
    Auto,
    /// fp32, whatever the hardware.
    Fp32,
    /// bf16, whatever the hardware (with a warning where it is emulated).
    Bf16,
}

/// What a [`PrecisionChoice`] became on this machine, and why: printed by every run and recorded
/// in its results.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct PrecisionDecision {
    /// What the config or flag asked for.
    pub requested: PrecisionChoice,
    /// What runs.
    pub precision: Precision,
    /// Why, naming the CPU feature (or its absence) or the device.
    pub reason: String,
    /// Set when an explicit bf16 runs where bf16 is emulated.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub warning: Option<String>,
}

impl std::fmt::Display for PrecisionDecision {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} -> {} ({})",
            self.requested, self.precision, self.reason
        )
    }
}

/// How much slower bf16 runs where the CPU has no bf16 instructions: the measurement the warning
/// cites (torch 2.13, one thread, the policy's matrix shapes).
pub const EMULATED_BF16_SLOWDOWN: &str = "an AMD EPYC Zen 3 without them multiplied bf16 matrices \
     at 0.8-1.5 GFLOP/s against 51-57 GFLOP/s in fp32 (about 40x slower), and trained the cpu \
     preset's policy at 0.24 steps/s against 5.0";

impl PrecisionChoice {
    /// The precision to run on `machine`, `cuda` telling whether the model runs on a CUDA device
    /// (every CUDA device since Ampere runs bf16 natively; older ones are not told apart here).
    pub fn resolve(self, machine: &procs::Machine, cuda: bool) -> PrecisionDecision {
        let native = machine.features.native_bf16();
        let cpu = &machine.cpu_model;
        let (precision, reason, warning) = match (self, cuda, native) {
            (PrecisionChoice::Fp32, _, _) => (Precision::Fp32, "asked for".to_string(), None),
            (PrecisionChoice::Bf16, true, _) => {
                (Precision::Bf16, "asked for, on CUDA".to_string(), None)
            }
            (PrecisionChoice::Bf16, false, Some(f)) => {
                (Precision::Bf16, format!("asked for; {cpu} has {f}"), None)
            }
            (PrecisionChoice::Bf16, false, None) => (
                Precision::Bf16,
                format!("asked for; {cpu} has no AVX512_BF16 or AMX-BF16"),
                Some(format!(
                    "bf16 on {cpu}, which has no AVX512_BF16 or AMX-BF16: its bf16 matrix \
                     products are emulated, and {EMULATED_BF16_SLOWDOWN}; `auto` or `fp32` runs \
                     fp32"
                )),
            ),
            (PrecisionChoice::Auto, true, _) => {
                (Precision::Bf16, "auto: a CUDA device".to_string(), None)
            }
            (PrecisionChoice::Auto, false, Some(f)) => {
                (Precision::Bf16, format!("auto: {cpu} has {f}"), None)
            }
            (PrecisionChoice::Auto, false, None) => (
                Precision::Fp32,
                format!(
                    "auto: {cpu} has no AVX512_BF16 or AMX-BF16 ({}; from {}), so bf16 would be \
                     emulated",
                    machine.features.describe(),
                    machine.features_from
                ),
                None,
            ),
        };
        PrecisionDecision {
            requested: self,
            precision,
            reason,
            warning,
        }
    }
}

/// How context waypoints are computed (`farm.waypoints`, `wt-server --waypoints`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum WaypointMode {
    /// Once per state, when it arrives.
    Cached,
    /// For every context state at every step, with the current omega (the reference loop).
    Recompute,
}

/// How the server shapes each forward pass (`farm.batch_shape`, `wt-server --batch-shape`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BatchShape {
    /// The batch's own rows and its longest context: the least arithmetic. libtorch's kernels
    /// round differently per shape, so an action's last bits depend on what shared its batch.
    #[default]
    Dynamic,
    /// Every forward padded to the loop's largest batch and the full context: each request's
    /// action depends on its own context only, so evaluations repeat bit for bit.
    Fixed,
}

/// What steps the actors' MuJoCo environments (`farm.env_backend`, `wt-actor --env-backend`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EnvBackend {
    /// Gymnasium's `env.step`: the reference path.
    #[default]
    Gymnasium,
    /// `mujoco.mj_step` on the env's own model and data, with Gymnasium's observation, reward
    /// and termination rules in Rust (`envs::env::mujoco`); resets stay Gymnasium's. A speed option
    /// for the envs it supports, tested equal to Gymnasium step for step.
    Mujoco,
}

/// A command-line value that names no variant.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("`{given}`: expected {expected}")]
pub struct BadChoice {
    /// The text given.
    pub given: String,
    /// The accepted values.
    pub expected: &'static str,
}

macro_rules! choice {
    ($ty:ty, $expected:literal, $($name:literal => $variant:expr),+) => {
        impl std::str::FromStr for $ty {
            type Err = BadChoice;
            fn from_str(s: &str) -> Result<Self, BadChoice> {
                match s {
                    $($name => Ok($variant),)+
                    _ => Err(BadChoice { given: s.to_string(), expected: $expected }),
                }
            }
        }
        impl $ty {
            /// The name used in config files and on command lines.
            pub fn as_str(self) -> &'static str {
                $(if self == $variant { return $name; })+
                unreachable!()
            }
        }
        impl std::fmt::Display for $ty {
            fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str(self.as_str())
            }
        }
    };
}
choice!(Precision, "`fp32` or `bf16`", "fp32" => Precision::Fp32, "bf16" => Precision::Bf16);
choice!(PrecisionChoice, "`auto`, `fp32` or `bf16`", "auto" => PrecisionChoice::Auto, "fp32" => PrecisionChoice::Fp32, "bf16" => PrecisionChoice::Bf16);
choice!(WaypointMode, "`cached` or `recompute`", "cached" => WaypointMode::Cached, "recompute" => WaypointMode::Recompute);
choice!(BatchShape, "`dynamic` or `fixed`", "dynamic" => BatchShape::Dynamic, "fixed" => BatchShape::Fixed);
choice!(EnvBackend, "`gymnasium` or `mujoco`", "gymnasium" => EnvBackend::Gymnasium, "mujoco" => EnvBackend::Mujoco);

#[cfg(test)]
mod tests {
    use super::*;

    fn machine(flags: &str) -> procs::Machine {
        procs::Machine {
            cpu_model: "Test CPU".into(),
            cpu_family_model: "1/2".into(),
            cpus: 2,
            features: procs::CpuFeatures::from_flags(flags),
            features_from: "a test".into(),
        }
    }

    #[test]
    fn auto_takes_bf16_only_where_it_is_native() {
        use PrecisionChoice::*;
        let avx2 = machine("avx2 fma");
        let zen4 = machine("avx2 avx512f avx512_bf16");
        let spr = machine("avx2 avx512f avx512_bf16 amx_bf16");
        let got = |c: PrecisionChoice, m: &procs::Machine, cuda| c.resolve(m, cuda).precision;
        assert_eq!(got(Auto, &avx2, false), Precision::Fp32);
        assert_eq!(got(Auto, &zen4, false), Precision::Bf16);
        assert_eq!(got(Auto, &spr, false), Precision::Bf16);
        assert_eq!(
            got(Auto, &avx2, true),
            Precision::Bf16,
            "CUDA runs bf16 natively"
        );
        assert_eq!(
            got(Fp32, &spr, true),
            Precision::Fp32,
            "an explicit choice stands"
        );
        assert_eq!(
            got(Bf16, &avx2, false),
            Precision::Bf16,
            "an explicit choice stands"
        );
        let auto = Auto.resolve(&avx2, false);
        assert!(auto.reason.contains("no AVX512_BF16 or AMX-BF16"), "{auto}");
        assert!(auto.warning.is_none());
        assert!(Auto.resolve(&spr, false).reason.contains("AMX-BF16"));
        let forced = Bf16.resolve(&avx2, false);
        let warning = forced.warning.expect("emulated bf16 warns");
        assert!(
            warning.contains("Test CPU") && warning.contains("40x"),
            "{warning}"
        );
        assert!(Bf16.resolve(&zen4, false).warning.is_none());
    }

    #[test]
    fn choices_parse_their_names_and_name_the_alternatives() {
        assert_eq!("bf16".parse::<Precision>(), Ok(Precision::Bf16));
        assert_eq!(WaypointMode::Recompute.to_string(), "recompute");
        let e = "fp64".parse::<Precision>().unwrap_err().to_string();
        assert!(
            e.contains("`fp64`") && e.contains("`fp32` or `bf16`"),
            "{e}"
        );
    }
}
