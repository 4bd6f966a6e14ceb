//! The arrays of a NumPy `.npz` archive (what `np.savez` and `np.savez_compressed` write): a zip
//! of `.npy` files, each a small text header (dtype, order, shape) and the raw values. Reads the
//! little-endian float, integer and bool arrays that datasets hold, in C order.

use std::io::Read;
use std::path::Path;

/// One array: its shape and its values, row-major.
#[derive(Debug, Clone, PartialEq)]
pub struct Array {
    /// The dimensions, outermost first.
    pub shape: Vec<usize>,
    /// The values, in C order.
    pub values: Values,
}

/// An array's values by dtype.
#[derive(Debug, Clone, PartialEq)]
pub enum Values {
    /// `<f4`
    F32(Vec<f32>),
    /// `<f8`
    F64(Vec<f64>),
    /// `|b1`, `|u1`, `|i1`, `<i4`, `<i8` (as i64).
    Int(Vec<i64>),
    /// `|b1`
    Bool(Vec<bool>),
}

impl Values {
    /// The dtype's name as NumPy prints it.
    pub fn dtype(&self) -> &'static str {
        match self {
            Values::F32(_) => "float32",
            Values::F64(_) => "float64",
            Values::Int(_) => "integer",
            Values::Bool(_) => "bool",
        }
    }

    /// Float values as f32 (float64 rounded); `None` for other dtypes.
    pub fn to_f32(&self) -> Option<Vec<f32>> {
        match self {
            Values::F32(v) => Some(v.clone()),
            Values::F64(v) => Some(v.iter().map(|&x| x as f32).collect()),
            Values::Int(_) | Values::Bool(_) => None,
        }
    }

    /// Each value is non-zero (true).
    pub fn nonzero(&self) -> Vec<bool> {
        match self {
            Values::F32(v) => v.iter().map(|&x| x != 0.0).collect(),
            Values::F64(v) => v.iter().map(|&x| x != 0.0).collect(),
            Values::Int(v) => v.iter().map(|&x| x != 0).collect(),
            Values::Bool(v) => v.clone(),
        }
    }
}

/// Why an archive or one of its arrays could not be read.
#[derive(Debug, thiserror::Error)]
#[error("{}{reason}", array.as_ref().map(|a| format!("array `{a}`: ")).unwrap_or_default())]
pub struct NpzError {
    /// The array at fault, or `None` for the archive itself.
    pub array: Option<String>,
    /// What is wrong.
    pub reason: String,
}

/// Every array of the archive at `path`, by name (without `.npy`), in archive order.
pub fn read(path: &Path) -> Result<Vec<(String, Array)>, NpzError> {
    let archive_err = |reason: String| NpzError {
        array: None,
        reason,
    };
    let file = std::fs::File::open(path).map_err(|e| archive_err(e.to_string()))?;
    let mut zip = zip::ZipArchive::new(file).map_err(|e| archive_err(e.to_string()))?;
    let mut arrays = Vec::with_capacity(zip.len());
    for i in 0..zip.len() {
        let mut entry = zip.by_index(i).map_err(|e| archive_err(e.to_string()))?;
        let name = entry.name().trim_end_matches(".npy").to_string();
        let mut bytes = Vec::with_capacity(entry.size() as usize);
        let parsed = entry
            .read_to_end(&mut bytes)
            .map_err(|e| e.to_string())
            .and_then(|_| parse_npy(&bytes));
        match parsed {
            Ok(array) => arrays.push((name, array)),
            Err(reason) => {
                return Err(NpzError {
                    array: Some(name),
                    reason,
                })
            }
        }
    }
    Ok(arrays)
}

