#!/usr/bin/env bash
# Eval-farm benchmarks, side by side in one run on this machine (numbers in README, "Eval farm"):
#   1. IPC round trip with a null model (the server answers zeros): 1 actor and 8 actors
#   2. an idle server's CPU use over 5 s
#   3. inference time per batch size for the paper-size model (wt bench infer), fp32 and bf16
#   4. farm throughput against the number of actors, Hopper-v4, paper-size WT
#   5. the same workload in two Python loops in the venv: the authors' style and
#      Gymnasium's vector env with one batched PyTorch forward per step
# usage: benches/farm.sh [ACTORS...]   (default: 1 4 16 64)
source "$(dirname "${BASH_SOURCE[0]}")/../scripts/env.sh"
set +e
cd "$WT_ROOT"
cargo build --release --quiet --workspace --bins
wt="$WT_BIN_DIR/wt"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
actors_list=("${@:-1 4 16 64}")
[ "$#" -gt 0 ] || actors_list=(1 4 16 64)

# A paper-size checkpoint on Hopper (a few steps: throughput does not depend on training).
"$wt" train --quiet --preset paper --data ../shared/data/hopper-sac-medium.hdf5 --out "$work/paper" \
  --set waypoint.steps=5 --set waypoint.batch=64 --set train.steps=3 --set train.batch=16 > /dev/null

field() { python3 -c "import json,sys; d=json.load(open('$1')); print($2)"; }
echo "== 1. null-model round trip (us), Hopper-v4"
for n in 1 8; do
  "$wt" eval --checkpoint "$work/paper" --actors $n --episodes $((n * 10)) --set farm.null_model=true --out "$work/null$n" > /dev/null
  echo "actors $n: $(field "$work/null$n/eval/summary.json" "' '.join(f'{k} {v:.1f}' for k, v in d['latency_us'].items())")"
done

echo "== 2. idle server CPU over 5 s"
"$wt" serve --checkpoint "$work/paper" --run-id idle$$ --actors 4 > /dev/null &
pid=$!
sleep 2
t0=$(awk '{print $14 + $15}' /proc/$pid/stat)
sleep 5
t1=$(awk '{print $14 + $15}' /proc/$pid/stat)
kill -TERM $pid; wait $pid 2> /dev/null
echo "server CPU while idle: $(( (t1 - t0) * 10 )) ms in 5 s ($(getconf CLK_TCK) ticks/s)"

echo "== 3. inference per batch size (paper-size WT, cached waypoints, 1 thread), fp32 then bf16"
"$wt" bench infer --checkpoint "$work/paper" --iters 20
"$wt" bench infer --checkpoint "$work/paper" --iters 20 --precision bf16

echo "== 4. farm throughput, Hopper-v4, paper-size WT (3 episodes per actor)"
printf "%7s %12s %10s %10s %10s %10s\n" actors "env steps/s" "p50 us" "p99 us" idle% "actor MB"
for n in "${actors_list[@]}"; do
  "$wt" eval --checkpoint "$work/paper" --actors $n --episodes $((n * 3)) --out "$work/farm$n" > /dev/null || { echo "actors $n: farm failed"; continue; }
  s="$work/farm$n/eval/summary.json"
  printf "%7s %12.0f %10.0f %10.0f %10.1f %10.0f\n" $n "$(field $s "d['steps_per_s']")" "$(field $s "d['latency_us']['p50']")" \
    "$(field $s "d['latency_us']['p99']")" "$(field $s "100*d['cores_idle_share']")" \
    "$(field $s "max(p['max_rss_kb'] for p in d['processes'] if p['process'].startswith('actor'))/1024")"
  farm_best=$(field $s "d['steps_per_s']")
done

echo "== 5. Python loops in the venv, same checkpoint"
cd python
ref=$(../.venv/bin/python reference_eval.py "$work/paper" 10 0 1 --return-target 95 2> /dev/null | python3 -c "import json,sys; print(json.load(sys.stdin)['steps_per_s'])")
vec=$(../.venv/bin/python vector_eval.py "$work/paper" 32 6400 2 2> /dev/null | python3 -c "import json,sys; print(json.load(sys.stdin)['steps_per_s'])")
printf "authors' style (1 env, batch-1, waypoints recomputed, 1 thread): %.0f env steps/s\n" "$ref"
printf "vector env (32 envs, one batched forward per step, 2 threads):   %.0f env steps/s\n" "$vec"
python3 -c "print(f'farm ({\"${actors_list[-1]}\"} actors) / authors style: {$farm_best/$ref:.2f}x;  farm / vector env: {$farm_best/$vec:.2f}x')"
