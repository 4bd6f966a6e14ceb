//! The README's crate table is the workspace: every member has a row, every row is a member,
//! and a crate that links libtorch, iceoryx2 or libpython directly says so in its row.

use std::collections::BTreeSet;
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
