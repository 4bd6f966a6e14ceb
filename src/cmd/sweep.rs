//! `wt sweep`: run a spec's cells (`run`), one cell (`cell`, what `run` starts for each, and
//! what a cluster task would run), and their state (`status`).
//!
//! A sweep directory holds `spec.toml` (the spec as last run), `results.sqlite`, and
//! `cells/<id>/` per cell: `run/` (its training run directory), `eval-<step>/` (the farm's
//! files per checkpoint evaluated) and `cell.log`. The files are the ground truth; the
//! database gets every episode as it ends and is reconciled with the files at the end of each
//! evaluation, so a `kill -9` at any moment loses nothing and a rerun of the same command
//! finishes what is missing: done cells are skipped, an interrupted training restarts cleanly
//! (same seed, same weights), and an interrupted evaluation runs only its missing episodes.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use sweep::db::EvalRow;
use sweep::{Cell, Db, Spec, Status};

use crate::config::ConfigArgs;

/// `wt sweep` subcommands.
#[derive(Debug, clap::Subcommand)]
pub enum SweepCommand {
    /// Runs every cell of SPEC that is not done yet.
    Run(RunArgs),
    /// Runs one cell of a sweep directory (what `run` starts for each cell).
    Cell(CellArgs),
    /// Lists the cells of a sweep directory: done, running, failed or pending, with timings.
    Status(StatusArgs),
    /// Reads every cell's files into results.sqlite (after a cluster ran the cells).
    Collect(StatusArgs),
}

/// `wt sweep run`.
#[derive(Debug, clap::Args)]
pub struct RunArgs {
    /// The sweep spec (TOML).
    pub spec: PathBuf,
    /// The sweep directory (default: runs/sweeps/<spec file stem>).
    #[arg(long)]
    pub dir: Option<PathBuf>,
    /// Cells run at once. With more than one, each cell's training gets max(1, CPUs / N)
    /// libtorch threads instead of runtime.threads (2 cells with 2 threads each on 2 cores run
    /// at a third of the speed of one: see the README).
    #[arg(long, default_value_t = 1)]
    pub jobs: usize,
    /// Run only share I of N (cells whose index is I modulo N), for other launchers: `0/4`.
    #[arg(long)]
    pub shard: Option<String>,
    /// Submit the unfinished cells to Slurm as one job array (one task per cell) instead of
    /// running them here; `wt sweep collect DIR` gathers the results once it is done.
    #[arg(long)]
    pub slurm: bool,
    /// Slurm partition (`sbatch --partition`).
    #[arg(long, requires = "slurm")]
    pub partition: Option<String>,
    /// Slurm time limit per task (`sbatch --time`, e.g. `02:00:00`).
    #[arg(long, requires = "slurm")]
    pub time: Option<String>,
    /// More `sbatch` options, e.g. `--sbatch-arg=--cpus-per-task=2` (repeatable).
    #[arg(long = "sbatch-arg", requires = "slurm", allow_hyphen_values = true)]
    pub sbatch_args: Vec<String>,
}

/// `wt sweep cell`.
#[derive(Debug, clap::Args)]
pub struct CellArgs {
    /// The sweep directory.
    pub dir: PathBuf,
    /// The cell's id (`wt sweep status` lists them).
    pub id: String,
    /// Write only the cell's own files, not results.sqlite: for cells on several machines over
    /// a shared filesystem, where SQLite's locking is not safe (`wt sweep collect` merges them).
    #[arg(long)]
    pub files_only: bool,
    /// libtorch threads for this cell's training (overrides runtime.threads): `run --jobs N`
    /// gives each cell its share of the CPUs.
    #[arg(long)]
    pub threads: Option<usize>,
}

/// `wt sweep status`.
#[derive(Debug, clap::Args)]
pub struct StatusArgs {
    /// The sweep directory.
    pub dir: PathBuf,
}

fn db_path(dir: &Path) -> PathBuf {
    dir.join("results.sqlite")
}

fn cell_dir(dir: &Path, id: &str) -> PathBuf {
    dir.join("cells").join(id)
}

/// `I/N` with I < N.
fn parse_shard(s: &str) -> Result<(usize, usize)> {
    let bad = || anyhow::anyhow!("--shard `{s}`: expected I/N with 0 <= I < N, e.g. 0/4");
    let (i, n) = s.split_once('/').ok_or_else(bad)?;
    let (i, n): (usize, usize) = (
        i.trim().parse().map_err(|_| bad())?,
        n.trim().parse().map_err(|_| bad())?,
    );
    if n == 0 || i >= n {
        return Err(bad());
    }
    Ok((i, n))
}

/// The spec as stored in the sweep directory: `base.config` made absolute, so that a cell
/// resolves it from anywhere.
fn stored_spec(spec_path: &Path) -> Result<Spec> {
    let mut spec = Spec::load(spec_path)?;
    if let Some(c) = &spec.base.config {
        let folder = spec_path.parent().unwrap_or(Path::new("."));
        let abs = folder.join(c);
        anyhow::ensure!(
            abs.exists(),
            "{}: base.config: {} does not exist",
            spec_path.display(),
            abs.display()
        );
        spec.base.config = Some(abs.canonicalize().unwrap_or(abs));
    }
    Ok(spec)
}

/// A cell's config: the base, its overrides.
fn resolve(spec: &Spec, cell: &Cell) -> Result<crate::config::Resolved> {
    ConfigArgs {
        config: spec.base.config.clone(),
        preset: spec.base.preset.clone(),
        overrides: cell.overrides(spec),
    }
    .resolve()
}

