//! A sweep spec (TOML) and the cells it names: the product of its grid's axes and its seeds.
//!
//! ```toml
//! [base]                      # the config every cell starts from
//! config = "run.toml"         # optional: the embedded run.toml when absent
//! preset = "cpu"              # optional
//! set = ["train.steps=3000"]  # overrides, as `--set`
//!
//! [sweep]
//! seeds = [0, 1, 2]           # training seeds (train.seed)
//! episodes = 50               # per evaluation; the same episode seeds (farm.seed ..) in every cell
//! eval_every = 0              # also evaluate every N policy steps (0: the final checkpoint only)
//!
//! [grid]                      # any config keys, each a list of values
//! "policy.conditioning" = ["waypoint_net", "global_goal"]
//!
//! [names]                     # optional: display names of grid values in tables and figures
//! "waypoint.horizon=0" = "K = 0"
//! ```
//!
//! The conditioning variants have display names of their own ([`DISPLAY_NAMES`]: "WT", "global
//! goal", ...); `[names]` overrides them or names other values.
//!
//! A cell's id is a hash of its resolved config (the embedded defaults, the base's file and
//! preset, the grid's values and the seed, merged as `wt train` merges them): adding a seed or a
//! grid value adds cells and leaves the others' ids, and their results, alone, while a changed
//! default changes every cell it reaches, so that no result of the old config counts as done.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use crate::error::SweepError;

/// `[base]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Base {
    /// A run.toml (relative to the spec's folder); None: the embedded one.
    #[serde(default)]
    pub config: Option<PathBuf>,
    /// A preset of it.
    #[serde(default)]
    pub preset: Option<String>,
    /// `KEY=VALUE` overrides.
    #[serde(default)]
    pub set: Vec<String>,
}

/// `[sweep]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SweepSection {
    /// Training seeds.
    pub seeds: Vec<u64>,
    /// Episodes per evaluation.
    pub episodes: usize,
    /// Evaluate every N policy steps as well as at the end (0: at the end only).
    #[serde(default)]
    pub eval_every: usize,
}

/// A sweep spec.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Spec {
    /// The base config.
    pub base: Base,
    /// Seeds and evaluation.
    pub sweep: SweepSection,
    /// Config key -> values; the cells are the product of these axes and the seeds.
    #[serde(default)]
    pub grid: BTreeMap<String, Vec<toml::Value>>,
    /// `key=value` (the value as the grid writes it, without quotes) -> its display name.
    #[serde(default)]
    pub names: BTreeMap<String, String>,
}

/// The display names of the paper's conditioning variants, which tables and figures use.
pub const DISPLAY_NAMES: [(&str, &str); 5] = [
    ("policy.conditioning=waypoint_net", "WT"),
    ("policy.conditioning=global_goal", "global goal"),
    ("policy.conditioning=manual_waypoints", "manual waypoints"),
    ("policy.conditioning=constant_artg", "constant ARTG"),
    ("policy.conditioning=crtg_decrement", "CRTG decrement"),
];

/// One cell: a training run and its evaluations.
#[derive(Debug, Clone, PartialEq)]
pub struct Cell {
    /// Stable id: a hash of the base and the assignments.
    pub id: String,
    /// Its place in the spec's order (grid axes in key order, the seed last).
    pub index: usize,
    /// Grid key -> value, as `--set` text (`policy.conditioning="global_goal"`).
    pub grid: BTreeMap<String, String>,
    /// Training seed.
    pub seed: u64,
    /// Grid key -> how tables and figures name its value here (`WT`, or `waypoint.horizon=10`).
    pub display: BTreeMap<String, String>,
}

impl Cell {
    /// The overrides that make this cell's config from the base: the base's own, the grid's,
    /// the seed, the evaluation's episodes and the checkpoints to save.
    pub fn overrides(&self, spec: &Spec) -> Vec<String> {
        let mut sets = spec.base.set.clone();
        sets.extend(self.grid.iter().map(|(k, v)| format!("{k}={v}")));
        sets.push(format!("train.seed={}", self.seed));
        sets.push(format!("farm.episodes={}", spec.sweep.episodes));
        if spec.sweep.eval_every > 0 {
            sets.push(format!("train.save_every={}", spec.sweep.eval_every));
        }
        sets
    }

    /// `global goal, seed 1`.
    pub fn label(&self) -> String {
        format!("{}, seed {}", self.group(), self.seed)
    }

    /// The grid assignments without the seed, by their display names: what a table row groups
    /// over seeds (`WT, waypoint.horizon=10`).
    pub fn group(&self) -> String {
        let parts: Vec<&str> = self.display.values().map(String::as_str).collect();
        if parts.is_empty() {
            "base".into()
        } else {
            parts.join(", ")
        }
    }

