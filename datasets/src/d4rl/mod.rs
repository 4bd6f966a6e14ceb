//! The flat D4RL HDF5 layouts (docs/data.md), read and written: `observations`, `actions`,
//! `rewards`, `terminals`, `timeouts` at the root; which family a file is comes from its attributes
//! (files `wt data gen` writes carry `wt_task`), its name, or the config.

use std::path::Path;

mod write;
pub use write::{write, Column};

use crate::error::DataError;
use crate::hdf5_io::{open_file, read_flags, read_matrix, read_vector, string_attr};
use crate::task::{Task, TaskChoice, KNOWN_TASKS};
use crate::{Dataset, Format};

/// Root attribute naming the task, written by `wt data gen`.
pub const TASK_ATTR: &str = "wt_task";
/// Root attribute holding the generator's settings as JSON, written by `wt data gen`.
pub const GENERATOR_ATTR: &str = "wt_generator";
/// The file attribute naming an AntMaze file's frame (`gymnasium` or `d4rl`); D4RL's without it.
pub const FRAME_ATTR: &str = "wt_frame";

/// Reads a D4RL HDF5 file.
pub fn read(path: &Path, task: TaskChoice) -> Result<Dataset, DataError> {
    let file = open_file(path)?;
    let root: &hdf5::Group = &file;
    let (observations, obs_dim) = read_matrix(path, root, "observations", None)?;
    let rows = observations.len() / obs_dim;
    if rows == 0 {
        return Err(DataError::Empty {
            path: path.to_path_buf(),
            key: "observations".into(),
        });
    }
    let (actions, act_dim) = read_matrix(path, root, "actions", Some(rows))?;
    let rewards = read_vector(path, root, "rewards", rows)?;
    let terminals = read_flags(path, root, "terminals", rows)?;
    // Kitchen files have no `timeouts`; their demos end on `terminals`.
    let timeouts = if root.link_exists("timeouts") {
        read_flags(path, root, "timeouts", rows)?
    } else {
        vec![false; rows]
    };
    let file_task = string_attr(&file, TASK_ATTR);
    let task = match task {
        TaskChoice::Named(spec) => Task::from(spec),
        TaskChoice::Auto => resolve_task(path, file_task.as_deref())?,
    };
    let provenance = string_attr(&file, GENERATOR_ATTR).and_then(|s| serde_json::from_str(&s).ok());
    let frame = string_attr(&file, FRAME_ATTR)
        .map(|s| {
            s.parse().map_err(|reason| DataError::Attribute {
                path: path.to_path_buf(),
                key: FRAME_ATTR.into(),
                reason,
            })
        })
        .transpose()?;
    Ok(Dataset {
        source: path.to_path_buf(),
        format: Format::D4rl,
        task,
        obs_dim,
        act_dim,
        observations,
        actions,
        rewards,
        terminals,
        timeouts,
        provenance,
        frame,
    })
}

/// The task the file's `wt_task` attribute names, else the one guessed from the path's name.
pub(crate) fn resolve_task(path: &Path, named: Option<&str>) -> Result<Task, DataError> {
    let known = KNOWN_TASKS.join(", ");
    match named {
        Some(name) => Task::by_name(name).ok_or_else(|| DataError::Task {
            path: path.to_path_buf(),
            reason: format!("its `{TASK_ATTR}` attribute names an unknown task `{name}`; set data.task (--task) to one of: {known}"),
        }),
        _ => {
            let name = path.to_string_lossy();
            Task::guess_from_name(&name).ok_or_else(|| DataError::Task {
                path: path.to_path_buf(),
                reason: format!("cannot tell the task from the file name; set data.task (--task) to one of: {known}"),
            })
        }
    }
}
