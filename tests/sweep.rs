//! `wt sweep` end to end on real parts: tiny hopper cells trained with libtorch and evaluated by
//! the real farm, results in SQLite. The sweep is SIGKILLed at several points (mid-training,
//! mid-evaluation, right after a database write) and rerun with the same command: finished cells
//! are not redone, the database reads at every moment, and the final results equal those of a
//! sweep that was never interrupted.

mod common;

use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::Duration;

use common::farm::{children, exists, finish, wait_for};

fn spec(dir: &Path, steps: usize) -> std::path::PathBuf {
    let steps = format!("train.steps={steps}");
    let set = common::farm::tiny_set_toml(
        &common::test_data().join("hopper-sac-medium.hdf5"),
        &[&steps, "train.log_every=10", "farm.actors=2"],
    );
    let text = format!("[base]\npreset = \"cpu\"\nset = {set}\n[sweep]\nseeds = [0, 1]\nepisodes = 8\n[grid]\n\"policy.conditioning\" = [\"waypoint_net\", \"constant_artg\"]\n");
    let path = dir.join("spec.toml");
    std::fs::write(&path, text).unwrap();
    path
}

fn start(spec: &Path, dir: &Path) -> Child {
    start_with(spec, dir, &[])
}

fn start_with(spec: &Path, dir: &Path, args: &[&str]) -> Child {
    Command::new(env!("CARGO_BIN_EXE_wt"))
        .args(["sweep", "run"])
        .arg(spec)
        .arg("--dir")
        .arg(dir)
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

/// (cell, step, seed, return, length) of every episode, in order.
fn results(dir: &Path) -> Vec<(String, u64, u64, Option<f64>, u64)> {
    let db = sweep::Db::open(&dir.join("results.sqlite")).unwrap();
    db.episodes()
        .unwrap()
        .into_iter()
        .map(|e| (e.cell, e.step, e.seed, e.ret, e.length))
        .collect()
}

fn cells(dir: &Path) -> Vec<sweep::db::CellRow> {
    sweep::Db::open(&dir.join("results.sqlite"))
        .unwrap()
        .cells()
        .unwrap()
}

/// SIGKILLs the sweep `child` when `when` holds; checks that its processes die with it and that
/// the database reads.
fn kill_when(child: Child, dir: &Path, what: &str, when: impl Fn() -> bool) {
    wait_for(Duration::from_secs(120), what, || when().then_some(()));
    let pid = child.id();
    let cell_procs = children(pid, "wt");
    unsafe { libc::kill(pid as i32, libc::SIGKILL) };
    let o = finish(child, Duration::from_secs(30));
    assert!(!o.status.success(), "{what}: the sweep was killed");
    wait_for(
        Duration::from_secs(5),
        "the cell processes to die with the sweep",
        || cell_procs.iter().all(|&p| !exists(p)).then_some(()),
    );
    // Readable at once, while nothing writes.
    let _ = cells(dir);
    let _ = results(dir);
}

#[test]
fn a_sweep_killed_at_any_point_resumes_to_the_same_results_without_redoing_cells() {
    let tmp = tempfile::tempdir().unwrap();
    let spec = spec(tmp.path(), 300);
    let clean = tmp.path().join("clean");
    let o = finish(start(&spec, &clean), Duration::from_secs(300));
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let expected = results(&clean);
    assert_eq!(expected.len(), 4 * 8, "4 cells x 8 episodes");
    assert!(cells(&clean)
        .iter()
        .all(|c| c.status == sweep::Status::Done));

    let dir = tmp.path().join("killed");
    let db_file = dir.join("results.sqlite");
    // Mid-training: a cell's training log exists, its summary does not.
    kill_when(start(&spec, &dir), &dir, "a cell in training", || {
        std::fs::read_dir(dir.join("cells"))
            .into_iter()
            .flatten()
            .flatten()
            .any(|c| {
                c.path().join("run/train.jsonl").exists()
                    && !c.path().join("run/train_summary.json").exists()
            })
    });
    // Mid-evaluation: some, not all, of a cell's episodes recorded.
    kill_when(start(&spec, &dir), &dir, "a cell in evaluation", || {
        let r = results(&dir);
        let per_cell = |id: &str| r.iter().filter(|e| e.0 == id).count();
        cells(&dir)
            .iter()
            .any(|c| (1..8).contains(&per_cell(&c.id)))
    });
    // Once a cell is done: it must not be redone by the runs after the kills below.
    kill_when(start(&spec, &dir), &dir, "a cell done", || {
        cells(&dir).iter().any(|c| c.status == sweep::Status::Done)
    });
    let done_before: Vec<(String, Option<f64>)> = cells(&dir)
        .into_iter()
        .filter(|c| c.status == sweep::Status::Done)
        .map(|c| (c.id, c.started))
        .collect();
    assert!(
        !done_before.is_empty(),
        "a cell was done before the last kills"
    );
    // Right after a database write: the write-ahead log just grew.
    let wal = db_file.with_file_name("results.sqlite-wal");
    let size = || std::fs::metadata(&wal).map(|m| m.len()).unwrap_or(0);
    let before = size();
    kill_when(start(&spec, &dir), &dir, "a database write", || {
        size() != before
    });

    let o = finish(start(&spec, &dir), Duration::from_secs(300));
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // The same episodes as a sweep never interrupted: the same cells, checkpoints, seeds and
    // lengths, and returns to 1e-6 (the farm batches whichever requests are waiting, and a batch
    // of another size rounds the last float bits of an action differently).
    let got = results(&dir);
    assert_eq!(got.len(), expected.len());
    for (a, b) in got.iter().zip(&expected) {
        assert_eq!(
            (&a.0, a.1, a.2, a.4),
            (&b.0, b.1, b.2, b.4),
            "{a:?} vs {b:?}"
        );
        let (x, y) = (a.3.unwrap(), b.3.unwrap());
        assert!((x - y).abs() <= 1e-6 * y.abs().max(1.0), "{a:?} vs {b:?}");
    }
    let after = cells(&dir);
    assert!(after.iter().all(|c| c.status == sweep::Status::Done));
    for (id, started) in done_before {
        let now = after.iter().find(|c| c.id == id).unwrap();
        assert_eq!(
            now.started, started,
            "cell {id} was done before the last kills and was not redone"
        );
    }
    // A rerun of a finished sweep runs nothing.
    let o = finish(start(&spec, &dir), Duration::from_secs(60));
    assert!(
        String::from_utf8_lossy(&o.stdout).contains("4 done, 0 to run"),
        "{}",
        String::from_utf8_lossy(&o.stdout)
    );
}

#[test]
fn a_failing_cell_is_recorded_and_the_others_go_on() {
    let tmp = tempfile::tempdir().unwrap();
    let spec = spec(tmp.path(), 10);
    // A learning rate that drives one variant's loss to NaN: that cell fails, the rest finish.
    let text = std::fs::read_to_string(&spec).unwrap().replace(
        "\"constant_artg\"]",
        "\"constant_artg\"]\n\"train.lr\" = [1e-3, 1e30]",
    );
    std::fs::write(&spec, text).unwrap();
    let dir = tmp.path().join("sweep");
    let o = finish(start(&spec, &dir), Duration::from_secs(300));
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains("4 of 8 cells failed"), "{err}");
    let rows = cells(&dir);
    for c in &rows {
        let diverged = !c.label.contains("train.lr=0.001");
        assert_eq!(
            c.status,
            if diverged {
                sweep::Status::Failed
            } else {
                sweep::Status::Done
            },
            "{}",
            c.label
        );
        if diverged {
            assert!(
                c.error.as_deref().unwrap_or("").contains("diverged"),
                "{:?}",
                c.error
            );
        }
    }
    let status = common::wt(&["sweep", "status", dir.to_str().unwrap()]);
    let text = String::from_utf8_lossy(&status.stdout);
    assert!(
        text.contains("4 done, 0 running, 4 failed, 0 interrupted, 0 pending")
            && text.contains("error:"),
        "{text}"
    );
}