    /// The folder name of its TensorBoard run: `WT seed 0` (no `/`, which would nest it).
    pub fn tensorboard_run(&self) -> String {
        format!("{} seed {}", self.group(), self.seed)
            .replace(['/', '\\'], "-")
            .replace(", ", " ")
    }
}

impl Spec {
    /// Reads and checks a spec file.
    pub fn load(path: &Path) -> Result<Spec, SweepError> {
        let text = std::fs::read_to_string(path).map_err(|cause| SweepError::Io {
            path: path.to_path_buf(),
            cause,
        })?;
        Spec::parse(&text, path)
    }

    /// Parses and checks spec text (`path` names it in errors).
    pub fn parse(text: &str, path: &Path) -> Result<Spec, SweepError> {
        let bad = |key: &str, reason: String| SweepError::Spec {
            path: path.to_path_buf(),
            key: key.to_string(),
            reason,
        };
        let spec: Spec = toml::from_str(text).map_err(|e| bad("", e.message().to_string()))?;
        if spec.sweep.seeds.is_empty() {
            return Err(bad("sweep.seeds", "must list at least one seed".into()));
        }
        let mut seen = spec.sweep.seeds.clone();
        seen.sort_unstable();
        seen.dedup();
        if seen.len() != spec.sweep.seeds.len() {
            return Err(bad("sweep.seeds", "lists a seed twice".into()));
        }
        if spec.sweep.episodes == 0 {
            return Err(bad("sweep.episodes", "must be at least 1".into()));
        }
        for (key, values) in &spec.grid {
            if !key.contains('.') {
                return Err(bad(
                    &format!("grid.\"{key}\""),
                    "must be a config key like `policy.conditioning`".into(),
                ));
            }
            if values.is_empty() {
                return Err(bad(
                    &format!("grid.\"{key}\""),
                    "must list at least one value".into(),
                ));
            }
            for reserved in ["train.seed", "farm.episodes", "train.save_every"] {
                if key == reserved {
                    return Err(bad(
                        &format!("grid.\"{key}\""),
                        "is set by the sweep itself ([sweep] seeds, episodes, eval_every)"
                            .to_string(),
                    ));
                }
            }
        }
        Ok(spec)
    }

    /// The cells, in order: every combination of the grid's values (keys in order), each with
    /// every seed.
    pub fn cells(&self) -> Vec<Cell> {
        let mut combos: Vec<BTreeMap<String, String>> = vec![BTreeMap::new()];
        for (key, values) in &self.grid {
            combos = combos
                .into_iter()
                .flat_map(|c| {
                    values.iter().map(move |v| {
                        let mut c = c.clone();
                        c.insert(key.clone(), v.to_string());
                        c
                    })
                })
                .collect();
        }
        let mut cells = vec![];
        for grid in combos {
            for &seed in &self.sweep.seeds {
                let mut cell = Cell {
                    id: String::new(),
                    index: cells.len(),
                    grid: grid.clone(),
                    seed,
                    display: self.display(&grid),
                };
                let mut h = Sha256::new();
                h.update(self.resolved_text(&cell).as_bytes());
                h.update(
                    format!(
                        "\nseed={seed}\nepisodes={}\neval_every={}",
                        self.sweep.episodes, self.sweep.eval_every
                    )
                    .as_bytes(),
                );
                cell.id = h
                    .finalize()
                    .iter()
                    .take(6)
                    .map(|b| format!("{b:02x}"))
                    .collect();
                cells.push(cell);
            }
        }
        cells
    }

    /// Each grid value's display name: `[names]`, else [`DISPLAY_NAMES`], else `key=value`.
    fn display(&self, grid: &BTreeMap<String, String>) -> BTreeMap<String, String> {
        grid.iter()
            .map(|(k, v)| {
                let plain = format!("{k}={}", v.trim_matches('"'));
                let name = self
                    .names
                    .get(&plain)
                    .cloned()
                    .or_else(|| {
                        DISPLAY_NAMES
                            .iter()
                            .find(|(key, _)| *key == plain)
                            .map(|(_, n)| n.to_string())
                    })
                    .unwrap_or(plain);
                (k.clone(), name)
            })
            .collect()
    }

