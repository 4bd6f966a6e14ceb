//! The eval farm end to end: a tiny model trained on generated data, `wt eval` with 4 actor
//! processes over real iceoryx2 shared memory, real MuJoCo environments; the same episodes from
//! actors that step several environments each; and a farm whose actor or server is killed
//! reports it and exits instead of hanging.

mod common;

use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant};

fn tiny_run(data: &Path, dir: &Path) {
    tiny_run_with(data, dir, &[]);
}

/// `extra` settings come last, so they override the tiny defaults.
fn tiny_run_with(data: &Path, dir: &Path, extra: &[&str]) {
    let mut args = vec!["train".to_string(), "--quiet".into(), "--data".into(), data.display().to_string(), "--out".into(), dir.display().to_string()];
    let tiny = ["waypoint.hidden=32", "waypoint.layers=2", "waypoint.steps=20", "waypoint.batch=64", "policy.embed=32", "policy.heads=4", "policy.head=[24, 40]", "train.steps=10", "train.batch=16", "runtime.threads=1"];
    for s in tiny.iter().chain(extra) {
        args.extend(["--set".into(), s.to_string()]);
    }
    let o = Command::new(env!("CARGO_BIN_EXE_wt")).args(&args).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

#[test]
fn four_actor_farm_on_hopper_writes_episodes_summary_and_latency() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    tiny_run(&common::test_data().join("hopper-sac-medium.hdf5"), &run);
    let o = common::wt(&["eval", "--checkpoint", run.to_str().unwrap(), "--actors", "4", "--episodes", "6"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let table = String::from_utf8_lossy(&o.stdout);
    assert!(table.contains("round trip (us)") && table.contains("actor 3"), "{table}");

    let episodes: Vec<serde_json::Value> =
        std::fs::read_to_string(run.join("eval/episodes.jsonl")).unwrap().lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    assert_eq!(episodes.len(), 6);
    let mut seeds: Vec<u64> = episodes.iter().map(|e| e["seed"].as_u64().unwrap()).collect();
    seeds.sort();
    assert_eq!(seeds, (1000..1006).collect::<Vec<_>>(), "every episode seed once");
    let mut per_actor = [0; 4];
    for e in &episodes {
        per_actor[e["actor"].as_u64().unwrap() as usize] += 1;
        assert!(e["length"].as_u64().unwrap() >= 1);
        assert!(e["score"].as_f64().unwrap().is_finite());
        assert_eq!(e["model_version"], 10, "the checkpoint's step");
    }
    assert_eq!(per_actor, [2, 2, 1, 1]);

    let s: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(run.join("eval/summary.json")).unwrap()).unwrap();
    for key in ["episodes", "score_mean", "score_std", "success_rate", "steps_per_s", "actors"] {
        assert!(s.get(key).is_some(), "summary has {key}: {s}");
    }
    assert_eq!(s["episodes"], 6);
    assert_eq!(s["actors"], 4);
    let lat = &s["latency_us"];
    let (p50, p99, max) = (lat["p50"].as_f64().unwrap(), lat["p99"].as_f64().unwrap(), lat["max"].as_f64().unwrap());
    assert!(p50 > 0.0 && p50 <= p99 && p99 <= max, "{lat}");
    let steps: u64 = episodes.iter().map(|e| e["length"].as_u64().unwrap()).sum();
    let batches: u64 = s["batch_sizes"].as_array().unwrap().iter().map(|b| b[0].as_u64().unwrap() * b[1].as_u64().unwrap()).sum();
    assert_eq!(batches, steps, "every env step was one answered request");
    for p in s["processes"].as_array().unwrap() {
        if p["process"].as_str().unwrap().starts_with("actor") {
            assert_eq!(p["libtorch_mapped"], false, "actors never load libtorch: {p}");
        }
    }
    let hgrm = std::fs::read_to_string(run.join("eval/latency.hgrm")).unwrap();
    assert!(hgrm.contains("Percentile") && hgrm.contains("Total count"), "{hgrm}");

    // Two actors of three environments each: every seed once, each environment in its own slot,
    // and each seed's episode as the single-environment actors ran it (same seed, same episode).
    let fat = dir.path().join("fat");
    let o = common::wt(&["eval", "--checkpoint", run.to_str().unwrap(), "--actors", "2", "--episodes", "6", "--set", "farm.envs_per_actor=3", "--out", fat.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let fat_episodes: Vec<serde_json::Value> =
        std::fs::read_to_string(fat.join("eval/episodes.jsonl")).unwrap().lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    assert_eq!(fat_episodes.len(), 6);
    let mut slots: Vec<(u64, u64)> = fat_episodes.iter().map(|e| (e["actor"].as_u64().unwrap(), e["slot"].as_u64().unwrap())).collect();
    slots.sort();
    assert_eq!(slots, [(0, 0), (0, 1), (0, 2), (1, 3), (1, 4), (1, 5)], "3 episodes per actor, one per environment");
    for e in &fat_episodes {
        let single = episodes.iter().find(|s| s["seed"] == e["seed"]).unwrap();
        assert_eq!(single["length"], e["length"], "seed {}: {single} vs {e}", e["seed"]);
        let (a, b) = (single["return"].as_f64().unwrap(), e["return"].as_f64().unwrap());
        assert!((a - b).abs() <= 1e-6 * a.abs().max(1.0), "seed {}: return {a} vs {b}", e["seed"]);
    }
    let s: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(fat.join("eval/summary.json")).unwrap()).unwrap();
    assert_eq!((s["actors"].as_u64(), s["envs_per_actor"].as_u64()), (Some(2), Some(3)));
}

#[test]
fn the_actor_binary_does_not_link_libtorch() {
    let actor = Path::new(env!("CARGO_BIN_EXE_wt")).with_file_name("wt-actor");
    let o = Command::new("ldd").arg(&actor).output().unwrap();
    let libs = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success() && libs.contains("libpython"), "{libs}");
    assert!(!libs.contains("libtorch") && !libs.contains("libc10"), "{libs}");
}

/// Children of `pid` whose command name is `name`.
fn children(pid: u32, name: &str) -> Vec<u32> {
    let mut out = vec![];
    for e in std::fs::read_dir("/proc").unwrap().flatten() {
        let Ok(child) = e.file_name().to_string_lossy().parse::<u32>() else { continue };
        let Ok(stat) = std::fs::read_to_string(format!("/proc/{child}/stat")) else { continue };
        // pid (comm) state ppid ...
        let (Some(open), Some(close)) = (stat.find('('), stat.rfind(')')) else { continue };
        let comm = &stat[open + 1..close];
        let ppid: u32 = stat[close + 2..].split_whitespace().nth(1).and_then(|p| p.parse().ok()).unwrap_or(0);
        if ppid == pid && comm == name {
            out.push(child);
        }
    }
    out
}

/// Starts a long farm, SIGKILLs the child `pick` finds (given the farm's pid) once it exists and
/// `settle` has passed, and returns the farm's output; panics if the farm hangs.
fn farm_with_a_killed_child(pick: impl Fn(u32) -> Option<u32>, settle: Duration, what: &str) -> (tempfile::TempDir, std::process::Output) {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    tiny_run(&common::test_data().join("hopper-sac-medium.hdf5"), &run);
    let mut farm = Command::new(env!("CARGO_BIN_EXE_wt"))
        .args(["eval", "--checkpoint", run.to_str().unwrap(), "--actors", "2", "--episodes", "400"])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let deadline = Instant::now() + Duration::from_secs(60);
    let victim = loop {
        if let Some(pid) = pick(farm.id()) {
            break pid;
        }
        assert!(Instant::now() < deadline, "the farm never started its {what}");
        std::thread::sleep(Duration::from_millis(50));
    };
    std::thread::sleep(settle);
    unsafe { libc::kill(victim as i32, libc::SIGKILL) };
    let out = loop {
        if farm.try_wait().unwrap().is_some() {
            break farm.wait_with_output().unwrap();
        }
        assert!(Instant::now() < deadline, "the farm hung after its {what} was killed");
        std::thread::sleep(Duration::from_millis(50));
    };
    (dir, out)
}

#[test]
fn a_killed_actor_is_reported_and_the_farm_exits() {
    let (dir, o) = farm_with_a_killed_child(|farm| children(farm, "wt-actor").first().copied(), Duration::from_millis(300), "actor");
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains("actor") && err.contains("failed"), "{err}");
    assert!(!dir.path().join("run/eval/summary.json").exists(), "no summary from a failed farm");
}

