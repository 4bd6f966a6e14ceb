//! The learner's sections of the run configuration: `run.toml`'s `[data]`, `[waypoint]`,
//! `[policy]`, `[train]` and `[runtime]` map 1:1 onto these structs. [`run_config`] layers the
//! defaults, a preset, the user's file and `--set` into one table; each crate takes its sections
//! from it (`[farm]` belongs to `farm`, `[generate]` to `envs`).

use std::path::{Path, PathBuf};

use run_config::Problems;
use serde::{Deserialize, Serialize};

pub use run_config::{ConfigSource, Resolved as ResolvedTable, EMBEDDED_RUN_TOML};

use crate::error::ConfigError;

/// The learner's part of a resolved run configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunConfig {
    /// Where the offline data is and what task it is.
    pub data: DataConfig,
    /// The goal or reward waypoint network.
    pub waypoint: WaypointConfig,
    /// The Waypoint Transformer policy.
    pub policy: PolicyConfig,
    /// Policy training.
    pub train: TrainConfig,
    /// Threads and device.
    pub runtime: RuntimeConfig,
}

/// `[data]`
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DataConfig {
    /// A D4RL HDF5 file or a Minari dataset directory. Relative paths are taken from the
    /// working directory.
    pub path: PathBuf,
    /// `auto` (from the file's attributes or name) or a task of the registry.
    pub task: datasets::TaskChoice,
    /// Share of whole trajectories held out for validation, in [0, 0.9].
    pub val_fraction: f64,
}

/// `[waypoint]`: the waypoint network (docs/references.md §1), trained first, then frozen.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WaypointConfig {
    /// K: how many steps ahead the goal waypoint network predicts (paper: 30).
    pub horizon: usize,
    /// Hidden width of the MLP (paper: 1024).
    pub hidden: usize,
    /// Number of hidden layers (paper: 4, i.e. Linear(in,h) + 3 x Linear(h,h)).
    pub layers: usize,
    /// Gradient steps (paper: 40,000).
    pub steps: usize,
    /// Batch size in states (paper: 1024).
    pub batch: usize,
    /// Adam learning rate (paper: 1e-3).
    pub lr: f64,
    /// Where a goal waypoint's label s_{t+K} stops (see [`LabelClamp`]).
    pub label_clamp: LabelClamp,
}

/// Where the goal waypoint network's label s_{t+K} is clamped, for a pair (s_t, goal s_g).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LabelClamp {
    /// At the trajectory's last state: the reference's pairing (with its padding bug fixed).
    /// A label may lie past the goal it is conditioned on, whenever g < t + K.
    #[default]
    TrajectoryEnd,
    /// At the goal's own step, s_{min(t+K, g)}: no label lies past its goal (a deviation from
    /// the authors' code, for the waypoint diagnosis: most labels of short segments overshoot).
    Goal,
}

/// What fills the policy token's target and waypoint slots (the paper's ablations).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Conditioning {
    /// WT: the global target plus the waypoint network's output (goal or reward tasks).
    WaypointNet,
    /// Goal tasks, K = 0: the global goal only, no waypoint.
    GlobalGoal,
    /// Goal tasks: the paper's Algorithm 2 over `policy.manual_waypoints`.
    ManualWaypoints,
    /// Reward tasks, RvS-R style: the per-step ARTG alone, held constant at evaluation.
    ConstantArtg,
    /// Reward tasks, Decision-Transformer style: the per-step CRTG alone, decremented by observed
    /// rewards at evaluation.
    CrtgDecrement,
}

/// Initialisation of the policy's Linear layers.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PolicyInit {
    /// The reference code's effective init: SB3 re-initialises every Linear orthogonally with
    /// gain sqrt(2), the action mean with gain 0.01, biases 0.
    Reference,
    /// minGPT's normal(0, 0.02), the paper's description.
    Gpt2,
}

/// `[policy]`
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PolicyConfig {
    /// Conditioning variant.
    pub conditioning: Conditioning,
    /// Points (in goal coordinates) for `manual_waypoints`; ignored otherwise. Empty: `wt` places
    /// them on the maze task's planned path (`envs::EvalSpec::manual_waypoints`).
    pub manual_waypoints: Vec<Vec<f32>>,
    /// Context length k (paper: 20).
    pub context: usize,
    /// Embedding width (paper: 128).
    pub embed: usize,
    /// Transformer blocks (paper: 2).
    pub layers: usize,
    /// Attention heads (paper: 16); must divide `embed`.
    pub heads: usize,
    /// Dropout on attention probabilities, attention output and MLP output (paper: 0.15).
    pub dropout: f64,
    /// Widths of the head after the final LayerNorm: Linear+Tanh, then Linear+ReLU (512, 1024).
    pub head: [usize; 2],
    /// DT-style action tokens interleaved with the state tokens (paper ablation; off in WT).
    pub action_tokens: bool,
    /// `reference` or `gpt2`.
    pub init: PolicyInit,
    /// What a kitchen goal says about the robot (see [`GoalRobot`]).
    #[serde(default)]
    pub goal_robot: GoalRobot,
}

