//! The run configuration as layers of TOML, merged into one table.
//!
//! The embedded `run.toml` states every key and its default; a preset overlays some of them; a
//! user's file overlays what it names (and may bring presets of its own); `--set key=value`
//! overrides last. Each layer may only name keys the defaults have, so a typo is an error naming
//! the file and key instead of a silently ignored setting. The crates that own a section
//! (`learner`, `farm`, `actors`) deserialize and check it; this crate only layers, and it links
//! neither libtorch nor libpython, so the sweep can resolve a cell's config to hash it.
//!
//! - [`ConfigSource`]: the layers; [`ConfigSource::resolve`] merges them.
//! - [`Resolved`]: the table and each value's source; [`Resolved::show`] prints both.
//! - [`Problems`]: everything the owning crates found wrong with their sections, reported at once.

#![warn(missing_docs)]

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// One thing wrong with a resolved config: the dotted key and what was expected.
#[derive(Debug, Clone, PartialEq)]
pub struct Problem {
    /// The dotted key, e.g. `farm.actors` (a section, `[farm]`, where no one key is to blame).
    pub key: String,
    /// What is wrong with its value.
    pub reason: String,
}

impl Problem {
    /// A problem with `key`.
    pub fn new(key: impl Into<String>, reason: impl Into<String>) -> Problem {
        Problem {
            key: key.into(),
            reason: reason.into(),
        }
    }
}

impl std::fmt::Display for Problem {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}: {}", self.key, self.reason)
    }
}

/// Every problem found in a config: the owners of its sections check all of them, so that one
/// run of a command names every key to fix.
#[derive(Debug, Clone, PartialEq, Default, thiserror::Error)]
pub struct Problems(pub Vec<Problem>);

impl Problems {
    /// No problem: `Ok(())`; else these.
    pub fn into_result(self) -> Result<(), Problems> {
        if self.0.is_empty() {
            Ok(())
        } else {
            Err(self)
        }
    }

    /// Adds one.
    pub fn push(&mut self, key: impl Into<String>, reason: impl Into<String>) {
        self.0.push(Problem::new(key, reason));
    }
}

impl std::fmt::Display for Problems {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self.0.as_slice() {
            [one] => write!(f, "{one}"),
            all => {
                write!(f, "{} problems:", all.len())?;
                for p in all {
                    write!(f, "\n  {p}")?;
                }
                Ok(())
            }
        }
    }
}

/// Section `key` of a resolved `table` as its owner's type, or the problem with it (the bad
/// value's dotted key, or the section where no one key is to blame).
pub fn section<T: serde::de::DeserializeOwned>(
    table: &toml::Table,
    key: &str,
) -> Result<T, Problem> {
    let value = table
        .get(key)
        .cloned()
        .ok_or_else(|| Problem::new(format!("[{key}]"), "missing section"))?;
    serde_path_to_error::deserialize(value).map_err(|e| {
        let path = e.path().to_string();
        let at = if path == "." {
            format!("[{key}]")
        } else {
            format!("{key}.{path}")
        };
        Problem::new(at, e.into_inner().message())
    })
}

/// The `run.toml` embedded in the binary: every key with its default, and the presets.
pub const EMBEDDED_RUN_TOML: &str = include_str!("../../run.toml");

/// What the layers say that cannot be merged.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// The config file could not be read.
    #[error("{path}: {cause}")]
    Io {
        /// The file.
        path: PathBuf,
        /// Why.
        cause: std::io::Error,
    },
    /// The TOML does not parse, or a key has the wrong kind of value.
    #[error("{origin}: {message}")]
    Parse {
        /// The file (or `embedded run.toml`).
        origin: String,
        /// What is wrong.
        message: String,
    },
    /// A layer names a key the defaults do not have.
    #[error("{origin}: no key `{key}` in the config; keys of `{section}`: {known}")]
    UnknownKey {
        /// The file or preset that names it.
        origin: String,
        /// The dotted key.
        key: String,
        /// Its section (`(top level)` for none).
        section: String,
        /// The keys there are.
        known: String,
    },
    /// An unknown preset was asked for.
    #[error("unknown preset `{name}`; presets: {known}")]
    UnknownPreset {
        /// The name asked for.
        name: String,
        /// The presets there are, with where each is defined.
        known: String,
    },
    /// A `--set key=value` override is malformed or names no key.
    #[error("override `{raw}`: {reason}")]
    Override {
        /// The override as given.
        raw: String,
        /// What is wrong.
        reason: String,
    },
}

