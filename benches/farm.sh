#!/usr/bin/env bash
# Eval-farm benchmarks, side by side in one run on this machine (numbers in docs/benchmarks.md):
#   1. IPC round trip with a null model (the server answers zeros): 1 actor and 8 actors
#   2. an idle server's CPU use over 5 s
#   3. inference time per batch size for the paper-size model (wt bench infer), fp32 and bf16
#   4. farm throughput on Hopper-v4 with the paper-size WT: single-env actors (1 to 64), then
#      actors stepping several envs each, fp32 and bf16, the `shared` placement for contrast, and
#      two serve loops each beside its actor (`paired`)
#   5. the same workload in Python in the venv: the authors' style loop, and Gymnasium's vector
#      env with one batched PyTorch forward per step (as wt's server computes it, and the
#      reference's whole-sequence forward)
#   6. where the CPU per env step goes, against the farm's targets (docs/benchmarks.md)
#   7. latency under load: how many batches the answers waited, max_batch 32 against 64
#   8. PointMaze (a light env): the farm against the same Python loops
#   9. AntMaze (a heavy env, Gymnasium's frame): the farm against the vector-env loop
#  10. EnvPool (C++ envs in its own threads) with the same batched forward, synchronous and
#      asynchronous, on every task it shares with us (Hopper, Walker2d, HalfCheetah v4), first
#      checked to be the same task; the farm against it
#  11. a fixed batch shape against the dynamic one: env steps/s, and how many episodes two runs
#      of each repeat to the last bit
# The paired rows and the vector-env loops run twice each, interleaved, and the faster of the two
# counts (both are printed): one try in three here loses a fifth of its speed to the VM's
# neighbours, whichever side it hits. Hopper's paired rows run 18 episodes per env, so that the
# drain at the end (the last episodes of a chain, the other CPU done) is a small part of the run.
# Rows named `-mujoco` step the envs with `farm.env_backend = "mujoco"` (mj_step from Rust with
# Gymnasium's rules); every Python loop and every other row uses Gymnasium's env.step.
# On a CPU without native bf16 (no AVX512_BF16 or AMX-BF16: oneDNN emulates it, many times
# slower than fp32) every bf16 row is skipped, and the output says so; WT_FARM_BF16=1 runs them.
# usage: benches/farm.sh [ACTORS...]   (single-env actor counts for 4; default: 1 4 16 64)
#        FARM_SECTIONS="1 3 10" benches/farm.sh   runs only those sections
#        FARM_ENVPOOL_TASKS="hopper" limits section 10's tasks
source "$(dirname "${BASH_SOURCE[0]}")/../scripts/env.sh"
set +e
cd "$WT_ROOT"
cargo build --release --quiet --workspace --bins
wt="$WT_BIN_DIR/wt"
# The machine, first: every number below is this CPU's.
echo "== machine: $("$wt" config show | sed -n 's/^# machine: //p')"
echo "   $("$wt" config show | grep -E '^precision' | tail -1 | sed 's/.*here: /farm.precision auto here: /')"
bf16_rows=1
if ! grep -qwE 'avx512_bf16|amx_bf16' <<< "${WT_CPU_FLAGS:-$(grep -m1 '^flags' /proc/cpuinfo)}" && [ -z "${WT_FARM_BF16:-}" ]; then
  bf16_rows=0
  echo "   bf16 rows skipped: this CPU has no AVX512_BF16 or AMX-BF16, so bf16 is emulated (the cpu preset's bf16 training step ran 13.5x slower than fp32 on an AMD EPYC Zen 2); WT_FARM_BF16=1 runs them"
fi
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
actors_list=("$@")
[ "$#" -gt 0 ] || actors_list=(1 4 16 64)

# A paper-size checkpoint on Hopper (a few steps: throughput does not depend on training, so the
# repository's slice of the medium file serves).
"$wt" train --quiet --preset paper --data data/test-slices/hopper-sac-medium.hdf5 --out "$work/paper" \
  --set waypoint.steps=5 --set waypoint.batch=64 --set train.steps=3 --set train.batch=16 > /dev/null

