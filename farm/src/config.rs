//! `[farm]` in run.toml: how many processes, how they batch and where they run, and how the
//! supervisor watches them.

use control::{BatchShape, EnvBackend, PrecisionChoice, WaypointMode};
use run_config::Problems;
use serde::{Deserialize, Serialize};

use crate::error::FarmError;

/// `[farm]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FarmConfig {
    /// Actor processes.
    pub actors: usize,
    /// Environments each actor process steps (its requests are in flight together).
    pub envs_per_actor: usize,
    /// Episodes in all, split across actors.
    pub episodes: usize,
    /// Seed of the first episode; episode i uses seed + i.
    pub seed: u64,
    /// Largest batch the server forms.
    pub max_batch: usize,
    /// Microseconds a batch waits for more requests after its first.
    pub max_wait_us: u64,
    /// `cached` or `recompute`.
    pub waypoints: WaypointMode,
    /// `dynamic` (each batch's own shape) or `fixed` (every forward padded to one shape, so an
    /// episode's actions do not depend on what shared its batches: evaluations repeat).
    pub batch_shape: BatchShape,
    /// libtorch threads of each of the server's serve loops.
    pub server_threads: usize,
    /// Serve loops in the server, each with its own copy of the weights, answering every n-th
    /// actor (`shm_schema::loop_of`). One loop per core with `placement = "paired"` keeps
    /// every core at work: each runs inference for its own actors while the other's step.
    pub serve_loops: ServeLoops,
    /// With `server_threads` above 1: how long (libgomp's `GOMP_SPINCOUNT`, spin iterations)
    /// the server's idle OpenMP threads spin after a parallel region before they sleep; 0 sleeps
    /// at once (as `OMP_WAIT_POLICY=passive`). 300,000 is libgomp's own default, whose spinning
    /// threads take a shared core from the actors.
    pub server_omp_spincount: u64,
    /// Microseconds an actor spins on its response before blocking ([`AutoOr`]).
    pub spin_us: AutoOr<u64>,
    /// Microseconds the server polls for the next request after a batch before blocking.
    pub server_spin_us: AutoOr<u64>,
    /// Reward tasks: the target return as a D4RL normalised score (paper: 95 on hopper-medium-replay).
    pub return_target: f64,
    /// The server answers zero actions without running the model (IPC benchmark).
    pub null_model: bool,
    /// bf16: the server runs every bucketed batch shape once before `ready`, so that oneDNN
    /// builds its kernels outside the measured run (`learner::Engine::warm_up`); false builds
    /// each inside the first served batch of its shape.
    pub server_warm_up: bool,
    /// The server's arithmetic: `auto` (bf16 where the CPU runs it natively, else fp32), `fp32`
    /// or `bf16`; resolved once per farm ([`crate::FarmOutcome::precision`]).
    pub precision: PrecisionChoice,
    /// Where the processes run.
    pub placement: Placement,
    /// Hot swap: the server serves whatever the run's `checkpoint` link points at, as training
    /// saves new checkpoints (`train.save_every`).
    pub hot_swap: bool,
    /// Restarts allowed for each actor, and for the server, before the farm gives up.
    pub max_restarts: u32,
    /// Seconds a child may take from its start to `ready`.
    pub startup_timeout_s: f64,
    /// Seconds without a heartbeat (children send one a second) before a child counts as hung,
    /// is killed and restarted.
    pub heartbeat_timeout_s: f64,
    /// Seconds an actor waits for one answer before it gives up (and is restarted).
    pub answer_timeout_s: f64,
    /// Record the first this-many steps of every episode (state, target, action, waypoint).
    pub trace_steps: usize,
    /// Where an episode is cut ([`AutoOr`]): `auto` is the task's limit (the registry's); a
    /// number replaces it, e.g. to give Gymnasium's AntMaze (0.05 s a step) the simulated time
    /// of D4RL's 1000 steps of 0.1 s.
    pub max_episode_steps: AutoOr<usize>,
    /// What steps the actors' envs: `gymnasium` (`env.step`, the reference) or `mujoco`
    /// (`mj_step` from Rust with Gymnasium's rules, for the envs `envs::env::mujoco` supports).
    pub env_backend: EnvBackend,
}

