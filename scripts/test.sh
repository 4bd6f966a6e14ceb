#!/usr/bin/env bash
# The test suite: installs and builds what is missing, then every crate's tests (release build,
# shared with scripts/main.sh). Extra arguments go to `cargo test`. As root (CI), it also starts
# a single-node Slurm cluster on loopback for the sweep's job-array test, and stops it at exit.
source "$(dirname "${BASH_SOURCE[0]}")/env.sh"
cd "$WT_ROOT"
# The farm tests run wt-actor and wt-server, binaries of other packages: build every binary first.
cargo build --release --workspace --bins
if [ "$(id -u)" = 0 ] && [ -z "${WT_NO_SLURM:-}" ]; then
  slurm_dir="$(mktemp -d /tmp/wt-slurm.XXXXXX)"
  trap 'scripts/slurm-cluster.sh stop "$slurm_dir"; rm -rf "$slurm_dir"' EXIT
  eval "$(scripts/slurm-cluster.sh start "$slurm_dir")"
fi
cargo test --release --workspace "$@"
