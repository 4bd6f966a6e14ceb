//! The report against a database built by hand with known scores: its numbers are the ones
//! computed here, its figures decode and are not blank, and what failed or is pending is listed
//! and left out.

use std::path::Path;

use control::EpisodeRecord;
use sweep::db::EvalRow;
use sweep::figures::FIGURE_SIZE;
use sweep::report::{self, ReportOptions};
use sweep::{Db, Spec};

const SPEC: &str = r#"
[base]
[sweep]
seeds = [0, 1, 2, 3, 4]
episodes = 2
eval_every = 100
[grid]
"policy.conditioning" = ["waypoint_net", "global_goal"]
"#;

const A: &str = "WT";
const B: &str = "global goal";

fn episode(seed: u64, score: f64, success: bool) -> EpisodeRecord {
    EpisodeRecord {
        actor: 0,
        slot: 0,
        seed,
        ret: Some(score * 10.0),
        score: Some(score),
        success,
        length: 100,
        model_version: 0,
        error: None,
        trace: None,
    }
}

/// Group A: seeds 0-3 done with final scores 10, 20, 30, 40 (and half of that at step 100),
/// successes 0/2, 1/2, 2/2, 2/2, plus an errored episode with an absurd score; seed 4 pending.
/// Group B: seeds 0-2 done with 50, 60, 90 (all successes), seed 3 failed after an evaluation
/// at step 100 that scored 0, seed 4 running. Every done cell: train 10 s, eval 6 s, overhead 4 s.
fn build(dir: &Path, steps: &[u64]) -> Db {
    let db = Db::open(&dir.join("results.sqlite")).unwrap();
    let spec = Spec::parse(SPEC, Path::new("s.toml")).unwrap();
    let cells = spec.cells();
    assert_eq!(cells.len(), 10);
    db.add_cells(&cells, |_| "{}".into()).unwrap();
    let a = [10.0, 20.0, 30.0, 40.0];
    let b = [50.0, 60.0, 90.0];
    let last = *steps.last().unwrap();
    for (i, c) in cells.iter().enumerate() {
        let (group_b, seed) = (i >= 5, i % 5);
        let final_score = if group_b { b.get(seed) } else { a.get(seed) };
        let Some(&score) = final_score else { continue };
        for &step in steps {
            // Earlier checkpoints score half as much.
            let s = if step == last { score } else { score / 2.0 };
            let successes = if group_b { 2 } else { seed.min(2) };
            db.add_episode(&c.id, step, &episode(1000, s - 5.0, successes >= 1))
                .unwrap();
            db.add_episode(&c.id, step, &episode(1001, s + 5.0, successes >= 2))
                .unwrap();
            db.add_eval(&EvalRow {
                cell: c.id.clone(),
                step,
                steps_per_s: 1000.0 + i as f64,
                rt_p50_us: 80.0,
                rt_p99_us: 250.0,
            })
            .unwrap();
        }
        // An episode that failed is not completed: its score must not count.
        db.add_episode(
            &c.id,
            last,
            &EpisodeRecord {
                error: Some("actor 0 died".into()),
                ..episode(1002, 1000.0, true)
            },
        )
        .unwrap();
        db.finish_cell(&c.id, 10.0, 6.0, 4.0, "ab").unwrap();
    }
    db.add_episode(&cells[8].id, steps[0], &episode(1000, 0.0, false))
        .unwrap();
    db.fail_cell(&cells[8].id, "NaN loss at step 150").unwrap();
    db.start_cell(&cells[9].id).unwrap();
    db
}

/// RFC 4180 fields of one line (quotes, doubled quotes).
fn fields(line: &str) -> Vec<String> {
    let (mut out, mut cur, mut quoted, mut chars) =
        (vec![], String::new(), false, line.chars().peekable());
    while let Some(ch) = chars.next() {
        match (ch, quoted) {
            ('"', true) if chars.peek() == Some(&'"') => {
                cur.push('"');
                chars.next();
            }
            ('"', _) => quoted = !quoted,
            (',', false) => out.push(std::mem::take(&mut cur)),
            _ => cur.push(ch),
        }
    }
    out.push(cur);
    out
}

