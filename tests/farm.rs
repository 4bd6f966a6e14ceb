//! The eval farm end to end, on real parts: tiny models trained on the repo's data, `wt eval`
//! with real actor processes over real iceoryx2 shared memory and real MuJoCo environments.
//! What a healthy farm produces; the same episodes from other layouts; the farm against the
//! authors'-style Python loop step by step; the same actions, bit for bit, from a fixed batch
//! shape; what the server refuses; hot swap, good and bad.
//! The crash and hang faults are in `farm_faults.rs`.

mod common;

use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::Duration;

use common::farm::*;

#[test]
fn four_actor_farm_on_hopper_writes_episodes_summary_and_latency() {
    let (dir, run) = tiny_hopper_run();
    let o = common::wt(&[
        "eval",
        "--checkpoint",
        run.to_str().unwrap(),
        "--actors",
        "4",
        "--episodes",
        "6",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));

    let eval = run.join("eval");
    let episodes = episodes(&eval);
    let seeds: Vec<u64> = by_seed(&episodes).into_keys().collect();
    assert_eq!(
        seeds,
        (1000..1006).collect::<Vec<_>>(),
        "every episode seed once"
    );
    let mut per_actor = [0; 4];
    for e in &episodes {
        per_actor[e["actor"].as_u64().unwrap() as usize] += 1;
        assert!(e["length"].as_u64().unwrap() >= 1);
        assert!(e["score"].as_f64().unwrap().is_finite());
        assert!(e.get("error").is_none(), "{e}");
        assert_eq!(e["model_version"], 10, "the checkpoint's step");
    }
    assert_eq!(per_actor, [2, 2, 1, 1], "seeds split over actors in order");

    let s = summary(&eval);
    assert_eq!(
        (
            s["episodes"].as_u64(),
            s["failed"].as_u64(),
            s["actors"].as_u64()
        ),
        (Some(6), Some(0), Some(4))
    );
    let scores: Vec<f64> = episodes
        .iter()
        .map(|e| e["score"].as_f64().unwrap())
        .collect();
    let mean = scores.iter().sum::<f64>() / 6.0;
    assert!(
        (s["score_mean"].as_f64().unwrap() - mean).abs() < 1e-9,
        "the mean of the episodes' scores"
    );
    assert_eq!(s["restarts"], serde_json::json!({"server": 0, "actors": 0}));
    let steps: u64 = episodes.iter().map(|e| e["length"].as_u64().unwrap()).sum();
    let batches: u64 = s["batch_sizes"]
        .as_array()
        .unwrap()
        .iter()
        .map(|b| b[0].as_u64().unwrap() * b[1].as_u64().unwrap())
        .sum();
    assert_eq!(batches, steps, "every env step was one answered request");
    // The bare env step's CPU time is there, and no more than its wall time.
    let t = &s["actor_us_per_step"];
    let (wall, cpu) = (
        t["python_step"].as_f64().unwrap(),
        t["python_step_cpu"].as_f64().unwrap(),
    );
    assert!(cpu > 0.0 && cpu <= wall * 1.01 + 1.0, "{t}");
    // So is each batch's CPU time on its serve loop's thread, at most its wall time.
    let (batch_wall, batch_cpu) = (&s["batch_compute_us"], &s["batch_cpu_us"]);
    for q in ["p50", "max"] {
        let (wall, cpu) = (
            batch_wall[q].as_f64().unwrap(),
            batch_cpu[q].as_f64().unwrap(),
        );
        assert!(
            cpu > 0.0 && cpu <= wall * 1.01 + 1.0,
            "{q}: {batch_cpu} against {batch_wall}"
        );
    }
    let processes = s["processes"].as_array().unwrap();
    assert_eq!(
        processes.len(),
        5,
        "the server and 4 actors, this farm's own"
    );
    for p in processes
        .iter()
        .filter(|p| p["process"].as_str().unwrap().starts_with("actor"))
    {
        assert_eq!(
            p["libtorch_mapped"], false,
            "actors never load libtorch: {p}"
        );
    }
    // The histogram file holds one round trip per env step.
    let hgrm = std::fs::read_to_string(eval.join("latency.hgrm")).unwrap();
    assert!(hgrm.contains(&format!("Total count = {steps}]")), "{hgrm}");

    // Two actors of three environments each: each environment in its own slot, and each seed's
    // episode as the single-environment actors ran it (same seed, same episode).
    let fat = dir.path().join("fat");
    two_actors_of_three_envs(&run, &fat, &[]);
    let fat_episodes = common::farm::episodes(&fat.join("eval"));
    let mut slots: Vec<(u64, u64)> = fat_episodes
        .iter()
        .map(|e| (e["actor"].as_u64().unwrap(), e["slot"].as_u64().unwrap()))
        .collect();
    slots.sort();
    assert_eq!(
        slots,
        [(0, 0), (0, 1), (0, 2), (1, 3), (1, 4), (1, 5)],
        "3 episodes per actor, one per environment"
    );
    assert_same_episodes(&by_seed(&episodes), &by_seed(&fat_episodes));

    // MuJoCo stepped from Rust in the actors: the same episodes as Gymnasium's `env.step`. One
    // request per batch on both sides, so that timing cannot change a batch's size and with it
    // the last bits of an action (which the hopper's dynamics would then grow).
    let one_by_one = |backend: &str| {
        let out = dir.path().join(format!("{backend}-batch1"));
        let set = format!("farm.env_backend={backend}");
        two_actors_of_three_envs(&run, &out, &["--set", "farm.max_batch=1", "--set", &set]);
        assert_eq!(summary(&out.join("eval"))["farm"]["env_backend"], backend);
        by_seed(&common::farm::episodes(&out.join("eval")))
    };
    assert_same_episodes(&one_by_one("gymnasium"), &one_by_one("mujoco"));

    // Two serve loops, each beside its actor on a CPU of its own: the same episodes, each loop
    // answering its own actor's every step.
    let paired = dir.path().join("paired");
    two_actors_of_three_envs(
        &run,
        &paired,
        &[
            "--set",
            "farm.serve_loops=2",
            "--set",
            "farm.placement=paired",
        ],
    );
    let paired_episodes = common::farm::episodes(&paired.join("eval"));
    assert_same_episodes(&by_seed(&episodes), &by_seed(&paired_episodes));
    let steps_of = |actor: u64| -> u64 {
        paired_episodes
            .iter()
            .filter(|e| e["actor"] == actor)
            .map(|e| e["length"].as_u64().unwrap())
            .sum()
    };
    let s = summary(&paired.join("eval"));
    assert_eq!(
        s["requests_by_loop"],
        serde_json::json!([steps_of(0), steps_of(1)]),
        "loop w answers actor w"
    );
    let w = &s["batches_waited"];
    assert_eq!(w["bound"], 1, "each loop's own 3 slots: 1 + (3 - 2) / 64");
    assert_eq!(w["within_bound"], true, "{w}");

    // Six slots in batches of two, all in one serve loop: FIFO batching answers every request
    // within the bound, and the server counted every answer.
    let small = dir.path().join("small-batches");
    two_actors_of_three_envs(
        &run,
        &small,
        &["--set", "farm.max_batch=2", "--set", "farm.placement=split"],
    );
    let s = summary(&small.join("eval"));
    let w = &s["batches_waited"];
    let steps: u64 = common::farm::episodes(&small.join("eval"))
        .iter()
        .map(|e| e["length"].as_u64().unwrap())
        .sum();
    let counted: u64 = w["counts"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c.as_u64().unwrap())
        .sum();
    assert_eq!(counted, steps, "one count per answered request: {w}");
    assert_eq!(w["bound"], 3, "1 + (6 - 2) / 2");
    assert!(
        w["max"].as_u64().unwrap() <= 3 && w["within_bound"] == true,
        "{w}"
    );
    assert!(s["batch_sizes"]
        .as_array()
        .unwrap()
        .iter()
        .all(|b| b[0].as_u64().unwrap() <= 2));
}

