//! The main job (`wt run`) on the embedded default (or a config file): generate the dataset when the
//! file is missing, train, evaluate with the eval farm (`[farm]`), print a summary.

use std::path::Path;
use std::time::Instant;

use anyhow::Result;

use crate::ConfigRequest;

/// Runs the main job into `out` (default: a fresh run directory), printing each stage's summary;
/// `progress` draws progress bars.
pub fn run(request: &ConfigRequest, out: Option<&Path>, progress: bool) -> Result<()> {
    let started = Instant::now();
    let resolved = request.resolve()?;
    let (data, generated) = crate::data::ensure_dataset(&resolved)?;
    match &generated {
        Some(s) => print!("{}", crate::data::gen_summary_text(s)),
        None => println!("dataset              {} (exists, reused)", data.display()),
    }
    let farm = crate::eval::farm_config(&resolved, None, None)?;
    let (dir, summary) = crate::train::train_run(&resolved, out, progress)?;
    print!("{}", crate::train::summary_text(&dir, &summary));
    let (eval_dir, eval) = crate::eval::eval(&dir, &farm, None, false)?;
    crate::eval::report(&eval_dir, &eval)?;
    let gen_s = generated.map(|g| g.wall_s).unwrap_or(0.0);
    println!(
        "main job wall time   {:.1} s (generation {:.1} s, training {:.1} s, evaluation {:.1} s)",
        started.elapsed().as_secs_f64(),
        gen_s,
        summary.wall_s,
        eval.wall_s
    );
    Ok(())
}
