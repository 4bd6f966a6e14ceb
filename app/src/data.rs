//! Offline datasets: inspection, and the generators (PointMaze in Rust; AntMaze through the
//! venv's `python/antmaze_gen.py`).

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use datasets::inspect::Report;
use datasets::Dataset;

/// `wt data inspect`: a dataset's report, as text or JSON.
pub fn inspect(path: &Path, task: Option<&str>, json: bool) -> Result<String> {
    let data = Dataset::open(path, task)?;
    let report = Report::new(&data)?;
    Ok(if json {
        serde_json::to_string_pretty(&report)? + "\n"
    } else {
        report.to_text()
    })
}

/// A D4RL AntMaze dataset to make with [`antmaze`].
#[derive(Debug, Clone)]
pub struct AntMazeGen {
    /// `umaze`, `medium` or `large`.
    pub maze: String,
    /// `play` or `diverse`.
    pub kind: String,
    /// The expert's actor (`actor.pt`).
    pub expert: PathBuf,
    /// The HDF5 file to write.
    pub out: PathBuf,
    /// Transitions in all.
    pub steps: u64,
    /// Steps per episode.
    pub episode_steps: u64,
    /// Envs stepped together.
    pub envs: usize,
    /// The same seed makes the same file.
    pub seed: u64,
}

/// Runs the AntMaze generator (`python/antmaze_gen.py`, which documents D4RL's recipe) in the venv.
pub fn antmaze(g: &AntMazeGen) -> Result<()> {
    let script = crate::python::python_dir().join("antmaze_gen.py");
    let status = std::process::Command::new(crate::python::venv_python()?)
        .arg(&script)
        .args(["--maze", &g.maze, "--kind", &g.kind])
        .arg("--expert")
        .arg(&g.expert)
        .arg("--out")
        .arg(&g.out)
        .args(["--steps", &g.steps.to_string()])
        .args(["--episode-steps", &g.episode_steps.to_string()])
        .args(["--envs", &g.envs.to_string(), "--seed", &g.seed.to_string()])
        .status()
        .with_context(|| format!("running {}", script.display()))?;
    anyhow::ensure!(status.success(), "{} failed ({status})", script.display());
    Ok(())
}

/// `wt data gen pointmaze`: the config's `[generate]` dataset into `out` (default: `data.path`).
pub fn pointmaze(request: &crate::ConfigRequest, out: Option<&Path>) -> Result<envs::GenSummary> {
    let resolved = request.resolve()?;
    let out = out.map_or_else(|| resolved.run.data.path.clone(), Path::to_path_buf);
    generate(&resolved.generator()?, &out)
}

/// The config's dataset, generated with its `[generate]` settings when the file is missing
/// (what `wt run` and a sweep's cells do), with the generator's summary when it was made now.
/// A file that exists and was made by `wt data gen` is refused where the config changes a
/// `[generate]` key from the embedded default and the file was made otherwise (naming the key):
/// reusing it would silently train on data the config does not describe. A file made with other
/// settings is fine where the config leaves `[generate]` alone (`--data` of a file made earlier).
pub fn ensure_dataset(
    resolved: &crate::Resolved,
) -> Result<(std::path::PathBuf, Option<envs::GenSummary>)> {
    let data = learner::config::resolve_path(&resolved.run.data.path);
    let cfg = resolved.generator()?;
    let ogbench = data.extension().is_some_and(|e| e == "npz");
    anyhow::ensure!(
        data.exists() || !ogbench,
        "data.path {}: no such file; OGBench datasets are made with `.venv/bin/python python/ogbench_gen.py --maze medium --dataset stitch --out {}`",
        data.display(),
        data.display()
    );
    if !data.exists() {
        return Ok((data.clone(), Some(generate(&cfg, &data)?)));
    }
    let Ok(file) = datasets::Dataset::open(&data, Some(resolved.run.data.task.as_str())) else {
        // Not ours to judge here: training opens it and says what is wrong with it.
        return Ok((data, None));
    };
    let Some(made) = file
        .provenance
        .filter(|p| p["generator"] == "wt data gen pointmaze")
    else {
        return Ok((data, None));
    };
    let wanted = serde_json::to_value(&cfg)?;
    let default = serde_json::to_value(crate::ConfigRequest::default().resolve()?.generator()?)?;
    for (key, value) in wanted.as_object().into_iter().flatten() {
        let Some(had) = made.get(key) else { continue };
        if default.get(key) == Some(value) {
            continue;
        }
        // Numbers compare as numbers (a file's 0.5 and the config's 0.5 may differ in type).
        let same = match (had.as_f64(), value.as_f64()) {
            (Some(a), Some(b)) => a == b,
            _ => had == value,
        };
        anyhow::ensure!(
            same,
            "{}: generated with generate.{key} = {had}, but the config has {value}: point data.path at another file (or delete this one to make it anew)",
            data.display()
        );
    }
    Ok((data, None))
}

/// Generates the PointMaze dataset into `out` (the generator creates its folder), with a
/// progress bar.
pub fn generate(cfg: &envs::PointMazeGenConfig, out: &std::path::Path) -> Result<envs::GenSummary> {
    let bar = indicatif::ProgressBar::new(cfg.steps as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{prefix:>9} [{bar:30}] {pos}/{len} {per_sec} eta {eta}",
        )
        .expect("template")
        .progress_chars("=> "),
    );
    bar.set_prefix("data");
    let summary = envs::generate_with_progress(cfg, out, &mut |rows| bar.set_position(rows as u64));
    bar.finish_and_clear();
    Ok(summary?)
}

/// The generator's summary lines.
pub fn gen_summary_text(s: &envs::GenSummary) -> String {
    format!(
        "dataset              {}\ntransitions          {}\nsegments             {} ({} reached their goal)\ngeneration           {:.1} s ({:.0} env steps/s)\n",
        s.path.display(),
        s.transitions,
        s.segments,
        s.goals_reached,
        s.wall_s,
        s.env_steps_per_s
    )
}
