#!/usr/bin/env bash
# The main job: installs and builds what is missing, then `wt run` on the embedded default
# (generate the stitching PointMaze dataset if absent, train the `cpu` preset, print a summary).
# Extra arguments go to `wt run` (e.g. --preset paper, --set train.steps=500).
source "$(dirname "${BASH_SOURCE[0]}")/env.sh"
cd "$WT_ROOT"
cargo build --release --quiet --workspace --bins
exec "$WT_BIN_DIR/wt" run "$@"
