"""Q2: trajectory lengths, hindsight-goal distances, speed, K=30 reach, start->goal coverage, cell coverage.
Trajectories split as datasets/src/trajectories.rs (terminals|timeouts, tail dropped).
Hindsight sampling as learner/src/sampler.rs:118-121 / 151-158 (length-proportional trajectory,
two uniform times, t=min, goal=max; label row min(t+K, end-1)).
Findings §2, the data table (and the coverage maps).

usage: data_stats.py [--data FILE.hdf5] [--work DIR] [--out FILE]
Writes the trajectory split to <work>/traj.npz (common.trajectories), as the other scripts do when it is missing."""
import common
args = common.parse(common.parser(__doc__))
import numpy as np, h5py
from maze import *
rng = np.random.default_rng(0)
f = h5py.File(args.data, 'r')
obs = f['observations'][:]; ends = f['terminals'][:] | f['timeouts'][:]; goal_info = f['infos/goal'][:]
rew = f['rewards'][:]
starts, stops = common.trajectories(args.data, args.work)
L = stops - starts
print(f"rows {len(obs)}, trajectories {len(L)}, dropped tail {len(obs) - stops[-1]}")
print("length: min %d p10 %d p25 %d median %d mean %.1f p75 %d p90 %d max %d" % (L.min(), *np.percentile(L, [10, 25]), np.median(L), L.mean(), *np.percentile(L, [75, 90]), L.max()))
print("length histogram:", np.histogram(L, bins=[0, 25, 50, 75, 100, 150, 200, 300, 399, 401])[0].tolist(), "(bins 0,25,50,75,100,150,200,300,399,401)")
print("segments hitting max_segment_steps=400:", int((L == 400).sum()))
r, c = cell_of(obs[:, :2])
print("rows whose xy is in a wall cell:", int((LARGE[r, c] == 1).sum()))
# per-trajectory start->end cell distance and max cell distance from the start
se = celldist(r[starts], c[starts], r[stops - 1], c[stops - 1])
maxd = np.array([celldist(np.full(l, r[s]), np.full(l, c[s]), r[s:t], c[s:t]).max() for s, t, l in zip(starts, stops, L)])
print("BFS cells start->end of trajectory: hist", np.bincount(np.maximum(se, 0)).tolist(), "; max over trajectory of BFS from start: hist", np.bincount(maxd).tolist())
# speed
v = np.linalg.norm(obs[:, 2:], axis=1)
step = np.linalg.norm(obs[1:, :2] - obs[:-1, :2], axis=1); same = ~ends[:-1]
step = step[same]
print("speed |v| mean %.3f median %.3f p90 %.3f; |dxy| per step mean %.4f median %.4f p90 %.4f" % (v.mean(), np.median(v), np.percentile(v, 90), step.mean(), np.median(step), np.percentile(step, 90)))
# steps per cell: trajectory length / BFS cells travelled start->end (for segments that reached their goal)
reached = np.array([rew[t - 1] > 0 for t in stops])
ok = reached & (se > 0)
print("reached goal: %d / %d; steps per BFS cell start->end (reached, se>0): mean %.1f median %.1f" % (reached.sum(), len(L), (L[ok] / se[ok]).mean(), np.median(L[ok] / se[ok])))
for d in range(1, 6):
    m = ok & (se == d)
    if m.any(): print(f"   segments with start->end {d} cells: n={m.sum()}, length median {np.median(L[m]):.0f}, mean {L[m].mean():.1f}")
