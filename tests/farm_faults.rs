//! The farm's fault matrix (docs/farm.md, "Faults"): each test breaks a real farm the way a user's
//! machine would (SIGKILL, SIGSTOP, signals, an environment gone bad, a full disk) and checks
//! that nothing is lost, nothing is counted twice, and nothing is left running or on /dev/shm.
//! Where a fault reruns episodes, the results are compared with an undisturbed run's. The
//! SIGKILLed farm whose files the next one must remove is in `farm_stale.rs`, a binary of its
//! own: a farm started by a test beside it would clean them up first.

mod common;

use std::path::Path;
use std::time::Duration;

use common::farm::*;

const LONG: Duration = Duration::from_secs(180);

/// An undisturbed run of `n` episodes into `out`.
fn baseline(run: &Path, out: &Path, n: usize) -> Vec<serde_json::Value> {
    let mut a = layout(n);
    a.extend(["--out".into(), out.display().to_string()]);
    let o = finish(start_eval(run, &args(&a), &[]), LONG);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    episodes(&out.join("eval"))
}

/// Runs `n` episodes into `out`, doing `fault` to the farm (given its pid) once `after`
/// episodes are on disk; returns its output.
fn disturbed(
    run: &Path,
    out: &Path,
    n: usize,
    after: usize,
    extra: &[&str],
    fault: impl FnOnce(u32),
) -> std::process::Output {
    let mut a = layout(n);
    a.extend(["--out".into(), out.display().to_string()]);
    a.extend(extra.iter().map(|s| s.to_string()));
    let farm = start_eval(run, &args(&a), &[]);
    let eval = out.join("eval");
    wait_for(LONG, "the first episodes", || {
        (episodes_so_far(&eval) >= after).then_some(())
    });
    fault(farm.id());
    finish(farm, LONG)
}

#[test]
fn a_killed_actor_is_restarted_and_its_episodes_rerun_with_the_same_seeds() {
    let (dir, run) = tiny_hopper_run();
    let clean = baseline(&run, &dir.path().join("clean"), 60);
    let out = dir.path().join("killed");
    let o = disturbed(&run, &out, 60, 4, &[], |farm| {
        let a = wait_for(LONG, "actor 0", || actor(farm, 0));
        unsafe { libc::kill(a as i32, libc::SIGKILL) };
    });
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_same_episodes(&by_seed(&clean), &by_seed(&episodes(&out.join("eval"))));
    let s = summary(&out.join("eval"));
    assert_eq!(s["restarts"], serde_json::json!({"server": 0, "actors": 1}));
    assert!(
        s["incidents"][0].as_str().unwrap().contains("actor 0")
            && s["incidents"][0].as_str().unwrap().contains("SIGKILL"),
        "{}",
        s["incidents"]
    );
}

#[test]
fn a_stopped_actor_misses_its_heartbeat_and_is_restarted() {
    let (dir, run) = tiny_hopper_run();
    let out = dir.path().join("stopped");
    let o = disturbed(
        &run,
        &out,
        60,
        4,
        &["--set", "farm.heartbeat_timeout_s=3"],
        |farm| {
            let a = wait_for(LONG, "actor 1", || actor(farm, 1));
            unsafe { libc::kill(a as i32, libc::SIGSTOP) };
        },
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let seeds: Vec<u64> = by_seed(&episodes(&out.join("eval"))).into_keys().collect();
    assert_eq!(
        seeds,
        (1000..1060).collect::<Vec<_>>(),
        "nothing lost, nothing twice"
    );
    let s = summary(&out.join("eval"));
    assert_eq!(s["restarts"]["actors"], 1);
    assert!(
        s["incidents"][0].as_str().unwrap().contains("no heartbeat"),
        "{}",
        s["incidents"]
    );
}

#[test]
fn a_killed_server_is_restarted_and_its_episodes_in_flight_rerun() {
    let (dir, run) = tiny_hopper_run();
    let clean = baseline(&run, &dir.path().join("clean"), 60);
    let out = dir.path().join("killed");
    let o = disturbed(&run, &out, 60, 4, &[], |farm| {
        let s = wait_for(LONG, "the server", || {
            children(farm, "wt-server").first().copied()
        });
        unsafe { libc::kill(s as i32, libc::SIGKILL) };
    });
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_same_episodes(&by_seed(&clean), &by_seed(&episodes(&out.join("eval"))));
    let s = summary(&out.join("eval"));
    assert_eq!(s["restarts"]["server"], 1, "{}", s["incidents"]);
}

#[test]
fn sigint_and_sigterm_stop_the_children_and_keep_what_finished() {
    for (signal, name) in [(libc::SIGINT, "SIGINT"), (libc::SIGTERM, "SIGTERM")] {
        let (dir, run) = tiny_hopper_run();
        let out = dir.path().join("out");
        let mut kids = vec![];
        let o = disturbed(&run, &out, 400, 3, &[], |farm| {
            kids = children(farm, "wt-actor")
                .into_iter()
                .chain(children(farm, "wt-server"))
                .collect();
            unsafe { libc::kill(farm as i32, signal) };
        });
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(130), "{name}: {err}");
        assert!(
            err.contains("interrupted") && err.contains("--resume"),
            "{name}: {err}"
        );
        assert!(
            kids.iter().all(|&k| !exists(k)),
            "{name}: every child stopped"
        );
        let eval = out.join("eval");
        let s = summary(&eval);
        assert_eq!(s["interrupted"], true, "{name}");
        let n = episodes(&eval).len();
        assert!((3..400).contains(&n), "{name}: {n} episodes kept");
        assert_eq!(
            s["episodes"].as_u64(),
            Some(n as u64),
            "{name}: the summary counts what was kept"
        );
    }
}