#[test]
fn shards_split_the_cells_between_launchers() {
    let tmp = tempfile::tempdir().unwrap();
    let spec = spec(tmp.path(), 10);
    let dir = tmp.path().join("sweep");
    let run = |shard: &str| {
        common::wt(&[
            "sweep",
            "run",
            spec.to_str().unwrap(),
            "--dir",
            dir.to_str().unwrap(),
            "--shard",
            shard,
        ])
    };
    assert!(run("1/2").status.success());
    let rows = cells(&dir);
    assert!(
        rows.iter()
            .all(|c| (c.status == sweep::Status::Done) == (c.index % 2 == 1)),
        "only the odd cells ran"
    );
    assert!(run("0/2").status.success());
    let rows = cells(&dir);
    assert!(!rows.is_empty() && rows.iter().all(|c| c.status == sweep::Status::Done));
    // Each cell is a TensorBoard run named by its group and seed, with its training and its
    // evaluation, read back by TensorBoard's own reader.
    let script = r#"
import json, os, sys
from tensorboard.backend.event_processing.event_multiplexer import EventMultiplexer
m = EventMultiplexer()
m.AddRunsFromDirectory(sys.argv[1])
m.Reload()
print(json.dumps({run: sorted(tags["scalars"]) for run, tags in m.Runs().items()}))
"#;
    let o = std::process::Command::new(common::python())
        .args(["-c", script])
        .arg(dir.join("tensorboard"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let runs: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let names: Vec<&String> = runs.as_object().unwrap().keys().collect();
    assert_eq!(names.len(), rows.len(), "one run per cell: {runs}");
    for want in [
        "WT seed 0",
        "WT seed 1",
        "constant ARTG seed 0",
        "constant ARTG seed 1",
    ] {
        let tags = runs[want]
            .as_array()
            .unwrap_or_else(|| panic!("run `{want}` in {runs}"));
        for tag in [
            "policy/nll",
            "eval/score",
            "eval/success_pct",
            "eval/env_steps_per_s",
        ] {
            assert!(tags.iter().any(|t| t == tag), "{want}: {tag} in {tags:?}");
        }
    }
    let o = common::wt(&[
        "sweep",
        "run",
        spec.to_str().unwrap(),
        "--dir",
        dir.to_str().unwrap(),
        "--shard",
        "2/2",
    ]);
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--shard `2/2`"));
}

#[test]
fn only_runs_the_cells_it_selects_and_names_what_the_spec_lacks() {
    let tmp = tempfile::tempdir().unwrap();
    let spec = spec(tmp.path(), 10);
    let dir = tmp.path().join("sweep");
    let run = |only: &[&str]| {
        let mut args = vec![
            "sweep",
            "run",
            spec.to_str().unwrap(),
            "--dir",
            dir.to_str().unwrap(),
        ];
        for o in only {
            args.extend(["--only", o]);
        }
        common::wt(&args)
    };
    let o = run(&["seed=1", "policy.conditioning=constant_artg"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let said = String::from_utf8_lossy(&o.stdout);
    assert!(
        said.contains("(4 cells: 0 done, 1 to run, 3 left out by --shard or --only, 1 at a time)"),
        "{said}"
    );
    let rows = cells(&dir);
    let done: Vec<&str> = rows
        .iter()
        .filter(|c| c.status == sweep::Status::Done)
        .map(|c| c.label.as_str())
        .collect();
    assert_eq!(rows.len(), 4, "every cell is known");
    assert_eq!(done, vec!["constant ARTG, seed 1"]);
    for (only, says) in [
        (
            "waypoint.horizon=5",
            "not a grid key of the spec (its keys: policy.conditioning, and seed)",
        ),
        ("seed=7", "not among the spec's values of seed (0, 1)"),
        (
            "policy.conditioning=global_goal",
            "waypoint_net, constant_artg",
        ),
        ("seed", "expected KEY=V1,V2"),
    ] {
        let o = run(&[only]);
        let e = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(1), "{only}: {e}");
        assert!(e.contains(says) && !e.contains("panicked"), "{only}: {e}");
    }
}

fn live_spec(dir: &Path, name: &str, hot_swap: bool) -> std::path::PathBuf {
    let swap = format!("farm.hot_swap={hot_swap}");
    let set = common::farm::tiny_set_toml(
        &common::test_data().join("hopper-sac-medium.hdf5"),
        &[
            "train.steps=300",
            "train.log_every=10",
            "farm.actors=2",
            &swap,
        ],
    );
    let text = format!("[base]\npreset = \"cpu\"\nset = {set}\n[sweep]\nseeds = [0]\nepisodes = 8\neval_every = 100\n");
    let path = dir.join(name);
    std::fs::write(&path, text).unwrap();
    path
}

/// (step, seed, return, length, model version) of every episode, in order.
fn curve(dir: &Path) -> Vec<(u64, u64, Option<f64>, u64, u64)> {
    if !dir.join("results.sqlite").exists() {
        return vec![];
    }
    let db = sweep::Db::open(&dir.join("results.sqlite")).unwrap();
    db.episodes()
        .unwrap()
        .into_iter()
        .map(|e| (e.step, e.seed, e.ret, e.length, e.model_version))
        .collect()
}

#[test]
fn evaluation_during_training_serves_each_checkpoint_to_a_whole_round_and_resumes() {
    let tmp = tempfile::tempdir().unwrap();
    // The reference: each checkpoint evaluated by a farm of its own after training.
    let after = tmp.path().join("after");
    let o = finish(
        start(&live_spec(tmp.path(), "after.toml", false), &after),
        Duration::from_secs(300),
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let expected = curve(&after);
    assert_eq!(
        expected
            .iter()
            .map(|e| e.0)
            .collect::<std::collections::BTreeSet<_>>()
            .into_iter()
            .collect::<Vec<_>>(),
        [100, 200, 300]
    );

    // Live: one farm beside the trainer.
    let spec = live_spec(tmp.path(), "live.toml", true);
    let live = tmp.path().join("live");
    let o = finish(start(&spec, &live), Duration::from_secs(300));
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let same_as_after = |got: &[(u64, u64, Option<f64>, u64, u64)]| {
        assert_eq!(got.len(), 3 * 8, "8 episodes on each of the 3 checkpoints");
        for (a, b) in got.iter().zip(&expected) {
            // Every answer of a round came from its own checkpoint, so each episode is the one
            // the checkpoint gives alone: same seed, length and return (to the last float bits
            // that another batch size rounds differently).
            assert_eq!(
                a.4, a.0,
                "episode {a:?} answered by its round's checkpoint alone"
            );
            assert_eq!((a.0, a.1, a.3), (b.0, b.1, b.3), "{a:?} vs {b:?}");
            let (x, y) = (a.2.unwrap(), b.2.unwrap());
            assert!((x - y).abs() <= 1e-6 * y.abs().max(1.0), "{a:?} vs {b:?}");
        }
    };
    let got = curve(&live);
    same_as_after(&got);
    let c = &cells(&live)[0];
    assert_eq!(c.status, sweep::Status::Done);
    let cdir = live.join("cells").join(&c.id);
    for step in [100, 200, 300] {
        let round: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(cdir.join(format!("eval-{step}/eval/round.json")))
                .unwrap_or_else(|_| panic!("round.json of step {step}")),
        )
        .unwrap();
        let steps: u64 = got.iter().filter(|e| e.0 == step).map(|e| e.3).sum();
        assert_eq!(
            round["env_steps"].as_u64(),
            Some(steps),
            "step {step}: {round}"
        );
    }
    // The farm swapped in each checkpoint after its first, and timed each swap.
    let s: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(cdir.join("eval-live/eval/summary.json")).unwrap(),
    )
    .unwrap();
    let swapped: Vec<u64> = s["swaps"]
        .as_array()
        .unwrap()
        .iter()
        .map(|w| w["step"].as_u64().unwrap())
        .collect();
    let latency = s["swap_latency"].as_array().unwrap();
    assert!(
        !swapped.is_empty() && latency.len() == swapped.len(),
        "{}",
        s["swap_latency"]
    );
    for l in latency {
        let part = |k: &str| l[k].as_f64().unwrap();
        assert!(
            part("load_ms") > 0.0 && part("first_answer_ms") > 0.0,
            "{l}"
        );
        assert!(
            (part("waited_ms") + part("load_ms") + part("first_answer_ms") - part("total_ms"))
                .abs()
                < 1e-3,
            "{l}"
        );
    }
    // The learning curve: a point per checkpoint.
    let o = common::wt(&["report", live.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let curves = std::fs::read_to_string(live.join("curves.csv")).unwrap();
    for step in ["100", "200", "300"] {
        assert!(
            curves.lines().any(|l| l.split(',').any(|f| f == step)),
            "{curves}"
        );
    }

    // Killed once its first round is under way, then the same command again: the same episodes.
    let resumed = tmp.path().join("resumed");
    kill_when(
        start(&spec, &resumed),
        &resumed,
        "the first round under way",
        || curve(&resumed).iter().any(|e| e.0 == 100),
    );
    let o = finish(start(&spec, &resumed), Duration::from_secs(300));
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    same_as_after(&curve(&resumed));
}

#[test]
fn a_sweep_stopped_by_sigterm_counts_its_cells_and_names_the_command_that_resumes_it() {
    let tmp = tempfile::tempdir().unwrap();
    // Long enough to be in the policy's training when the signal comes, and ahead of any
    // scheduled resume point (`train.resume_every` = 500).
    let spec = spec(tmp.path(), 100_000);
    let dir = tmp.path().join("sweep");
    let child = start_with(&spec, &dir, &["--jobs", "2"]);
    let policy_logged = |c: &Path| {
        std::fs::read_to_string(c.join("run/train.jsonl"))
            .is_ok_and(|t| t.contains("\"model\":\"policy\""))
    };
    wait_for(
        Duration::from_secs(120),
        "a cell in its policy's training",
        || {
            std::fs::read_dir(dir.join("cells"))
                .into_iter()
                .flatten()
                .flatten()
                .any(|c| policy_logged(&c.path()))
                .then_some(())
        },
    );
    unsafe { libc::kill(child.id() as i32, libc::SIGTERM) };
    let o = finish(child, Duration::from_secs(60));
    let e = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(130), "{e}");
    assert!(
        e.contains(" interrupted (") && !e.contains(" failed ("),
        "the stopped cells are interrupted, not failed: {e}"
    );
    assert!(
        e.contains("of 4 cells are in")
            && e.contains(&format!(
                "`wt sweep run {} --dir {} --jobs 2`",
                spec.display(),
                dir.display()
            )),
        "{e}"
    );
    // The stopped cells say so, and from where they go on; none is left "running".
    let status = common::wt(&["sweep", "status", dir.to_str().unwrap()]);
    let text = String::from_utf8_lossy(&status.stdout);
    let interrupted = text.lines().filter(|l| l.contains(" interrupted ")).count();
    assert!(
        interrupted >= 1
            && text.contains(" 0 running, 0 failed, ")
            && text.contains("goes on from its resume point at policy step"),
        "the cell in its policy's training saved a resume point at the signal: {text}"
    );
}
