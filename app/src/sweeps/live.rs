//! A cell evaluated while it trains (`farm.hot_swap` with `eval_every`): the trainer runs on a
//! thread of its own and hands over each checkpoint as it is saved; one farm, started at the
//! first, evaluates every checkpoint in a round of its own while training goes on, and the
//! episodes stream into `eval-<step>/` and the database as they end.
//!
//! Timings: `train_s` is the trainer's wall time (slowed by the farm beside it, which is what
//! the sweep measures), `eval_s` the rounds' wall times (they overlap the training), and the
//! overhead is what is left of the cell's wall time after the training and the rounds that ran
//! after it.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use crossbeam_channel::{select, tick, unbounded, Receiver};
use farm::{Binaries, Checkpoints, EpisodeLog, Farm, FarmConfig, FarmEvent, FarmHandle, Round};
use sweep::Cell;

use super::cell::{checkpoint_steps, finish_cell, remove_tree, training_state, Training};
use super::collect::{record_eval, tensorboard_eval, train_metrics};
use super::{cell_dir, tensorboard_dir, Sink};

/// Trains and evaluates the live cell `cell` of the sweep in `dir`.
pub(super) fn run(
    dir: &Path,
    cell: &Cell,
    sink: &Sink,
    started: Instant,
    resolved: crate::Resolved,
    farm_cfg: FarmConfig,
) -> Result<()> {
    let cdir = cell_dir(dir, &cell.id);
    let run_dir = cdir.join("run");
    procs::signals::install();
    let (trainer, saved) = Trainer::start(dir, cell, &run_dir, resolved)?;
    let mut rounds = Rounds::new(&cdir, farm_cfg)?;
    let (never, no_checkpoint) = (crossbeam_channel::never(), crossbeam_channel::never());
    let ticker = tick(Duration::from_millis(200));
    let (mut saved, mut training_done) = (Some(saved), None::<Instant>);
    loop {
        if procs::signals::interrupted() {
            // The trainer stops at the signal too: its resume point is on disk once it returns.
            let _ = trainer.wall_s();
            return Err(rounds.interrupted().into());
        }
        let events = rounds.handle.as_ref().map_or(&never, |h| h.events());
        select! {
            recv(saved.as_ref().unwrap_or(&no_checkpoint)) -> c => match c {
                Ok((step, ckpt)) => rounds.checkpoint(step, &ckpt)?,
                Err(_) => {
                    saved = None;
                    training_done = Some(Instant::now());
                    match &rounds.handle {
                        Some(h) => h.close(),
                        None => break,
                    }
                }
            },
            recv(events) -> ev => match ev {
                Ok(event) => rounds.event(event, sink, &cell.id)?,
                // The farm ended.
                Err(_) => break,
            },
            recv(ticker) -> _ => {}
        }
    }
    let train_s = trainer.wall_s()?;
    let after_training = training_done.map_or(0.0, |t| t.elapsed().as_secs_f64());
    let (steps, eval_s, sha) = rounds.finish()?;
    if let Sink::Db(db) = sink {
        db.add_train_metrics(&cell.id, &train_metrics(&run_dir.join("train.jsonl"))?)?;
        for (step, s) in &steps {
            record_eval(db, &cell.id, *step, &s.eval_dir)?;
            tensorboard_eval(&tensorboard_dir(dir, cell), *step, &s.eval_dir)?;
        }
    }
    let overhead_s = (started.elapsed().as_secs_f64() - train_s - after_training).max(0.0);
    finish_cell(dir, &cell.id, sink, train_s, eval_s, overhead_s, sha)
}

/// The cell's training: done before (its wall seconds), or running on its own thread.
enum Trainer {
    Finished(f64),
    Running(JoinHandle<Result<(PathBuf, learner::TrainSummary)>>),
}