#[test]
fn an_env_that_returns_nan_or_raises_fails_only_its_episode_and_a_stray_print_is_logged() {
    let (dir, run) = tiny_hopper_run();
    let out = dir.path().join("out");
    let faults = [("WT_FAULTS", "nan_obs@1002:3,raise@1005:1,print@1006:2")];
    let a = [
        "--actors",
        "2",
        "--episodes",
        "8",
        "--out",
        out.to_str().unwrap(),
    ];
    let o = finish(start_eval(&run, &a, &faults), LONG);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let eps = by_seed(&episodes(&out.join("eval")));
    assert_eq!(eps.len(), 8, "every seed recorded");
    let nan = eps[&1002].2.clone().expect("seed 1002 failed");
    assert!(
        nan.contains("NonFinite"),
        "the server refused the NaN state: {nan}"
    );
    let raised = eps[&1005].2.clone().expect("seed 1005 failed");
    assert!(
        raised.contains("RuntimeError") && raised.contains("step 1"),
        "{raised}"
    );
    assert!(
        eps.iter()
            .filter(|(s, _)| **s != 1002 && **s != 1005)
            .all(|(_, e)| e.2.is_none()),
        "the other episodes completed"
    );
    let log = std::fs::read_to_string(out.join("eval/farm.log")).unwrap();
    assert!(
        log.contains("[actor 1 stdout] a stray line from python"),
        "a stray line is logged, not fatal: {log}"
    );
    assert_eq!(eps[&1002].0, 4, "the NaN came with the 4th step's state");
    let s = summary(&out.join("eval"));
    assert_eq!(s["failed"], 2);
    assert_eq!(
        s["restarts"],
        serde_json::json!({"server": 0, "actors": 0}),
        "an episode's failure restarts nothing"
    );
    let scores: Vec<f64> = episodes(&out.join("eval"))
        .iter()
        .filter(|e| e.get("error").is_none())
        .map(|e| e["score"].as_f64().unwrap())
        .collect();
    let mean = scores.iter().sum::<f64>() / scores.len() as f64;
    assert!(
        (s["score_mean"].as_f64().unwrap() - mean).abs() < 1e-9,
        "failed episodes are left out of the mean"
    );
}

#[test]
#[ignore = "mounts a tmpfs, which needs root: scripts/test.sh runs it as root (CI does)"]
fn a_full_disk_gives_a_clear_error_and_what_was_written_stays_parseable() {
    assert_eq!(
        unsafe { libc::geteuid() },
        0,
        "this test mounts a small tmpfs and needs root"
    );
    let (dir, run) = tiny_hopper_run();
    let disk = dir.path().join("disk");
    std::fs::create_dir(&disk).unwrap();
    let mount = std::process::Command::new("mount")
        .args(["-t", "tmpfs", "-o", "size=64k", "tmpfs"])
        .arg(&disk)
        .status()
        .unwrap();
    assert!(mount.success(), "mount a 64 KiB tmpfs");
    // Leave four pages: farm.json, farm.log, and a page or two of episodes.
    std::fs::write(disk.join("filler"), vec![0u8; 48 * 1024]).unwrap();
    let out = disk.join("out");
    let o = finish(
        start_eval(
            &run,
            &[
                "--actors",
                "2",
                "--episodes",
                "400",
                "--out",
                out.to_str().unwrap(),
            ],
            &[],
        ),
        LONG,
    );
    let result = std::panic::catch_unwind(|| {
        let err = String::from_utf8_lossy(&o.stderr).into_owned();
        assert_eq!(o.status.code(), Some(1), "{err}");
        assert!(
            err.contains("No space left on device") && err.contains("episodes.jsonl"),
            "{err}"
        );
        let eps = episodes(&out.join("eval"));
        assert!(
            !eps.is_empty() && eps.len() < 400,
            "{} episodes kept",
            eps.len()
        );
        by_seed(&eps);
    });
    let _ = std::process::Command::new("umount").arg(&disk).status();
    if let Err(panic) = result {
        std::panic::resume_unwind(panic);
    }
}
