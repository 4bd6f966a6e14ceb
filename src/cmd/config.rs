//! `wt config show`: the resolved config, each value with the layer it came from.

use std::collections::BTreeMap;

use anyhow::Result;

use crate::config::ConfigArgs;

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
        Command::Show(args) => {
            let resolved = args.resolve()?;
            let farm = super::eval::farm_config(&resolved, None, None)?;
            let machine = procs::Machine::detect();
            // The device is not asked for here: that would load libtorch's CUDA backend.
            let cuda = resolved.run.runtime.device == learner::config::DeviceChoice::Cuda;
            let notes = BTreeMap::from([
                (
                    "train.precision".to_string(),
                    format!(
                        "here: {}",
                        resolved.run.train.precision.resolve(&machine, cuda)
                    ),
                ),
                (
                    "farm.precision".to_string(),
                    format!("here: {}", farm.server_precision(&machine)),
                ),
            ]);
            println!("# machine: {}", machine.describe());
            print!("{}", resolved.layers.show(&notes));
            Ok(())
        }
    }
}
