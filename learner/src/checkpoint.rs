//! Checkpoints: safetensors weights plus a JSON sidecar that holds all that is needed to rebuild
//! and validate the model without the run's config file (sizes, variant, reward scale, dataset
//! fingerprint, format version), so PyTorch (`python/wt_torch.py`) can load them too.
//!
//! Layout of a run directory:
//! ```text
//! <run>/checkpoints/step-000300/{checkpoint.json, policy.safetensors, waypoint.safetensors}
//! <run>/checkpoint -> checkpoints/step-000300      (replaced atomically on each save)
//! ```
//! A step directory is written under a temporary name and renamed into place, so a reader sees
//! a whole checkpoint or none.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use tch::nn::VarStore;
use tch::{Device, Tensor};

use crate::conditioning::SlotSpec;
use crate::config::{PolicyInit, RunConfig};
use crate::error::CheckpointError;
use crate::model::{Policy, PolicyDims, WaypointNet, WaypointNetDims};
use datasets::task::Task;
use datasets::trajectories::RewardScale;

/// The sidecar format this build writes and reads.
pub const FORMAT_VERSION: u32 = 1;
/// Sidecar file name.
pub const SIDECAR: &str = "checkpoint.json";
/// Policy weights file name.
pub const POLICY_FILE: &str = "policy.safetensors";
/// Waypoint network weights file name.
pub const WAYPOINT_FILE: &str = "waypoint.safetensors";

/// Where the training data came from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DatasetInfo {
    /// Path as given.
    pub path: PathBuf,
    /// `Dataset::fingerprint`.
    pub fingerprint: String,
    /// Transitions in the file.
    pub transitions: usize,
    /// Complete trajectories (train + validation).
    pub trajectories: usize,
    /// Which reader it came through: a Minari AntMaze is in Gymnasium's coordinates, a D4RL one
    /// in D4RL's mirrored frame, and the farm evaluates each in its own. (Absent in checkpoints
    /// written before it was recorded: read as D4RL.)
    #[serde(default)]
    pub format: Option<datasets::Format>,
    /// AntMaze: the frame of the data's coordinates (absent: the format's).
    #[serde(default)]
    pub frame: Option<tasks::Frame>,
}

/// The waypoint network part of a sidecar.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WaypointInfo {
    /// Sizes.
    pub dims: WaypointNetDims,
    /// K (goal networks).
    pub horizon: usize,
    /// Held-out RMSE at the end of its training.
    pub val_rmse: f64,
    /// SHA-256 of `waypoint.safetensors`.
    pub sha256: String,
}

/// The sidecar, `checkpoint.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Sidecar {
    /// `FORMAT_VERSION` of the writer.
    pub format_version: u32,
    /// The task (conditioning kind, reference scores, episode limit).
    pub task: Task,
    /// Token slot layout and conditioning variant.
    pub slots: SlotSpec,
    /// Policy sizes.
    pub policy: PolicyDims,
    /// Policy dropout (for rebuilding in train mode).
    pub policy_dropout: f64,
    /// Policy init used.
    pub policy_init: PolicyInit,
    /// SHA-256 of `policy.safetensors`.
    pub policy_sha256: String,
    /// The waypoint network, when the variant has one.
    pub waypoint: Option<WaypointInfo>,
    /// Reward tasks: the constants that turn a target return into [ARTG, CRTG].
    pub reward_scale: Option<RewardScale>,
    /// Training data.
    pub dataset: DatasetInfo,
    /// Policy gradient steps taken.
    pub step: usize,
    /// The resolved run config.
    pub config: RunConfig,
}

impl Sidecar {
    /// Refuses a checkpoint that its task's evaluation environment cannot serve: observation,
    /// goal and action widths must be those of the env (`tasks::TaskSpec`). The farm checks
    /// it before any actor starts, and the server again before it serves.
    pub fn check_task_env(&self, path: &Path) -> Result<(), CheckpointError> {
        let spec = self
            .task
            .spec()
            .ok_or_else(|| CheckpointError::UnknownTask {
                path: path.to_path_buf(),
                task: self.task.name.clone(),
            })?;
        spec.check_checkpoint(
            self.policy.obs_dim,
            self.slots.goal_dim,
            self.policy.act_dim,
        )
        .map_err(|mismatch| CheckpointError::TaskMismatch {
            path: path.to_path_buf(),
            mismatch,
        })
    }
}

