"""EnvPool (C++ environments stepped in its own threads) with one batched PyTorch forward per
step: the strongest Python-side peer of the eval farm. The policy and its contexts are
vector_eval.py's (left-padded k-step contexts, cached waypoints, the last block and the head on
the newest token only).

usage:
  envpool_eval.py run CHECKPOINT ENVS BATCH STEPS THREADS [--return-target SCORE]
      BATCH == ENVS: synchronous (every env stepped each call); BATCH < ENVS: asynchronous
      (`recv` returns the first BATCH envs done stepping, `send` steps them again). THREADS is
      torch's; EnvPool gets as many worker threads.
      Prints JSON {"envs", "batch", "steps", "steps_per_s"}.
  envpool_eval.py check TASK [STEPS]
      Steps EnvPool's TASK (hopper, walker2d, halfcheetah: its -v4) and Gymnasium's from the same
      state with the same actions, and prints JSON of how far their observations, rewards and
      terminations drift apart (EnvPool bundles its own MuJoCo).

EnvPool resets an env on the step after its episode ended (its first observation comes back
with `elapsed_step == 0`, the action ignored); those steps are counted as steps, as Gymnasium's
autoreset steps are in vector_eval.py."""
import argparse
import json
import time

import envpool
import gymnasium as gym
import numpy as np
import torch

from wt_tasks import TASKS, make_env
from wt_torch import Contexts, load_checkpoint, reward_omega

ENVPOOL_IDS = {"hopper": "Hopper-v4", "walker2d": "Walker2d-v4", "halfcheetah": "HalfCheetah-v4"}


def run(a):
    torch.set_num_threads(a.threads)
    side, policy, waypoint = load_checkpoint(a.checkpoint)
    task, slots, d = side["task"], side["slots"], side["policy"]
    if task["name"] not in ENVPOOL_IDS:
        raise SystemExit(f"{task['name']}: EnvPool has no such task (it has {', '.join(ENVPOOL_IDS)})")
    n, m = a.envs, a.batch
    if not 0 < m <= n:
        raise SystemExit(f"BATCH must be between 1 and ENVS ({n}), got {m}")
    env = envpool.make_gymnasium(
        ENVPOOL_IDS[task["name"]], num_envs=n, batch_size=m, num_threads=a.threads, seed=0,
        max_episode_steps=TASKS[task["name"]]["max_episode_steps"],
    )
    contexts = Contexts(policy, waypoint, d, n)
    c = side["reward_scale"]["crtg_divisor"]
    omega0 = np.asarray(reward_omega(side, a.return_target), np.float32)
    omega = np.tile(omega0, (n, 1))
    env.async_reset()
    t0, steps = time.perf_counter(), 0
    while steps < a.steps:
        obs, r, term, trunc, info = env.recv()
        ids = info["env_id"]
        fresh = info["elapsed_step"] == 0
        # The reward of the step that ended here moves the CRTG of the contexts that go on.
        if slots["variant"] != "constant_artg":
            omega[ids, -1] -= np.where(fresh, 0.0, r).astype(np.float32) / c
        contexts.restart(ids[fresh])
        omega[ids[fresh]] = omega0
        mean = contexts.act(ids, obs, omega[ids])
        env.send(np.clip(mean, -1.0, 1.0), ids)
        steps += len(ids)
    wall = time.perf_counter() - t0
    print(json.dumps({"envs": n, "batch": m, "steps": steps, "steps_per_s": steps / wall}))


def check(a):
    pool = envpool.make_gymnasium(ENVPOOL_IDS[a.task], num_envs=1, seed=0)
    ours = make_env(a.task).unwrapped
    obs_pool, _ = pool.reset()
    ours.reset(seed=0)
    nq = ours.model.nq
    # Their observations leave out the x position, which nothing but the reward's difference
    # reads: the same state up to a translation.
    ours.set_state(np.concatenate([[0.0], obs_pool[0][: nq - 1]]), obs_pool[0][nq - 1 :])
    rng = np.random.default_rng(0)
    worst = {"obs": 0.0, "reward": 0.0}
    first_past = {"1e-6": None, "1e-3": None}
    agree, steps = True, 0
    for t in range(a.steps):
        # Small actions keep Hopper and Walker2d up for a few hundred steps.
        action = rng.uniform(-0.1, 0.1, ours.action_space.shape).astype(np.float32)
        obs_p, r_p, term_p, _, _ = pool.step(action[None])
        obs_o, r_o, term_o, _, _ = ours.step(action)
        gap = float(np.abs(obs_p[0] - obs_o).max())
        worst["obs"] = max(worst["obs"], gap)
        worst["reward"] = max(worst["reward"], abs(float(r_p[0]) - float(r_o)))
        for tol in first_past:
            if first_past[tol] is None and gap > float(tol):
                first_past[tol] = t
        agree &= bool(term_p[0]) == bool(term_o)
        steps = t + 1
        if term_p[0] or term_o:
            break
    print(json.dumps({
        "task": a.task, "envpool": ENVPOOL_IDS[a.task], "gymnasium": TASKS[a.task]["env_id"],
        "steps": steps, "max_obs_gap": worst["obs"], "max_reward_gap": worst["reward"],
        "first_step_obs_gap_over": first_past, "terminations_agree": agree,
        "obs_dim": [int(obs_pool.shape[1]), int(ours.observation_space.shape[0])],
    }))


def main():
    ap = argparse.ArgumentParser()
    sub = ap.add_subparsers(dest="command", required=True)
    r = sub.add_parser("run")
    r.add_argument("checkpoint")
    r.add_argument("envs", type=int)
    r.add_argument("batch", type=int)
    r.add_argument("steps", type=int)
    r.add_argument("threads", type=int)
    r.add_argument("--return-target", type=float, default=95.0)
    c = sub.add_parser("check")
    c.add_argument("task", choices=sorted(ENVPOOL_IDS))
    c.add_argument("steps", type=int, nargs="?", default=300)
    a = ap.parse_args()
    run(a) if a.command == "run" else check(a)


if __name__ == "__main__":
    main()
