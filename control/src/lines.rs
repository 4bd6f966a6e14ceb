//! The farm's control messages: one JSON line each, between the supervisor (`farm`) and its
//! children over their stdin and stdout. Observations and actions go over iceoryx2; these lines
//! carry what the supervisor needs to start, watch and account for the children.
//!
//! Every line a child writes is an object tagged `"wt"`, so a stray line on its stdout (the
//! embedded Python's `print`, a library's banner) is told apart, logged and otherwise ignored.
//! Numbers that may not be finite are `Option`s: JSON has no NaN, and a NaN written by
//! `serde_json` comes back as `null`, which a plain `f64` would refuse and a `Value` would hide.

use serde::{de::DeserializeOwned, Deserialize, Serialize};

/// What an actor process tells the supervisor, one per line on its stdout.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "wt", rename_all = "snake_case")]
pub enum ActorMessage {
    /// Environments built and services open: waiting at the start barrier for [`ActorCommand::Run`].
    Ready,
    /// Still alive; env steps taken so far. Sent about once a second while running.
    Heartbeat {
        /// Env steps taken since the barrier.
        steps: u64,
    },
    /// An episode ended (or failed), sent at once.
    Episode(EpisodeRecord),
    /// The last line of an actor that finished its episodes.
    Report(ActorReport),
}

/// What the supervisor tells an actor, on its stdin. The first `run` is the start barrier; an
/// actor reads the next command only once the seeds of the last are done, so a farm that
/// evaluates one checkpoint sends `run` and `finish` together, and one that evaluates each
/// checkpoint a learner publishes sends a `run` per checkpoint (a round) and `finish` at the end.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(tag = "wt", rename_all = "snake_case")]
pub enum ActorCommand {
    /// Run these episode seeds (spread over the actor's environments, in order).
    Run {
        /// Episode seeds.
        seeds: Vec<u64>,
    },
    /// No more work: send the report and exit.
    Finish,
}

/// What the supervisor tells the server, on its stdin.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(tag = "wt", rename_all = "snake_case")]
pub enum ServerCommand {
    /// Load this checkpoint on a thread of its own and serve it from the next batch on
    /// (answered by [`ServerMessage::Swapped`] or [`ServerMessage::SwapFailed`]).
    Load {
        /// The checkpoint's step directory.
        dir: String,
    },
}

/// What the inference server tells the supervisor, one per line on its stdout.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "wt", rename_all = "snake_case")]
pub enum ServerMessage {
    /// Services open: actors may connect.
    Ready,
    /// Still serving; requests answered so far. Sent about once a second.
    Heartbeat {
        /// Requests answered.
        requests: u64,
    },
    /// A checkpoint asked for with [`ServerCommand::Load`] is being served.
    Swapped(Swap),
    /// A checkpoint asked for could not be loaded, or does not fit the one being served; the
    /// old weights go on answering.
    SwapFailed {
        /// The directory asked for.
        dir: String,
        /// Why.
        error: String,
    },
    /// The last line, after SIGTERM.
    Stats(ServerStats),
}

/// One finished episode. `error` set means it failed (a refused request, an environment that
/// raised or returned non-finite numbers): it is recorded, not rerun, and left out of scores.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpisodeRecord {
    /// Actor process index.
    pub actor: u32,
    /// The environment's slot on the server.
    pub slot: u32,
    /// Reset seed: the episode's identity within a farm run.
    pub seed: u64,
    /// Undiscounted return; None where it is not finite.
    #[serde(rename = "return")]
    pub ret: Option<f64>,
    /// Normalised score (D4RL refs; 100 x success for maze tasks); None where not finite.
    pub score: Option<f64>,
    /// Goal reached (locomotion: not terminated early).
    pub success: bool,
    /// Env steps taken.
    pub length: usize,
    /// Model version (checkpoint step) of the last answer.
    pub model_version: u64,
    /// Why the episode failed; None for a completed one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
    /// The first steps as the farm ran them (`farm.trace_steps`), for checks and figures.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub trace: Option<Vec<TraceStep>>,
}

impl EpisodeRecord {
    /// Completed, with a finite score.
    pub fn is_ok(&self) -> bool {
        self.error.is_none()
    }
}

