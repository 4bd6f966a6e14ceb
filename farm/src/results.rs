//! Episodes on disk as they end: `episodes.jsonl`, one [`EpisodeRecord`] a line, each line
//! written whole and fsynced before the next episode is taken, so a killed farm leaves a file
//! that parses, and `--resume` knows exactly which seeds are done.
//!
//! Beside it, `farm.json` says what the episodes are of (checkpoint, task, seeds, settings that
//! change results): a resume against other settings is refused instead of mixing two runs.

use std::collections::HashSet;
use std::fs::File;
use std::io::{Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use control::EpisodeRecord;
use serde::{Deserialize, Serialize};

use crate::error::{io_at, FarmError};

/// An append-only, fsynced episode log.
#[derive(Debug)]
pub struct EpisodeLog {
    path: PathBuf,
    file: File,
    /// Bytes of whole lines: what a failed write is cut back to.
    len: u64,
}

impl EpisodeLog {
    /// A new, empty log at `path` (an existing file is replaced: a new evaluation).
    pub fn create(path: &Path) -> Result<EpisodeLog, FarmError> {
        let file = File::create(path).map_err(io_at(path))?;
        file.sync_all().map_err(io_at(path))?;
        Ok(EpisodeLog {
            path: path.to_path_buf(),
            file,
            len: 0,
        })
    }

    /// The log at `path` and the episodes in it, to append to. A last line cut off by a kill is
    /// dropped (its episode reruns); a bad line anywhere else is an error naming it.
    pub fn resume(path: &Path) -> Result<(EpisodeLog, Vec<EpisodeRecord>), FarmError> {
        let mut file = File::options()
            .read(true)
            .write(true)
            .open(path)
            .map_err(io_at(path))?;
        let mut text = String::new();
        file.read_to_string(&mut text).map_err(io_at(path))?;
        let whole = text.rfind('\n').map_or(0, |i| i + 1);
        let mut records = vec![];
        for (i, line) in text[..whole].lines().enumerate() {
            let r: EpisodeRecord = serde_json::from_str(line).map_err(|e| FarmError::Resume {
                path: path.to_path_buf(),
                reason: format!("line {}: {e}", i + 1),
            })?;
            records.push(r);
        }
        let mut seen = HashSet::new();
        if let Some(r) = records.iter().find(|r| !seen.insert(r.seed)) {
            return Err(FarmError::Resume {
                path: path.to_path_buf(),
                reason: format!("seed {} appears twice", r.seed),
            });
        }
        file.set_len(whole as u64).map_err(io_at(path))?;
        file.seek(SeekFrom::End(0)).map_err(io_at(path))?;
        Ok((
            EpisodeLog {
                path: path.to_path_buf(),
                file,
                len: whole as u64,
            },
            records,
        ))
    }

    /// Appends `record` and fsyncs. On failure (a full disk) the file is cut back to its last
    /// whole line, so what was written stays parseable.
    pub fn append(&mut self, record: &EpisodeRecord) -> Result<(), FarmError> {
        let mut line = serde_json::to_string(record).map_err(|e| FarmError::Io {
            path: self.path.clone(),
            cause: std::io::Error::other(e),
        })?;
        line.push('\n');
        match self
            .file
            .write_all(line.as_bytes())
            .and_then(|()| self.file.sync_data())
        {
            Ok(()) => {
                self.len += line.len() as u64;
                Ok(())
            }
            Err(e) => {
                let _ = self.file.set_len(self.len);
                let _ = self.file.seek(SeekFrom::Start(self.len));
                let _ = self.file.sync_data();
                Err(FarmError::Io {
                    path: self.path.clone(),
                    cause: e,
                })
            }
        }
    }

    /// Where it is.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

/// What a farm run's episodes are of: `farm.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    /// The checkpoint's step directory.
    pub checkpoint: String,
    /// SHA-256 of its policy weights.
    pub policy_sha256: String,
    /// Task.
    pub task: String,
    /// Every episode seed of the run.
    pub seeds: Vec<u64>,
    /// The settings that change an episode's outcome (the rest, such as the layout or the
    /// timeouts, may differ between a run and its resume).
    pub outcome_settings: serde_json::Value,
}

impl Manifest {
    /// Writes it atomically (a temporary name, then a rename).
    pub fn write(&self, path: &Path) -> Result<(), FarmError> {
        let text = serde_json::to_string_pretty(self).map_err(|e| FarmError::Io {
            path: path.to_path_buf(),
            cause: std::io::Error::other(e),
        })?;
        procs::write_atomic(path, text.as_bytes()).map_err(io_at(path))
    }

    /// Refuses to resume under `self` the run `path` describes, naming what differs.
    pub fn check_resumable(&self, path: &Path) -> Result<(), FarmError> {
        let text = std::fs::read_to_string(path).map_err(io_at(path))?;
        let old: Manifest = serde_json::from_str(&text).map_err(|e| FarmError::Resume {
            path: path.to_path_buf(),
            reason: e.to_string(),
        })?;
        let differs = |what: &str, a: String, b: String| {
            Err(FarmError::Resume {
                path: path.to_path_buf(),
                reason: format!("cannot resume: {what} was {a}, now {b}"),
            })
        };
        if old.policy_sha256 != self.policy_sha256 {
            return differs("the checkpoint", old.checkpoint, self.checkpoint.clone());
        }
        if old.task != self.task {
            return differs("the task", old.task, self.task.clone());
        }
        if old.seeds != self.seeds {
            let r =
                |s: &[u64]| format!("{} seeds from {}", s.len(), s.first().copied().unwrap_or(0));
            return differs("the episode seeds", r(&old.seeds), r(&self.seeds));
        }
        if old.outcome_settings != self.outcome_settings {
            return differs(
                "the settings",
                old.outcome_settings.to_string(),
                self.outcome_settings.to_string(),
            );
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn record(seed: u64) -> EpisodeRecord {
        EpisodeRecord {
            actor: 0,
            slot: 0,
            seed,
            ret: Some(1.5),
            score: Some(3.0),
            success: true,
            length: 9,
            model_version: 1,
            error: None,
            trace: None,
        }
    }

    #[test]
    fn a_resumed_log_drops_a_torn_tail_and_appends_after_it() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("episodes.jsonl");
        let mut log = EpisodeLog::create(&path).unwrap();
        log.append(&record(1)).unwrap();
        log.append(&record(2)).unwrap();
        drop(log);
        // A kill in the middle of a write: half a line at the end.
        let mut f = File::options().append(true).open(&path).unwrap();
        f.write_all(b"{\"actor\":0,\"slot\":0,\"se").unwrap();
        drop(f);
        let (mut log, done) = EpisodeLog::resume(&path).unwrap();
        assert_eq!(done.iter().map(|r| r.seed).collect::<Vec<_>>(), [1, 2]);
        log.append(&record(3)).unwrap();
        let (_, all) = EpisodeLog::resume(&path).unwrap();
        assert_eq!(all.iter().map(|r| r.seed).collect::<Vec<_>>(), [1, 2, 3]);
    }

    #[test]
    fn a_bad_line_in_the_middle_or_a_repeated_seed_is_named() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("episodes.jsonl");
        let good = serde_json::to_string(&record(1)).unwrap();
        std::fs::write(&path, format!("{good}\nnot json\n{good}\n")).unwrap();
        let e = EpisodeLog::resume(&path).unwrap_err().to_string();
        assert!(e.contains("episodes.jsonl") && e.contains("line 2"), "{e}");
        std::fs::write(&path, format!("{good}\n{good}\n")).unwrap();
        let e = EpisodeLog::resume(&path).unwrap_err().to_string();
        assert!(e.contains("seed 1 appears twice"), "{e}");
    }

    #[test]
    fn a_manifest_refuses_a_resume_with_other_seeds_or_weights() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("farm.json");
        let m = Manifest {
            checkpoint: "a".into(),
            policy_sha256: "00".into(),
            task: "hopper".into(),
            seeds: vec![1, 2],
            outcome_settings: serde_json::json!({"return_target": 95.0}),
        };
        m.write(&path).unwrap();
        m.check_resumable(&path).unwrap();
        let more = Manifest {
            seeds: vec![1, 2, 3],
            ..m.clone()
        };
        assert!(more
            .check_resumable(&path)
            .unwrap_err()
            .to_string()
            .contains("episode seeds"));
        let other = Manifest {
            policy_sha256: "11".into(),
            ..m.clone()
        };
        assert!(other
            .check_resumable(&path)
            .unwrap_err()
            .to_string()
            .contains("checkpoint"));
        let target = Manifest {
            outcome_settings: serde_json::json!({"return_target": 50.0}),
            ..m
        };
        assert!(target
            .check_resumable(&path)
            .unwrap_err()
            .to_string()
            .contains("settings"));
    }
}
