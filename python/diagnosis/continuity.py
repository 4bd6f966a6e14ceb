"""Are the segments one physically continuous run (start_cells = "all": pointmaze_gen.rs continues from
where the last segment ended)? And if hindsight goals could cross segment boundaries, how far apart would
(1,1) and (7,9) (the evaluation start and goal) be in steps?
Findings §2, the paragraph on the continuous run (boundary jump, (1,1) -> (7,9) passages).

usage: continuity.py [--data FILE.hdf5] [--work DIR] [--out FILE]"""
import common
args = common.parse(common.parser(__doc__))
import numpy as np, h5py
from maze import *
f = h5py.File(args.data, 'r'); obs = f['observations'][:]
starts, stops = common.trajectories(args.data, args.work)
jump = np.linalg.norm(obs[starts[1:], :2] - obs[stops[:-1] - 1, :2], axis=1)
inside = np.linalg.norm(obs[1:, :2] - obs[:-1, :2], axis=1)
print(f"xy jump across segment boundaries: mean {jump.mean():.4f} max {jump.max():.4f} (within segments: mean {inside.mean():.4f}, p99.9 {np.percentile(inside, 99.9):.4f})")
r, c = cell_of(obs[:, :2]); in11 = np.flatnonzero((r == START[0]) & (c == START[1])); in79 = np.flatnonzero((r == GOAL[0]) & (c == GOAL[1]))
nxt = np.searchsorted(in79, in11); ok = nxt < len(in79); gap = in79[nxt[ok]] - in11[ok]
# count distinct excursions: first (1,1) row after each (7,9) visit
print(f"rows in {cs(START)}: {len(in11)}; steps from a {cs(START)} row to the next {cs(GOAL)} row in the continuous run: median {np.median(gap):.0f}, p10 {np.percentile(gap, 10):.0f}, min {gap.min()}")
trips = 0; last = -1
for i in in11:
    if i > last:
        j = np.searchsorted(in79, i)
        if j == len(in79): break
        trips += 1; last = in79[j]
bfs = DIST[START][GOAL]
print(f"distinct {cs(START)} -> {cs(GOAL)} passages in the continuous run: {trips}; BFS path length {bfs} cells ~ {bfs*33} steps at 33 steps/cell")
