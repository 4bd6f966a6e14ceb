//! `summary.json` and the table `wt eval` prints: scores over the episodes, throughput and
//! latency of this run, and what each process cost.

use std::path::Path;

use control::histogram;
use control::{EnvBackend, EpisodeRecord, Swap};
use hdrhistogram::Histogram;
use serde::Serialize;

use crate::config::FarmConfig;
use crate::supervisor::{FarmOutcome, Restarts};

/// Percentiles of a histogram, microseconds.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Percentiles {
    /// Median.
    pub p50: f64,
    /// 90th.
    pub p90: f64,
    /// 99th.
    pub p99: f64,
    /// 99.9th.
    pub p999: f64,
    /// Largest.
    pub max: f64,
}

impl Percentiles {
    /// Of a histogram of nanoseconds (all zero for an empty one).
    pub fn of(h: &Histogram<u64>) -> Percentiles {
        let us = |q: f64| {
            if h.is_empty() {
                0.0
            } else {
                h.value_at_quantile(q) as f64 / 1000.0
            }
        };
        Percentiles {
            p50: us(0.5),
            p90: us(0.9),
            p99: us(0.99),
            p999: us(0.999),
            max: if h.is_empty() {
                0.0
            } else {
                h.max() as f64 / 1000.0
            },
        }
    }
}

/// One process's cost.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ProcessUsage {
    /// `server` or `actor N`.
    pub process: String,
    /// CPU seconds in all.
    pub cpu_s: f64,
    /// CPU seconds after start-up.
    pub work_cpu_s: f64,
    /// Peak RSS, KiB.
    pub max_rss_kb: u64,
    /// Actors: whether libtorch got mapped (it must not).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub libtorch_mapped: Option<bool>,
}

/// CPU microseconds per env step.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct CpuPerStep {
    /// The server's.
    pub server: f64,
    /// All actors' together.
    pub actors: f64,
}

/// Where the actors' time per env step went, microseconds (all actors' totals over all their
/// env steps; see `control::ActorTimes`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ActorTimePerStep {
    /// Inside the Python `env.step` call, wall time (with `farm.env_backend = "mujoco"`: inside
    /// `mj_step`).
    pub python_step: f64,
    /// Those calls' CPU time on the actors' threads: the bare Gymnasium step, what a Python
    /// loop pays too, measured in the same processes as the rest (with the `mujoco` backend:
    /// the bare physics).
    pub python_step_cpu: f64,
    /// The action array in, the observation out.
    pub convert: f64,
    /// The state in the data's layout, scoring, bookkeeping.
    pub layout: f64,
    /// Resets.
    pub reset: f64,
    /// iceoryx2 send, poll and wake.
    pub ipc: f64,
    /// Blocked waiting for answers (wall time, no CPU).
    pub blocked: f64,
}

impl ActorTimePerStep {
    fn of(actors: &[control::ActorReport]) -> ActorTimePerStep {
        let steps = actors.iter().map(|a| a.times.steps).sum::<u64>().max(1) as f64;
        let us = |f: fn(&control::ActorTimes) -> u64| {
            actors.iter().map(|a| f(&a.times)).sum::<u64>() as f64 / 1e3 / steps
        };
        ActorTimePerStep {
            python_step: us(|t| t.python_step_ns),
            python_step_cpu: us(|t| t.python_step_cpu_ns),
            convert: us(|t| t.convert_ns),
            layout: us(|t| t.layout_ns),
            reset: us(|t| t.reset_ns),
            ipc: us(|t| t.ipc_ns),
            blocked: us(|t| t.blocked_ns),
        }
    }
}

/// p99 latencies over the median batch compute time.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct TailRatios {
    /// Round trip.
    pub round_trip: f64,
    /// Answer latency.
    pub answer: f64,
}

/// How many batches the server's answers waited for, counted by the server against the actors'
/// send stamps (`serve::server::ServeStats::batches_waited`): why an answer's p99 can exceed
/// twice the median batch, and the check that no request starves.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BatchesWaited {
    /// `counts[n]`: answers after n batches that had not ended when the request was sent (the
    /// one in progress, then the ones ahead of it); the last entry counts that many or more.
    pub counts: Vec<u64>,
    /// Share of answers that waited for more than one batch besides their own.
    pub over_one_share: f64,
    /// The most any answer waited.
    pub max: usize,
    /// What FIFO batching allows: `1 + (slots - 2) / max_batch` (0 with one slot), `slots` those
    /// of the largest serve loop (each loop batches its own actors'). A request has at most
    /// `slots - 1` others in flight with it, the batch in progress holds at least one of them,
    /// and each batch ahead takes `max_batch` of the rest.
    pub bound: usize,
    /// `max <= bound`: the oldest waiting request always went into the next batch.
    pub within_bound: bool,
}