/// One step of an episode trace.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TraceStep {
    /// The state sent to the server.
    pub state: Vec<f32>,
    /// The target omega sent with it.
    pub target: Vec<f32>,
    /// The action answered.
    pub action: Vec<f32>,
    /// The waypoint answered for this state (empty where the variant has none).
    pub waypoint: Vec<f32>,
}

/// An actor's measurements, sent once its episodes are done.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ActorReport {
    /// Actor process index.
    pub actor: u32,
    /// Request sent to answer read, in `report`'s wire form.
    pub round_trip_ns: Vec<(u64, u64)>,
    /// Request sent to answer sent by the server.
    pub answer_ns: Vec<(u64, u64)>,
    /// One env step.
    pub env_step_ns: Vec<(u64, u64)>,
    /// CPU seconds of the whole process.
    pub cpu_s: f64,
    /// CPU seconds from the start barrier on.
    pub work_cpu_s: f64,
    /// Peak RSS, KiB.
    pub max_rss_kb: u64,
    /// Whether libtorch got mapped (it must not).
    pub libtorch_mapped: bool,
    /// Where its time went, from the start barrier on.
    #[serde(default)]
    pub times: ActorTimes,
}

/// Where an actor's time went, nanoseconds summed over its env steps (wall time of each part:
/// the actor is one thread, so apart from `blocked` each part is CPU time too).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct ActorTimes {
    /// Env steps taken.
    pub steps: u64,
    /// Inside the Python `env.step` call itself (Gymnasium's wrappers, the env, MuJoCo).
    pub python_step_ns: u64,
    /// The CPU time of those calls on the actor's thread: the bare env step, without the turns
    /// other processes took on the core meanwhile.
    #[serde(default)]
    pub python_step_cpu_ns: u64,
    /// Building the action array for it and reading its observation, reward and flags back.
    pub convert_ns: u64,
    /// The rest of an env step: laying the state out as the data's, scoring, bookkeeping.
    pub layout_ns: u64,
    /// `env.reset` calls, with their conversions.
    pub reset_ns: u64,
    /// iceoryx2: sending requests, polling for answers, waking the server.
    pub ipc_ns: u64,
    /// Blocked waiting for an answer (no CPU).
    pub blocked_ns: u64,
}

/// The server's account of a run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ServerStats {
    /// Requests answered, refusals included.
    pub requests: u64,
    /// Requests refused with an error status.
    pub errors: u64,
    /// Answers that could not be delivered (their actor had died).
    pub undelivered: u64,
    /// Batches run.
    pub batches: u64,
    /// `[batch size, batches]` for each size that occurred.
    pub batch_sizes: Vec<(usize, u64)>,
    /// Microseconds in forward passes, all batches.
    pub compute_us: u64,
    /// One batch's forward passes, wall time, in `report`'s wire form.
    pub batch_compute_ns: Vec<(u64, u64)>,
    /// The same batches' CPU time on the serve loop's thread, in the same form.
    #[serde(default)]
    pub batch_cpu_ns: Vec<(u64, u64)>,
    /// Checkpoints swapped in while serving.
    pub swaps: Vec<Swap>,
    /// Checkpoints that could not be loaded or did not fit, with why.
    pub swap_errors: Vec<String>,
    /// CPU seconds of the whole process.
    pub cpu_s: f64,
    /// CPU seconds from `ready` on.
    pub work_cpu_s: f64,
    /// Peak RSS, KiB.
    pub max_rss_kb: u64,
    /// `batches_waited[n]`: requests answered after n batches that had not ended when they were
    /// sent (the last entry: that many or more).
    #[serde(default)]
    pub batches_waited: Vec<u64>,
    /// Requests answered by each serve loop (`farm.serve_loops`), in loop order.
    #[serde(default)]
    pub requests_by_loop: Vec<u64>,
}

/// A checkpoint swapped in. The stamps are CLOCK_MONOTONIC nanoseconds, comparable across the
/// farm's processes, so the supervisor can split a swap's latency into its parts.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Swap {
    /// Its training step (the model version of the answers from then on).
    pub step: u64,
    /// Its directory.
    pub dir: String,
    /// Seconds after the server became ready.
    pub after_s: f64,
    /// The load command read.
    #[serde(default)]
    pub asked_ns: u64,
    /// Loaded and checked, and swapped in between two batches.
    #[serde(default)]
    pub swapped_ns: u64,
    /// The first batch answered with it (0: none yet, or none before the server stopped).
    #[serde(default)]
    pub first_answer_ns: u64,
}

