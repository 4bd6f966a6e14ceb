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
//! ```
//!
//! A cell's id is a hash of its assignments (grid values and seed) over the base's own text, so
//! adding a seed or a grid value adds cells and leaves the others' ids, and their results, alone.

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
}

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

    /// `policy.conditioning=global_goal, seed 1`.
    pub fn label(&self) -> String {
        let mut parts: Vec<String> = self
            .grid
            .iter()
            .map(|(k, v)| format!("{k}={}", v.trim_matches('"')))
            .collect();
        parts.push(format!("seed {}", self.seed));
        parts.join(", ")
    }

    /// The grid assignments without the seed: what a table row groups over seeds.
    pub fn group(&self) -> String {
        let parts: Vec<String> = self
            .grid
            .iter()
            .map(|(k, v)| format!("{k}={}", v.trim_matches('"')))
            .collect();
        if parts.is_empty() {
            "base".into()
        } else {
            parts.join(", ")
        }
    }
}

impl Spec {
    /// Reads and checks a spec file.
    pub fn load(path: &Path) -> Result<Spec, SweepError> {
        let text = std::fs::read_to_string(path).map_err(|source| SweepError::Io {
            path: path.to_path_buf(),
            source,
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
        let base = serde_json::to_string(&self.base).unwrap_or_default();
        let mut cells = vec![];
        for grid in combos {
            for &seed in &self.sweep.seeds {
                let mut h = Sha256::new();
                h.update(base.as_bytes());
                for (k, v) in &grid {
                    h.update(format!("\n{k}={v}").as_bytes());
                }
                h.update(
                    format!(
                        "\nseed={seed}\nepisodes={}\neval_every={}",
                        self.sweep.episodes, self.sweep.eval_every
                    )
                    .as_bytes(),
                );
                let id: String = h
                    .finalize()
                    .iter()
                    .take(6)
                    .map(|b| format!("{b:02x}"))
                    .collect();
                cells.push(Cell {
                    id,
                    index: cells.len(),
                    grid: grid.clone(),
                    seed,
                });
            }
        }
        cells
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
        assert_eq!(cells[1].label(), "policy.conditioning=waypoint_net, seed 1");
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