field() { python3 -c "import json,sys; d=json.load(open('$1')); print($2)"; }
want() { [ -z "${FARM_SECTIONS:-}" ] || [[ " $FARM_SECTIONS " == *" $1 "* ]]; }
if want 1; then
echo "== 1. null-model round trip (us), Hopper-v4, single-env actors, against the machine's floor"
cargo bench --quiet --bench ipc_floor 2> /dev/null
# split: the server on a CPU of its own, spinning briefly after each batch; paired: server and
# actor take turns on one CPU and neither spins, so every answer is a wake-up; split without the
# spin: a wake-up across CPUs.
for n in 1 8; do
  for place in split paired "split spin0"; do
    [ "$n" = 8 ] && [ "$place" != split ] && continue
    sets=(--set farm.placement="${place% *}")
    [ "$place" = "split spin0" ] && sets+=(--set farm.server_spin_us=0)
    "$wt" eval --checkpoint "$work/paper" --actors $n --episodes $((n * 40)) --set farm.envs_per_actor=1 \
      --set farm.null_model=true "${sets[@]}" --out "$work/null$n" > /dev/null
    echo "actors $n, $place: $(field "$work/null$n/eval/summary.json" "' '.join(f'{k} {v:.1f}' for k, v in d['latency_us'].items())")"
    rm -rf "$work/null$n"
  done
done
echo "(target with 1 actor: p50 <= 10 us and p99 <= 50 us, or within 1.5x of the futex floor where that is higher)"
fi

if want 2; then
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

fi
if want 3; then
echo "== 3. inference per batch size (paper-size WT, cached waypoints, 1 thread), fp32 then bf16"
"$wt" bench infer --checkpoint "$work/paper" --iters 20 --precision fp32
[ "$bf16_rows" = 1 ] && "$wt" bench infer --checkpoint "$work/paper" --iters 20 --precision bf16

