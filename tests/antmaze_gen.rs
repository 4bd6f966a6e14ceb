//! `wt data gen antmaze` (`python/antmaze_gen.py`), D4RL's AntMaze recipe on the real `AntMaze_*-v4` envs: a small
//! dataset's layout (D4RL's keys and shapes, one timeout per episode, targets at the recipe's
//! goal cells), the same file for the same seed and another for another seed, and our D4RL
//! reader taking it back as an antmaze task in Gymnasium's frame; an ant that turns over ends its
//! episode there unless kept. The expert is an actor of `python/sac/experts.py`'s format with
//! random weights ([`common::random_ant_actor`]): the recipe, not the expert, is tested.

mod common;

use std::path::Path;

/// The one file of `wt data gen antmaze` into `out`, a directory.
fn generate(actor: &Path, out: &Path, seed: u64, extra: &[&str]) -> std::path::PathBuf {
    let seed = seed.to_string();
    let mut args = vec![
        "data",
        "gen",
        "antmaze",
        "--mazes",
        "medium",
        "--kinds",
        "play",
        "--expert",
        actor.to_str().unwrap(),
        "--out-dir",
        out.to_str().unwrap(),
        "--steps",
        "400",
        "--episode-steps",
        "200",
        "--envs",
        "2",
        "--seed",
        &seed,
    ];
    args.extend(extra);
    let o = common::wt(&args);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(
        String::from_utf8_lossy(&o.stdout).contains("normalised"),
        "the file's report is printed"
    );
    out.join("antmaze-medium-play.hdf5")
}

/// Every array of the file, flattened to f64, by key.
fn arrays(path: &Path) -> Vec<(String, Vec<f64>, Vec<usize>)> {
    common::hdf5_arrays(
        path,
        &[
            "observations",
            "actions",
            "rewards",
            "terminals",
            "timeouts",
            "infos/goal",
            "infos/qpos",
            "infos/qvel",
        ],
    )
}