# hindsight sampling
N = 200000
cum = np.cumsum(L); ti = np.searchsorted(cum, rng.integers(0, cum[-1], N), side='right')
s0, s1 = starts[ti], stops[ti]
t1 = rng.integers(s0, s1); t2 = rng.integers(s0, s1); t = np.minimum(t1, t2); g = np.maximum(t1, t2)
gap = g - t
cd = celldist(r[t], c[t], r[g], c[g]); eu = np.linalg.norm(obs[g, :2] - obs[t, :2], axis=1)
print("\nhindsight goal (policy & waypoint net): gap steps mean %.1f median %.0f p90 %.0f p99 %.0f max %d" % (gap.mean(), np.median(gap), *np.percentile(gap, [90, 99]), gap.max()))
print("   BFS cells s_t -> goal: hist", np.bincount(cd).tolist(), " share <=2: %.3f" % (cd <= 2).mean())
print("   euclid |goal - s_t| mean %.2f p90 %.2f p99 %.2f max %.2f" % (eu.mean(), *np.percentile(eu, [90, 99]), eu.max()))
K = 30
lab = np.minimum(t + K, s1 - 1); clamped = (t + K > s1 - 1)
cdK = celldist(r[t], c[t], r[lab], c[lab]); euK = np.linalg.norm(obs[lab, :2] - obs[t, :2], axis=1)
print(f"\nwaypoint labels K={K}: clamped at trajectory end {clamped.mean():.3f}; label == goal-row-or-beyond (t+K >= goal) {(t + K >= g).mean():.3f}")
print("   |s_lab - s_t| mean %.3f median %.3f p90 %.3f; BFS cells hist %s" % (euK.mean(), np.median(euK), np.percentile(euK, 90), np.bincount(cdK).tolist()))
unc = ~clamped
print("   unclamped only: |s_{t+30} - s_t| mean %.3f median %.3f; cells hist %s" % (euK[unc].mean(), np.median(euK[unc]), np.bincount(cdK[unc]).tolist()))
# label vs goal: how often the label IS the goal position region
print("   |label - omega| mean %.3f; share of samples with |label-omega| < 0.2: %.3f" % (np.linalg.norm(obs[lab, :2] - obs[g, :2], axis=1).mean(), (np.linalg.norm(obs[lab, :2] - obs[g, :2], axis=1) < 0.2).mean()))
# eval start/goal
ds = DIST[START][GOAL]
print(f"\neval {cs(START)}->{cs(GOAL)}: BFS {ds} cells, euclid {np.linalg.norm(center(*START) - center(*GOAL)):.2f}; path {shortest_path(START, GOAL)}")
visits_both = 0; maxd_traj = maxd.max()
for s, tt in zip(starts, stops):
    cells = set(zip(r[s:tt], c[s:tt]))
    visits_both += (START in cells) and (GOAL in cells)
print(f"trajectories visiting both {cs(START)} and {cs(GOAL)}: {visits_both}; largest BFS span inside any trajectory: {maxd_traj}; share of hindsight pairs with BFS >= {ds}: {(cd >= ds).mean():.4f}")
print("share of hindsight pairs with BFS >= 6: %.4f, >= 8: %.4f" % ((cd >= 6).mean(), (cd >= 8).mean()))
# coverage
rows_map = np.zeros((H, W), int); np.add.at(rows_map, (r, c), 1)
traj_map = np.zeros((H, W), int)
for s, tt in zip(starts, stops):
    for rc in set(zip(r[s:tt], c[s:tt])): traj_map[rc] += 1
start_map = np.zeros((H, W), int); np.add.at(start_map, (r[starts], c[starts]), 1)
goalcell_map = np.zeros((H, W), int); gr, gc = cell_of(goal_info[stops - 1]); np.add.at(goalcell_map, (gr, gc), 1)
def show(name, m):
    print(f"\n{name} (rows 0..8, cols 0..11; '#' wall)")
    for i in range(H): print(" ".join("    #" if LARGE[i, j] else f"{m[i, j]:5d}" for j in range(W)))
show("rows per cell", rows_map); show("trajectories passing through each cell", traj_map); show("segment goal cells (infos/goal of last row)", goalcell_map)
show(f"BFS distance from {cs(START)}", DIST[START])
# omega at eval vs training goals: share of hindsight goals in the eval goal cell
in_start = (r[t] == START[0]) & (c[t] == START[1])
print(f"\nshare of hindsight goals in cell {cs(GOAL)}: %.4f; share of states in {cs(START)}: %.4f" % (((r[g] == GOAL[0]) & (c[g] == GOAL[1])).mean(), in_start.mean()))
print(f"given s_t in cell {cs(START)}: BFS to hindsight goal hist", np.bincount(cd[in_start]).tolist())
