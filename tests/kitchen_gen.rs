//! `wt data gen kitchen` (`python/kitchen_gen.py`), the scripted Franka on the real
//! `FrankaKitchen-v1`: a small dataset's layout (D4RL's kitchen keys and shapes, the 60-wide state
//! the farm's kitchen env reads, one terminal per demo, no timeouts), the demonstrator doing the
//! tasks it is scripted for (the env's own task check), the same file for the same seed and
//! another for another seed, and our D4RL reader taking it back as the kitchen task.

mod common;

use std::path::{Path, PathBuf};

/// `wt data gen kitchen --kinds complete` into `out`, a directory, with `extra` arguments.
fn gen_kitchen(out: &Path, extra: &[&str]) -> std::process::Output {
    let mut args = vec![
        "data",
        "gen",
        "kitchen",
        "--kinds",
        "complete",
        "--out-dir",
        out.to_str().unwrap(),
    ];
    args.extend(extra);
    common::wt(&args)
}

/// The one file of `wt data gen kitchen --kinds complete` into `out`.
fn generate(out: &Path, seed: u64, demos: u64) -> PathBuf {
    let (seed, demos) = (seed.to_string(), demos.to_string());
    let o = gen_kitchen(out, &["--demos", &demos, "--seed", &seed]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(
        String::from_utf8_lossy(&o.stdout).contains("normalised"),
        "the file's report is printed"
    );
    out.join("kitchen-complete.hdf5")
}

const KEYS: [&str; 7] = [
    "observations",
    "actions",
    "rewards",
    "terminals",
    "timeouts",
    "infos/tasks_done",
    "infos/qpos",
];

#[test]
fn a_small_kitchen_dataset_has_d4rls_layout_does_its_tasks_repeats_per_seed_and_reads_back() {
    let dir = tempfile::tempdir().unwrap();
    let a = generate(&dir.path().join("a"), 1, 2);
    let b = generate(&dir.path().join("b"), 1, 2);
    let c = generate(&dir.path().join("c"), 2, 2);

    let got = common::hdf5_arrays(&a, &KEYS);
    let find = |k: &str| got.iter().find(|x| x.0 == k).unwrap();
    let rows = find("actions").2[0];
    assert_eq!(find("observations").2, [rows, 60]);
    assert_eq!(find("actions").2, [rows, 9]);
    assert_eq!(find("infos/qpos").2, [rows, 30]);
    let terminals: Vec<usize> = (0..rows)
        .filter(|&i| find("terminals").1[i] > 0.5)
        .collect();
    assert_eq!(terminals.len(), 2, "one terminal per demo: {terminals:?}");
    assert_eq!(*terminals.last().unwrap(), rows - 1);
    assert!(
        find("timeouts").1.iter().all(|&t| t == 0.0),
        "D4RL's kitchen has none"
    );
    assert!(
        find("actions").1.iter().all(|a| (-1.0..=1.0).contains(a)),
        "clipped"
    );
    // The state: robot positions 0..9 and object positions 9..30, as qpos had them before the
    // step (the env's readings add noise of about 1e-3); the goal part is the four tasks' goals.
    let (obs, qpos) = (&find("observations").1, &find("infos/qpos").1);
    for t in [0, rows / 2, rows - 1] {
        for j in 0..30 {
            let (o, q) = (obs[t * 60 + j], qpos[t * 30 + j]);
            assert!((o - q).abs() < 0.02, "row {t}, entry {j}: {o} vs {q}");
        }
        let goal = &obs[t * 60 + 30..t * 60 + 60];
        assert!((goal[22] + 0.75).abs() < 1e-6, "microwave goal");
        assert!((goal[19] - 0.37).abs() < 1e-6, "slide cabinet goal");
        assert_eq!(goal[0], 0.0, "the robot's entries of the goal are zero");
    }
    // The demonstrator does what it is scripted for: in each demo the env's own check counts
    // the tasks done, the count never falls, and a `complete` demo ends with all four.
    let done = &find("infos/tasks_done").1;
    assert_eq!(done, &find("rewards").1, "rewards = tasks done so far");
    let starts = [0, terminals[0] + 1];
    for (s, e) in starts.into_iter().zip(terminals.iter().copied()) {
        assert_eq!(done[s], 0.0, "demo from row {s} starts with none done");
        assert!(done[s..=e].windows(2).all(|w| w[1] >= w[0]));
        assert_eq!(done[e], 4.0, "demo from row {s} ends with all four done");
    }

    assert_eq!(
        got,
        common::hdf5_arrays(&b, &KEYS),
        "the same seed, the same file"
    );
    assert_ne!(
        got,
        common::hdf5_arrays(&c, &KEYS),
        "another seed, another file"
    );

    let o = common::wt(&["data", "inspect", a.to_str().unwrap(), "--json"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let r: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(r["task"], "kitchen");
    assert_eq!(r["trajectories"], 2, "split on terminals");
    assert_eq!(r["obs_dim"], 60);
    let data = datasets::Dataset::open(&a, datasets::TaskChoice::Auto).unwrap();
    let provenance = data.provenance.as_ref().unwrap();
    assert_eq!(provenance["kind"], "complete");
    assert_eq!(provenance["demos"], 2);
    assert!(provenance["demos_discarded"].is_u64());
}

#[test]
fn a_bad_kitchen_request_is_refused_before_any_file() {
    let dir = tempfile::tempdir().unwrap();
    let o = gen_kitchen(dir.path(), &["--action-noise=-1"]);
    assert_eq!(o.status.code(), Some(1));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("--action-noise -1"), "{err}");
    assert!(!dir.path().join("kitchen-complete.hdf5").exists());
}
