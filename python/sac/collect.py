"""D4RL's locomotion datasets (Fu et al. 2020, section 5 and appendix C) from one SAC run of
python/sac/train_sac.py:

  collect.py --run DIR --out-dir DIR [--kinds expert,medium,medium-replay,medium-expert]
             [--size N] [--seed S] [--envs E] [--medium-step STEP]

writes `<out-dir>/<env>-<kind>.hdf5` for each kind (D4RL's names without their `-v2`):

- `expert`: rollouts of the run's final policy (`actor.pt`);
- `medium`: rollouts of the medium snapshot (`medium_snapshot`), or the one at `--medium-step`;
- `medium-replay`: the run's replay buffer (`replay.pkl`) up to that snapshot's step, in the
  order it was collected (where a resume cut an episode short, its last row is a timeout);
- `medium-expert`: the `medium` file's rows followed by the `expert` file's, `--size` each (D4RL's
  concatenates its 1M medium and 1M expert rows); each policy is rolled out once.
Rollouts sample the policy (tanh-squashed Gaussian), as D4RL's were; `infos/action_log_probs`
keeps each action's log-probability, `infos/qpos` and `infos/qvel` the state before it.
`terminals` marks the env's termination, `timeouts` its 1000-step limit; the file ends with the
unfinished start of one more episode, as D4RL's do. E envs step together, the actor's forward
pass batched over them; the same seed gives the same file.
"""

import argparse
import csv
import json
import os
import pickle
import sys
import time

import numpy as np
import torch

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
import d4rl_write  # noqa: E402
from experts import LOCOMOTION, load_actor, make_env  # noqa: E402
from wt_tasks import TASKS  # noqa: E402

KINDS = ("expert", "medium", "medium-replay", "medium-expert")
COLUMNS = ("observations", "next_observations", "actions", "rewards", "terminals", "timeouts",
           "infos/action_log_probs", "infos/qpos", "infos/qvel")


class MediumUndecided(Exception):
    """The run has no snapshot at a third of D4RL's expert return yet."""


def medium_snapshot(run, env_name, step):
    """(step, path) of the medium policy's snapshot: `step` if given, else, of the snapshots up to
    the first whose deterministic return (`snapshots.csv`) reaches a third of D4RL's expert return
    (its reference score, normalised 100), the one nearest that third. D4RL trained its medium
    policies until they reached about a third of its experts'. Taking D4RL's expert rather than the
    run's own final one (within 10% of it for a run ended by `--expert-score 90`) settles the
    medium snapshot, and so medium-replay, as soon as the run crosses the third, while it goes on
    training."""
    with open(os.path.join(run, "snapshots.csv")) as f:
        rows = [(int(r["step"]), float(r["return"])) for r in csv.DictReader(f)]
    if step is None:
        third = TASKS[env_name]["ref_max"] / 3.0
        crossed = next((i for i, (_, ret) in enumerate(rows) if ret >= third), None)
        if crossed is None:
            best = max(rows, key=lambda r: r[1], default=(0, float("nan")))
            raise MediumUndecided(
                f"{run}/snapshots.csv: no snapshot has reached a third of D4RL's expert return for {env_name} "
                f"({third:.0f}) yet (the best: {best[1]:.0f}, at step {best[0]}); the medium snapshot is chosen "
                "once one has, or named with --medium-step")
        step = min(rows[:crossed + 1], key=lambda r: abs(r[1] - third))[0]
    path = os.path.join(run, "snapshots", f"step-{step:07d}.pt")
    if not os.path.exists(path):
        sys.exit(f"--medium-step {step}: no snapshot {path}")
    return step, path


def rollouts(env_name, actor_path, size, envs, seed):
    """`size` rows of the actor's sampled rollouts in `envs` envs stepped together: whole
    episodes in the order they end, then the unfinished start of the next one."""
    actor = load_actor(actor_path)
    generator = torch.Generator().manual_seed(seed)
    batch = [make_env(env_name) for _ in range(envs)]
    obs = np.stack([e.reset(seed=seed * 1000 + i)[0] for i, e in enumerate(batch)])
    open_rows = [{k: [] for k in COLUMNS} for _ in batch]
    out = {k: [] for k in COLUMNS}
    episodes, resets = 0, envs
    while len(out["rewards"]) < size:
        with torch.no_grad():
            actions, logps = actor.sample(torch.as_tensor(obs, dtype=torch.float32), generator)
        for i, env in enumerate(batch):
            data = env.unwrapped.data
            row = open_rows[i]
            row["infos/qpos"].append(data.qpos.copy())
            row["infos/qvel"].append(data.qvel.copy())
            nobs, r, term, trunc, _ = env.step(actions[i].numpy().astype(np.float64))
            for k, v in (("observations", obs[i].copy()), ("next_observations", nobs), ("actions", actions[i].numpy()),
                         ("rewards", r), ("terminals", term), ("timeouts", trunc and not term),
                         ("infos/action_log_probs", float(logps[i]))):
                row[k].append(v)
            if term or trunc:
                for k in COLUMNS:
                    out[k].extend(row[k])
                    row[k].clear()
                episodes += 1
                nobs, _ = env.reset(seed=seed * 1000 + resets)
                resets += 1
            obs[i] = nobs
    # The unfinished tail: the start of the next episode of the env closest to ending one.
    tail = max(open_rows, key=lambda row: len(row["rewards"]))
    for k in COLUMNS:
        out[k].extend(tail[k])
    return {k: v[:size] for k, v in out.items()}, episodes