/// `wt eval` of `run` into `out`: 6 episodes on 2 actors of 3 envs each, then `extra` args.
fn two_actors_of_three_envs(run: &Path, out: &Path, extra: &[&str]) {
    let mut args = vec![
        "eval",
        "--checkpoint",
        run.to_str().unwrap(),
        "--actors",
        "2",
        "--episodes",
        "6",
        "--set",
        "farm.envs_per_actor=3",
        "--out",
        out.to_str().unwrap(),
    ];
    args.extend(extra);
    let o = common::wt(&args);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

#[test]
fn a_fixed_batch_shape_repeats_every_action_in_another_layout() {
    let (dir, run) = tiny_hopper_run();
    // Each loop serves 3 slots, so both layouts pad every forward to 3 rows; their batches
    // differ: one actor's 3 envs answer together, against 3 actors' envs as they arrive.
    let traced = |name: &str, layout: &[&str]| {
        let out = dir.path().join(name);
        let mut args = vec![
            "eval",
            "--checkpoint",
            run.to_str().unwrap(),
            "--episodes",
            "6",
            "--set",
            "farm.batch_shape=\"fixed\"",
            "--set",
            "farm.trace_steps=1000",
            // The guarantee as documented: fp32 (`auto` serves bf16 on a CPU with native bf16).
            "--set",
            "farm.precision=\"fp32\"",
            "--set",
            "farm.placement=\"paired\"",
            "--set",
            "farm.serve_loops=2",
            "--out",
            out.to_str().unwrap(),
        ];
        args.extend(layout);
        let o = common::wt(&args);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        assert_eq!(summary(&out.join("eval"))["farm"]["batch_shape"], "fixed");
        let mut by_seed: Vec<(u64, serde_json::Value)> = episodes(&out.join("eval"))
            .into_iter()
            .map(|e| (e["seed"].as_u64().unwrap(), e["trace"].clone()))
            .collect();
        by_seed.sort_by_key(|(seed, _)| *seed);
        by_seed
    };
    let fat = traced("fat", &["--actors", "2", "--set", "farm.envs_per_actor=3"]);
    let thin = traced("thin", &["--actors", "6", "--set", "farm.envs_per_actor=1"]);
    assert_eq!(fat.len(), 6);
    for ((seed, a), (seed2, b)) in fat.iter().zip(&thin) {
        assert_eq!(seed, seed2);
        let (a, b) = (a.as_array().unwrap(), b.as_array().unwrap());
        assert!(!a.is_empty());
        assert_eq!(a.len(), b.len(), "seed {seed}: steps");
        for (t, (x, y)) in a.iter().zip(b).enumerate() {
            assert_eq!(
                x["action"], y["action"],
                "seed {seed} step {t}: every bit of the action"
            );
        }
    }
}

#[test]
fn the_farm_binaries_link_only_what_they_need() {
    let ldd = |name: &str| {
        let o = Command::new("ldd")
            .arg(Path::new(env!("CARGO_BIN_EXE_wt")).with_file_name(name))
            .output()
            .unwrap();
        assert!(o.status.success());
        String::from_utf8_lossy(&o.stdout).into_owned()
    };
    let actor = ldd("wt-actor");
    assert!(
        actor.contains("libpython") && !actor.contains("libtorch") && !actor.contains("libc10"),
        "wt-actor: {actor}"
    );
    let server = ldd("wt-server");
    assert!(
        server.contains("libtorch") && !server.contains("libpython"),
        "wt-server: {server}"
    );
}

#[test]
fn checkpoint_sizes_that_do_not_fit_the_task_are_refused_before_any_actor_starts() {
    let (_dir, run) = tiny_hopper_run();
    // The sidecar's task renamed: an 11-wide hopper policy claiming to be walker2d (17).
    let sidecar = std::fs::canonicalize(run.join("checkpoint"))
        .unwrap()
        .join("checkpoint.json");
    let mut side: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&sidecar).unwrap()).unwrap();
    side["task"]["name"] = "walker2d".into();
    std::fs::write(&sidecar, serde_json::to_string(&side).unwrap()).unwrap();
    let o = common::wt(&[
        "eval",
        "--checkpoint",
        run.to_str().unwrap(),
        "--actors",
        "2",
        "--episodes",
        "2",
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("observation width 11") && err.contains("walker2d") && err.contains("17"),
        "{err}"
    );
    assert_eq!(
        err.matches("does not match task").count(),
        1,
        "the mismatch is said once: {err}"
    );
    assert!(
        !run.join("eval").exists(),
        "nothing started, nothing written"
    );
}

