//! `wt bench train` and `wt bench infer`.

use std::path::PathBuf;

use anyhow::{bail, Context, Result};

use super::ConfigArgs;

/// `wt bench` subcommands.
#[derive(Debug, clap::Subcommand)]
pub enum Command {
    /// Policy training steps/s: tch vs PyTorch on the same model, batch and threads.
    Train(TrainArgs),
    /// Inference time per batch size: one `Engine::act` over full contexts, as the server runs it.
    Infer(InferArgs),
}

/// `wt bench infer` arguments.
#[derive(Debug, clap::Args)]
pub struct InferArgs {
    /// A checkpoint or run directory.
    #[arg(long)]
    checkpoint: PathBuf,
    /// Batch sizes, comma-separated.
    // A string parsed here rather than clap's Vec<usize>: an empty or zero entry is then an
    // `error:` naming the flag with exit 1, like every other bad value of these flags.
    #[arg(long, default_value = "1,2,4,8,16,32,64,128")]
    batches: String,
    /// libtorch threads.
    #[arg(long, default_value_t = 1)]
    threads: usize,
    /// Timed calls per batch size.
    #[arg(long, default_value_t = 30)]
    iters: usize,
    /// `cached` or `recompute`.
    #[arg(long, default_value = "cached")]
    waypoints: String,
    /// `auto` (bf16 where the hardware runs it natively, else fp32), `fp32` or `bf16`; with bf16
    /// the action error against fp32 is printed too.
    #[arg(long, default_value = "auto")]
    precision: String,
}

/// `wt bench train` arguments.
#[derive(Debug, clap::Args)]
pub struct TrainArgs {
    #[command(flatten)]
    config: ConfigArgs,
    /// Dataset to sample from (overrides `data.path`).
    #[arg(long)]
    data: Option<PathBuf>,
    /// Timed steps per side.
    #[arg(long, default_value_t = 10)]
    steps: usize,
    /// Untimed steps first.
    #[arg(long, default_value_t = 2)]
    warmup: usize,
    /// `auto` (fp32, and bf16 beside it where the hardware runs bf16 natively), `fp32` (fp32
    /// alone) or `bf16` (fp32 and bf16, whatever the hardware).
    #[arg(long, default_value = "auto")]
    precision: String,
    /// Leave out the PyTorch step.
    #[arg(long)]
    no_pytorch: bool,
    /// One JSON object on stdout instead of the table (steps/s by precision, the machine).
    #[arg(long)]
    json: bool,
}

/// Runs a benchmark.
pub fn run(cmd: Command) -> Result<()> {
    match cmd {
        Command::Train(a) => app::bench::train(&app::bench::TrainBench {
            config: a.config.request(),
            data: a.data,
            steps: a.steps,
            warmup: a.warmup,
            precision: a.precision.parse().context("--precision")?,
            pytorch: !a.no_pytorch,
            json: a.json,
        }),
        Command::Infer(a) => app::bench::infer(&app::bench::InferBench {
            batches: parse_batches(&a.batches)?,
            checkpoint: a.checkpoint,
            threads: a.threads,
            iters: a.iters,
            waypoints: a.waypoints.parse().context("--waypoints")?,
            precision: a.precision.parse().context("--precision")?,
        }),
    }
}

/// `--batches`: comma-separated batch sizes, each at least 1.
fn parse_batches(s: &str) -> Result<Vec<usize>> {
    if s.trim().is_empty() {
        bail!("--batches is empty: give comma-separated batch sizes, e.g. 1,8,32");
    }
    s.split(',')
        .map(|entry| match entry.trim() {
            "" => bail!("--batches `{s}` has an empty entry"),
            e => match e.parse::<usize>() {
                Ok(b) if b >= 1 => Ok(b),
                _ => {
                    bail!("--batches `{s}`: `{e}` is not a batch size (a whole number, at least 1)")
                }
            },
        })
        .collect()
}
