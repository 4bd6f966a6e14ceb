"""How good an ant expert (`ant-xy` or `ogbench-ant-xy`, python/sac/train_sac.py) is, measured
four ways, each deterministic (the actor's mean, no action noise) and seeded, on the body it was
trained on (`--body`: `gymnasium`, the ant of AntMaze_*-v4, or `ogbench`, OGBench's own):

- speed: in an open arena (Gymnasium's Ant-v4, or OGBench's `online-ant-v0`), commanded along each
  of 8 directions z for 300 steps: the mean of (displacement . z) / simulated time;
- open-arena goals: goals 4 m and 8 m away (one and two AntMaze cells) in 8 directions each,
  commanded with the unit direction to the goal: the share reached within 0.5 m in 500 steps,
  and the mean steps taken;
- turning over: open-arena episodes of 1000 steps with z redrawn every 100 steps (the training
  task's schedule): the share in which the torso turns over (a turned ant is stuck in AntMaze);
- the clock: AntMaze_Large-v4 from D4RL's evaluation start (1,1) to its goal (7,9), commanded
  along the BFS path (the next cell's centre, as antmaze_gen.py commands it, without its noise):
  the steps to within 0.5 of the goal, against the 1000-step episode (50 s of simulated time at
  this ant's 0.05 s per step; D4RL's ant steps 0.1 s, so its 1000 steps are 100 s). OGBench's
  ant: its antmaze-large-v0 task 1, (1,1) to (7,10), commanded toward the env's own BFS subgoal
  (as ogbench_gen.py commands it), against its 1000-step episode of 0.1 s steps.

usage: expert_quality.py ACTOR.pt [--body gymnasium|ogbench] [--seeds 5] [--json OUT.json]
"""

import argparse
import json
import os
import sys

import gymnasium as gym
import gymnasium_robotics
import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
from antmaze_gen import bfs_next, command  # noqa: E402
from experts import act, load_actor, torso_up  # noqa: E402

gym.register_envs(gymnasium_robotics)
RADIUS = 0.5
DIRECTIONS = [np.array([np.cos(a), np.sin(a)]) for a in np.linspace(0, 2 * np.pi, 8, endpoint=False)]


BODY = {"gymnasium": "Ant-v4", "ogbench": "online-ant-v0"}
SECONDS_PER_STEP = {"gymnasium": 0.05, "ogbench": 0.1}


def arena(seed, body):
    if body == "ogbench":
        import ogbench.online_locomotion  # noqa: F401  (registers online-ant-v0)
    env = gym.make(BODY[body], max_episode_steps=10**9, exclude_current_positions_from_observation=False).unwrapped
    env.reset(seed=seed)
    return env


def step_toward(actor, env, z):
    """One step commanded along unit direction z; returns the new xy."""
    obs = env._get_obs()
    expert_obs = np.concatenate([obs[2:], z])  # the ant's observation without xy, plus z
    env.step(act(actor, expert_obs[None])[0])
    return env.data.qpos[:2].copy()


def speed(actor, seed, body):
    speeds = []
    for i, z in enumerate(DIRECTIONS):
        env = arena(seed * 100 + i, body)
        start = env.data.qpos[:2].copy()
        for _ in range(300):
            xy = step_toward(actor, env, z)
        speeds.append(float((xy - start) @ z / (300 * env.dt)))
    return speeds


def goals(actor, seed, body):
    results = []
    for dist in (4.0, 8.0):
        for i, z in enumerate(DIRECTIONS):
            env = arena(seed * 100 + i, body)
            goal = env.data.qpos[:2] + dist * z
            steps = None
            for t in range(500):
                xy = env.data.qpos[:2]
                d = goal - xy
                if np.linalg.norm(d) <= RADIUS:
                    steps = t
                    break
                step_toward(actor, env, d / np.linalg.norm(d))
            results.append({"distance": dist, "reached": steps is not None, "steps": steps})
    return results


def turns_over(actor, seed, body, steps=1000, interval=100):
    """The step at which the torso turns over, or None if it stays up for `steps`."""
    env = arena(seed, body)
    rng = np.random.default_rng(seed)
    for t in range(steps):
        if t % interval == 0:
            angle = rng.uniform(0, 2 * np.pi)
            z = np.array([np.cos(angle), np.sin(angle)])
        step_toward(actor, env, z)
        if torso_up(env.data.qpos) < 0.0:
            return t
    return None


def ogbench_clock(actor, seed, limit=1000):
    """OGBench's antmaze-large-v0 task 1 along the env's BFS subgoals: steps to its goal, or None."""
    from ogbench_gen import oracle_direction  # registers OGBench's antmaze-large-v0 too

    np.random.seed(seed)
    env = gym.make("antmaze-large-v0", max_episode_steps=10**9)
    ob, _ = env.reset(seed=seed, options={"task_id": 1})
    u = env.unwrapped
    for t in range(limit):
        if u.compute_success():
            return t
        z = oracle_direction(u)
        ob, _, _, _, _ = env.step(act(actor, np.concatenate([ob[2:], z])[None])[0])
    return None