impl Trainer {
    /// The training of the cell, and the checkpoints it saves as they are saved: a finished
    /// training's all at once; an interrupted one's so far first, then the rest as it goes on
    /// from its resume point (or starts again, with the same seed and weights), so that the
    /// evaluations already on disk stand.
    fn start(
        dir: &Path,
        cell: &Cell,
        run_dir: &Path,
        resolved: crate::Resolved,
    ) -> Result<(Trainer, Receiver<(u64, PathBuf)>)> {
        let (saved_tx, saved) = unbounded::<(u64, PathBuf)>();
        let state = training_state(run_dir)?;
        if state != Training::Fresh {
            let mut steps = checkpoint_steps(run_dir)?;
            steps.sort();
            for s in steps {
                let _ = saved_tx.send(s);
            }
        }
        if let Training::Finished(wall_s) = state {
            return Ok((Trainer::Finished(wall_s), saved));
        }
        let out = run_dir.to_path_buf();
        let tensorboard = tensorboard_dir(dir, cell);
        let resume = state == Training::Resumable;
        if !resume {
            remove_tree(&tensorboard)?;
        }
        let thread = std::thread::Builder::new()
            .name("trainer".into())
            .spawn(move || {
                let mut send = |step: usize, ckpt: &Path| {
                    let _ = saved_tx.send((step as u64, ckpt.to_path_buf()));
                };
                let opts = learner::TrainOptions {
                    tensorboard: Some(tensorboard),
                    on_checkpoint: Some(&mut send),
                    resume,
                    ..Default::default()
                };
                crate::train::train_run_with(&resolved, Some(&out), opts)
            })?;
        Ok((Trainer::Running(thread), saved))
    }

    /// The training's wall seconds, once it has ended.
    fn wall_s(self) -> Result<f64> {
        match self {
            Trainer::Finished(s) => Ok(s),
            Trainer::Running(t) => Ok(t
                .join()
                .map_err(|_| anyhow::anyhow!("the trainer thread panicked"))??
                .1
                .wall_s),
        }
    }
}

/// One checkpoint's evaluation in a live cell.
struct LiveStep {
    eval_dir: PathBuf,
    log: EpisodeLog,
    /// Episodes in the log.
    episodes: usize,
}

/// The farm's rounds, one per checkpoint, and what they wrote.
struct Rounds {
    cdir: PathBuf,
    live_dir: PathBuf,
    farm_cfg: FarmConfig,
    handle: Option<FarmHandle>,
    steps: BTreeMap<u64, LiveStep>,
    /// The episodes this process ran, for the live farm's summary.
    this_run: Vec<control::EpisodeRecord>,
    /// The first error that stopped the farm or a round.
    problem: Option<anyhow::Error>,
    task: String,
    sha: String,
    eval_s: f64,
}

impl Rounds {
    fn new(cdir: &Path, farm_cfg: FarmConfig) -> Result<Rounds> {
        let live_dir = cdir.join("eval-live");
        std::fs::create_dir_all(&live_dir)
            .with_context(|| format!("creating {}", live_dir.display()))?;
        Ok(Rounds {
            cdir: cdir.to_path_buf(),
            live_dir,
            farm_cfg,
            handle: None,
            steps: BTreeMap::new(),
            this_run: vec![],
            problem: None,
            task: String::new(),
            sha: String::new(),
            eval_s: 0.0,
        })
    }

