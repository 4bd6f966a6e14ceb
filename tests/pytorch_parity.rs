//! A checkpoint rebuilt in PyTorch from the checkpoint alone (python/wt_torch.py) gives the
//! Rust model's outputs within 1e-5 on the same inputs: waypoint network, policy over training
//! slots and over left-padded evaluation contexts.

mod common;

use std::process::Command;

use datasets::{Dataset, TaskChoice};
use learner::model::ContextLayout;
use learner::Checkpoint;
use tch::{Device, Kind, Tensor};

const TOLERANCE: f64 = 1e-5;

fn check(data_path: &std::path::Path, extra: &[&str]) {
    let cfg = common::tiny_config(data_path, extra);
    let data = Dataset::open(data_path, TaskChoice::Auto).expect("dataset opens");
    let run = tempfile::tempdir().unwrap();
    learner::train(&cfg, &data, run.path(), false).expect("tiny training runs");
    let ckpt = Checkpoint::load(run.path(), Device::Cpu).expect("checkpoint loads");
    let d = ckpt.sidecar.policy;

    tch::manual_seed(7);
    let o = (Kind::Float, Device::Cpu);
    let (b, t) = (6i64, d.context as i64);
    let states = Tensor::randn([b, t, d.obs_dim as i64], o);
    let targets = Tensor::randn([b, t, d.target_dim as i64], o);
    let waypoints = Tensor::randn([b, t, d.waypoint_dim as i64], o);
    let actions = Tensor::randn([b, t, d.act_dim as i64], o);
    let lengths = Tensor::from_slice(&[1i64, 2, 3, t, t - 1, 1]);
    let mut io = vec![
        (
            "mean_slots",
            tch::no_grad(|| {
                ckpt.policy.forward_t(
                    &states,
                    &targets,
                    &waypoints,
                    &actions,
                    &ContextLayout::Slots,
                    false,
                )
            }),
        ),
        (
            "mean_padded",
            tch::no_grad(|| {
                ckpt.policy.forward_t(
                    &states,
                    &targets,
                    &waypoints,
                    &actions,
                    &ContextLayout::LeftPadded { lengths: &lengths },
                    false,
                )
            }),
        ),
        ("log_std", ckpt.policy.log_std().detach()),
        ("states", states),
        ("targets", targets),
        ("waypoints", waypoints),
        ("actions", actions),
        ("lengths", lengths),
    ];
    if let Some(net) = &ckpt.waypoint {
        let wd = net.dims();
        let s = Tensor::randn([32, wd.obs_dim as i64], o) * 3.0;
        let g = Tensor::randn([32, wd.target_dim as i64], o) * 3.0;
        io.push(("wp_out", tch::no_grad(|| net.forward(&s, &g))));
        io.push(("wp_states", s));
        io.push(("wp_targets", g));
    }
    let io_path = run.path().join("io.safetensors");
    Tensor::write_safetensors(&io, &io_path).unwrap();

    let out = Command::new(common::python())
        .arg(common::repo().join("python/check_parity.py"))
        .arg(run.path())
        .arg(&io_path)
        .arg(TOLERANCE.to_string())
        .output()
        .expect("python runs");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "parity failed ({extra:?}): {stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    eprintln!("parity {extra:?}: {stdout}");
    let report: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    let diffs = report["max_abs_diff"].as_object().unwrap();
    assert_eq!(
        diffs.contains_key("waypoint"),
        ckpt.waypoint.is_some(),
        "{stdout}"
    );
    assert!(
        diffs.values().all(|v| v.as_f64().unwrap() <= TOLERANCE),
        "{stdout}"
    );
}

#[test]
fn reward_waypoint_network_and_policy_match_pytorch() {
    check(&common::test_data().join("hopper-sac-medium.hdf5"), &[]);
}

#[test]
fn action_token_policy_matches_pytorch() {
    check(
        &common::test_data().join("hopper-sac-medium.hdf5"),
        &[
            "policy.conditioning=\"constant_artg\"",
            "policy.action_tokens=true",
            "policy.init=\"gpt2\"",
        ],
    );
}

#[test]
fn goal_waypoint_network_and_policy_match_pytorch() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("pointmaze.hdf5");
    let table = learner::ConfigSource::embedded()
        .resolve(
            None,
            &[
                "generate.steps=3000".into(),
                "generate.maze=\"umaze\"".into(),
            ],
        )
        .unwrap()
        .table;
    let gen: envs::PointMazeGenConfig = table["generate"].clone().try_into().unwrap();
    envs::generate(&gen, &path).expect("generator runs");
    check(&path, &["policy.action_tokens=true"]);
}
