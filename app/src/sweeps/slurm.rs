//! A sweep's cells submitted to Slurm as one job array, a task per cell (`wt sweep cell
//! --files-only`, since SQLite's locking is not safe over a shared filesystem); `collect` reads
//! their files into the database once the array is done.

use std::path::Path;
use std::process::Command;

use anyhow::{Context, Result};
use sweep::Cell;

/// `sbatch` options for the array.
#[derive(Debug, Clone, Default)]
pub struct SlurmOptions {
    /// `sbatch --partition`.
    pub partition: Option<String>,
    /// `sbatch --time` per task, e.g. `02:00:00`.
    pub time: Option<String>,
    /// More `sbatch` options, passed as they are.
    pub sbatch_args: Vec<String>,
}

/// `sbatch --array` over `cells`: a list of their ids and a script that runs the task's one.
pub(super) fn submit(dir: &Path, cells: &[&Cell], options: &SlurmOptions) -> Result<()> {
    if cells.is_empty() {
        println!(
            "nothing to submit: every cell is done (wt sweep collect {} reads them)",
            dir.display()
        );
        return Ok(());
    }
    let slurm = dir.join("slurm");
    std::fs::create_dir_all(&slurm).with_context(|| format!("creating {}", slurm.display()))?;
    let dir = dir.canonicalize()?;
    let stamp = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0);
    // Each submission its own list: a resubmission never changes what a running array reads.
    let list = dir
        .join("slurm")
        .join(format!("cells-{stamp}-{}.txt", std::process::id()));
    procs::write_atomic(
        &list,
        cells
            .iter()
            .map(|c| format!("{}\n", c.id))
            .collect::<String>()
            .as_bytes(),
    )?;
    let exe = std::env::current_exe().context("locating the wt binary")?;
    let script = format!(
        "#!/bin/bash\n# One cell of the sweep {dir} per array task (written by wt sweep run --slurm).\nset -euo pipefail\nid=$(sed -n \"$((SLURM_ARRAY_TASK_ID + 1))p\" {list})\nexec {exe} sweep cell {dir} \"$id\" --files-only\n",
        dir = dir.display(),
        list = list.display(),
        exe = exe.display()
    );
    let script_path = dir.join("slurm/array.sh");
    procs::write_atomic(&script_path, script.as_bytes())?;
    let mut cmd = Command::new("sbatch");
    cmd.arg("--parsable")
        .arg(format!("--array=0-{}", cells.len() - 1))
        .arg("--job-name=wt-sweep")
        .arg(format!("--output={}/slurm/%A_%a.out", dir.display()));
    cmd.args(options.partition.iter().map(|p| format!("--partition={p}")))
        .args(options.time.iter().map(|t| format!("--time={t}")))
        .args(&options.sbatch_args)
        .arg(&script_path);
    let o = cmd
        .output()
        .context("running sbatch (is Slurm installed and on PATH?)")?;
    anyhow::ensure!(
        o.status.success(),
        "sbatch failed: {}",
        String::from_utf8_lossy(&o.stderr).trim()
    );
    let job = String::from_utf8_lossy(&o.stdout).trim().to_string();
    println!(
        "submitted            job array {job}: {} cells, one task each (logs in {}/slurm/)",
        cells.len(),
        dir.display()
    );
    println!("when it is done      wt sweep collect {}", dir.display());
    Ok(())
}
