//! Finding the Python venv that the embedded interpreter loads its packages from.
//!
//! The interpreter pyo3 embeds knows nothing of the venv: it computes its prefix from libpython's
//! build location, so without help it sees only the base Python's packages (docs/benchmarks.md). We therefore find the venv
//! ourselves and hand its site-packages to `site.addsitedir` (see [`crate::env::init_python`]).

use std::path::{Path, PathBuf};

use crate::error::EnvError;

/// The venv baked in at build time by `build.rs` (scripts/env.sh exports `WT_VENV`).
const BUILT_VENV: Option<&str> = option_env!("WT_VENV_BUILT");

/// A venv that exists on disk, with the Python version it was made from.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Venv {
    /// The venv's directory.
    pub root: PathBuf,
    /// `<root>/lib/pythonX.Y/site-packages`.
    pub site_packages: PathBuf,
    /// `<root>/bin/python`: the embedded interpreter takes it as its program name, so it finds
    /// `pyvenv.cfg` and sets itself up as this venv's Python.
    pub python: PathBuf,
    /// The full version from `pyvenv.cfg`, such as `3.11.7`.
    pub version: String,
}

impl Venv {
    /// The venv to use: `WT_VENV` at run time if set and non-empty, else the one this crate was
    /// built with.
    pub fn locate() -> Result<Venv, EnvError> {
        let runtime = std::env::var_os("WT_VENV").filter(|v| !v.is_empty());
        let root = match (runtime, BUILT_VENV) {
            (Some(v), _) => PathBuf::from(v),
            (None, Some(built)) => PathBuf::from(built),
            (None, None) => return Err(EnvError::VenvUnset),
        };
        Venv::open(&root)
    }

    /// Checks that `root` is a venv with a site-packages directory and reads its version.
    pub fn open(root: &Path) -> Result<Venv, EnvError> {
        let missing = |reason: String| EnvError::VenvMissing {
            path: root.to_path_buf(),
            reason,
        };
        if !root.is_dir() {
            return Err(missing("no such directory".into()));
        }
        let cfg_path = root.join("pyvenv.cfg");
        let cfg = std::fs::read_to_string(&cfg_path)
            .map_err(|e| missing(format!("cannot read {}: {e}", cfg_path.display())))?;
        let version = pyvenv_version(&cfg)
            .ok_or_else(|| missing(format!("{} has no `version` line", cfg_path.display())))?;
        let site_packages = root
            .join("lib")
            .join(format!("python{}", major_minor(&version)))
            .join("site-packages");
        if !site_packages.is_dir() {
            return Err(missing(format!(
                "{} does not exist",
                site_packages.display()
            )));
        }
        let python = ["python", "python3"]
            .iter()
            .map(|name| root.join("bin").join(name))
            .find(|p| p.exists())
            .ok_or_else(|| {
                missing(format!(
                    "neither bin/python nor bin/python3 exists in {}",
                    root.display()
                ))
            })?;
        Ok(Venv {
            root: root.to_path_buf(),
            site_packages,
            python,
            version,
        })
    }

    /// `X.Y` of the venv's Python.
    pub fn major_minor(&self) -> &str {
        major_minor(&self.version)
    }
}

/// The `version` (CPython's venv) or `version_info` (uv) value of a `pyvenv.cfg`.
fn pyvenv_version(cfg: &str) -> Option<String> {
    cfg.lines().find_map(|line| {
        let (key, value) = line.split_once('=')?;
        matches!(key.trim(), "version" | "version_info").then(|| value.trim().to_string())
    })
}

/// `3.11` of `3.11.7` (or of `3.11.7.final.0`).
fn major_minor(version: &str) -> &str {
    match version.match_indices('.').nth(1) {
        Some((i, _)) => &version[..i],
        None => version,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_version_lines() {
        let cpython = "home = /x/bin\ninclude-system-site-packages = false\nversion = 3.11.7\n";
        assert_eq!(pyvenv_version(cpython).as_deref(), Some("3.11.7"));
        let uv = "home = /x\nimplementation = CPython\nversion_info = 3.12.1.final.0\n";
        assert_eq!(pyvenv_version(uv).as_deref(), Some("3.12.1.final.0"));
        assert_eq!(pyvenv_version("home = /x\n"), None);
        assert_eq!(major_minor("3.11.7"), "3.11");
        assert_eq!(major_minor("3.12.1.final.0"), "3.12");
    }

    #[test]
    fn missing_venv_says_how_to_fix_it() {
        let dir = tempfile::tempdir().unwrap();
        let err = Venv::open(&dir.path().join("nope")).unwrap_err();
        assert!(matches!(err, EnvError::VenvMissing { .. }));
        let msg = err.to_string();
        assert!(
            msg.contains("nope") && msg.contains("scripts/main.sh") && msg.contains("WT_VENV"),
            "{msg}"
        );

        // A directory with a pyvenv.cfg but no site-packages is not a usable venv either.
        std::fs::write(dir.path().join("pyvenv.cfg"), "version = 3.11.7\n").unwrap();
        let msg = Venv::open(dir.path()).unwrap_err().to_string();
        assert!(msg.contains("lib/python3.11/site-packages"), "{msg}");
    }
}
