"""Counterfactual: retrain the goal waypoint network (cpu-preset size: 256 x 3, residual s[:2], K=30, MSE,
Adam 1e-3, batch 256, 3000 steps, sampling as sampler.rs:147-158) on (a) the split segments, as training did,
(b) the same continuous run cut into 1000-step chunks (hindsight goals cross segment boundaries). Then:
far-goal (omega = (7,9)) waypoint quality on dataset states, and rollouts of the EXISTING WT policy
of --run (the findings used cell e263886e4514) with the retrained network swapped in (EPISODES each, (1,1)->(7,9)).
Findings §3, the last two rows of the rollouts table ("W retrained on ...") and suggestion 2.

usage: retrain_wnet.py --run RUN_DIR [--episodes 10] [--data FILE.hdf5] [--work DIR] [--out FILE]"""
import common
ap = common.parser(__doc__, run=True)
ap.add_argument("--episodes", type=int, default=10, help="rollouts per retrained network (default: %(default)s)")
args = common.parse(ap)
import time
import numpy as np, h5py, torch, gymnasium as gym, gymnasium_robotics
torch.set_num_threads(1); torch.manual_seed(0); gym.register_envs(gymnasium_robotics)
from maze import *
from wt_torch import load_checkpoint, WaypointNet
from wt_tasks import make_env
side, policy, wnet0 = load_checkpoint(args.run)
f = h5py.File(args.data, 'r'); obs = f['observations'][:]; O = torch.tensor(obs)
starts, stops = common.trajectories(args.data, args.work); rng = np.random.default_rng(4)
def train(starts, stops, K=30, steps=3000, B=256):
    net = WaypointNet(side['waypoint']['dims']); opt = torch.optim.Adam(net.parameters(), 1e-3)
    L = stops - starts; cum = np.cumsum(L)
    for _ in range(steps):
        ti = np.searchsorted(cum, rng.integers(0, cum[-1], B), side='right'); s0, s1 = starts[ti], stops[ti]
        a, b = rng.integers(s0, s1), rng.integers(s0, s1); t, g = np.minimum(a, b), np.maximum(a, b)
        loss = ((net(O[t], O[g, :2]) - O[np.minimum(t + K, s1 - 1), :2]) ** 2).mean()
        opt.zero_grad(); loss.backward(); opt.step()
    return net.eval()
ocell = cell_of(obs[:, :2]); g79 = center(*GOAL).astype(np.float32)
def quality(net, tag):
    tot = np.zeros(3)
    for (rr, cc) in FREE:
        if (rr, cc) == GOAL: continue
        rows = np.flatnonzero((ocell[0] == rr) & (ocell[1] == cc))[:50]
        with torch.no_grad(): w = net(O[rows], torch.tensor(np.tile(g79, (len(rows), 1)))).numpy()
        pr, pc = cell_of(w); wall = LARGE[pr, pc] == 1; dd = DIST[GOAL][pr, pc]; d0 = DIST[GOAL][rr, cc]
        tot += np.array([wall.mean(), ((dd < d0) & ~wall).mean(), ((dd >= d0) & ~wall).mean()]) / (len(FREE) - 1)
    print(f"   {tag:34s} omega={cs(GOAL)}, 50 states per free cell: waypoint in wall {100*tot[0]:.0f}%, closer cell {100*tot[1]:.0f}%, same/farther {100*tot[2]:.0f}%")
def rollouts(net, tag, E=args.episodes):
    env = make_env('pointmaze-large'); res = []
    for ep in range(E):
        o, _ = env.reset(seed=1000 + ep, options={'reset_cell': list(START), 'goal_cell': list(GOAL)}); gxy = o['desired_goal'].astype(np.float32); S = []; ok = False; best = 99
        for step in range(800):
            S = (S + [o['observation'].astype(np.float32)])[-20:]; st = torch.tensor(np.stack(S))[None]; g = torch.tensor(gxy).expand(1, st.shape[1], -1)
            with torch.no_grad(): a = policy(st, g, net(st, g), torch.zeros(1, st.shape[1], 2))[0, -1].numpy()
            o, _, term, trunc, info = env.step(np.clip(a, -1, 1)); rr, cc = cell_of(o['observation'][:2]); best = min(best, int(DIST[GOAL][rr, cc]))
            if info.get('success'): ok = True; break
            if term or trunc: break
        res.append((ok, best))
    print(f"   {tag:34s} rollouts {cs(START)}->{cs(GOAL)}: success {np.mean([x[0] for x in res]):.1f} over {E}; closest BFS to goal {[x[1] for x in res]}")
t0 = time.time()
quality(wnet0, "checkpoint's network")
na = train(starts, stops); quality(na, "retrained, split segments")
n = stops[-1]; ch = np.arange(0, n - 999, 1000)
nb = train(ch, ch + 1000); quality(nb, "retrained, 1000-step chunks")
print(f"   (training {time.time()-t0:.0f}s)")
rollouts(na, "retrained, split segments"); rollouts(nb, "retrained, 1000-step chunks")
print(f"   total {time.time()-t0:.0f}s")