/// A number, or `"auto"`: the value the rest of the config implies. `farm.serve_loops` (with
/// `paired` one serve loop per CPU the farm may use, at most one per actor, else one) and the
/// spins `farm.spin_us` and `farm.server_spin_us` (none with `paired`, where the other side
/// needs the CPU; else [`ACTOR_SPIN_US`] and [`SERVER_SPIN_US`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(try_from = "AutoValue<T>", into = "AutoValue<T>")]
#[serde(bound(
    serialize = "T: Serialize + Clone",
    deserialize = "T: Deserialize<'de>"
))]
pub enum AutoOr<T> {
    /// Chosen from the rest of the config.
    #[default]
    Auto,
    /// Exactly this.
    Value(T),
}

/// `farm.serve_loops`: a number of serve loops, or `"auto"`.
pub type ServeLoops = AutoOr<usize>;

/// Microseconds an actor spins on its answer before blocking, where placement lets it spin.
pub const ACTOR_SPIN_US: u64 = 50;
/// Microseconds the server polls after a batch before blocking (covers an env reset), where
/// placement lets it spin.
pub const SERVER_SPIN_US: u64 = 1500;

/// How an [`AutoOr`] is written.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(untagged)]
enum AutoValue<T> {
    Value(T),
    Word(String),
}

impl<T> TryFrom<AutoValue<T>> for AutoOr<T> {
    type Error = String;
    fn try_from(v: AutoValue<T>) -> Result<AutoOr<T>, String> {
        match v {
            AutoValue::Value(n) => Ok(AutoOr::Value(n)),
            AutoValue::Word(w) if w == "auto" => Ok(AutoOr::Auto),
            AutoValue::Word(w) => Err(format!("expected a number or \"auto\", found \"{w}\"")),
        }
    }
}

impl<T> From<AutoOr<T>> for AutoValue<T> {
    fn from(v: AutoOr<T>) -> AutoValue<T> {
        match v {
            AutoOr::Auto => AutoValue::Word("auto".into()),
            AutoOr::Value(n) => AutoValue::Value(n),
        }
    }
}

impl FarmConfig {
    /// What `precision` becomes for the server on `machine` (`wt-server` runs on the CPU).
    pub fn server_precision(&self, machine: &procs::Machine) -> control::PrecisionDecision {
        self.precision.resolve(machine, false)
    }

    /// The serve loops for a farm that may use `cpus` CPUs.
    pub fn loop_count(&self, cpus: usize) -> usize {
        match (self.serve_loops, self.placement) {
            (AutoOr::Value(n), _) => n,
            (AutoOr::Auto, Placement::Paired) => cpus.clamp(1, self.actors.max(1)),
            (AutoOr::Auto, Placement::Split | Placement::Shared) => 1,
        }
    }
}

/// `farm.placement`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Placement {
    /// The server on `server_threads` CPUs of its own (not taken by another farm where the
    /// machine has room), the actors on the rest, so that env steps overlap inference instead of
    /// preempting it.
    Split,
    /// The OS places everything.
    Shared,
    /// Serve loop `w` and the actors it answers on one CPU of their own, the `w`-th of those
    /// allowed (round robin): the loop and its actors take turns there, so a wake-up never
    /// crosses cores (tens of microseconds on a VM: docs/benchmarks.md), and with a loop per CPU
    /// every CPU runs one chain of inference and env steps. Neither side spins (the other needs
    /// the CPU), and an actor wakes its loop once per pass over its envs, so that the loop
    /// takes the pass as one batch ([`FarmConfig::batching`]).
    Paired,
}

/// How the server batches and how both sides wait, as the placement makes them.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Batching {
    /// Microseconds a batch waits for more requests after its first.
    pub max_wait_us: u64,
    /// Microseconds the server polls after a batch before blocking.
    pub server_spin_us: u64,
    /// Microseconds an actor spins on its answer before blocking.
    pub actor_spin_us: u64,
    /// Actors wake the server once per pass over their envs, not after each request.
    pub wake_per_pass: bool,
}

