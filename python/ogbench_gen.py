"""OGBench's PointMaze and AntMaze datasets, made here with OGBench's own recipe, since they cannot be downloaded.

This is `data_gen_scripts/generate_locomaze.py` of github.com/seohongpark/ogbench (docs/references.md
§7-§8), which the `ogbench` package does not ship: in OGBench's env, an oracle steers toward the
env's own BFS subgoal (`get_oracle_subgoal`) with the unit direction to it; the action is the
agent's answer to that direction plus N(0, noise^2), clipped to [-1, 1]. Episodes never end at the
goal (`terminate_at_goal=False`).
- the point (`pointmaze-*`): its action is the direction itself; noise 0.5.
- the ant (`antmaze-*`, OGBench's own ant): the expert's mean action (SAC at temperature 0) for its
  observation without the xy, plus the direction, as `train_sac.py ogbench-ant-xy` trained it;
  noise 0.2. `--expert` is its `actor.pt` (default: the one the repository ships).
- navigate: start in any free cell, goal in a "vertex" cell (hallway cells excluded), a new goal
  on each success; 1000 episodes of 1001 steps.
- stitch: start in any free cell, goal at BFS distance exactly 4 cells; 5000 episodes of 201 steps.
An extra 10% of episodes form `<out>-val.npz`, as in OGBench. The one change: OGBench does not seed
numpy, so its reruns are statistically equivalent; here `--seed` makes them identical. `--envs N`
steps N episodes side by side, the expert's forward pass batched over them (every random draw
still comes from numpy's one generator, in env order, so a seed and N give one file; N = 1 is
OGBench's order).

    .venv/bin/python python/ogbench_gen.py --maze medium --dataset stitch --out data/pointmaze-medium-stitch-v0.npz
    .venv/bin/python python/ogbench_gen.py --agent ant --maze large --dataset navigate --out data/antmaze-large-navigate-v0.npz

Both files are written under temporary names and renamed, so an interrupted run leaves nothing.
"""

import argparse
import os
import sys
from collections import defaultdict

import time

import gymnasium
import numpy as np

import ogbench.locomaze  # noqa: F401  (registers pointmaze-*-v0 and antmaze-*-v0)

# OGBench's data_gen_scripts/commands.sh: the same episodes for both agents, its own noise each.
RECIPES = {
    "navigate": dict(episodes=1000, steps=1001),
    "stitch": dict(episodes=5000, steps=201),
}
NOISE = {"point": 0.5, "ant": 0.2}
DEFAULT_ENVS = {"point": 1, "ant": 16}
STITCH_CELLS = 4
REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DEFAULT_EXPERT = os.path.join(REPO, "data", "experts", "ogbench-ant-xy.pt")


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


def oracle_direction(u):
    """The unit direction from the agent to the env's BFS subgoal toward its goal (`u`: the
    unwrapped OGBench maze env), as OGBench commands its agents."""
    subgoal_xy, _ = u.get_oracle_subgoal(u.get_xy(), u.cur_goal_xy)
    direction = subgoal_xy - u.get_xy()
    return direction / (np.linalg.norm(direction) + 1e-6)


def point_agent(agent_obs):
    """OGBench's point: its action is the commanded direction (`actor_fn(ob) = ob[-2:]`)."""
    return agent_obs[:, -2:]


def ant_agent(expert_path, obs_dim, act_dim):
    """The ant expert's mean actions for a batch of its observations (xy left out, direction in)."""
    sys.path.insert(0, os.path.join(REPO, "python", "sac"))
    from experts import act, load_actor

    if not os.path.exists(expert_path):
        sys.exit(f"--expert {expert_path}: no such file; `python/sac/train_sac.py ogbench-ant-xy` writes one (actor.pt)")
    actor = load_actor(expert_path)
    # Its observation: the env's without the xy, plus the direction: as wide as the env's.
    expected = (obs_dim, act_dim)
    got = (actor.latent[0].in_features, actor.mu.out_features)
    if got != expected:
        sys.exit(f"--expert {expert_path}: observes {got[0]} and acts {got[1]} wide; OGBench's ant needs {expected[0]} and {expected[1]} (an `ogbench-ant-xy` expert)")
    return lambda agent_obs: act(actor, agent_obs)