#[test]
fn a_small_antmaze_dataset_has_d4rls_layout_repeats_per_seed_and_reads_back() {
    let dir = tempfile::tempdir().unwrap();
    let actor = dir.path().join("actor.pt");
    common::random_ant_actor(&actor, 1.0);
    let (a, b, c) = (
        dir.path().join("a"),
        dir.path().join("b"),
        dir.path().join("c"),
    );
    let (a, b, c) = (
        generate(&actor, &a, 3, &[]),
        generate(&actor, &b, 3, &[]),
        generate(&actor, &c, 4, &[]),
    );

    let got = arrays(&a);
    let shape = |k: &str| got.iter().find(|x| x.0 == k).unwrap().2.clone();
    let col = |k: &str| column(&got, k);
    assert_eq!(shape("observations"), [400, 29]);
    assert_eq!(shape("actions"), [400, 8]);
    assert_eq!(shape("infos/goal"), [400, 2]);
    assert_eq!(shape("infos/qpos"), [400, 15]);
    assert_eq!(
        timeouts(&col("timeouts")),
        [199, 399],
        "one timeout at each episode's last step"
    );
    assert!(
        col("actions").iter().all(|a| (-1.0..=1.0).contains(a)),
        "clipped"
    );
    // Each episode's target lies in one of the medium maze's goal cells, (2,6), (5,1), (6,5)
    // (Gymnasium's frame: x = (c + 0.5) 4 - 16, y = 16 - (r + 0.5) 4), within the reset noise.
    let goals = col("infos/goal");
    for ep in [0, 200] {
        let (x, y) = (goals[2 * ep], goals[2 * ep + 1]);
        let near = [(2, 6), (5, 1), (6, 5)].iter().any(|&(r, c): &(i32, i32)| {
            let (cx, cy) = ((c as f64 + 0.5) * 4.0 - 16.0, 16.0 - (r as f64 + 0.5) * 4.0);
            (x - cx).abs() <= 1.01 && (y - cy).abs() <= 1.01
        });
        assert!(near, "episode at row {ep}: target ({x}, {y})");
    }
    // observations = qpos[:15] ++ qvel[:14] (xy first), infos/qpos the state after the step:
    // row t's infos/qpos is row t + 1's observation, within an episode.
    let (obs, qpos) = (col("observations"), col("infos/qpos"));
    for t in [0, 57, 198] {
        assert_eq!(
            &obs[(t + 1) * 29..(t + 1) * 29 + 15],
            &qpos[t * 15..t * 15 + 15],
            "row {t}"
        );
    }

    assert_eq!(got, arrays(&b), "the same seed, the same file");
    assert_ne!(got, arrays(&c), "another seed, another file");

    let figure = dir.path().join("coverage.png");
    let o = common::wt(&[
        "data",
        "inspect",
        a.to_str().unwrap(),
        "--json",
        "--figure",
        figure.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let png = std::fs::read(&figure).unwrap();
    assert_eq!(&png[..4], b"\x89PNG", "the coverage figure is a PNG");
    let svg = std::fs::read_to_string(figure.with_extension("svg")).unwrap();
    assert!(
        svg.contains("antmaze-medium-play.hdf5: 400 transitions"),
        "its title names the file and counts the visits"
    );
    let r: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(r["task"], "antmaze-medium");
    assert_eq!(r["trajectories"], 2, "split on timeouts only");
    assert_eq!(r["obs_dim"], 29);
    let data = datasets::Dataset::open(&a, datasets::TaskChoice::Auto).unwrap();
    assert_eq!(data.ant_maze_frame(), tasks::Frame::Gymnasium);
    assert_eq!(data.provenance.as_ref().unwrap()["kind"], "play");
    // A dataset of a task without a maze has no coverage figure: a clear error, no file.
    let hopper = common::test_data().join("hopper-sac-medium.hdf5");
    let none = dir.path().join("hopper.png");
    let refused = common::wt(&[
        "data",
        "inspect",
        hopper.to_str().unwrap(),
        "--figure",
        none.to_str().unwrap(),
    ]);
    assert_eq!(refused.status.code(), Some(1));
    assert!(
        String::from_utf8_lossy(&refused.stderr).contains("has none"),
        "{}",
        String::from_utf8_lossy(&refused.stderr)
    );
    assert!(!none.exists());
}

/// The flattened values of array `key`.
fn column(arrays: &[(String, Vec<f64>, Vec<usize>)], key: &str) -> Vec<f64> {
    arrays.iter().find(|x| x.0 == key).unwrap().1.clone()
}

/// The rows that are timeouts.
fn timeouts(flags: &[f64]) -> Vec<usize> {
    flags
        .iter()
        .enumerate()
        .filter(|(_, &t)| t > 0.5)
        .map(|(i, _)| i)
        .collect()
}

/// The z component of the torso's z axis after row `t`'s step (below 0: turned over).
fn torso_up(qpos: &[f64], t: usize) -> f64 {
    let (x, y) = (qpos[t * 15 + 4], qpos[t * 15 + 5]);
    1.0 - 2.0 * (x * x + y * y)
}

#[test]
fn an_ant_that_turns_over_ends_its_episode_there_unless_kept() {
    let dir = tempfile::tempdir().unwrap();
    let actor = dir.path().join("actor.pt");
    common::random_ant_actor(&actor, 50.0);

    let ended = arrays(&generate(&actor, &dir.path().join("end"), 3, &[]));
    let (ends, qpos) = (
        timeouts(&column(&ended, "timeouts")),
        column(&ended, "infos/qpos"),
    );
    assert_eq!(qpos.len(), 400 * 15, "further episodes fill the file");
    assert_eq!(*ends.last().unwrap(), 399);
    assert!(ends.len() > 2, "episodes shorter than 200 steps: {ends:?}");
    let mut first = 0;
    for &end in &ends[..ends.len() - 1] {
        assert!(end - first < 199, "episode at rows {first}..={end}");
        assert!(torso_up(&qpos, end) < 0.0, "turned over at row {end}");
        assert!(
            (first..end).all(|t| torso_up(&qpos, t) >= 0.0),
            "upright before row {end}"
        );
        first = end + 1;
    }

    let kept = arrays(&generate(
        &actor,
        &dir.path().join("keep"),
        3,
        &["--keep-turned-over"],
    ));
    assert_eq!(
        timeouts(&column(&kept, "timeouts")),
        [199, 399],
        "as D4RL: 200 steps each"
    );
    let qpos = column(&kept, "infos/qpos");
    assert!(torso_up(&qpos, 199) < 0.0, "and the ant stays turned over");
}
