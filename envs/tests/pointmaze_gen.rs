//! The maze2d generator end to end on the real PointMaze env: config checks, file layout, segment
//! rules, reproducibility and that the controller actually reaches its goals.

use std::path::Path;

use envs::{generate, generate_with_progress, Cell, GenError, Maze, PointMazeGenConfig};

fn config(toml_table: &str) -> PointMazeGenConfig {
    toml::from_str(toml_table).unwrap_or_else(|e| panic!("{e}\n{toml_table}"))
}

const BASE: &str = r#"
maze = "large"
steps = 600
seed = 1
action_noise = 0.5
start_cells = "all"
goal_cells = "all"
max_plan_cells = 4
max_segment_steps = 400
"#;

/// BASE with the lines for the given keys replaced.
fn with(overrides: &[(&str, &str)]) -> String {
    BASE.lines()
        .map(|line| {
            let key = line.split('=').next().unwrap_or("").trim();
            match overrides.iter().find(|(k, _)| *k == key) {
                Some((k, v)) => format!("{k} = {v}"),
                None => line.to_string(),
            }
        })
        .collect::<Vec<_>>()
        .join("\n")
}

fn field_of(err: GenError) -> String {
    match err {
        GenError::Config { field, .. } => field,
        other => panic!("expected a config error, got {other}"),
    }
}

