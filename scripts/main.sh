#!/usr/bin/env bash
# The main job: installs and builds what is missing, measures this machine's training speed,
# and trains what fits in 10 minutes on the embedded default (the stitching PointMaze dataset,
# generated if absent; the cpu preset; precision `auto`): WT, and the global-goal baseline with
# the same data, seed and budget where it fits. Each is evaluated by the farm on 50 episodes
# from (1,1) to (7,9), and the job prints WT's success beside the baseline's (trained here, or
# the five-seed sweep of the same budget where it did not fit). scripts/main_job.py
# holds the plan and says which one it chose and why.
# Extra arguments go to every `wt run` (e.g. --set train.precision=fp32); with --out, only WT's
# run is made, into that directory, at the preset's budget.
start="$(date +%s)"
source "$(dirname "${BASH_SOURCE[0]}")/env.sh"
set +e
cd "$WT_ROOT"
wt_log "building wt (cargo build --release; a build from nothing takes about 8 minutes on 2 CPUs)"
cargo build --release --workspace --bins || exit 1
for a in "$@"; do
  [ "$a" = --out ] && { "$WT_BIN_DIR/wt" run "$@"; exit $?; }
done
exec "$WT_VENV/bin/python" scripts/main_job.py "$start" "$WT_BIN_DIR" "$@"
