"""Q3 (causal check): roll out a WT checkpoint (the findings used cells e263886e4514 and ee0ac91186a8)
in PointMaze_Large-v3 (800 steps, start (1,1), goal (7,9), success 0.45, as python/reference_eval.py:
batch-1 unpadded context growing to k=20, omega at every slot, Gaussian mean clipped) with different
waypoint sources:
  net     : the trained waypoint network (what WT does)
  oracle  : phi = the point 0.9 (= mean |s_{t+30}-s_t| in the data) along a BFS shortest path to the goal
  relay   : omega := point 2.0 along the BFS path (an in-distribution goal distance), phi = net(s, omega)
  short   : control, start (1,1), goal (3,3) (BFS 4 cells, in-distribution), net waypoints
A global-goal checkpoint (no waypoint network) gets phi of width 0. Episodes use seeds 1000, 1001, ...
Findings §3, the rollouts table.

usage: rollout.py --run RUN_DIR MODE [EPISODES=10] [--out FILE]"""
import common
ap = common.parser(__doc__, run=True, data=False)
ap.add_argument("mode", choices=["net", "oracle", "relay", "short"])
ap.add_argument("episodes", type=int, nargs="?", default=10)
args = common.parse(ap)
import time
import numpy as np, torch, gymnasium as gym, gymnasium_robotics
torch.set_num_threads(1); gym.register_envs(gymnasium_robotics)
from maze import *
from wt_torch import load_checkpoint
from wt_tasks import make_env
side, policy, wnet = load_checkpoint(args.run)
mode, E = args.mode, args.episodes; k = side['policy']['context']
start, goal = (START, (3, 3)) if mode == 'short' else (START, GOAL)
def along(xy, gxy, dist):
    a = tuple(int(v) for v in cell_of(xy)); pts = [xy] + [center(*c) for c in shortest_path(a, goal)[1:-1]] + [gxy]
    for p, q in zip(pts[:-1], pts[1:]):
        seg = np.linalg.norm(q - p)
        if dist <= seg: return p + (q - p) * dist / max(seg, 1e-9)
        dist -= seg
    return pts[-1]
env = make_env('pointmaze-large'); res = []
t0 = time.time()
for ep in range(E):
    obs, _ = env.reset(seed=1000 + ep, options={'reset_cell': list(start), 'goal_cell': list(goal)})
    gxy = obs['desired_goal'].astype(np.float32); S, P = [], []; ok = False; minbfs = 99
    for step in range(800):
        s = obs['observation'].astype(np.float32); S = (S + [s])[-k:]
        st = torch.tensor(np.stack(S))[None]
        om = along(s[:2], gxy, 2.0).astype(np.float32) if mode == 'relay' else gxy
        g = torch.tensor(om).expand(1, st.shape[1], -1)
        with torch.no_grad():
            if mode == 'oracle':
                P = (P + [along(s[:2], gxy, 0.9).astype(np.float32)])[-k:]; phi = torch.tensor(np.stack(P))[None]
            elif wnet is None: phi = torch.zeros(1, st.shape[1], 0)
            else: phi = wnet(st, g)
            a = policy(st, g, phi, torch.zeros(1, st.shape[1], 2))[0, -1].numpy()
        obs, r, term, trunc, info = env.step(np.clip(a, -1, 1))
        rr, cc = cell_of(obs['observation'][:2]); minbfs = min(minbfs, DIST[goal][rr, cc])
        if info.get('success'): ok = True; break
        if term or trunc: break
    res.append((ok, step + 1, int(minbfs)))
print(f"{side['slots']['variant']} {mode}: start {start} goal {goal} (BFS {DIST[goal][start]}): success {np.mean([x[0] for x in res]):.2f} over {E}; steps {[x[1] for x in res]}; closest BFS cells to goal reached {[x[2] for x in res]}; {time.time()-t0:.0f}s")