/// `policy.goal_robot`: what a kitchen goal (a whole 60-wide state) says about the robot's joints.
///
/// Kitchen's evaluation goal, the reference's, is the reset state with the task elements at their
/// goals, so its robot part is the reset posture, where no demonstration ends: both the waypoint
/// network and the policy then read a goal unlike any hindsight goal they were trained on.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GoalRobot {
    /// The reference's: the goal keeps the robot's joint positions.
    #[default]
    Keep,
    /// Kitchen only (a deviation from the authors' code): the robot's
    /// [`tasks::KITCHEN_ROBOT_JOINTS`] entries are zero in every goal, the hindsight goals of
    /// training and the evaluation goal alike, so that a goal names where the objects are to be.
    /// The waypoints still predict the whole state, the robot's joints included.
    Zero,
}

/// `[train]`
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainConfig {
    /// Policy gradient steps (paper: 30,000).
    pub steps: usize,
    /// Batch size in windows (paper: 1024).
    pub batch: usize,
    /// Adam learning rate (paper: 1e-3, constant).
    pub lr: f64,
    /// Seed of everything random: split, init, sampling, dropout.
    pub seed: u64,
    /// Steps between `train.jsonl` lines.
    pub log_every: usize,
    /// Steps between validation passes (0: only at the end).
    pub val_every: usize,
    /// Steps between checkpoints (0: only at the end); each moves the run's `checkpoint` link,
    /// which a farm with `farm.hot_swap` follows.
    pub save_every: usize,
    /// Steps between resume points (`<run>/resume/`: weights, Adam's moments, the sampler's
    /// position; 0: none): a killed training resumed from one ends with the weights of an
    /// uninterrupted one. Every checkpoint saves one too.
    pub resume_every: usize,
    /// Arithmetic of the policy loop's matrix products (the policy's and the frozen waypoint
    /// network's): `fp32`, or `bf16` mixed precision as autocast does it (fp32 weights, norms,
    /// softmax, loss and optimiser; [`crate::model::Policy::set_matmul_precision`]), or `auto`:
    /// bf16 where the hardware runs it natively, fp32 elsewhere (resolved by
    /// [`crate::train::precision_for`]). A speed option; validation runs in fp32 either way.
    pub precision: control::PrecisionChoice,
}

/// `[runtime]`
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RuntimeConfig {
    /// libtorch intra-op threads (also inter-op); sized for the machine, not left to libtorch.
    pub threads: usize,
    /// Where libtorch runs.
    pub device: DeviceChoice,
}

/// `runtime.device`: where libtorch runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DeviceChoice {
    /// CUDA when libtorch sees a device, else the CPU.
    Auto,
    /// The CPU.
    Cpu,
    /// CUDA device 0; an error where there is none.
    Cuda,
}

impl RunConfig {
    /// The learner's sections of a resolved table, validated: every problem of every section
    /// at once.
    pub fn from_table(table: &toml::Table, origin: &str) -> Result<RunConfig, ConfigError> {
        let mut problems = Problems::default();
        let (data, waypoint, policy, train, runtime) = (
            section(table, "data", &mut problems),
            section(table, "waypoint", &mut problems),
            section(table, "policy", &mut problems),
            section(table, "train", &mut problems),
            section(table, "runtime", &mut problems),
        );
        let fail = |problems| ConfigError::Problems {
            origin: origin.to_string(),
            problems,
        };
        let (Some(data), Some(waypoint), Some(policy), Some(train), Some(runtime)) =
            (data, waypoint, policy, train, runtime)
        else {
            return Err(fail(problems));
        };
        let cfg = RunConfig {
            data,
            waypoint,
            policy,
            train,
            runtime,
        };
        cfg.problems().into_result().map_err(fail)?;
        Ok(cfg)
    }

    /// What is wrong with the values, every key at fault.
    pub fn problems(&self) -> Problems {
        let mut problems = Problems::default();
        let positive = [
            ("waypoint.hidden", self.waypoint.hidden),
            ("waypoint.layers", self.waypoint.layers),
            ("waypoint.batch", self.waypoint.batch),
            ("policy.context", self.policy.context),
            ("policy.embed", self.policy.embed),
            ("policy.layers", self.policy.layers),
            ("policy.heads", self.policy.heads),
            ("policy.head[0]", self.policy.head[0]),
            ("policy.head[1]", self.policy.head[1]),
            ("train.batch", self.train.batch),
            ("train.log_every", self.train.log_every),
            ("runtime.threads", self.runtime.threads),
        ];
        for (key, v) in positive {
            if v == 0 {
                problems.push(key, "must be at least 1");
            }
        }
        if self.policy.heads > 0 && !self.policy.embed.is_multiple_of(self.policy.heads) {
            problems.push(
                "policy.heads",
                format!("must divide policy.embed ({})", self.policy.embed),
            );
        }
        if !(0.0..1.0).contains(&self.policy.dropout) {
            problems.push("policy.dropout", "must be in [0, 1)");
        }
        if !(0.0..=0.9).contains(&self.data.val_fraction) {
            problems.push("data.val_fraction", "must be in [0, 0.9]");
        }
        for (key, lr) in [
            ("waypoint.lr", self.waypoint.lr),
            ("train.lr", self.train.lr),
        ] {
            if !(lr > 0.0 && lr.is_finite()) {
                problems.push(key, "must be a positive number");
            }
        }
        problems
    }