/// What the database records as a cell's config: the resolved table, or, for a config that does
/// not resolve (the cell will fail with the error when it runs), the overrides it was made of.
fn config_text(spec: &Spec, cell: &Cell) -> String {
    resolve(spec, cell)
        .ok()
        .and_then(|r| toml::to_string(&r.layers.table).ok())
        .unwrap_or_else(|| cell.overrides(spec).join("\n"))
}

/// Runs `wt sweep run`.
pub fn run(args: RunArgs) -> Result<()> {
    anyhow::ensure!(args.jobs >= 1, "--jobs must be at least 1");
    let shard = args.shard.as_deref().map(parse_shard).transpose()?;
    let spec = stored_spec(&args.spec)?;
    let dir = args.dir.clone().unwrap_or_else(|| {
        PathBuf::from("runs/sweeps").join(args.spec.file_stem().unwrap_or_default())
    });
    std::fs::create_dir_all(dir.join("cells"))
        .with_context(|| format!("creating {}", dir.display()))?;
    let text = toml::to_string(&spec).context("serialising the spec")?;
    procs::write_atomic(&dir.join("spec.toml"), text.as_bytes())?;
    let db = Db::open(&db_path(&dir))?;
    let cells = spec.cells();
    db.add_cells(&cells, |c| config_text(&spec, c))?;
    let state = db.cells()?;
    let todo: Vec<&Cell> = cells
        .iter()
        .filter(|c| shard.is_none_or(|(i, n)| c.index % n == i))
        .filter(|c| {
            state
                .iter()
                .find(|s| s.id == c.id)
                .is_none_or(|s| s.status != Status::Done)
        })
        // A cell a cluster finished is done even before `collect` has read it.
        .filter(|c| CellFile::read(&dir, &c.id).is_none_or(|f| f.status != "done"))
        .collect();
    if args.slurm {
        return submit(&dir, &todo, &args);
    }
    let done_before = cells.len() - todo.len();
    println!(
        "sweep                {} ({} cells: {} done, {} to run, {} at a time)",
        dir.display(),
        cells.len(),
        done_before,
        todo.len(),
        args.jobs
    );
    let bar = indicatif::ProgressBar::new(todo.len() as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{bar:30} {pos}/{len} cells  {elapsed} elapsed, ETA {eta}  {msg}",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let exe = std::env::current_exe().context("locating the wt binary")?;
    // Oversubscribed libtorch pools (OpenMP threads spin between ops) cost far more than the
    // parallelism gains: each cell gets its share of the CPUs.
    let threads = (args.jobs > 1).then(|| (procs::CpuSet::allowed().len() / args.jobs).max(1));
    if let Some(t) = threads {
        println!(
            "threads              {t} libtorch thread(s) per cell ({} CPUs, {} cells at a time)",
            procs::CpuSet::allowed().len(),
            args.jobs
        );
    }
    let mut queue = todo.into_iter();
    let mut running: Vec<(Child, &Cell)> = vec![];
    let mut failed = vec![];
    let sweep_started = Instant::now();
    farm::signals::install();
    loop {
        while running.len() < args.jobs && !farm::signals::interrupted() {
            let Some(cell) = queue.next() else { break };
            running.push((start_cell(&exe, &dir, cell, threads)?, cell));
            bar.set_message(cell.label());
        }
        if running.is_empty() {
            break;
        }
        // Children run for minutes: a poll a quarter second costs nothing and needs no thread.
        std::thread::sleep(Duration::from_millis(250));
        let mut i = 0;
        while i < running.len() {
            if let Some(status) = running[i].0.try_wait()? {
                let (_, cell) = running.remove(i);
                let outcome = if status.success() { "done" } else { "failed" };
                // A line per cell as well as the bar, which a log file (no terminal) does not show.
                // Read the bar before `suspend`: it holds the bar's lock while the closure runs.
                let line = format!(
                    "cell {} {outcome} ({}), {} of {} after {:.0} s",
                    cell.id,
                    cell.label(),
                    bar.position() + 1,
                    bar.length().unwrap_or(0),
                    sweep_started.elapsed().as_secs_f64()
                );
                bar.suspend(|| eprintln!("{line}"));
                if !status.success() {
                    failed.push(cell);
                }
                bar.inc(1);
            } else {
                i += 1;
            }
        }
        if farm::signals::interrupted() {
            for (c, _) in &running {
                // SAFETY: kill on our own child's pid, not yet reaped.
                unsafe { libc::kill(c.id() as i32, libc::SIGTERM) };
            }
        }
    }
    bar.finish_and_clear();
    print!("{}", status_text(&dir, &db)?);
    if farm::signals::interrupted() {
        bail!(super::eval::Interrupted {
            done: db
                .cells()?
                .iter()
                .filter(|c| c.status == Status::Done)
                .count(),
            total: cells.len(),
            unit: "cells",
            log: db_path(&dir),
            resume: format!("`wt sweep run {}`", args.spec.display()),
        });
    }
    if !failed.is_empty() {
        bail!(
            "{} of {} cells failed: {} (their errors: wt sweep status {})",
            failed.len(),
            cells.len(),
            failed
                .iter()
                .map(|c| c.id.as_str())
                .collect::<Vec<_>>()
                .join(", "),
            dir.display()
        );
    }
    Ok(())
}

/// `wt sweep cell DIR ID`, its output into the cell's log; it dies with this process.
fn start_cell(exe: &Path, dir: &Path, cell: &Cell, threads: Option<usize>) -> Result<Child> {
    let cdir = cell_dir(dir, &cell.id);
    std::fs::create_dir_all(&cdir).with_context(|| format!("creating {}", cdir.display()))?;
    let log = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(cdir.join("cell.log"))
        .with_context(|| format!("opening {}", cdir.join("cell.log").display()))?;
    let parent = std::process::id() as libc::pid_t;
    let mut cmd = Command::new(exe);
    cmd.args(["sweep", "cell"]).arg(dir).arg(&cell.id);
    if let Some(t) = threads {
        cmd.args(["--threads", &t.to_string()]);
    }
    cmd.stdin(Stdio::null())
        .stdout(log.try_clone()?)
        .stderr(log);
    // SAFETY: only async-signal-safe calls between fork and exec.
    unsafe {
        use std::os::unix::process::CommandExt;
        cmd.pre_exec(move || procs::die_with_parent(parent));
    }
    cmd.spawn().context("starting wt sweep cell")
}

/// `sbatch --array` over `cells`: a list of their ids and a script that runs the task's one.
fn submit(dir: &Path, cells: &[&Cell], args: &RunArgs) -> Result<()> {
    if cells.is_empty() {
        println!(
            "nothing to submit: every cell is done (wt sweep collect {} reads them)",
            dir.display()
        );
        return Ok(());
    }
    let slurm = dir.join("slurm");
    std::fs::create_dir_all(&slurm).with_context(|| format!("creating {}", slurm.display()))?;
    let dir = dir.canonicalize()?;
    let stamp = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0);
    // Each submission its own list: a resubmission never changes what a running array reads.
    let list = dir
        .join("slurm")
        .join(format!("cells-{stamp}-{}.txt", std::process::id()));
    procs::write_atomic(
        &list,
        cells
            .iter()
            .map(|c| format!("{}\n", c.id))
            .collect::<String>()
            .as_bytes(),
    )?;
    let exe = std::env::current_exe().context("locating the wt binary")?;
    let script = format!(
        "#!/bin/bash\n# One cell of the sweep {dir} per array task (written by wt sweep run --slurm).\nset -euo pipefail\nid=$(sed -n \"$((SLURM_ARRAY_TASK_ID + 1))p\" {list})\nexec {exe} sweep cell {dir} \"$id\" --files-only\n",
        dir = dir.display(),
        list = list.display(),
        exe = exe.display()
    );
    let script_path = dir.join("slurm/array.sh");
    procs::write_atomic(&script_path, script.as_bytes())?;
    let mut cmd = Command::new("sbatch");
    cmd.arg("--parsable")
        .arg(format!("--array=0-{}", cells.len() - 1))
        .arg("--job-name=wt-sweep")
        .arg(format!("--output={}/slurm/%A_%a.out", dir.display()));
    cmd.args(args.partition.iter().map(|p| format!("--partition={p}")))
        .args(args.time.iter().map(|t| format!("--time={t}")))
        .args(&args.sbatch_args)
        .arg(&script_path);
    let o = cmd
        .output()
        .context("running sbatch (is Slurm installed and on PATH?)")?;
    anyhow::ensure!(
        o.status.success(),
        "sbatch failed: {}",
        String::from_utf8_lossy(&o.stderr).trim()
    );
    let job = String::from_utf8_lossy(&o.stdout).trim().to_string();
    println!(
        "submitted            job array {job}: {} cells, one task each (logs in {}/slurm/)",
        cells.len(),
        dir.display()
    );
    println!("when it is done      wt sweep collect {}", dir.display());
    Ok(())
}