/// The CSV's rows as header name -> value.
fn csv(path: &Path) -> Vec<std::collections::HashMap<String, String>> {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let header = fields(lines.next().unwrap());
    lines
        .map(|l| header.iter().cloned().zip(fields(l)).collect())
        .collect()
}

fn num(row: &std::collections::HashMap<String, String>, key: &str) -> f64 {
    row[key]
        .parse()
        .unwrap_or_else(|e| panic!("{key} = {:?}: {e}", row[key]))
}

fn close(a: f64, b: f64, what: &str) {
    assert!((a - b).abs() < 1e-9, "{what}: {a} != {b}");
}

fn mean_std(xs: &[f64]) -> (f64, f64) {
    let m = xs.iter().sum::<f64>() / xs.len() as f64;
    (
        m,
        (xs.iter().map(|x| (x - m).powi(2)).sum::<f64>() / xs.len() as f64).sqrt(),
    )
}

/// Decodes a PNG and checks its size, that it has several colours and that a fair share of it
/// is drawn on (not the white background).
fn check_png(path: &Path) {
    check_png_sized(path, FIGURE_SIZE);
}

fn check_png_sized(path: &Path, size: (u32, u32)) -> (Vec<[u8; 3]>, u32) {
    let bytes = std::fs::read(path).unwrap();
    let mut reader = png::Decoder::new(std::io::Cursor::new(bytes))
        .read_info()
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut buf = vec![0; reader.output_buffer_size().unwrap()];
    let info = reader.next_frame(&mut buf).unwrap();
    assert_eq!((info.width, info.height), size, "{}", path.display());
    assert_eq!(info.color_type, png::ColorType::Rgb);
    let pixels: Vec<&[u8]> = buf[..info.buffer_size()].chunks(3).collect();
    let colours: std::collections::HashSet<&[u8]> = pixels.iter().copied().collect();
    assert!(
        colours.len() > 20,
        "{}: {} colours",
        path.display(),
        colours.len()
    );
    let drawn =
        pixels.iter().filter(|p| **p != [255, 255, 255]).count() as f64 / pixels.len() as f64;
    assert!(
        (0.02..0.6).contains(&drawn),
        "{}: {:.1}% drawn on",
        path.display(),
        100.0 * drawn
    );
    (
        pixels.iter().map(|p| [p[0], p[1], p[2]]).collect(),
        info.width,
    )
}

fn check_svg(path: &Path) {
    let text = std::fs::read_to_string(path).unwrap();
    assert!(
        text.contains("<svg") && text.trim_end().ends_with("</svg>"),
        "{}",
        path.display()
    );
    assert!(
        text.contains("<polyline") || text.contains("<path"),
        "{}: no lines",
        path.display()
    );
    assert!(text.contains("<text"), "{}: no text", path.display());
    assert_eq!(
        text.matches('<').count(),
        text.matches('>').count(),
        "{}: unbalanced tags",
        path.display()
    );
}

