//! The Minari reader against datasets written by the real `minari` package (its DataCollector
//! on PointMaze_UMaze-v3 and AntMaze_UMaze-v4, Dict observation spaces), in the venv, with no
//! network.

mod common;

use std::process::Command;

use datasets::Format;
use datasets::{Dataset, TaskChoice};

/// A Minari dataset of `kind` in `root`, and what the writer says is in it.
fn make(root: &std::path::Path, kind: &str) -> (std::path::PathBuf, serde_json::Value) {
    let out = Command::new(common::python())
        .arg(common::repo().join("python/make_minari_dataset.py"))
        .arg(root)
        .args(["3", "0", kind])
        .output()
        .expect("python runs");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let made: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    (
        std::path::PathBuf::from(made["dir"].as_str().unwrap()),
        made,
    )
}

fn first_obs(made: &serde_json::Value) -> Vec<f64> {
    made["first_obs"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect()
}

#[test]
fn antmaze_states_are_achieved_goal_then_observation() {
    let root = tempfile::tempdir().unwrap();
    let (dir, made) = make(root.path(), "antmaze");
    let d = Dataset::open(&dir, TaskChoice::Auto).expect("Minari dataset opens");
    assert_eq!(d.task.name, "antmaze-umaze");
    assert_eq!(
        (d.obs_dim, d.act_dim),
        (29, 8),
        "D4RL's antmaze layout: xy ++ the 27-wide observation"
    );
    assert_eq!(d.len() as u64, made["steps"].as_u64().unwrap());
    let first = first_obs(&made);
    for (a, b) in d.obs(0).iter().zip(&first) {
        assert!(
            (*a as f64 - b).abs() < 1e-5,
            "first state {:?} vs {first:?}",
            d.obs(0)
        );
    }
}

#[test]
fn reads_what_minari_wrote() {
    let root = tempfile::tempdir().unwrap();
    let (dir, made) = make(root.path(), "pointmaze");

    let d = Dataset::open(&dir, TaskChoice::Auto).expect("Minari dataset opens");
    assert_eq!(d.format, Format::Minari);
    assert_eq!(
        d.task.name, "pointmaze-umaze",
        "task from the metadata's env_spec"
    );
    assert_eq!(
        (d.obs_dim, d.act_dim),
        (4, 2),
        "the Dict space's `observation` member"
    );
    assert_eq!(d.len() as u64, made["steps"].as_u64().unwrap());
    let t = d.trajectories().unwrap();
    assert_eq!(
        t.len() as u64,
        made["episodes"].as_u64().unwrap(),
        "one trajectory per episode"
    );
    assert_eq!(t.dropped_tail, 0);
    let actions_sum: f64 = d.actions.iter().map(|&a| a as f64).sum();
    assert!(
        (actions_sum - made["actions_sum"].as_f64().unwrap()).abs() < 1e-3,
        "{actions_sum}"
    );
    let first = first_obs(&made);
    for (a, b) in d.obs(0).iter().zip(&first) {
        assert!(
            (*a as f64 - b).abs() < 1e-5,
            "first observation {:?} vs {first:?}",
            d.obs(0)
        );
    }
    // the data/ subfolder is accepted too
    assert_eq!(
        Dataset::open(&dir.join("data"), TaskChoice::Auto)
            .unwrap()
            .len(),
        d.len()
    );
}
