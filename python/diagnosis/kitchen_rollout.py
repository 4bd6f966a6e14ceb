"""Kitchen: a WT (or global-goal) checkpoint rolled out in `FrankaKitchen-v1` as the farm rolls it
out (the farm's 60-wide state and goal, its context bookkeeping, `wt_torch.Contexts`), under a
goal whose robot part is chosen:
- `reset`: the farm's goal, the reset state with the four tasks' entries at their goal values
  (the reference's), its robot part the reset posture;
- `demo-end`: the same, its robot part the mean robot posture at the end of the dataset's demos
  that did all four tasks (where a goal's robot part is in training).
The waypoint network and the policy are the checkpoint's, unchanged: the goal alone changes (a
checkpoint trained with `policy.goal_robot = "zero"` zeroes the robot part of either, as the farm
does).

usage: kitchen_rollout.py CHECKPOINT --goal reset|demo-end [--goal-tasks T,...] [--episodes 20]
       [--steps 400] [--data data/kitchen-partial.hdf5] [--seed 1000]
`--goal-tasks` sets only these tasks' entries in the goal (default: all four, the farm's); the
episode still scores all four.
Prints JSON: the score (tasks done of four, x 25) mean and per-task done share. One thread; the
same seeds as the farm's (seed + episode), so the numbers repeat.
"""

import argparse
import json
import os
import sys
import time

import gymnasium as gym
import gymnasium_robotics
import h5py
import numpy as np
import torch

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
from kitchen_gen import ROBOT_JOINTS, TASKS, complete_demos, d4rl_states, evaluation_goal  # noqa: E402
from wt_torch import Contexts, load_checkpoint, zeroed_goal_entries  # noqa: E402


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("checkpoint")
    p.add_argument("--goal", required=True, choices=("reset", "demo-end"))
    p.add_argument("--goal-tasks", default=",".join(TASKS),
                   help="the tasks whose entries the goal sets (comma-separated; the others keep the reset state's)")
    p.add_argument("--episodes", type=int, default=20)
    p.add_argument("--steps", type=int, default=400)
    p.add_argument("--seed", type=int, default=1000)
    p.add_argument("--data", default=os.path.join(os.path.dirname(__file__), "..", "..", "data", "kitchen-partial.hdf5"))
    a = p.parse_args()
    goal_tasks = [t for t in a.goal_tasks.split(",") if t]
    if not goal_tasks or any(t not in TASKS for t in goal_tasks):
        sys.exit(f"--goal-tasks {a.goal_tasks!r}: a comma-separated list of {', '.join(TASKS)}")
    torch.set_num_threads(1)
    gym.register_envs(gymnasium_robotics)
    side, policy, waypoint = load_checkpoint(a.checkpoint)
    dims = dict(side["policy"], waypoint_dim=side["slots"]["waypoint_dim"])
    robot_end = None
    if a.goal == "demo-end":
        with h5py.File(a.data, "r") as f:
            obs, term, done = f["observations"][:], f["terminals"][:], f["infos/tasks_done"][:]
        ends = [e for _, e in complete_demos(term, done)]
        if not ends:
            sys.exit(f"{a.data}: no demo did all four tasks")
        robot_end = obs[ends, :ROBOT_JOINTS].mean(0)
    env = gym.make("FrankaKitchen-v1", tasks_to_complete=list(TASKS), max_episode_steps=a.steps,
                   disable_env_checker=True)
    ctx = Contexts(policy, waypoint, dims, 1, zeroed_goal_entries(side))
    scores, per_task, t0, steps = [], {t: 0 for t in TASKS}, time.time(), 0
    for ep in range(a.episodes):
        o, _ = env.reset(seed=a.seed + ep)
        state = d4rl_states(o["observation"]).astype(np.float32)
        omega = evaluation_goal(state, goal_tasks)
        if robot_end is not None:
            omega[:, :ROBOT_JOINTS] = robot_end
        ctx.restart(slice(None))
        done, finished = False, []
        while not done:
            action = ctx.act(slice(None), state, omega)[0]
            o, _, term, trunc, info = env.step(np.clip(action, -1.0, 1.0))
            steps += 1
            finished = info["episode_task_completions"]
            state = d4rl_states(o["observation"]).astype(np.float32)
            done = term or trunc
        scores.append(25.0 * len(finished))
        for t in finished:
            per_task[t] += 1
    print(json.dumps({"goal": a.goal, "episodes": a.episodes, "score_mean": float(np.mean(scores)),
                      "score_std": float(np.std(scores)), "task_done_share": {t: n / a.episodes for t, n in per_task.items()},
                      "steps_per_s": steps / (time.time() - t0)}))


if __name__ == "__main__":
    main()
