//! One module per subcommand: its arguments, mapped to one call into the `app` crate.

pub mod bench;
pub mod config;
pub mod data;
pub mod eval;
pub mod report;
pub mod run;
pub mod sweep;
pub mod train;

use std::path::PathBuf;

/// `--config`, `--preset`, `--set`: the flags every subcommand that reads a config shares.
#[derive(Debug, Clone, Default, clap::Args)]
pub struct ConfigArgs {
    /// A TOML file over the embedded run.toml: it names only the keys it changes.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// A preset (`cpu`, `paper`, or one of the file's); the file's `preset` key, else the
    /// embedded one's, when absent.
    #[arg(long)]
    pub preset: Option<String>,
    /// Override a key: `--set train.steps=500` (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub overrides: Vec<String>,
}

impl ConfigArgs {
    /// The flags as the pipelines take them.
    pub fn request(&self) -> app::ConfigRequest {
        app::ConfigRequest {
            config: self.config.clone(),
            preset: self.preset.clone(),
            overrides: self.overrides.clone(),
        }
    }
}
