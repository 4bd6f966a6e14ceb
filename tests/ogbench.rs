//! OGBench end to end, on its real `ogbench` package: `python/ogbench_gen.py` makes PointMaze and
//! (through `wt data gen antmaze`) AntMaze datasets with OGBench's recipe, the `.npz` reader takes
//! them in, and the farm evaluates a policy trained on each on OGBench's own env and tasks.

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

use datasets::Format;
use datasets::{Dataset, TaskChoice};

/// `python/ogbench_gen.py` into `out` with these extra flags; panics with its stderr if it fails.
fn generate(out: &Path, flags: &[&str]) -> std::process::Output {
    Command::new(common::python())
        .arg(common::repo().join("python/ogbench_gen.py"))
        .args(["--out", out.to_str().unwrap()])
        .args(flags)
        .output()
        .expect("python runs")
}

/// A small stitch dataset: `episodes` of 101 steps on the medium maze, plus its `-val` file.
fn small_stitch(dir: &Path, episodes: usize, seed: u64) -> PathBuf {
    let out = dir.join("pointmaze-medium-stitch-v0.npz");
    let (episodes, seed) = (episodes.to_string(), seed.to_string());
    let o = generate(
        &out,
        &[
            "--maze",
            "medium",
            "--dataset",
            "stitch",
            "--episodes",
            &episodes,
            "--steps",
            "101",
            "--seed",
            &seed,
        ],
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    out
}

#[test]
fn the_recipe_gives_episodes_the_reader_splits_and_the_seed_repeats() {
    let dir = tempfile::tempdir().unwrap();
    let path = small_stitch(dir.path(), 10, 3);
    let d = Dataset::open(&path, TaskChoice::Auto).expect("the generated file opens");
    assert_eq!(d.format, Format::Ogbench);
    assert_eq!(
        d.task.name, "ogbench-pointmaze-medium",
        "told from the file name"
    );
    assert_eq!((d.obs_dim, d.act_dim, d.len()), (2, 2, 10 * 101));
    // OGBench's `terminals` end each episode: they are cuts here, not MDP endings.
    let traj = d.trajectories().unwrap();
    assert_eq!(traj.ranges.len(), 10);
    assert!(traj.ranges.iter().all(|r| r.len() == 101));
    assert!(d.terminals.iter().all(|t| !t) && d.rewards.iter().all(|&r| r == 0.0));
    // Actions are the noisy oracle's, clipped to [-1, 1], and OGBench's point moves by 0.2 x
    // action (away from walls, which stop it): row i's action is what took it to row i + 1.
    assert!(d.actions.iter().all(|a| a.abs() <= 1.0));
    let (mut free, mut moves) = (0, 0);
    for r in &traj.ranges {
        for i in r.start..r.end - 1 {
            let (a, b, act) = (d.obs(i), d.obs(i + 1), d.action(i));
            moves += 1;
            free += (0..2).all(|k| (b[k] - a[k] - 0.2 * act[k]).abs() < 0.01) as usize;
        }
    }
    assert!(
        free * 10 >= moves * 9,
        "{free} of {moves} steps moved by 0.2 x action"
    );
    // The stitch goal is 4 cells from the start: the point ends well away from where it began.
    let far = traj
        .ranges
        .iter()
        .filter(|r| {
            let (a, b) = (d.obs(r.start), d.obs(r.end - 1));
            ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt() > 8.0
        })
        .count();
    assert!(far >= 5, "{far} of 10 episodes travelled over 2 cells");
    // The extra 10% of episodes form the -val file.
    let val = Dataset::open(
        &dir.path().join("pointmaze-medium-stitch-v0-val.npz"),
        TaskChoice::Auto,
    )
    .unwrap();
    assert_eq!(val.len(), 101);

    let again = tempfile::tempdir().unwrap();
    let same = Dataset::open(&small_stitch(again.path(), 10, 3), TaskChoice::Auto).unwrap();
    assert_eq!(same.fingerprint(), d.fingerprint(), "same seed, same data");
    let other = tempfile::tempdir().unwrap();
    let differs = Dataset::open(&small_stitch(other.path(), 10, 4), TaskChoice::Auto).unwrap();
    assert_ne!(differs.fingerprint(), d.fingerprint());
}

#[test]
fn bad_npz_files_and_tasks_are_named() {
    let dir = tempfile::tempdir().unwrap();
    let write = |name: &str, arrays: &str| {
        let path = dir.path().join(name);
        let code = format!(
            "import numpy as np; np.savez({:?}, {arrays})",
            path.to_str().unwrap()
        );
        let o = Command::new(common::python())
            .args(["-c", &code])
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        path
    };
    let no_actions = write(
        "pointmaze-medium-stitch-v0.npz",
        "observations=np.zeros((4, 2), np.float32), terminals=np.array([0, 1, 0, 1], bool)",
    );
    let err = Dataset::open(&no_actions, TaskChoice::Auto)
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("missing key `actions`") && err.contains("pointmaze-medium-stitch-v0.npz"),
        "{err}"
    );

    let short = write(
        "pointmaze-large-navigate-v0.npz",
        "observations=np.zeros((4, 2), np.float32), actions=np.zeros((3, 2), np.float32), terminals=np.ones(4, bool)",
    );
    let err = Dataset::open(&short, TaskChoice::Auto)
        .unwrap_err()
        .to_string();
    assert!(err.contains("`actions`") && err.contains("4 rows"), "{err}");

    let unnamed = write(
        "mine.npz",
        "observations=np.zeros((4, 2), np.float32), actions=np.zeros((4, 2), np.float32), terminals=np.ones(4, bool)",
    );
    let err = Dataset::open(&unnamed, TaskChoice::Auto)
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("data.task") && err.contains("ogbench-pointmaze-medium"),
        "{err}"
    );
    let d = Dataset::open(&unnamed, "ogbench-pointmaze-large".parse().unwrap()).unwrap();
    assert_eq!(
        (d.task.name.as_str(), d.len()),
        ("ogbench-pointmaze-large", 4)
    );
    let err = Dataset::open(&unnamed, "pointmaze-large".parse().unwrap())
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("`pointmaze-large` cannot read an OGBench"),
        "{err}"
    );

    let not_zip = dir.path().join("pointmaze-medium-navigate-v0.npz");
    std::fs::write(&not_zip, b"not an archive").unwrap();
    let o = common::wt(&["data", "inspect", not_zip.to_str().unwrap()]);
    let e = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{e}");
    assert!(
        e.contains("cannot read .npz") && !e.contains("panicked"),
        "{e}"
    );

    let o = generate(
        &dir.path().join("x.hdf5"),
        &["--maze", "medium", "--dataset", "stitch"],
    );
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("ending in .npz"));
}