/// One `.npy` file's array (format versions 1 to 3).
fn parse_npy(bytes: &[u8]) -> Result<Array, String> {
    let body = bytes
        .strip_prefix(b"\x93NUMPY")
        .ok_or("not an .npy array (no \\x93NUMPY magic)")?;
    let (header_len, rest) = match body {
        [1, _, a, b, rest @ ..] => (u16::from_le_bytes([*a, *b]) as usize, rest),
        [2 | 3, _, a, b, c, d, rest @ ..] => (u32::from_le_bytes([*a, *b, *c, *d]) as usize, rest),
        _ => return Err("unknown .npy format version".into()),
    };
    let header = rest.get(..header_len).ok_or("truncated .npy header")?;
    let header = std::str::from_utf8(header).map_err(|_| "the .npy header is not text")?;
    let data = &rest[header_len..];
    let descr = header_value(header, "descr")
        .map(|v| v.trim_matches(|c| c == '\'' || c == '"'))
        .ok_or("the .npy header has no `descr`")?;
    if header_value(header, "fortran_order") == Some("True") {
        return Err("Fortran-ordered arrays are not supported (save in C order)".into());
    }
    let shape = header_shape(header)?;
    let count: usize = shape.iter().product();
    let width = match descr {
        "<f4" | "<i4" => 4,
        "<f8" | "<i8" => 8,
        "|b1" | "|u1" | "|i1" => 1,
        other => {
            return Err(format!(
                "dtype `{other}` is not supported (expected little-endian float, integer or bool)"
            ))
        }
    };
    if data.len() < count * width {
        return Err(format!(
            "holds {} bytes of values, shape {shape:?} needs {}",
            data.len(),
            count * width
        ));
    }
    let data = &data[..count * width];
    let values = match descr {
        "<f4" => Values::F32(chunks(data, f32::from_le_bytes)),
        "<f8" => Values::F64(chunks(data, f64::from_le_bytes)),
        "<i4" => Values::Int(chunks(data, |b: [u8; 4]| i32::from_le_bytes(b) as i64)),
        "<i8" => Values::Int(chunks(data, i64::from_le_bytes)),
        "|b1" => Values::Bool(data.iter().map(|&b| b != 0).collect()),
        "|u1" => Values::Int(data.iter().map(|&b| b as i64).collect()),
        _ => Values::Int(data.iter().map(|&b| b as i8 as i64).collect()),
    };
    Ok(Array { shape, values })
}

fn chunks<const N: usize, T>(data: &[u8], from: impl Fn([u8; N]) -> T) -> Vec<T> {
    data.chunks_exact(N)
        .map(|c| from(c.try_into().expect("chunks_exact gives N bytes")))
        .collect()
}

/// The text after `'key':` up to the next top-level comma or the closing brace.
fn header_value<'h>(header: &'h str, key: &str) -> Option<&'h str> {
    let at = header.find(&format!("'{key}'"))? + key.len() + 2;
    let rest = header[at..].trim_start().strip_prefix(':')?.trim_start();
    let end = rest.find([',', '}']).unwrap_or(rest.len());
    Some(rest[..end].trim())
}

fn header_shape(header: &str) -> Result<Vec<usize>, String> {
    let at = header
        .find("'shape'")
        .ok_or("the .npy header has no `shape`")?;
    let open = header[at..].find('(').ok_or("malformed `shape`")? + at;
    let close = header[open..].find(')').ok_or("malformed `shape`")? + open;
    header[open + 1..close]
        .split(',')
        .map(str::trim)
        .filter(|d| !d.is_empty())
        .map(|d| {
            d.parse()
                .map_err(|_| format!("malformed `shape` dimension `{d}`"))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn npy(descr: &str, shape: &str, data: &[u8]) -> Vec<u8> {
        let mut header =
            format!("{{'descr': '{descr}', 'fortran_order': False, 'shape': {shape}, }}");
        while (10 + header.len() + 1) % 64 != 0 {
            header.push(' ');
        }
        header.push('\n');
        let mut out = b"\x93NUMPY\x01\x00".to_vec();
        out.extend((header.len() as u16).to_le_bytes());
        out.extend(header.as_bytes());
        out.extend(data);
        out
    }

    #[test]
    fn reads_floats_bools_and_shapes() {
        let floats: Vec<u8> = [1.5f32, -2.0, 3.25, 0.0, 5.0, 6.0]
            .iter()
            .flat_map(|x| x.to_le_bytes())
            .collect();
        let a = parse_npy(&npy("<f4", "(3, 2)", &floats)).unwrap();
        assert_eq!(a.shape, vec![3, 2]);
        assert_eq!(
            a.values.to_f32().unwrap(),
            vec![1.5, -2.0, 3.25, 0.0, 5.0, 6.0]
        );
        let b = parse_npy(&npy("|b1", "(3,)", &[0, 1, 0])).unwrap();
        assert_eq!(b.shape, vec![3]);
        assert_eq!(b.values.nonzero(), vec![false, true, false]);
        assert!(b.values.to_f32().is_none());
    }

    #[test]
    fn refuses_what_it_cannot_read_and_says_why() {
        let short = parse_npy(&npy("<f8", "(4,)", &[0; 16])).unwrap_err();
        assert!(short.contains("needs 32"), "{short}");
        let big_endian = parse_npy(&npy(">f4", "(1,)", &[0; 4])).unwrap_err();
        assert!(big_endian.contains("`>f4`"), "{big_endian}");
        assert!(parse_npy(b"PK\x03\x04").unwrap_err().contains("magic"));
    }
}