impl FarmConfig {
    /// The keys' values, `auto` resolved: a `paired` loop and its actors share a CPU, so neither
    /// spins (the other needs the CPU), and the actors wake the loop once per pass. Measured, Hopper
    /// 2 x 32: with a wake-up per request and a 200 us batch wait, batches of 17.9 on average
    /// instead of 32.
    pub fn batching(&self) -> Batching {
        let paired = self.placement == Placement::Paired;
        Batching {
            max_wait_us: self.max_wait_us,
            server_spin_us: match self.server_spin_us {
                AutoOr::Value(us) => us,
                AutoOr::Auto if paired => 0,
                AutoOr::Auto => SERVER_SPIN_US,
            },
            actor_spin_us: match self.spin_us {
                AutoOr::Value(us) => us,
                AutoOr::Auto if paired => 0,
                AutoOr::Auto => ACTOR_SPIN_US,
            },
            wake_per_pass: paired,
        }
    }

    /// Refuses settings the farm cannot run with, naming every key at fault.
    pub fn check(&self) -> Result<(), FarmError> {
        self.problems().into_result().map_err(FarmError::Config)
    }

    /// What is wrong with these settings, every key at fault (none: the farm can run them).
    pub fn problems(&self) -> Problems {
        let mut problems = Problems::default();
        let mut bad = |key: &str, why: String| problems.push(format!("farm.{key}"), why);
        for (key, v) in [
            ("actors", self.actors),
            ("envs_per_actor", self.envs_per_actor),
            ("max_batch", self.max_batch),
            ("server_threads", self.server_threads),
        ] {
            if v == 0 {
                bad(key, "must be at least 1".into());
            }
        }
        if self.max_episode_steps == AutoOr::Value(0) {
            bad(
                "max_episode_steps",
                "must be at least 1 (or \"auto\")".into(),
            );
        }
        match self.serve_loops {
            AutoOr::Value(0) => bad("serve_loops", "must be at least 1".into()),
            AutoOr::Value(n) if n > self.actors => bad(
                "serve_loops",
                format!(
                    "{n} is more than farm.actors ({}): a serve loop without actors never \
                         serves (\"auto\" picks one per CPU, at most one per actor)",
                    self.actors
                ),
            ),
            _ => {}
        }
        if self.placement == Placement::Paired {
            for (key, spin) in [
                ("spin_us", self.spin_us),
                ("server_spin_us", self.server_spin_us),
            ] {
                if let AutoOr::Value(us) = spin {
                    bad(
                        key,
                        format!(
                            "{us} has no effect with placement \"paired\", where a serve loop \
                             and its actors share a CPU and neither spins: leave it \"auto\", or \
                             use placement \"split\""
                        ),
                    );
                }
            }
        }
        if self.placement == Placement::Paired && self.server_threads > 1 {
            bad(
                "server_threads",
                format!(
                    "{} with placement \"paired\", which binds each serve loop to one CPU: \
                     use 1, and more farm.serve_loops instead",
                    self.server_threads
                ),
            );
        }
        if self.episodes < self.actors {
            bad(
                "episodes",
                format!(
                    "{} is fewer than farm.actors ({})",
                    self.episodes, self.actors
                ),
            );
        }
        for (key, v) in [
            ("startup_timeout_s", self.startup_timeout_s),
            ("heartbeat_timeout_s", self.heartbeat_timeout_s),
        ] {
            // The children beat once a second: anything shorter would kill healthy ones.
            if !(v.is_finite() && v >= 2.0) {
                bad(key, format!("{v} must be a number of seconds, at least 2"));
            }
        }
        if !(self.answer_timeout_s.is_finite() && self.answer_timeout_s > 0.0) {
            bad(
                "answer_timeout_s",
                format!(
                    "{} must be a positive number of seconds",
                    self.answer_timeout_s
                ),
            );
        }
        if !self.return_target.is_finite() {
            bad(
                "return_target",
                format!("{} is not a finite number", self.return_target),
            );
        }
        problems
    }

