"""Shared set-up for the diagnosis scripts: repository paths, the command line (--data, --work,
--out, --run), and the dataset's trajectory split, cached as <work>/traj.npz.

Importing this module pins OpenMP to one thread and puts <repo>/python on sys.path, so that
`wt_torch` and `wt_tasks` import from this checkout."""
import argparse
import os
import sys

os.environ["OMP_NUM_THREADS"] = "1"

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(os.path.dirname(HERE))
PYTHON = os.path.join(REPO, "python")
if PYTHON not in sys.path:
    sys.path.insert(0, PYTHON)

import numpy as np  # noqa: E402

DEFAULT_DATA = os.path.join(REPO, "data", "pointmaze-large-stitch.hdf5")  # the diagnosed dataset of 4-cell segments (max_plan_cells = 4): wt data gen pointmaze --set generate.max_plan_cells=4 --set generate.max_segment_steps=400 --out data/pointmaze-large-stitch.hdf5
DEFAULT_WORK = os.path.join(REPO, "runs", "diagnosis")


class _Tee:
    """Writes to the terminal and to a file (--out)."""

    def __init__(self, stream, path):
        d = os.path.dirname(os.path.abspath(path))
        os.makedirs(d, exist_ok=True)
        self.stream, self.file = stream, open(path, "w")

    def write(self, s):
        self.stream.write(s)
        self.file.write(s)
        return len(s)

    def flush(self):
        self.stream.flush()
        self.file.flush()


def parser(doc, run=False, data=True):
    """The common arguments; run=True adds the required --run (a run or checkpoint directory),
    data=False leaves out --data and --work (for scripts that read no dataset)."""
    ap = argparse.ArgumentParser(description=doc, formatter_class=argparse.RawDescriptionHelpFormatter)
    if data:
        ap.add_argument("--data", default=DEFAULT_DATA, help="D4RL-style HDF5 dataset (default: %(default)s)")
        ap.add_argument("--work", default=DEFAULT_WORK, help="cache directory for traj.npz (default: %(default)s)")
    ap.add_argument("--out", help="also write the printed report to this file")
    if run:
        ap.add_argument("--run", required=True, help="run directory (or its checkpoint/ directory) of a WT checkpoint")
    return ap


def parse(ap):
    args = ap.parse_args()
    if getattr(args, "data", None) and not os.path.isfile(args.data):
        ap.error(f"--data {args.data}: no such file (`wt run` or scripts/main.sh generates the default)")
    if args.out:
        sys.stdout = _Tee(sys.stdout, args.out)
    return args


def split(f):
    """(starts, stops) of the trajectories of an open HDF5 file, as datasets/src/trajectories.rs:
    a trajectory ends at a row with terminals | timeouts; the tail after the last end is dropped."""
    ends = f["terminals"][:] | f["timeouts"][:]
    e = np.flatnonzero(ends)
    return np.r_[0, e[:-1] + 1], e + 1


def trajectories(data, work):
    """(starts, stops) of the dataset's trajectories, read from <work>/traj.npz when it was made from
    this very file (path, size, mtime), else computed with split() and written there."""
    import h5py

    path = os.path.join(work, "traj.npz")
    st = os.stat(data)
    key = f"{os.path.abspath(data)}|{st.st_size}|{st.st_mtime_ns}"
    if os.path.exists(path):
        tr = np.load(path)
        if "source" in tr.files and str(tr["source"]) == key:
            return tr["starts"], tr["stops"]
    with h5py.File(data, "r") as f:
        starts, stops = split(f)
    os.makedirs(work, exist_ok=True)
    tmp = os.path.join(work, f"traj.{os.getpid()}.tmp.npz")
    np.savez(tmp, starts=starts, stops=stops, source=np.array(key))
    os.replace(tmp, path)
    return starts, stops
