//! The Minari reader against a dataset written by the real `minari` package (its DataCollector
//! on PointMaze_UMaze-v3, a Dict observation space), in the venv, with no network.

mod common;

use std::process::Command;

use learner::data::Format;
use learner::Dataset;

#[test]
fn reads_what_minari_wrote() {
    let root = tempfile::tempdir().unwrap();
    let out = Command::new(common::python())
        .arg(common::repo().join("python/make_minari_dataset.py"))
        .arg(root.path())
        .args(["3", "0"])
        .output()
        .expect("python runs");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let made: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let dir = std::path::PathBuf::from(made["dir"].as_str().unwrap());

    let d = Dataset::open(&dir, None).expect("Minari dataset opens");
    assert_eq!(d.format, Format::Minari);
    assert_eq!(d.task.name, "pointmaze-umaze", "task from the metadata's env_spec");
    assert_eq!((d.obs_dim, d.act_dim), (4, 2), "the Dict space's `observation` member");
    assert_eq!(d.len() as u64, made["steps"].as_u64().unwrap());
    let t = d.trajectories().unwrap();
    assert_eq!(t.len() as u64, made["episodes"].as_u64().unwrap(), "one trajectory per episode");
    assert_eq!(t.dropped_tail, 0);
    let actions_sum: f64 = d.actions.iter().map(|&a| a as f64).sum();
    assert!((actions_sum - made["actions_sum"].as_f64().unwrap()).abs() < 1e-3, "{actions_sum}");
    let first: Vec<f64> = made["first_obs"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
    for (a, b) in d.obs(0).iter().zip(&first) {
        assert!((*a as f64 - b).abs() < 1e-5, "first observation {:?} vs {first:?}", d.obs(0));
    }
    // the data/ subfolder is accepted too
    assert_eq!(Dataset::open(&dir.join("data"), None).unwrap().len(), d.len());
}
