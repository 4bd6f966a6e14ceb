//! The `wt` command line on good and bad input: a clear message naming the file or key, a
//! non-zero exit, no panic, nothing half-written.

mod common;

use std::path::Path;

fn stderr(o: &std::process::Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn assert_user_error(o: &std::process::Output, needles: &[&str]) {
    let e = stderr(o);
    assert_eq!(o.status.code(), Some(1), "exit code for a user error: {e}");
    assert!(
        !e.contains("panicked") && !e.contains("RUST_BACKTRACE"),
        "no panic: {e}"
    );
    for n in needles {
        assert!(e.contains(n), "stderr names `{n}`: {e}");
    }
    // The chain is printed whole (`{:#}`): a cause that is in its error's message is not also
    // its source, so nothing is said twice.
    for line in e.lines().filter(|l| l.starts_with("error: ")) {
        let parts: Vec<&str> = line.split(": ").collect();
        assert!(
            parts.windows(2).all(|w| w[0] != w[1]),
            "a cause said twice: {line}"
        );
    }
}

#[test]
fn inspect_reports_the_hopper_slice() {
    let path = common::test_data().join("hopper-sac-best.hdf5");
    let o = common::wt(&["data", "inspect", path.to_str().unwrap(), "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let r: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    // data/test-slices/README.md: 14,160 transitions, 30 episodes, normalised max 98.1 for this slice
    assert_eq!(r["transitions"], 14_160);
    assert_eq!(r["trajectories"], 30);
    assert_eq!(r["obs_dim"], 11);
    assert_eq!(r["task"], "hopper");
    assert!(
        (r["normalised"][2].as_f64().unwrap() - 98.1).abs() < 0.05,
        "{r}"
    );
}

#[test]
fn missing_and_broken_input_files_are_rejected_with_their_name() {
    let dir = tempfile::tempdir().unwrap();
    let o = common::wt(&["data", "inspect", "/nonexistent/x.hdf5"]);
    assert_user_error(&o, &["/nonexistent/x.hdf5"]);
    let o = common::wt(&["sweep", "run", "/nonexistent/spec.toml"]);
    assert_user_error(&o, &["/nonexistent/spec.toml: No such file or directory"]);
    let bad = dir.path().join("hopper-bad.hdf5");
    std::fs::write(&bad, b"garbage").unwrap();
    let o = common::wt(&["data", "inspect", bad.to_str().unwrap()]);
    assert_user_error(&o, &["hopper-bad.hdf5", "cannot read HDF5"]);
}

#[test]
fn bad_config_overrides_are_rejected_with_the_key() {
    let o = common::wt(&["train", "--set", "train.stepz=3"]);
    assert_user_error(&o, &["train.stepz"]);
    let o = common::wt(&["train", "--set", "policy.heads=5"]);
    assert_user_error(&o, &["policy.heads"]);
    let o = common::wt(&["train", "--preset", "gpu9000"]);
    assert_user_error(&o, &["gpu9000", "cpu", "paper"]);
    let o = common::wt(&[
        "train",
        "--set",
        "policy.conditioning=\"global_goal\"",
        "--data",
        common::test_data()
            .join("hopper-sac-medium.hdf5")
            .to_str()
            .unwrap(),
    ]);
    assert_user_error(&o, &["policy.conditioning", "hopper"]);
}

/// Overrides that make `wt train` finish in a second or two.
const TINY: [&str; 11] = [
    "waypoint.hidden=32",
    "waypoint.layers=2",
    "waypoint.steps=10",
    "waypoint.batch=32",
    "policy.embed=32",
    "policy.heads=4",
    "policy.context=5",
    "train.steps=6",
    "train.batch=8",
    "train.log_every=3",
    "runtime.threads=1",
];

/// `wt train --quiet` on the medium slice into `run` with the tiny config, then `extra`
/// overrides (later `--set`s win).
fn tiny_train(run: &Path, extra: &[&str]) -> std::process::Output {
    tiny_train_on(
        &common::test_data().join("hopper-sac-medium.hdf5"),
        run,
        extra,
    )
}

/// [`tiny_train`] on `data`.
fn tiny_train_on(data: &Path, run: &Path, extra: &[&str]) -> std::process::Output {
    common::wt(&tiny_train_args(data, run, extra))
}

/// `wt train`'s arguments for [`tiny_train_on`].
fn tiny_train_args<'a>(data: &'a Path, run: &'a Path, extra: &[&'a str]) -> Vec<&'a str> {
    let mut args = vec![
        "train",
        "--quiet",
        "--data",
        data.to_str().unwrap(),
        "--out",
        run.to_str().unwrap(),
    ];
    for s in TINY.iter().copied().chain(extra.iter().copied()) {
        args.extend(["--set", s]);
    }
    args
}

