"""Kitchen: the goal waypoint network's error 30 steps ahead on the dataset's complete demos, under
three goals:
- `hindsight`: the demo's last state (what training conditions on);
- `evaluation`: the farm's kitchen goal, the demo's first state with the four tasks' entries at
  their goal values (the reference's: the reset state so edited), whose robot part is the reset
  posture, where no demo ends;
- `evaluation, robot part from the demo's end`: the same with the robot's 9 joint positions of the
  demo's last state, to tell whether the robot part is what the network has never seen.

usage: kitchen_goal.py CHECKPOINT [--data data/kitchen-partial.hdf5] [--horizon 30]
Prints one JSON line per goal: the RMSE over all 60 entries, the robot's 9, the objects' 21, and
the four tasks' entries. One thread, no randomness: the numbers repeat exactly. A checkpoint
trained with `policy.goal_robot = "zero"` gets each goal with its robot part zeroed, as in
training, so its three goals differ only in the objects' entries.
"""

import argparse
import json
import os
import sys

import h5py
import numpy as np
import torch

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
from gymnasium_robotics.envs.franka_kitchen.kitchen_env import OBS_ELEMENT_INDICES  # noqa: E402
from kitchen_gen import ROBOT_JOINTS, TASKS, complete_demos, evaluation_goal  # noqa: E402
from wt_torch import load_checkpoint, zeroed_goal_entries  # noqa: E402


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("checkpoint")
    p.add_argument("--data", default=os.path.join(os.path.dirname(__file__), "..", "..", "data", "kitchen-partial.hdf5"))
    p.add_argument("--horizon", type=int, default=30)
    a = p.parse_args()
    torch.set_num_threads(1)
    side, _, waypoint = load_checkpoint(a.checkpoint)
    if waypoint is None:
        sys.exit(f"{a.checkpoint}: no waypoint network (a global-goal run?)")
    with h5py.File(a.data, "r") as f:
        obs, term, done = f["observations"][:], f["terminals"][:], f["infos/tasks_done"][:]
    errors = {"hindsight": [], "evaluation": [], "evaluation, robot part from the demo's end": []}
    # Only demos that did all four: their end is the evaluation's goal.
    for s, e in complete_demos(term, done):
        t = np.arange(s, e + 1)
        label = obs[np.minimum(t + a.horizon, e)]
        evaluation = evaluation_goal(obs[s])
        robot_from_end = evaluation.copy()
        robot_from_end[:ROBOT_JOINTS] = obs[e, :ROBOT_JOINTS]
        for name, goal in zip(errors, (obs[e], evaluation, robot_from_end)):
            goals = np.repeat(goal[None], len(t), 0).astype(np.float32)
            goals[:, zeroed_goal_entries(side)] = 0.0
            with torch.no_grad():
                predicted = waypoint(torch.from_numpy(obs[t].astype(np.float32)), torch.from_numpy(goals)).numpy()
            errors[name].append(predicted - label)
    if not errors["hindsight"]:
        sys.exit(f"{a.data}: no demo did all four tasks")
    rmse = lambda e: float(np.sqrt(np.mean(e ** 2)))  # noqa: E731
    for name, parts in errors.items():
        e = np.concatenate(parts)
        print(json.dumps({"goal": name, "demos": len(parts), "rmse": rmse(e), "robot": rmse(e[:, :ROBOT_JOINTS]),
                          "objects": rmse(e[:, ROBOT_JOINTS:30]),
                          "tasks": {t: rmse(e[:, OBS_ELEMENT_INDICES[t]]) for t in TASKS}}))


if __name__ == "__main__":
    main()
