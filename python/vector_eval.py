"""Gymnasium's vector env with one batched PyTorch forward per step (the strongest plain-Python
baseline for the eval farm): SyncVectorEnv of N envs of the checkpoint's task, left-padded k-step
contexts with the padding masked out, waypoints computed once per state (cached).

usage: vector_eval.py CHECKPOINT ENVS STEPS THREADS [--return-target SCORE] [--full-forward]

By default the policy runs as wt's server runs it (`last_only`: the last block and the head on
the newest token only, exact); `--full-forward` runs the reference's whole-sequence forward.
Prints JSON {"envs", "steps", "steps_per_s"}. Reward (locomotion), PointMaze and AntMaze (Minari
data, Gymnasium's frame) checkpoints; maze episodes start and end at the task's evaluation cells,
as the farm's do."""
import argparse
import json
import time

import gymnasium as gym
import gymnasium_robotics
import numpy as np
import torch

from wt_tasks import TASKS, make_env
from wt_torch import Contexts, load_checkpoint, reward_omega, zeroed_goal_entries


class EvalCells(gym.Wrapper):
    """Maze resets at the task's evaluation cells (the vector env's autoreset passes no
    options of its own)."""

    def __init__(self, env, maze):
        super().__init__(env)
        self.cells = {"reset_cell": maze["start_cell"], "goal_cell": maze["goal_cell"]}

    def reset(self, *, seed=None, options=None):
        return self.env.reset(seed=seed, options=self.cells)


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
    gym.register_envs(gymnasium_robotics)
    side, policy, waypoint = load_checkpoint(a.checkpoint)
    task, slots, d = side["task"], side["slots"], side["policy"]
    n = a.envs
    spec = TASKS[task["name"]]
    goal_task = slots["goal_dim"] is not None
    ant = spec["family"] == "ant_maze"
    if goal_task and not (spec["family"] == "point_maze" or ant and side["dataset"].get("format") == "minari"):
        raise SystemExit(f"{task['name']}: this script runs PointMaze, AntMaze in Gymnasium's frame (Minari data) and locomotion")
    make = (lambda: EvalCells(make_env(task["name"]), spec["maze"])) if goal_task else (lambda: make_env(task["name"]))
    # SAME_STEP: a finished env returns its reset observation in the same step, so a context
    # restarted at `done` begins with the new episode's first state.
    env = gym.vector.SyncVectorEnv([make for _ in range(n)], autoreset_mode=gym.vector.AutoresetMode.SAME_STEP)
    contexts = Contexts(policy, waypoint, d, n, zeroed_goal_entries(side))
    obs, _ = env.reset(seed=0)
    if goal_task:
        # The goal is the env's own, fixed for the episode; the state is the observation.
        # AntMaze's state is D4RL's layout, achieved_goal (xy) ++ observation, as the farm's.
        state = (lambda o: np.concatenate([o["achieved_goal"], o["observation"]], axis=1)) if ant else (lambda o: o["observation"])
        split = lambda o: (state(o), o["desired_goal"].astype(np.float32))
        obs, omega = split(obs)
    else:
        c = side["reward_scale"]["crtg_divisor"]
        omega0 = reward_omega(side, a.return_target)
        omega = np.tile(np.asarray(omega0, np.float32), (n, 1))
    t0, steps = time.perf_counter(), 0
    fresh = np.zeros(n, bool)
    while steps < a.steps:
        contexts.restart(fresh)
        if not goal_task:
            omega[fresh] = omega0
        mean = contexts.act(slice(None), obs, omega, full_forward=a.full_forward)
        obs, r, term, trunc, _ = env.step(np.clip(mean, -1.0, 1.0))
        steps += n
        if goal_task:
            obs, omega = split(obs)
        elif slots["variant"] != "constant_artg":
            omega[:, -1] -= r.astype(np.float32) / c
        fresh = term | trunc  # obs is already the next episode's first state there
    wall = time.perf_counter() - t0
    print(json.dumps({"envs": n, "steps": steps, "steps_per_s": steps / wall, "forward": "full" if a.full_forward else "last_only"}))


if __name__ == "__main__":
    main()
