"""Q1 numbers: policy windows as sampler.rs:104-141 (k=20): share of real rows past the hindsight goal
(omega already behind them; W(s, omega) queried on pairs the waypoint net never trained on, whose samples
always have t <= goal, sampler.rs:154-155); frame check of goals (last row xy vs infos/goal).
Findings §1: mismatches M1 and M2, and the coordinate-frame check.

usage: slot_stats.py [--data FILE.hdf5] [--work DIR] [--out FILE]"""
import common
args = common.parse(common.parser(__doc__))
import numpy as np, h5py
from maze import *
rng = np.random.default_rng(2)
f = h5py.File(args.data, 'r'); obs = f['observations'][:]; gi = f['infos/goal'][:]
starts, stops = common.trajectories(args.data, args.work); L = stops - starts
k, K, N = 20, 30, 100000
cum = np.cumsum(L); ti = np.searchsorted(cum, rng.integers(0, cum[-1], N), side='right'); s0, s1 = starts[ti], stops[ti]
t1, t2 = rng.integers(s0, s1), rng.integers(s0, s1); st, g = np.minimum(t1, t2), np.maximum(t1, t2)
rows = np.minimum(s1 - st, k)
j = np.arange(k)[None]; real = j < rows[:, None]; row = st[:, None] + j
past = (row > g[:, None]) & real
print(f"policy windows: padded (trajectory ends inside the window) {np.mean(rows < k):.3f}; real rows past the goal row {past.sum() / real.sum():.3f}; windows with any such row {past.any(1).mean():.3f}")
print(f"real rows with row + K > goal (a K-ahead waypoint would overshoot omega) {(((row + K) > g[:, None]) & real).sum() / real.sum():.3f}")
# the paper's regime for comparison: 1000-step trajectories (antmaze), same sampling
Lr = 1000; a, b = rng.integers(0, Lr, N), rng.integers(0, Lr, N); gap = np.abs(a - b)
print(f"same sampling on 1000-step trajectories (antmaze regime): P(gap < K=30) {np.mean(gap < K):.3f}, P(gap < k=20) {np.mean(gap < k):.3f}; here P(gap<30) {np.mean((g - st) < K):.3f}, P(gap<20) {np.mean((g - st) < k):.3f}")
last = stops - 1
print(f"frame check: |obs[last,:2] - infos/goal[last]| mean {np.linalg.norm(obs[last, :2] - gi[last], axis=1).mean():.3f} max {np.linalg.norm(obs[last, :2] - gi[last], axis=1).max():.3f} (waypoint radius 0.1)")
print(f"xy range x [{obs[:,0].min():.2f},{obs[:,0].max():.2f}] y [{obs[:,1].min():.2f},{obs[:,1].max():.2f}]; gymnasium centre of {cs(START)} {center(*START)}, of {cs(GOAL)} {center(*GOAL)}")
