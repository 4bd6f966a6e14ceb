//! Local Minari 0.5 datasets (docs/references.md §2): a directory holding `data/metadata.json` and
//! `data/main_data.hdf5`, one group `episode_{i}` per episode with `observations` (T+1 rows, or a
//! Dict space's `observations/observation` subgroup), `actions`, `rewards`, `terminations` and
//! `truncations` (T rows each). Episodes are concatenated into the flat layout; every stored
//! episode ends a trajectory. AntMaze's Dict observation leaves the ant's position out of
//! `observation`; its state is `achieved_goal ++ observation`, D4RL's 29-wide layout (as
//! `envs::eval_env` builds it at evaluation).

use std::path::{Path, PathBuf};

use crate::d4rl::resolve_task;
use crate::error::DataError;
use crate::hdf5_io::{hdf5_err, open_file, read_flags, read_matrix, read_vector};
use crate::task::{Task, TaskChoice};
use crate::{Dataset, Format};

/// Reads a Minari dataset directory (the `<name>-vN` folder or its `data/` subfolder).
pub fn read(dir: &Path, task: TaskChoice) -> Result<Dataset, DataError> {
    let data_dir = if dir.join("main_data.hdf5").exists() {
        dir.to_path_buf()
    } else {
        dir.join("data")
    };
    let h5_path = data_dir.join("main_data.hdf5");
    let meta_path = data_dir.join("metadata.json");
    for p in [&h5_path, &meta_path] {
        if !p.exists() {
            return Err(layout(
                dir,
                format!("expected {} (a Minari 0.5 dataset directory)", p.display()),
            ));
        }
    }
    let meta_text = std::fs::read_to_string(&meta_path).map_err(|source| DataError::Io {
        path: meta_path.clone(),
        cause: source,
    })?;
    let meta: serde_json::Value =
        serde_json::from_str(&meta_text).map_err(|e| DataError::MinariLayout {
            path: meta_path.clone(),
            reason: format!("metadata.json is not JSON: {e}"),
        })?;
    let task = match task {
        TaskChoice::Named(spec) => Task::from(spec),
        TaskChoice::Auto => resolve_task(&task_name_source(dir, &meta), None)?,
    };

    let file = open_file(&h5_path)?;
    let mut episodes: Vec<(usize, String)> = file
        .member_names()
        .map_err(|e| hdf5_err(&h5_path, None, e))?
        .into_iter()
        .filter_map(|n| {
            n.strip_prefix("episode_")
                .and_then(|i| i.parse().ok())
                .map(|i| (i, n))
        })
        .collect();
    episodes.sort();
    if episodes.is_empty() {
        return Err(layout(&h5_path, "no `episode_{i}` groups".into()));
    }

    let mut out = Dataset {
        source: dir.to_path_buf(),
        format: Format::Minari,
        task,
        obs_dim: 0,
        act_dim: 0,
        observations: vec![],
        actions: vec![],
        rewards: vec![],
        terminals: vec![],
        timeouts: vec![],
        provenance: Some(meta),
        frame: None,
    };
    for (_, name) in &episodes {
        let ep = file
            .group(name)
            .map_err(|e| hdf5_err(&h5_path, Some(name), e))?;
        let (actions, act_dim) = read_matrix(&h5_path, &ep, "actions", None)?;
        let steps = actions.len() / act_dim;
        let obs_group = observation_group(&h5_path, &ep, name)?;
        let (mut obs, mut obs_dim) =
            read_matrix(&h5_path, &obs_group.0, &obs_group.1, Some(steps + 1))?;
        if out.task.name.starts_with("antmaze") && obs_group.1 == "observation" {
            let (xy, xy_dim) =
                read_matrix(&h5_path, &obs_group.0, "achieved_goal", Some(steps + 1))?;
            obs = xy
                .chunks(xy_dim)
                .zip(obs.chunks(obs_dim))
                .flat_map(|(p, o)| p.iter().chain(o).copied())
                .collect();
            obs_dim += xy_dim;
        }
        if out.obs_dim == 0 {
            (out.obs_dim, out.act_dim) = (obs_dim, act_dim);
        } else if (obs_dim, act_dim) != (out.obs_dim, out.act_dim) {
            return Err(layout(
                &h5_path,
                format!(
                    "{name} has obs/action widths {obs_dim}/{act_dim}, earlier episodes {}/{}",
                    out.obs_dim, out.act_dim
                ),
            ));
        }
        let rewards = read_vector(&h5_path, &ep, "rewards", steps)?;
        let terminations = read_flags(&h5_path, &ep, "terminations", steps)?;
        let truncations = read_flags(&h5_path, &ep, "truncations", steps)?;
        // The (T+1)-th observation is the final next-state; the flat layout keeps T rows.
        out.observations.extend_from_slice(&obs[..steps * obs_dim]);
        out.actions.extend_from_slice(&actions);
        out.rewards.extend_from_slice(&rewards);
        let terminal_end = terminations.last().copied().unwrap_or(false);
        let mut timeouts = truncations;
        if let Some(last) = timeouts.last_mut() {
            *last = !terminal_end; // a stored episode always ends a trajectory
        }
        out.terminals.extend_from_slice(&terminations);
        out.timeouts.extend_from_slice(&timeouts);
    }
    Ok(out)
}

/// Where an episode keeps its observations: `observations` itself, or for Dict spaces the
/// `observation` member of the `observations` group.
fn observation_group(
    path: &Path,
    ep: &hdf5::Group,
    name: &str,
) -> Result<(hdf5::Group, String), DataError> {
    if !ep.link_exists("observations") {
        return Err(DataError::MissingKey {
            path: path.to_path_buf(),
            key: format!("{name}/observations"),
            expected: "(T+1, obs) float or a Dict group".into(),
        });
    }
    if ep.dataset("observations").is_ok() {
        return Ok((ep.clone(), "observations".into()));
    }
    let group = ep
        .group("observations")
        .map_err(|e| hdf5_err(path, Some(&format!("{name}/observations")), e))?;
    if group.link_exists("observation") && group.dataset("observation").is_ok() {
        return Ok((group, "observation".into()));
    }
    let members = group.member_names().unwrap_or_default().join(", ");
    Err(layout(
        path,
        format!(
            "{name}/observations is a group without an `observation` array (members: {members})"
        ),
    ))
}

/// A name to guess the task from: the env id in `env_spec`, else `dataset_id`, else the path.
fn task_name_source(dir: &Path, meta: &serde_json::Value) -> PathBuf {
    let env_id = meta
        .get("env_spec")
        .and_then(|s| s.as_str())
        .and_then(|s| serde_json::from_str::<serde_json::Value>(s).ok())
        .and_then(|spec| spec.get("id").and_then(|i| i.as_str()).map(str::to_string));
    let dataset_id = meta
        .get("dataset_id")
        .and_then(|s| s.as_str())
        .map(str::to_string);
    match env_id.or(dataset_id) {
        Some(id) => PathBuf::from(id),
        None => dir.to_path_buf(),
    }
}

fn layout(path: &Path, reason: String) -> DataError {
    DataError::MinariLayout {
        path: path.to_path_buf(),
        reason,
    }
}