#[test]
fn a_failed_train_leaves_no_checkpoint() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    let bad = dir.path().join("hopper-truncated.hdf5");
    let good = std::fs::read(common::test_data().join("hopper-sac-medium.hdf5")).unwrap();
    std::fs::write(&bad, &good[..good.len() / 2]).unwrap();
    let o = common::wt(&[
        "train",
        "--data",
        bad.to_str().unwrap(),
        "--out",
        run.to_str().unwrap(),
    ]);
    assert_user_error(&o, &["hopper-truncated.hdf5"]);
    assert!(!Path::new(&run).join("checkpoint").exists());
}

#[test]
fn a_train_that_diverges_mid_run_leaves_no_checkpoint() {
    // A learning rate of 1e30 is valid config (positive, finite), but Adam's first update moves
    // every weight by about 1e30, so the next loss overflows float32: training fails after the
    // run directory, its resolved config and the first log lines exist, which the truncated-file
    // case above (failing at load) never reaches.
    for (model, lr_key) in [("waypoint", "waypoint.lr"), ("policy", "train.lr")] {
        let dir = tempfile::tempdir().unwrap();
        let run = dir.path().join("run");
        let lr = format!("{lr_key}=1e30");
        let o = tiny_train(&run, &[&lr, "train.log_every=1", "train.save_every=0"]);
        assert_user_error(
            &o,
            &[&format!("{model} training diverged"), "non-finite", lr_key],
        );
        assert!(
            run.join("run.resolved.toml").is_file(),
            "{model}: the failure came after the run directory was made"
        );
        let left: Vec<_> = std::fs::read_dir(&run)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        // symlink_metadata: a dangling link counts too
        assert!(
            std::fs::symlink_metadata(run.join("checkpoint")).is_err(),
            "{model}: no checkpoint link: {left:?}"
        );
        assert!(
            !run.join("checkpoints").exists(),
            "{model}: no checkpoint directory, whole or half-written: {left:?}"
        );
        assert!(
            !run.join("train_summary.json").exists(),
            "{model}: no summary of a failed run"
        );
        // what was logged before the failure is whole JSON lines, and stops before the step named
        let text = std::fs::read_to_string(run.join("train.jsonl")).unwrap();
        let lines: Vec<serde_json::Value> = text
            .lines()
            .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("{model}: `{l}`: {e}")))
            .collect();
        assert!(
            !lines.is_empty(),
            "{model}: steps before the divergence were logged"
        );
        let e = stderr(&o);
        let failed_at: u64 = e
            .split("at step ")
            .nth(1)
            .and_then(|t| t.split(|c: char| !c.is_ascii_digit()).next())
            .and_then(|n| n.parse().ok())
            .unwrap_or_else(|| panic!("step in `{e}`"));
        assert!(
            failed_at >= 2,
            "{model}: the first step's loss is finite, the update breaks it: {e}"
        );
        let logged = lines
            .iter()
            .filter(|l| l["model"] == model)
            .map(|l| l["step"].as_u64().unwrap())
            .max();
        assert!(
            logged.is_none_or(|s| s < failed_at),
            "{model}: nothing logged at or after step {failed_at}: {text}"
        );
    }
}