/// One file's layers: its top level and its presets.
#[derive(Debug, Clone)]
struct Layer {
    origin: String,
    top: toml::Table,
    presets: toml::Table,
    preset: Option<String>,
}

impl Layer {
    fn parse(origin: &str, text: &str) -> Result<Layer, Error> {
        let parse = |message: String| Error::Parse {
            origin: origin.to_string(),
            message,
        };
        let mut top: toml::Table = toml::from_str(text).map_err(|e| parse(e.to_string()))?;
        let presets = match top.remove("presets") {
            Some(toml::Value::Table(t)) => t,
            None => toml::Table::new(),
            Some(_) => return Err(parse("`presets` must be a table".into())),
        };
        let preset = match top.remove("preset") {
            Some(toml::Value::String(s)) => Some(s),
            None => None,
            Some(_) => return Err(parse("`preset` must be a string".into())),
        };
        for (name, p) in &presets {
            if !p.is_table() {
                return Err(parse(format!("`presets.{name}` must be a table")));
            }
        }
        Ok(Layer {
            origin: origin.to_string(),
            top,
            presets,
            preset,
        })
    }
}

/// The defaults and, optionally, a user's config file over them.
#[derive(Debug, Clone)]
pub struct ConfigSource {
    defaults: Layer,
    user: Option<Layer>,
}

/// A merged configuration: the table, and where each of its values came from.
#[derive(Debug, Clone)]
pub struct Resolved {
    /// All sections, merged.
    pub table: toml::Table,
    /// The preset applied, if any.
    pub preset: Option<String>,
    /// Dotted key -> the layer that set its value (`default`, `preset paper`, a file, `--set`).
    pub sources: BTreeMap<String, String>,
    /// Where the layers came from, for messages: the user's file, or `embedded run.toml`.
    pub origin: String,
}

const DEFAULTS: &str = "embedded run.toml";

impl ConfigSource {
    /// The embedded `run.toml` alone.
    pub fn embedded() -> ConfigSource {
        ConfigSource {
            defaults: Layer::parse(DEFAULTS, EMBEDDED_RUN_TOML)
                .expect("the embedded run.toml parses (tested)"),
            user: None,
        }
    }

    /// The embedded defaults with `path` over them.
    pub fn file(path: &Path) -> Result<ConfigSource, Error> {
        let text = std::fs::read_to_string(path).map_err(|cause| Error::Io {
            path: path.to_path_buf(),
            cause,
        })?;
        ConfigSource::embedded().with_text(&path.display().to_string(), &text)
    }

    /// The embedded defaults with `text` over them (`origin` names it in errors).
    pub fn with_text(mut self, origin: &str, text: &str) -> Result<ConfigSource, Error> {
        self.user = Some(Layer::parse(origin, text)?);
        Ok(self)
    }

    /// The user's file, or `embedded run.toml`: what messages name.
    pub fn origin(&self) -> &str {
        self.user.as_ref().map_or(DEFAULTS, |u| u.origin.as_str())
    }

