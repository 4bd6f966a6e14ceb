"""A small D4RL-layout file of random-action rollouts of a locomotion task, for benchmarks that
need a checkpoint of that task's sizes (throughput does not depend on what it learned).

usage: random_rollouts.py TASK OUT.hdf5 STEPS"""
import os
import sys

import h5py
import numpy as np

from wt_tasks import make_env


def main():
    task, out, steps = sys.argv[1], sys.argv[2], int(sys.argv[3])
    env = make_env(task)
    rng = np.random.default_rng(0)
    obs, _ = env.reset(seed=0)
    cols = {k: [] for k in ("observations", "actions", "rewards", "terminals", "timeouts")}
    for _ in range(steps):
        action = rng.uniform(-1.0, 1.0, env.action_space.shape).astype(np.float32)
        nxt, reward, term, trunc, _ = env.step(action)
        for k, v in zip(cols, (obs, action, reward, term, trunc)):
            cols[k].append(v)
        obs = env.reset()[0] if term or trunc else nxt
    cols["timeouts"][-1] = True  # the last rollout ends the file
    tmp = f"{out}.tmp-{os.getpid()}"
    with h5py.File(tmp, "w") as f:
        for k, v in cols.items():
            dtype = bool if k in ("terminals", "timeouts") else np.float32
            f.create_dataset(k, data=np.asarray(v, dtype))
        f.attrs["wt_task"] = task
    os.replace(tmp, out)


if __name__ == "__main__":
    main()