def replay_prefix(run, state, step):
    """The replay buffer's first `step` transitions of the run whose `state.json` is `state` (SB3
    stores `dones` for termination or truncation and `timeouts` for truncation). Refused for a run
    whose buffer was refilled (`train_sac.py --refill`): its first transitions are then the
    refill's, not the run's."""
    refilled = state.get("refilled")
    if refilled:
        sys.exit(f"{run}/state.json: the buffer was refilled at step {refilled[0]['step']}, so its first "
                 "transitions are not the run's; medium-replay comes from the buffer before that (shipped as "
                 "data/<env>-medium-replay.hdf5 while the run held it)")
    with open(os.path.join(run, "replay.pkl"), "rb") as f:
        buf = pickle.load(f)
    n = min(step, buf.size())
    if n < step:
        sys.exit(f"{run}/replay.pkl holds {buf.size()} transitions, fewer than the medium step {step}")
    dones, timeouts = buf.dones[:n, 0].astype(bool), buf.timeouts[:n, 0].astype(bool)
    obs, nxt = buf.observations[:n, 0], buf.next_observations[:n, 0]
    # A resume of train_sac.py starts a new episode where the buffer's last one is unfinished:
    # a row whose next observation is not the next row's ends its episode there, truncated.
    cut = np.zeros(n, bool)
    cut[:-1] = ~dones[:-1] & np.any(nxt[:-1] != obs[1:], axis=1)
    dones, timeouts = dones | cut, timeouts | cut
    return {
        "observations": obs, "next_observations": nxt, "actions": buf.actions[:n, 0],
        "rewards": buf.rewards[:n, 0], "terminals": dones & ~timeouts, "timeouts": timeouts,
    }


def dataset_provenance(state, kind, seed, medium_step):
    """The `wt_generator` attribute of a dataset of the run whose `state.json` is `state`."""
    return {"generator": "python/sac/collect.py", "recipe": "d4rl", "env": LOCOMOTION[state["env"]],
            "kind": kind, "seed": seed, "sac_run": state, "medium_step": medium_step}


def run_state(run, locomotion=True):
    """The run's `state.json`, checked to be a run of train_sac.py (and a locomotion one)."""
    state_path = os.path.join(run, "state.json")
    if not os.path.exists(state_path):
        sys.exit(f"--run {run}: not a run of python/sac/train_sac.py (no state.json)")
    state = json.load(open(state_path))
    if locomotion and state["env"] not in LOCOMOTION:
        sys.exit(f"{state_path}: a run of {state['env']}; D4RL's locomotion recipe is for {', '.join(LOCOMOTION)}")
    return state


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--run", required=True, help="a run directory of python/sac/train_sac.py")
    p.add_argument("--out-dir", required=True)
    p.add_argument("--kinds", default=",".join(KINDS), help="comma-separated, of: " + ", ".join(KINDS))
    p.add_argument("--size", type=int, default=1_000_000, help="rows of rollouts per policy")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--envs", type=int, default=8)
    p.add_argument("--medium-step", type=int)
    a = p.parse_args()
    kinds = a.kinds.split(",")
    unknown = [k for k in kinds if k not in KINDS]
    if unknown:
        sys.exit(f"--kinds: unknown {', '.join(unknown)}; expected some of {', '.join(KINDS)}")
    torch.set_num_threads(1)
    state = run_state(a.run)
    env_name = state["env"]
    if "medium-replay" in kinds and not os.path.exists(os.path.join(a.run, "replay.pkl")):
        sys.exit(f"--kinds medium-replay: {a.run} has no replay.pkl (a shipped run keeps its policies, not its "
                 "buffer: its medium-replay file ships beside it, data/<env>-medium-replay.hdf5)")
    step, medium = None, None
    try:
        step, medium = medium_snapshot(a.run, env_name, a.medium_step)
    except MediumUndecided as undecided:
        # The expert alone needs no medium snapshot.
        if kinds != ["expert"]:
            sys.exit(str(undecided))
    policies = {"expert": os.path.join(a.run, "actor.pt"), "medium": medium}
    needs = {"expert": ["expert"], "medium": ["medium"], "medium-replay": [], "medium-expert": ["medium", "expert"]}
    rolled = {}
    for name in sorted({n for k in kinds for n in needs[k]}):
        if not os.path.exists(policies[name]):
            sys.exit(f"{policies[name]}: missing (train_sac.py writes actor.pt when the run reaches its steps)")
        t0 = time.time()
        cols, episodes = rollouts(env_name, policies[name], a.size, a.envs, a.seed)
        rolled[name] = ({k: np.asarray(v) for k, v in cols.items()}, a.size / (time.time() - t0))
        print(json.dumps({"policy": name, "rows": a.size, "episodes": episodes, "env_steps_per_s": rolled[name][1]}), flush=True)
    os.makedirs(a.out_dir, exist_ok=True)
    for kind in kinds:
        provenance = dataset_provenance(state, kind, a.seed, step)
        if kind == "medium-replay":
            cols = replay_prefix(a.run, state, step)
        else:
            cols = {k: np.concatenate([rolled[n][0][k] for n in needs[kind]]) for k in COLUMNS}
            provenance.update(policies=[os.path.relpath(policies[n], a.run) for n in needs[kind]],
                              size=a.size, envs=a.envs,
                              env_steps_per_s=min(rolled[n][1] for n in needs[kind]))
        out = os.path.join(a.out_dir, f"{env_name}-{kind}.hdf5")
        d4rl_write.write(out, cols, {"wt_task": env_name, "wt_generator": provenance})
        print(json.dumps({"out": out, "kind": kind, "rows": len(cols["rewards"]), "medium_step": step}), flush=True)


if __name__ == "__main__":
    main()