    /// Merges, in order: the defaults; the preset (`preset`, else the user's file's `preset`
    /// key, else the defaults'), from the defaults' presets; the user's file; the user's own
    /// preset of that name; then each `key.path=value` override.
    pub fn resolve(&self, preset: Option<&str>, overrides: &[String]) -> Result<Resolved, Error> {
        let mut r = Resolved {
            table: toml::Table::new(),
            preset: None,
            sources: BTreeMap::new(),
            origin: self.origin().to_string(),
        };
        merge(&mut r, &self.defaults.top, "default", &[], None)?;
        let name = preset
            .map(str::to_string)
            .or_else(|| self.user.as_ref().and_then(|u| u.preset.clone()))
            .or_else(|| self.defaults.preset.clone());
        let mut found = false;
        if let Some(name) = &name {
            if let Some(toml::Value::Table(p)) = self.defaults.presets.get(name) {
                merge(&mut r, p, &format!("preset {name}"), &[], Some(DEFAULTS))?;
                found = true;
            }
        }
        if let Some(user) = &self.user {
            merge(&mut r, &user.top, &user.origin, &[], Some(&user.origin))?;
            if let Some(name) = &name {
                if let Some(toml::Value::Table(p)) = user.presets.get(name) {
                    let label = format!("{} preset {name}", user.origin);
                    merge(&mut r, p, &label, &[], Some(&label))?;
                    found = true;
                }
            }
        }
        if let Some(name) = name {
            if !found {
                let mut known: Vec<String> = self.defaults.presets.keys().cloned().collect();
                if let Some(user) = &self.user {
                    known.extend(
                        user.presets
                            .keys()
                            .map(|k| format!("{k} ({})", user.origin)),
                    );
                }
                return Err(Error::UnknownPreset {
                    name,
                    known: known.join(", "),
                });
            }
            r.preset = Some(name);
        }
        for raw in overrides {
            apply_override(&mut r, raw)?;
        }
        Ok(r)
    }
}

/// Deep-merges `overlay` into `r.table` (tables merge, every other value replaces), recording
/// `label` as each value's source. With `checked` (the layer's name), a key the table does not
/// have yet is an error: only the defaults may introduce keys.
fn merge(
    r: &mut Resolved,
    overlay: &toml::Table,
    label: &str,
    path: &[&str],
    checked: Option<&str>,
) -> Result<(), Error> {
    for (k, v) in overlay {
        let mut key_path: Vec<&str> = path.to_vec();
        key_path.push(k);
        let dotted = key_path.join(".");
        // Whether the key is there, and whether it is a section.
        let existing = table_at(&mut r.table, path).and_then(|t| t.get(k).map(|e| e.is_table()));
        match (existing, v) {
            (Some(true), toml::Value::Table(o)) => {
                merge(r, o, label, &key_path, checked)?;
            }
            (None, toml::Value::Table(o)) if checked.is_none() => {
                if let Some(t) = table_at(&mut r.table, path) {
                    t.insert(k.clone(), toml::Value::Table(toml::Table::new()));
                }
                merge(r, o, label, &key_path, checked)?;
            }
            (None, _) if checked.is_some() => {
                let section = table_at(&mut r.table, path);
                let known = section
                    .map(|t| t.keys().cloned().collect::<Vec<_>>().join(", "))
                    .unwrap_or_default();
                return Err(Error::UnknownKey {
                    origin: checked.unwrap_or(label).to_string(),
                    key: dotted,
                    section: if path.is_empty() {
                        "(top level)".into()
                    } else {
                        path.join(".")
                    },
                    known,
                });
            }
            (Some(true), _) => {
                return Err(Error::Parse {
                    origin: checked.unwrap_or(label).to_string(),
                    message: format!("`{dotted}` is a section, not a value"),
                });
            }
            _ => {
                if let Some(t) = table_at(&mut r.table, path) {
                    t.insert(k.clone(), v.clone());
                }
                r.sources.insert(dotted, label.to_string());
            }
        }
    }
    Ok(())
}

fn table_at<'a>(table: &'a mut toml::Table, path: &[&str]) -> Option<&'a mut toml::Table> {
    let mut cur = table;
    for p in path {
        cur = cur.get_mut(*p)?.as_table_mut()?;
    }
    Some(cur)
}

