#!/usr/bin/env bash
# The main job: installs and builds what is missing, then `wt run` twice on the embedded default
# (generate the stitching PointMaze dataset if absent, train the `cpu` preset, evaluate with the
# farm): WT, then the global-goal baseline with the same data, seed and budget. Both train in
# bf16 (`train.precision`, 1.85x the fp32 step at equal validation NLL; README "Training speed"),
# which is what makes room for the baseline within the job's 10 minutes. It prints the two
# successes side by side, with the README's five-seed sweep of the same preset (fp32) beside them
# (docs/results/default-baseline.csv, `wt report`'s table of that sweep).
# Extra arguments go to both `wt run`s (e.g. --set train.precision=fp32, --set train.steps=500);
# with --out, only WT's run is made, into that directory.
source "$(dirname "${BASH_SOURCE[0]}")/env.sh"
set +e
cd "$WT_ROOT"
cargo build --release --quiet --workspace --bins || exit 1
for a in "$@"; do
  [ "$a" = --out ] && { "$WT_BIN_DIR/wt" run --set train.precision=bf16 "$@"; exit $?; }
done
out="runs/main-$(date +%Y%m%d-%H%M%S)-$$"
"$WT_BIN_DIR/wt" run --out "$out/wt" --set train.precision=bf16 "$@" || exit $?
"$WT_BIN_DIR/wt" run --out "$out/global-goal" --set train.precision=bf16 "$@" --set policy.conditioning=global_goal || exit $?
"$WT_VENV/bin/python" - "$out" docs/results/default-baseline.csv <<'PY'
import csv, json, sys
runs = {name: json.load(open(f"{sys.argv[1]}/{name}/eval/summary.json")) for name in ("wt", "global-goal")}
rows = list(csv.DictReader(open(sys.argv[2])))
print("\n== the waypoint effect at the evaluation goal, (1,1) to (7,9) of the large maze")
for name, label in (("wt", "WT"), ("global-goal", "global goal (baseline)")):
    s = runs[name]
    print(f"{label + ' (this run)':<36} success {100 * s['success_rate']:.0f}% of {s['episodes']} episodes")
print(f"{'':36} (one training seed each; the baseline varies widely by seed, below)")
names = [("global_goal", "global goal (baseline)"), ("manual_waypoints", "manual waypoints"), ("waypoint_net", "WT")]
for key, name in names:
    for r in rows:
        if r["group"].endswith(f"policy.conditioning={key}"):
            print(f"{name + ' in the sweep':<36} success {float(r['success_mean_pct']):.0f} ± {float(r['success_std_pct']):.0f}% over {r['n_seeds']} seeds, 50 episodes each (mean ± std over seeds)")
print(f"{'':36} the README's sweep of the same preset and data (fp32): wt sweep run sweeps/maze-default.toml && wt report sweeps/maze-default")
PY