impl BatchesWaited {
    /// From the server's counts, for `slots` environments and batches of at most `max_batch`.
    pub fn of(counts: &[u64], slots: usize, max_batch: usize) -> BatchesWaited {
        let total: u64 = counts.iter().sum();
        let max = counts.iter().rposition(|&c| c > 0).unwrap_or(0);
        let bound = if slots < 2 {
            0
        } else {
            1 + (slots - 2) / max_batch.max(1)
        };
        BatchesWaited {
            counts: counts.to_vec(),
            over_one_share: counts.iter().skip(2).sum::<u64>() as f64 / total.max(1) as f64,
            max,
            bound,
            within_bound: max <= bound,
        }
    }
}

/// How long one checkpoint took from being asked for to its first answer, milliseconds, in
/// its parts: waiting for the server to be free for it (with rounds, the round in progress),
/// loading and checking it, and the first batch it answered.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SwapLatency {
    /// Its step.
    pub step: u64,
    /// Published (or seen behind the followed link) to the first answer.
    pub total_ms: f64,
    /// Published to the server reading the load command.
    pub waited_ms: f64,
    /// Load command read to swapped in between batches.
    pub load_ms: f64,
    /// Swapped in to the first batch answered with it (rounds: the actors resetting their envs).
    pub first_answer_ms: f64,
}

impl SwapLatency {
    /// Each swap of `swaps` with a first answer, set beside when its checkpoint was asked for.
    pub fn of(swaps: &[Swap], published: &[(String, u64)]) -> Vec<SwapLatency> {
        let ms = |a: u64, b: u64| b.saturating_sub(a) as f64 / 1e6;
        swaps
            .iter()
            .filter(|w| w.first_answer_ns > 0)
            .filter_map(|w| {
                // The last time it was asked for before the server read the command.
                let asked = published
                    .iter()
                    .filter(|(d, t)| *d == w.dir && *t <= w.asked_ns)
                    .map(|&(_, t)| t)
                    .max()?;
                Some(SwapLatency {
                    step: w.step,
                    total_ms: ms(asked, w.first_answer_ns),
                    waited_ms: ms(asked, w.asked_ns),
                    load_ms: ms(w.asked_ns, w.swapped_ns),
                    first_answer_ms: ms(w.swapped_ns, w.first_answer_ns),
                })
            })
            .collect()
    }
}

