//! `wt config show`.

use anyhow::Result;

use super::ConfigArgs;

/// `wt config` subcommands.
#[derive(Debug, clap::Subcommand)]
pub enum Command {
    /// The resolved config (defaults, preset, --config file, --set), each value with its source,
    /// and what `auto` values become on this machine.
    Show(ConfigArgs),
}

/// Runs `wt config`.
pub fn run(cmd: Command) -> Result<()> {
    match cmd {
        Command::Show(args) => print!("{}", app::config::show(&args.request())?),
    }
    Ok(())
}