/// `a.b.c=value`: the value is TOML (`3`, `1e-3`, `true`, `"s"`, `[1, 2]`); a bare word is taken
/// as a string. The key must be one the defaults have.
fn apply_override(r: &mut Resolved, raw: &str) -> Result<(), Error> {
    let err = |reason: String| Error::Override {
        raw: raw.to_string(),
        reason,
    };
    let (key, value) = raw
        .split_once('=')
        .ok_or_else(|| err("expected key.path=value".into()))?;
    let value: toml::Value = match toml::from_str::<toml::Table>(&format!("v = {value}")) {
        Ok(mut t) => t.remove("v").unwrap_or(toml::Value::String(value.into())),
        Err(_) => toml::Value::String(value.to_string()),
    };
    let key = key.trim();
    let parts: Vec<&str> = key.split('.').collect();
    let (last, parents) = parts.split_last().ok_or_else(|| err("empty key".into()))?;
    let mut cur = &mut r.table;
    for (i, p) in parents.iter().enumerate() {
        cur = cur
            .get_mut(*p)
            .and_then(|v| v.as_table_mut())
            .ok_or_else(|| err(format!("no section `{}`", parts[..=i].join("."))))?;
    }
    match cur.get(*last) {
        None => {
            return Err(err(format!(
                "no key `{key}`; keys here: {}",
                cur.keys().cloned().collect::<Vec<_>>().join(", ")
            )))
        }
        Some(toml::Value::Table(_)) => {
            return Err(err(format!("`{key}` is a section; set one of its keys")))
        }
        Some(_) => {}
    }
    cur.insert(last.to_string(), value);
    r.sources.insert(key.to_string(), "--set".into());
    Ok(())
}