/// A cell's own record of its state (`cells/<id>/cell.json`), written atomically whenever it
/// changes: what `collect` reads where the cells could not share the database.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
struct CellFile {
    status: String,
    error: Option<String>,
    train_s: Option<f64>,
    eval_s: Option<f64>,
    overhead_s: Option<f64>,
    checkpoint_sha256: Option<String>,
}

impl CellFile {
    fn read(dir: &Path, id: &str) -> Option<CellFile> {
        serde_json::from_str(&std::fs::read_to_string(cell_dir(dir, id).join("cell.json")).ok()?)
            .ok()
    }

    fn write(&self, dir: &Path, id: &str) -> Result<()> {
        let path = cell_dir(dir, id).join("cell.json");
        std::fs::create_dir_all(cell_dir(dir, id))?;
        procs::write_atomic(&path, serde_json::to_string_pretty(self)?.as_bytes())?;
        Ok(())
    }
}

/// Where a cell's results go: the database (and its own files), or its own files only.
enum Sink {
    Db(Db),
    Files,
}

impl Sink {
    fn episode(&self, cell: &str, step: u64, e: &control::EpisodeRecord) -> Result<()> {
        if let Sink::Db(db) = self {
            db.add_episode(cell, step, e)?;
        }
        Ok(())
    }
}

/// Runs `wt sweep cell`.
pub fn cell(args: CellArgs) -> Result<()> {
    let started = Instant::now();
    let spec = Spec::load(&args.dir.join("spec.toml"))?;
    let cell = spec
        .cells()
        .into_iter()
        .find(|c| c.id == args.id)
        .with_context(|| {
            format!(
                "{}: no cell `{}` in its spec.toml",
                args.dir.display(),
                args.id
            )
        })?;
    let sink = if args.files_only {
        Sink::Files
    } else {
        Sink::Db(Db::open(&db_path(&args.dir))?)
    };
    let done_in_db = matches!(&sink, Sink::Db(db) if db.status(&cell.id)? == Some(Status::Done));
    if done_in_db || CellFile::read(&args.dir, &cell.id).is_some_and(|f| f.status == "done") {
        println!("cell {} is done", cell.id);
        return Ok(());
    }
    if let Sink::Db(db) = &sink {
        db.start_cell(&cell.id)?;
    }
    CellFile {
        status: "running".into(),
        error: None,
        train_s: None,
        eval_s: None,
        overhead_s: None,
        checkpoint_sha256: None,
    }
    .write(&args.dir, &cell.id)?;
    anyhow::ensure!(args.threads != Some(0), "--threads must be at least 1");
    match run_cell(&args.dir, &spec, &cell, &sink, started, args.threads) {
        Ok(()) => Ok(()),
        Err(e) if e.downcast_ref::<super::eval::Interrupted>().is_some() => Err(e),
        Err(e) => {
            let error = format!("{e:#}");
            if let Sink::Db(db) = &sink {
                db.fail_cell(&cell.id, &error)?;
            }
            CellFile {
                status: "failed".into(),
                error: Some(error),
                train_s: None,
                eval_s: None,
                overhead_s: None,
                checkpoint_sha256: None,
            }
            .write(&args.dir, &cell.id)?;
            Err(e)
        }
    }
}

