//! Checked reads of HDF5 keys. Errors name the file and key; floats of either width are
//! accepted (D4RL's medium-replay files are float64), flags may be bool or integer.

use std::path::Path;

use hdf5::types::{FloatSize, TypeDescriptor};
use hdf5::{Conversion, Dataset as H5Dataset, Group};

use crate::error::DataError;

pub(crate) fn hdf5_err(path: &Path, key: Option<&str>, e: hdf5::Error) -> DataError {
    DataError::Hdf5 {
        path: path.to_path_buf(),
        key: key.map(str::to_string),
        message: e.to_string(),
    }
}

pub(crate) fn open_file(path: &Path) -> Result<hdf5::File, DataError> {
    // HDF5 prints its own error stack to stderr by default; we report through DataError instead.
    hdf5::silence_errors(true);
    hdf5::File::open(path).map_err(|e| hdf5_err(path, None, e))
}

fn dataset(path: &Path, group: &Group, key: &str, expected: &str) -> Result<H5Dataset, DataError> {
    if !group.link_exists(key) {
        return Err(DataError::MissingKey {
            path: path.to_path_buf(),
            key: full_key(group, key),
            expected: expected.into(),
        });
    }
    group
        .dataset(key)
        .map_err(|e| hdf5_err(path, Some(&full_key(group, key)), e))
}

fn full_key(group: &Group, key: &str) -> String {
    let base = group.name();
    let base = base.trim_start_matches('/');
    if base.is_empty() {
        key.to_string()
    } else {
        format!("{base}/{key}")
    }
}

/// A float array of 1 or 2 dimensions, as f32 row-major, with its shape.
pub(crate) fn read_floats(
    path: &Path,
    group: &Group,
    key: &str,
    expected: &str,
) -> Result<(Vec<f32>, Vec<usize>), DataError> {
    let ds = dataset(path, group, key, expected)?;
    let name = full_key(group, key);
    let shape = ds.shape();
    let dtype = ds
        .dtype()
        .and_then(|t| t.to_descriptor())
        .map_err(|e| hdf5_err(path, Some(&name), e))?;
    let values = match dtype {
        TypeDescriptor::Float(FloatSize::U4) => ds.read_raw::<f32>(),
        TypeDescriptor::Float(FloatSize::U8) => ds
            .read_raw::<f64>()
            .map(|v| v.into_iter().map(|x| x as f32).collect()),
        other => {
            return Err(DataError::Dtype {
                path: path.to_path_buf(),
                key: name,
                got: format!("{other:?}"),
                expected: "float32 or float64".into(),
            })
        }
    }
    .map_err(|e| hdf5_err(path, Some(&name), e))?;
    Ok((values, shape))
}

/// A 2-D float array `(rows, width)`; `rows` is checked when given.
pub(crate) fn read_matrix(
    path: &Path,
    group: &Group,
    key: &str,
    rows: Option<usize>,
) -> Result<(Vec<f32>, usize), DataError> {
    let expected = match rows {
        Some(n) => format!("({n}, width) float"),
        None => "(rows, width) float".to_string(),
    };
    let (values, shape) = read_floats(path, group, key, &expected)?;
    match shape.as_slice() {
        [n, w] if rows.is_none_or(|r| r == *n) && *w > 0 => Ok((values, *w)),
        _ => Err(DataError::Shape {
            path: path.to_path_buf(),
            key: full_key(group, key),
            got: shape,
            expected,
        }),
    }
}

/// A 1-D float array of `rows` entries (a trailing unit axis is accepted).
pub(crate) fn read_vector(
    path: &Path,
    group: &Group,
    key: &str,
    rows: usize,
) -> Result<Vec<f32>, DataError> {
    let expected = format!("({rows},) float");
    let (values, shape) = read_floats(path, group, key, &expected)?;
    match shape.as_slice() {
        [n] | [n, 1] if *n == rows => Ok(values),
        _ => Err(DataError::Shape {
            path: path.to_path_buf(),
            key: full_key(group, key),
            got: shape,
            expected,
        }),
    }
}

/// A 1-D flag array of `rows` entries: bool, or an integer type read as `!= 0`.
pub(crate) fn read_flags(
    path: &Path,
    group: &Group,
    key: &str,
    rows: usize,
) -> Result<Vec<bool>, DataError> {
    let expected = format!("({rows},) bool");
    let ds = dataset(path, group, key, &expected)?;
    let name = full_key(group, key);
    let shape = ds.shape();
    if !matches!(shape.as_slice(), [n] if *n == rows) {
        return Err(DataError::Shape {
            path: path.to_path_buf(),
            key: name,
            got: shape,
            expected,
        });
    }
    let dtype = ds
        .dtype()
        .and_then(|t| t.to_descriptor())
        .map_err(|e| hdf5_err(path, Some(&name), e))?;
    let values = match dtype {
        // h5py writes bool as an int8 enum {FALSE, TRUE}, which is hdf5's own bool type.
        TypeDescriptor::Boolean | TypeDescriptor::Enum(_) => ds
            .read_raw::<bool>()
            .map(|v| v.into_iter().map(i64::from).collect()),
        TypeDescriptor::Integer(_) | TypeDescriptor::Unsigned(_) => ds
            .as_reader()
            .conversion(Conversion::Hard)
            .read_raw::<i64>(),
        other => {
            return Err(DataError::Dtype {
                path: path.to_path_buf(),
                key: name,
                got: format!("{other:?}"),
                expected: "bool or integer".into(),
            })
        }
    }
    .map_err(|e| hdf5_err(path, Some(&name), e))?;
    Ok(values.into_iter().map(|v| v != 0).collect())
}

/// A string attribute on the file's root group, if present.
pub(crate) fn string_attr(file: &hdf5::File, name: &str) -> Option<String> {
    let attr = file.attr(name).ok()?;
    attr.read_scalar::<hdf5::types::VarLenUnicode>()
        .map(|s| s.to_string())
        .ok()
}