/// `summary.json`.
#[derive(Debug, Clone, Serialize)]
pub struct Summary {
    /// Task.
    pub task: String,
    /// Episodes recorded, this run and any it resumed.
    pub episodes: usize,
    /// Of those, failed ones (left out of the scores).
    pub failed: usize,
    /// Why each failed: `seed: reason`.
    pub failures: Vec<String>,
    /// Mean normalised score over the completed episodes.
    pub score_mean: Option<f64>,
    /// Its standard deviation over episodes.
    pub score_std: Option<f64>,
    /// Share of the completed episodes that succeeded.
    pub success_rate: Option<f64>,
    /// OGBench tasks: the success rate of each of the maze's tasks (`[task_id, episodes,
    /// successes]`), OGBench's own table being their mean; empty for other tasks.
    pub success_by_task: Vec<(u64, usize, usize)>,
    /// The run was stopped (SIGINT, SIGTERM) before every seed was done.
    pub interrupted: bool,
    /// Environment steps of this run's episodes per second of wall time from the start barrier.
    pub steps_per_s: f64,
    /// Round trip percentiles, microseconds: request sent to answer read by the actor.
    pub latency_us: Percentiles,
    /// Request sent to answer sent by the server.
    pub answer_latency_us: Percentiles,
    /// One batch's forward passes in the server, wall time.
    pub batch_compute_us: Percentiles,
    /// The same batches' CPU time on their serve loop's thread: a wall time well above it means
    /// the loop lost its core mid-batch, not that the batch computed slowly.
    pub batch_cpu_us: Percentiles,
    /// p99 of the round trip and of the answer latency over the median batch compute time.
    pub p99_over_median_batch: TailRatios,
    /// How many batches the answers waited for.
    pub batches_waited: BatchesWaited,
    /// Environment step percentiles, microseconds.
    pub env_step_us: Percentiles,
    /// Actor processes.
    pub actors: usize,
    /// Environments each actor process steps.
    pub envs_per_actor: usize,
    /// `[batch size, batches]`.
    pub batch_sizes: Vec<(usize, u64)>,
    /// Requests answered by each of the server's serve loops (`farm.serve_loops`).
    pub requests_by_loop: Vec<u64>,
    /// Per process: CPU seconds and peak RSS (of each one's last incarnation).
    pub processes: Vec<ProcessUsage>,
    /// Share of the farm's CPUs' time that its own processes left unused while it ran.
    pub cores_idle_share: f64,
    /// CPU microseconds per env step after start-up.
    pub cpu_us_per_step: CpuPerStep,
    /// Where the actors' time per env step went.
    pub actor_us_per_step: ActorTimePerStep,
    /// The server's forward passes per env step, microseconds: the compute its CPU per step
    /// (`cpu_us_per_step.server`) is to be set beside.
    pub server_compute_us_per_step: f64,
    /// Share of the rollouts' wall time the server spent in forward passes: near 1, the server
    /// is what limits throughput; well below, the actors are.
    pub server_compute_share: f64,
    /// Wall time of the rollouts from the start barrier, seconds (start-up excluded).
    pub wall_s: f64,
    /// The server's CPUs (`all`: not pinned).
    pub server_cpus: String,
    /// The actors' CPUs.
    pub actor_cpus: String,
    /// Every CPU already served another farm, so this farm's server shared one.
    pub cpus_contended: bool,
    /// Restarts of the server and of actors.
    pub restarts: Restarts,
    /// What was restarted, and why.
    pub incidents: Vec<String>,
    /// Answers the server could not deliver (their actor had died).
    pub undelivered: u64,
    /// Requests the server refused.
    pub refused: u64,
    /// Checkpoints swapped in while the farm ran (`farm.hot_swap`).
    pub swaps: Vec<Swap>,
    /// Checkpoints the server could not load or would not serve, with why.
    pub swap_errors: Vec<String>,
    /// Each swap's latency, asked for to first answer.
    pub swap_latency: Vec<SwapLatency>,
    /// Farm settings used.
    pub farm: FarmConfig,
    /// The machine it ran on.
    pub machine: procs::Machine,
    /// What `farm.precision` resolved to there, and why.
    pub precision: control::PrecisionDecision,
}

fn mean_std(xs: &[f64]) -> (Option<f64>, Option<f64>) {
    if xs.is_empty() {
        return (None, None);
    }
    let mean = xs.iter().sum::<f64>() / xs.len() as f64;
    let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / xs.len() as f64;
    (Some(mean), Some(var.sqrt()))
}

/// The scores of a run's completed episodes `ok`.
struct Scores {
    mean: Option<f64>,
    std: Option<f64>,
    success_rate: Option<f64>,
    /// OGBench: (task, episodes, successes) for each of its tasks.
    by_task: Vec<(u64, usize, usize)>,
}

impl Scores {
    fn of(task: &str, ok: &[&EpisodeRecord]) -> Scores {
        let scores: Vec<f64> = ok.iter().filter_map(|e| e.score).collect();
        let (mean, std) = mean_std(&scores);
        let success_rate = (!ok.is_empty())
            .then(|| ok.iter().filter(|e| e.success).count() as f64 / ok.len() as f64);
        let ogbench =
            tasks::TaskSpec::by_name(task).is_some_and(|t| t.family == tasks::Family::OgbenchMaze);
        let mut by_task: std::collections::BTreeMap<u64, (usize, usize)> = Default::default();
        for e in ok.iter().filter(|_| ogbench) {
            let (episodes, successes) = by_task.entry(tasks::ogbench_task(e.seed)).or_default();
            *episodes += 1;
            *successes += e.success as usize;
        }
        Scores {
            mean,
            std,
            success_rate,
            by_task: by_task
                .into_iter()
                .map(|(id, (n, ok))| (id, n, ok))
                .collect(),
        }
    }
}

