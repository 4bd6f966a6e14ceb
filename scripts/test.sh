#!/usr/bin/env bash
# The test suite: installs and builds what is missing, then every crate's tests (release build,
# shared with scripts/main.sh). Extra arguments go to `cargo test`.
source "$(dirname "${BASH_SOURCE[0]}")/env.sh"
cd "$WT_ROOT"
cargo test --release --workspace "$@"