def generate(agent, maze, dataset_type, episodes, steps, noise, seed, envs, expert):
    np.random.seed(seed)
    val_episodes = episodes // 10
    total = episodes + val_episodes
    envs = min(envs, total)
    pool = [gymnasium.make(f"{agent}maze-{maze}-v0", terminate_at_goal=False, max_episode_steps=steps) for _ in range(envs)]
    first = pool[0]
    maze_map = np.asarray(first.unwrapped.maze_map)
    free, vertex = cells(maze_map)
    actions_of = point_agent if agent == "point" else ant_agent(expert, first.observation_space.shape[0], first.action_space.shape[0])
    data = defaultdict(list)
    train_rows = 0
    # Per episode: the goals it reached (navigate draws a new one at each arrival; stitch has one).
    arrivals = []
    for chunk in range(0, total, envs):
        running = pool[: min(envs, total - chunk)]
        obs = []
        for env in running:
            init_ij = free[np.random.randint(len(free))]
            if dataset_type == "navigate":
                goal_ij = vertex[np.random.randint(len(vertex))]
            else:
                near = cells_at_distance(maze_map, init_ij, STITCH_CELLS)
                goal_ij = near[np.random.randint(len(near))] if near else init_ij
            ob, _ = env.reset(seed=int(np.random.randint(2**31)), options=dict(task_info=dict(init_ij=init_ij, goal_ij=goal_ij)))
            obs.append(ob)
        rows = [defaultdict(list) for _ in running]
        reached = [0] * len(running)
        live = list(range(len(running)))
        while live:
            agent_obs = []
            for i in live:
                u = running[i].unwrapped
                agent_obs.append(np.concatenate([u.get_ob(ob_type="states")[2:], oracle_direction(u)]))
            answers = actions_of(np.asarray(agent_obs))
            still = []
            for i, answer in zip(live, answers):
                env = running[i]
                action = np.clip(answer + np.random.normal(0, noise, answer.shape), -1, 1)
                next_ob, _, terminated, truncated, info = env.step(action)
                done = terminated or truncated
                if info["success"] and dataset_type == "navigate":
                    reached[i] += 1
                    env.unwrapped.set_goal(vertex[np.random.randint(len(vertex))])
                elif info["success"]:
                    reached[i] = 1
                r = rows[i]
                r["observations"].append(obs[i])
                r["actions"].append(action)
                r["terminals"].append(done)
                r["qpos"].append(info["prev_qpos"])
                r["qvel"].append(info["prev_qvel"])
                obs[i] = next_ob
                if not done:
                    still.append(i)
            live = still
        arrivals.extend(reached)
        for k, r in enumerate(rows):
            for key, v in r.items():
                data[key].extend(v)
            if chunk + k == episodes - 1:
                train_rows = len(data["observations"])
    for env in pool:
        env.close()
    train, val = {}, {}
    for k, v in data.items():
        dtype = bool if k == "terminals" else np.float32
        train[k] = np.array(v[:train_rows], dtype=dtype)
        val[k] = np.array(v[train_rows:], dtype=dtype)
    return train, val, np.asarray(arrivals[:episodes])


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
    p.add_argument("--agent", choices=sorted(NOISE), default="point", help="OGBench's point (pointmaze-*) or its ant (antmaze-*)")
    p.add_argument("--maze", choices=["medium", "large"], required=True)
    p.add_argument("--dataset", choices=sorted(RECIPES), required=True)
    p.add_argument("--out", required=True, help="the training file, ending in .npz; validation goes to <out>-val.npz")
    p.add_argument("--episodes", type=int, help="training episodes (default: OGBench's, 1000 navigate / 5000 stitch)")
    p.add_argument("--transitions", type=int, help="instead of --episodes: enough training episodes for this many rows")
    p.add_argument("--steps", type=int, help="steps per episode (default: OGBench's, 1001 navigate / 201 stitch)")
    p.add_argument("--noise", type=float, help="action noise std (OGBench: 0.5 point, 0.2 ant)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--envs", type=int, help="episodes stepped side by side (default: 1 point, 16 ant)")
    p.add_argument("--expert", default=DEFAULT_EXPERT, help="the ant's expert actor (`train_sac.py ogbench-ant-xy` writes actor.pt)")
    a = p.parse_args()
    noise = NOISE[a.agent] if a.noise is None else a.noise
    envs = DEFAULT_ENVS[a.agent] if a.envs is None else a.envs
    recipe = RECIPES[a.dataset]
    steps = recipe["steps"] if a.steps is None else a.steps
    if a.episodes is not None and a.transitions is not None:
        sys.exit("--episodes and --transitions: give one of them")
    episodes = recipe["episodes"] if a.episodes is None else a.episodes
    if a.transitions is not None:
        episodes = -(-a.transitions // max(steps, 1))
    if not a.out.endswith(".npz"):
        sys.exit(f"--out {a.out}: expected a file name ending in .npz")
    if episodes < 1 or steps < 1 or envs < 1 or not (noise >= 0):
        sys.exit(f"--episodes, --steps and --envs must be at least 1 and --noise at least 0 (got {episodes}, {steps}, {envs}, {noise})")
    started = time.perf_counter()
    train, val, arrivals = generate(a.agent, a.maze, a.dataset, episodes, steps, noise, a.seed, envs, a.expert)
    seconds = time.perf_counter() - started
    os.makedirs(os.path.dirname(os.path.abspath(a.out)), exist_ok=True)
    val_path = a.out[:-4] + "-val.npz"
    save(a.out, train)
    if len(val["observations"]):
        save(val_path, val)
    rows = len(train["observations"]) + len(val["observations"])
    print(f"{a.out}: {len(train['observations'])} transitions, {episodes} episodes; {val_path}: {len(val['observations'])}; "
          f"{rows / seconds:.0f} env steps/s with {envs} env(s); {100 * np.mean(arrivals > 0):.0f}% of training episodes reached "
          f"their commanded goal" + (f", {np.mean(arrivals):.1f} goals an episode on average" if a.dataset == "navigate" else ""))


if __name__ == "__main__":
    main()