/// Trains and evaluates one cell. Its timings split the compute (the trainer's own wall time,
/// the farm's rollouts from its start barrier) from the sweep's overhead: everything else since
/// `started` (config, data load, farm start-up, database and file writes).
fn run_cell(
    dir: &Path,
    spec: &Spec,
    cell: &Cell,
    sink: &Sink,
    started: Instant,
    threads: Option<usize>,
) -> Result<()> {
    let cdir = cell_dir(dir, &cell.id);
    let mut resolved = resolve(spec, cell)?;
    if let Some(t) = threads {
        resolved.set_threads(t);
    }
    // Cells share the default dataset; the generator writes it atomically, so two cells that
    // make it at once waste a little time and nothing else.
    let (data, _) = super::data::ensure_dataset(&resolved)?;
    resolved.set_data_path(data.canonicalize().unwrap_or(data));
    let farm = super::eval::farm_config(&resolved, None, None)?;
    let run_dir = cdir.join("run");
    if farm.hot_swap && spec.sweep.eval_every > 0 {
        return run_cell_live(dir, cell, sink, started, resolved, farm);
    }
    let tensorboard = tensorboard_dir(dir, cell);
    let train_s = match training_state(&run_dir)? {
        Training::Finished(wall_s) => wall_s,
        state => {
            let resume = state == Training::Resumable;
            if !resume {
                // A training begun again starts its TensorBoard run again too.
                remove_tree(&tensorboard)?;
            }
            let opts = learner::TrainOptions {
                tensorboard: Some(tensorboard.clone()),
                resume,
                ..Default::default()
            };
            super::train::train_run_with(&resolved, Some(&run_dir), opts)?
                .1
                .wall_s
        }
    };
    if let Sink::Db(db) = sink {
        db.add_train_metrics(&cell.id, &train_metrics(&run_dir.join("train.jsonl"))?)?;
    }
    // The checkpoints to evaluate: every one saved (train.save_every = eval_every), the final included.
    let mut steps = checkpoint_steps(&run_dir)?;
    steps.sort();
    let mut eval_s = 0.0;
    let mut sha = String::new();
    for (step, ckpt) in &steps {
        let out = cdir.join(format!("eval-{step}"));
        let resume = out.join("eval/farm.json").exists();
        let id = cell.id.clone();
        let (eval_dir, summary) =
            super::eval::eval_with(ckpt, &farm, Some(&out), resume, &mut |e| {
                sink.episode(&id, *step, e)
            })?;
        eval_s += summary.wall_s;
        if summary.interrupted {
            return Err(super::eval::Interrupted {
                done: summary.episodes,
                total: farm.episodes,
                unit: "episodes",
                log: eval_dir.join("episodes.jsonl"),
                resume: "the sweep's next `wt sweep run`".into(),
            }
            .into());
        }
        if let Sink::Db(db) = sink {
            record_eval(db, &cell.id, *step, &eval_dir)?;
        }
        tensorboard_eval(&tensorboard, *step, &eval_dir)?;
        sha = learner::Checkpoint::read_sidecar(ckpt)?.1.policy_sha256;
    }
    let overhead_s = (started.elapsed().as_secs_f64() - train_s - eval_s).max(0.0);
    finish_cell(dir, &cell.id, sink, train_s, eval_s, overhead_s, sha)
}

fn finish_cell(
    dir: &Path,
    id: &str,
    sink: &Sink,
    train_s: f64,
    eval_s: f64,
    overhead_s: f64,
    sha: String,
) -> Result<()> {
    if let Sink::Db(db) = sink {
        db.finish_cell(id, train_s, eval_s, overhead_s, &sha)?;
    }
    CellFile {
        status: "done".into(),
        error: None,
        train_s: Some(train_s),
        eval_s: Some(eval_s),
        overhead_s: Some(overhead_s),
        checkpoint_sha256: Some(sha),
    }
    .write(dir, id)
}

/// One checkpoint's evaluation in a live cell.
struct LiveStep {
    eval_dir: PathBuf,
    log: farm::EpisodeLog,
    /// Episodes in the log.
    episodes: usize,
}

