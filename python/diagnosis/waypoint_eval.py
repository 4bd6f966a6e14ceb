"""Q3: a trained goal-waypoint network (the findings used cell e263886e4514, WT, seed 0).
(A) RMSE on training-distribution pairs vs trivial predictors (sampling as sampler.rs:147-158).
(B) predicted waypoints with near (hindsight) vs far (eval goal (7,9)) omega on dataset states.
(C) states along the shortest path (1,1)->(7,9) with omega = centre of (7,9).
(D) per free cell, omega = (7,9): where the waypoints land (wall / closer / same / farther cell).
Findings §3: the RMSE table (A), the near-vs-far waypoint table (B), and the per-cell paragraph (C, D).

usage: waypoint_eval.py --run RUN_DIR [--data FILE.hdf5] [--work DIR] [--out FILE]"""
import common
args = common.parse(common.parser(__doc__, run=True))
import numpy as np, h5py, torch
torch.set_num_threads(1)
from maze import *
from wt_torch import load_checkpoint
side, policy, wnet = load_checkpoint(args.run)
K = side['waypoint']['horizon']; print("checkpoint step", side['step'], "K", K, "dims", side['waypoint']['dims'], "recorded held-out RMSE", side['waypoint']['val_rmse'])
f = h5py.File(args.data, 'r'); obs = f['observations'][:]
starts, stops = common.trajectories(args.data, args.work); L = stops - starts
rng = np.random.default_rng(1)
def W(s, g):
    with torch.no_grad(): return wnet(torch.tensor(s, dtype=torch.float32), torch.tensor(g, dtype=torch.float32)).numpy()

def best_cos(xy, dl, a, b, gxy):
    """cos between dl and the direction to the best next cell on ANY shortest path (ties counted)."""
    if a == b: tgts = [gxy]
    else: tgts = [center(*n) for n in grid_next_cells(DIST[b], a)]
    n = np.linalg.norm(dl) + 1e-9
    return max(float(dl @ (t - xy)) / (n * (np.linalg.norm(t - xy) + 1e-9)) for t in tgts)
def rmse(p, y): return float(np.sqrt(((p - y) ** 2).mean()))
# (A)
N = 20000; cum = np.cumsum(L); ti = np.searchsorted(cum, rng.integers(0, cum[-1], N), side='right')
s0, s1 = starts[ti], stops[ti]; t1, t2 = rng.integers(s0, s1), rng.integers(s0, s1); t, g = np.minimum(t1, t2), np.maximum(t1, t2)
lab = obs[np.minimum(t + K, s1 - 1), :2]; S, G = obs[t], obs[g, :2]
pred = W(S, G); xy = S[:, :2]
d = G - xy; nd = np.linalg.norm(d, axis=1, keepdims=True) + 1e-9
straight = xy + d / nd * np.minimum(nd, 0.9)
constv = xy + 0.01 * K * S[:, 2:]        # dt = 0.01 s per step (|dxy| 0.033 at |v| 3.3)
print("\n(A) RMSE per coordinate on %d pairs from ALL trajectories (90%% were training; the run's held-out RMSE is above)" % N)
for name, p in [("waypoint net", pred), ("stay put s_t[:2]", xy), ("0.9 cell straight toward omega", straight), ("constant velocity s + 0.3 v", constv), ("omega itself", G)]:
    print(f"   {name:34s} {rmse(p, lab):.3f}")
near = (g - t) >= K
print("   split: gap>=K (label before omega) n=%d: net %.3f stay %.3f | gap<K (label past omega) n=%d: net %.3f stay %.3f" % (near.sum(), rmse(pred[near], lab[near]), rmse(xy[near], lab[near]), (~near).sum(), rmse(pred[~near], lab[~near]), rmse(xy[~near], lab[~near])))
# (B)
def stats(S, Gm, tag):
    xy = S[:, :2]; p = W(S, Gm); dlt = p - xy; m = np.linalg.norm(dlt, axis=1)
    tg = Gm - xy; cos_goal = (dlt * tg).sum(1) / (m * np.linalg.norm(tg, axis=1) + 1e-9)
    r, c = cell_of(xy); gr, gc = cell_of(Gm)
    # direction to the next cell on the BFS path to omega's cell
    cos_next = np.array([best_cos(xy[i], dlt[i], (int(r[i]), int(c[i])), (int(gr[i]), int(gc[i])), Gm[i]) for i in range(len(xy))])
    pr, pc = cell_of(p); inwall = LARGE[pr, pc] == 1
    bfs_gain = celldist(r, c, gr, gc) - celldist(pr, pc, gr, gc)  # cells of BFS progress (walls -> garbage, excluded)
    ok = ~inwall
    print(f"   {tag:38s} |w-s| mean {m.mean():.3f} median {np.median(m):.3f} | cos(w-s, omega-s) mean {cos_goal.mean():+.2f} | cos(w-s, next BFS cell) mean {cos_next.mean():+.2f} | waypoint in wall {inwall.mean():.3f} | BFS cells gained mean {bfs_gain[ok].mean():+.2f}")
    return m, cos_goal, cos_next