#[test]
fn a_killed_server_is_reported_and_the_farm_exits() {
    // the server is the farm's `wt` child; kill it once the actors are running
    let server = |farm| children(farm, "wt").first().copied().filter(|_| !children(farm, "wt-actor").is_empty());
    let (_dir, o) = farm_with_a_killed_child(server, Duration::from_millis(500), "server");
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains("server"), "{err}");
}

#[test]
fn a_checkpoint_saved_while_the_farm_runs_is_swapped_in() {
    let dir = tempfile::tempdir().unwrap();
    let data = common::test_data().join("hopper-sac-medium.hdf5");
    let run = dir.path().join("run");
    tiny_run(&data, &run); // serves step 10
    // A later checkpoint of the same model (step 12 and every 6 steps), as a learner would save it.
    let later = dir.path().join("later");
    tiny_run_with(&data, &later, &["train.steps=12", "train.save_every=6"]);
    assert!(later.join("checkpoints/step-000006").is_dir(), "save_every writes intermediate checkpoints");
    let mut farm = Command::new(env!("CARGO_BIN_EXE_wt"))
        .args(["eval", "--checkpoint", run.to_str().unwrap(), "--actors", "2", "--episodes", "300", "--set", "farm.hot_swap=true"])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let deadline = Instant::now() + Duration::from_secs(90);
    while children(farm.id(), "wt-actor").is_empty() {
        assert!(Instant::now() < deadline, "the farm never started its actors");
        std::thread::sleep(Duration::from_millis(50));
    }
    std::thread::sleep(Duration::from_millis(1500));
    // Publish step 12 into the served run the way checkpoint::save does: the step directory,
    // then an atomic rename of a new link over `checkpoint`.
    let dest = run.join("checkpoints/step-000012");
    std::fs::create_dir(&dest).unwrap();
    for f in std::fs::read_dir(later.join("checkpoints/step-000012")).unwrap() {
        let f = f.unwrap();
        std::fs::copy(f.path(), dest.join(f.file_name())).unwrap();
    }
    std::os::unix::fs::symlink("checkpoints/step-000012", run.join(".checkpoint.new")).unwrap();
    std::fs::rename(run.join(".checkpoint.new"), run.join("checkpoint")).unwrap();
    let o = loop {
        if farm.try_wait().unwrap().is_some() {
            break farm.wait_with_output().unwrap();
        }
        assert!(Instant::now() < deadline, "the farm hung");
        std::thread::sleep(Duration::from_millis(50));
    };
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let versions: Vec<u64> =
        std::fs::read_to_string(run.join("eval/episodes.jsonl")).unwrap().lines().map(|l| serde_json::from_str::<serde_json::Value>(l).unwrap()["model_version"].as_u64().unwrap()).collect();
    assert!(versions.contains(&10) && versions.contains(&12), "episodes answered by both checkpoints: {versions:?}");
    let s: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(run.join("eval/summary.json")).unwrap()).unwrap();
    assert_eq!(s["swaps"].as_array().map(|a| a.len()), Some(1), "{}", s["swaps"]);
    assert_eq!(s["swaps"][0]["step"], 12);
    assert_eq!(s["swap_errors"].as_array().map(|a| a.len()), Some(0), "{}", s["swap_errors"]);
}
