"""OGBench's PointMaze datasets, made here with OGBench's own recipe, since they cannot be downloaded.

This is `data_gen_scripts/generate_locomaze.py` of github.com/seohongpark/ogbench for the point
(docs/references.md §7), which the `ogbench` package does not ship: in OGBench's env, an oracle steers
toward the env's own BFS subgoal (`get_oracle_subgoal`), the action is that unit direction plus
N(0, noise^2), clipped to [-1, 1]. Episodes never end at the goal (`terminate_at_goal=False`).
- navigate: start in any free cell, goal in a "vertex" cell (hallway cells excluded), a new goal
  on each success; 1000 episodes of 1001 steps.
- stitch: start in any free cell, goal at BFS distance exactly 4 cells; 5000 episodes of 201 steps.
An extra 10% of episodes form `<out>-val.npz`, as in OGBench. The one change: OGBench does not seed
numpy, so its reruns are statistically equivalent; here `--seed` makes them identical.

    .venv/bin/python python/ogbench_gen.py --maze medium --dataset stitch --out data/pointmaze-medium-stitch-v0.npz

Both files are written under temporary names and renamed, so an interrupted run leaves nothing.
"""

import argparse
import os
import sys
from collections import defaultdict

import gymnasium
import numpy as np

import ogbench.locomaze  # noqa: F401  (registers pointmaze-*-v0)

# OGBench's data_gen_scripts/commands.sh, for the point mazes.
RECIPES = {
    "navigate": dict(episodes=1000, steps=1001),
    "stitch": dict(episodes=5000, steps=201),
}
NOISE = 0.5
STITCH_CELLS = 4


def cells(maze_map):
    """All free cells, and the vertex cells (free cells that are not straight hallway cells)."""
    free, vertex = [], []
    for i in range(maze_map.shape[0]):
        for j in range(maze_map.shape[1]):
            if maze_map[i, j] != 0:
                continue
            free.append((i, j))
            vertical = maze_map[i - 1, j] == 0 and maze_map[i + 1, j] == 0 and maze_map[i, j - 1] == 1 and maze_map[i, j + 1] == 1
            horizontal = maze_map[i, j - 1] == 0 and maze_map[i, j + 1] == 0 and maze_map[i - 1, j] == 1 and maze_map[i + 1, j] == 1
            if not (vertical or horizontal):
                vertex.append((i, j))
    return free, vertex


def cells_at_distance(maze_map, start, distance):
    """Free cells exactly `distance` BFS moves from `start`."""
    seen = {start: 0}
    queue, found = [start], []
    while queue:
        i, j = queue.pop(0)
        for di, dj in [(-1, 0), (0, -1), (1, 0), (0, 1)]:
            n = (i + di, j + dj)
            if 0 <= n[0] < maze_map.shape[0] and 0 <= n[1] < maze_map.shape[1] and maze_map[n] == 0 and n not in seen:
                seen[n] = seen[(i, j)] + 1
                queue.append(n)
                if seen[n] == distance:
                    found.append(n)
    return found


def generate(maze, dataset_type, episodes, steps, noise, seed):
    np.random.seed(seed)
    env = gymnasium.make(f"pointmaze-{maze}-v0", terminate_at_goal=False, max_episode_steps=steps)
    maze_map = np.asarray(env.unwrapped.maze_map)
    free, vertex = cells(maze_map)
    data = defaultdict(list)
    train_rows = 0
    val_episodes = episodes // 10
    for ep in range(episodes + val_episodes):
        init_ij = free[np.random.randint(len(free))]
        if dataset_type == "navigate":
            goal_ij = vertex[np.random.randint(len(vertex))]
        else:
            near = cells_at_distance(maze_map, init_ij, STITCH_CELLS)
            goal_ij = near[np.random.randint(len(near))] if near else init_ij
        ob, _ = env.reset(seed=int(np.random.randint(2**31)), options=dict(task_info=dict(init_ij=init_ij, goal_ij=goal_ij)))
        done = False
        while not done:
            u = env.unwrapped
            subgoal_xy, _ = u.get_oracle_subgoal(u.get_xy(), u.cur_goal_xy)
            direction = subgoal_xy - u.get_xy()
            direction = direction / (np.linalg.norm(direction) + 1e-6)
            # The point's "expert" is the direction itself (OGBench: actor_fn(ob) = ob[-2:]).
            action = np.clip(direction + np.random.normal(0, noise, direction.shape), -1, 1)
            next_ob, _, terminated, truncated, info = env.step(action)
            done = terminated or truncated
            if info["success"] and dataset_type == "navigate":
                u.set_goal(vertex[np.random.randint(len(vertex))])
            data["observations"].append(ob)
            data["actions"].append(action)
            data["terminals"].append(done)
            data["qpos"].append(info["prev_qpos"])
            data["qvel"].append(info["prev_qvel"])
            ob = next_ob
        if ep == episodes - 1:
            train_rows = len(data["observations"])
    env.close()
    train, val = {}, {}
    for k, v in data.items():
        dtype = bool if k == "terminals" else np.float32
        train[k] = np.array(v[:train_rows], dtype=dtype)
        val[k] = np.array(v[train_rows:], dtype=dtype)
    return train, val


def save(path, arrays):
    # np.savez_compressed appends .npz to a name without it; the temporary name keeps the suffix.
    tmp = f"{path[:-4]}.tmp-{os.getpid()}.npz"
    try:
        np.savez_compressed(tmp, **arrays)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--maze", choices=["medium", "large"], required=True)
    p.add_argument("--dataset", choices=sorted(RECIPES), required=True)
    p.add_argument("--out", required=True, help="the training file, ending in .npz; validation goes to <out>-val.npz")
    p.add_argument("--episodes", type=int, help="training episodes (default: OGBench's, 1000 navigate / 5000 stitch)")
    p.add_argument("--steps", type=int, help="steps per episode (default: OGBench's, 1001 navigate / 201 stitch)")
    p.add_argument("--noise", type=float, default=NOISE, help="action noise std (OGBench: 0.5)")
    p.add_argument("--seed", type=int, default=0)
    a = p.parse_args()
    recipe = RECIPES[a.dataset]
    episodes = recipe["episodes"] if a.episodes is None else a.episodes
    steps = recipe["steps"] if a.steps is None else a.steps
    if not a.out.endswith(".npz"):
        sys.exit(f"--out {a.out}: expected a file name ending in .npz")
    if episodes < 1 or steps < 1 or not (a.noise >= 0):
        sys.exit(f"--episodes and --steps must be at least 1 and --noise at least 0 (got {episodes}, {steps}, {a.noise})")
    train, val = generate(a.maze, a.dataset, episodes, steps, a.noise, a.seed)
    os.makedirs(os.path.dirname(os.path.abspath(a.out)), exist_ok=True)
    val_path = a.out[:-4] + "-val.npz"
    save(a.out, train)
    if len(val["observations"]):
        save(val_path, val)
    print(f"{a.out}: {len(train['observations'])} transitions, {episodes} episodes; {val_path}: {len(val['observations'])}")


if __name__ == "__main__":
    main()
