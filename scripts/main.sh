#!/usr/bin/env bash
# The main job: installs and builds what is missing, then `wt run` on the embedded default
# (generate the stitching PointMaze dataset if absent, train the `cpu` preset, evaluate with the
# farm), and prints WT's success beside the global-goal baseline's from the README's sweep
# (docs/results/default-baseline.csv, `wt report`'s table of that sweep).
# Extra arguments go to `wt run` (e.g. --preset paper, --set train.steps=500).
source "$(dirname "${BASH_SOURCE[0]}")/env.sh"
set +e
cd "$WT_ROOT"
cargo build --release --quiet --workspace --bins || exit 1
out=""
for a in "$@"; do [ "$a" = --out ] && out=given; done
if [ -z "$out" ]; then
  out="runs/main-$(date +%Y%m%d-%H%M%S)-$$"
  set -- --out "$out" "$@"
fi
"$WT_BIN_DIR/wt" run "$@" || exit $?
[ "$out" = given ] && exit 0
"$WT_VENV/bin/python" - "$out/eval/summary.json" docs/results/default-baseline.csv <<'PY'
import csv, json, sys
wt = json.load(open(sys.argv[1]))
rows = list(csv.DictReader(open(sys.argv[2])))
print("\n== the waypoint effect at the evaluation goal, (1,1) to (7,9) of the large maze")
print(f"WT (this run)          success {100 * wt['success_rate']:.0f}% of {wt['episodes']} episodes")
names = [("global_goal", "global goal (baseline)"), ("manual_waypoints", "manual waypoints"), ("waypoint_net", "WT")]
for key, name in names:
    for r in rows:
        if r["group"].endswith(f"policy.conditioning={key}"):
            print(f"{name + (' in that sweep' if key == 'waypoint_net' else ''):<22} success {float(r['success_mean_pct']):.0f} ± {float(r['success_std_pct']):.0f}% over {r['n_seeds']} seeds, 50 episodes each (mean ± std over seeds)")
print("                       from the README's sweep of the same preset and data: wt sweep run sweeps/maze-default.toml && wt report sweeps/maze-default")
PY
