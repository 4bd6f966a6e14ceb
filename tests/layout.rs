//! The README's crate table is the workspace (every member has a row, every row is a member,
//! and a crate that links libtorch, iceoryx2 or libpython directly says so in its row), and
//! docs/config.md documents every key of run.toml with the default it has there.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

fn manifest(path: &Path) -> toml::Table {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    toml::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// `(crate, links column)` of each row of the README's crate table.
fn readme_rows() -> Vec<(String, String)> {
    let readme = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("README.md"))
        .expect("README.md");
    let table = readme
        .split("| crate | job | links |")
        .nth(1)
        .expect("README.md has a `| crate | job | links |` table");
    table
        .lines()
        .skip(2)
        .take_while(|l| l.starts_with('|'))
        .map(|l| {
            let cols: Vec<&str> = l.split('|').map(str::trim).collect();
            let name = cols[1].split('`').nth(1).unwrap_or(cols[1]).to_string();
            (name, cols[cols.len() - 2].to_string())
        })
        .collect()
}

#[test]
fn the_readme_crate_table_matches_the_workspace() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let workspace = manifest(&root.join("Cargo.toml"));
    let members: Vec<String> = workspace["workspace"]["members"]
        .as_array()
        .expect("workspace.members")
        .iter()
        .map(|m| m.as_str().expect("a member path").to_string())
        .collect();
    assert!(!members.is_empty());
    let rows = readme_rows();
    let named: BTreeSet<&str> = rows.iter().map(|(n, _)| n.as_str()).collect();
    let mut expected: BTreeSet<&str> = members.iter().map(String::as_str).collect();
    expected.insert("wt");
    assert_eq!(
        named, expected,
        "README.md's crate table against Cargo.toml's members (and the root `wt`)"
    );

    // The root's build script takes libtorch's and libpython's directories from its direct
    // dependencies (rpath); its code links them through `app`.
    for (name, links) in rows.iter().filter(|(n, _)| n != "wt") {
        let deps = manifest(&root.join(name).join("Cargo.toml"))
            .get("dependencies")
            .and_then(|d| d.as_table().cloned())
            .unwrap_or_default();
        for (dep, library) in [
            ("tch", "libtorch"),
            ("iceoryx2", "iceoryx2"),
            ("pyo3", "libpython"),
        ] {
            if deps.contains_key(dep) {
                assert!(links.contains(library), "{name} depends on {dep}: its README row's links should name {library}, not `{links}`");
            }
        }
    }
}

/// Every key of `run.toml`'s top level, dotted (`train.steps`), with its value; presets left out.
fn run_toml_defaults() -> BTreeMap<String, toml::Value> {
    let table = manifest(&Path::new(env!("CARGO_MANIFEST_DIR")).join("run.toml"));
    let mut keys = BTreeMap::new();
    for (section, value) in table.iter().filter(|(k, _)| k.as_str() != "presets") {
        let section_table = value
            .as_table()
            .unwrap_or_else(|| panic!("run.toml: `{section}` is no section"));
        for (key, v) in section_table {
            keys.insert(format!("{section}.{key}"), v.clone());
        }
    }
    keys
}

/// A default as docs/config.md writes it (`auto`, 0.1, `[512, 1024]`), as a TOML value.
fn documented_value(cell: &str) -> toml::Value {
    let bare = cell.trim().trim_matches('`');
    toml::from_str::<toml::Table>(&format!("v = {bare}"))
        .map(|mut t| t.remove("v").expect("v"))
        .unwrap_or_else(|_| toml::Value::String(bare.to_string()))
}

#[test]
fn docs_config_documents_every_key_of_run_toml_with_its_default() {
    let defaults = run_toml_defaults();
    assert!(defaults.len() > 40, "run.toml's keys: {defaults:?}");
    let docs =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/config.md"))
            .expect("docs/config.md");
    // Rows of its key tables: "| `section.key` | default | meaning |", or several keys and
    // their defaults, each list comma-separated.
    let mut documented = BTreeMap::new();
    for line in docs.lines().filter(|l| l.starts_with("| `")) {
        let cols: Vec<&str> = line.split('|').map(str::trim).collect();
        let keys: Vec<&str> = cols[1].split(", ").map(|k| k.trim_matches('`')).collect();
        if !keys.iter().all(|k| k.contains('.') && !k.contains(' ')) {
            continue;
        }
        let values: Vec<&str> = if keys.len() == 1 {
            vec![cols[2]]
        } else {
            cols[2].split(", ").collect()
        };
        assert_eq!(keys.len(), values.len(), "docs/config.md: {line}");
        for (k, v) in keys.iter().zip(values) {
            documented.insert(k.to_string(), documented_value(v));
        }
    }
    let missing: Vec<&String> = defaults
        .keys()
        .filter(|k| !documented.contains_key(*k))
        .collect();
    let stale: Vec<&String> = documented
        .keys()
        .filter(|k| !defaults.contains_key(*k))
        .collect();
    assert!(
        missing.is_empty() && stale.is_empty(),
        "docs/config.md lacks {missing:?} and documents keys run.toml does not have: {stale:?}"
    );
    let same = |a: &toml::Value, b: &toml::Value| match (
        a.as_float().or(a.as_integer().map(|i| i as f64)),
        b.as_float().or(b.as_integer().map(|i| i as f64)),
    ) {
        (Some(x), Some(y)) => x == y,
        _ => a == b,
    };
    let wrong: Vec<String> = defaults
        .iter()
        .filter(|(k, v)| !same(v, &documented[*k]))
        .map(|(k, v)| format!("{k}: run.toml {v}, docs {}", documented[k]))
        .collect();
    assert!(
        wrong.is_empty(),
        "docs/config.md's defaults differ: {wrong:#?}"
    );
}