    /// The config as TOML, as written to `run.resolved.toml`.
    pub fn to_toml(&self) -> String {
        toml::to_string(self).expect("RunConfig serialises")
    }
}

/// Section `key` of `table`, or None with its problem added to `problems`.
fn section<T: serde::de::DeserializeOwned>(
    table: &toml::Table,
    key: &str,
    problems: &mut Problems,
) -> Option<T> {
    run_config::section(table, key)
        .map_err(|p| problems.0.push(p))
        .ok()
}

/// Where a path in the config points: absolute, or relative to the working directory.
pub fn resolve_path(p: &Path) -> PathBuf {
    if p.is_absolute() {
        p.to_path_buf()
    } else {
        std::env::current_dir()
            .map(|d| d.join(p))
            .unwrap_or_else(|_| p.to_path_buf())
    }
}

/// The embedded run.toml's `[policy]` with `goal_robot` set: for the unit tests of what reads it.
#[cfg(test)]
pub(crate) fn embedded_policy(goal_robot: GoalRobot) -> PolicyConfig {
    let table = ConfigSource::embedded().resolve(None, &[]).unwrap();
    let mut policy = RunConfig::from_table(&table.table, "embedded")
        .unwrap()
        .policy;
    policy.goal_robot = goal_robot;
    policy
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn embedded_presets_resolve() {
        for preset in ["cpu", "paper"] {
            let t = ConfigSource::embedded().resolve(Some(preset), &[]).unwrap();
            RunConfig::from_table(&t.table, "embedded").unwrap();
        }
    }

    #[test]
    fn the_top_level_is_what_runs_and_the_cpu_preset_names_it() {
        let default = ConfigSource::embedded().resolve(None, &[]).unwrap();
        let cpu = ConfigSource::embedded().resolve(Some("cpu"), &[]).unwrap();
        assert_eq!(default.preset, None);
        assert_eq!(default.table, cpu.table);
        let c = RunConfig::from_table(&default.table, "embedded").unwrap();
        assert_eq!(
            (c.policy.embed, c.policy.heads, c.waypoint.hidden),
            (64, 8, 256)
        );
        assert_eq!((c.train.batch, c.train.steps), (128, 3000));
    }

    #[test]
    fn paper_preset_has_the_paper_sizes() {
        let t = ConfigSource::embedded()
            .resolve(Some("paper"), &[])
            .unwrap();
        let c = RunConfig::from_table(&t.table, "embedded").unwrap();
        assert_eq!(
            (
                c.policy.context,
                c.policy.embed,
                c.policy.layers,
                c.policy.heads
            ),
            (20, 128, 2, 16)
        );
        assert_eq!(
            (c.waypoint.hidden, c.waypoint.layers, c.waypoint.horizon),
            (1024, 4, 30)
        );
        assert_eq!((c.train.batch, c.train.steps), (1024, 30_000));
    }

    #[test]
    fn overrides_replace_values_and_reject_unknown_keys() {
        let src = ConfigSource::embedded();
        let t = src
            .resolve(
                Some("cpu"),
                &[
                    "train.steps=7".into(),
                    "policy.conditioning=global_goal".into(),
                ],
            )
            .unwrap();
        let c = RunConfig::from_table(&t.table, "embedded").unwrap();
        assert_eq!(c.train.steps, 7);
        assert_eq!(c.policy.conditioning, Conditioning::GlobalGoal);
        let e = src
            .resolve(None, &["train.stepz=7".into()])
            .unwrap_err()
            .to_string();
        assert!(e.contains("train.stepz"), "{e}");
        let e = src.resolve(Some("nope"), &[]).unwrap_err().to_string();
        assert!(e.contains("nope") && e.contains("cpu"), "{e}");
    }

    #[test]
    fn invalid_values_name_the_key() {
        let src = ConfigSource::embedded();
        let t = src.resolve(None, &["policy.heads=3".into()]).unwrap();
        let e = RunConfig::from_table(&t.table, "embedded")
            .unwrap_err()
            .to_string();
        assert!(e.contains("policy.heads"), "{e}");
        let t = src.resolve(None, &["train.batch=\"big\"".into()]).unwrap();
        let e = RunConfig::from_table(&t.table, "embedded")
            .unwrap_err()
            .to_string();
        assert!(e.contains("batch"), "{e}");
    }
}
