//! The venv and the repository's `python/` scripts that the pipelines run.

use std::path::{Path, PathBuf};

use anyhow::Result;

/// The venv's Python interpreter, for the PyTorch side of parity checks and benchmarks.
pub fn venv_python() -> Result<PathBuf> {
    Ok(envs::Venv::locate()?.python)
}

/// The repository's `python/` folder (scripts run in the venv): `WT_PYTHON_DIR`, else the
/// source tree this binary was built from.
pub fn python_dir() -> PathBuf {
    std::env::var_os("WT_PYTHON_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("../python"))
}
