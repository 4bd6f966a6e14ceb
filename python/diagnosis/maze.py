"""Large-maze layout (docs/references.md §3) and gymnasium-robotics coordinates: cell centres, the cell
of a point, BFS cell distances and shortest paths; `grid_bfs`, the BFS over any walled maze map, and
`grid_next_cells`, the next cells of its shortest paths.

The layout is a copy of LARGE_MAZE in envs/src/maze.rs (= gymnasium_robotics.envs.maze.maps.LARGE_MAZE;
python/tasks.json names the maze but does not hold its layout). The evaluation start and goal cells,
START = (1, 1) and GOAL = (7, 9), come from python/tasks.json (task pointmaze-large) via wt_tasks."""
import numpy as np
from collections import deque

import common  # noqa: F401  (puts <repo>/python on sys.path)
from wt_tasks import TASKS

_SPEC = TASKS["pointmaze-large"]["maze"]
assert _SPEC["maze"] == "large", _SPEC
START, GOAL = tuple(_SPEC["start_cell"]), tuple(_SPEC["goal_cell"])
LARGE = np.array([[1]*12,
 [1,0,0,0,0,1,0,0,0,0,0,1],[1,0,1,1,0,1,0,1,0,1,0,1],[1,0,0,0,0,0,0,1,0,0,0,1],
 [1,0,1,1,1,1,0,1,1,1,0,1],[1,0,0,1,0,1,0,0,0,0,0,1],[1,1,0,1,0,1,0,1,0,1,1,1],
 [1,0,0,1,0,0,0,1,0,0,0,1],[1]*12])
H, W = LARGE.shape
def cs(cell): return "(%d,%d)" % tuple(cell)  # "(1,1)", as the reports print cells
def center(r, c): return np.array([c + 0.5 - W/2, H/2 - (r + 0.5)])
def cell_of(xy):
    xy = np.asarray(xy); r = np.floor(H/2 - xy[..., 1]).astype(int); c = np.floor(xy[..., 0] + W/2).astype(int)
    return np.clip(r, 0, H-1), np.clip(c, 0, W-1)
def neighbours(cell):
    r, c = cell
    return ((r+1, c), (r-1, c), (r, c+1), (r, c-1))
def grid_bfs(grid, start):
    """BFS cell distances from `start` over the free (0) cells of a walled maze map; -1 elsewhere."""
    d = np.full(grid.shape, -1); d[start] = 0; q = deque([start])
    while q:
        cell = q.popleft()
        for n in neighbours(cell):
            if grid[n] == 0 and d[n] < 0: d[n] = d[cell] + 1; q.append(n)
    return d
def grid_next_cells(d, cell):
    """The neighbours of `cell` one step nearer the goal whose BFS distances are `d`: the next cell
    of every shortest path from it (none at the goal)."""
    return [n for n in neighbours(cell) if d[n] >= 0 and d[n] == d[cell] - 1]
def bfs(r0, c0): return grid_bfs(LARGE, (r0, c0))
FREE = [(r, c) for r in range(H) for c in range(W) if LARGE[r, c] == 0]
DIST = {}  # DIST[(r,c)] -> HxW array
for r, c in FREE: DIST[(r, c)] = bfs(r, c)
def celldist(ra, ca, rb, cb):
    """BFS cell distance, vectorised; -1 where a wall cell is involved."""
    D = np.full((H, W, H, W), -1)
    for (r, c), d in DIST.items(): D[r, c] = d
    return D[ra, ca, rb, cb]
def grid_shortest_path(grid, a, b, d=None):
    """A shortest path of cells from `a` to `b` over `grid`; `d` is grid_bfs(grid, b) where known."""
    d = grid_bfs(grid, b) if d is None else d; p = [a]
    while p[-1] != b: p.append(grid_next_cells(d, p[-1])[0])
    return p
def shortest_path(a, b): return grid_shortest_path(LARGE, a, b, DIST[b])