#[test]
fn train_writes_a_complete_run_directory() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    let o = tiny_train(&run, &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        stdout.contains("waypoint val RMSE") && stdout.contains("policy val NLL"),
        "{stdout}"
    );
    let resolved: toml::Table =
        toml::from_str(&std::fs::read_to_string(run.join("run.resolved.toml")).unwrap()).unwrap();
    assert_eq!(resolved["train"]["steps"].as_integer(), Some(6));
    let lines: Vec<serde_json::Value> = std::fs::read_to_string(run.join("train.jsonl"))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert!(lines
        .iter()
        .any(|l| l["model"] == "waypoint" && l["val_rmse"].is_number()));
    assert_eq!(
        lines
            .iter()
            .filter(|l| l["model"] == "policy" && l["nll"].is_number())
            .count(),
        2
    );
    let side: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(run.join("checkpoint/checkpoint.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(side["policy"]["obs_dim"], 11);
    assert_eq!(side["slots"]["variant"], "waypoint_net");
    assert!(side["reward_scale"]["crtg_divisor"].as_f64().unwrap() >= 1000.0);
    assert!(side["dataset"]["fingerprint"]
        .as_str()
        .unwrap()
        .starts_with("sha256:"));
    assert!(std::fs::read_dir(run.join("checkpoints"))
        .unwrap()
        .all(|e| !e.unwrap().file_name().to_string_lossy().contains("tmp")));
    // the run directory is not reused
    let o = tiny_train(&run, &[]);
    assert_user_error(&o, &["already exists"]);
}

#[test]
fn bench_infer_rejects_nonsensical_flags() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    let o = tiny_train(&run, &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    let bench = |extra: &[&str]| {
        let mut args = vec!["bench", "infer", "--checkpoint", run.to_str().unwrap()];
        args.extend(extra);
        common::wt(&args)
    };
    // --iters 0 has no timings to take a median of
    for (flags, needles) in [
        (&["--iters", "0"][..], &["--iters", "at least 1"][..]),
        (&["--threads", "0"][..], &["--threads", "at least 1"][..]),
        (&["--batches", ""][..], &["--batches is empty"][..]),
        (&["--batches", "1,0,4"][..], &["--batches", "`0`"][..]),
        (
            &["--batches", "1,,4"][..],
            &["--batches", "empty entry"][..],
        ),
        (&["--batches", "two"][..], &["--batches", "`two`"][..]),
        (&["--precision", "fp16"][..], &["--precision", "`fp16`"][..]),
    ] {
        let o = bench(flags);
        assert_user_error(&o, needles);
    }
    // and sensible values still time every batch size asked for
    let o = bench(&["--iters", "2", "--batches", "1,3"]);
    assert!(o.status.success(), "{}", stderr(&o));
    // The rows under the table's header line.
    let rows: Vec<String> = String::from_utf8_lossy(&o.stdout)
        .lines()
        .skip_while(|l| !l.trim_start().starts_with("batch "))
        .skip(1)
        .map(|l| l.split_whitespace().next().unwrap_or("").to_string())
        .collect();
    assert_eq!(rows, ["1", "3"], "{}", String::from_utf8_lossy(&o.stdout));
}

#[test]
fn data_gen_rejects_bad_generator_keys() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("x.hdf5");
    let o = common::wt(&[
        "data",
        "gen",
        "pointmaze",
        "--out",
        out.to_str().unwrap(),
        "--set",
        "generate.maze=\"huge\"",
    ]);
    assert_user_error(&o, &["generate.maze"]);
    let o = common::wt(&[
        "data",
        "gen",
        "pointmaze",
        "--out",
        out.to_str().unwrap(),
        "--set",
        "generate.start_cells=[[0, 0]]",
    ]);
    assert_user_error(&o, &["generate.start_cells[0]", "wall"]);
    assert!(!out.exists(), "nothing written");
}