/// A cell evaluated during its training (`farm.hot_swap` with `eval_every`): the trainer runs on
/// a thread of its own and hands over each checkpoint as it is saved; one farm, started at the
/// first, evaluates every checkpoint in a round of its own while training goes on, and the
/// episodes stream into `eval-<step>/` and the database as they end.
///
/// Timings: `train_s` is the trainer's wall time (slowed by the farm beside it, which is what
/// the sweep measures), `eval_s` the rounds' wall times (they overlap the training), and the
/// overhead is what is left of the cell's wall time after the training and the rounds that
/// ran after it.
fn run_cell_live(
    dir: &Path,
    cell: &Cell,
    sink: &Sink,
    started: Instant,
    resolved: crate::config::Resolved,
    farm_cfg: farm::FarmConfig,
) -> Result<()> {
    use crossbeam_channel::{select, tick, unbounded};
    use farm::{Binaries, Checkpoints, Farm, FarmEvent, Round};
    let cdir = cell_dir(dir, &cell.id);
    let run_dir = cdir.join("run");
    let (saved_tx, saved) = unbounded::<(u64, PathBuf)>();
    // A finished training's checkpoints are all there to evaluate; an interrupted one goes on
    // from its resume point (or starts again, with the same seed and weights), its checkpoints
    // so far handed over first, so the evaluations already on disk stand.
    let state = training_state(&run_dir)?;
    if state != Training::Fresh {
        let mut steps = checkpoint_steps(&run_dir)?;
        steps.sort();
        for s in steps {
            let _ = saved_tx.send(s);
        }
    }
    let trained = match state {
        Training::Finished(s) => Some(s),
        _ => None,
    };
    let trainer = if trained.is_some() {
        drop(saved_tx);
        None
    } else {
        let out = run_dir.clone();
        let tensorboard = tensorboard_dir(dir, cell);
        let resume = state == Training::Resumable;
        if !resume {
            remove_tree(&tensorboard)?;
        }
        // Not scoped: an interrupted cell returns at once, and the trainer ends with the process.
        Some(
            std::thread::Builder::new()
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
                    super::train::train_run_with(&resolved, Some(&out), opts)
                })?,
        )
    };
    farm::signals::install();
    let live_dir = cdir.join("eval-live");
    std::fs::create_dir_all(&live_dir)
        .with_context(|| format!("creating {}", live_dir.display()))?;
    let mut handle: Option<farm::FarmHandle> = None;
    let mut steps: std::collections::BTreeMap<u64, LiveStep> = Default::default();
    let (mut this_run, mut problem, mut task, mut sha) =
        (vec![], None::<anyhow::Error>, String::new(), String::new());
    let (mut eval_s, mut training_done) = (0.0, None::<Instant>);
    let never = crossbeam_channel::never();
    let ticker = tick(Duration::from_millis(200));
    let mut saved = Some(saved);
    loop {
        if farm::signals::interrupted() {
            if let Some(h) = &handle {
                h.stop();
            }
            let done = steps.values().map(|s| s.episodes).sum();
            return Err(super::eval::Interrupted {
                done,
                total: farm_cfg.episodes * steps.len().max(1),
                unit: "episodes",
                log: cdir.clone(),
                resume: "the sweep's next `wt sweep run`".into(),
            }
            .into());
        }
        let events = handle.as_ref().map_or(&never, |h| h.events());
        select! {
            recv(saved.as_ref().unwrap_or(&crossbeam_channel::never())) -> c => match c {
                Ok((step, ckpt)) => {
                    let (mut plan, _, side) = super::eval::plan(&ckpt, &farm_cfg)?;
                    let eval_dir = cdir.join(format!("eval-{step}")).join("eval");
                    let (log, done) = super::eval::open_log(&eval_dir, &plan, &side, &farm_cfg, eval_dir.join("farm.json").exists())?;
                    plan.seeds.retain(|s| !done.iter().any(|r| r.seed == *s));
                    (task, sha) = (plan.task.clone(), side.policy_sha256.clone());
                    let seeds = std::mem::take(&mut plan.seeds);
                    steps.insert(step, LiveStep { eval_dir, log, episodes: done.len() });
                    if seeds.is_empty() {
                        continue;
                    }
                    match &handle {
                        Some(h) => h.publish(Round { step, checkpoint: plan.checkpoint.clone(), seeds }),
                        None => {
                            plan.checkpoints = Checkpoints::Rounds;
                            plan.seeds = seeds;
                            handle = Some(Farm::start(farm_cfg.clone(), plan, Binaries::beside_current_exe()?, Some(live_dir.join("farm.log")))?);
                        }
                    }
                }
                Err(_) => {
                    saved = None;
                    training_done = Some(Instant::now());
                    match &handle {
                        Some(h) => h.close(),
                        None => break,
                    }
                }
            },
            recv(events) -> ev => match ev {
                Ok(FarmEvent::Episode(r)) => {
                    let step = r.model_version;
                    let written = steps.get_mut(&step).with_context(|| format!("an episode answered by model version {step}, which was not published"))
                        .and_then(|s| {
                            s.log.append(&r)?;
                            s.episodes += 1;
                            Ok(())
                        })
                        .and_then(|()| sink.episode(&cell.id, step, &r));
                    match written {
                        Ok(()) => this_run.push(r),
                        Err(e) => {
                            // Results that cannot be written must not be run for nothing.
                            if let Some(h) = &handle {
                                h.stop();
                            }
                            problem.get_or_insert(e);
                        }
                    }
                }
                Ok(FarmEvent::RoundDone { step, wall_s, env_steps }) => {
                    eval_s += wall_s;
                    if let Some(s) = steps.get(&step) {
                        let round = serde_json::json!({"step": step, "wall_s": wall_s, "env_steps": env_steps, "steps_per_s": env_steps as f64 / wall_s.max(1e-9)});
                        procs::write_atomic(&s.eval_dir.join("round.json"), serde_json::to_string_pretty(&round)?.as_bytes())?;
                    }
                }
                Ok(FarmEvent::SwapFailed { step, dir, error }) => {
                    problem.get_or_insert(anyhow::anyhow!("checkpoint {dir} (step {step}) was not evaluated: {error}"));
                }
                Ok(FarmEvent::Restarted { who, reason }) => eprintln!("farm: restarted {who}: {reason}"),
                // The farm ended.
                Err(_) => break,
            },
            recv(ticker) -> _ => {}
        }
    }
    let train_s = match trainer {
        Some(t) => {
            t.join()
                .map_err(|_| anyhow::anyhow!("the trainer thread panicked"))??
                .1
                .wall_s
        }
        None => trained.unwrap_or(0.0),
    };
    let after_training = training_done.map_or(0.0, |t| t.elapsed().as_secs_f64());
    if let Some(h) = handle {
        let outcome = h.wait()?;
        let (summary, round_trip) =
            farm::Summary::new(&task, &this_run, &this_run, &outcome, &farm_cfg);
        let out = live_dir.join("eval");
        std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
        super::eval::write_summary(&out, &summary, &round_trip)?;
    }
    if let Some(e) = problem {
        return Err(e);
    }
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

