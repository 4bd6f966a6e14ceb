#!/usr/bin/env bash
# Eval-farm benchmarks, side by side in one run on this machine (numbers in README, "Eval farm"):
#   1. IPC round trip with a null model (the server answers zeros): 1 actor and 8 actors
#   2. an idle server's CPU use over 5 s
#   3. inference time per batch size for the paper-size model (wt bench infer), fp32 and bf16
#   4. farm throughput on Hopper-v4 with the paper-size WT: single-env actors (1 to 64), then
#      actors stepping several envs each, fp32 and bf16, and the `shared` placement for contrast
#   5. the same workload in Python in the venv: the authors' style loop, and Gymnasium's vector
#      env with one batched PyTorch forward per step (as wt's server computes it, and the
#      reference's whole-sequence forward)
# usage: benches/farm.sh [ACTORS...]   (single-env actor counts for 4; default: 1 4 16 64)
source "$(dirname "${BASH_SOURCE[0]}")/../scripts/env.sh"
set +e
cd "$WT_ROOT"
cargo build --release --quiet --workspace --bins
wt="$WT_BIN_DIR/wt"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
actors_list=("$@")
[ "$#" -gt 0 ] || actors_list=(1 4 16 64)

# A paper-size checkpoint on Hopper (a few steps: throughput does not depend on training, so the
# repository's slice of the medium file serves).
"$wt" train --quiet --preset paper --data tests/data/hopper-sac-medium.hdf5 --out "$work/paper" \
  --set waypoint.steps=5 --set waypoint.batch=64 --set train.steps=3 --set train.batch=16 > /dev/null

field() { python3 -c "import json,sys; d=json.load(open('$1')); print($2)"; }
echo "== 1. null-model round trip (us), Hopper-v4, single-env actors"
for n in 1 8; do
  "$wt" eval --checkpoint "$work/paper" --actors $n --episodes $((n * 40)) --set farm.envs_per_actor=1 \
    --set farm.null_model=true --out "$work/null$n" > /dev/null
  echo "actors $n: $(field "$work/null$n/eval/summary.json" "' '.join(f'{k} {v:.1f}' for k, v in d['latency_us'].items())")"
done

