"""D4RL's AntMaze recipe on Gymnasium-Robotics' `AntMaze_*-v4`, with a SAC ant expert
(python/sac/: `ant-xy`, the same ant as these envs) in place of D4RL's goal-reaching policy.

  antmaze_gen.py --maze umaze|medium|large --kind play|diverse --expert ACTOR.pt --out FILE.hdf5
                 [--steps N] [--episode-steps 1000] [--envs 16] [--seed S] [--turned-over end|keep]

The recipe (D4RL `scripts/generation/generate_ant_maze_datasets.py` and `create_navigation_policy`):
- episodes of `--episode-steps` steps, each from a reset with a new start and a new target;
- `play`: starts uniform over the free cells that are not goal cells, targets from the
  hand-picked goal cells D4RL marks (its BIG_MAZE and HARDEST_MAZE, which are Gymnasium-Robotics'
  `*_DIVERSE_G` maps: medium (2,6), (5,1), (6,5); large (1,6), (3,5), (3,10), (5,2), (7,4),
  (7,6), (7,9); umaze (3,1));
- `diverse`: starts and targets uniform over all free cells (D4RL's code for it is not public;
  this is its description: "random goal locations");
- each step, a BFS from the target cell gives the next cell toward it; the commanded waypoint is
  that cell's centre plus U(0, 1) per axis in D4RL's frame (a quarter cell: x + U(0,1),
  y - U(0,1) in Gymnasium's mirrored y), or the target itself in the target's cell; the expert is
  commanded with the unit direction to the waypoint, as OGBench commands its ant;
- the expert's action plus N(0, 0.2) noise, clipped to [-1, 1], is what the env steps and the
  file stores.
Deviations, each for a reason: an episode in which the ant turns over (torso upside down, where
Gymnasium's strong ant, gear 150, cannot get up again) ends there, its last row a timeout, and
the file fills up with further episodes (`--turned-over keep` goes on as D4RL does, recording a
stuck ant to the episode's end); the cell of a position is Gymnasium's `cell_xy_to_rowcol` (floor
of the centred coordinates), where D4RL's truncation is half a cell off; the file is in
Gymnasium's frame (the farm's evaluation env), marked by the attribute `wt_frame = "gymnasium"`.

The file is D4RL's layout: observations (N, 29) = qpos[:15] ++ qvel[:14] (xy first), actions,
rewards and terminals (1 within 0.5 of the target, as D4RL relabelled them), timeouts (each
episode's last step), infos/goal (the episode's target, Gymnasium frame), infos/qpos,
infos/qvel. The report also gives the share of episodes in which the ant turned over (torso
upside down: it stays stuck). Envs step in a batch, the expert's forward pass batched over them. Same seed, same
file.
"""

import argparse
import collections
import json
import os
import sys
import time

import gymnasium as gym
import gymnasium_robotics
import d4rl_write
import numpy as np

gym.register_envs(gymnasium_robotics)

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "sac"))
from experts import act, load_actor, torso_up  # noqa: E402

# The farm's evaluation envs: their walls are D4RL's, and starts and targets are given by cell.
ENV_IDS = {"umaze": "AntMaze_UMaze-v4", "medium": "AntMaze_Medium-v4", "large": "AntMaze_Large-v4"}
GOAL_CELLS = {
    "umaze": [(3, 1)],
    "medium": [(2, 6), (5, 1), (6, 5)],
    "large": [(1, 6), (3, 5), (3, 10), (5, 2), (7, 4), (7, 6), (7, 9)],
}
SUCCESS_RADIUS = 0.5
ACTION_NOISE = 0.2


def free_cells(maze_map):
    return [(i, j) for i, row in enumerate(maze_map) for j, v in enumerate(row) if v != 1]


def bfs_next(maze_map, target):
    """cell -> the neighbouring cell one step closer to `target` (target -> target)."""
    free = set(free_cells(maze_map))
    dist = {target: 0}
    queue = collections.deque([target])
    while queue:
        c = queue.popleft()
        for d in ((0, -1), (0, 1), (1, 0), (-1, 0)):
            n = (c[0] + d[0], c[1] + d[1])
            if n in free and n not in dist:
                dist[n] = dist[c] + 1
                queue.append(n)
    nxt = {target: target}
    for c in free:
        if c == target or c not in dist:
            continue
        nbrs = [(c[0] + d[0], c[1] + d[1]) for d in ((0, -1), (0, 1), (1, 0), (-1, 0))]
        nxt[c] = min((n for n in nbrs if n in dist), key=lambda n: dist[n])
    return nxt


