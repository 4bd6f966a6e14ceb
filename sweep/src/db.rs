//! The results database: SQLite at `<sweep dir>/results.sqlite`, in WAL mode, so that readers
//! (`wt sweep status`, `wt report`) see a consistent state at every moment, also while a sweep
//! writes and after a `kill -9`. Keys are unique, and every insert of a result ignores a row
//! that is already there, so a rerun can never duplicate one.
//!
//! Tables:
//! - `cells`: id, index, label, group, seed, the resolved config, status
//!   (`pending`, `running`, `done`, `failed`), error, timings, the final checkpoint's hash;
//! - `episodes`: (cell, checkpoint step, episode seed) -> return, score, success, length,
//!   model version, error;
//! - `train_metrics`: (cell, model, step, key) -> value;
//! - `evals`: (cell, checkpoint step) -> the farm's throughput and latency.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use control::EpisodeRecord;
use rusqlite::{params, Connection, OptionalExtension};

use crate::error::SweepError;
use crate::spec::Cell;

/// A cell's status.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Status {
    /// Not started.
    Pending,
    /// Started by a process that may or may not still run (a `kill -9` leaves it so).
    Running,
    /// Trained and evaluated.
    Done,
    /// Stopped by an error, recorded.
    Failed,
    /// Stopped by a signal; it goes on from its resume point when the sweep runs again.
    Interrupted,
}

impl Status {
    /// The name stored.
    pub fn as_str(self) -> &'static str {
        match self {
            Status::Pending => "pending",
            Status::Running => "running",
            Status::Done => "done",
            Status::Failed => "failed",
            Status::Interrupted => "interrupted",
        }
    }

    fn parse(s: &str) -> Status {
        match s {
            "running" => Status::Running,
            "done" => Status::Done,
            "failed" => Status::Failed,
            "interrupted" => Status::Interrupted,
            _ => Status::Pending,
        }
    }
}

/// A cell as stored.
#[derive(Debug, Clone, PartialEq)]
pub struct CellRow {
    /// Id.
    pub id: String,
    /// Order in the spec.
    pub index: usize,
    /// `global goal, seed 1`: the display names of its grid values, and its seed.
    pub label: String,
    /// The grid assignments without the seed.
    pub group: String,
    /// Training seed.
    pub seed: u64,
    /// Status.
    pub status: Status,
    /// Why it failed.
    pub error: Option<String>,
    /// Seconds of training (the trainer's own wall time).
    pub train_s: Option<f64>,
    /// Seconds of the farm's rollouts, from its start barrier, over every checkpoint evaluated.
    pub eval_s: Option<f64>,
    /// Seconds of the sweep's own work for the cell: config, data load, farm start-up, database
    /// and file writes (the cell process's wall time less the two above).
    pub overhead_s: Option<f64>,
    /// Unix time it last started.
    pub started: Option<f64>,
    /// Unix time it ended.
    pub finished: Option<f64>,
}

/// A training metric's last value in a cell's `train.jsonl`.
#[derive(Debug, Clone, PartialEq)]
pub struct FinalMetric {
    /// The cell.
    pub cell: String,
    /// `waypoint` or `policy`.
    pub model: String,
    /// `val_nll`, `steps_per_s`, ...
    pub key: String,
    /// The step it was logged at.
    pub step: u64,
    /// Its value.
    pub value: f64,
}

/// An episode as stored.
#[derive(Debug, Clone, PartialEq)]
pub struct EpisodeRow {
    /// Cell id.
    pub cell: String,
    /// Checkpoint step evaluated.
    pub step: u64,
    /// Episode seed.
    pub seed: u64,
    /// Return; None where not finite or failed.
    pub ret: Option<f64>,
    /// Normalised score.
    pub score: Option<f64>,
    /// Success.
    pub success: bool,
    /// Length.
    pub length: u64,
    /// Model version that answered its last step.
    pub model_version: u64,
    /// Why it failed.
    pub error: Option<String>,
}

