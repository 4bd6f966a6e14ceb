//! A training SIGKILLed mid-run and resumed from its resume point (`train.resume_every`) ends
//! with the weights of one that was never interrupted: Adam's moments, the sampler's position
//! and the dropout masks all continue where they stopped. A SIGTERMed one saves a resume point
//! at the step it had reached, and resumes to the same weights.

mod common;

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::Duration;

use common::farm::{finish, wait_for};

const STEPS: usize = 1200;

fn args(run: &Path, extra: &[String]) -> Vec<String> {
    let data = common::test_data().join("hopper-sac-medium.hdf5");
    let mut a: Vec<String> = [
        "train",
        "--quiet",
        "--data",
        data.to_str().unwrap(),
        "--out",
        run.to_str().unwrap(),
    ]
    .map(String::from)
    .to_vec();
    let sets = [
        "waypoint.hidden=32".to_string(),
        "waypoint.layers=2".into(),
        "waypoint.steps=20".into(),
        "waypoint.batch=32".into(),
        "policy.embed=32".into(),
        "policy.heads=4".into(),
        "policy.context=5".into(),
        format!("train.steps={STEPS}"),
        "train.batch=8".into(),
        "train.log_every=100".into(),
        "train.val_every=500".into(),
        "train.resume_every=100".into(),
        "runtime.threads=1".into(),
    ];
    for s in sets.iter().chain(extra) {
        a.extend(["--set".to_string(), s.clone()]);
    }
    a
}

fn wt(args: &[String]) -> std::process::Output {
    let a: Vec<&str> = args.iter().map(String::as_str).collect();
    common::wt(&a)
}

fn policy_sha(run: &Path) -> String {
    let side: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(run.join("checkpoint/checkpoint.json")).unwrap(),
    )
    .unwrap();
    side["policy_sha256"].as_str().unwrap().to_string()
}

/// (step, nll) of the policy's loss lines.
fn losses(run: &Path) -> Vec<(u64, f64)> {
    let lines = common::policy_losses(run);
    assert!(!lines.is_empty(), "no loss lines in {}", run.display());
    lines
}

fn resume_step(run: &Path) -> Option<u64> {
    let text = std::fs::read_to_string(run.join("resume/state.json")).ok()?;
    serde_json::from_str::<serde_json::Value>(&text).ok()?["step"].as_u64()
}

#[test]
fn a_killed_training_resumed_ends_with_the_uninterrupted_weights() {
    let dir = tempfile::tempdir().unwrap();
    let straight = dir.path().join("straight");
    let o = wt(&args(&straight, &[]));
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));

    let killed = dir.path().join("killed");
    let child = Command::new(env!("CARGO_BIN_EXE_wt"))
        .args(args(&killed, &[]))
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let pid = child.id();
    let at = wait_for(
        Duration::from_secs(120),
        "a resume point at step 300 or later",
        || resume_step(&killed).filter(|&s| s >= 300),
    );
    unsafe { libc::kill(pid as i32, libc::SIGKILL) };
    let o = finish(child, Duration::from_secs(30));
    assert!(!o.status.success(), "killed");
    assert!(
        !killed.join("train_summary.json").exists(),
        "killed mid-run (at or after the resume point of step {at}), not after the end"
    );
    let point = resume_step(&killed).unwrap();
    assert!(point < STEPS as u64, "the resume point is mid-run: {point}");

    let o = wt(&[args(&killed, &[]), vec!["--resume".into()]].concat());
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(
        policy_sha(&killed),
        policy_sha(&straight),
        "the same weights, bit for bit"
    );
    assert_eq!(
        losses(&killed),
        losses(&straight),
        "the same log, the killed run's tail cut"
    );

    // Another config cannot resume it: the error names the run and why.
    let other = dir.path().join("other");
    let child = Command::new(env!("CARGO_BIN_EXE_wt"))
        .args(args(&other, &[]))
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let pid = child.id();
    wait_for(Duration::from_secs(120), "a resume point", || {
        resume_step(&other)
    });
    unsafe { libc::kill(pid as i32, libc::SIGKILL) };
    let _ = finish(child, Duration::from_secs(30));
    let o = wt(&[
        args(&other, &["train.lr=0.002".into()]),
        vec!["--resume".into()],
    ]
    .concat());
    assert_eq!(o.status.code(), Some(1));
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(
        e.contains("cannot resume") && e.contains("another config") && e.contains("other"),
        "{e}"
    );
}

/// The last policy step logged so far, read while the training writes.
fn last_logged_step(run: &Path) -> Option<u64> {
    let text = std::fs::read_to_string(run.join("train.jsonl")).ok()?;
    text.lines()
        .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
        .filter(|l| l["model"] == "policy")
        .filter_map(|l| l["step"].as_u64())
        .next_back()
}

#[test]
fn a_sigtermed_training_saves_a_resume_point_where_it_stopped_and_resumes_to_the_same_weights() {
    let dir = tempfile::tempdir().unwrap();
    // No scheduled resume points: the one there is, the signal made.
    let unscheduled = ["train.resume_every=0".to_string()];
    let straight = dir.path().join("straight");
    let o = wt(&args(&straight, &unscheduled));
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));

    let stopped = dir.path().join("stopped");
    let child = Command::new(env!("CARGO_BIN_EXE_wt"))
        .args(args(&stopped, &unscheduled))
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let pid = child.id();
    wait_for(Duration::from_secs(120), "policy step 300 logged", || {
        last_logged_step(&stopped).filter(|&s| s >= 300)
    });
    unsafe { libc::kill(pid as i32, libc::SIGTERM) };
    let o = finish(child, Duration::from_secs(30));
    let e = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(130), "exit 130, as after Ctrl-C: {e}");
    assert!(
        !stopped.join("train_summary.json").exists(),
        "stopped mid-run, not after the end: {e}"
    );
    let point = resume_step(&stopped).expect("a resume point saved at the signal");
    assert!(
        (300..STEPS as u64).contains(&point),
        "the resume point is where the signal found the training: {point}"
    );
    assert!(
        e.contains(&format!("interrupted: {point} of {STEPS} policy steps"))
            && e.contains("--resume")
            && e.contains(stopped.to_str().unwrap()),
        "the error says how far it got and the command that goes on: {e}"
    );

    let o = wt(&[args(&stopped, &unscheduled), vec!["--resume".into()]].concat());
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(
        policy_sha(&stopped),
        policy_sha(&straight),
        "the same weights, bit for bit"
    );
    assert_eq!(losses(&stopped), losses(&straight), "the same log");
    assert!(
        !stopped.join("resume").exists(),
        "the finished training removed its resume point"
    );
}
