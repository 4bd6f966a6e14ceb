"""Ships a SAC run of python/sac/train_sac.py in the repository, finished or still training: for
locomotion, what `wt data collect` needs to remake the rollout datasets (expert, medium,
medium-expert) row for row and the medium-replay dataset itself, which comes from the replay
buffer (hundreds of MB, not committed); for an ant, the expert `wt data gen antmaze` reads; and,
while the run trains, what resumes it on a machine that lost it.

  ship.py --run RUN [--data data] [--medium-step STEP]

writes
- `<data>/experts/<env>/`: `state.json` and `snapshots.csv`; then
  - for a finished run, `actor.pt` (the final policy); an ant's is also `<data>/experts/<env>.pt`,
    where `wt data gen antmaze` looks for it;
  - for a run still training, `model.zip` (SB3's model with its optimisers, not its buffer): a copy
    of the directory resumes with `train_sac.py ENV --out COPY --steps N --resume --refill 100000`;
  - locomotion, once the run has crossed a third of D4RL's expert return (collect.py's `medium_snapshot`),
    the medium snapshot (`snapshots/step-N.pt`): a run directory that `wt data collect --run`
    reads for every kind but medium-replay;
- `<data>/<env>-medium-replay.hdf5`, once the medium snapshot is known: collect.py's
  medium-replay without `next_observations` (wt does not read it; within a trajectory it is the
  next row's observation), half the file. Kept as it is where it exists for the same medium step,
  so that a run shipped again (or resumed from a refilled buffer, which cannot remake it) leaves
  it alone.
Prints each file's SHA-256.
"""

import argparse
import glob
import json
import os
import shutil
import sys

import h5py

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
import d4rl_write  # noqa: E402
from collect import MediumUndecided, dataset_provenance, medium_snapshot, replay_prefix, run_state  # noqa: E402
from experts import LOCOMOTION  # noqa: E402
from train_sac import atomic  # noqa: E402


def shipped_medium_step(path):
    """The medium step a shipped medium-replay file was cut at, or None if there is none."""
    if not os.path.exists(path):
        return None
    with h5py.File(path, "r") as f:
        return json.loads(f.attrs["wt_generator"])["medium_step"]


def medium_or_none(run, env, step):
    """collect.py's medium snapshot, or None while the run has not crossed a third of D4RL's expert."""
    try:
        return medium_snapshot(run, env, step)
    except MediumUndecided as undecided:
        print(f"no medium snapshot yet: {undecided}", file=sys.stderr)
        return None


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--run", required=True, help="a run directory of python/sac/train_sac.py")
    p.add_argument("--data", default="data", help="the repository's data/ folder")
    p.add_argument("--medium-step", type=int)
    a = p.parse_args()
    state = run_state(a.run, locomotion=False)
    env = state["env"]
    finished = os.path.exists(os.path.join(a.run, "actor.pt"))
    if not finished and not os.path.exists(os.path.join(a.run, "model.zip")):
        sys.exit(f"{a.run}: neither actor.pt (a finished run) nor model.zip (a run training) to ship")
    medium = medium_or_none(a.run, env, a.medium_step) if env in LOCOMOTION else None
    shipped = os.path.join(a.data, "experts", env)
    os.makedirs(os.path.join(shipped, "snapshots"), exist_ok=True)
    names = ["state.json", "snapshots.csv", "actor.pt" if finished else "model.zip"]
    if medium:
        names.append(os.path.relpath(medium[1], a.run))
    # What the run no longer needs: a finished run's model, snapshots other than the medium one.
    for stale in glob.glob(os.path.join(shipped, "model.zip")) + glob.glob(os.path.join(shipped, "snapshots", "*.pt")):
        if os.path.relpath(stale, shipped) not in names:
            os.remove(stale)
    written = []
    for name in names:
        out = os.path.join(shipped, name)
        atomic(out, lambda tmp: shutil.copyfile(os.path.join(a.run, name), tmp))
        written.append(out)
    if finished and env not in LOCOMOTION:
        expert = os.path.join(a.data, "experts", f"{env}.pt")
        atomic(expert, lambda tmp: shutil.copyfile(os.path.join(a.run, "actor.pt"), tmp))
        written.append(expert)
    replay = os.path.join(a.data, f"{env}-medium-replay.hdf5")
    if medium and shipped_medium_step(replay) == medium[0]:
        print(f"{replay}: kept (cut at the same medium step, {medium[0]})")
        written.append(replay)
    elif medium:
        cols = replay_prefix(a.run, state, medium[0])
        del cols["next_observations"]
        d4rl_write.write(replay, cols, {"wt_task": env, "wt_generator": dict(
            dataset_provenance(state, "medium-replay", 0, medium[0]), shipped_without=["next_observations"])})
        written.append(replay)
    for path in written:
        print(f"{d4rl_write.sha256(path)}  {path}")


if __name__ == "__main__":
    main()