def clock(actor, seed, limit=2000):
    env = gym.make("AntMaze_Large-v4", continuing_task=True, max_episode_steps=10**9).unwrapped
    start, target = (1, 1), (7, 9)
    obs, _ = env.reset(seed=seed, options={"reset_cell": np.array(start), "goal_cell": np.array(target)})
    maze_map = [[1 if v == 1 else 0 for v in row] for row in env.maze.maze_map]
    plan = bfs_next(maze_map, target)
    goal = env.goal.copy()
    for t in range(limit):
        xy = obs["achieved_goal"]
        if np.linalg.norm(xy - goal) <= RADIUS:
            return t
        z = command(env.maze, plan, target, goal, xy)
        obs, _, _, _, _ = env.step(act(actor, np.concatenate([obs["observation"], z])[None])[0])
    return None


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("actor")
    p.add_argument("--body", choices=sorted(BODY), default="gymnasium", help="the ant it was trained on")
    p.add_argument("--seeds", type=int, default=5)
    p.add_argument("--json")
    a = p.parse_args()
    if not os.path.exists(a.actor):
        sys.exit(f"{a.actor}: no such file (python/sac/train_sac.py writes actor.pt and snapshots/step-*.pt)")
    import torch

    torch.set_num_threads(1)
    actor = load_actor(a.actor)
    speeds = [s for seed in range(a.seeds) for s in speed(actor, seed, a.body)]
    reached = [r for seed in range(a.seeds) for r in goals(actor, seed, a.body)]
    turned = [turns_over(actor, 1000 + i, a.body) for i in range(2 * a.seeds)]
    dt = SECONDS_PER_STEP[a.body]
    report = {
        "actor": a.actor,
        "body": a.body,
        "speed_along_z_m_per_s": {"mean": float(np.mean(speeds)), "min": float(np.min(speeds))},
        "open_arena_goals": {
            f"{d:g} m": {
                "reached_share": float(np.mean([r["reached"] for r in reached if r["distance"] == d])),
                "mean_steps": float(np.mean([r["steps"] for r in reached if r["distance"] == d and r["reached"]] or [np.nan])),
            }
            for d in (4.0, 8.0)
        },
        "turned_over_in_1000_steps": {"share": float(np.mean([t is not None for t in turned])), "steps": turned},
    }
    if a.body == "gymnasium":
        clocks = [clock(actor, seed) for seed in range(a.seeds)]
        report["large_maze_1_1_to_7_9"] = {
            "steps": clocks,
            "reached_within_1000_steps": sum(c is not None and c <= 1000 for c in clocks),
            "reached_within_2000_steps": sum(c is not None for c in clocks),
            "seconds_per_step": dt,
        }
    else:
        clocks = [ogbench_clock(actor, seed) for seed in range(a.seeds)]
        report["ogbench_large_task1_1_1_to_7_10"] = {
            "steps": clocks,
            "reached_within_1000_steps": sum(c is not None for c in clocks),
            "seconds_per_step": dt,
        }
    print(f"speed along z: {report['speed_along_z_m_per_s']['mean']:.2f} m/s (slowest direction {report['speed_along_z_m_per_s']['min']:.2f})")
    for d, g in report["open_arena_goals"].items():
        print(f"open-arena goals {d} away: {100 * g['reached_share']:.0f}% reached within 500 steps, {g['mean_steps']:.0f} steps on average")
    print(f"turned over within 1000 open-arena steps: {sum(t is not None for t in turned)}/{len(turned)} episodes")
    if a.body == "gymnasium":
        c = report["large_maze_1_1_to_7_9"]
        print(f"large maze (1,1) -> (7,9) along the planned path: steps {clocks}; {c['reached_within_1000_steps']}/{a.seeds} within 1000 steps (50 s), {c['reached_within_2000_steps']}/{a.seeds} within 2000 (100 s, D4RL's simulated time)")
    else:
        c = report["ogbench_large_task1_1_1_to_7_10"]
        print(f"OGBench's large maze, task 1 (1,1) -> (7,10) along its BFS subgoals: steps {clocks}; {c['reached_within_1000_steps']}/{a.seeds} within its 1000 steps (100 s)")
    if a.json:
        tmp = f"{a.json}.tmp-{os.getpid()}"
        with open(tmp, "w") as f:
            json.dump(report, f, indent=1)
        os.replace(tmp, a.json)


if __name__ == "__main__":
    main()
