"""Where an AntMaze policy's evaluation episodes go: for each evaluation directory (`eval/` of a
farm run with `farm.trace_steps` set to the episode limit), how many episodes reach the goal, how
many turn over (torso upside down, where the ant stays stuck), and, of the failures still upright,
the cell each ends in, its BFS distance to the goal, and the closest the episode came.

    wt eval --checkpoint CELL/run/checkpoints/step-005000 --config CELL/run/run.resolved.toml \
        --set farm.trace_steps=2000 --out runs/diagnosis/NAME
    python/diagnosis/ant_rollouts.py runs/diagnosis/NAME/eval [more eval dirs ...]

The maze, its start and goal come from the task that `farm.json` names (python/tasks.json); the
states are in the frame `farm.json` records (`gymnasium` or `d4rl`)."""
import collections
import json
import os
import sys

import numpy as np

import common
from maze import grid_bfs  # noqa: E402

sys.path.insert(0, os.path.join(common.PYTHON, "sac"))
from experts import torso_up  # noqa: E402
from wt_tasks import TASKS  # noqa: E402

ANT_MAZE_CELL = 4.0  # metres a cell (tasks::ANT_MAZE_CELL)


def maze_map(name):
    from gymnasium_robotics.envs.maze import maps

    return np.array({"umaze": maps.U_MAZE, "medium": maps.MEDIUM_MAZE, "large": maps.LARGE_MAZE}[name])


def cells(xy, grid, frame):
    """(rows, cols) of positions (N, 2): Gymnasium's cell_xy_to_rowcol, or D4RL's cell (r, c) at
    (4c - 4, 4r - 4)."""
    h, w = grid.shape
    if frame == "d4rl":
        r, c = np.floor(xy[:, 1] / ANT_MAZE_CELL + 1.5), np.floor(xy[:, 0] / ANT_MAZE_CELL + 1.5)
    else:
        r, c = np.floor(h / 2 - xy[:, 1] / ANT_MAZE_CELL), np.floor(xy[:, 0] / ANT_MAZE_CELL + w / 2)
    return np.clip(r.astype(int), 0, h - 1), np.clip(c.astype(int), 0, w - 1)


def report(eval_dir):
    with open(os.path.join(eval_dir, "farm.json")) as f:
        farm = json.load(f)
    task = TASKS.get(farm.get("task"))
    if task is None:
        sys.exit(f"{eval_dir}/farm.json: task {farm.get('task')!r} is not in python/tasks.json")
    if not task.get("maze"):
        sys.exit(f"{eval_dir}/farm.json: task {farm['task']!r} has no maze in python/tasks.json")
    frame = farm["outcome_settings"]["frame"]
    grid = maze_map(task["maze"]["maze"])
    goal = tuple(task["maze"]["goal_cell"])
    to_goal = grid_bfs(grid, goal)
    n = ok = turned = 0
    ends, closest, turned_at, success_steps = collections.Counter(), [], [], []
    in_goal_cell = []  # the closest (m) that upright failures which entered the goal's cell came to the goal
    with open(os.path.join(eval_dir, "episodes.jsonl")) as f:
        for line in f:
            e = json.loads(line)
            trace = e.get("trace")
            if not trace:
                continue
            n += 1
            s = np.array([t["state"] for t in trace])
            up = torso_up(s)
            if e["success"]:
                ok += 1
                success_steps.append(e["length"])
                continue
            if (up < 0).any():
                turned += 1
                turned_at.append(int(np.argmax(up < 0)))
                continue
            r, c = cells(s[:, :2], grid, frame)
            ends[(int(r[-1]), int(c[-1]))] += 1
            closest.append(int(to_goal[r, c].min()))
            if (to_goal[r, c] == 0).any():
                goal_xy = np.array(trace[0]["target"][:2])
                in_goal_cell.append(float(np.linalg.norm(s[:, :2] - goal_xy, axis=1).min()))
    if n == 0:
        sys.exit(f"{eval_dir}/episodes.jsonl: no traced episodes (evaluate with --set farm.trace_steps=N)")
    print(f"== {eval_dir}")
    print(f"task {farm['task']}, frame {frame}, goal cell {goal}, checkpoint {farm['checkpoint']}")
    print(f"traced episodes {n}: reached the goal {ok}"
          + (f" (median {int(np.median(success_steps))} steps)" if success_steps else ""))
    print(f"turned over (and failed) {turned}"
          + (f", at steps {min(turned_at)}-{max(turned_at)} (median {int(np.median(turned_at))})" if turned_at else ""))
    upright = n - ok - turned
    print(f"failed upright {upright}")
    if upright:
        print("  ends in cell (BFS cells to the goal): "
              + ", ".join(f"{k} ({to_goal[k]}): {v}" for k, v in ends.most_common(6)))
        hist = collections.Counter(closest)
        print("  closest to the goal, BFS cells: " + ", ".join(f"{d}: {hist[d]}" for d in sorted(hist)))
        if in_goal_cell:
            print(f"  entered the goal's cell but never within {task['success']['reach_goal']['radius']} m of the goal: "
                  f"{len(in_goal_cell)}, closest {min(in_goal_cell):.2f}-{max(in_goal_cell):.2f} m (median {np.median(in_goal_cell):.2f})")
    print()


def main():
    ap = common.parser(__doc__, data=False)
    ap.add_argument("eval_dirs", nargs="+", help="evaluation directories (each with farm.json and episodes.jsonl)")
    args = common.parse(ap)
    for d in args.eval_dirs:
        for name in ("farm.json", "episodes.jsonl"):
            if not os.path.isfile(os.path.join(d, name)):
                ap.error(f"{d}: no {name} (an evaluation directory, `eval/` of `wt eval --out`)")
    for d in args.eval_dirs:
        report(d)


if __name__ == "__main__":
    main()