/// A cell's training: finished (its summary exists), resumable (a resume point exists), or
/// fresh (an interrupted one without a resume point is removed, to run again cleanly: same seed,
/// same weights).
fn training_state(run_dir: &Path) -> Result<Training> {
    let summary_path = run_dir.join("train_summary.json");
    if summary_path.exists() {
        let s: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&summary_path)?)
                .with_context(|| format!("reading {}", summary_path.display()))?;
        return Ok(Training::Finished(s["wall_s"].as_f64().unwrap_or(0.0)));
    }
    if learner::resume::exists(run_dir) {
        return Ok(Training::Resumable);
    }
    if run_dir.exists() {
        std::fs::remove_dir_all(run_dir).with_context(|| {
            format!("removing the interrupted training in {}", run_dir.display())
        })?;
    }
    Ok(Training::Fresh)
}

/// Where a cell's training stands.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Training {
    /// Done: its wall seconds.
    Finished(f64),
    /// Interrupted after a resume point: it goes on from there.
    Resumable,
    /// Not begun, or interrupted before its first resume point (and removed).
    Fresh,
}

/// `(step, directory)` of every checkpoint a run saved.
fn checkpoint_steps(run_dir: &Path) -> Result<Vec<(u64, PathBuf)>> {
    Ok(std::fs::read_dir(run_dir.join("checkpoints"))
        .with_context(|| format!("listing {}", run_dir.join("checkpoints").display()))?
        .flatten()
        .filter_map(|e| {
            e.file_name()
                .to_string_lossy()
                .strip_prefix("step-")
                .and_then(|s| s.parse().ok())
                .map(|s: u64| (s, e.path()))
        })
        .collect())
}

/// An evaluation's files into the database: every episode on disk (also one whose streamed
/// insert a kill cut off, or that a cluster task wrote), and the farm's figures.
/// Removes `path` and what it holds; a path that is not there is fine.
fn remove_tree(path: &Path) -> Result<()> {
    match std::fs::remove_dir_all(path) {
        Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
            Err(e).with_context(|| format!("removing {}", path.display()))
        }
        _ => Ok(()),
    }
}

/// A cell's TensorBoard run: `<sweep>/tensorboard/<group> seed <seed>`, so that
/// `tensorboard --logdir <sweep>/tensorboard` names each run by what it is.
fn tensorboard_dir(dir: &Path, cell: &Cell) -> PathBuf {
    dir.join("tensorboard").join(cell.tensorboard_run())
}

/// An evaluation's success, score and throughput as TensorBoard scalars at its training step.
fn tensorboard_eval(run: &Path, step: u64, eval_dir: &Path) -> Result<()> {
    let log = eval_dir.join("episodes.jsonl");
    let episodes: Vec<control::EpisodeRecord> = std::fs::read_to_string(&log)
        .with_context(|| format!("reading {}", log.display()))?
        .lines()
        .filter_map(|l| serde_json::from_str(l).ok())
        .filter(|e: &control::EpisodeRecord| e.is_ok())
        .collect();
    let mut events = tb_events::EventWriter::create(run, &format!("eval-{step}"))?;
    if !episodes.is_empty() {
        let n = episodes.len() as f64;
        let success = episodes.iter().filter(|e| e.success).count() as f64 / n;
        events.scalar("eval/success_pct", step, 100.0 * success)?;
        let scores: Vec<f64> = episodes.iter().filter_map(|e| e.score).collect();
        if !scores.is_empty() {
            let mean = scores.iter().sum::<f64>() / scores.len() as f64;
            events.scalar("eval/score", step, mean)?;
        }
    }
    if let Some((steps_per_s, _, _)) = eval_figures(eval_dir)? {
        events.scalar("eval/env_steps_per_s", step, steps_per_s)?;
    }
    Ok(())
}

fn record_eval(db: &Db, cell: &str, step: u64, eval_dir: &Path) -> Result<()> {
    let log = eval_dir.join("episodes.jsonl");
    for line in std::fs::read_to_string(&log)
        .with_context(|| format!("reading {}", log.display()))?
        .lines()
    {
        db.add_episode(
            cell,
            step,
            &serde_json::from_str(line)
                .with_context(|| format!("{}: a bad line", log.display()))?,
        )?;
    }
    let (steps_per_s, rt_p50_us, rt_p99_us) = eval_figures(eval_dir)?.with_context(|| {
        format!(
            "{}: neither summary.json nor round.json",
            eval_dir.display()
        )
    })?;
    db.add_eval(&EvalRow {
        cell: cell.to_string(),
        step,
        steps_per_s,
        rt_p50_us,
        rt_p99_us,
    })?;
    Ok(())
}

