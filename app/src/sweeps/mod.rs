//! Seed sweeps: a spec's cells run here or on Slurm ([`run`]), one cell ([`cell`], what either
//! launcher runs per cell), a cell evaluated while it trains ([`live`]), the cells' files read
//! into the database ([`collect`]), and where they stand ([`status`]).
//!
//! A sweep directory holds `spec.toml` (the spec as last run), `results.sqlite`, and
//! `cells/<id>/` per cell: `run/` (its training run directory), `eval-<step>/` (the farm's
//! files per checkpoint evaluated) and `cell.log`. The files are the ground truth; the
//! database gets every episode as it ends and is reconciled with the files at the end of each
//! evaluation, so a `kill -9` at any moment loses nothing and a rerun of the same command
//! finishes what is missing: done cells are skipped, an interrupted training restarts cleanly
//! (same seed, same weights), and an interrupted evaluation runs only its missing episodes.

mod cell;
mod collect;
mod live;
mod local;
mod slurm;
mod status;

pub use cell::{cell, CellRun};
pub use collect::collect;
pub use slurm::SlurmOptions;
pub use status::status;

use std::path::{Path, PathBuf};
use std::str::FromStr;

use anyhow::{Context, Result};
use sweep::{Cell, Spec, Status};

use crate::ConfigRequest;

/// A sweep to run: its spec, its directory, and the share of its cells to run.
#[derive(Debug, Clone)]
pub struct SweepRun {
    /// The sweep spec (TOML).
    pub spec: PathBuf,
    /// The sweep directory (default: `runs/sweeps/<spec file stem>`).
    pub dir: Option<PathBuf>,
    /// Run only this share of the cells.
    pub shard: Option<Shard>,
    /// Run only the cells with these values (every selection holds).
    pub only: Vec<Only>,
}

impl SweepRun {
    /// The command that runs the same cells again, `jobs` at a time: `wt sweep run SPEC` with
    /// its selections.
    fn again(&self, jobs: usize) -> String {
        let mut command = format!("wt sweep run {}", self.spec.display());
        if let Some(dir) = &self.dir {
            command += &format!(" --dir {}", dir.display());
        }
        if jobs > 1 {
            command += &format!(" --jobs {jobs}");
        }
        if let Some(s) = self.shard {
            command += &format!(" --shard {}/{}", s.index, s.count);
        }
        for o in &self.only {
            command += &format!(" --only {}={}", o.key, o.values.join(","));
        }
        command
    }
}

/// Where the cells run.
#[derive(Debug, Clone)]
pub enum Launcher {
    /// Here, `jobs` cells at a time, each with its share of the CPUs.
    Here { jobs: usize },
    /// On Slurm, one job array task per cell.
    Slurm(SlurmOptions),
}

/// Share I of N: the cells whose index is I modulo N.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Shard {
    pub index: usize,
    pub count: usize,
}

impl Shard {
    fn holds(&self, cell: &Cell) -> bool {
        cell.index % self.count == self.index
    }
}

impl FromStr for Shard {
    type Err = anyhow::Error;

    /// `I/N` with I < N.
    fn from_str(s: &str) -> Result<Shard> {
        let bad = || anyhow::anyhow!("--shard `{s}`: expected I/N with 0 <= I < N, e.g. 0/4");
        let (i, n) = s.split_once('/').ok_or_else(bad)?;
        let (index, count): (usize, usize) = (
            i.trim().parse().map_err(|_| bad())?,
            n.trim().parse().map_err(|_| bad())?,
        );
        if count == 0 || index >= count {
            return Err(bad());
        }
        Ok(Shard { index, count })
    }
}

/// The cells whose `key` (a grid key, or `seed`) has one of `values`: `KEY=V1,V2`.
#[derive(Debug, Clone, PartialEq)]
pub struct Only {
    pub key: String,
    pub values: Vec<String>,
}

impl FromStr for Only {
    type Err = anyhow::Error;

    fn from_str(s: &str) -> Result<Only> {
        let (key, values) = s.split_once('=').ok_or_else(|| {
            anyhow::anyhow!(
                "--only `{s}`: expected KEY=V1,V2 (a grid key or `seed`), e.g. seed=0,1,2"
            )
        })?;
        let values: Vec<String> = values.split(',').map(|v| v.trim().to_string()).collect();
        anyhow::ensure!(
            !key.trim().is_empty() && values.iter().all(|v| !v.is_empty()),
            "--only `{s}`: expected KEY=V1,V2 with no empty key or value"
        );
        Ok(Only {
            key: key.trim().to_string(),
            values,
        })
    }
}