/// What the children measured: their histograms, added up, and each process's cost.
struct Measured {
    round_trip: Histogram<u64>,
    answer: Histogram<u64>,
    env_step: Histogram<u64>,
    batch: Histogram<u64>,
    batch_cpu: Histogram<u64>,
    processes: Vec<ProcessUsage>,
}

impl Measured {
    fn of(outcome: &FarmOutcome) -> Measured {
        let mut m = Measured {
            round_trip: histogram::histogram(),
            answer: histogram::histogram(),
            env_step: histogram::histogram(),
            batch: histogram::histogram(),
            batch_cpu: histogram::histogram(),
            processes: vec![],
        };
        if let Some(s) = &outcome.server {
            histogram::add_pairs(&mut m.batch, &s.batch_compute_ns);
            histogram::add_pairs(&mut m.batch_cpu, &s.batch_cpu_ns);
            m.processes.push(ProcessUsage {
                process: "server".into(),
                cpu_s: s.cpu_s,
                work_cpu_s: s.work_cpu_s,
                max_rss_kb: s.max_rss_kb,
                libtorch_mapped: None,
            });
        }
        for a in &outcome.actors {
            histogram::add_pairs(&mut m.round_trip, &a.round_trip_ns);
            histogram::add_pairs(&mut m.answer, &a.answer_ns);
            histogram::add_pairs(&mut m.env_step, &a.env_step_ns);
            m.processes.push(ProcessUsage {
                process: format!("actor {}", a.actor),
                cpu_s: a.cpu_s,
                work_cpu_s: a.work_cpu_s,
                max_rss_kb: a.max_rss_kb,
                libtorch_mapped: Some(a.libtorch_mapped),
            });
        }
        m
    }
}

impl Summary {
    /// The summary of `all` episodes (resumed ones included), with this run's measurements
    /// from `this_run` and `outcome`.
    pub fn new(
        task: &str,
        all: &[EpisodeRecord],
        this_run: &[EpisodeRecord],
        outcome: &FarmOutcome,
        farm: &FarmConfig,
    ) -> (Summary, Histogram<u64>) {
        let ok: Vec<&EpisodeRecord> = all.iter().filter(|e| e.is_ok()).collect();
        let scores = Scores::of(task, &ok);
        let steps: u64 = this_run.iter().map(|e| e.length as u64).sum();
        let Measured {
            round_trip,
            answer,
            env_step,
            batch,
            batch_cpu,
            processes,
        } = Measured::of(outcome);
        let per_step = |cpu_s: f64| cpu_s * 1e6 / steps.max(1) as f64;
        let server_cpu = outcome.server.as_ref().map_or(0.0, |s| s.work_cpu_s);
        let actors_cpu: f64 = outcome.actors.iter().map(|a| a.work_cpu_s).sum();
        let wall = outcome.wall_s.max(1e-9);
        let median_batch = if batch.is_empty() {
            f64::NAN
        } else {
            batch.value_at_quantile(0.5) as f64
        };
        let q99 = |h: &Histogram<u64>| {
            if h.is_empty() {
                f64::NAN
            } else {
                h.value_at_quantile(0.99) as f64
            }
        };
        let summary = Summary {
            task: task.to_string(),
            episodes: all.len(),
            failed: all.len() - ok.len(),
            failures: all
                .iter()
                .filter_map(|e| {
                    e.error
                        .as_ref()
                        .map(|why| format!("seed {}: {why}", e.seed))
                })
                .collect(),
            score_mean: scores.mean,
            score_std: scores.std,
            success_rate: scores.success_rate,
            success_by_task: scores.by_task,
            interrupted: outcome.interrupted,
            steps_per_s: steps as f64 / wall,
            latency_us: Percentiles::of(&round_trip),
            answer_latency_us: Percentiles::of(&answer),
            batch_compute_us: Percentiles::of(&batch),
            batch_cpu_us: Percentiles::of(&batch_cpu),
            p99_over_median_batch: TailRatios {
                round_trip: q99(&round_trip) / median_batch,
                answer: q99(&answer) / median_batch,
            },
            batches_waited: BatchesWaited::of(
                outcome
                    .server
                    .as_ref()
                    .map_or(&[][..], |s| s.batches_waited.as_slice()),
                // The largest loop's slots: actor a goes to loop a mod n.
                farm.actors.div_ceil(outcome.serve_loops.max(1)) * farm.envs_per_actor,
                farm.max_batch,
            ),
            env_step_us: Percentiles::of(&env_step),
            actors: farm.actors,
            envs_per_actor: farm.envs_per_actor,
            batch_sizes: outcome
                .server
                .as_ref()
                .map(|s| s.batch_sizes.clone())
                .unwrap_or_default(),
            requests_by_loop: outcome
                .server
                .as_ref()
                .map(|s| s.requests_by_loop.clone())
                .unwrap_or_default(),
            processes,
            cores_idle_share: (1.0
                - (server_cpu + actors_cpu) / (wall * outcome.allowed_cpus.max(1) as f64))
                .clamp(0.0, 1.0),
            actor_us_per_step: ActorTimePerStep::of(&outcome.actors),
            server_compute_us_per_step: outcome
                .server
                .as_ref()
                .map_or(0.0, |s| s.compute_us as f64)
                / steps.max(1) as f64,
            cpu_us_per_step: CpuPerStep {
                server: per_step(server_cpu),
                actors: per_step(actors_cpu),
            },
            server_compute_share: outcome
                .server
                .as_ref()
                .map_or(0.0, |s| s.compute_us as f64 * 1e-6 / wall),
            wall_s: outcome.wall_s,
            server_cpus: outcome.server_cpus.clone(),
            actor_cpus: outcome.actor_cpus.clone(),
            cpus_contended: outcome.cpus_contended,
            restarts: outcome.restarts.clone(),
            incidents: outcome.incidents.clone(),
            undelivered: outcome.server.as_ref().map_or(0, |s| s.undelivered),
            refused: outcome.server.as_ref().map_or(0, |s| s.errors),
            swaps: outcome
                .server
                .as_ref()
                .map(|s| s.swaps.clone())
                .unwrap_or_default(),
            swap_errors: outcome
                .server
                .as_ref()
                .map(|s| s.swap_errors.clone())
                .unwrap_or_default(),
            swap_latency: SwapLatency::of(
                outcome.server.as_ref().map_or(&[][..], |s| &s.swaps),
                &outcome.published,
            ),
            farm: farm.clone(),
            machine: outcome.machine.clone(),
            precision: outcome.precision.clone(),
        };
        (summary, round_trip)
    }