fi
header() { printf "%-8s %-5s %-22s %9s %9s %9s %9s %8s %7s %7s %11s %9s\n" layout prec place "steps/s" "rt p50" "rt p99" "ans p99" "batch50" "p99/b50" idle% "cpu/step" "actor MB"; }
# farm NAME CHECKPOINT ACTORS ENVS PRECISION PLACEMENT MAX_BATCH EPISODES_PER_ENV [KEY=VALUE ...]
farm() {
  local name=$1 ckpt=$2 a=$3 e=$4 prec=$5 place=$6 mb=$7 epe=$8; shift 8
  local out="$work/farm-$name" sets=() kv
  if [ "$prec" = bf16 ] && [ "$bf16_rows" = 0 ]; then return; fi
  for kv in "$@"; do sets+=(--set "farm.$kv"); done
  "$wt" eval --checkpoint "$ckpt" --actors "$a" --episodes $((a * e * epe)) --set farm.envs_per_actor="$e" \
    --set farm.precision="$prec" --set farm.placement="$place" --set farm.max_batch="$mb" "${sets[@]}" --out "$out" > /dev/null \
    || { echo "$name: farm failed"; return; }
  # placement, batch cap, and the extra settings in short: "shared b32 t2 spin0"
  local s="$out/eval/summary.json" tag="$place b$mb $(echo "$@" | sed 's/server_//g; s/omp_spincount=/spin/; s/threads=/t/; s/serve_loops=/w/; s/spin_us=/spin_us/; s/env_backend=mujoco/mj/; s/warm_up=false/cold/; s/batch_shape=//')${FARM_TRY:+ $FARM_TRY}"
  printf "%-8s %-5s %-22s %9.0f %9.1f %9.1f %9.1f %8.1f %7.1f %7.1f %11s %9.0f\n" "${a}x$e" "$prec" "$tag" "$(field $s "d['steps_per_s']")" \
    "$(field $s "d['latency_us']['p50']/1e3")" "$(field $s "d['latency_us']['p99']/1e3")" "$(field $s "d['answer_latency_us']['p99']/1e3")" \
    "$(field $s "d['batch_compute_us']['p50']/1e3")" "$(field $s "d['p99_over_median_batch']['answer']")" "$(field $s "100*d['cores_idle_share']")" \
    "$(field $s "'%.0f+%.0f' % (d['cpu_us_per_step']['server'], d['cpu_us_per_step']['actors'])")" \
    "$(field $s "max(p['max_rss_kb'] for p in d['processes'] if p['process'].startswith('actor'))/1024")"
}
# farm2 NAME ...: farm twice, the faster run kept as NAME (the other under try-NAME)
farm2() {
  local name=$1; shift
  if [ "$4" = bf16 ] && [ "$bf16_rows" = 0 ]; then return; fi
  FARM_TRY="try1" farm "$name" "$@"
  mv "$work/farm-$name" "$work/try-$name"
  FARM_TRY="try2" farm "$name" "$@"
  local a b
  a=$(field "$work/try-$name/eval/summary.json" "d['steps_per_s']" 2> /dev/null || echo 0)
  b=$(field "$work/farm-$name/eval/summary.json" "d['steps_per_s']" 2> /dev/null || echo 0)
  if python3 -c "import sys; sys.exit(0 if $a > $b else 1)"; then
    mv "$work/farm-$name" "$work/tmp-$name"; mv "$work/try-$name" "$work/farm-$name"; mv "$work/tmp-$name" "$work/try-$name"
  fi
}
hop="$work/paper"
if want 4; then
echo "== 4. farm throughput, Hopper-v4, paper-size WT (6 episodes per environment)"
header
for n in "${actors_list[@]}"; do farm "${n}x1" "$hop" "$n" 1 fp32 split 64 6; done
farm 4x16 "$hop" 4 16 fp32 split 64 6
farm 2x32-fp32 "$hop" 2 32 fp32 split 32 6
farm 2x32-fp32-shared "$hop" 2 32 fp32 shared 32 6
farm 2x32-bf16 "$hop" 2 32 bf16 split 32 6
# Two serve loops, each on a CPU of its own beside the actor it answers: every core runs one
# chain of inference and env steps.
# 18 episodes per env and two tries each (see the top).
farm2 2x32-fp32-paired "$hop" 2 32 fp32 paired 32 18 serve_loops=2
farm2 2x32-bf16-paired "$hop" 2 32 bf16 paired 32 18 serve_loops=2
# The same, the envs stepped by mj_step from Rust.
farm2 2x32-fp32-paired-mujoco "$hop" 2 32 fp32 paired 32 18 serve_loops=2 env_backend=mujoco
farm2 2x32-bf16-paired-mujoco "$hop" 2 32 bf16 paired 32 18 serve_loops=2 env_backend=mujoco
# Two actors per loop: while one actor steps, the loop serves the other.
farm 4x16-fp32-paired "$hop" 4 16 fp32 paired 16 6 serve_loops=2
# bf16 without the warm-up (oneDNN builds each shape's kernels inside its first batch): section 7.
farm2 cold-2x32-bf16-paired "$hop" 2 32 bf16 paired 32 18 serve_loops=2 server_warm_up=false
farm2 cold-2x32-bf16-paired-mujoco "$hop" 2 32 bf16 paired 32 18 serve_loops=2 env_backend=mujoco server_warm_up=false
farm 2x32-bf16-shared "$hop" 2 32 bf16 shared 32 6
# The server blocks at once after each batch (no spin): its CPU per step against the default 1,500 us spin.
farm 2x32-fp32-spin0 "$hop" 2 32 fp32 split 32 6 server_spin_us=0
# Batches that hold every slot: a request then never waits behind a full batch ahead (section 7).
farm 2x32-fp32-b64 "$hop" 2 32 fp32 split 64 6
# Two server threads over both cores, the actors beside them: libgomp's default spinning, none,
# and a short spin (GOMP_SPINCOUNT): can the server use the actors' idle time without starving them?
farm 2x32-fp32-t2 "$hop" 2 32 fp32 shared 32 6 server_threads=2
farm 2x32-fp32-t2-spin0 "$hop" 2 32 fp32 shared 32 6 server_threads=2 server_omp_spincount=0
farm 2x32-fp32-t2-spin20k "$hop" 2 32 fp32 shared 32 6 server_threads=2 server_omp_spincount=20000
farm 2x32-bf16-t2-spin0 "$hop" 2 32 bf16 shared 32 6 server_threads=2 server_omp_spincount=0
echo "(latencies in ms: round trip to the actor reading the answer, and to the server sending it;"
echo " p99/b50 = answer p99 over the median batch compute; cpu/step = server + actors, us)"
fi