/// A tiny policy trained on `data` into `run` and evaluated for 5 episodes (one per OGBench task)
/// with `sets`: the eval directory, `success_by_task` as (task, episodes, successes), and the
/// eval's stdout.
fn five_task_eval(
    data: &Path,
    run: &Path,
    sets: &[&str],
) -> (PathBuf, Vec<(u64, u64, u64)>, String) {
    common::farm::tiny_run_with(data, run, &[]);
    let mut args = vec![
        "eval",
        "--checkpoint",
        run.to_str().unwrap(),
        "--episodes",
        "5",
    ];
    for s in sets {
        args.extend(["--set", s]);
    }
    let o = common::wt(&args);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let eval = run.join("eval");
    let summary = common::farm::summary(&eval);
    let by_task = summary["success_by_task"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| {
            let n = |i: usize| t[i].as_u64().unwrap();
            (n(0), n(1), n(2))
        })
        .collect();
    (
        eval,
        by_task,
        String::from_utf8_lossy(&o.stdout).into_owned(),
    )
}

#[test]
fn a_policy_trained_on_ogbench_data_is_evaluated_on_its_five_tasks() {
    let dir = tempfile::tempdir().unwrap();
    let data = small_stitch(dir.path(), 12, 0);
    let (eval, by_task, stdout) = five_task_eval(
        &data,
        &dir.path().join("run"),
        &["farm.envs_per_actor=3", "farm.trace_steps=3"],
    );
    // The summary gives each task's success, over its one episode.
    let episodes: Vec<(u64, u64)> = by_task.iter().map(|&(id, n, _)| (id, n)).collect();
    assert_eq!(episodes, (1..=5).map(|id| (id, 1)).collect::<Vec<_>>());
    assert!(stdout.contains("success by task      task1 "));
    let eps = common::farm::episodes(&eval);
    assert_eq!(eps.len(), 5);
    // Consecutive seeds run OGBench's tasks 1 to 5: five different goals, each near its cell.
    let goals = [[6, 6], [1, 6], [4, 2], [6, 1], [1, 1]];
    let mut seeds: Vec<u64> = eps.iter().map(|e| e["seed"].as_u64().unwrap()).collect();
    seeds.sort();
    assert_eq!(seeds.len(), 5);
    for e in &eps {
        let seed = e["seed"].as_u64().unwrap();
        let [row, col] = goals[(seed % 5) as usize];
        let goal = e["trace"][0]["target"].as_array().expect("traced target");
        let (gx, gy) = (goal[0].as_f64().unwrap(), goal[1].as_f64().unwrap());
        assert!(
            (gx - (4.0 * col as f64 - 4.0)).abs() <= 1.0
                && (gy - (4.0 * row as f64 - 4.0)).abs() <= 1.0,
            "seed {seed}: goal ({gx}, {gy}) vs cell ({row}, {col})"
        );
        let length = e["length"].as_u64().unwrap();
        assert!((1..=1000).contains(&length), "{e}");
        assert_eq!(
            e["success"].as_bool(),
            Some(length < 1000 || e["return"] == 1.0),
            "{e}"
        );
    }
}