    /// The table printed after a farm run.
    pub fn text(&self, dir: &Path) -> String {
        let opt =
            |v: Option<f64>, scale: f64| v.map_or("-".into(), |x| format!("{:.1}", x * scale));
        let ratio = |r: f64| {
            if r.is_finite() {
                format!("{r:.1}x")
            } else {
                "-".into()
            }
        };
        let (l, a, b) = (
            &self.latency_us,
            &self.answer_latency_us,
            &self.batch_compute_us,
        );
        let mut t = format!(
            "eval                 {} ({} episodes, {} actors x {} envs, waypoints {})\n",
            dir.display(),
            self.episodes,
            self.actors,
            self.envs_per_actor,
            self.farm.waypoints
        );
        t += &format!("machine              {}\n", self.machine.describe());
        t += &format!("server precision     {}\n", self.precision);
        t += &format!("batch shape          {}\n", self.farm.batch_shape);
        if self.interrupted {
            t += "interrupted          before every episode was done (wt eval --resume finishes them)\n";
        }
        t += &format!(
            "score                {} ± {}\n",
            opt(self.score_mean, 1.0),
            opt(self.score_std, 1.0)
        );
        t += &format!("success rate         {}%\n", opt(self.success_rate, 100.0));
        if !self.success_by_task.is_empty() {
            let tasks: Vec<String> = self
                .success_by_task
                .iter()
                .map(|&(id, n, ok)| format!("task{id} {:.0}% of {n}", 100.0 * ok as f64 / n as f64))
                .collect();
            t += &format!("success by task      {}\n", tasks.join(", "));
        }
        if self.failed > 0 {
            t += &format!(
                "failed episodes      {} (left out of the scores; reasons in summary.json)\n",
                self.failed
            );
        }
        if self.restarts.server + self.restarts.actors > 0 {
            t += &format!(
                "restarts             server {}, actors {}\n",
                self.restarts.server, self.restarts.actors
            );
        }
        t += &format!("env steps/s          {:.0}\n", self.steps_per_s);
        t += &format!(
            "round trip (us)      p50 {:.1}  p90 {:.1}  p99 {:.1}  p99.9 {:.1}  max {:.1}\n",
            l.p50, l.p90, l.p99, l.p999, l.max
        );
        t += &format!(
            "answered (us)        p50 {:.1}  p99 {:.1}  (request sent to answer sent)\n",
            a.p50, a.p99
        );
        t += &format!(
            "batch compute (us)   p50 {:.0}  p99 {:.0}  (p99 / median batch: round trip {}, answered {})\n",
            b.p50,
            b.p99,
            ratio(self.p99_over_median_batch.round_trip),
            ratio(self.p99_over_median_batch.answer)
        );
        t += &format!(
            "batch CPU (us)       p50 {:.0}  p99 {:.0}  (the serve loop's thread; below the wall time above where it lost its core)\n",
            self.batch_cpu_us.p50, self.batch_cpu_us.p99
        );
        let w = &self.batches_waited;
        let upto = w.counts.len().min(w.max + 1);
        t += &format!(
            "batches waited       {} (answers by batches ahead of their own; {:.1}% waited more than one; max {} of at most {})\n",
            w.counts[..upto]
                .iter()
                .enumerate()
                .map(|(n, c)| format!("{n}:{c}"))
                .collect::<Vec<_>>()
                .join(" "),
            100.0 * w.over_one_share,
            w.max,
            w.bound
        );
        t += &format!("env step (us)        p50 {:.1}\n", self.env_step_us.p50);
        t +=
            &format!(
            "cores idle           {:.1}% of this farm's CPUs (server on CPUs {}{}, actors on {})\n",
            100.0 * self.cores_idle_share,
            self.server_cpus,
            if self.cpus_contended { ", shared with another farm" } else { "" },
            self.actor_cpus
        );
        t += &format!(
            "cpu per env step     server {:.0} us ({:.0} of them forward passes), actors {:.0} us (server computing {:.0}% of the time)\n",
            self.cpu_us_per_step.server,
            self.server_compute_us_per_step,
            self.cpu_us_per_step.actors,
            100.0 * self.server_compute_share
        );
        let a = &self.actor_us_per_step;
        t += &format!(
            "actor per env step   {} {:.0} us ({:.0} of it on CPU), conversions {:.0}, layout {:.0}, resets {:.0}, iceoryx2 {:.0}, blocked {:.0}\n",
            match self.farm.env_backend {
                EnvBackend::Gymnasium => "env.step",
                EnvBackend::Mujoco => "mj_step",
            },
            a.python_step, a.python_step_cpu, a.convert, a.layout, a.reset, a.ipc, a.blocked
        );
        t += &format!(
            "batch sizes          {}\n",
            self.batch_sizes
                .iter()
                .map(|(n, c)| format!("{n}:{c}"))
                .collect::<Vec<_>>()
                .join(" ")
        );
        for w in &self.swaps {
            t += &format!(
                "hot swap             step {} after {:.1} s",
                w.step, w.after_s
            );
            if let Some(l) = self.swap_latency.iter().find(|l| l.step == w.step) {
                t += &format!(" (asked for to first answer {:.1} ms: waited {:.1}, load {:.1}, first batch {:.1})", l.total_ms, l.waited_ms, l.load_ms, l.first_answer_ms);
            }
            t += "\n";
        }
        for e in &self.swap_errors {
            t += &format!("hot swap refused     {e}\n");
        }
        for p in &self.processes {
            t += &format!(
                "{:<20} cpu {:.2} s ({:.2} s after start-up), peak RSS {:.0} MB\n",
                p.process,
                p.cpu_s,
                p.work_cpu_s,
                p.max_rss_kb as f64 / 1024.0
            );
        }
        t
    }
}

