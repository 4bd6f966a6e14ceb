"""Parity check: rebuild a wt checkpoint in PyTorch (python/wt_torch.py) from the checkpoint
alone, run it on the inputs the Rust side saved, and compare with the Rust outputs.

usage: check_parity.py CHECKPOINT_DIR IO.safetensors TOLERANCE
Prints JSON {"max_abs_diff": {...}}; exits 1 when any difference exceeds TOLERANCE."""
import json
import sys

import torch
from safetensors.torch import load_file

from wt_torch import load_checkpoint


def main():
    ckpt, io_path, tol = sys.argv[1], sys.argv[2], float(sys.argv[3])
    torch.set_num_threads(1)
    _, policy, waypoint = load_checkpoint(ckpt)
    io = load_file(io_path)
    diffs = {}
    with torch.no_grad():
        if waypoint is not None:
            out = waypoint(io["wp_states"], io["wp_targets"])
            diffs["waypoint"] = (out - io["wp_out"]).abs().max().item()
        args = (io["states"], io["targets"], io["waypoints"], io["actions"])
        diffs["policy_slots"] = (policy(*args) - io["mean_slots"]).abs().max().item()
        diffs["policy_left_padded"] = (policy(*args, lengths=io["lengths"]) - io["mean_padded"]).abs().max().item()
        last = policy(*args, lengths=io["lengths"], last_only=True)
        diffs["policy_last_only"] = (last - io["mean_padded"][:, -1]).abs().max().item()
        diffs["log_std"] = (policy.log_std - io["log_std"]).abs().max().item()
    print(json.dumps({"max_abs_diff": diffs, "tolerance": tol}))
    sys.exit(0 if all(v <= tol for v in diffs.values()) else 1)


if __name__ == "__main__":
    main()
