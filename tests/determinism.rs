//! The same seed gives the same run: identical weights and losses.

mod common;

use datasets::{Dataset, TaskChoice};
use learner::Checkpoint;

fn train_once(seed: u64) -> (String, String, Vec<f64>) {
    let data_path = common::test_data().join("hopper-sac-medium.hdf5");
    let seed_set = format!("train.seed={seed}");
    let cfg = common::tiny_config(&data_path, &[&seed_set]);
    let data = Dataset::open(&data_path, TaskChoice::Auto).unwrap();
    let dir = tempfile::tempdir().unwrap();
    learner::train(&cfg, &data, dir.path(), false).unwrap();
    let (_, side) = Checkpoint::read_sidecar(dir.path()).unwrap();
    let losses: Vec<f64> = std::fs::read_to_string(dir.path().join("train.jsonl"))
        .unwrap()
        .lines()
        .filter_map(|l| {
            serde_json::from_str::<serde_json::Value>(l)
                .ok()?
                .get("nll")?
                .as_f64()
        })
        .collect();
    // The tiny config logs every 5 of its steps: losses that vanish (a renamed key) must fail.
    assert_eq!(
        losses.len(),
        cfg.train.steps / cfg.train.log_every,
        "loss lines: {losses:?}"
    );
    (side.policy_sha256, side.waypoint.unwrap().sha256, losses)
}

#[test]
fn same_seed_same_run_other_seed_other_run() {
    let a = train_once(3);
    let b = train_once(3);
    assert_eq!(a, b);
    let c = train_once(4);
    assert_ne!(a.0, c.0);
}