#[test]
fn config_errors_name_the_field() {
    let cases: &[(&[(&str, &str)], &str)] = &[
        (&[("maze", r#""huge""#)], "generate.maze"),
        (&[("steps", "0")], "generate.steps"),
        (&[("action_noise", "-0.1")], "generate.action_noise"),
        (&[("action_noise", "nan")], "generate.action_noise"),
        (&[("max_segment_steps", "0")], "generate.max_segment_steps"),
        (
            &[("start_cells", "[[1, 1], [1, 2], [0, 0]]")],
            "generate.start_cells[2]",
        ),
        (
            &[("goal_cells", "[[1, 1], [9, 1]]")],
            "generate.goal_cells[1]",
        ),
        (&[("goal_cells", "[[1, -1]]")], "generate.goal_cells[0]"),
        (&[("start_cells", "[]")], "generate.start_cells"),
        (
            &[("start_cells", "[[1, 1]]"), ("goal_cells", "[[7, 9]]")],
            "generate.max_plan_cells",
        ),
        (
            &[
                ("start_cells", "[[1, 1]]"),
                ("goal_cells", "[[1, 1]]"),
                ("max_plan_cells", "0"),
            ],
            "generate.goal_cells",
        ),
    ];
    for (overrides, field) in cases {
        let cfg = config(&with(overrides));
        let err = cfg.validate().unwrap_err();
        let msg = err.to_string();
        assert!(msg.contains(field), "{overrides:?}: {msg}");
        assert_eq!(&field_of(err), field);
    }
    // The generator checks before it starts Python or touches the output.
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("never.hdf5");
    assert!(generate(&config(&with(&[("steps", "0")])), &out).is_err());
    assert!(!out.exists());

    // Shape errors come from parsing, and say what is expected.
    let err =
        toml::from_str::<PointMazeGenConfig>(&with(&[("start_cells", r#""some""#)])).unwrap_err();
    assert!(
        err.to_string()
            .contains(r#""all" or a list of [row, col] pairs"#),
        "{err}"
    );
    let err = toml::from_str::<PointMazeGenConfig>(&format!("{BASE}\nnoise = 1.0\n")).unwrap_err();
    assert!(err.to_string().contains("noise"), "{err}");

    config(BASE).validate().unwrap();
}

/// The arrays of a generated file, read back.
struct Data {
    observations: Vec<f32>,
    actions: Vec<f32>,
    rewards: Vec<f32>,
    terminals: Vec<bool>,
    timeouts: Vec<bool>,
    goal: Vec<f32>,
    qpos: Vec<f32>,
    qvel: Vec<f32>,
}

fn read(path: &Path, rows: usize) -> Data {
    let f = hdf5::File::open(path).unwrap();
    let shape = |key: &str| f.dataset(key).unwrap().shape();
    for (key, width) in [
        ("observations", 4),
        ("actions", 2),
        ("infos/goal", 2),
        ("infos/qpos", 2),
        ("infos/qvel", 2),
    ] {
        assert_eq!(shape(key), vec![rows, width], "{key}");
    }
    for key in ["rewards", "terminals", "timeouts"] {
        assert_eq!(shape(key), vec![rows], "{key}");
    }
    let floats = |key: &str| f.dataset(key).unwrap().read_raw::<f32>().unwrap();
    let flags = |key: &str| f.dataset(key).unwrap().read_raw::<bool>().unwrap();
    Data {
        observations: floats("observations"),
        actions: floats("actions"),
        rewards: floats("rewards"),
        terminals: flags("terminals"),
        timeouts: flags("timeouts"),
        goal: floats("infos/goal"),
        qpos: floats("infos/qpos"),
        qvel: floats("infos/qvel"),
    }
}

/// Row ranges of the segments: each ends at a `timeouts` row, the last may be an unfinished tail.
fn segments(timeouts: &[bool]) -> Vec<std::ops::Range<usize>> {
    let mut out = Vec::new();
    let mut start = 0;
    for (i, &t) in timeouts.iter().enumerate() {
        if t {
            out.push(start..i + 1);
            start = i + 1;
        }
    }
    if start < timeouts.len() {
        out.push(start..timeouts.len());
    }
    out
}

fn xy(v: &[f32], row: usize) -> [f64; 2] {
    [v[2 * row] as f64, v[2 * row + 1] as f64]
}

fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

#[test]
fn small_generation_has_d4rl_layout_and_is_reproducible() {
    let cfg = config(BASE);
    let maze = Maze::by_name("large").unwrap();
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = (dir.path().join("a.hdf5"), dir.path().join("b.hdf5"));
    let mut seen = Vec::new();
    let summary = generate_with_progress(&cfg, &a, &mut |n| seen.push(n)).unwrap();
    assert_eq!(
        (summary.transitions, summary.path.as_path()),
        (600, a.as_path())
    );
    assert_eq!(seen.last(), Some(&600));
    assert!(seen.windows(2).all(|w| w[0] <= w[1]));

    let d = read(&a, 600);
    assert!(d.terminals.iter().all(|&t| !t));
    let segs = segments(&d.timeouts);
    assert_eq!(segs.len(), summary.segments);
    assert!(summary.goals_reached >= 1, "{summary:?}");
    assert_eq!(
        d.timeouts.iter().filter(|&&t| t).count(),
        summary.segments - usize::from(!d.timeouts[599])
    );

    for seg in &segs {
        let first = seg.start;
        // The goal is fixed within a segment, sits in a free cell, and is at most 4 planned moves
        // from the cell the segment started in.
        let goal = xy(&d.goal, first);
        assert!(seg.clone().all(|r| xy(&d.goal, r) == goal));
        let goal_cell = maze.cell_of(goal[0], goal[1]).unwrap();
        let start = xy(&d.qpos, first);
        let start_cell = maze.nearest_free_cell(start[0], start[1]);
        let moves = maze.bfs_distance(start_cell, goal_cell).unwrap();
        assert!(
            (1..=4).contains(&moves),
            "segment {seg:?}: {start_cell} -> {goal_cell} is {moves} moves"
        );
        assert!(seg.len() <= 400);
    }
    for r in 0..600 {
        // Observations are [qpos, qvel] before the step; the next row starts where this one ended.
        assert_eq!(&d.observations[4 * r..4 * r + 2], &d.qpos[2 * r..2 * r + 2]);
        assert_eq!(
            &d.observations[4 * r + 2..4 * r + 4],
            &d.qvel[2 * r..2 * r + 2]
        );
        assert!(d.actions[2 * r..2 * r + 2]
            .iter()
            .all(|a| (-1.0..=1.0).contains(a)));
        // Sparse reward on the position after the step, against the row's goal.
        if r + 1 < 600 && !d.timeouts[r] {
            let next = [
                d.observations[4 * (r + 1)] as f64,
                d.observations[4 * (r + 1) + 1] as f64,
            ];
            let expected = if dist(next, xy(&d.goal, r)) < 0.5 {
                1.0
            } else {
                0.0
            };
            assert_eq!(d.rewards[r], expected, "row {r}");
        }
    }
    // A segment that reached its goal ended within 0.1 of it: its reward is 1.
    for seg in segs
        .iter()
        .filter(|s| d.timeouts[s.end - 1] && s.len() < 400)
    {
        assert_eq!(d.rewards[seg.end - 1], 1.0);
    }

    // Same seed, same arrays.
    generate(&cfg, &b).unwrap();
    let e = read(&b, 600);
    assert_eq!(
        (
            &d.observations,
            &d.actions,
            &d.rewards,
            &d.timeouts,
            &d.goal,
            &d.qvel
        ),
        (
            &e.observations,
            &e.actions,
            &e.rewards,
            &e.timeouts,
            &e.goal,
            &e.qvel
        )
    );
    // Another seed, other arrays.
    generate(&config(&with(&[("seed", "2")])), &b).unwrap();
    assert_ne!(d.observations, read(&b, 600).observations);

    // h5py, as the learner's Python tools and D4RL users read it, sees bool flags and float32.
    let venv = envs::Venv::locate().unwrap();
    let script = "import h5py, json, sys\n\
                  f = h5py.File(sys.argv[1], 'r')\n\
                  print(f['timeouts'].dtype, f['terminals'].dtype, f['observations'].dtype, f['infos/goal'].dtype)\n\
                  print(f.attrs['wt_task'])\n\
                  g = json.loads(f.attrs['wt_generator'])\n\
                  print(g['generator'], g['env_id'], g['maze'], g['max_plan_cells'])\n";
    let out = std::process::Command::new(&venv.python)
        .arg("-c")
        .arg(script)
        .arg(&a)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(
        String::from_utf8_lossy(&out.stdout),
        "bool bool float32 float32\npointmaze-large\nwt data gen pointmaze PointMaze_Large-v3 large 4\n"
    );
}

#[test]
fn noise_free_controller_reaches_its_goals() {
    let cfg = config(&with(&[
        ("action_noise", "0.0"),
        ("steps", "1500"),
        ("max_plan_cells", "0"),
        ("seed", "7"),
        ("max_segment_steps", "1000"),
    ]));
    let dir = tempfile::tempdir().unwrap();
    let summary = generate(&cfg, &dir.path().join("clean.hdf5")).unwrap();
    // Every segment but the unfinished tail ends at its goal, none by running out of steps (the
    // longest noise-free segment of the large maze measured about 530 steps).
    assert!(
        summary.goals_reached >= 1 && summary.goals_reached + 1 >= summary.segments,
        "{summary:?}"
    );
}

#[test]
fn fixed_start_cells_reset_every_segment() {
    let cfg = config(&with(&[
        ("maze", r#""umaze""#),
        ("steps", "500"),
        ("start_cells", "[[1, 1]]"),
        ("goal_cells", "[[3, 1], [3, 3]]"),
        ("max_plan_cells", "0"),
        ("max_segment_steps", "150"),
    ]));
    let maze = Maze::by_name("umaze").unwrap();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("u.hdf5");
    let summary = generate(&cfg, &path).unwrap();
    let d = read(&path, 500);
    let segs = segments(&d.timeouts);
    assert!(segs.len() >= 2, "{summary:?}");
    for seg in &segs {
        // Reset at cell (1, 1), centre (-1, 1), plus the env's reset noise of at most 0.25 per axis.
        let start = xy(&d.qpos, seg.start);
        assert_eq!(maze.cell_of(start[0], start[1]), Some(Cell::new(1, 1)));
        assert!(dist(start, maze.cell_center(Cell::new(1, 1))) <= 0.25 * 2f64.sqrt() + 1e-6);
        let goal = xy(&d.goal, seg.start);
        let goal_cell = maze.cell_of(goal[0], goal[1]).unwrap();
        assert!(
            [Cell::new(3, 1), Cell::new(3, 3)].contains(&goal_cell),
            "{goal_cell}"
        );
    }
}