#[test]
fn the_report_has_the_known_statistics_and_leaves_out_failed_and_pending_cells() {
    let dir = tempfile::tempdir().unwrap();
    let db = build(dir.path(), &[100, 200]);
    let summary = report::write(dir.path(), &db, &ReportOptions::default()).unwrap();
    // SWEEP_REPORT_KEEP=DIR keeps a copy of the files, to look at the figures.
    if let Some(keep) = std::env::var_os("SWEEP_REPORT_KEEP") {
        std::fs::create_dir_all(&keep).unwrap();
        for f in &summary.files {
            std::fs::copy(f, Path::new(&keep).join(f.file_name().unwrap())).unwrap();
        }
    }
    assert_eq!((summary.done, summary.failed, summary.pending), (7, 1, 2));
    assert_eq!(summary.groups, [A, B], "spec order");
    for name in [
        "report.md",
        "table.csv",
        "runs.csv",
        "profile.csv",
        "profile.png",
        "profile.svg",
        "curves.csv",
        "curves.png",
        "curves.svg",
    ] {
        assert!(
            summary.files.contains(&dir.path().join(name)),
            "{name} not in {:?}",
            summary.files
        );
        assert!(dir.path().join(name).is_file(), "{name}");
    }
    let leftovers: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().contains(".tmp"))
        .collect();
    assert!(leftovers.is_empty(), "temporaries left: {leftovers:?}");

    // Table 1, by hand.
    let table = csv(&dir.path().join("table.csv"));
    assert_eq!(table.len(), 2);
    let (a, b) = (&table[0], &table[1]);
    assert_eq!((a["group"].as_str(), b["group"].as_str()), (A, B));
    assert_eq!(
        (num(a, "n_seeds"), num(b, "n_seeds")),
        (4.0, 3.0),
        "the failed and pending seeds are left out"
    );
    close(num(a, "score_mean"), 25.0, "A mean");
    close(num(a, "score_std"), 125f64.sqrt(), "A std"); // 11.18...
    close(num(a, "iqm"), 25.0, "A IQM: the mean of 20 and 30");
    let (sa, sa_std) = mean_std(&[0.0, 50.0, 100.0, 100.0]);
    close(num(a, "success_mean_pct"), sa, "A success");
    close(num(a, "success_std_pct"), sa_std, "A success std");
    let (mb, sb) = mean_std(&[50.0, 60.0, 90.0]);
    close(num(b, "score_mean"), mb, "B mean");
    close(num(b, "score_std"), sb, "B std");
    // Three values: a quarter of the lowest and highest, all of the middle one, over 1.5.
    close(
        num(b, "iqm"),
        (0.25 * 50.0 + 60.0 + 0.25 * 90.0) / 1.5,
        "B IQM",
    );
    close(num(b, "success_mean_pct"), 100.0, "B success");
    for r in &table {
        let (lo, point, hi) = (num(r, "iqm_ci_lo"), num(r, "iqm"), num(r, "iqm_ci_hi"));
        assert!(
            lo <= point && point <= hi && lo < hi,
            "{}: [{lo}, {hi}] around {point}",
            r["group"]
        );
        assert!(lo >= 10.0 && hi <= 90.0, "within the data: [{lo}, {hi}]");
    }

    // The runs: final checkpoint, errored episodes counted apart.
    let runs = csv(&dir.path().join("runs.csv"));
    assert_eq!(runs.len(), 7);
    assert!(runs
        .iter()
        .all(|r| r["step"] == "200" && r["episodes"] == "2" && r["errored_episodes"] == "1"));
    assert_eq!(
        runs.iter().map(|r| num(r, "score")).collect::<Vec<_>>(),
        [10.0, 20.0, 30.0, 40.0, 50.0, 60.0, 90.0]
    );

    // Profiles: the fraction of seeds strictly above tau.
    let profile = csv(&dir.path().join("profile.csv"));
    assert_eq!(profile.len(), 2 * 101);
    let at = |g: &str, tau: f64| {
        num(
            profile
                .iter()
                .find(|r| r["group"] == g && num(r, "tau") == tau)
                .unwrap(),
            "fraction",
        )
    };
    assert_eq!(
        [
            at(A, 0.0),
            at(A, 10.0),
            at(A, 25.0),
            at(A, 39.0),
            at(A, 40.0),
            at(A, 100.0)
        ],
        [1.0, 0.75, 0.5, 0.25, 0.0, 0.0]
    );
    close(at(B, 55.0), 2.0 / 3.0, "B at 55");
    assert_eq!([at(B, 49.0), at(B, 90.0)], [1.0, 0.0]);

    // Curves: the failed cell's step-100 evaluation is not in them.
    let curves = csv(&dir.path().join("curves.csv"));
    assert_eq!(curves.len(), 4);
    let point = |g: &str, step: &str| {
        curves
            .iter()
            .find(|r| r["group"] == g && r["step"] == step)
            .unwrap()
    };
    close(num(point(A, "100"), "score_mean"), 12.5, "A at 100");
    close(
        num(point(A, "100"), "score_std"),
        125f64.sqrt() / 2.0,
        "A std at 100",
    );
    close(num(point(A, "200"), "score_mean"), 25.0, "A at 200");
    assert_eq!(point(B, "100")["n_seeds"], "3");
    close(num(point(B, "100"), "score_mean"), mb / 2.0, "B at 100");

    for name in ["profile.png", "curves.png"] {
        check_png(&dir.path().join(name));
    }
    for name in ["profile.svg", "curves.svg"] {
        check_svg(&dir.path().join(name));
    }

    let md = std::fs::read_to_string(dir.path().join("report.md")).unwrap();
    for needle in [
        "10 cells: 7 done, 1 failed, 2 pending or running",
        "global goal, seed 3 | failed | NaN loss at step 150",
        "global goal, seed 4 | running",
        "WT, seed 4 | pending",
        "| WT | 4 | 25.0 ± 11.2 | 62.5 ± 41.5 |",
        "2000 resamples, bootstrap seed 0",
        "![performance profile](profile.png)",
        "![learning curves](curves.png)",
        "| **total** | 70.0 | 42.0 | 28.0 |",
        "Overhead share (the sweep's own work): 20.0%",
        "| 200 | 1005 | 80 | 250 |",
    ] {
        assert!(md.contains(needle), "report.md lacks {needle:?}:\n{md}");
    }
    let runs_section = &md[md.find("## Runs").unwrap()..md.find("## Farm").unwrap()];
    assert!(
        !runs_section.contains("global goal, seed 3")
            && runs_section.contains("global goal, seed 2"),
        "the failed cell is not a run:\n{runs_section}"
    );

    // Same seed, same files; another seed, another interval.
    let table_text = std::fs::read_to_string(dir.path().join("table.csv")).unwrap();
    report::write(dir.path(), &db, &ReportOptions::default()).unwrap();
    assert_eq!(
        std::fs::read_to_string(dir.path().join("table.csv")).unwrap(),
        table_text
    );
    report::write(
        dir.path(),
        &db,
        &ReportOptions {
            bootstrap_seed: 1,
            ..Default::default()
        },
    )
    .unwrap();
    assert!(std::fs::read_to_string(dir.path().join("report.md"))
        .unwrap()
        .contains("bootstrap seed 1"));
}