/// A loaded checkpoint: the sidecar and the rebuilt, weight-loaded networks.
#[derive(Debug)]
pub struct Checkpoint {
    /// The directory it was read from (a step directory).
    pub dir: PathBuf,
    /// The sidecar.
    pub sidecar: Sidecar,
    /// The policy.
    pub policy: Policy,
    /// The waypoint network, if any.
    pub waypoint: Option<WaypointNet>,
    /// Owns the policy's variables.
    pub policy_vars: VarStore,
    /// Owns the waypoint network's variables.
    pub waypoint_vars: Option<VarStore>,
}

fn io(path: &Path) -> impl Fn(std::io::Error) -> CheckpointError + '_ {
    move |source| CheckpointError::Io {
        path: path.to_path_buf(),
        cause: source,
    }
}

fn sha256_file(path: &Path) -> Result<String, CheckpointError> {
    let bytes = std::fs::read(path).map_err(io(path))?;
    Ok(format!("sha256:{:x}", Sha256::digest(&bytes)))
}

fn torch_err(path: &Path) -> impl Fn(tch::TchError) -> CheckpointError + '_ {
    move |e| CheckpointError::Torch {
        path: path.to_path_buf(),
        message: e.to_string(),
    }
}

/// Writes a checkpoint for `step` under `run_dir` and points `run_dir/checkpoint` at it.
/// `sidecar`'s hashes are filled in here. Returns the step directory.
pub fn save(
    run_dir: &Path,
    mut sidecar: Sidecar,
    policy_vars: &VarStore,
    waypoint_vars: Option<&VarStore>,
) -> Result<PathBuf, CheckpointError> {
    let parent = run_dir.join("checkpoints");
    std::fs::create_dir_all(&parent).map_err(io(&parent))?;
    let name = format!("step-{:06}", sidecar.step);
    let tmp = parent.join(format!(".{name}.tmp-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&tmp);
    std::fs::create_dir(&tmp).map_err(io(&tmp))?;
    // A save that fails (a full disk) leaves nothing behind, not even its temporary directory.
    if let Err(e) = write_files(&tmp, &mut sidecar, policy_vars, waypoint_vars) {
        let _ = std::fs::remove_dir_all(&tmp);
        return Err(e);
    }

    let dest = parent.join(&name);
    if dest.exists() {
        std::fs::remove_dir_all(&dest).map_err(io(&dest))?;
    }
    std::fs::rename(&tmp, &dest).map_err(io(&dest))?;
    // Atomic pointer swap: a new symlink under a temporary name renamed over the old one.
    let link = run_dir.join("checkpoint");
    let tmp_link = run_dir.join(format!(".checkpoint.tmp-{}", std::process::id()));
    let _ = std::fs::remove_file(&tmp_link);
    std::os::unix::fs::symlink(Path::new("checkpoints").join(&name), &tmp_link)
        .map_err(io(&tmp_link))?;
    std::fs::rename(&tmp_link, &link).map_err(io(&link))?;
    Ok(dest)
}

fn write_files(
    tmp: &Path,
    sidecar: &mut Sidecar,
    policy_vars: &VarStore,
    waypoint_vars: Option<&VarStore>,
) -> Result<(), CheckpointError> {
    let policy_path = tmp.join(POLICY_FILE);
    policy_vars
        .save(&policy_path)
        .map_err(torch_err(&policy_path))?;
    sidecar.policy_sha256 = sha256_file(&policy_path)?;
    if let (Some(vs), Some(info)) = (waypoint_vars, sidecar.waypoint.as_mut()) {
        let p = tmp.join(WAYPOINT_FILE);
        vs.save(&p).map_err(torch_err(&p))?;
        info.sha256 = sha256_file(&p)?;
    }
    let side_path = tmp.join(SIDECAR);
    let json = serde_json::to_string_pretty(&sidecar).expect("sidecar serialises");
    procs::write_atomic(&side_path, json.as_bytes()).map_err(io(&side_path))
}

impl Checkpoint {
    /// Reads the sidecar of a checkpoint directory, or of a run directory's `checkpoint`.
    pub fn read_sidecar(dir: &Path) -> Result<(PathBuf, Sidecar), CheckpointError> {
        let dir = if dir.join(SIDECAR).exists() {
            dir.to_path_buf()
        } else {
            dir.join("checkpoint")
        };
        let path = dir.join(SIDECAR);
        let text = std::fs::read_to_string(&path).map_err(io(&path))?;
        let version: serde_json::Value =
            serde_json::from_str(&text).map_err(|e| CheckpointError::Sidecar {
                path: path.clone(),
                message: e.to_string(),
            })?;
        let got = version
            .get("format_version")
            .and_then(|v| v.as_u64())
            .unwrap_or(0) as u32;
        if got != FORMAT_VERSION {
            return Err(CheckpointError::Version {
                path,
                got,
                expected: FORMAT_VERSION,
            });
        }
        let sidecar = serde_json::from_value(version).map_err(|e| CheckpointError::Sidecar {
            path: path.clone(),
            message: e.to_string(),
        })?;
        Ok((dir, sidecar))
    }

    /// Loads a checkpoint (a step directory, or a run directory) onto `device`, checking each
    /// weight file's hash and every tensor's name and shape against the sidecar's sizes.
    pub fn load(dir: &Path, device: Device) -> Result<Checkpoint, CheckpointError> {
        let (dir, sidecar) = Self::read_sidecar(dir)?;
        let mut policy_vars = VarStore::new(device);
        let policy = Policy::new(
            &(policy_vars.root() / "policy"),
            sidecar.policy,
            sidecar.policy_dropout,
            sidecar.policy_init,
        );
        load_vars(
            &mut policy_vars,
            &dir.join(POLICY_FILE),
            &sidecar.policy_sha256,
        )?;
        let (waypoint, waypoint_vars) = match &sidecar.waypoint {
            Some(info) => {
                let mut vs = VarStore::new(device);
                let net = WaypointNet::new(&(vs.root() / "waypoint"), info.dims);
                load_vars(&mut vs, &dir.join(WAYPOINT_FILE), &info.sha256)?;
                vs.freeze();
                (Some(net), Some(vs))
            }
            None => (None, None),
        };
        Ok(Checkpoint {
            dir,
            sidecar,
            policy,
            waypoint,
            policy_vars,
            waypoint_vars,
        })
    }

    /// A copy with tensors of its own (a serve loop's weights), made in memory: the files are
    /// not read and hashed again.
    pub fn duplicate(&self) -> Result<Checkpoint, CheckpointError> {
        let device = self.policy_vars.device();
        let mut policy_vars = VarStore::new(device);
        let policy = Policy::new(
            &(policy_vars.root() / "policy"),
            self.sidecar.policy,
            self.sidecar.policy_dropout,
            self.sidecar.policy_init,
        );
        policy_vars
            .copy(&self.policy_vars)
            .map_err(torch_err(&self.dir))?;
        let (waypoint, waypoint_vars) = match (&self.sidecar.waypoint, &self.waypoint_vars) {
            (Some(info), Some(src)) => {
                let mut vs = VarStore::new(device);
                let net = WaypointNet::new(&(vs.root() / "waypoint"), info.dims);
                vs.copy(src).map_err(torch_err(&self.dir))?;
                vs.freeze();
                (Some(net), Some(vs))
            }
            _ => (None, None),
        };
        Ok(Checkpoint {
            dir: self.dir.clone(),
            sidecar: self.sidecar.clone(),
            policy,
            waypoint,
            policy_vars,
            waypoint_vars,
        })
    }
}

fn load_vars(vs: &mut VarStore, path: &Path, sha256: &str) -> Result<(), CheckpointError> {
    let got = sha256_file(path)?;
    if got != sha256 {
        return Err(CheckpointError::Sidecar {
            path: path.to_path_buf(),
            message: format!("weights hash {got} differs from the sidecar's {sha256}"),
        });
    }
    let stored: HashMap<String, Tensor> = Tensor::read_safetensors(path)
        .map_err(torch_err(path))?
        .into_iter()
        .collect();
    let vars = vs.variables();
    for (name, var) in &vars {
        let t = stored
            .get(name)
            .ok_or_else(|| CheckpointError::ShapeMismatch {
                path: path.to_path_buf(),
                name: name.clone(),
                expected: var.size(),
                got: vec![],
            })?;
        if t.size() != var.size() {
            return Err(CheckpointError::ShapeMismatch {
                path: path.to_path_buf(),
                name: name.clone(),
                expected: var.size(),
                got: t.size(),
            });
        }
        tch::no_grad(|| var.shallow_clone().copy_(t));
    }
    if let Some(extra) = stored.keys().find(|k| !vars.contains_key(*k)) {
        return Err(CheckpointError::Sidecar {
            path: path.to_path_buf(),
            message: format!("unexpected tensor `{extra}`"),
        });
    }
    Ok(())
}