/// A request as an actor would send it to a hopper WT (omega = [ARTG, CRTG]), with `edit` applied.
fn request(
    slot: u32,
    actor: u32,
    seq: u64,
    obs: &[f32],
    edit: impl FnOnce(&mut shm_schema::ActRequest),
) -> shm_schema::ActRequest {
    let mut r = shm_schema::ActRequest::new(slot, actor, seq, true, obs, &[3.0, 1.0]).unwrap();
    edit(&mut r);
    r
}

#[test]
fn malformed_requests_get_error_replies_and_the_server_goes_on() {
    use iceoryx2::prelude::*;
    use shm_schema::{node_config, service_name, Service, Status};
    let (_dir, run) = tiny_hopper_run();
    let run_id = format!("test{}", std::process::id());
    /// Kills the server if the test fails before it stops it.
    struct Guard(std::process::Child);
    impl Drop for Guard {
        fn drop(&mut self) {
            let _ = self.0.kill();
            let _ = self.0.wait();
        }
    }
    let mut server = Guard(
        Command::new(std::path::Path::new(env!("CARGO_BIN_EXE_wt")).with_file_name("wt-server"))
            .args([
                "--checkpoint",
                run.to_str().unwrap(),
                "--run-id",
                &run_id,
                "--actors",
                "2",
                "--envs-per-actor",
                "2",
                "--loops",
                "2",
            ])
            .stdout(Stdio::piped())
            .spawn()
            .unwrap(),
    );
    let mut lines = BufReader::new(server.0.stdout.take().unwrap()).lines();
    assert_eq!(lines.next().unwrap().unwrap(), r#"{"wt":"ready"}"#);

    set_log_level(LogLevel::Error);
    let node = NodeBuilder::new()
        .config(&node_config(&run_id).unwrap())
        .create::<ipc::Service>()
        .unwrap();
    let name = |s| service_name(&run_id, s).unwrap();
    let act = node
        .service_builder(&name(Service::Act(0)).as_str().try_into().unwrap())
        .request_response::<shm_schema::ActRequest, shm_schema::ActResponse>()
        .open()
        .unwrap();
    let client = act.client_builder().create().unwrap();
    let wake = node
        .service_builder(&name(Service::ServerWake(0)).as_str().try_into().unwrap())
        .event()
        .open()
        .unwrap()
        .notifier_builder()
        .create()
        .unwrap();
    let ask = |r: shm_schema::ActRequest| {
        let pending = client.send_copy(r).unwrap();
        wake.notify().unwrap();
        let answer = wait_for(Duration::from_secs(10), "an answer", || {
            pending.receive().unwrap().map(|a| *a)
        });
        Status::from_u32(answer.status)
    };
    let obs = [0.1f32; 11];
    let cases = [
        (
            "an observation of the wrong length",
            request(0, 0, 0, &obs[..7], |_| {}),
            Status::BadLength,
        ),
        (
            "NaN in the observation",
            request(0, 0, 1, &obs, |r| r.obs[3] = f32::NAN),
            Status::NonFinite,
        ),
        (
            "another actor's slot",
            request(2, 0, 2, &obs, |_| {}),
            Status::UnknownSlot,
        ),
        (
            "a slot past the end",
            request(9, 0, 3, &obs, |_| {}),
            Status::UnknownSlot,
        ),
        (
            "an actor that does not exist",
            request(0, 5, 4, &obs, |_| {}),
            Status::UnknownActor,
        ),
        (
            "an actor of the other serve loop",
            request(2, 1, 7, &obs, |_| {}),
            Status::UnknownActor,
        ),
        (
            "an older protocol",
            request(0, 0, 5, &obs, |r| {
                r.protocol = shm_schema::PROTOCOL_VERSION - 1
            }),
            Status::ProtocolMismatch,
        ),
    ];
    for (what, r, expected) in cases {
        assert_eq!(ask(r), Some(expected), "{what}");
    }
    assert_eq!(
        ask(request(1, 0, 6, &obs, |_| {})),
        Some(Status::Ok),
        "the server goes on serving"
    );
    assert!(
        server.0.try_wait().unwrap().is_none(),
        "the server is still running"
    );
    unsafe { libc::kill(server.0.id() as i32, libc::SIGTERM) };
    let stats: control::ServerMessage = lines
        .map_while(Result::ok)
        .find_map(|l| control::from_line(&l))
        .unwrap();
    let control::ServerMessage::Stats(stats) = stats else {
        panic!("{stats:?}")
    };
    assert_eq!((stats.requests, stats.errors), (8, 7));
    assert_eq!(
        stats.requests_by_loop,
        [8, 0],
        "every request went to loop 0"
    );
    assert!(server.0.wait().unwrap().success());
    drop((client, act, wake, node));
    // This run id is not a farm's, so no farm would ever clean up after it: the test does.
    farm::shm::remove_run(&run_id);
    assert_eq!(
        shm_files(&shm_schema::file_prefix(&run_id)),
        0,
        "no iceoryx2 file left behind"
    );
}

#[test]
fn the_farm_acts_as_the_authors_loop_step_by_step_on_a_goal_task() {
    let dir = tempfile::tempdir().unwrap();
    // A name that says nothing: the task comes from the generator's `wt_task` attribute.
    let data = dir.path().join("generated.hdf5");
    common::gen_pointmaze(&data, &["maze=\"umaze\"", "steps=3000"]);
    let run = dir.path().join("run");
    tiny_run_with(&data, &run, &[]);
    let (steps, seed, n) = (100, 1000, 3);
    let o = common::wt(&[
        "eval",
        "--checkpoint",
        run.to_str().unwrap(),
        "--actors",
        "1",
        "--episodes",
        &n.to_string(),
        "--set",
        &format!("farm.trace_steps={steps}"),
        "--set",
        &format!("farm.seed={seed}"),
        // The authors' loop computes in fp32; `auto` would serve bf16 on a CPU with native bf16.
        "--set",
        "farm.precision=\"fp32\"",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let farm = episodes(&run.join("eval"));

    // farm.max_episode_steps cuts every episode there, in the env's time limit and the farm's.
    let cut = dir.path().join("cut");
    let o = common::wt(&[
        "eval",
        "--checkpoint",
        run.to_str().unwrap(),
        "--actors",
        "1",
        "--episodes",
        "2",
        "--set",
        "farm.max_episode_steps=17",
        "--out",
        cut.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let lengths: Vec<u64> = episodes(&cut.join("eval"))
        .iter()
        .map(|e| e["length"].as_u64().unwrap())
        .collect();
    assert_eq!(lengths.len(), 2);
    assert!(lengths.iter().all(|&l| l <= 17), "{lengths:?}");
    assert!(
        farm.iter().any(|e| e["length"].as_u64().unwrap() > 17),
        "the task's own limit lets some episode run past 17 steps"
    );

    let reference = dir.path().join("reference.jsonl");
    let o = Command::new(common::python())
        .arg(common::repo().join("python/reference_eval.py"))
        .args([
            run.to_str().unwrap(),
            &n.to_string(),
            &seed.to_string(),
            "1",
            "--trace",
            &steps.to_string(),
            reference.to_str().unwrap(),
        ])
        .current_dir(common::repo().join("python"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let mut compared = 0;
    for line in std::fs::read_to_string(&reference).unwrap().lines() {
        let r: serde_json::Value = serde_json::from_str(line).unwrap();
        let f = farm
            .iter()
            .find(|e| e["seed"] == r["seed"])
            .unwrap_or_else(|| panic!("seed {} in the farm", r["seed"]));
        let (ft, rt) = (
            f["trace"].as_array().unwrap(),
            r["trace"].as_array().unwrap(),
        );
        assert_eq!(
            ft.len(),
            rt.len().min(steps),
            "seed {}: steps traced",
            r["seed"]
        );
        for (t, (a, b)) in ft.iter().zip(rt).enumerate() {
            for key in ["state", "action"] {
                let (x, y) = (a[key].as_array().unwrap(), b[key].as_array().unwrap());
                assert_eq!(x.len(), y.len());
                for (u, v) in x.iter().zip(y) {
                    let (u, v) = (u.as_f64().unwrap(), v.as_f64().unwrap());
                    assert!(
                        (u - v).abs() <= 1e-4,
                        "seed {} step {t}: {key} {x:?} vs {y:?}",
                        r["seed"]
                    );
                }
            }
            compared += 1;
        }
    }
    assert!(compared >= 3 * 20, "compared {compared} steps");
}

/// Publishes `from` (a step directory) into `run` as `checkpoints/<name>` the way
/// `checkpoint::save` does: the directory, then an atomic rename of a new link over `checkpoint`.
fn publish(run: &Path, from: &Path, name: &str, spoil: impl FnOnce(&Path)) {
    let dest = run.join("checkpoints").join(name);
    std::fs::create_dir(&dest).unwrap();
    for f in std::fs::read_dir(from).unwrap() {
        let f = f.unwrap();
        std::fs::copy(f.path(), dest.join(f.file_name())).unwrap();
    }
    spoil(&dest);
    std::os::unix::fs::symlink(
        Path::new("checkpoints").join(name),
        run.join(".checkpoint.new"),
    )
    .unwrap();
    std::fs::rename(run.join(".checkpoint.new"), run.join("checkpoint")).unwrap();
}

#[test]
fn hot_swap_refuses_a_corrupt_checkpoint_and_takes_the_next_good_one() {
    let dir = tempfile::tempdir().unwrap();
    let data = common::test_data().join("hopper-sac-medium.hdf5");
    let run = dir.path().join("run");
    tiny_run_with(&data, &run, &[]); // serves step 10
                                     // Later checkpoints of the same model, as a learner would save them.
    let later = dir.path().join("later");
    tiny_run_with(&data, &later, &["train.steps=12", "train.save_every=6"]);
    let mut farm = start_eval(
        &run,
        &[
            "--actors",
            "2",
            "--episodes",
            "300",
            "--set",
            "farm.hot_swap=true",
            // Two serve loops, each with its own weights: each swaps, the farm hears it once.
            "--set",
            "farm.serve_loops=2",
        ],
        &[],
    );
    let stderr = common::farm::collect_stderr(&mut farm);
    let eval = run.join("eval");
    wait_for(Duration::from_secs(60), "the first episodes", || {
        (episodes_so_far(&eval) >= 2).then_some(())
    });
    // Step 6's files under a new name, its weights truncated on the way: the hash no longer matches.
    publish(
        &run,
        &later.join("checkpoints/step-000006"),
        "step-000011",
        |d| {
            let w = d.join("policy.safetensors");
            let bytes = std::fs::read(&w).unwrap();
            std::fs::write(&w, &bytes[..bytes.len() / 2]).unwrap();
        },
    );
    // The corrupt one must be seen (and refused) before the link moves on past it.
    wait_for(
        Duration::from_secs(60),
        "the farm to refuse step-000011",
        || {
            let t = stderr.lock().unwrap();
            (t.contains("not swapped in") && t.contains("step-000011")).then_some(())
        },
    );
    publish(
        &run,
        &later.join("checkpoints/step-000012"),
        "step-000012",
        |_| {},
    );
    let o = finish(farm, Duration::from_secs(120));
    assert!(o.status.success(), "{}", stderr.lock().unwrap());
    let versions: Vec<u64> = episodes(&eval)
        .iter()
        .map(|e| e["model_version"].as_u64().unwrap())
        .collect();
    assert!(
        versions.contains(&10) && versions.contains(&12),
        "episodes answered by both good checkpoints: {versions:?}"
    );
    assert!(!versions.contains(&6), "the corrupt one never answered");
    let s = summary(&eval);
    assert_eq!(
        s["swaps"].as_array().map(|a| a.len()),
        Some(1),
        "{}",
        s["swaps"]
    );
    assert_eq!(s["swaps"][0]["step"], 12);
    let refused = s["swap_errors"].as_array().unwrap();
    assert_eq!(refused.len(), 1, "{refused:?}");
    assert!(
        refused[0].as_str().unwrap().contains("step-000011"),
        "{refused:?}"
    );
}