/// Splits `seeds` over `parts` in order, as evenly as possible, the earlier parts taking the
/// remainder. The farm splits a run's seeds over its actors with it, and each actor its share over its
/// environments.
pub fn split<T: Clone>(seeds: &[T], parts: usize) -> Vec<Vec<T>> {
    let parts = parts.max(1);
    let mut rest = seeds;
    (0..parts)
        .map(|i| {
            let n = seeds.len() / parts + usize::from(i < seeds.len() % parts);
            let (share, tail) = rest.split_at(n);
            rest = tail;
            share.to_vec()
        })
        .collect()
}

/// `msg` as one line (without the newline).
pub fn to_line<T: Serialize>(msg: &T) -> String {
    // Our message types hold only strings, numbers, options and vectors: they always serialise.
    serde_json::to_string(msg).unwrap_or_else(|e| format!("{{\"unserialisable\": \"{e}\"}}"))
}

/// The message on `line`, or None for a line that is not one (a stray print).
pub fn from_line<T: DeserializeOwned>(line: &str) -> Option<T> {
    let line = line.trim();
    if !line.starts_with("{\"wt\":") {
        return None;
    }
    serde_json::from_str(line).ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn episode(ret: f64) -> EpisodeRecord {
        EpisodeRecord {
            actor: 1,
            slot: 3,
            seed: 1002,
            ret: Some(ret),
            score: Some(ret / 2.0),
            success: true,
            length: 40,
            model_version: 10,
            error: None,
            trace: None,
        }
    }

    #[test]
    fn messages_round_trip_through_one_line() {
        let msgs = [
            ActorMessage::Ready,
            ActorMessage::Heartbeat { steps: 7 },
            ActorMessage::Episode(episode(12.5)),
        ];
        for m in msgs {
            let line = to_line(&m);
            assert!(!line.contains('\n'));
            assert_eq!(from_line::<ActorMessage>(&line), Some(m));
        }
        for c in [
            ActorCommand::Run { seeds: vec![4, 9] },
            ActorCommand::Finish,
        ] {
            assert_eq!(from_line::<ActorCommand>(&to_line(&c)), Some(c));
        }
        let load = ServerCommand::Load {
            dir: "/runs/a/checkpoints/step-000012".into(),
        };
        assert_eq!(from_line::<ServerCommand>(&to_line(&load)), Some(load));
        let failed = ServerMessage::SwapFailed {
            dir: "d".into(),
            error: "sha256 mismatch".into(),
        };
        assert_eq!(from_line::<ServerMessage>(&to_line(&failed)), Some(failed));
    }

    #[test]
    fn split_keeps_order_and_gives_the_remainder_to_the_first() {
        let seeds: Vec<u64> = (10..17).collect();
        assert_eq!(
            split(&seeds, 3),
            vec![vec![10, 11, 12], vec![13, 14], vec![15, 16]]
        );
        assert_eq!(split(&seeds[..1], 2), vec![vec![10], vec![]]);
    }

    #[test]
    fn stray_lines_are_not_messages() {
        for stray in [
            "",
            "hello from python",
            "{\"episode\": 3}",
            "{\"wt\": \"no_such\"}",
            "{\"wt\":\"episode\",\"actor\":1}",
        ] {
            assert_eq!(from_line::<ActorMessage>(stray), None, "{stray}");
        }
    }

    #[test]
    fn a_non_finite_return_is_none_not_a_silent_null() {
        let mut e = episode(1.0);
        e.ret = None;
        e.score = None;
        e.error = Some("environment returned NaN".into());
        let line = to_line(&ActorMessage::Episode(e.clone()));
        assert!(
            line.contains("\"return\":null") && line.contains("NaN"),
            "{line}"
        );
        assert_eq!(
            from_line::<ActorMessage>(&line),
            Some(ActorMessage::Episode(e))
        );
    }
}