py_rate() { ../.venv/bin/python "$@" 2> /dev/null | python3 -c "import json,sys; print(json.load(sys.stdin)['steps_per_s'])"; }
# py_rate2 ARGS: the faster of two runs
py_rate2() { local a b; a=$(py_rate "$@"); b=$(py_rate "$@"); python3 -c "print(max($a, $b))"; }
if want 5; then
echo "== 5. Python loops in the venv, same checkpoint"
cd "$WT_ROOT/python"
ref=$(py_rate reference_eval.py "$work/paper" 10 0 1 --return-target 95)
vec=$(py_rate2 vector_eval.py "$work/paper" 32 6400 2)
vec64=$(py_rate2 vector_eval.py "$work/paper" 64 6400 2)
vec_full=$(py_rate vector_eval.py "$work/paper" 32 6400 2 --full-forward)
printf "authors' style (1 env, batch-1, waypoints recomputed, 1 thread):           %6.0f env steps/s\n" "$ref"
printf "vector env, 32 envs, one batched forward per step (as wt's), 2 threads:   %6.0f env steps/s (the faster of 2 runs)\n" "$vec"
printf "vector env, 64 envs, the same:                                             %6.0f env steps/s (the faster of 2 runs)\n" "$vec64"
printf "vector env, 32 envs, the reference's whole-sequence forward:               %6.0f env steps/s\n" "$vec_full"
# The best farm row of a precision and backend (gymnasium: the rows without -mujoco), named with its layout.
best_farm() {
  for f in "$work"/farm-2x32-$1*/eval/summary.json; do
    [ -f "$f" ] || continue # no such rows (bf16 on a CPU that emulates it)
    case "$f" in *-mujoco/*) [ "$2" = mujoco ] || continue ;; *) [ "$2" = gymnasium ] || continue ;; esac
    echo "$(field "$f" "d['steps_per_s']") $(basename "$(dirname "$(dirname "$f")")")"
  done | sort -rn | head -1
}
best_vec=$(python3 -c "print(max($vec, $vec64))")
for backend in gymnasium mujoco; do
  for p in fp32 bf16; do
    read -r rate row <<< "$(best_farm $p $backend)"
    [ -n "$rate" ] || continue
    python3 -c "print(f'farm $p, env_backend $backend (best row, ${row#farm-}) / authors style: {$rate/$ref:.1f}x (target >= 10x);  / best vector env (same forward): {$rate/$best_vec:.2f}x (target: fp32 >= 1.3x, bf16 >= 1.8x);  / vector env (whole-sequence forward): {$rate/$vec_full:.2f}x')"
  done
done
fi

# versus_twin SUMMARY TWIN_SUMMARY TWIN_ROW: a `mujoco` row's actors against the bare Gymnasium
# step, the actors' CPU and the throughput of its Gymnasium twin in the same run
versus_twin() {
  [ -f "$2" ] || return 0
  python3 -c "import json; d=json.load(open('$1')); g=json.load(open('$2')); print(f\"    mujoco backend: actors {d['cpu_us_per_step']['actors']:.0f} us / the bare Gymnasium step of row $3 {g['actor_us_per_step']['python_step_cpu']:.0f} us = {d['cpu_us_per_step']['actors']/max(g['actor_us_per_step']['python_step_cpu'],1e-9):.2f}x; its actors' CPU per step against that row's: {d['cpu_us_per_step']['actors']/max(g['cpu_us_per_step']['actors'],1e-9):.2f}x; throughput against that row {d['steps_per_s']/g['steps_per_s']:.2f}x\")"
}
if want 6; then
echo "== 6. where the CPU per env step goes, 2 x 32 (targets: server <= 1.1x its forward passes, actors <= 1.3x the bare env step, cores idle <= 5%)"
for f in "$work"/farm-2x32-*/eval/summary.json; do
  p=$(basename "$(dirname "$(dirname "$f")")"); p=${p#farm-2x32-}
  field "$f" "f\"$p: server {d['cpu_us_per_step']['server']:.0f} us / forward passes {d['server_compute_us_per_step']:.0f} us = {d['cpu_us_per_step']['server']/max(d['server_compute_us_per_step'],1e-9):.2f}x; actors {d['cpu_us_per_step']['actors']:.0f} us / bare env step {d['actor_us_per_step']['python_step_cpu']:.0f} us (thread CPU) = {d['cpu_us_per_step']['actors']/max(d['actor_us_per_step']['python_step_cpu'],1e-9):.2f}x; cores idle {100*d['cores_idle_share']:.1f}%\""
  field "$f" "'    actor us per step: ' + ', '.join(f'{k} {v:.1f}' for k, v in d['actor_us_per_step'].items())"
  [ "$p" != "${p%-mujoco}" ] && versus_twin "$f" "$work/farm-2x32-${p%-mujoco}/eval/summary.json" "${p%-mujoco}"
done

fi
if want 7; then
echo "== 7. latency under load, 2 x 32: answers by the batches they waited for besides their own (FIFO bound: 1 + (slots - 2) / max_batch)"
for p in fp32 fp32-b64 bf16 fp32-paired bf16-paired fp32-paired-mujoco bf16-paired-mujoco; do
  f="$work/farm-2x32-$p/eval/summary.json"; [ -f "$f" ] || continue
  field "$f" "(lambda w: f\"$p: answer p99 / median batch {d['p99_over_median_batch']['answer']:.2f}x (target <= 2.2x); waited {' '.join(f'{n}:{c}' for n, c in enumerate(w['counts'][:w['max'] + 1]))}; more than one {100*w['over_one_share']:.1f}%; max {w['max']} (bound {w['bound']}, within: {w['within_bound']}); batch compute p50 {d['batch_compute_us']['p50']/1e3:.1f} ms, p90 {d['batch_compute_us']['p90']/1e3:.1f}, p99 {d['batch_compute_us']['p99']/1e3:.1f} (its thread's CPU p50 {d['batch_cpu_us']['p50']/1e3:.1f}, p90 {d['batch_cpu_us']['p90']/1e3:.1f}, p99 {d['batch_cpu_us']['p99']/1e3:.1f}); answer p99 / (2 x batch p90) {d['answer_latency_us']['p99']/(2*d['batch_compute_us']['p90']):.2f}; {d['steps_per_s']:.0f} env steps/s\")(d['batches_waited'])"
  cold="$work/farm-cold-2x32-$p/eval/summary.json"
  [ -f "$cold" ] && field "$cold" "f\"$p without the warm-up (server_warm_up = false): answer p99 / median batch {d['p99_over_median_batch']['answer']:.2f}x; batch compute p50 {d['batch_compute_us']['p50']/1e3:.1f} ms, p99 {d['batch_compute_us']['p99']/1e3:.1f} (CPU p99 {d['batch_cpu_us']['p99']/1e3:.1f}); {d['steps_per_s']:.0f} env steps/s\""
done

fi
# A task's farm (2 x 32, fp32 and bf16, one loop `split` and two loops `paired`) against the
# vector-env loop (32 and 64 envs) on checkpoint CKPT; REF (env steps/s of the authors' loop, or
# empty) adds that ratio.
# versus_loops NAME CKPT VECTOR_STEPS [REF]
versus_loops() {
  local name=$1 ckpt=$2 steps=$3 ref=${4:-} p f rate
  cd "$WT_ROOT"
  header
  farm "$name-2x32-fp32" "$ckpt" 2 32 fp32 split 32 1
  farm "$name-2x32-bf16" "$ckpt" 2 32 bf16 split 32 1
  farm2 "$name-2x32-fp32-paired" "$ckpt" 2 32 fp32 paired 32 1 serve_loops=2
  farm2 "$name-2x32-bf16-paired" "$ckpt" 2 32 bf16 paired 32 1 serve_loops=2
  farm2 "$name-2x32-fp32-paired-mujoco" "$ckpt" 2 32 fp32 paired 32 1 serve_loops=2 env_backend=mujoco
  farm2 "$name-2x32-bf16-paired-mujoco" "$ckpt" 2 32 bf16 paired 32 1 serve_loops=2 env_backend=mujoco
  cd "$WT_ROOT/python"
  local vec vec64 best
  vec=$(py_rate2 vector_eval.py "$ckpt" 32 "$steps" 2)
  vec64=$(py_rate2 vector_eval.py "$ckpt" 64 "$steps" 2)
  printf "%s: authors' style (1 env, 1 thread): %6s; vector env 32 envs: %6.0f; 64 envs: %6.0f env steps/s\n" "$name" "$([ -n "$ref" ] && printf %.0f "$ref" || echo n/a)" "$vec" "$vec64"
  best=$(python3 -c "print(max($vec, $vec64))")
  for p in fp32 bf16 fp32-paired bf16-paired fp32-paired-mujoco bf16-paired-mujoco; do
    f="$work/farm-$name-2x32-$p/eval/summary.json"
    [ -f "$f" ] || continue
    rate=$(field "$f" "d['steps_per_s']")
    python3 -c "print(f'$name farm 2x32 $p / best vector env: {$rate/$best:.2f}x' + ('' if '$ref' == '' else f';  / authors style: {$rate/float(\"0$ref\"):.1f}x'))"
    field "$f" "f\"    actors {d['cpu_us_per_step']['actors']:.0f} us / bare env step {d['actor_us_per_step']['python_step_cpu']:.0f} us = {d['cpu_us_per_step']['actors']/max(d['actor_us_per_step']['python_step_cpu'],1e-9):.2f}x; server {d['cpu_us_per_step']['server']:.0f} us / forward passes {d['server_compute_us_per_step']:.0f} us; cores idle {100*d['cores_idle_share']:.1f}%\""
    [ "$p" != "${p%-mujoco}" ] && versus_twin "$f" "$work/farm-$name-2x32-${p%-mujoco}/eval/summary.json" "${p%-mujoco}"
  done
}

if want 8; then
echo "== 8. PointMaze_Large-v3 (a light env), paper-size WT, 1 episode (800 steps) per environment"
"$wt" data gen pointmaze --set generate.steps=3000 --out "$work/maze.hdf5" > /dev/null
"$wt" train --quiet --preset paper --data "$work/maze.hdf5" --out "$work/maze" \
  --set waypoint.steps=5 --set waypoint.batch=64 --set train.steps=3 --set train.batch=16 > /dev/null
cd "$WT_ROOT/python"
versus_loops PointMaze "$work/maze" 25600 "$(py_rate reference_eval.py "$work/maze" 2 0 1)"

fi
if want 9; then
echo "== 9. AntMaze_Large-v4 (a heavy env; Gymnasium's frame, from a random-action Minari dataset), paper-size WT, 1 episode (1000 steps) per environment"
cd "$WT_ROOT/python"
"$WT_VENV/bin/python" make_minari_dataset.py "$work/minari" 20 0 antmaze-large > /dev/null 2>&1
"$wt" train --quiet --preset paper --data "$work/minari/antmaze/large-wttest-v0" --out "$work/ant" \
  --set waypoint.steps=5 --set waypoint.batch=64 --set train.steps=3 --set train.batch=16 > /dev/null
versus_loops AntMaze "$work/ant" 32000
fi

if want 10; then
echo "== 10. EnvPool (C++ envs in its own threads) with the same batched forward, against the farm"
cd "$WT_ROOT"
"$WT_VENV/bin/python" -c "import envpool" 2> /dev/null || "$WT_VENV/bin/pip" install --quiet -r python/requirements-bench.txt
cd "$WT_ROOT/python"
echo "-- the same task? EnvPool and Gymnasium stepped from one state with the same small random actions"
for task in hopper walker2d halfcheetah; do
  "$WT_VENV/bin/python" envpool_eval.py check $task 300 2> /dev/null
done
# checkpoints of each task's sizes: Hopper's from section 0; the others from random rollouts
for task in walker2d halfcheetah; do
  "$WT_VENV/bin/python" random_rollouts.py $task "$work/$task.hdf5" 3000 2> /dev/null
  "$wt" train --quiet --preset paper --data "$work/$task.hdf5" --out "$work/$task" \
    --set waypoint.steps=5 --set waypoint.batch=64 --set train.steps=3 --set train.batch=16 > /dev/null
done
ln -sfn "$work/paper" "$work/hopper"
for task in ${FARM_ENVPOOL_TASKS:-hopper walker2d halfcheetah}; do
  ckpt="$work/$task"
  cd "$WT_ROOT"
  header
  farm2 "ep-$task-2x32-fp32-paired" "$ckpt" 2 32 fp32 paired 32 4 serve_loops=2
  farm2 "ep-$task-2x32-fp32-paired-mujoco" "$ckpt" 2 32 fp32 paired 32 4 serve_loops=2 env_backend=mujoco
  cd "$WT_ROOT/python"
  ep_rate() { py_rate2 envpool_eval.py run "$ckpt" "$@"; }
  sync32=$(ep_rate 32 32 12800 2); sync64=$(ep_rate 64 64 12800 2)
  async=$(ep_rate 64 32 12800 2)
  printf "%s: EnvPool sync 32 envs %6.0f, sync 64 envs %6.0f, async 64 envs in batches of 32 %6.0f env steps/s (each the faster of 2 runs; 2 torch threads, 2 EnvPool threads)\n" "$task" "$sync32" "$sync64" "$async"
  best=$(python3 -c "print(max($sync32, $sync64, $async))")
  for backend in "" -mujoco; do
    f="$work/farm-ep-$task-2x32-fp32-paired$backend/eval/summary.json"
    [ -f "$f" ] || continue
    rate=$(field "$f" "d['steps_per_s']")
    python3 -c "print(f'$task farm 2x32 fp32 paired${backend:- (gymnasium)} / best EnvPool loop: {$rate/$best:.2f}x (target >= 1.3x)')"
  done
done
fi

if want 11; then
echo "== 11. a fixed batch shape (farm.batch_shape): what repeatable evaluations cost, Hopper-v4, paper-size WT, fp32, paired"
cd "$WT_ROOT"
# Episodes of two runs alike in length and return to the last bit, by seed.
alike() {
  python3 - "$1/eval/episodes.jsonl" "$2/eval/episodes.jsonl" <<'PY'
import json, sys
runs = [{e["seed"]: (e["length"], e["return"]) for e in map(json.loads, open(p))} for p in sys.argv[1:]]
print(f"{sum(runs[0][s] == runs[1].get(s) for s in runs[0])} of {len(runs[0])}")
PY
}
header
for layout in "2 4" "2 32"; do
  read -r a e <<< "$layout"
  for shape in dynamic fixed; do
    farm2 "shape-${a}x$e-$shape" "$hop" "$a" "$e" fp32 paired 64 12 serve_loops=2 batch_shape="$shape"
  done
done
for layout in 2x4 2x32; do
  for shape in dynamic fixed; do
    echo "$layout $shape: episodes alike in the two tries: $(alike "$work/farm-shape-$layout-$shape" "$work/try-shape-$layout-$shape")"
  done
  python3 -c "print(f'$layout fixed / dynamic env steps/s: {$(field "$work/farm-shape-$layout-fixed/eval/summary.json" "d['steps_per_s']") / $(field "$work/farm-shape-$layout-dynamic/eval/summary.json" "d['steps_per_s']"):.3f}x')"
done
fi