#[test]
fn data_gen_writes_a_dataset_that_inspect_reads() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("sub/pm.hdf5");
    common::gen_pointmaze(&out, &["steps=2000"]);
    let o = common::wt(&["data", "inspect", out.to_str().unwrap(), "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let r: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(r["task"], "pointmaze-large");
    assert_eq!(r["transitions"], 2000);
    assert_eq!(r["provenance"]["max_plan_cells"], 12);
    assert!(r["trajectories"].as_u64().unwrap() >= 3, "{r}");

    // `wt run` reuses a file at data.path, but not one made otherwise than its [generate] asks.
    let path = format!("data.path=\"{}\"", out.display());
    let o = common::wt(&[
        "run",
        "--set",
        &path,
        "--set",
        "generate.steps=2000",
        "--set",
        "generate.max_plan_cells=8",
    ]);
    assert_user_error(
        &o,
        &[
            "pm.hdf5",
            "generate.max_plan_cells = 12",
            "the config has 8",
        ],
    );
}

#[test]
fn a_training_uses_no_more_threads_than_the_cpus_it_may_run_on() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    let data = common::test_data().join("hopper-sac-medium.hdf5");
    let mut args = vec!["-c", "0", env!("CARGO_BIN_EXE_wt")];
    args.extend(tiny_train_args(&data, &run, &["runtime.threads=2"]));
    let o = std::process::Command::new("taskset")
        .args(&args)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        stderr(&o).contains(
            "runtime.threads = 2 but this process may use 1 CPU(s): training with 1 thread(s)"
        ),
        "{}",
        stderr(&o)
    );
}

