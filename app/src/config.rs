//! A configuration as a command asks for it (file, preset, overrides), resolved into the
//! learner's, the farm's and the generator's sections of one table.

use std::path::PathBuf;

use anyhow::{anyhow, bail, Result};
use learner::{ConfigSource, RunConfig};
use run_config::{Problem, Problems};

/// The layers of a configuration over the embedded `run.toml`.
#[derive(Debug, Clone, Default)]
pub struct ConfigRequest {
    /// A TOML file over the embedded run.toml: it names only the keys it changes.
    pub config: Option<PathBuf>,
    /// A preset (`cpu`, `paper`, or one of the file's); the file's `preset` key, else the
    /// embedded one's, when absent.
    pub preset: Option<String>,
    /// `key=value` overrides, applied last.
    pub overrides: Vec<String>,
}

/// A resolved configuration.
#[derive(Debug, Clone)]
pub struct Resolved {
    /// The merged table (all sections, as written to `run.resolved.toml`), where it came from
    /// (for messages), and each key's source (`wt config show`).
    pub layers: learner::config::ResolvedTable,
    /// The learner's sections.
    pub run: RunConfig,
}

impl ConfigRequest {
    /// Reads, merges and validates every section (the learner's, `[farm]`, `[generate]`),
    /// reporting every problem at once.
    pub fn resolve(&self) -> Result<Resolved> {
        let source = match &self.config {
            Some(p) => ConfigSource::file(p)?,
            None => ConfigSource::embedded(),
        };
        let layers = source.resolve(self.preset.as_deref(), &self.overrides)?;
        let mut problems = Problems::default();
        let run = match RunConfig::from_table(&layers.table, source.origin()) {
            Ok(run) => Some(run),
            Err(learner::ConfigError::Problems { problems: p, .. }) => {
                problems.0.extend(p.0);
                None
            }
            Err(e) => return Err(e.into()),
        };
        match farm_section(&layers.table) {
            Ok(farm) => problems.0.extend(farm.problems().0),
            Err(p) => problems.0.push(p),
        }
        if let Err(p) = generate_section(&layers.table) {
            problems.0.push(p);
        }
        match (run, problems.into_result()) {
            (Some(run), Ok(())) => Ok(Resolved { layers, run }),
            (_, Err(problems)) => bail!("{}: {problems}", layers.origin),
            (None, Ok(())) => unreachable!("a learner section that failed named its problem"),
        }
    }
}

impl Resolved {
    /// The `[generate]` section as the generator's config.
    pub fn generator(&self) -> Result<envs::PointMazeGenConfig> {
        generate_section(&self.layers.table).map_err(|p| anyhow!("{}: {p}", self.layers.origin))
    }

    /// The `[farm]` section as the farm's config.
    pub fn farm(&self) -> Result<farm::FarmConfig> {
        farm_section(&self.layers.table).map_err(|p| anyhow!("{}: {p}", self.layers.origin))
    }

    /// Sets `data.path` in both the table and the learner's sections.
    pub fn set_data_path(&mut self, path: PathBuf) {
        if let Some(toml::Value::Table(data)) = self.layers.table.get_mut("data") {
            data.insert(
                "path".into(),
                toml::Value::String(path.display().to_string()),
            );
        }
        self.run.data.path = path;
    }

    /// Sets `runtime.threads` (in the table too, so that the recorded config says it).
    pub fn set_threads(&mut self, threads: usize) {
        if let Some(toml::Value::Table(runtime)) = self.layers.table.get_mut("runtime") {
            runtime.insert("threads".into(), toml::Value::Integer(threads as i64));
        }
        self.run.runtime.threads = threads;
    }

    /// Sets `policy.manual_waypoints` in both the table and the learner's sections.
    pub fn set_manual_waypoints(&mut self, points: Vec<Vec<f32>>) {
        if let Some(toml::Value::Table(policy)) = self.layers.table.get_mut("policy") {
            let array = |p: &Vec<f32>| {
                toml::Value::Array(
                    p.iter()
                        .map(|&x| toml::Value::Float(f64::from(x)))
                        .collect(),
                )
            };
            policy.insert(
                "manual_waypoints".into(),
                toml::Value::Array(points.iter().map(array).collect()),
            );
        }
        self.run.policy.manual_waypoints = points;
    }
}

/// `[farm]` as the farm's config.
fn farm_section(table: &toml::Table) -> Result<farm::FarmConfig, Problem> {
    run_config::section(table, "farm")
}

/// `[generate]` as the generator's config.
fn generate_section(table: &toml::Table) -> Result<envs::PointMazeGenConfig, Problem> {
    run_config::section(table, "generate")
}

/// What `wt config show` prints: the machine, then the resolved table with each value's source,
/// and what the `auto` precisions become here.
pub fn show(request: &ConfigRequest) -> Result<String> {
    let resolved = request.resolve()?;
    let farm = crate::eval::farm_config(&resolved, None, None)?;
    let machine = procs::Machine::detect();
    // The device is not asked for here: that would load libtorch's CUDA backend.
    let cuda = resolved.run.runtime.device == learner::config::DeviceChoice::Cuda;
    let notes = std::collections::BTreeMap::from([
        (
            "train.precision".to_string(),
            format!(
                "here: {}",
                resolved.run.train.precision.resolve(&machine, cuda)
            ),
        ),
        (
            "farm.precision".to_string(),
            format!("here: {}", farm.server_precision(&machine)),
        ),
    ]);
    Ok(format!(
        "# machine: {}\n{}",
        machine.describe(),
        resolved.layers.show(&notes)
    ))
}