/// HdrHistogram's percentile-distribution text (values in microseconds).
pub fn hgrm(h: &Histogram<u64>) -> String {
    let mut s = format!(
        "{:>12} {:>14} {:>10} {:>14}\n\n",
        "Value", "Percentile", "TotalCount", "1/(1-Percentile)"
    );
    for v in h.iter_quantiles(1) {
        let q = v.quantile_iterated_to();
        let inv = if q < 1.0 {
            format!("{:.2}", 1.0 / (1.0 - q))
        } else {
            "inf".into()
        };
        s += &format!(
            "{:>12.3} {:>14.12} {:>10} {:>14}\n",
            v.value_iterated_to() as f64 / 1000.0,
            q,
            h.count_between(0, v.value_iterated_to()),
            inv
        );
    }
    s += &format!(
        "#[Mean = {:.3}, StdDeviation = {:.3}]\n#[Max = {:.3}, Total count = {}]\n",
        h.mean() / 1000.0,
        h.stdev() / 1000.0,
        h.max() as f64 / 1000.0,
        h.len()
    );
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn record(seed: u64, score: Option<f64>, success: bool, error: Option<&str>) -> EpisodeRecord {
        EpisodeRecord {
            actor: 0,
            slot: 0,
            seed,
            ret: score,
            score,
            success,
            length: 10,
            model_version: 1,
            error: error.map(String::from),
            trace: None,
        }
    }

    #[test]
    fn the_batches_waited_bound_follows_from_fifo_batching() {
        // 64 slots in batches of 32: one in progress, and at most 62 others ahead, one batch.
        let w = BatchesWaited::of(&[5, 80, 15, 0, 0], 64, 32);
        assert_eq!((w.max, w.bound, w.within_bound), (2, 2, true));
        assert!((w.over_one_share - 0.15).abs() < 1e-12);
        // Batches that hold every slot: the one in progress only.
        let w = BatchesWaited::of(&[5, 80, 15], 64, 64);
        assert_eq!((w.bound, w.within_bound), (1, false));
        // One slot never finds a batch in progress; no answers, nothing waited.
        assert_eq!(BatchesWaited::of(&[3], 1, 8).bound, 0);
        let none = BatchesWaited::of(&[], 8, 2);
        assert_eq!(
            (none.max, none.over_one_share, none.within_bound),
            (0, 0.0, true)
        );
    }

    #[test]
    fn failed_episodes_are_counted_apart_and_left_out_of_the_scores() {
        let all = [
            record(1, Some(10.0), true, None),
            record(2, Some(30.0), false, None),
            record(3, None, false, Some("NaN")),
        ];
        let outcome = FarmOutcome {
            interrupted: false,
            wall_s: 2.0,
            published: vec![],
            server: None,
            actors: vec![],
            restarts: Restarts::default(),
            incidents: vec![],
            server_cpus: "all".into(),
            actor_cpus: "all".into(),
            allowed_cpus: 2,
            serve_loops: 1,
            cpus_contended: false,
            machine: procs::Machine::detect(),
            precision: control::PrecisionChoice::Fp32.resolve(&procs::Machine::detect(), false),
        };
        let farm = crate::config::tests::embedded();
        let (s, _) = Summary::new("hopper", &all, &all[1..], &outcome, &farm);
        assert_eq!((s.episodes, s.failed), (3, 1));
        assert_eq!(
            (s.score_mean, s.score_std, s.success_rate),
            (Some(20.0), Some(10.0), Some(0.5))
        );
        assert_eq!(s.failures, ["seed 3: NaN"]);
        assert_eq!(s.steps_per_s, 10.0, "this run's 20 steps over 2 s");
        let (none, _) = Summary::new("hopper", &all[2..], &[], &outcome, &farm);
        assert_eq!(
            (none.score_mean, none.success_rate),
            (None, None),
            "no completed episode, no score"
        );
    }

    #[test]
    fn a_swap_latency_splits_at_the_stamps_and_takes_the_last_ask_before_the_load() {
        let swap = |dir: &str, asked_ns, swapped_ns, first_answer_ns| Swap {
            step: 6,
            dir: dir.into(),
            after_s: 0.0,
            asked_ns,
            swapped_ns,
            first_answer_ns,
        };
        let published = [
            ("a".to_string(), 1_000_000),
            ("a".to_string(), 3_000_000),
            ("a".to_string(), 90_000_000),
            ("b".to_string(), 4_000_000),
        ];
        let l = SwapLatency::of(
            &[
                swap("a", 5_000_000, 25_000_000, 30_000_000),
                swap("b", 6_000_000, 7_000_000, 0),
            ],
            &published,
        );
        assert_eq!(
            l,
            [SwapLatency {
                step: 6,
                total_ms: 27.0,
                waited_ms: 2.0,
                load_ms: 20.0,
                first_answer_ms: 5.0
            }],
            "b never answered"
        );
    }
}
