//! [`Dataset`]: one flat offline dataset, opened by path with the reader its layout needs.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use crate::error::DataError;
use crate::task::{Task, TaskChoice};
use crate::{d4rl, minari, ogbench};

use crate::trajectories::Trajectories;

/// Which reader produced a dataset.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Format {
    /// A flat D4RL HDF5 file.
    D4rl,
    /// A Minari dataset directory.
    Minari,
    /// An OGBench `.npz` file.
    Ogbench,
}

impl Format {
    /// The coordinates of an AntMaze dataset read this way, which the farm evaluates in too:
    /// Minari's are Gymnasium's, D4RL's its mirrored frame.
    pub fn ant_maze_frame(self) -> tasks::Frame {
        match self {
            Format::D4rl => tasks::Frame::D4rl,
            // OGBench has no AntMaze reader yet; its frame would be its own.
            Format::Minari | Format::Ogbench => tasks::Frame::Gymnasium,
        }
    }
}

impl Dataset {
    /// The frame of an AntMaze dataset's coordinates, which the farm evaluates its policies in.
    pub fn ant_maze_frame(&self) -> tasks::Frame {
        self.frame.unwrap_or(self.format.ant_maze_frame())
    }
}

/// A flat offline dataset, row `i` being one transition. Arrays are row-major.
#[derive(Debug, Clone)]
pub struct Dataset {
    /// The file or directory it came from.
    pub source: PathBuf,
    /// The reader that produced it.
    pub format: Format,
    /// The task, told from the file's own attributes, its name or the config.
    pub task: Task,
    /// Observation width.
    pub obs_dim: usize,
    /// Action width.
    pub act_dim: usize,
    /// `len × obs_dim`.
    pub observations: Vec<f32>,
    /// `len × act_dim`.
    pub actions: Vec<f32>,
    /// `len`.
    pub rewards: Vec<f32>,
    /// `len`: the episode ended in a terminal state.
    pub terminals: Vec<bool>,
    /// `len`: the episode was cut (time limit, or maze2d's "goal reached, new goal drawn").
    pub timeouts: Vec<bool>,
    /// Generator settings or Minari metadata, when the file records them.
    pub provenance: Option<serde_json::Value>,
    /// AntMaze: the frame its coordinates are in, where the file says so (`wt_frame`); else
    /// its format's ([`Format::ant_maze_frame`]).
    pub frame: Option<tasks::Frame>,
}

impl Dataset {
    /// Opens a D4RL HDF5 file, a Minari directory or an OGBench `.npz` file (told by its
    /// extension). A named `task` overrides what the file says.
    pub fn open(path: &Path, task: TaskChoice) -> Result<Dataset, DataError> {
        if !path.exists() {
            return Err(DataError::NotFound {
                path: path.to_path_buf(),
            });
        }
        let dataset = if path.is_dir() {
            minari::read(path, task)?
        } else if path.extension().is_some_and(|e| e == "npz") {
            ogbench::read(path, task)?
        } else {
            d4rl::read(path, task)?
        };
        dataset.validate()?;
        Ok(dataset)
    }

    /// Number of transitions.
    pub fn len(&self) -> usize {
        self.rewards.len()
    }

    /// Whether there are no transitions.
    pub fn is_empty(&self) -> bool {
        self.rewards.is_empty()
    }

    /// Observation of row `i`.
    pub fn obs(&self, i: usize) -> &[f32] {
        &self.observations[i * self.obs_dim..(i + 1) * self.obs_dim]
    }

    /// Action of row `i`.
    pub fn action(&self, i: usize) -> &[f32] {
        &self.actions[i * self.act_dim..(i + 1) * self.act_dim]
    }

    /// SHA-256 over sizes and arrays: what a checkpoint records to say which data trained it.
    pub fn fingerprint(&self) -> String {
        let mut h = Sha256::new();
        h.update((self.obs_dim as u64).to_le_bytes());
        h.update((self.act_dim as u64).to_le_bytes());
        for v in [&self.observations, &self.actions, &self.rewards] {
            for x in v.iter() {
                h.update(x.to_le_bytes());
            }
        }
        for v in [&self.terminals, &self.timeouts] {
            h.update(v.iter().map(|&b| b as u8).collect::<Vec<u8>>());
        }
        format!("sha256:{:x}", h.finalize())
    }

    /// The trajectories under the task's split rule, without the unfinished tail.
    pub fn trajectories(&self) -> Result<Trajectories, DataError> {
        Trajectories::split(self)
    }

    fn validate(&self) -> Result<(), DataError> {
        let path = &self.source;
        if self.is_empty() {
            return Err(DataError::Empty {
                path: path.clone(),
                key: "observations".into(),
            });
        }
        for (key, values, width) in [
            ("observations", &self.observations, self.obs_dim),
            ("actions", &self.actions, self.act_dim),
            ("rewards", &self.rewards, 1),
        ] {
            if let Some(i) = values.iter().position(|x| !x.is_finite()) {
                return Err(DataError::NonFinite {
                    path: path.clone(),
                    key: key.into(),
                    row: i / width.max(1),
                });
            }
        }
        Ok(())
    }

    /// A one-wide dataset of `task` with the given per-row rewards and flags, for tests.
    #[cfg(test)]
    pub(crate) fn toy(
        task: &str,
        rewards: Vec<f32>,
        terminals: Vec<bool>,
        timeouts: Vec<bool>,
    ) -> Dataset {
        let n = rewards.len();
        Dataset {
            source: "toy.hdf5".into(),
            format: Format::D4rl,
            task: Task::by_name(task).expect("a registered task"),
            obs_dim: 1,
            act_dim: 1,
            observations: vec![0.0; n],
            actions: vec![0.0; n],
            rewards,
            terminals,
            timeouts,
            provenance: None,
            frame: None,
        }
    }
}