/// An evaluation's throughput and round-trip p50 and p99: from its own `summary.json`, or, for
/// a round of a live cell, its `round.json` and the live farm's latencies (all rounds together).
/// None while the evaluation is not finished.
fn eval_figures(eval_dir: &Path) -> Result<Option<(f64, f64, f64)>> {
    let read = |p: &Path| -> Result<Option<serde_json::Value>> {
        if !p.exists() {
            return Ok(None);
        }
        Ok(Some(
            serde_json::from_str(&std::fs::read_to_string(p)?)
                .with_context(|| format!("reading {}", p.display()))?,
        ))
    };
    let num = |v: &serde_json::Value| v.as_f64().unwrap_or(f64::NAN);
    if let Some(s) = read(&eval_dir.join("summary.json"))? {
        return Ok(Some((
            num(&s["steps_per_s"]),
            num(&s["latency_us"]["p50"]),
            num(&s["latency_us"]["p99"]),
        )));
    }
    let Some(round) = read(&eval_dir.join("round.json"))? else {
        return Ok(None);
    };
    // <cell>/eval-<step>/eval -> <cell>/eval-live/eval/summary.json
    let live = eval_dir
        .parent()
        .and_then(Path::parent)
        .map(|c| c.join("eval-live/eval/summary.json"));
    let farm = match live {
        Some(p) => read(&p)?,
        None => None,
    };
    let rt = |q: &str| farm.as_ref().map_or(f64::NAN, |f| num(&f["latency_us"][q]));
    Ok(Some((num(&round["steps_per_s"]), rt("p50"), rt("p99"))))
}

/// Runs `wt sweep collect`: every cell's files into the database.
pub fn collect(args: StatusArgs) -> Result<()> {
    let spec = Spec::load(&args.dir.join("spec.toml"))?;
    let db = Db::open(&db_path(&args.dir))?;
    let cells = spec.cells();
    db.add_cells(&cells, |c| config_text(&spec, c))?;
    let mut read = 0;
    for c in &cells {
        let Some(file) = CellFile::read(&args.dir, &c.id) else {
            continue;
        };
        let cdir = cell_dir(&args.dir, &c.id);
        for e in std::fs::read_dir(&cdir)?.flatten() {
            let name = e.file_name().to_string_lossy().into_owned();
            if let Some(step) = name
                .strip_prefix("eval-")
                .and_then(|s| s.parse::<u64>().ok())
            {
                if eval_figures(&e.path().join("eval"))?.is_some() {
                    record_eval(&db, &c.id, step, &e.path().join("eval"))?;
                }
            }
        }
        let train_log = cdir.join("run/train.jsonl");
        if train_log.exists() {
            db.add_train_metrics(&c.id, &train_metrics(&train_log)?)?;
        }
        match file.status.as_str() {
            "done" => db.finish_cell(
                &c.id,
                file.train_s.unwrap_or(0.0),
                file.eval_s.unwrap_or(0.0),
                file.overhead_s.unwrap_or(0.0),
                file.checkpoint_sha256.as_deref().unwrap_or(""),
            )?,
            "failed" => db.fail_cell(&c.id, file.error.as_deref().unwrap_or("failed"))?,
            _ => db.start_cell(&c.id)?,
        }
        read += 1;
    }
    println!(
        "collected            {read} of {} cells into {}",
        cells.len(),
        db_path(&args.dir).display()
    );
    print!("{}", status_text(&args.dir, &db)?);
    Ok(())
}

/// `(model, step, key, value)` of every number in `train.jsonl`.
fn train_metrics(path: &Path) -> Result<Vec<(String, u64, String, f64)>> {
    let mut rows = vec![];
    for line in std::fs::read_to_string(path)
        .with_context(|| format!("reading {}", path.display()))?
        .lines()
    {
        let v: serde_json::Value = serde_json::from_str(line)
            .with_context(|| format!("{}: a line that is not JSON", path.display()))?;
        rows.extend(
            learner::train::log_metrics(&v)
                .into_iter()
                .map(|(model, step, key, x)| (model.to_string(), step, key.to_string(), x)),
        );
    }
    Ok(rows)
}

/// Where a running cell stands: its phase with the step out of the total, and the seconds it
/// has left (from its own speed so far, and the done cells' evaluation times).
struct CellProgress {
    phase: String,
    left_s: Option<f64>,
}

/// A running cell's progress, read from its files: the last lines of `run/train.jsonl` against
/// `run/run.resolved.toml`'s step counts, then the evaluations' episode logs.
fn cell_progress(dir: &Path, id: &str, mean_eval_s: Option<f64>) -> CellProgress {
    let run = cell_dir(dir, id).join("run");
    let config: Option<toml::Table> = std::fs::read_to_string(run.join("run.resolved.toml"))
        .ok()
        .and_then(|t| toml::from_str(&t).ok());
    let total = |section: &str, key: &str| {
        config
            .as_ref()
            .and_then(|c| c.get(section)?.get(key)?.as_integer())
            .map(|v| v.max(0) as f64)
    };
    let (waypoint_steps, policy_steps) = (total("waypoint", "steps"), total("train", "steps"));
    let has_waypoint = config.as_ref().is_some_and(|c| {
        c.get("policy")
            .and_then(|p| p.get("conditioning"))
            .and_then(|v| v.as_str())
            .is_some_and(|v| v == "waypoint_net")
    });
    let lines: Vec<serde_json::Value> = std::fs::read_to_string(run.join("train.jsonl"))
        .unwrap_or_default()
        .lines()
        .filter_map(|l| serde_json::from_str(l).ok())
        .collect();
    let last = |model: &str| {
        lines
            .iter()
            .rev()
            .find(|l| l["model"] == model && l["steps_per_s"].is_number())
            .map(|l| {
                (
                    l["step"].as_f64().unwrap_or(0.0),
                    l["steps_per_s"].as_f64().unwrap_or(0.0),
                )
            })
    };
    let left = |done: f64, total: Option<f64>, per_s: f64| {
        total
            .filter(|_| per_s > 0.0)
            .map(|t| (t - done).max(0.0) / per_s)
    };
    if run.join("train_summary.json").exists() {
        let episodes: usize = std::fs::read_dir(cell_dir(dir, id))
            .into_iter()
            .flatten()
            .flatten()
            .filter(|e| e.file_name().to_string_lossy().starts_with("eval-"))
            .map(|e| {
                std::fs::read_to_string(e.path().join("eval/episodes.jsonl"))
                    .map_or(0, |t| t.lines().count())
            })
            .sum();
        return CellProgress {
            phase: format!("evaluation, {episodes} episodes done"),
            left_s: mean_eval_s,
        };
    }
    match (last("policy"), last("waypoint")) {
        (Some((step, per_s)), _) => CellProgress {
            phase: format!(
                "policy {step:.0}/{}",
                policy_steps.map_or("?".into(), |t| format!("{t:.0}"))
            ),
            left_s: left(step, policy_steps, per_s).map(|s| s + mean_eval_s.unwrap_or(0.0)),
        },
        (None, Some((step, per_s))) => CellProgress {
            phase: format!(
                "waypoint net {step:.0}/{}",
                waypoint_steps.map_or("?".into(), |t| format!("{t:.0}"))
            ),
            // The policy's speed is not known yet: only the waypoint network's time counts.
            left_s: left(step, waypoint_steps, per_s),
        },
        (None, None) if lines.is_empty() => CellProgress {
            phase: "starting".into(),
            left_s: None,
        },
        (None, None) => CellProgress {
            phase: if has_waypoint {
                "waypoint net 0".into()
            } else {
                "policy 0".into()
            },
            left_s: None,
        },
    }
}

