#!/usr/bin/env bash
# The test suite: installs and builds what is missing, then every crate's tests (release build,
# shared with scripts/main.sh). Extra arguments go to `cargo test`.
source "$(dirname "${BASH_SOURCE[0]}")/env.sh"
cd "$WT_ROOT"
# The farm tests run wt-actor, a binary of another package: build every binary first.
cargo build --release --workspace --bins
cargo test --release --workspace "$@"
