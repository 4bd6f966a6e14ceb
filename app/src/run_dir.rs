//! Run directories: a fresh one per training run, never shared by two runs.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};

/// A fresh run directory: `out` if given (it must not hold anything yet), else
/// `runs/<task>-<variant>-s<seed>-<unix time>-<pid>`, made with `create_dir` so that two runs
/// started in the same second (a sweep's jobs) can never share one: the loser of a race takes
/// the next free `-2`, `-3`, ... suffix.
pub fn new_run_dir(out: Option<&Path>, task: &str, variant: &str, seed: u64) -> Result<PathBuf> {
    let dir = match out {
        Some(p) => p.to_path_buf(),
        None => {
            let now = std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map(|d| d.as_secs())
                .unwrap_or(0);
            let base = PathBuf::from("runs").join(format!(
                "{task}-{variant}-s{seed}-{now}-{}",
                std::process::id()
            ));
            std::fs::create_dir_all("runs").context("creating runs/")?;
            for n in 1.. {
                let candidate = if n == 1 {
                    base.clone()
                } else {
                    PathBuf::from(format!("{}-{n}", base.display()))
                };
                match std::fs::create_dir(&candidate) {
                    Ok(()) => return Ok(candidate),
                    Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => continue,
                    Err(e) => {
                        return Err(e).with_context(|| {
                            format!("creating run directory {}", candidate.display())
                        })
                    }
                }
            }
            unreachable!("some suffix is free")
        }
    };
    if dir.exists()
        && std::fs::read_dir(&dir)
            .map(|mut d| d.next().is_some())
            .unwrap_or(true)
    {
        bail!(
            "run directory {} already exists and is not empty; pick another --out",
            dir.display()
        );
    }
    std::fs::create_dir_all(&dir)
        .with_context(|| format!("creating run directory {}", dir.display()))?;
    Ok(dir)
}