impl Only {
    /// The values `key` takes in `spec`, as `--only` writes them (no quotes).
    fn choices(&self, spec: &Spec) -> Option<Vec<String>> {
        if self.key == "seed" {
            return Some(spec.sweep.seeds.iter().map(u64::to_string).collect());
        }
        let plain = |v: &toml::Value| v.as_str().map_or_else(|| v.to_string(), str::to_string);
        Some(spec.grid.get(&self.key)?.iter().map(plain).collect())
    }

    /// Refuses a key the spec does not vary, or a value it does not list, naming what it has.
    fn check(&self, spec: &Spec) -> Result<()> {
        let Some(choices) = self.choices(spec) else {
            let keys: Vec<&str> = spec.grid.keys().map(String::as_str).collect();
            anyhow::bail!(
                "--only {}: not a grid key of the spec (its keys: {}, and seed)",
                self.key,
                keys.join(", ")
            );
        };
        if let Some(v) = self.values.iter().find(|v| !choices.contains(v)) {
            anyhow::bail!(
                "--only {}={v}: not among the spec's values of {} ({})",
                self.key,
                self.key,
                choices.join(", ")
            );
        }
        Ok(())
    }

    fn holds(&self, cell: &Cell) -> bool {
        let value = if self.key == "seed" {
            cell.seed.to_string()
        } else {
            cell.grid
                .get(&self.key)
                .map(|v| v.trim_matches('"').to_string())
                .unwrap_or_default()
        };
        self.values.contains(&value)
    }
}

/// Runs the cells of `run`'s spec that are not done yet with `launcher`.
pub fn run(run: &SweepRun, launcher: &Launcher) -> Result<()> {
    if let Launcher::Here { jobs: 0 } = launcher {
        anyhow::bail!("--jobs must be at least 1");
    }
    let spec = stored_spec(&run.spec)?;
    for only in &run.only {
        only.check(&spec)?;
    }
    let dir = run.dir.clone().unwrap_or_else(|| {
        PathBuf::from("runs/sweeps").join(run.spec.file_stem().unwrap_or_default())
    });
    std::fs::create_dir_all(dir.join("cells"))
        .with_context(|| format!("creating {}", dir.display()))?;
    let text = toml::to_string(&spec).context("serialising the spec")?;
    procs::write_atomic(&dir.join("spec.toml"), text.as_bytes())?;
    let db = sweep::Db::open(&db_path(&dir))?;
    let cells = spec.cells();
    db.add_cells(&cells, |c| config_text(&spec, c))?;
    let state = db.cells()?;
    let done = |c: &Cell| {
        state
            .iter()
            .any(|s| s.id == c.id && s.status == Status::Done)
            // A cell a cluster finished is done even before `collect` has read it.
            || CellFile::read(&dir, &c.id).is_some_and(|f| f.status == "done")
    };
    let done_before = cells.iter().filter(|c| done(c)).count();
    let todo: Vec<&Cell> = cells
        .iter()
        .filter(|c| run.shard.is_none_or(|s| s.holds(c)))
        .filter(|c| run.only.iter().all(|o| o.holds(c)))
        .filter(|c| !done(c))
        .collect();
    match launcher {
        Launcher::Here { jobs } => local::run(
            &run.again(*jobs),
            &dir,
            &db,
            (&cells, done_before),
            todo,
            *jobs,
        ),
        Launcher::Slurm(options) => slurm::submit(&dir, &todo, options),
    }
}

pub(crate) fn db_path(dir: &Path) -> PathBuf {
    dir.join("results.sqlite")
}

fn cell_dir(dir: &Path, id: &str) -> PathBuf {
    dir.join("cells").join(id)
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

/// Each cell of the spec at `spec_path` with its resolved config, in order: what `run` would
/// train, resolved without running anything.
pub fn resolved_cells(spec_path: &Path) -> Result<Vec<(Cell, crate::Resolved)>> {
    let spec = stored_spec(spec_path)?;
    spec.cells()
        .into_iter()
        .map(|cell| {
            let resolved = resolve(&spec, &cell)
                .with_context(|| format!("{}: cell {}", spec_path.display(), cell.label()))?;
            Ok((cell, resolved))
        })
        .collect()
}

/// A cell's config: the base, its overrides.
fn resolve(spec: &Spec, cell: &Cell) -> Result<crate::Resolved> {
    ConfigRequest {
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
    /// A cell not (or not yet) done: its status and, for a failed one, its error.
    fn unfinished(status: &str, error: Option<String>) -> CellFile {
        CellFile {
            status: status.into(),
            error,
            train_s: None,
            eval_s: None,
            overhead_s: None,
            checkpoint_sha256: None,
        }
    }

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
    Db(sweep::Db),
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

/// A cell's TensorBoard run: `<sweep>/tensorboard/<group> seed <seed>`, so that
/// `tensorboard --logdir <sweep>/tensorboard` names each run by what it is.
fn tensorboard_dir(dir: &Path, cell: &Cell) -> PathBuf {
    dir.join("tensorboard").join(cell.tensorboard_run())
}