#[test]
fn eval_takes_the_runs_own_farm_settings_unless_given_a_preset() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    let o = tiny_train(&run, &["farm.max_episode_steps=5"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let lengths = |out: &Path| -> Vec<u64> {
        common::farm::episodes(&out.join("eval"))
            .iter()
            .map(|e| e["length"].as_u64().unwrap())
            .collect()
    };
    let eval = |out: &Path, extra: &[&str]| {
        let mut args = vec![
            "eval",
            "--checkpoint",
            run.to_str().unwrap(),
            "--episodes",
            "4",
        ];
        args.extend(["--actors", "1", "--out", out.to_str().unwrap()]);
        args.extend(extra);
        common::wt(&args)
    };
    let own = dir.path().join("own");
    let o = eval(&own, &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("run.resolved.toml (the run's own"),
        "it says which config it took: {}",
        stderr(&o)
    );
    let own_lengths = lengths(&own);
    assert_eq!(own_lengths.len(), 4);
    assert!(
        own_lengths.iter().all(|&l| l <= 5),
        "the run's limit: {own_lengths:?}"
    );
    let preset = dir.path().join("preset");
    let o = eval(&preset, &["--preset", "cpu"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(!stderr(&o).contains("the run's own"));
    let task_lengths = lengths(&preset);
    assert!(
        task_lengths.iter().any(|&l| l > 5),
        "the task's own limit under --preset: {task_lengths:?}"
    );
}

#[test]
fn eval_rejects_bad_checkpoints_and_farm_keys() {
    let o = common::wt(&["eval", "--checkpoint", "/nonexistent/run"]);
    assert_user_error(&o, &["/nonexistent/run", "checkpoint.json"]);
    let o = common::wt(&[
        "eval",
        "--checkpoint",
        "/nonexistent/run",
        "--set",
        "farm.actorz=3",
    ]);
    assert_user_error(&o, &["farm.actorz"]);
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(
        dir.path().join("checkpoint.json"),
        "{\"format_version\": 99}",
    )
    .unwrap();
    let o = common::wt(&["eval", "--checkpoint", dir.path().to_str().unwrap()]);
    assert_user_error(&o, &["format version 99"]);
    for (set, needles) in [
        (
            "farm.placement=\"pinned\"",
            &["farm.placement", "`pinned`"][..],
        ),
        ("farm.envs_per_actor=0", &["farm.envs_per_actor"][..]),
        ("farm.precision=\"fp16\"", &["farm.precision", "`fp16`"][..]),
    ] {
        let o = common::wt(&["eval", "--checkpoint", "/nonexistent/run", "--set", set]);
        assert_user_error(&o, needles);
    }
}

#[test]
fn manual_waypoints_without_points_take_the_tasks_planned_path_and_are_recorded() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("umaze.hdf5");
    common::gen_pointmaze(&data, &["maze=\"umaze\"", "steps=1500"]);
    let run = dir.path().join("run");
    let o = tiny_train_on(&data, &run, &["policy.conditioning=\"manual_waypoints\""]);
    assert!(o.status.success(), "{}", stderr(&o));
    let expected = envs::EvalSpec::for_task("pointmaze-umaze")
        .unwrap()
        .manual_waypoints()
        .unwrap()
        .unwrap();
    assert!(!expected.is_empty());
    let resolved: toml::Table =
        toml::from_str(&std::fs::read_to_string(run.join("run.resolved.toml")).unwrap()).unwrap();
    let recorded: Vec<Vec<f32>> = resolved["policy"]["manual_waypoints"]
        .clone()
        .try_into()
        .unwrap();
    assert_eq!(recorded, expected, "run.resolved.toml");
    let side: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(run.join("checkpoint/checkpoint.json")).unwrap(),
    )
    .unwrap();
    let served: Vec<Vec<f32>> =
        serde_json::from_value(side["slots"]["manual_waypoints"].clone()).unwrap();
    assert_eq!(
        served, expected,
        "the checkpoint's slots, which the server uses"
    );

    // A task with no maze has no path to place them on: the key is named, nothing is made.
    let hopper = dir.path().join("hopper-run");
    let o = tiny_train(&hopper, &["policy.conditioning=\"manual_waypoints\""]);
    assert_user_error(&o, &["policy.manual_waypoints", "hopper"]);
    assert!(!hopper.exists());
}

#[test]
fn cuda_loads_its_backend_at_run_time_and_without_a_gpu_is_a_clear_error() {
    // Not linked: only a GPU machine pays for the CUDA libraries.
    let out = std::process::Command::new("ldd")
        .arg(env!("CARGO_BIN_EXE_wt"))
        .output()
        .expect("ldd runs");
    let ldd = String::from_utf8_lossy(&out.stdout);
    let torch_lib = ldd
        .lines()
        .find_map(|l| {
            l.split("=> ")
                .nth(1)?
                .split(" (")
                .next()?
                .strip_suffix("/libtorch_cpu.so")
        })
        .expect("wt links libtorch_cpu")
        .to_string();
    assert!(!ldd.contains("libtorch_cuda.so"), "{ldd}");

    let ldconfig = std::process::Command::new("ldconfig").arg("-p").output();
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    if ldconfig.is_ok_and(|o| String::from_utf8_lossy(&o.stdout).contains("libcuda.so.1")) {
        // A machine with a driver: `cuda` must then train there, and say so.
        let o = tiny_train(&run, &["runtime.device=\"cuda\""]);
        assert!(o.status.success(), "cuda with a driver: {}", stderr(&o));
        let summary: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(run.join("train_summary.json")).unwrap())
                .unwrap();
        assert!(
            summary["torch"].as_str().unwrap().contains("CUDA devices"),
            "{summary}"
        );
        return;
    }
    let o = tiny_train(&run, &["runtime.device=\"cuda\""]);
    assert_user_error(
        &o,
        &["runtime.device", "no CUDA device", "no NVIDIA driver"],
    );
    assert!(!run.exists(), "no run directory is left behind");
    // Asked to load the backend anyway, wt finds the torch's libtorch_cuda and loads it.
    if Path::new(&torch_lib).join("libtorch_cuda.so").exists() {
        let data = common::test_data().join("hopper-sac-medium.hdf5");
        let o = std::process::Command::new(env!("CARGO_BIN_EXE_wt"))
            .args([
                "train",
                "--quiet",
                "--set",
                "runtime.device=\"cuda\"",
                "--data",
            ])
            .arg(&data)
            .arg("--out")
            .arg(&run)
            .env("WT_CUDA", "1")
            .output()
            .expect("wt runs");
        assert_user_error(&o, &["runtime.device", "CUDA backend is loaded"]);
        assert!(!run.exists());
    }
}
