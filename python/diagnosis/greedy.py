"""How far a policy gets that knows no maze: it pushes straight at the goal and slides along walls.

A goal-conditioned evaluation tests stitching only where this fails. For each maze task of the
registry (python/tasks.json: our PointMaze pairs in gymnasium-robotics, and OGBench's five tasks
per maze in its own env), the same episode seeds as the farm (1000 + i; OGBench's task cycles with
the seed, as in envs::eval_env), the registry's step limit and success rule:
- gymnasium-robotics PointMaze: a = clip(10 (goal - xy) - velocity), D4RL's PD gains;
- OGBench's point: a = clip((goal - xy) / 0.2), the step that lands on the goal when it can.

    .venv/bin/python python/diagnosis/greedy.py [--episodes 50]   (about 30 s)
"""

import argparse
import os
import sys

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
import wt_tasks  # noqa: E402


def run_gymnasium(name, episodes):
    import gymnasium as gym
    import gymnasium_robotics

    gym.register_envs(gymnasium_robotics)
    spec = wt_tasks.TASKS[name]
    env = wt_tasks.make_env(name)
    radius = spec["success"]["reach_goal"]["radius"]
    cells = dict(reset_cell=spec["maze"]["start_cell"], goal_cell=spec["maze"]["goal_cell"])
    wins = 0
    for i in range(episodes):
        o, _ = env.reset(seed=1000 + i, options=cells)
        for _ in range(spec["max_episode_steps"]):
            xy, v = o["observation"][:2], o["observation"][2:]
            o, _, terminated, truncated, _ = env.step(np.clip(10.0 * (o["desired_goal"] - xy) - v, -1, 1))
            if np.linalg.norm(o["achieved_goal"] - o["desired_goal"]) <= radius:
                wins += 1
                break
            if terminated or truncated:
                break
    return f"{spec['maze']['start_cell']} -> {spec['maze']['goal_cell']}: {wins}/{episodes}"


def run_ogbench(name, episodes):
    import gymnasium as gym
    import ogbench.locomaze  # noqa: F401

    spec = wt_tasks.TASKS[name]
    env = gym.make(spec["env_id"], **spec["kwargs"])
    radius = spec["success"]["reach_goal"]["radius"]
    wins = {task: [0, 0] for task in range(1, 6)}
    for i in range(episodes):
        seed = 1000 + i
        task = seed % 5 + 1
        np.random.seed(seed)
        o, info = env.reset(seed=seed, options=dict(task_id=task))
        goal = info["goal"]
        wins[task][1] += 1
        for _ in range(spec["max_episode_steps"]):
            o, _, terminated, truncated, _ = env.step(np.clip((goal - o) / 0.2, -1, 1))
            if np.linalg.norm(o - goal) <= radius:
                wins[task][0] += 1
                break
            if terminated or truncated:
                break
    total = sum(w for w, _ in wins.values())
    per_task = ", ".join(f"task{t} {w}/{n}" for t, (w, n) in wins.items())
    return f"{total}/{episodes} ({per_task})"


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--episodes", type=int, default=50)
    a = p.parse_args()
    for name, spec in wt_tasks.TASKS.items():
        if spec["family"] == "point_maze":
            print(f"{name:<26} greedy {run_gymnasium(name, a.episodes)}")
        elif spec["family"] == "ogbench_point_maze":
            print(f"{name:<26} greedy {run_ogbench(name, a.episodes)}")


if __name__ == "__main__":
    main()