print("\n(B) dataset states (random rows of all trajectories)")
idx = rng.integers(0, stops[-1], 5000)
Sx = obs[idx]
tidx = np.searchsorted(stops, idx, side='right')  # trajectory of each row
gi = np.array([rng.integers(i, stops[k]) for i, k in zip(idx, tidx)])
stats(Sx, obs[gi, :2], "omega = own hindsight goal (near)")
G79 = np.tile(center(*GOAL), (len(idx), 1)).astype(np.float32)
r, c = cell_of(Sx[:, :2]); bd = celldist(r, c, np.full_like(r, GOAL[0]), np.full_like(c, GOAL[1]))
stats(Sx, G79, f"omega = eval goal {cs(GOAL)}, all states")
for lo, hi in [(0, 2), (3, 4), (5, 8), (9, 16)]:
    m = (bd >= lo) & (bd <= hi)
    stats(Sx[m], G79[m], f"omega={cs(GOAL)}, BFS {lo}-{hi} cells away n={m.sum()}")
# (C)
print(f"\n(C) shortest path {cs(START)}->{cs(GOAL)}, omega = centre{cs(GOAL)}; state = cell centre, v = 0 (and a dataset state in that cell, real v)")
path = shortest_path(START, GOAL); g79 = center(*GOAL)
print("   cell    BFS  w - s (v=0)        |w-s|  cos_goal cos_next w_cell   | dataset-state mean |w-s| cos_next (n=50)")
ocell = cell_of(obs[:, :2])
for i, cell in enumerate(path):
    s = np.r_[center(*cell), 0, 0][None].astype(np.float32); w = W(s, g79[None].astype(np.float32))[0]; dl = w - s[0, :2]
    cg = dl @ (g79 - s[0, :2]) / (np.linalg.norm(dl) * np.linalg.norm(g79 - s[0, :2]) + 1e-9)
    cn = best_cos(s[0, :2], dl, cell, GOAL, g79)
    wr, wc = cell_of(w)
    rows = np.flatnonzero((ocell[0] == cell[0]) & (ocell[1] == cell[1]))[:50]
    S2 = obs[rows]; w2 = W(S2, np.tile(g79, (len(rows), 1)).astype(np.float32)); d2 = w2 - S2[:, :2]
    cn2 = np.mean([best_cos(S2[j, :2], d2[j], cell, GOAL, g79) for j in range(len(rows))])
    print(f"   {str(cell):8s} {DIST[START][GOAL]-i:3d}  ({dl[0]:+.2f},{dl[1]:+.2f})  {np.linalg.norm(dl):.2f}   {cg:+.2f}    {cn:+.2f}   {(int(wr),int(wc))}{' WALL' if LARGE[wr,wc] else '     '} | {np.linalg.norm(d2,axis=1).mean():.2f}  {cn2:+.2f}")

# (D) per cell, omega = (7,9), 50 dataset states per cell: where does the waypoint land?
print(f"\n(D) omega = centre{cs(GOAL)}; per free cell, 50 dataset states: share of waypoints landing in a WALL cell / in a free cell CLOSER (BFS) to {cs(GOAL)} / same cell / farther")
print(f"    cell: wall% closer% same% farther%  (BFS distance to {cs(GOAL)})")
tot = np.zeros(4); line = []
for (rr, cc) in FREE:
    rows = np.flatnonzero((ocell[0] == rr) & (ocell[1] == cc))[:50]
    S2 = obs[rows]; w2 = W(S2, np.tile(g79, (len(rows), 1)).astype(np.float32)); pr, pc = cell_of(w2)
    wall = LARGE[pr, pc] == 1; dd = np.where(wall, 99, DIST[GOAL][pr, pc]); d0 = DIST[GOAL][rr, cc]
    v = np.array([wall.mean(), ((dd < d0) & ~wall).mean(), (dd == d0).mean() if d0 else 0, ((dd > d0) & ~wall).mean()]) if d0 else np.array([wall.mean(), 0, (~wall).mean(), 0])
    tot += v / len(FREE)
    line.append(f"({rr},{cc}) {100*v[0]:3.0f} {100*v[1]:3.0f} {100*v[2]:3.0f} {100*v[3]:3.0f} [{d0}]")
for i in range(0, len(line), 4): print("    " + " | ".join(line[i:i+4]))
print("    mean over cells: wall %.0f%%, closer %.0f%%, same %.0f%%, farther %.0f%%" % tuple(100 * tot))
