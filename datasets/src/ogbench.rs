//! OGBench's `.npz` datasets: `observations` (N, d) and `actions` (N, a) as
//! float32, `terminals` (N,) as bool, plus `qpos`/`qvel`, which nothing here needs.
//!
//! OGBench's `terminals` marks the last row of each collected episode, not an MDP ending (its
//! episodes never end at the goal), so it becomes our `timeouts`. The files carry no rewards,
//! since goal-conditioned methods relabel goals in hindsight; `rewards` is all zeros.

use std::path::Path;

use crate::error::DataError;
use crate::npz::{self, Array};
use crate::task::{Task, TaskChoice};
use crate::{Dataset, Format};
use tasks::Family;
use tasks::TaskSpec;

/// Reads an OGBench `.npz` file; `task` (a canonical name, or `auto`) overrides the guess from
/// the file name (`pointmaze-medium-stitch-v0.npz` is `ogbench-pointmaze-medium`,
/// `antmaze-large-navigate-v0.npz` `ogbench-antmaze-large`).
pub fn read(path: &Path, task: TaskChoice) -> Result<Dataset, DataError> {
    let arrays = npz::read(path).map_err(|e| DataError::Npz {
        path: path.to_path_buf(),
        key: e.array,
        message: e.reason,
    })?;
    let array = |key: &str, expected: &str| -> Result<&Array, DataError> {
        arrays
            .iter()
            .find(|(name, _)| name == key)
            .map(|(_, a)| a)
            .ok_or_else(|| DataError::MissingKey {
                path: path.to_path_buf(),
                key: key.into(),
                expected: expected.into(),
            })
    };
    let (observations, rows, obs_dim) = matrix(
        path,
        "observations",
        array("observations", "float32 (N, d)")?,
    )?;
    if rows == 0 {
        return Err(DataError::Empty {
            path: path.to_path_buf(),
            key: "observations".into(),
        });
    }
    let (actions, act_rows, act_dim) =
        matrix(path, "actions", array("actions", "float32 (N, a)")?)?;
    let ends = array("terminals", "bool (N,)")?;
    if act_rows != rows || ends.shape != [rows] {
        let (key, got) = if act_rows != rows {
            ("actions", vec![act_rows, act_dim])
        } else {
            ("terminals", ends.shape.clone())
        };
        return Err(DataError::Shape {
            path: path.to_path_buf(),
            key: key.into(),
            got,
            expected: format!("{rows} rows, as `observations` has"),
        });
    }
    let timeouts = ends.values.nonzero();
    let task = resolve_task(path, task)?;
    Ok(Dataset {
        source: path.to_path_buf(),
        format: Format::Ogbench,
        task,
        obs_dim,
        act_dim,
        observations,
        actions,
        rewards: vec![0.0; rows],
        terminals: vec![false; rows],
        timeouts,
        provenance: None,
        frame: None,
    })
}

/// A 2-d float array as row-major f32, with its rows and width.
fn matrix(path: &Path, key: &str, a: &Array) -> Result<(Vec<f32>, usize, usize), DataError> {
    let [rows, width] = a.shape[..] else {
        return Err(DataError::Shape {
            path: path.to_path_buf(),
            key: key.into(),
            got: a.shape.clone(),
            expected: "2 dimensions (N, width)".into(),
        });
    };
    let values = a.values.to_f32().ok_or_else(|| DataError::Dtype {
        path: path.to_path_buf(),
        key: key.into(),
        got: a.values.dtype().into(),
        expected: "float32 (or float64)".into(),
    })?;
    Ok((values, rows, width))
}

/// The task named, else `ogbench-<agent>maze-<size>` from the file name; either must be an
/// OGBench task, since only those envs can evaluate OGBench's observations.
fn resolve_task(path: &Path, named: TaskChoice) -> Result<Task, DataError> {
    let ogbench: Vec<&str> = TaskSpec::all()
        .iter()
        .filter(|t| t.family == Family::OgbenchMaze)
        .map(|t| t.name.as_str())
        .collect();
    let name = match named {
        TaskChoice::Named(spec) => spec.name.clone(),
        TaskChoice::Auto => {
            let file = path
                .file_name()
                .map(|f| f.to_string_lossy().to_ascii_lowercase())
                .unwrap_or_default();
            let size = ["medium", "large"]
                .into_iter()
                .find(|s| file.contains(&format!("-{s}-")));
            let agent = ["pointmaze", "antmaze"]
                .into_iter()
                .find(|a| file.starts_with(&format!("{a}-")));
            match (agent, size) {
                (Some(agent), Some(size)) => format!("ogbench-{agent}-{size}"),
                _ => {
                    return Err(DataError::Task {
                        path: path.to_path_buf(),
                        reason: format!(
                            "cannot tell the OGBench task from the file name (expected `<pointmaze|antmaze>-<medium|large>-<navigate|stitch>-v0.npz`); set data.task (--task) to one of: {}",
                            ogbench.join(", ")
                        ),
                    })
                }
            }
        }
    };
    match Task::by_name(&name) {
        Some(task) if ogbench.contains(&task.name.as_str()) => Ok(task),
        _ => Err(DataError::Task {
            path: path.to_path_buf(),
            reason: format!(
                "task `{name}` cannot read an OGBench `.npz` file; data.task must be auto or one of: {}",
                ogbench.join(", ")
            ),
        }),
    }
}