#[test]
fn one_checkpoint_gives_no_curves_and_an_empty_database_no_figures() {
    let dir = tempfile::tempdir().unwrap();
    // A stale figure from an earlier report must not outlive it.
    std::fs::write(dir.path().join("curves.png"), b"stale").unwrap();
    let db = build(dir.path(), &[300]);
    let summary = report::write(dir.path(), &db, &ReportOptions::default()).unwrap();
    assert!(!dir.path().join("curves.png").exists() && !dir.path().join("curves.csv").exists());
    assert!(!summary
        .files
        .iter()
        .any(|f| f.to_string_lossy().contains("curves")));
    let md = std::fs::read_to_string(dir.path().join("report.md")).unwrap();
    assert!(
        md.contains("evaluated at one checkpoint only") && !md.contains("curves.png"),
        "{md}"
    );
    let table = csv(&dir.path().join("table.csv"));
    close(num(&table[0], "score_mean"), 25.0, "A mean");
    check_png(&dir.path().join("profile.png"));

    let empty = tempfile::tempdir().unwrap();
    let db = Db::open(&empty.path().join("results.sqlite")).unwrap();
    let spec = Spec::parse(SPEC, Path::new("s.toml")).unwrap();
    db.add_cells(&spec.cells(), |_| "{}".into()).unwrap();
    let summary = report::write(empty.path(), &db, &ReportOptions::default()).unwrap();
    assert_eq!((summary.done, summary.failed, summary.pending), (0, 0, 10));
    assert!(summary.groups.is_empty());
    assert_eq!(csv(&empty.path().join("table.csv")).len(), 0);
    assert!(!empty.path().join("profile.png").exists());
    let md = std::fs::read_to_string(empty.path().join("report.md")).unwrap();
    assert!(
        md.contains("No done cell has a score yet") && md.contains("10 pending or running"),
        "{md}"
    );
}