    /// A cell's resolved config as TOML; for one that does not resolve (it fails with the error
    /// when it runs), its base and overrides.
    fn resolved_text(&self, cell: &Cell) -> String {
        let source = match &self.base.config {
            Some(path) => run_config::ConfigSource::file(path),
            None => Ok(run_config::ConfigSource::embedded()),
        };
        source
            .and_then(|s| s.resolve(self.base.preset.as_deref(), &cell.overrides(self)))
            .ok()
            .and_then(|r| toml::to_string(&r.table).ok())
            .unwrap_or_else(|| {
                format!(
                    "{}\n{}",
                    serde_json::to_string(&self.base).unwrap_or_default(),
                    cell.overrides(self).join("\n")
                )
            })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const SPEC: &str = r#"
[base]
preset = "cpu"
set = ["train.steps=20"]
[sweep]
seeds = [0, 1]
episodes = 4
[grid]
"policy.conditioning" = ["waypoint_net", "global_goal"]
"#;

    #[test]
    fn cells_are_the_product_of_the_axes_and_keep_their_ids_when_the_spec_grows() {
        let spec = Spec::parse(SPEC, Path::new("s.toml")).unwrap();
        let cells = spec.cells();
        assert_eq!(cells.len(), 4);
        assert_eq!(cells[1].label(), "WT, seed 1");
        assert_eq!(cells[2].group(), "global goal");
        assert_eq!(cells[2].tensorboard_run(), "global goal seed 0");
        assert_eq!(
            cells[2].overrides(&spec),
            [
                "train.steps=20",
                "policy.conditioning=\"global_goal\"",
                "train.seed=0",
                "farm.episodes=4"
            ]
        );
        let ids: Vec<&str> = cells.iter().map(|c| c.id.as_str()).collect();
        assert_eq!(
            ids.iter().collect::<std::collections::HashSet<_>>().len(),
            4,
            "distinct ids"
        );
        let grown = Spec::parse(
            &SPEC
                .replace("seeds = [0, 1]", "seeds = [0, 1, 2]")
                .replace("\"global_goal\"]", "\"global_goal\", \"constant_artg\"]"),
            Path::new("s.toml"),
        )
        .unwrap();
        let grown_ids: Vec<String> = grown.cells().into_iter().map(|c| c.id).collect();
        assert_eq!(grown_ids.len(), 9);
        assert!(
            ids.iter().all(|id| grown_ids.iter().any(|g| g == id)),
            "a grown spec keeps every old cell"
        );
    }

    #[test]
    fn ids_follow_the_resolved_config_not_the_spec_text() {
        let dir = tempfile::tempdir().unwrap();
        let spec_with = |config: &str| {
            let path = dir.path().join("base.toml");
            std::fs::write(&path, config).unwrap();
            let text = SPEC.replace("[base]\n", &format!("[base]\nconfig = {:?}\n", path));
            Spec::parse(&text, Path::new("s.toml"))
                .unwrap()
                .cells()
                .into_iter()
                .map(|c| c.id)
                .collect::<Vec<_>>()
        };
        let a = spec_with("[train]\nlr = 0.001\n");
        // The same config written another way: the same cells.
        assert_eq!(a, spec_with("train = { lr = 1e-3 }\n"));
        // A default the spec does not mention changed under it: every cell is new.
        let b = spec_with("[train]\nlr = 0.002\n");
        assert!(a.iter().all(|id| !b.contains(id)), "{a:?} {b:?}");
        // Setting a key to the value it has anyway changes nothing.
        let plain = Spec::parse(SPEC, Path::new("s.toml")).unwrap().cells();
        let explicit = Spec::parse(
            &SPEC.replace("set = [", "set = [\"farm.actors=2\", "),
            Path::new("s.toml"),
        )
        .unwrap()
        .cells();
        assert_eq!(
            plain.iter().map(|c| &c.id).collect::<Vec<_>>(),
            explicit.iter().map(|c| &c.id).collect::<Vec<_>>()
        );
    }

    #[test]
    fn names_override_the_display_names() {
        let text = SPEC.to_string()
            + "\"waypoint.horizon\" = [0, 30]\n[names]\n\"policy.conditioning=waypoint_net\" = \"WT (ours)\"\n\"waypoint.horizon=0\" = \"K = 0\"\n";
        let cells = Spec::parse(&text, Path::new("s.toml")).unwrap().cells();
        let groups: Vec<String> = cells.iter().map(Cell::group).collect();
        assert!(
            groups.contains(&"global goal, K = 0".to_string()),
            "{groups:?}"
        );
        assert!(
            groups.contains(&"WT (ours), waypoint.horizon=30".to_string()),
            "{groups:?}"
        );
    }

    #[test]
    fn bad_specs_name_the_key() {
        for (text, key) in [
            (SPEC.replace("seeds = [0, 1]", "seeds = []"), "sweep.seeds"),
            (
                SPEC.replace("seeds = [0, 1]", "seeds = [1, 1]"),
                "sweep.seeds",
            ),
            (
                SPEC.replace("episodes = 4", "episodes = 0"),
                "sweep.episodes",
            ),
            (
                SPEC.replace("\"policy.conditioning\"", "\"train.seed\""),
                "train.seed",
            ),
            (SPEC.replace("[sweep]", "[sweep]\nbogus = 1"), "bogus"),
        ] {
            let e = Spec::parse(&text, Path::new("s.toml"))
                .unwrap_err()
                .to_string();
            assert!(e.contains("s.toml") && e.contains(key), "{key}: {e}");
        }
    }
}
