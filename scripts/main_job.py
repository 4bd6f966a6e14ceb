"""The main job's plan and runs, sized to the machine it runs on (scripts/main.sh calls it).

It measures this machine's training speed (`wt bench train --json`: the policy and waypoint
steps, with two threads alone and with one thread each for two side by side), estimates each
plan's time, and runs the first that fits in the budget:

  1. WT and the global-goal baseline at the cpu preset's budget, trained here;
  2. both at the lean budget (half the policy steps; sweeps/maze-lean.toml), trained here;
  3. WT at the full budget, the baseline's row from its five-seed sweep (sweeps/maze-default.toml);
  4. WT at the lean budget, the baseline's row from the lean sweep;
  5. if nothing fits, plan 4 anyway, saying how long it is expected to take.

Every plan ends with WT's success beside the baseline's. Usage:
  main_job.py START_EPOCH WT_BIN_DIR [wt run arguments...]
"""

import csv
import json
import os
import subprocess
import sys
import time

BUDGET_S = 600.0
FULL_STEPS = 3000  # the cpu preset's train.steps
LEAN_STEPS = 1500  # sweeps/maze-lean.toml
WAYPOINT_STEPS = 3000  # the cpu preset's waypoint.steps
# Per `wt run` besides the two trainings: reading the data, the farm's start and its 50 episodes
# (at most 800 steps each). Measured on an AMD EPYC Zen 2 with 2 CPUs: 14-19 s for the
# evaluation; 30 s leaves room for a slower machine.
EVAL_AND_STARTUP_S = 30.0
# Estimates are from a few steps: leave room for their error.
MARGIN = 1.1
SWEEPS = {
    FULL_STEPS: ("docs/results/default-baseline.csv", "sweeps/maze-default.toml"),
    LEAN_STEPS: ("docs/results/maze-lean.csv", "sweeps/maze-lean.toml"),
}
NAMES = {"waypoint_net": "WT", "global_goal": "global goal", "manual_waypoints": "manual waypoints"}


def say(text=""):
    print(text, flush=True)


def bench(wt, threads, extra):
    """`wt bench train --json` with `threads`: its JSON, as a Popen to collect later."""
    cmd = [f"{wt}/wt", "bench", "train", "--steps", "6", "--warmup", "1", "--no-pytorch", "--json",
           "--set", f"runtime.threads={threads}", *extra]
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def collect(proc):
    out, err = proc.communicate()
    if proc.returncode != 0:
        sys.exit(f"main job: measuring the training speed failed:\n{err}")
    return json.loads(out)


def sweep_row(steps, variant):
    path, _ = SWEEPS[steps]
    if not os.path.exists(path):
        return None
    for r in csv.DictReader(open(path)):
        group = r["group"]
        if group.endswith(f"policy.conditioning={variant}") or group == NAMES[variant]:
            return r
    return None


