"""Evaluation in the authors' style, in PyTorch, for goal (PointMaze) and reward (Hopper,
Walker2d, HalfCheetah) checkpoints: one env at a time, batch-1 forward over the whole context
(unpadded, growing to k), the waypoint network recomputed for every context state each step,
action = Gaussian mean of the last position, clipped to the action space by us (the env would).

usage: reference_eval.py CHECKPOINT EPISODES SEED [THREADS] [--return-target SCORE] [--trace STEPS FILE]
Prints JSON: episodes, success_rate, score_mean/std (normalised), steps_per_s. --trace writes, for
each episode, its seed and the first STEPS states and actions (the Gaussian mean, before clipping)
as one JSON line to FILE: the farm's `farm.trace_steps` records the same, for step-by-step checks."""
import argparse
import json
import time

import gymnasium as gym
import gymnasium_robotics
import numpy as np
import torch

from wt_tasks import TASKS, make_env, normalised_score
from wt_torch import load_checkpoint, reward_omega


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("checkpoint")
    ap.add_argument("episodes", type=int)
    ap.add_argument("seed", type=int)
    ap.add_argument("threads", type=int, nargs="?", default=1)
    ap.add_argument("--return-target", type=float, default=100.0, help="target return as a D4RL normalised score (reward tasks)")
    ap.add_argument("--reset-cell", type=int, nargs=2, help="PointMaze start cell (default: the task's evaluation cell)")
    ap.add_argument("--goal-cell", type=int, nargs=2, help="PointMaze goal cell (default: the task's evaluation cell)")
    ap.add_argument("--trace", nargs=2, metavar=("STEPS", "FILE"), help="record each episode's first STEPS states and actions in FILE")
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    gym.register_envs(gymnasium_robotics)
    side, policy, waypoint = load_checkpoint(a.checkpoint)
    task, slots, k = side["task"], side["slots"], side["policy"]["context"]
    goal_task = slots["goal_dim"] is not None
    spec = TASKS[task["name"]]
    if goal_task:
        if spec["family"] != "point_maze":
            raise SystemExit(f"{task['name']}: this script evaluates PointMaze and locomotion only")
        reset_cell = a.reset_cell or spec["maze"]["start_cell"]
        goal_cell = a.goal_cell or spec["maze"]["goal_cell"]
    env = make_env(task["name"])
    low, high = env.action_space.low, env.action_space.high
    trace_steps, trace_file = (int(a.trace[0]), open(a.trace[1], "w")) if a.trace else (0, None)
    scores, successes, steps, t0 = [], [], 0, time.perf_counter()
    for ep in range(a.episodes):
        if goal_task:
            obs, _ = env.reset(seed=a.seed + ep, options={"reset_cell": reset_cell, "goal_cell": goal_cell})
            state, omega = obs["observation"], obs["desired_goal"]
        else:
            state, _ = env.reset(seed=a.seed + ep)
            omega = reward_omega(side, a.return_target)
        states, total, success, done, trace = [], 0.0, False, False, []
        while not done:
            states = (states + [np.asarray(state, dtype=np.float32)])[-k:]
            s = torch.tensor(np.stack(states))[None]
            g = torch.tensor(np.asarray(omega, dtype=np.float32)).expand(1, s.shape[1], -1)
            with torch.no_grad():
                if waypoint is not None:
                    phi = waypoint(s, g)
                elif slots["variant"] == "manual_waypoints":
                    raise SystemExit("manual waypoints: not in this script")
                else:
                    phi = torch.zeros(1, s.shape[1], 0)
                act = torch.zeros(1, s.shape[1], side["policy"]["act_dim"])
                mean = policy(s, g, phi, act)[0, -1].numpy()
            if len(trace) < trace_steps:
                trace.append({"state": [float(v) for v in states[-1]], "action": [float(v) for v in mean]})
            obs, r, term, trunc, info = env.step(np.clip(mean, low, high))
            steps += 1
            total += float(r)
            done = term or trunc
            if goal_task:
                state = obs["observation"]
                success = success or bool(info.get("success", False))
            else:
                state = obs
                # The reference decrements the CRTG entry of omega by observed rewards, in WT too.
                omega = omega[:-1] + [omega[-1] - float(r) / side["reward_scale"]["crtg_divisor"]] if slots["variant"] != "constant_artg" else omega
        successes.append(success)
        if trace_file:
            trace_file.write(json.dumps({"seed": a.seed + ep, "trace": trace}) + "\n")
        final_xy = [round(float(v), 2) for v in state[:2]] if goal_task else None
        # PointMaze's return is the success indicator, so its score is 100 x success.
        scores.append(normalised_score(task["name"], total))
    wall = time.perf_counter() - t0
    print(json.dumps({"episodes": a.episodes, "success_rate": float(np.mean(successes)), "score_mean": float(np.mean(scores)),
                      "score_std": float(np.std(scores)), "steps": steps, "steps_per_s": steps / wall,
                      "last_final_xy": final_xy}))


if __name__ == "__main__":
    main()
