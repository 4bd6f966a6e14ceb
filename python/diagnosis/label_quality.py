"""How informative is the K-step label s_{t+K} about the way to omega = s_g, under the split segments
(what training uses) vs the same run cut into 1000-step chunks (a continuing, D4RL/antmaze-like regime)?
Label progress = BFS cells(cell(s_t) -> cell(s_g)) - BFS cells(cell(s_{t+K}) -> cell(s_g)); 1 step ~ 0.9 cell.
Findings §2, "Label quality".

usage: label_quality.py [--data FILE.hdf5] [--work DIR] [--out FILE]"""
import common
args = common.parse(common.parser(__doc__))
import numpy as np, h5py
from maze import *
rng = np.random.default_rng(3)
f = h5py.File(args.data, 'r'); obs = f['observations'][:]
r, c = cell_of(obs[:, :2])
starts, stops = common.trajectories(args.data, args.work)
def run(starts, stops, tag, K=30, N=100000):
    L = stops - starts; cum = np.cumsum(L); ti = np.searchsorted(cum, rng.integers(0, cum[-1], N), side='right')
    s0, s1 = starts[ti], stops[ti]; a, b = rng.integers(s0, s1), rng.integers(s0, s1); t, g = np.minimum(a, b), np.maximum(a, b)
    lab = np.minimum(t + K, s1 - 1)
    d0 = celldist(r[t], c[t], r[g], c[g]); d1 = celldist(r[lab], c[lab], r[g], c[g]); prog = d0 - d1
    print(f"{tag}: goal BFS distance mean {d0.mean():.1f}")
    for lo, hi in [(1, 2), (3, 4), (5, 8), (9, 20)]:
        m = (d0 >= lo) & (d0 <= hi)
        if m.sum() > 100:
            print(f"   goal {lo}-{hi} cells (share {m.mean():.3f}): label progress mean {prog[m].mean():+.2f} cells; share closer {np.mean(prog[m] > 0):.2f}, same {np.mean(prog[m] == 0):.2f}, farther {np.mean(prog[m] < 0):.2f}")
run(starts, stops, "split segments (training)")
n = stops[-1]; ch = np.arange(0, n - 999, 1000)
run(ch, ch + 1000, "same run in 1000-step chunks (continuing regime)")
