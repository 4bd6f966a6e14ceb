//! Helpers shared by the integration tests: paths, tiny configs, the built `wt` binary.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

pub mod farm;

use learner::{ConfigSource, RunConfig};

/// The repository root.
pub fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The repository's slices of the SAC hopper files (data/test-slices/README.md). No override: the
/// tests pin the slices' counts, so other files would fail them anyway.
pub fn test_data() -> PathBuf {
    repo().join("data/test-slices")
}

/// The arrays `keys` of an HDF5 file, each flattened to f64, with its shape, by key.
pub fn hdf5_arrays(path: &Path, keys: &[&str]) -> Vec<(String, Vec<f64>, Vec<usize>)> {
    let f = hdf5::File::open(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    keys.iter()
        .map(|k| {
            let d = f
                .dataset(k)
                .unwrap_or_else(|e| panic!("{}: no `{k}`: {e}", path.display()));
            let v: Vec<f64> = match d.dtype().unwrap().to_descriptor().unwrap() {
                hdf5::types::TypeDescriptor::Boolean => d
                    .read_raw::<bool>()
                    .unwrap()
                    .into_iter()
                    .map(f64::from)
                    .collect(),
                _ => d
                    .read_raw::<f32>()
                    .unwrap()
                    .into_iter()
                    .map(f64::from)
                    .collect(),
            };
            (k.to_string(), v, d.shape())
        })
        .collect()
}

/// A config small enough to train in a second: the embedded run.toml plus `extra` overrides.
pub fn tiny_config(data: &Path, extra: &[&str]) -> RunConfig {
    let mut sets: Vec<String> = [
        "waypoint.hidden=32",
        "waypoint.layers=2",
        "waypoint.steps=20",
        "waypoint.batch=64",
        "policy.context=5",
        "policy.embed=32",
        "policy.heads=4",
        "policy.head=[24, 40]",
        "train.steps=10",
        "train.batch=16",
        "train.log_every=5",
        "runtime.threads=1",
        "runtime.device=\"cpu\"",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    sets.push(format!("data.path=\"{}\"", data.display()));
    sets.extend(extra.iter().map(|s| s.to_string()));
    let table = ConfigSource::embedded()
        .resolve(Some("cpu"), &sets)
        .expect("tiny config resolves")
        .table;
    RunConfig::from_table(&table, "tiny").expect("tiny config is valid")
}

/// Runs the `wt` binary built for these tests; one that hangs for 10 minutes fails its test
/// (and is killed) instead of holding the suite.
pub fn wt(args: &[&str]) -> Output {
    let child = Command::new(env!("CARGO_BIN_EXE_wt"))
        .args(args)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("wt runs");
    farm::finish(child, std::time::Duration::from_secs(600))
}

/// `wt data gen pointmaze --out OUT` with `generate.KEY=VALUE` overrides (`maze="umaze"`,
/// `steps=3000`); panics with wt's stderr if it fails.
pub fn gen_pointmaze(out: &Path, generate: &[&str]) {
    let mut args = vec!["data", "gen", "pointmaze", "--out", out.to_str().unwrap()];
    let sets: Vec<String> = generate.iter().map(|kv| format!("generate.{kv}")).collect();
    for s in &sets {
        args.extend(["--set", s.as_str()]);
    }
    let o = wt(&args);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

/// The venv's python.
pub fn python() -> PathBuf {
    envs::Venv::locate()
        .expect("venv (scripts/env.sh makes it)")
        .python
}

/// (step, NLL) of a run's policy loss lines in `train.jsonl`.
pub fn policy_losses(run: &Path) -> Vec<(u64, f64)> {
    std::fs::read_to_string(run.join("train.jsonl"))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str::<serde_json::Value>(l).unwrap())
        .filter(|l| l["model"] == "policy" && l["nll"].is_number())
        .map(|l| (l["step"].as_u64().unwrap(), l["nll"].as_f64().unwrap()))
        .collect()
}

/// An ant actor of `python/sac/experts.py`'s format (29 observed, 8 actions, as both ants'
/// `*-ant-xy` experts) with random weights times `scale`, for tests of the recipes rather than
/// of an expert: at 1 Gymnasium's ant stays up for 200 steps; at 50 its bang-bang torques turn it
/// over within about 30.
pub fn random_ant_actor(path: &Path, scale: f64) {
    let script = "
import sys, torch
sys.path.insert(0, 'python/sac')
from experts import Actor
torch.manual_seed(0)
a = Actor(29, 8)
with torch.no_grad():
    for p in a.parameters():
        p.mul_(float(sys.argv[2]))
torch.save({'obs_dim': 29, 'act_dim': 8, 'state_dict': a.state_dict()}, sys.argv[1])
";
    let o = Command::new(python())
        .args(["-c", script, path.to_str().unwrap(), &scale.to_string()])
        .current_dir(repo())
        .output()
        .expect("the venv's python runs");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}
