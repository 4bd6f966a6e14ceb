//! Writes a flat D4RL-layout HDF5 file, atomically.
//!
//! The file is written to `<out>.tmp-<pid>` beside `out` and renamed over it only when complete,
//! so a reader never sees half a dataset and a failed run leaves nothing behind. Keys with a `/`
//! (`infos/goal`) go into groups, as h5py paths do. Flags are written as HDF5's bool type, an int8
//! enum `{FALSE = 0, TRUE = 1}`, which is what h5py writes and reads back as numpy `bool`.

use std::path::{Path, PathBuf};

use hdf5::types::VarLenUnicode;
use ndarray::{ArrayView1, ArrayView2};

use crate::error::WriteError;

/// One dataset of the file.
#[derive(Debug, Clone, Copy)]
pub enum Column<'a> {
    /// `(rows,)` float32.
    Vector(&'a [f32]),
    /// `(rows, width)` float32, row-major.
    Matrix {
        /// `rows * width` values.
        data: &'a [f32],
        /// Values per row.
        width: usize,
    },
    /// `(rows,)` bool.
    Flags(&'a [bool]),
}

impl Column<'_> {
    fn rows(&self) -> Option<usize> {
        match *self {
            Column::Vector(v) => Some(v.len()),
            Column::Flags(v) => Some(v.len()),
            Column::Matrix { data, width } => {
                (width > 0 && data.len() % width == 0).then(|| data.len() / width)
            }
        }
    }
}

/// Writes `columns` (name, data) and the root string attributes `attrs` to `out`, replacing any
/// file there. Creates `out`'s parent directory if needed. All columns must have `rows` rows.
pub fn write(
    out: &Path,
    rows: usize,
    columns: &[(&str, Column<'_>)],
    attrs: &[(&str, &str)],
) -> Result<(), WriteError> {
    for (name, col) in columns {
        if col.rows() != Some(rows) {
            // A caller's bug, not a user's; still an error rather than a panic, naming the column.
            return Err(hdf5_err(
                out,
                format!("column `{name}` does not hold {rows} rows"),
            ));
        }
    }
    if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|cause| WriteError::Io {
            path: dir.to_path_buf(),
            cause,
        })?;
    }
    let tmp = TempFile::beside(out);
    write_file(&tmp.0, columns, attrs).map_err(|e| hdf5_err(out, e.to_string()))?;
    tmp.commit(out)
}

fn write_file(
    path: &Path,
    columns: &[(&str, Column<'_>)],
    attrs: &[(&str, &str)],
) -> hdf5::Result<()> {
    // The library prints its error stack to stderr by default; our errors carry the message.
    hdf5::silence_errors(true);
    let file = hdf5::File::create(path)?;
    for (name, col) in columns {
        let (group, leaf) = match name.rsplit_once('/') {
            Some((parent, leaf)) => (ensure_group(&file, parent)?, leaf),
            None => ((*file).clone(), *name),
        };
        let builder = group.new_dataset_builder();
        match *col {
            Column::Vector(v) => builder.with_data(ArrayView1::from(v)).create(leaf)?,
            Column::Flags(v) => builder.with_data(ArrayView1::from(v)).create(leaf)?,
            Column::Matrix { data, width } => builder
                .with_data(ArrayView2::from_shape((data.len() / width, width), data)?)
                .create(leaf)?,
        };
    }
    for (name, value) in attrs {
        let value: VarLenUnicode = value
            .parse()
            .map_err(|e| hdf5::Error::from(format!("attribute `{name}`: {e}")))?;
        file.new_attr::<VarLenUnicode>()
            .create(*name)?
            .write_scalar(&value)?;
    }
    file.close()
}

fn ensure_group(file: &hdf5::File, path: &str) -> hdf5::Result<hdf5::Group> {
    let mut group: hdf5::Group = (**file).clone();
    for part in path.split('/') {
        group = match group.group(part) {
            Ok(g) => g,
            Err(_) => group.create_group(part)?,
        };
    }
    Ok(group)
}

fn hdf5_err(path: &Path, message: String) -> WriteError {
    WriteError::Hdf5 {
        path: path.to_path_buf(),
        message,
    }
}

/// `<out>.tmp-<pid>`, removed on drop unless renamed into place.
struct TempFile(PathBuf);

impl TempFile {
    fn beside(out: &Path) -> TempFile {
        let mut name = out
            .file_name()
            .map(|n| n.to_os_string())
            .unwrap_or_default();
        name.push(format!(".tmp-{}", std::process::id()));
        TempFile(out.with_file_name(name))
    }

    fn commit(self, out: &Path) -> Result<(), WriteError> {
        std::fs::rename(&self.0, out).map_err(|cause| WriteError::Io {
            path: out.to_path_buf(),
            cause,
        })?;
        std::mem::forget(self);
        Ok(())
    }
}

impl Drop for TempFile {
    fn drop(&mut self) {
        // Nothing to report if it was never created.
        let _ = std::fs::remove_file(&self.0);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn writes_columns_groups_and_attrs() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("sub/x.hdf5");
        let obs = [1.0f32, 2.0, 3.0, 4.0, 5.0, 6.0];
        let cols = [
            (
                "observations",
                Column::Matrix {
                    data: &obs,
                    width: 2,
                },
            ),
            ("rewards", Column::Vector(&[0.0, 1.0, 0.0])),
            ("timeouts", Column::Flags(&[false, true, false])),
            (
                "infos/goal",
                Column::Matrix {
                    data: &obs,
                    width: 2,
                },
            ),
        ];
        write(&out, 3, &cols, &[("wt_task", "pointmaze-large")]).unwrap();

        let f = hdf5::File::open(&out).unwrap();
        assert_eq!(f.dataset("observations").unwrap().shape(), vec![3, 2]);
        assert_eq!(
            f.dataset("infos/goal").unwrap().read_raw::<f32>().unwrap(),
            obs.to_vec()
        );
        assert_eq!(
            f.dataset("timeouts").unwrap().read_raw::<bool>().unwrap(),
            vec![false, true, false]
        );
        let task: VarLenUnicode = f.attr("wt_task").unwrap().read_scalar().unwrap();
        assert_eq!(task.as_str(), "pointmaze-large");
        // Only the final file remains.
        assert_eq!(std::fs::read_dir(out.parent().unwrap()).unwrap().count(), 1);
    }

    #[test]
    fn a_failed_write_leaves_nothing() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("x.hdf5");
        let cols = [
            ("rewards", Column::Vector(&[0.0, 1.0])),
            ("rewards", Column::Vector(&[0.0, 1.0])),
        ];
        let err = write(&out, 2, &cols, &[]).unwrap_err();
        assert!(matches!(err, WriteError::Hdf5 { .. }), "{err}");
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);

        let err = write(&out, 3, &[("rewards", Column::Vector(&[0.0]))], &[]).unwrap_err();
        assert!(err.to_string().contains("rewards"), "{err}");
    }
}