impl Resolved {
    /// The table as TOML with each value's source after it:
    /// `steps = 30000  # preset paper`. `notes` adds text after a key's source (what `auto`
    /// resolves to here).
    pub fn show(&self, notes: &BTreeMap<String, String>) -> String {
        let mut out = String::new();
        if let Some(p) = &self.preset {
            out += &format!("# preset: {p}\n");
        }
        let line = |out: &mut String, key: &str, dotted: &str, v: &toml::Value| {
            let source = self.sources.get(dotted).map_or("default", String::as_str);
            let text = format!("{key} = {v}");
            let note = notes
                .get(dotted)
                .map(|n| format!("; {n}"))
                .unwrap_or_default();
            *out += &format!("{text:<44} # {source}{note}\n");
        };
        for (k, v) in &self.table {
            if !v.is_table() {
                line(&mut out, k, k, v);
            }
        }
        for (section, v) in &self.table {
            if let toml::Value::Table(t) = v {
                out += &format!("\n[{section}]\n");
                for (k, v) in t {
                    line(&mut out, k, &format!("{section}.{k}"), v);
                }
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn get<'a>(t: &'a toml::Table, key: &str) -> &'a toml::Value {
        let (section, k) = key.split_once('.').unwrap();
        &t[section][k]
    }

    #[test]
    fn the_embedded_defaults_resolve_with_each_preset() {
        let src = ConfigSource::embedded();
        for preset in ["cpu", "paper"] {
            let r = src.resolve(Some(preset), &[]).unwrap();
            assert_eq!(r.preset.as_deref(), Some(preset));
            assert!(r.table.contains_key("train") && r.table.contains_key("farm"));
        }
    }

    #[test]
    fn a_partial_file_overlays_the_defaults_and_the_preset() {
        let src = ConfigSource::embedded()
            .with_text("my.toml", "[train]\nsteps = 77\n\n[waypoint]\nsteps = 5\n")
            .unwrap();
        let r = src.resolve(None, &["train.batch=9".into()]).unwrap();
        assert_eq!(get(&r.table, "train.steps").as_integer(), Some(77));
        assert_eq!(get(&r.table, "waypoint.steps").as_integer(), Some(5));
        assert_eq!(get(&r.table, "train.batch").as_integer(), Some(9));
        // Sections the file does not mention come from the defaults; no preset unless named.
        assert!(r.table.contains_key("policy") && r.table.contains_key("farm"));
        assert_eq!(r.preset, None);
        assert_eq!(r.sources["train.steps"], "my.toml");
        assert_eq!(r.sources["train.batch"], "--set");
        assert_eq!(r.sources["policy.embed"], "default");
        let paper = src.resolve(Some("paper"), &[]).unwrap();
        assert_eq!(paper.sources["policy.embed"], "preset paper");
        assert_eq!(get(&paper.table, "policy.embed").as_integer(), Some(128));
        // The file overlays the preset: its train.steps stands under paper too.
        assert_eq!(get(&paper.table, "train.steps").as_integer(), Some(77));
        // --set reaches every key of the schema, whether or not the file names it.
        let r = src.resolve(None, &["farm.episodes=3".into()]).unwrap();
        assert_eq!(get(&r.table, "farm.episodes").as_integer(), Some(3));
    }

    #[test]
    fn a_files_own_preset_applies_after_its_top_level() {
        let src = ConfigSource::embedded()
            .with_text(
                "my.toml",
                "preset = \"quick\"\n[train]\nsteps = 77\n[presets.quick]\ntrain = { steps = 8 }\n",
            )
            .unwrap();
        let r = src.resolve(None, &[]).unwrap();
        assert_eq!(get(&r.table, "train.steps").as_integer(), Some(8));
        assert_eq!(r.sources["train.steps"], "my.toml preset quick");
        let e = src.resolve(Some("nope"), &[]).unwrap_err().to_string();
        assert!(
            e.contains("nope") && e.contains("cpu") && e.contains("quick (my.toml)"),
            "{e}"
        );
    }

    #[test]
    fn unknown_keys_are_errors_naming_the_file_and_key() {
        let src = ConfigSource::embedded()
            .with_text("my.toml", "[train]\nstepz = 7\n")
            .unwrap();
        let e = src.resolve(None, &[]).unwrap_err().to_string();
        assert!(
            e.contains("my.toml") && e.contains("train.stepz") && e.contains("steps"),
            "{e}"
        );
        let e = ConfigSource::embedded()
            .with_text("my.toml", "[trian]\nsteps = 7\n")
            .unwrap()
            .resolve(None, &[])
            .unwrap_err()
            .to_string();
        assert!(e.contains("trian"), "{e}");
        let e = ConfigSource::embedded()
            .resolve(None, &["train.stepz=7".into()])
            .unwrap_err()
            .to_string();
        assert!(e.contains("train.stepz"), "{e}");
        let e = ConfigSource::embedded()
            .resolve(None, &["train=7".into()])
            .unwrap_err()
            .to_string();
        assert!(e.contains("section"), "{e}");
        let e = ConfigSource::embedded()
            .with_text("my.toml", "train = 3\n")
            .unwrap()
            .resolve(None, &[])
            .unwrap_err()
            .to_string();
        assert!(e.contains("my.toml") && e.contains("section"), "{e}");
    }

    #[test]
    fn show_names_each_values_source() {
        let r = ConfigSource::embedded()
            .with_text("my.toml", "[train]\nsteps = 77\n")
            .unwrap()
            .resolve(None, &["train.lr=0.5".into()])
            .unwrap();
        let notes = BTreeMap::from([("train.precision".to_string(), "fp32 here".to_string())]);
        let text = r.show(&notes);
        let train = text.split("[train]").nth(1).expect("a [train] section");
        let find = |key: &str| {
            train
                .lines()
                .find(|l| l.starts_with(&format!("{key} =")))
                .unwrap_or_else(|| panic!("train.{key} in\n{text}"))
                .to_string()
        };
        assert!(find("steps").ends_with("# my.toml"), "{text}");
        assert!(
            find("lr").contains("0.5") && find("lr").ends_with("# --set"),
            "{text}"
        );
        assert!(find("precision").ends_with("; fp32 here"), "{text}");
        assert!(
            text.contains("[farm]") && !text.contains("# preset"),
            "{text}"
        );
        // What show prints parses back as the same table.
        let back: toml::Table = toml::from_str(&text).unwrap();
        assert_eq!(back, r.table);
    }
}