def command(maze, plan, target, goal, xy, jitter=None):
    """The unit direction the expert is commanded along at `xy`: toward the next cell of `plan`
    on the way to `target` (its centre, plus `jitter()` where given), or toward `goal` itself
    within the target's cell."""
    cell = tuple(int(v) for v in maze.cell_xy_to_rowcol(xy))
    if cell == target:
        wp = goal
    else:
        wp = maze.cell_rowcol_to_xy(np.array(plan.get(cell, target)))
        if jitter is not None:
            wp = wp + jitter()
    d = wp - xy
    return d / max(np.linalg.norm(d), 1e-8)


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--maze", choices=list(ENV_IDS), required=True)
    p.add_argument("--kind", choices=["play", "diverse"], required=True)
    p.add_argument("--expert", required=True, help="an actor saved by python/sac/train_sac.py (actor.pt)")
    p.add_argument("--out", required=True)
    p.add_argument("--steps", type=int, default=1_000_000)
    p.add_argument("--episode-steps", type=int, default=1000)
    p.add_argument("--envs", type=int, default=16)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--turned-over", choices=["end", "keep"], default="end",
                   help="end: an episode ends (as a timeout) where the ant turns over; keep: it goes on (D4RL)")
    a = p.parse_args()
    if not os.path.exists(a.expert):
        sys.exit(f"--expert {a.expert}: no such file (python/sac/train_sac.py ant-xy writes actor.pt)")
    import torch

    torch.set_num_threads(1)
    actor = load_actor(a.expert)
    rng = np.random.default_rng(a.seed)
    envs = [gym.make(ENV_IDS[a.maze], continuing_task=True, max_episode_steps=10**9).unwrapped for _ in range(a.envs)]
    maze = envs[0].maze
    maze_map = [[1 if v == 1 else 0 for v in row] for row in maze.maze_map]
    free = free_cells(maze_map)
    goals = GOAL_CELLS[a.maze] if a.kind == "play" else free
    starts = [c for c in free if c not in GOAL_CELLS[a.maze]] if a.kind == "play" else free
    plans = {g: bfs_next(maze_map, g) for g in goals}
    cols = {k: [] for k in ("observations", "actions", "rewards", "terminals", "timeouts", "goal", "qpos", "qvel")}
    reached, turned = [], []
    rows = 0
    t0 = time.time()
    while rows < a.steps:
        state = []
        for env in envs:
            target = goals[rng.integers(len(goals))]
            start = target
            while start == target:
                start = starts[rng.integers(len(starts))]
            obs, _ = env.reset(seed=int(rng.integers(2**31)), options={"reset_cell": np.array(start), "goal_cell": np.array(target)})
            state.append({"env": env, "target": target, "goal": env.goal.copy(), "obs": obs, "reached": False,
                          "turned": False, "ended": False, "rows": {k2: [] for k2 in cols}})
        for t in range(a.episode_steps):
            live = [s for s in state if not s["ended"]]
            if not live:
                break
            expert_obs = []
            for s in live:
                z = command(s["env"].maze, plans[s["target"]], s["target"], s["goal"], s["obs"]["achieved_goal"],
                            jitter=lambda: np.array([rng.uniform(0, 1), -rng.uniform(0, 1)]))
                expert_obs.append(np.concatenate([s["obs"]["observation"], z]))
            actions = act(actor, np.stack(expert_obs))
            actions = np.clip(actions + rng.normal(0, ACTION_NOISE, actions.shape), -1, 1)
            for s, action in zip(live, actions):
                env, obs = s["env"], s["obs"]
                qpos, qvel = env.ant_env.data.qpos.copy(), env.ant_env.data.qvel.copy()
                row = s["rows"]
                row["observations"].append(np.concatenate([qpos[:15], qvel[:14]]))
                row["actions"].append(action)
                row["goal"].append(s["goal"])
                nobs, _, _, _, _ = env.step(action)
                hit = np.linalg.norm(nobs["achieved_goal"] - s["goal"]) <= SUCCESS_RADIUS
                s["reached"] |= bool(hit)
                turned_now = bool(torso_up(env.ant_env.data.qpos) < 0.0)
                s["turned"] |= turned_now
                s["ended"] = turned_now and a.turned_over == "end"
                row["rewards"].append(float(hit))
                row["terminals"].append(bool(hit))
                row["timeouts"].append(t == a.episode_steps - 1 or s["ended"])
                row["qpos"].append(env.ant_env.data.qpos.copy())
                row["qvel"].append(env.ant_env.data.qvel.copy())
                s["obs"] = nobs
        for s in state:
            if rows >= a.steps:
                break
            # The last episode is cut where the file is full, its last row a timeout.
            take = min(len(s["rows"]["observations"]), a.steps - rows)
            for k2 in cols:
                cols[k2].extend(s["rows"][k2][:take])
            cols["timeouts"][-1] = True
            rows += take
            reached.append(s["reached"])
            turned.append(s["turned"])
        rate = rows / (time.time() - t0)
        print(f"{len(reached)} episodes, {rows}/{a.steps} rows, {100 * np.mean(reached):.0f}% reached their target, "
              f"{100 * np.mean(turned):.0f}% turned over, {rate:.0f} env steps/s", flush=True)
    wall = time.time() - t0
    goal_cells = goals if a.kind == "play" else "all free"
    d4rl_write.write(a.out, {
        "observations": cols["observations"], "actions": cols["actions"], "rewards": cols["rewards"],
        "terminals": cols["terminals"], "timeouts": cols["timeouts"], "infos/goal": cols["goal"],
        "infos/qpos": cols["qpos"], "infos/qvel": cols["qvel"],
    }, {
        "wt_task": f"antmaze-{a.maze}", "wt_frame": "gymnasium",
        "wt_generator": {
            "generator": "python/antmaze_gen.py", "recipe": "d4rl", "maze": a.maze, "kind": a.kind,
            "expert": os.path.basename(a.expert), "steps": a.steps, "episode_steps": a.episode_steps,
            "seed": a.seed, "action_noise": ACTION_NOISE, "goal_cells": goal_cells, "turned_over": a.turned_over,
            "reached_share": float(np.mean(reached)), "turned_over_share": float(np.mean(turned)),
            "env_steps_per_s": a.steps / wall},
    })
    print(json.dumps({"out": a.out, "episodes": len(reached), "reached_share": float(np.mean(reached)),
                      "turned_over_share": float(np.mean(turned)),
                      "env_steps_per_s": a.steps / wall, "wall_s": wall}))


if __name__ == "__main__":
    main()
