//! A sweep's report (`sweep::report`) from its results database, with other sweeps' cells
//! joined in.

use std::path::{Path, PathBuf};

use anyhow::Result;
use sweep::report::{write_with, ReportOptions};

/// Writes the report of the sweep in `dir` (with the cells of the sweeps in `with`, their groups
/// prefixed with their folder names) into `dir`, and returns the lines saying what it wrote.
pub fn write(dir: &Path, with: &[PathBuf], options: &ReportOptions) -> Result<String> {
    let db = open(dir)?;
    let others = with
        .iter()
        .map(|d| Ok((d.as_path(), open(d)?)))
        .collect::<Result<Vec<_>>>()?;
    let others: Vec<(&Path, &sweep::Db)> = others.iter().map(|(d, db)| (*d, db)).collect();
    let s = write_with(dir, &db, &others, options)?;
    let mut text = format!(
        "report               {} cells done, {} failed, {} not finished; {} groups\n",
        s.done,
        s.failed,
        s.pending,
        s.groups.len()
    );
    for f in &s.files {
        text += &format!("wrote                {}\n", f.display());
    }
    Ok(text)
}

/// A sweep directory's results database.
pub fn open(dir: &Path) -> Result<sweep::Db> {
    let db_path = crate::sweeps::db_path(dir);
    anyhow::ensure!(db_path.exists(), "{}: no results.sqlite (not a sweep directory? `wt sweep run` makes one, `wt sweep collect` fills it after a cluster run)", dir.display());
    Ok(sweep::Db::open(&db_path)?)
}