/// One evaluation's farm figures.
#[derive(Debug, Clone, PartialEq)]
pub struct EvalRow {
    /// Cell id.
    pub cell: String,
    /// Checkpoint step.
    pub step: u64,
    /// Env steps per second.
    pub steps_per_s: f64,
    /// Round trip p50, microseconds.
    pub rt_p50_us: f64,
    /// Round trip p99, microseconds.
    pub rt_p99_us: f64,
}

/// The open database.
pub struct Db {
    conn: Connection,
    path: PathBuf,
}

const SCHEMA: &str = "
CREATE TABLE IF NOT EXISTS cells (
    id TEXT PRIMARY KEY, idx INTEGER NOT NULL, label TEXT NOT NULL, grp TEXT NOT NULL, seed INTEGER NOT NULL,
    config TEXT NOT NULL, status TEXT NOT NULL DEFAULT 'pending', error TEXT,
    train_s REAL, eval_s REAL, overhead_s REAL, started REAL, finished REAL, checkpoint_sha256 TEXT);
CREATE TABLE IF NOT EXISTS episodes (
    cell TEXT NOT NULL, step INTEGER NOT NULL, seed INTEGER NOT NULL,
    ret REAL, score REAL, success INTEGER NOT NULL, length INTEGER NOT NULL, model_version INTEGER NOT NULL, error TEXT,
    PRIMARY KEY (cell, step, seed));
CREATE TABLE IF NOT EXISTS train_metrics (
    cell TEXT NOT NULL, model TEXT NOT NULL, step INTEGER NOT NULL, key TEXT NOT NULL, value REAL NOT NULL,
    PRIMARY KEY (cell, model, step, key));
CREATE TABLE IF NOT EXISTS evals (
    cell TEXT NOT NULL, step INTEGER NOT NULL, steps_per_s REAL NOT NULL, rt_p50_us REAL NOT NULL, rt_p99_us REAL NOT NULL,
    PRIMARY KEY (cell, step));
";

fn unix_now() -> f64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs_f64())
        .unwrap_or(0.0)
}

/// How long a connection waits for another one's lock before it gives up.
const BUSY_PATIENCE: Duration = Duration::from_secs(30);

