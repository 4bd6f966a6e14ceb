//! A training's resume point, `<run>/resume/`: everything a killed training needs to go on as if
//! it had not stopped: the policy's weights and Adam's moments, the frozen waypoint network, the
//! sampler's random stream position, the step, and how far `train.jsonl` had got. The dropout
//! masks need no saved state: each step reseeds libtorch's generator from (seed, step).
//!
//! `state.json` is the commit point: it is written (atomically) after the tensors it names, so a
//! kill at any moment leaves the previous point or the new one.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use tch::Tensor;

use crate::config::RunConfig;
use crate::error::TrainError;

const DIR: &str = "resume";
const STATE: &str = "state.json";

/// Where a training stood at its last save.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ResumePoint {
    /// Policy steps done.
    pub step: usize,
    /// SHA-256 of the config it trained with ([`config_sha256`]).
    pub config_sha256: String,
    /// The sampler's ChaCha8 word position (a u128, in decimal).
    pub rng_word_pos: String,
    /// Bytes of `train.jsonl` written by then.
    pub log_bytes: u64,
    /// The running loss sum and count since the last log line, and the last logged NLL.
    pub running: (f64, usize, f64),
    /// The last validation (NLL, action MSE).
    pub val: (f64, f64),
    /// Seconds spent sampling and stepping so far.
    pub sampling_s: f64,
    /// Seconds of the policy steps themselves so far.
    pub stepping_s: f64,
    /// The policy loop's wall seconds so far.
    pub loop_s: f64,
    /// The waypoint network's held-out RMSE and steps/s, where there is one.
    pub waypoint_stats: Option<(f64, f64)>,
    /// The tensors' file in the resume folder.
    pub tensors: String,
}

/// The config's fingerprint for resuming: everything but `runtime.threads`, which changes the
/// speed (and a float sum's last bits) but not what is trained.
pub fn config_sha256(cfg: &RunConfig) -> String {
    let mut c = cfg.clone();
    c.runtime.threads = 0;
    let json = serde_json::to_string(&c).unwrap_or_default();
    format!("{:x}", Sha256::digest(json.as_bytes()))
}

fn io(path: &Path) -> impl Fn(std::io::Error) -> TrainError + '_ {
    move |cause| TrainError::Io {
        path: path.to_path_buf(),
        cause,
    }
}

/// Saves `point` with its `tensors` under `run_dir/resume/`, replacing the previous point.
pub fn save(
    run_dir: &Path,
    mut point: ResumePoint,
    tensors: &[(String, Tensor)],
) -> Result<(), TrainError> {
    let folder = dir(run_dir);
    std::fs::create_dir_all(&folder).map_err(io(&folder))?;
    point.tensors = format!("state-{:07}.safetensors", point.step);
    let path = folder.join(&point.tensors);
    let tmp = folder.join(format!(".{}.tmp-{}", point.tensors, std::process::id()));
    let named: Vec<(&str, &Tensor)> = tensors.iter().map(|(k, t)| (k.as_str(), t)).collect();
    Tensor::write_safetensors(&named, &tmp).map_err(|e| TrainError::Io {
        path: tmp.clone(),
        cause: std::io::Error::other(e.to_string()),
    })?;
    std::fs::File::open(&tmp)
        .and_then(|f| f.sync_all())
        .map_err(io(&tmp))?;
    std::fs::rename(&tmp, &path).map_err(io(&path))?;
    let json = serde_json::to_string_pretty(&point).unwrap_or_default();
    procs::write_atomic(&folder.join(STATE), json.as_bytes()).map_err(io(&folder.join(STATE)))?;
    // The points before this one.
    for e in std::fs::read_dir(&folder).map_err(io(&folder))?.flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        if name.starts_with("state-") && name != point.tensors {
            let _ = std::fs::remove_file(e.path());
        }
    }
    Ok(())
}

/// A resume point's tensors, by variable name (and `adam.m.<name>`, `adam.v.<name>`).
pub type Tensors = HashMap<String, Tensor>;

/// The last point saved under `run_dir`, with its tensors; None where there is none.
pub fn load(run_dir: &Path) -> Result<Option<(ResumePoint, Tensors)>, TrainError> {
    let state = dir(run_dir).join(STATE);
    let text = match std::fs::read_to_string(&state) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(io(&state)(e)),
    };
    let point: ResumePoint = serde_json::from_str(&text).map_err(|e| TrainError::Io {
        path: state.clone(),
        cause: std::io::Error::other(format!("not a resume point: {e}")),
    })?;
    let path: PathBuf = dir(run_dir).join(&point.tensors);
    let tensors = Tensor::read_safetensors(&path)
        .map_err(|e| TrainError::Io {
            path: path.clone(),
            cause: std::io::Error::other(e.to_string()),
        })?
        .into_iter()
        .collect();
    Ok(Some((point, tensors)))
}

/// `run_dir`'s resume folder.
pub fn dir(run_dir: &Path) -> PathBuf {
    run_dir.join(DIR)
}

/// Removes `run_dir`'s resume point, if any.
pub fn remove(run_dir: &Path) -> Result<(), TrainError> {
    let folder = dir(run_dir);
    match std::fs::remove_dir_all(&folder) {
        Err(e) if e.kind() != std::io::ErrorKind::NotFound => Err(io(&folder)(e)),
        _ => Ok(()),
    }
}

/// The step of `run_dir`'s resume point, read without its tensors; None where there is none.
pub fn saved_step(run_dir: &Path) -> Option<usize> {
    let text = std::fs::read_to_string(dir(run_dir).join(STATE)).ok()?;
    serde_json::from_str::<ResumePoint>(&text)
        .ok()
        .map(|p| p.step)
}

/// Whether `run_dir` holds a resume point.
pub fn exists(run_dir: &Path) -> bool {
    dir(run_dir).join(STATE).is_file()
}