echo "== 2. idle server CPU over 5 s"
"$WT_BIN_DIR/wt-server" --checkpoint "$work/paper" --run-id idle$$ --actors 4 > /dev/null &
pid=$!
sleep 2
# /proc/PID/schedstat: nanoseconds on a CPU, summed over the process's threads (tick-free)
oncpu() { cat /proc/$pid/task/*/schedstat | awk '{s += $1} END {print s}'; }
t0=$(oncpu)
sleep 5
t1=$(oncpu)
kill -TERM $pid; wait $pid 2> /dev/null
rm -f /dev/shm/wt_idle$$_* # not a farm's run id, so no farm cleans up after it
echo "server CPU while idle: $(( (t1 - t0) / 1000 )) us in 5 s"

echo "== 3. inference per batch size (paper-size WT, cached waypoints, 1 thread), fp32 then bf16"
"$wt" bench infer --checkpoint "$work/paper" --iters 20
"$wt" bench infer --checkpoint "$work/paper" --iters 20 --precision bf16

echo "== 4. farm throughput, Hopper-v4, paper-size WT (6 episodes per environment)"
printf "%-8s %-5s %-7s %9s %9s %9s %9s %8s %7s %7s %11s %9s\n" layout prec place "steps/s" "rt p50" "rt p99" "ans p99" "batch50" "p99/b50" idle% "cpu/step" "actor MB"
farm() { # ACTORS ENVS PRECISION PLACEMENT [MAX_BATCH [SERVER_SPIN_US]]
  local out="$work/farm-$1x$2-$3-$4${6:+-spin$6}"
  "$wt" eval --checkpoint "$work/paper" --actors "$1" --episodes $(($1 * $2 * 6)) --set farm.envs_per_actor="$2" \
    --set farm.precision="$3" --set farm.placement="$4" --set farm.max_batch="${5:-64}" ${6:+--set farm.server_spin_us=$6} --out "$out" > /dev/null \
    || { echo "$1x$2 $3 $4: farm failed"; return; }
  local s="$out/eval/summary.json"
  printf "%-8s %-5s %-7s %9.0f %9.1f %9.1f %9.1f %8.1f %7.1f %7.1f %11s %9.0f\n" "$1x$2" "$3" "$4${6:+/s$6}" "$(field $s "d['steps_per_s']")" \
    "$(field $s "d['latency_us']['p50']/1e3")" "$(field $s "d['latency_us']['p99']/1e3")" "$(field $s "d['answer_latency_us']['p99']/1e3")" \
    "$(field $s "d['batch_compute_us']['p50']/1e3")" "$(field $s "d['p99_over_median_batch']['answer']")" "$(field $s "100*d['cores_idle_share']")" \
    "$(field $s "'%.0f+%.0f' % (d['cpu_us_per_step']['server'], d['cpu_us_per_step']['actors'])")" \
    "$(field $s "max(p['max_rss_kb'] for p in d['processes'] if p['process'].startswith('actor'))/1024")"
}
for n in "${actors_list[@]}"; do farm "$n" 1 fp32 split; done
farm 4 16 fp32 split
farm 2 32 fp32 split 32
farm 2 32 fp32 shared 32
farm 2 32 bf16 split 32
farm 2 32 bf16 shared 32
farm 2 32 fp32 split 32 0 # the server blocks at once after each batch (no spin): its CPU per step against the default 1500 us spin
echo "(latencies in ms: round trip to the actor reading the answer, and to the server sending it;"
echo " p99/b50 = answer p99 over the median batch compute; cpu/step = server + actors, us)"

echo "== 5. Python loops in the venv, same checkpoint"
cd python
py_rate() { ../.venv/bin/python "$@" 2> /dev/null | python3 -c "import json,sys; print(json.load(sys.stdin)['steps_per_s'])"; }
ref=$(py_rate reference_eval.py "$work/paper" 10 0 1 --return-target 95)
vec=$(py_rate vector_eval.py "$work/paper" 32 6400 2)
vec64=$(py_rate vector_eval.py "$work/paper" 64 6400 2)
vec_full=$(py_rate vector_eval.py "$work/paper" 32 6400 2 --full-forward)
printf "authors' style (1 env, batch-1, waypoints recomputed, 1 thread):           %6.0f env steps/s\n" "$ref"
printf "vector env, 32 envs, one batched forward per step (as wt's), 2 threads:   %6.0f env steps/s\n" "$vec"
printf "vector env, 64 envs, the same:                                             %6.0f env steps/s\n" "$vec64"
printf "vector env, 32 envs, the reference's whole-sequence forward:               %6.0f env steps/s\n" "$vec_full"
fp32=$(field "$work/farm-2x32-fp32-split/eval/summary.json" "d['steps_per_s']")
bf16=$(field "$work/farm-2x32-bf16-split/eval/summary.json" "d['steps_per_s']")
best_vec=$(python3 -c "print(max($vec, $vec64))")
for p in fp32 bf16; do
  rate=$([ $p = fp32 ] && echo "$fp32" || echo "$bf16")
  python3 -c "print(f'farm 2x32 $p / authors style: {$rate/$ref:.1f}x;  / best vector env (same forward): {$rate/$best_vec:.2f}x;  / vector env (whole-sequence forward): {$rate/$vec_full:.2f}x')"
done

echo "== 6. where the CPU per env step goes, 2 x 32 (targets: server <= 1.1x its forward passes, actors <= 1.3x the bare env step, cores idle <= 5%)"
for p in fp32 bf16 fp32-split-spin0; do
  s="$work/farm-2x32-$p/eval/summary.json"; [ -f "$s" ] || s="$work/farm-2x32-$p-split/eval/summary.json"
  field "$s" "f\"$p: server {d['cpu_us_per_step']['server']:.0f} us / forward passes {d['server_compute_us_per_step']:.0f} us = {d['cpu_us_per_step']['server']/max(d['server_compute_us_per_step'],1e-9):.2f}x; actors {d['cpu_us_per_step']['actors']:.0f} us / bare env step {d['actor_us_per_step']['python_step']:.0f} us = {d['cpu_us_per_step']['actors']/max(d['actor_us_per_step']['python_step'],1e-9):.2f}x; cores idle {100*d['cores_idle_share']:.1f}%\""
  field "$s" "'    actor us per step: ' + ', '.join(f'{k} {v:.1f}' for k, v in d['actor_us_per_step'].items())"
done