    /// A saved checkpoint: its episodes not on disk yet become a round (the first starts the farm).
    fn checkpoint(&mut self, step: u64, ckpt: &Path) -> Result<()> {
        let (mut plan, _, side) = crate::eval::plan(ckpt, &self.farm_cfg)?;
        let eval_dir = self.cdir.join(format!("eval-{step}")).join("eval");
        let resume = eval_dir.join("farm.json").exists();
        let (log, done) = crate::eval::open_log(&eval_dir, &plan, &side, &self.farm_cfg, resume)?;
        plan.seeds.retain(|s| !done.iter().any(|r| r.seed == *s));
        (self.task, self.sha) = (plan.task.clone(), side.policy_sha256.clone());
        let seeds = std::mem::take(&mut plan.seeds);
        let episodes = done.len();
        self.steps.insert(
            step,
            LiveStep {
                eval_dir,
                log,
                episodes,
            },
        );
        if seeds.is_empty() {
            return Ok(());
        }
        match &self.handle {
            Some(h) => h.publish(Round {
                step,
                checkpoint: plan.checkpoint.clone(),
                seeds,
            }),
            None => {
                plan.checkpoints = Checkpoints::Rounds;
                plan.seeds = seeds;
                let log = Some(self.live_dir.join("farm.log"));
                let binaries = Binaries::beside_current_exe()?;
                self.handle = Some(Farm::start(self.farm_cfg.clone(), plan, binaries, log)?);
            }
        }
        Ok(())
    }

    /// One of the farm's events: an episode into its round's log and the sink, a round's figures.
    fn event(&mut self, event: FarmEvent, sink: &Sink, cell: &str) -> Result<()> {
        match event {
            FarmEvent::Episode(r) => {
                let step = r.model_version;
                let written = self
                    .steps
                    .get_mut(&step)
                    .with_context(|| {
                        format!(
                            "an episode answered by model version {step}, which was not published"
                        )
                    })
                    .and_then(|s| {
                        s.log.append(&r)?;
                        s.episodes += 1;
                        Ok(())
                    })
                    .and_then(|()| sink.episode(cell, step, &r));
                match written {
                    Ok(()) => self.this_run.push(r),
                    Err(e) => {
                        // Results that cannot be written must not be run for nothing.
                        if let Some(h) = &self.handle {
                            h.stop();
                        }
                        self.problem.get_or_insert(e);
                    }
                }
            }
            FarmEvent::RoundDone {
                step,
                wall_s,
                env_steps,
            } => {
                self.eval_s += wall_s;
                if let Some(s) = self.steps.get(&step) {
                    let round = serde_json::json!({"step": step, "wall_s": wall_s, "env_steps": env_steps, "steps_per_s": env_steps as f64 / wall_s.max(1e-9)});
                    procs::write_atomic(
                        &s.eval_dir.join("round.json"),
                        serde_json::to_string_pretty(&round)?.as_bytes(),
                    )?;
                }
            }
            FarmEvent::SwapFailed { step, dir, error } => {
                self.problem.get_or_insert(anyhow::anyhow!(
                    "checkpoint {dir} (step {step}) was not evaluated: {error}"
                ));
            }
            FarmEvent::Restarted { who, reason } => eprintln!("farm: restarted {who}: {reason}"),
        }
        Ok(())
    }

    /// Stops the farm: what is on disk stays, and the next run of the sweep goes on from it.
    fn interrupted(&self) -> crate::Interrupted {
        if let Some(h) = &self.handle {
            h.stop();
        }
        crate::Interrupted {
            done: self.steps.values().map(|s| s.episodes).sum(),
            total: self.farm_cfg.episodes * self.steps.len().max(1),
            unit: "episodes",
            log: self.cdir.clone(),
            resume: super::cell::SWEEP_RESUME.into(),
        }
    }

    /// Waits for the farm, writes its summary, and returns the rounds, their seconds in all and
    /// the last checkpoint's policy hash; or the first problem.
    fn finish(self) -> Result<(BTreeMap<u64, LiveStep>, f64, String)> {
        if let Some(h) = self.handle {
            let outcome = h.wait()?;
            let (summary, round_trip) = farm::Summary::new(
                &self.task,
                &self.this_run,
                &self.this_run,
                &outcome,
                &self.farm_cfg,
            );
            let out = self.live_dir.join("eval");
            std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
            crate::eval::write_summary(&out, &summary, &round_trip)?;
        }
        if let Some(e) = self.problem {
            return Err(e);
        }
        Ok((self.steps, self.eval_s, self.sha))
    }
}