/// A traced episode from cell (1, 1) of the large maze (x = -4.5, y = 3, a little lower for each
/// later seed) heading right along row 1, with waypoints 0.5 ahead where `waypoints` is set.
fn traced(seed: u64, success: bool, waypoints: bool) -> EpisodeRecord {
    let trace = (0..40)
        .map(|t| {
            let (x, y) = (-4.5 + 0.08 * t as f32, 3.0 - 0.2 * (seed - 1000) as f32);
            control::TraceStep {
                state: vec![x, y, 0.0, 0.0],
                target: vec![4.5, -2.0],
                action: vec![1.0, 0.0],
                waypoint: if waypoints { vec![x + 0.5, y] } else { vec![] },
            }
        })
        .collect();
    EpisodeRecord {
        trace: Some(trace),
        ..episode(seed, if success { 100.0 } else { 0.0 }, success)
    }
}

#[test]
fn the_maze_figure_draws_each_groups_traced_rollouts_and_waypoints_on_the_map() {
    let dir = tempfile::tempdir().unwrap();
    let db = build(dir.path(), &[300]);
    let spec = Spec::parse(SPEC, Path::new("s.toml")).unwrap();
    let cells = spec.cells();
    // The first seed of each group: its final checkpoint's files, as the farm writes them.
    for (cell, waypoints) in [(&cells[0], true), (&cells[5], false)] {
        let eval = dir
            .path()
            .join("cells")
            .join(&cell.id)
            .join("eval-300/eval");
        std::fs::create_dir_all(&eval).unwrap();
        std::fs::write(eval.join("farm.json"), r#"{"task": "pointmaze-large"}"#).unwrap();
        let lines: String = [
            traced(1000, true, waypoints),
            traced(1001, false, waypoints),
            episode(1002, 0.0, false),
        ]
        .iter()
        .map(|e| serde_json::to_string(e).unwrap() + "\n")
        .collect();
        std::fs::write(eval.join("episodes.jsonl"), lines).unwrap();
    }
    report::write(dir.path(), &db, &ReportOptions::default()).unwrap();
    let md = std::fs::read_to_string(dir.path().join("report.md")).unwrap();
    assert!(
        md.contains("## Rollouts on the maze") && md.contains("![rollouts on the maze](maze.png)"),
        "{md}"
    );
    assert!(
        md.contains(&format!("{A}: 1/2 at the goal"))
            && md.contains(&format!("{B}: 1/2 at the goal")),
        "only traced episodes count: {md}"
    );
    // Time to the goal, from every seed's final episodes (all 100 steps long): A's 5 successes
    // of 8 completed, B's 6 of 6; the errored episode, a "success", counts in neither.
    assert!(md.contains("## Time to the goal"), "{md}");
    let ttg = csv(&dir.path().join("time_to_goal.csv"));
    assert_eq!(ttg.len(), 2, "{ttg:?}");
    for (row, group, episodes, pct) in [(&ttg[0], A, 8.0, 62.5), (&ttg[1], B, 6.0, 100.0)] {
        assert_eq!(row["group"], group);
        close(num(row, "steps"), 100.0, "steps");
        close(num(row, "episodes"), episodes, "episodes");
        close(num(row, "reached_pct"), pct, "reached");
    }
    check_png(&dir.path().join("time_to_goal.png"));
    // Two panels of a 12 x 9 maze with 46-pixel cells.
    let (pixels, width) = check_png_sized(
        &dir.path().join("maze.png"),
        (2 * (12 * 46 + 24), 9 * 46 + 60),
    );
    let wall = [120, 120, 120];
    let share = |c: [u8; 3], left: bool| {
        let side: Vec<_> = pixels
            .iter()
            .enumerate()
            .filter(|(i, _)| ((*i as u32 % width) < width / 2) == left)
            .map(|(_, p)| p)
            .collect();
        side.iter().filter(|&&&p| p == c).count() as f64 / side.len() as f64
    };
    // The large maze is 70 of 108 cells wall; drawn inside margins and under a title.
    for left in [true, false] {
        assert!(
            (0.3..0.7).contains(&share(wall, left)),
            "walls drawn on the {} panel: {:.2}",
            if left { "left" } else { "right" },
            share(wall, left)
        );
    }
    // The first episode's colour on both panels; the waypoints' circles only on WT's.
    let first = [0, 114, 178];
    assert!(share(first, true) > 0.0005 && share(first, false) > 0.0005);
    let svg = std::fs::read_to_string(dir.path().join("maze.svg")).unwrap();
    assert_eq!(
        svg.matches("<circle").count(),
        2 * 4 + 2,
        "WT's waypoints (every 10th of 40 steps, 2 episodes) and a start on each panel"
    );

    // Without traces the figure is not drawn, and an old one is removed.
    for c in [&cells[0], &cells[5]] {
        std::fs::remove_dir_all(dir.path().join("cells").join(&c.id)).unwrap();
    }
    report::write(dir.path(), &db, &ReportOptions::default()).unwrap();
    assert!(!dir.path().join("maze.png").exists() && !dir.path().join("maze.svg").exists());
    assert!(!std::fs::read_to_string(dir.path().join("report.md"))
        .unwrap()
        .contains("Rollouts on the maze"));
}

/// A sweep of `spec` in `dir` whose every cell is done on pointmaze-large with `successes(cell
/// index)` of 4 episodes, its recorded config holding `config(cell index)`.
fn goal_sweep(
    dir: &Path,
    spec: &str,
    config: impl Fn(usize) -> String,
    successes: impl Fn(usize) -> usize,
) -> Db {
    let db = Db::open(&dir.join("results.sqlite")).unwrap();
    let cells = Spec::parse(spec, Path::new("s.toml")).unwrap().cells();
    db.add_cells(&cells, |_| "{}".into()).unwrap();
    for (i, c) in cells.iter().enumerate() {
        let cell = dir.join("cells").join(&c.id);
        std::fs::create_dir_all(cell.join("run")).unwrap();
        std::fs::write(cell.join("run/run.resolved.toml"), config(i)).unwrap();
        std::fs::create_dir_all(cell.join("eval-50/eval")).unwrap();
        std::fs::write(
            cell.join("eval-50/eval/farm.json"),
            r#"{"task": "pointmaze-large"}"#,
        )
        .unwrap();
        for seed in 0..4 {
            let e = episode(1000 + seed, 0.0, (seed as usize) < successes(i));
            db.add_episode(&c.id, 50, &e).unwrap();
        }
        db.finish_cell(&c.id, 1.0, 1.0, 1.0, "ab").unwrap();
    }
    db
}

#[test]
fn the_horizon_figure_pools_runs_by_k_across_the_sweeps_a_report_draws_on() {
    let (a, b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    // Sweep a: WT at K = 5 and 10, two seeds each (cells: K5 s0, K5 s1, K10 s0, K10 s1).
    let spec_a =
        "[base]\n[sweep]\nseeds = [0, 1]\nepisodes = 4\n[grid]\n\"waypoint.horizon\" = [5, 10]\n";
    let k_of = |i: usize| if i < 2 { 5 } else { 10 };
    let db_a = goal_sweep(
        a.path(),
        spec_a,
        |i| {
            format!(
                "[policy]\nconditioning = \"waypoint_net\"\n[waypoint]\nhorizon = {}\n",
                k_of(i)
            )
        },
        |i| [1, 3, 4, 4][i],
    );
    // Sweep b: WT (K = 30), the global-goal variant (K = 0) and manual waypoints (no K).
    let spec_b = "[base]\n[sweep]\nseeds = [0, 1]\nepisodes = 4\n[grid]\n\"policy.conditioning\" = [\"waypoint_net\", \"global_goal\", \"manual_waypoints\"]\n";
    let variant = |i: usize| ["waypoint_net", "global_goal", "manual_waypoints"][i / 2];
    let db_b = goal_sweep(
        b.path(),
        spec_b,
        |i| {
            format!(
                "[policy]\nconditioning = \"{}\"\n[waypoint]\nhorizon = 30\n",
                variant(i)
            )
        },
        |i| [2, 2, 0, 1, 3, 3][i],
    );
    // b's cells join a's report, prefixed with b's folder name; a given twice counts once.
    let name = b.path().file_name().unwrap().to_string_lossy().into_owned();
    let summary = report::write_with(
        a.path(),
        &db_a,
        &[(b.path(), &db_b), (a.path(), &db_a)],
        &ReportOptions::default(),
    )
    .unwrap();
    assert_eq!(summary.done, 10, "{summary:?}");
    assert_eq!(
        summary.groups,
        [
            "waypoint.horizon=5".to_string(),
            "waypoint.horizon=10".into(),
            format!("{name}: WT"),
            format!("{name}: global goal"),
            format!("{name}: manual waypoints"),
        ]
    );
    let rows = csv(&a.path().join("horizon.csv"));
    let got: Vec<(String, f64, f64, f64)> = rows
        .iter()
        .map(|r| {
            (
                r["task"].clone(),
                num(r, "k"),
                num(r, "n_seeds"),
                num(r, "success_mean_pct"),
            )
        })
        .collect();
    let task = "pointmaze-large".to_string();
    assert_eq!(
        got,
        [
            (task.clone(), 0.0, 2.0, 12.5),
            (task.clone(), 5.0, 2.0, 50.0),
            (task.clone(), 10.0, 2.0, 100.0),
            (task, 30.0, 2.0, 50.0),
        ],
        "manual waypoints have no K and are left out"
    );
    close(num(&rows[1], "success_std_pct"), 25.0, "K = 5 std");
    check_png(&a.path().join("horizon.png"));
    check_svg(&a.path().join("horizon.svg"));
    let md = std::fs::read_to_string(a.path().join("report.md")).unwrap();
    assert!(md.contains("## Waypoint horizon"), "{md}");

    // Alone, b spans two horizons only: no figure, and the earlier one's files go.
    std::fs::copy(a.path().join("horizon.png"), b.path().join("horizon.png")).unwrap();
    report::write(b.path(), &db_b, &ReportOptions::default()).unwrap();
    assert!(!b.path().join("horizon.png").exists());
    assert!(!b.path().join("horizon.csv").exists());
}

#[test]
fn the_crtg_figure_gives_the_std_over_episodes_of_the_crtg_each_variant_reads() {
    let dir = tempfile::tempdir().unwrap();
    let spec = "[base]\n[sweep]\nseeds = [0, 1]\nepisodes = 2\n[grid]\n\"policy.conditioning\" = [\"waypoint_net\", \"crtg_decrement\", \"constant_artg\"]\n";
    let db = Db::open(&dir.path().join("results.sqlite")).unwrap();
    let cells = Spec::parse(spec, Path::new("s.toml")).unwrap().cells();
    db.add_cells(&cells, |_| "{}".into()).unwrap();
    let variants = ["waypoint_net", "crtg_decrement", "constant_artg"];
    // Cell i (variant i / 2, seed i % 2) traces two episodes; episode j reads the CRTG
    // crtg = 1 + 2 j for 5 steps, and seed 1's second episode
    // ends after 3.
    for (i, c) in cells.iter().enumerate() {
        let variant = variants[i / 2];
        let cell = dir.path().join("cells").join(&c.id);
        std::fs::create_dir_all(cell.join("run")).unwrap();
        std::fs::write(
            cell.join("run/run.resolved.toml"),
            format!("[policy]\nconditioning = \"{variant}\"\n"),
        )
        .unwrap();
        let eval = cell.join("eval-50/eval");
        std::fs::create_dir_all(&eval).unwrap();
        std::fs::write(eval.join("farm.json"), r#"{"task": "hopper"}"#).unwrap();
        let mut lines = String::new();
        for j in 0..2u64 {
            let crtg = 1.0 + 2.0 * j as f32;
            let steps = if i % 2 == 1 && j == 1 { 3 } else { 5 };
            let trace = (0..steps)
                .map(|_| control::TraceStep {
                    state: vec![0.0; 11],
                    target: if variant == "waypoint_net" {
                        vec![0.5, 9.0]
                    } else {
                        vec![crtg]
                    },
                    action: vec![0.0; 3],
                    waypoint: if variant == "waypoint_net" {
                        vec![0.5, crtg]
                    } else {
                        vec![]
                    },
                })
                .collect();
            let e = EpisodeRecord {
                trace: Some(trace),
                ..episode(1000 + j, 10.0, false)
            };
            db.add_episode(&c.id, 50, &e).unwrap();
            lines += &(serde_json::to_string(&e).unwrap() + "\n");
        }
        std::fs::write(eval.join("episodes.jsonl"), lines).unwrap();
        // Training's last values: an earlier validation that must not count, then i.
        let metrics = [
            ("policy".to_string(), 10, "val_nll".to_string(), 99.0),
            ("policy".to_string(), 20, "val_nll".to_string(), i as f64),
            ("policy".to_string(), 20, "steps_per_s".to_string(), 10.0),
        ];
        db.add_train_metrics(&c.id, &metrics).unwrap();
        db.finish_cell(&c.id, 1.0, 1.0, 1.0, "ab").unwrap();
    }
    report::write(dir.path(), &db, &ReportOptions::default()).unwrap();
    let md = std::fs::read_to_string(dir.path().join("report.md")).unwrap();
    assert!(
        md.contains("| group | policy val NLL | policy steps/s |")
            && md.contains("| WT | 0.5000 ± 0.5000 | 10.00 ± 0.00 |")
            && md.contains("| constant ARTG | 4.5000 ± 0.5000 | 10.00 ± 0.00 |"),
        "the last value of each run, columns nobody logged left out: {md}"
    );
    let rows = csv(&dir.path().join("crtg_std.csv"));
    let got: Vec<(String, f64, f64, f64)> = rows
        .iter()
        .map(|r| {
            (
                r["group"].clone(),
                num(r, "step"),
                num(r, "episodes"),
                num(r, "crtg_std"),
            )
        })
        .collect();
    // Steps 0-2: four episodes (1, 3, 1, 3): std 1. Steps 3-4: three (1, 3, 1): std sqrt(8/9).
    let mut want = vec![];
    for g in ["WT", "CRTG decrement"] {
        for t in 0..5 {
            let (n, std) = if t < 3 {
                (4.0, 1.0)
            } else {
                (3.0, (8.0f64 / 9.0).sqrt())
            };
            want.push((g.to_string(), t as f64, n, std));
        }
    }
    assert_eq!(
        got.len(),
        want.len(),
        "constant ARTG reads no CRTG: {got:?}"
    );
    for (g, w) in got.iter().zip(&want) {
        assert_eq!((&g.0, g.1, g.2), (&w.0, w.1, w.2));
        close(g.3, w.3, "std");
    }
    check_png(&dir.path().join("crtg_std.png"));
    let md = std::fs::read_to_string(dir.path().join("report.md")).unwrap();
    assert!(md.contains("## CRTG input along rollouts"), "{md}");
}
