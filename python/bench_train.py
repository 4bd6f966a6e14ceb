"""PyTorch side of `wt bench train`: the same policy (and frozen waypoint network) and the same
step as learner::train::policy_step, timed. Argument: one JSON object (see app/src/bench/train.rs).
Prints JSON {"torch": version, "step_s": [...]}. Random inputs of the batch's shapes stand in
for sampled windows: this side times the compute of a step only."""
import json
import sys
import time

import torch

from wt_torch import Policy, WaypointNet


def main():
    spec = json.loads(sys.argv[1])
    torch.set_num_threads(spec["threads"])
    torch.set_num_interop_threads(spec["threads"])
    torch.manual_seed(spec["seed"])
    d = spec["policy"]
    policy = Policy(d, spec["dropout"]).train()
    waypoint = WaypointNet(spec["waypoint"]).eval() if spec["waypoint"] else None
    if waypoint:
        waypoint.requires_grad_(False)
    opt = torch.optim.Adam(policy.parameters(), lr=spec["lr"])
    b, k = spec["batch"], d["context"]
    times = []
    for i in range(spec["warmup"] + spec["steps"]):
        states = torch.randn(b, k, d["obs_dim"])
        targets = torch.randn(b, k, d["target_dim"])
        actions = torch.randn(b, k, d["act_dim"]).clamp(-1, 1)
        mask = torch.ones(b, k)
        t0 = time.perf_counter()
        if waypoint:
            with torch.no_grad():
                waypoints = waypoint(states, targets)
        else:
            waypoints = torch.zeros(b, k, d["waypoint_dim"])
        mean = policy(states, targets, waypoints, actions)
        loss = policy.nll(mean, actions, mask)
        opt.zero_grad()
        loss.backward()
        opt.step()
        loss.item()
        if i >= spec["warmup"]:
            times.append(time.perf_counter() - t0)
    print(json.dumps({"torch": torch.__version__, "step_s": times}))


if __name__ == "__main__":
    main()