    /// The episode seeds this config names: `seed .. seed + episodes`.
    pub fn seeds(&self) -> Vec<u64> {
        (self.seed..self.seed + self.episodes as u64).collect()
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// `[farm]` of the run.toml that `wt` embeds.
    pub(crate) fn embedded() -> FarmConfig {
        let table: toml::Table = toml::from_str(include_str!("../../run.toml")).unwrap();
        table["farm"].clone().try_into().unwrap()
    }

    #[test]
    fn the_embedded_defaults_parse_and_pass() {
        let farm = embedded();
        farm.check().unwrap();
        assert_eq!(farm.seeds().len(), farm.episodes);
    }

    #[test]
    fn paired_loops_and_actors_never_spin_and_actors_wake_once_per_pass() {
        let mut farm = embedded();
        farm.placement = Placement::Split;
        assert_eq!(
            farm.batching(),
            Batching {
                max_wait_us: farm.max_wait_us,
                server_spin_us: SERVER_SPIN_US,
                actor_spin_us: ACTOR_SPIN_US,
                wake_per_pass: false,
            }
        );
        farm.server_spin_us = AutoOr::Value(0);
        assert_eq!(farm.batching().server_spin_us, 0);
        farm.server_spin_us = AutoOr::Auto;
        assert_eq!(farm.loop_count(2), 1, "auto: one loop unless paired");
        farm.placement = Placement::Paired;
        farm.actors = 4;
        assert_eq!(farm.loop_count(2), 2, "auto, paired: one per CPU");
        farm.actors = 1;
        assert_eq!(farm.loop_count(2), 1, "at most one per actor");
        farm.serve_loops = AutoOr::Value(3);
        assert_eq!(farm.loop_count(2), 3);
        assert_eq!(
            farm.batching(),
            Batching {
                max_wait_us: farm.max_wait_us,
                server_spin_us: 0,
                actor_spin_us: 0,
                wake_per_pass: true,
            }
        );
    }

    #[test]
    fn serve_loops_read_as_a_number_or_auto() {
        let read = |v: &str| -> Result<ServeLoops, String> {
            let t: toml::Table = toml::from_str(&format!("x = {v}")).unwrap();
            t["x"]
                .clone()
                .try_into()
                .map_err(|e: toml::de::Error| e.to_string())
        };
        assert_eq!(read("2"), Ok(AutoOr::Value(2)));
        assert_eq!(read("\"auto\""), Ok(AutoOr::Auto));
        let e = read("\"many\"").unwrap_err();
        assert!(e.contains("\"auto\"") && e.contains("many"), "{e}");
    }

    #[test]
    fn bad_values_name_their_key() {
        type Spoil = fn(&mut FarmConfig);
        let cases: [(&str, Spoil); 9] = [
            ("farm.actors", |f| f.actors = 0),
            ("farm.serve_loops", |f| f.serve_loops = AutoOr::Value(3)),
            ("farm.server_threads", |f| {
                f.placement = Placement::Paired;
                f.server_threads = 2
            }),
            ("farm.spin_us", |f| {
                f.placement = Placement::Paired;
                f.spin_us = AutoOr::Value(50)
            }),
            ("farm.server_spin_us", |f| {
                f.placement = Placement::Paired;
                f.server_spin_us = AutoOr::Value(0)
            }),
            ("farm.episodes", |f| f.episodes = 1),
            ("farm.heartbeat_timeout_s", |f| f.heartbeat_timeout_s = 0.5),
            ("farm.startup_timeout_s", |f| f.startup_timeout_s = f64::NAN),
            ("farm.answer_timeout_s", |f| f.answer_timeout_s = 0.0),
        ];
        for (key, spoil) in cases {
            let mut farm = embedded();
            farm.actors = 2;
            spoil(&mut farm);
            let e = farm.check().unwrap_err().to_string();
            assert!(e.starts_with(key), "{key}: {e}");
        }
    }
}
