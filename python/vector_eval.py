"""Gymnasium's vector env with one batched PyTorch forward per step (the strongest plain-Python
baseline for the eval farm): SyncVectorEnv of N Hopper-style envs, left-padded k-step contexts
with the padding masked out, waypoints computed once per state (cached).

usage: vector_eval.py CHECKPOINT ENVS STEPS THREADS [--return-target SCORE] [--full-forward]

By default the policy runs as wt's server runs it (`last_only`: the last block and the head on
the newest token only, exact); `--full-forward` runs the reference's whole-sequence forward.
Prints JSON {"envs", "steps", "steps_per_s"}. Reward (locomotion) checkpoints only."""
import argparse
import json
import time

import gymnasium as gym
import numpy as np
import torch

from wt_tasks import make_env
from wt_torch import load_checkpoint, reward_omega


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("checkpoint")
    ap.add_argument("envs", type=int)
    ap.add_argument("steps", type=int)
    ap.add_argument("threads", type=int)
    ap.add_argument("--return-target", type=float, default=95.0)
    ap.add_argument("--full-forward", action="store_true")
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    side, policy, waypoint = load_checkpoint(a.checkpoint)
    task, slots, d = side["task"], side["slots"], side["policy"]
    k, n = d["context"], a.envs
    # SAME_STEP: a finished env returns its reset observation in the same step, so a context
    # restarted at `done` begins with the new episode's first state.
    env = gym.vector.SyncVectorEnv([lambda: make_env(task["name"]) for _ in range(n)], autoreset_mode=gym.vector.AutoresetMode.SAME_STEP)
    c = side["reward_scale"]["crtg_divisor"]
    omega0 = reward_omega(side, a.return_target)
    states = np.zeros((n, k, d["obs_dim"]), np.float32)
    phis = np.zeros((n, k, d["waypoint_dim"]), np.float32)
    lengths = np.zeros(n, np.int64)
    omega = np.tile(np.asarray(omega0, np.float32), (n, 1))
    obs, _ = env.reset(seed=0)
    t0, steps = time.perf_counter(), 0
    fresh = np.zeros(n, bool)
    while steps < a.steps:
        lengths[fresh] = 0
        states[fresh] = 0
        phis[fresh] = 0
        omega[fresh] = omega0
        # shift each context left by one and append the new state (left-padded layout)
        states = np.roll(states, -1, axis=1)
        phis = np.roll(phis, -1, axis=1)
        states[:, -1] = obs
        lengths = np.minimum(lengths + 1, k)
        with torch.no_grad():
            s_new, g = torch.from_numpy(states[:, -1]), torch.from_numpy(omega)
            if waypoint is not None:
                phis[:, -1] = waypoint(s_new, g).numpy()
            g_ctx = torch.from_numpy(omega)[:, None].expand(n, k, -1)
            act = torch.zeros(n, k, d["act_dim"])
            ctx = (torch.from_numpy(states), g_ctx, torch.from_numpy(phis), act)
            if a.full_forward:
                mean = policy(*ctx, lengths=torch.from_numpy(lengths))[:, -1]
            else:
                mean = policy(*ctx, lengths=torch.from_numpy(lengths), last_only=True)
        obs, r, term, trunc, _ = env.step(np.clip(mean.numpy(), -1.0, 1.0))
        steps += n
        if slots["variant"] != "constant_artg":
            omega[:, -1] -= r.astype(np.float32) / c
        fresh = term | trunc  # obs is already the next episode's first state there
    wall = time.perf_counter() - t0
    print(json.dumps({"envs": n, "steps": steps, "steps_per_s": steps / wall, "forward": "full" if a.full_forward else "last_only"}))


if __name__ == "__main__":
    main()