/// Puts the file in WAL mode (a property of the file: every later open finds it so). The switch
/// needs the file to itself and SQLite answers it busy at once, without its busy handler, so
/// shards that open a new sweep's database together wait here for each other.
fn use_wal(conn: &Connection, patience: Duration) -> Result<(), String> {
    let deadline = Instant::now() + patience;
    let mode = |r: &rusqlite::Row| r.get::<_, String>(0);
    loop {
        let now = conn
            .query_row("PRAGMA journal_mode", [], mode)
            .map_err(|e| e.to_string())?;
        if now.eq_ignore_ascii_case("wal") {
            return Ok(());
        }
        let refused = match conn.pragma_update_and_check(None, "journal_mode", "WAL", mode) {
            Ok(set) if set.eq_ignore_ascii_case("wal") => return Ok(()),
            Ok(set) => format!("the journal mode stayed {set}"),
            Err(e) if e.sqlite_error_code() == Some(rusqlite::ErrorCode::DatabaseBusy) => {
                e.to_string()
            }
            Err(e) => return Err(e.to_string()),
        };
        if Instant::now() >= deadline {
            return Err(format!(
                "could not switch to WAL mode within {} s: {refused}",
                patience.as_secs()
            ));
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

impl Db {
    /// Opens (creating) the database at `path`, in WAL mode, waiting up to 30 s for another
    /// writer's lock.
    pub fn open(path: &Path) -> Result<Db, SweepError> {
        let err = |e: rusqlite::Error| SweepError::Db {
            path: path.to_path_buf(),
            message: e.to_string(),
        };
        let conn = Connection::open(path).map_err(err)?;
        conn.busy_timeout(BUSY_PATIENCE).map_err(err)?;
        use_wal(&conn, BUSY_PATIENCE).map_err(|message| SweepError::Db {
            path: path.to_path_buf(),
            message,
        })?;
        // Each commit reaches the disk before it returns: a kill -9 never loses a row.
        conn.pragma_update(None, "synchronous", "FULL")
            .map_err(err)?;
        conn.execute_batch(SCHEMA).map_err(err)?;
        Ok(Db {
            conn,
            path: path.to_path_buf(),
        })
    }

    fn err(&self) -> impl Fn(rusqlite::Error) -> SweepError + '_ {
        |e| SweepError::Db {
            path: self.path.clone(),
            message: e.to_string(),
        }
    }

    /// Adds the cells not yet known (as pending); known ones keep their state.
    pub fn add_cells(
        &self,
        cells: &[Cell],
        config_of: impl Fn(&Cell) -> String,
    ) -> Result<(), SweepError> {
        for c in cells {
            self.conn
                .execute(
                    "INSERT OR IGNORE INTO cells (id, idx, label, grp, seed, config) VALUES (?1, ?2, ?3, ?4, ?5, ?6)",
                    params![c.id, c.index as i64, c.label(), c.group(), c.seed as i64, config_of(c)],
                )
                .map_err(self.err())?;
        }
        Ok(())
    }

    /// Every cell, in spec order.
    pub fn cells(&self) -> Result<Vec<CellRow>, SweepError> {
        let mut st = self.conn.prepare("SELECT id, idx, label, grp, seed, status, error, train_s, eval_s, overhead_s, started, finished FROM cells ORDER BY idx").map_err(self.err())?;
        let rows = st
            .query_map([], |r| {
                Ok(CellRow {
                    id: r.get(0)?,
                    index: r.get::<_, i64>(1)? as usize,
                    label: r.get(2)?,
                    group: r.get(3)?,
                    seed: r.get::<_, i64>(4)? as u64,
                    status: Status::parse(&r.get::<_, String>(5)?),
                    error: r.get(6)?,
                    train_s: r.get(7)?,
                    eval_s: r.get(8)?,
                    overhead_s: r.get(9)?,
                    started: r.get(10)?,
                    finished: r.get(11)?,
                })
            })
            .map_err(self.err())?;
        rows.collect::<Result<_, _>>().map_err(self.err())
    }

    /// The status of one cell.
    pub fn status(&self, id: &str) -> Result<Option<Status>, SweepError> {
        let s: Option<String> = self
            .conn
            .query_row("SELECT status FROM cells WHERE id = ?1", [id], |r| r.get(0))
            .optional()
            .map_err(self.err())?;
        Ok(s.map(|s| Status::parse(&s)))
    }

    /// Marks a cell running (now).
    pub fn start_cell(&self, id: &str) -> Result<(), SweepError> {
        self.conn.execute("UPDATE cells SET status = 'running', error = NULL, started = ?2, finished = NULL WHERE id = ?1", params![id, unix_now()]).map_err(self.err())?;
        Ok(())
    }

    /// Marks a cell done, with its timings and checkpoint hash.
    pub fn finish_cell(
        &self,
        id: &str,
        train_s: f64,
        eval_s: f64,
        overhead_s: f64,
        checkpoint_sha256: &str,
    ) -> Result<(), SweepError> {
        self.conn
            .execute(
                "UPDATE cells SET status = 'done', train_s = ?2, eval_s = ?3, overhead_s = ?4, checkpoint_sha256 = ?5, finished = ?6 WHERE id = ?1",
                params![id, train_s, eval_s, overhead_s, checkpoint_sha256, unix_now()],
            )
            .map_err(self.err())?;
        Ok(())
    }

    /// Marks a cell failed with `error`.
    pub fn fail_cell(&self, id: &str, error: &str) -> Result<(), SweepError> {
        self.conn
            .execute(
                "UPDATE cells SET status = 'failed', error = ?2, finished = ?3 WHERE id = ?1",
                params![id, error, unix_now()],
            )
            .map_err(self.err())?;
        Ok(())
    }

    /// Marks a cell interrupted: stopped by a signal, not by an error.
    pub fn interrupt_cell(&self, id: &str) -> Result<(), SweepError> {
        self.conn
            .execute(
                "UPDATE cells SET status = 'interrupted', finished = ?2 WHERE id = ?1",
                params![id, unix_now()],
            )
            .map_err(self.err())?;
        Ok(())
    }

    /// Records an episode of the evaluation of `cell` at checkpoint `step` (once).
    pub fn add_episode(&self, cell: &str, step: u64, e: &EpisodeRecord) -> Result<(), SweepError> {
        self.conn
            .execute(
                "INSERT OR IGNORE INTO episodes (cell, step, seed, ret, score, success, length, model_version, error) VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9)",
                params![cell, step as i64, e.seed as i64, e.ret, e.score, e.success, e.length as i64, e.model_version as i64, e.error],
            )
            .map_err(self.err())?;
        Ok(())
    }

    /// Episode seeds already recorded for `cell` at `step`.
    pub fn episode_seeds(&self, cell: &str, step: u64) -> Result<Vec<u64>, SweepError> {
        let mut st = self
            .conn
            .prepare("SELECT seed FROM episodes WHERE cell = ?1 AND step = ?2 ORDER BY seed")
            .map_err(self.err())?;
        let rows = st
            .query_map(params![cell, step as i64], |r| r.get::<_, i64>(0))
            .map_err(self.err())?;
        rows.map(|r| r.map(|s| s as u64))
            .collect::<Result<_, _>>()
            .map_err(self.err())
    }

    /// Every episode, ordered by cell, step and seed.
    pub fn episodes(&self) -> Result<Vec<EpisodeRow>, SweepError> {
        let mut st = self.conn.prepare("SELECT cell, step, seed, ret, score, success, length, model_version, error FROM episodes ORDER BY cell, step, seed").map_err(self.err())?;
        let rows = st
            .query_map([], |r| {
                Ok(EpisodeRow {
                    cell: r.get(0)?,
                    step: r.get::<_, i64>(1)? as u64,
                    seed: r.get::<_, i64>(2)? as u64,
                    ret: r.get(3)?,
                    score: r.get(4)?,
                    success: r.get(5)?,
                    length: r.get::<_, i64>(6)? as u64,
                    model_version: r.get::<_, i64>(7)? as u64,
                    error: r.get(8)?,
                })
            })
            .map_err(self.err())?;
        rows.collect::<Result<_, _>>().map_err(self.err())
    }

    /// Records training metrics of `cell` (once each), in one transaction.
    pub fn add_train_metrics(
        &self,
        cell: &str,
        rows: &[(String, u64, String, f64)],
    ) -> Result<(), SweepError> {
        let path = self.path.clone();
        let err = |e: rusqlite::Error| SweepError::Db {
            path: path.clone(),
            message: e.to_string(),
        };
        // One connection, no nested transaction: `unchecked` only skips the borrow check.
        let tx = self.conn.unchecked_transaction().map_err(err)?;
        for (model, step, key, value) in rows {
            tx.execute("INSERT OR IGNORE INTO train_metrics (cell, model, step, key, value) VALUES (?1, ?2, ?3, ?4, ?5)", params![cell, model, *step as i64, key, value]).map_err(err)?;
        }
        tx.commit().map_err(err)
    }

    /// Every cell's last value of each training metric: (cell, model, key) -> (step, value).
    pub fn final_train_metrics(&self) -> Result<Vec<FinalMetric>, SweepError> {
        let mut st = self
            .conn
            .prepare("SELECT cell, model, key, step, value FROM train_metrics t WHERE step = (SELECT MAX(step) FROM train_metrics u WHERE u.cell = t.cell AND u.model = t.model AND u.key = t.key) ORDER BY cell, model, key")
            .map_err(self.err())?;
        let rows = st
            .query_map([], |r| {
                Ok(FinalMetric {
                    cell: r.get(0)?,
                    model: r.get(1)?,
                    key: r.get(2)?,
                    step: r.get::<_, i64>(3)? as u64,
                    value: r.get(4)?,
                })
            })
            .map_err(self.err())?;
        rows.collect::<Result<_, _>>().map_err(self.err())
    }

    /// Records one evaluation's farm figures.
    pub fn add_eval(&self, e: &EvalRow) -> Result<(), SweepError> {
        self.conn
            .execute("INSERT OR REPLACE INTO evals (cell, step, steps_per_s, rt_p50_us, rt_p99_us) VALUES (?1, ?2, ?3, ?4, ?5)", params![e.cell, e.step as i64, e.steps_per_s, e.rt_p50_us, e.rt_p99_us])
            .map_err(self.err())?;
        Ok(())
    }

    /// Every evaluation's farm figures.
    pub fn evals(&self) -> Result<Vec<EvalRow>, SweepError> {
        let mut st = self.conn.prepare("SELECT cell, step, steps_per_s, rt_p50_us, rt_p99_us FROM evals ORDER BY cell, step").map_err(self.err())?;
        let rows = st
            .query_map([], |r| {
                Ok(EvalRow {
                    cell: r.get(0)?,
                    step: r.get::<_, i64>(1)? as u64,
                    steps_per_s: r.get(2)?,
                    rt_p50_us: r.get(3)?,
                    rt_p99_us: r.get(4)?,
                })
            })
            .map_err(self.err())?;
        rows.collect::<Result<_, _>>().map_err(self.err())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::spec::Spec;

    #[test]
    fn results_are_recorded_once_and_cells_keep_their_state_when_added_again() {
        let dir = tempfile::tempdir().unwrap();
        let db = Db::open(&dir.path().join("results.sqlite")).unwrap();
        let spec = Spec::parse(
            "[base]\n[sweep]\nseeds = [0, 1]\nepisodes = 2\n",
            Path::new("s.toml"),
        )
        .unwrap();
        let cells = spec.cells();
        db.add_cells(&cells, |_| "{}".into()).unwrap();
        db.start_cell(&cells[0].id).unwrap();
        db.add_cells(&cells, |_| "{}".into()).unwrap();
        assert_eq!(
            db.status(&cells[0].id).unwrap(),
            Some(Status::Running),
            "re-adding keeps the state"
        );
        let e = EpisodeRecord {
            actor: 0,
            slot: 0,
            seed: 1000,
            ret: Some(1.0),
            score: Some(2.0),
            success: true,
            length: 5,
            model_version: 10,
            error: None,
            trace: None,
        };
        db.add_episode(&cells[0].id, 10, &e).unwrap();
        db.add_episode(
            &cells[0].id,
            10,
            &EpisodeRecord {
                ret: Some(99.0),
                ..e.clone()
            },
        )
        .unwrap();
        let eps = db.episodes().unwrap();
        assert_eq!(eps.len(), 1, "a rerun cannot duplicate a row");
        assert_eq!(eps[0].ret, Some(1.0), "the first record stands");
        assert_eq!(db.episode_seeds(&cells[0].id, 10).unwrap(), [1000]);
        db.finish_cell(&cells[0].id, 1.0, 2.0, 0.1, "ab").unwrap();
        db.fail_cell(&cells[1].id, "NaN loss").unwrap();
        let rows = db.cells().unwrap();
        assert_eq!(
            (rows[0].status, rows[1].status),
            (Status::Done, Status::Failed)
        );
        assert_eq!(rows[1].error.as_deref(), Some("NaN loss"));
    }

    #[test]
    fn a_new_database_opens_while_another_connection_writes_to_it() {
        // Shards of one sweep start together on a directory without a database: while one writes
        // to the new file, another's switch to WAL is refused at once, and must wait, not fail.
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("results.sqlite");
        let holder = Connection::open(&path).unwrap();
        holder
            .execute_batch("CREATE TABLE held (x); BEGIN IMMEDIATE; INSERT INTO held VALUES (1);")
            .unwrap();
        let held = Duration::from_millis(400);
        let opened = std::thread::scope(|s| {
            let open = s.spawn(|| {
                let t = Instant::now();
                Db::open(&path).map(|db| (db.cells().map(|c| c.len()), t.elapsed()))
            });
            std::thread::sleep(held);
            holder.execute_batch("COMMIT").unwrap();
            open.join().unwrap()
        });
        let (cells, waited) = opened.expect("the open waits for the holder");
        assert_eq!(cells.unwrap(), 0);
        assert!(waited >= held / 2, "it waited for the lock: {waited:?}");
        let mode: String = Connection::open(&path)
            .unwrap()
            .query_row("PRAGMA journal_mode", [], |r| r.get(0))
            .unwrap();
        assert_eq!(mode, "wal", "the file is left in WAL mode");
    }
}