/// A small antmaze stitch dataset of `wt data gen antmaze` (OGBench's recipe) in `dir`: 5 episodes
/// of 41 steps, stepped two envs at a time by `actor`.
fn small_ant_stitch(dir: &Path, actor: &Path, seed: u64) -> PathBuf {
    let o = common::wt(&[
        "data",
        "gen",
        "antmaze",
        "--kinds",
        "stitch",
        "--mazes",
        "medium",
        "--expert",
        actor.to_str().unwrap(),
        "--out-dir",
        dir.to_str().unwrap(),
        "--steps",
        "205",
        "--episode-steps",
        "41",
        "--envs",
        "2",
        "--seed",
        &seed.to_string(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    dir.join("antmaze-medium-stitch-v0.npz")
}

#[test]
fn the_ant_recipe_records_its_whole_state_and_a_policy_on_it_runs_the_five_tasks() {
    let dir = tempfile::tempdir().unwrap();
    // The recipe, not an expert, is tested: an actor of the expert's format, random weights.
    let actor = dir.path().join("actor.pt");
    common::random_ant_actor(&actor, 1.0);
    let path = small_ant_stitch(&dir.path().join("data"), &actor, 2);
    let d = Dataset::open(&path, TaskChoice::Auto).expect("the generated file opens");
    assert_eq!(
        d.task.name, "ogbench-antmaze-medium",
        "told from the file name"
    );
    assert_eq!((d.obs_dim, d.act_dim, d.len()), (29, 8, 5 * 41));
    let traj = d.trajectories().unwrap();
    assert_eq!(traj.ranges.len(), 5);
    assert!(d.actions.iter().all(|a| a.abs() <= 1.0));
    // The observation is the state before the step: qpos[..15] ++ qvel[..14], as the file's own
    // `qpos` and `qvel` record it; within an episode the ant moves less than 0.5 a step.
    let arrays = datasets::npz::read(&path).unwrap();
    let column = |key: &str| {
        let a = &arrays.iter().find(|(k, _)| k == key).unwrap().1;
        (a.values.to_f32().unwrap(), a.shape[1])
    };
    let ((qpos, np), (qvel, nv)) = (column("qpos"), column("qvel"));
    assert_eq!((np, nv), (15, 14));
    for i in 0..d.len() {
        let state = d.obs(i);
        assert_eq!(&state[..15], &qpos[i * 15..(i + 1) * 15], "row {i}");
        assert_eq!(&state[15..], &qvel[i * 14..(i + 1) * 14], "row {i}");
    }
    for r in &traj.ranges {
        for i in r.start..r.end - 1 {
            let (a, b) = (d.obs(i), d.obs(i + 1));
            assert!(
                ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt() < 0.5,
                "row {i}"
            );
        }
    }
    // Its coverage on OGBench's map (D4RL's, in the same frame): every row lands on the maze.
    let figure = dir.path().join("coverage.png");
    let o = common::wt(&[
        "data",
        "inspect",
        path.to_str().unwrap(),
        "--figure",
        figure.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(&std::fs::read(&figure).unwrap()[..4], b"\x89PNG");
    let svg = std::fs::read_to_string(figure.with_extension("svg")).unwrap();
    assert!(
        svg.contains("antmaze-medium-stitch-v0.npz: 205 transitions"),
        "{svg:.300}"
    );

    let again = tempfile::tempdir().unwrap();
    let same = Dataset::open(&small_ant_stitch(again.path(), &actor, 2), TaskChoice::Auto).unwrap();
    assert_eq!(same.fingerprint(), d.fingerprint(), "same seed, same data");
    let other = tempfile::tempdir().unwrap();
    let differs =
        Dataset::open(&small_ant_stitch(other.path(), &actor, 3), TaskChoice::Auto).unwrap();
    assert_ne!(differs.fingerprint(), d.fingerprint());

    // An expert of another body is refused by name, widths and all; OGBench has no umaze.
    let hopper = common::repo().join("data/experts/hopper/actor.pt");
    let o = common::wt(&[
        "data",
        "gen",
        "antmaze",
        "--kinds",
        "navigate",
        "--mazes",
        "large",
        "--expert",
        hopper.to_str().unwrap(),
        "--out-dir",
        dir.path().to_str().unwrap(),
    ]);
    let e = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{e}");
    assert!(
        e.contains("hopper/actor.pt") && e.contains("29 and 8") && !e.contains("panicked"),
        "{e}"
    );
    assert!(!dir.path().join("antmaze-large-navigate-v0.npz").exists());
    let o = common::wt(&[
        "data",
        "gen",
        "antmaze",
        "--kinds",
        "play,stitch",
        "--expert",
        actor.to_str().unwrap(),
    ]);
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(
        o.status.code() == Some(1) && e.contains("two different ants"),
        "{e}"
    );
    let o = common::wt(&[
        "data", "gen", "antmaze", "--kinds", "stitch", "--mazes", "umaze",
    ]);
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(
        o.status.code() == Some(1) && e.contains("medium and large"),
        "{e}"
    );

    // A policy trained on it is evaluated in OGBench's own ant maze, one episode per task.
    let (eval, by_task, _) = five_task_eval(
        &path,
        &dir.path().join("run"),
        &["farm.max_episode_steps=30"],
    );
    // No ant crosses the maze in 30 steps.
    assert_eq!(by_task, (1..=5).map(|id| (id, 1, 0)).collect::<Vec<_>>());
    let eps = common::farm::episodes(&eval);
    assert!(
        eps.iter().all(|e| e["length"].as_u64() == Some(30)),
        "{eps:?}"
    );
}