/// `1 h 05 min`, `12 min`, `40 s`.
fn duration_text(s: f64) -> String {
    let s = s.max(0.0).round() as u64;
    match s {
        0..=99 => format!("{s} s"),
        100..=3599 => format!("{} min", (s + 30) / 60),
        _ => format!("{} h {:02} min", s / 3600, (s % 3600 + 30) / 60),
    }
}

fn status_text(dir: &Path, db: &Db) -> Result<String> {
    let cells = db.cells()?;
    let episodes = db.episodes()?;
    let done: Vec<&sweep::db::CellRow> =
        cells.iter().filter(|c| c.status == Status::Done).collect();
    let mean = |v: Vec<f64>| (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64);
    let mean_eval_s = mean(done.iter().filter_map(|c| c.eval_s).collect());
    let mean_cell_s = mean(
        done.iter()
            .filter_map(|c| Some(c.train_s? + c.eval_s? + c.overhead_s.unwrap_or(0.0)))
            .collect(),
    );
    let mut running_left = vec![];
    let mut t = format!(
        "{:<13} {:<8} {:>8} {:>8} {:>10}  {}\n",
        "cell", "status", "train s", "eval s", "score", "config"
    );
    for c in &cells {
        let last = episodes
            .iter()
            .filter(|e| e.cell == c.id)
            .map(|e| e.step)
            .max();
        let scores: Vec<f64> = episodes
            .iter()
            .filter(|e| e.cell == c.id && Some(e.step) == last && e.error.is_none())
            .filter_map(|e| e.score)
            .collect();
        let score = sweep::stats::mean_std(&scores).map_or("-".into(), |(m, _)| format!("{m:.1}"));
        let secs = |v: Option<f64>| v.map_or("-".into(), |x| format!("{x:.1}"));
        t += &format!(
            "{:<13} {:<8} {:>8} {:>8} {:>10}  {}\n",
            c.id,
            c.status.as_str(),
            secs(c.train_s),
            secs(c.eval_s),
            score,
            c.label
        );
        if let Some(e) = &c.error {
            t += &format!("              error: {}\n", e.lines().next().unwrap_or(""));
        }
        if c.status == Status::Running {
            let p = cell_progress(dir, &c.id, mean_eval_s);
            t += &format!(
                "              {}, {}\n",
                p.phase,
                p.left_s.map_or("time left unknown".into(), |s| format!(
                    "about {} left",
                    duration_text(s)
                ))
            );
            running_left.push(p.left_s);
        }
    }
    let count = |s: Status| cells.iter().filter(|c| c.status == s).count();
    t += &format!(
        "{}: {} done, {} running, {} failed, {} pending\n",
        dir.display(),
        count(Status::Done),
        count(Status::Running),
        count(Status::Failed),
        count(Status::Pending)
    );
    // Cells run as many at a time as are running now (at least one).
    let at_once = running_left.len().max(1) as f64;
    let pending = count(Status::Pending) as f64;
    let sweep_left = match (mean_cell_s, running_left.iter().all(Option::is_some)) {
        (Some(cell_s), true) => {
            let running: f64 = running_left.iter().flatten().sum();
            Some((running + pending * cell_s) / at_once)
        }
        _ if pending == 0.0 && running_left.iter().all(Option::is_some) => {
            running_left.iter().flatten().copied().reduce(f64::max)
        }
        _ => None,
    };
    t += &match sweep_left {
        _ if pending == 0.0 && running_left.is_empty() => {
            "time left: none, nothing is pending or running\n".to_string()
        }
        Some(s) => format!(
            "time left: about {} at {} cells at a time\n",
            duration_text(s),
            at_once
        ),
        None if pending > 0.0 => "time left: unknown until a cell is done\n".to_string(),
        None => "time left: unknown\n".to_string(),
    };
    Ok(t)
}

/// Runs `wt sweep status`.
pub fn status(args: StatusArgs) -> Result<()> {
    anyhow::ensure!(
        db_path(&args.dir).exists(),
        "{}: no results.sqlite (not a sweep directory?)",
        args.dir.display()
    );
    let db = Db::open(&db_path(&args.dir))?;
    print!("{}", status_text(&args.dir, &db)?);
    Ok(())
}

/// Dispatches `wt sweep`.
pub fn dispatch(c: SweepCommand) -> Result<()> {
    match c {
        SweepCommand::Run(a) => run(a),
        SweepCommand::Cell(a) => cell(a),
        SweepCommand::Status(a) => status(a),
        SweepCommand::Collect(a) => collect(a),
    }
}
