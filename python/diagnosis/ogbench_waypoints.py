"""Where a WT checkpoint trained on one of OGBench's antmaze datasets sends its waypoints on each of
the maze's five evaluation tasks. For each task: its BFS distance in cells and its straight-line
distance, then, along its shortest path, dataset states in each path cell (up to 50 a cell, their
own joint state and velocity) asked for a waypoint toward the task's goal (out of distribution
where the task is farther than the data's goals) and toward the path cell 4 ahead (a stitch
dataset's own goal distance, in distribution). Each is scored by the cosine between the waypoint's
offset and the direction to a next cell on a shortest path, and by the share of waypoints inside
a wall. With `--eval`, each task's successes from that evaluation's `summary.json` stand beside.

    python/diagnosis/ogbench_waypoints.py --run CELL/run --data data/antmaze-large-stitch-v0.npz \
        [--eval CELL/eval-5000/eval]

The maze and its tasks come from OGBench's own env (`antmaze-<maze>-v0`), named by the dataset's
file name; positions are in OGBench's frame, cell (i, j) centred at (4j - 4, 4i - 4)."""
import json
import os
import re

import numpy as np

import common
from maze import grid_bfs, grid_next_cells, grid_shortest_path  # noqa: E402

NEAR_CELLS = 4  # OGBench's stitch goals: BFS distance exactly 4 cells
PER_CELL = 50


def ogbench_maze(name):
    """(maze_map, task_infos, ij_to_xy, xy_to_ij) of OGBench's antmaze-<name>-v0."""
    import gymnasium
    import ogbench.locomaze  # noqa: F401  (registers antmaze-*-v0)

    env = gymnasium.make(f"antmaze-{name}-v0").unwrapped
    return np.array(env.maze_map), env.task_infos, env.ij_to_xy, env.xy_to_ij


def score(wnet, states, goal_xy, cell, goal_cell, to_goal, grid, ij_to_xy, xy_to_ij):
    """(mean cosine to a next path cell, share with cosine > 0.5, share of waypoints in a wall)."""
    import torch

    g = np.tile(np.asarray(goal_xy, dtype=np.float32), (len(states), 1))
    with torch.no_grad():
        w = wnet(torch.tensor(states, dtype=torch.float32), torch.tensor(g)).numpy()
    xy = states[:, :2]
    offset = w - xy
    targets = [np.array(ij_to_xy(n)) for n in grid_next_cells(to_goal, cell)] if cell != goal_cell else [np.asarray(goal_xy)]
    cos = np.array([max(float(o @ (t - p)) / (np.linalg.norm(o) * np.linalg.norm(t - p) + 1e-9) for t in targets)
                    for o, p in zip(offset, xy)])
    ij = [xy_to_ij(p) for p in w]
    in_wall = np.array([not (0 <= i < grid.shape[0] and 0 <= j < grid.shape[1]) or grid[i, j] == 1 for i, j in ij])
    return cos.mean(), (cos > 0.5).mean(), in_wall.mean()


def main():
    ap = common.parser(__doc__, run=True, data=False)
    ap.add_argument("--data", required=True, help="the OGBench antmaze dataset the checkpoint was trained on (antmaze-<maze>-<kind>-v0.npz)")
    ap.add_argument("--eval", help="an evaluation directory of the checkpoint (summary.json with success_by_task)")
    args = common.parse(ap)
    m = re.match(r"antmaze-(medium|large)-(navigate|stitch)-v0\.npz$", os.path.basename(args.data))
    if not m:
        ap.error(f"--data {args.data}: expected a file named antmaze-<medium|large>-<navigate|stitch>-v0.npz")
    if not os.path.isfile(args.data):
        ap.error(f"--data {args.data}: no such file (`wt data gen antmaze --kinds navigate,stitch` makes it)")
    import torch

    torch.set_num_threads(1)
    from wt_torch import load_checkpoint

    side, _, wnet = load_checkpoint(args.run)
    if wnet is None:
        ap.error(f"--run {args.run}: the checkpoint has no waypoint network (a WT run, policy.conditioning = waypoint_net)")
    by_task = {}
    if args.eval:
        with open(os.path.join(args.eval, "summary.json")) as f:
            by_task = {int(t): (ok, n) for t, n, ok in json.load(f).get("success_by_task", [])}
    grid, tasks, ij_to_xy, xy_to_ij = ogbench_maze(m.group(1))
    obs = np.load(args.data)["observations"].astype(np.float32)
    cell_of_row = np.array([xy_to_ij(p) for p in obs[:, :2]])
    rng = np.random.default_rng(0)
    print(f"checkpoint {args.run}, step {side['step']}, K {side['waypoint']['horizon']}; data {args.data} ({len(obs)} rows)")
    print("per task, along its shortest path (dataset states in each path cell, up to 50 a cell): "
          "cos = cosine between the waypoint's offset and the direction to a next path cell")
    print(f"{'task':>4} {'start':>8} {'goal':>8} {'BFS':>4} {'euclid':>6} | {'toward the task goal: cos, >0.5, in wall':>41} | "
          f"{'toward the cell 4 ahead: cos, >0.5, in wall':>44} | success")
    for i, t in enumerate(tasks, start=1):
        a, b = tuple(t["init_ij"]), tuple(t["goal_ij"])
        to_b = grid_bfs(grid, b)
        path = grid_shortest_path(grid, a, b, to_b)
        far, near = [], []
        for k, cell in enumerate(path):
            rows = np.flatnonzero((cell_of_row[:, 0] == cell[0]) & (cell_of_row[:, 1] == cell[1]))
            if len(rows) == 0:
                continue
            s = obs[rng.choice(rows, min(PER_CELL, len(rows)), replace=False)]
            n = len(s)
            far.append((n, score(wnet, s, t["goal_xy"], cell, b, to_b, grid, ij_to_xy, xy_to_ij)))
            ahead = path[min(k + NEAR_CELLS, len(path) - 1)]
            near.append((n, score(wnet, s, ij_to_xy(ahead), cell, ahead, grid_bfs(grid, ahead), grid, ij_to_xy, xy_to_ij)))

        def mean(rows):
            n = sum(r[0] for r in rows)
            return [sum(r[0] * r[1][j] for r in rows) / n for j in range(3)]

        fc, fs, fw = mean(far)
        nc, ns, nw = mean(near)
        ok = by_task.get(i)
        print(f"{i:>4} {str(a):>8} {str(b):>8} {len(path) - 1:>4} {np.hypot(a[0] - b[0], a[1] - b[1]):>6.1f} | "
              f"{fc:>+20.2f} {fs:>8.2f} {fw:>10.2f} | {nc:>+22.2f} {ns:>8.2f} {nw:>11.2f} | "
              + (f"{ok[0]} of {ok[1]}" if ok else "-"))


if __name__ == "__main__":
    main()