def main():
    start, wt, extra = float(sys.argv[1]), sys.argv[2], sys.argv[3:]
    out = f"runs/main-{time.strftime('%Y%m%d-%H%M%S')}-{os.getpid()}"

    say("== measuring this machine (wt bench train, a few steps of the cpu preset)")
    alone = bench(wt, 2, extra)
    a = collect(alone)
    pair = [bench(wt, 1, extra), bench(wt, 1, extra)]
    side = [collect(p) for p in pair]
    m = a["machine"]
    say(f"machine                {m['cpu_model']} (family/model {m['cpu_family_model']}), {m['cpus']} CPUs")
    say(f"precision              {a['precision']['precision']}: {a['precision']['reason']}")
    pol2, wp2 = a["policy_steps_per_s_chosen"], a["waypoint_steps_per_s"]
    pol1 = min(s["policy_steps_per_s_chosen"] for s in side)
    wp1 = min(s["waypoint_steps_per_s"] for s in side)
    say(f"policy steps/s         {pol2:.2f} alone on 2 threads, {pol1:.2f} each of two side by side on 1 thread")
    say(f"waypoint steps/s       {wp2:.0f} alone, {wp1:.0f} side by side")

    def run_s(steps, pol, wp, waypoint=True):
        return steps / pol + (WAYPOINT_STEPS / wp if waypoint else 0.0) + EVAL_AND_STARTUP_S

    spent = time.time() - start
    left = BUDGET_S - spent
    plans = []
    for steps in (FULL_STEPS, LEAN_STEPS):
        # Both trained here: side by side (one thread each) or one after the other (two each).
        beside = max(run_s(steps, pol1, wp1), run_s(steps, pol1, wp1, waypoint=False))
        after = run_s(steps, pol2, wp2) + run_s(steps, pol2, wp2, waypoint=False)
        mode, est = ("side by side", beside) if beside < after else ("one after the other", after)
        plans.append((f"WT and the baseline, {steps} policy steps, {mode}", est, steps, mode))
    for steps in (FULL_STEPS, LEAN_STEPS):
        plans.append((f"WT alone, {steps} policy steps; the baseline from {SWEEPS[steps][1]}",
                      run_s(steps, pol2, wp2), steps, "alone"))
    order = plans
    say(f"\n== choosing what fits: {spent:.0f} s spent so far (set-up, build, data), {left:.0f} s of the {BUDGET_S:.0f} s left")
    chosen = None
    for name, est, steps, mode in order:
        fits = est * MARGIN <= left
        say(f"{'fits' if fits else 'too long':<9} about {est:4.0f} s  {name}")
        if fits and chosen is None:
            chosen = (name, est, steps, mode)
    if chosen is None:
        chosen = order[-1]
        say(f"nothing fits in the time left: running the leanest plan, expected to take about {chosen[1]:.0f} s")
    name, est, steps, mode = chosen
    say(f"chosen: {name}\n")

    base = [f"{wt}/wt", "run", "--quiet", "--set", f"train.steps={steps}", *extra]
    runs = {"wt": base + ["--out", f"{out}/wt"]}
    if mode != "alone":
        runs["global-goal"] = base + ["--out", f"{out}/global-goal", "--set", "policy.conditioning=global_goal"]
    if mode == "side by side":
        # Each run's output to its own log, printed after, so that the two do not interleave.
        os.makedirs(out, exist_ok=True)
        logs = {k: open(f"{out}/{k}.log", "w") for k in runs}
        procs = {k: subprocess.Popen(v + ["--set", "runtime.threads=1"], stdout=logs[k], stderr=subprocess.STDOUT)
                 for k, v in runs.items()}
        codes = {k: p.wait() for k, p in procs.items()}
        for k in runs:
            logs[k].close()
            say(f"-- {k}\n{open(f'{out}/{k}.log').read()}")
    else:
        codes = {}
        for k, v in runs.items():
            codes[k] = subprocess.call(v)
            if codes[k] != 0:
                break
    if any(c != 0 for c in codes.values()):
        sys.exit(max(codes.values()))

    summaries = {k: json.load(open(f"{out}/{k}/eval/summary.json")) for k in runs}
    say("\n== the waypoint effect at the evaluation goal, (1,1) to (7,9) of the large maze")
    say(f"machine: {m['cpu_model']} ({m['cpus']} CPUs), precision {a['precision']['precision']}, {steps} policy steps")
    for key, label in (("wt", "WT"), ("global-goal", "global goal (baseline)")):
        if key in summaries:
            s = summaries[key]
            say(f"{label + ' (this run)':<36} success {100 * s['success_rate']:.0f}% of {s['episodes']} episodes")
    csv_path, spec = SWEEPS[steps]
    for variant, label in (("global_goal", "global goal (baseline)"), ("waypoint_net", "WT")):
        r = sweep_row(steps, variant)
        if r is not None:
            say(f"{label + ' in the sweep':<36} success {float(r['success_mean_pct']):.0f} ± "
                f"{float(r['success_std_pct']):.0f}% over {r['n_seeds']} seeds, 50 episodes each (mean ± std over seeds)")
    say(f"{'':36} the sweep of the same budget: {csv_path}, from wt sweep run {spec}")
    if mode == "alone":
        say(f"{'':36} (the baseline was not trained here: it did not fit in {BUDGET_S:.0f} s on this machine)")
    say(f"main job: {time.time() - start:.0f} s in all (estimated {spent + est:.0f} s)")


if __name__ == "__main__":
    main()
