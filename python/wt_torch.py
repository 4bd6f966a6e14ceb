"""The wt networks in PyTorch, built from a wt checkpoint alone.

Mirrors learner/src/model/{policy,waypoint}.rs parameter for parameter (the safetensors keys are
the Rust VarStore paths), so `load_checkpoint(dir)` gives modules that compute what the Rust
model computes. Used by the parity test and by `wt bench train` (python/bench_train.py).
"""
import json
import math
import os

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F


class WaypointNet(nn.Module):
    """out = residual + MLP(cat(s, omega)); residual = s[..., :out] or omega."""

    def __init__(self, dims):
        super().__init__()
        self.dims = dims
        width = dims["obs_dim"] + dims["target_dim"]
        self.layers = nn.ModuleList()
        for _ in range(dims["layers"]):
            self.layers.append(nn.Linear(width, dims["hidden"]))
            width = dims["hidden"]
        self.out = nn.Linear(width, dims["out_dim"])

    def forward(self, states, targets):
        x = torch.cat([states, targets], -1)
        for layer in self.layers:
            x = F.relu(layer(x))
        if self.dims["residual"] == "state_prefix":
            residual = states[..., : self.dims["out_dim"]]
        else:
            residual = targets
        return residual + self.out(x)


class Attention(nn.Module):
    def __init__(self, c, dropout):
        super().__init__()
        self.query, self.key, self.value, self.proj = (nn.Linear(c, c) for _ in range(4))
        self.dropout = dropout

    def forward(self, x, bias, heads, rows=None):
        """Queries at `rows` (a slice; default all) of x against every row of x; `bias` is 0
        where a query may attend and -inf where it may not (the Rust `positions_and_bias`)."""
        b, s, c = x.shape
        split = lambda t: t.view(b, t.shape[1], heads, c // heads).transpose(1, 2)
        q = split(self.query(x if rows is None else x[:, rows]))
        k, v = split(self.key(x)), split(self.value(x))
        att = (q @ k.transpose(-2, -1)) * (1.0 / math.sqrt(c // heads))
        att = (att + bias).softmax(-1)
        att = F.dropout(att, self.dropout, self.training)
        y = (att @ v).transpose(1, 2).contiguous().view(b, q.shape[2], c)
        return F.dropout(self.proj(y), self.dropout, self.training)


class Mlp(nn.Module):
    def __init__(self, c):
        super().__init__()
        self.fc = nn.Linear(c, 4 * c)
        self.proj = nn.Linear(4 * c, c)


class Block(nn.Module):
    def __init__(self, c, dropout):
        super().__init__()
        self.ln1 = nn.LayerNorm(c)
        self.attn = Attention(c, dropout)
        self.ln2 = nn.LayerNorm(c)
        self.mlp = Mlp(c)
        self.dropout = dropout

    def forward(self, x, bias, heads):
        x = x + self.attn(self.ln1(x), bias, heads)
        h = self.mlp.proj(F.gelu(self.mlp.fc(self.ln2(x))))
        return x + F.dropout(h, self.dropout, self.training)


class Policy(nn.Module):
    """The Waypoint Transformer policy; forward returns Gaussian means for every slot."""

    def __init__(self, dims, dropout):
        super().__init__()
        self.dims = dims
        c = dims["embed"]
        token_in = dims["obs_dim"] + dims["target_dim"] + dims["waypoint_dim"]
        positions = 2 * (dims["context"] + 1) if dims["action_tokens"] else dims["context"] + 1
        self.embed = nn.Linear(token_in, c)
        if dims["action_tokens"]:
            self.action_embed = nn.Linear(dims["act_dim"], c)
        self.pos_emb = nn.Parameter(torch.zeros(1, positions, c))
        self.blocks = nn.ModuleList(Block(c, dropout) for _ in range(dims["layers"]))
        self.ln_f = nn.LayerNorm(c)
        self.head1 = nn.Linear(c, dims["head"][0])
        self.head2 = nn.Linear(dims["head"][0], dims["head"][1])
        self.mean = nn.Linear(dims["head"][1], dims["act_dim"])
        self.log_std = nn.Parameter(torch.zeros(dims["act_dim"]))

    def forward(self, states, targets, waypoints, actions, lengths=None, last_only=False):
        """Gaussian means [B, T, act]; with `last_only`, the last slot's [B, act] as the Rust
        `forward_last` computes it: the last block past its keys and values, and the head, on
        the last state token only (exact: the other outputs feed nothing)."""
        b, t, _ = states.shape
        c = self.dims["embed"]
        x = torch.tanh(self.embed(torch.cat([states, targets, waypoints], -1)))
        per_step = 1
        if self.dims["action_tokens"]:
            a = torch.tanh(self.action_embed(actions))
            x = torch.stack([x, a], 2).view(b, 2 * t, c)
            per_step = 2
        s = x.shape[1]
        blocked = torch.ones(s, s, dtype=torch.bool).triu(1)
        if lengths is None:
            x = x + self.pos_emb[:, :s]
            blocked = blocked.view(1, 1, s, s)
        else:
            pad = (t - lengths) * per_step
            slot = torch.arange(s).view(1, s)
            pos = (slot - pad.view(b, 1)).clamp_min(0)
            x = x + self.pos_emb[0][pos]
            key_pad = slot < pad.view(b, 1)
            eye = torch.eye(s, dtype=torch.bool)
            blocked = ((blocked.view(1, s, s) | key_pad.view(b, 1, s)) & ~eye).view(b, 1, s, s)
        bias = torch.zeros(blocked.shape).masked_fill(blocked, float("-inf"))
        heads = self.dims["heads"]
        for block in self.blocks[:-1] if last_only else self.blocks:
            x = block(x, bias, heads)
        if last_only:
            q, blk = s - per_step, self.blocks[-1]
            rows = slice(q, q + 1)
            x_last = x[:, rows] + blk.attn(blk.ln1(x), bias[..., rows, :], heads, rows)
            x_last = x_last + blk.mlp.proj(F.gelu(blk.mlp.fc(blk.ln2(x_last))))
            return self.mean(F.relu(self.head2(torch.tanh(self.head1(self.ln_f(x_last[:, 0]))))))
        if per_step == 2:
            x = x.view(b, t, 2, c)[:, :, 0]
        return self.mean(F.relu(self.head2(torch.tanh(self.head1(self.ln_f(x))))))

    def nll(self, mean, actions, mask):
        dist = torch.distributions.Normal(mean, self.log_std.exp())
        logp = dist.log_prob(actions).sum(-1)
        return -(logp * mask).sum() / mask.sum().clamp_min(1.0)


def reward_omega(sidecar, score):
    """The initial omega of a reward checkpoint for a target normalised score, as the reference
    evaluation builds it: return R from the D4RL refs, ARTG = R / T, CRTG = R / C."""
    task, variant = sidecar["task"], sidecar["slots"]["variant"]
    ret = task["ref_min"] + (task["ref_max"] - task["ref_min"]) * score / 100.0
    artg, crtg = ret / task["max_episode_steps"], ret / sidecar["reward_scale"]["crtg_divisor"]
    return {"waypoint_net": [artg, crtg], "constant_artg": [artg]}.get(variant, [crtg])


def zeroed_goal_entries(sidecar):
    """The goal entries a checkpoint was trained without, as a slice (`policy.goal_robot = "zero"`:
    kitchen's robot joints; empty for the reference's goals and for older checkpoints)."""
    z = sidecar["slots"].get("zeroed_goal_entries") or {"start": 0, "end": 0}
    return slice(z["start"], z["end"])


class Contexts:
    """n left-padded k-step contexts of one policy, kept as the farm keeps them: a new state
    shifts its context left by one, a restarted context starts empty (its padding masked out),
    and a state's waypoint is computed once, when it arrives. The evaluation scripts' one copy
    of this bookkeeping; `rows` is an index array or `slice(None)` (all)."""

    def __init__(self, policy, waypoint, dims, n, zeroed=slice(0, 0)):
        """`zeroed`: the goal entries the checkpoint was trained without ([`zeroed_goal_entries`])."""
        self.policy, self.waypoint, self.k, self.act_dim = policy, waypoint, dims["context"], dims["act_dim"]
        self.zeroed = zeroed
        self.states = np.zeros((n, self.k, dims["obs_dim"]), np.float32)
        self.phis = np.zeros((n, self.k, dims["waypoint_dim"]), np.float32)
        self.lengths = np.zeros(n, np.int64)

    def restart(self, rows):
        self.lengths[rows], self.states[rows], self.phis[rows] = 0, 0, 0

    def act(self, rows, obs, omega, full_forward=False):
        """Appends the states `obs` to the contexts `rows` and returns the policy's mean actions
        for them under targets `omega` (one row each, held along the context)."""
        states, phis = np.roll(self.states[rows], -1, axis=1), np.roll(self.phis[rows], -1, axis=1)
        states[:, -1] = obs
        lengths = np.minimum(self.lengths[rows] + 1, self.k)
        with torch.no_grad():
            g = torch.from_numpy(np.array(omega, dtype=np.float32))
            g[:, self.zeroed] = 0.0
            if self.waypoint is not None:
                phis[:, -1] = self.waypoint(torch.from_numpy(states[:, -1]), g).numpy()
            m = len(states)
            ctx = (torch.from_numpy(states), g[:, None].expand(m, self.k, -1), torch.from_numpy(phis),
                   torch.zeros(m, self.k, self.act_dim))
            if full_forward:
                mean = self.policy(*ctx, lengths=torch.from_numpy(lengths))[:, -1]
            else:
                mean = self.policy(*ctx, lengths=torch.from_numpy(lengths), last_only=True)
        self.states[rows], self.phis[rows], self.lengths[rows] = states, phis, lengths
        return mean.numpy()


def _load_prefixed(module, path, prefix):
    from safetensors.torch import load_file

    tensors = load_file(path)
    state = {k[len(prefix) :]: v for k, v in tensors.items() if k.startswith(prefix)}
    module.load_state_dict(state, strict=True)


def load_checkpoint(directory):
    """(sidecar dict, Policy, WaypointNet or None) from a checkpoint or run directory."""
    if not os.path.exists(os.path.join(directory, "checkpoint.json")):
        directory = os.path.join(directory, "checkpoint")
    with open(os.path.join(directory, "checkpoint.json")) as f:
        sidecar = json.load(f)
    if sidecar["format_version"] != 1:
        raise ValueError(f"{directory}: checkpoint format {sidecar['format_version']}, this script reads 1")
    policy = Policy(sidecar["policy"], sidecar["policy_dropout"])
    _load_prefixed(policy, os.path.join(directory, "policy.safetensors"), "policy.")
    waypoint = None
    if sidecar.get("waypoint"):
        waypoint = WaypointNet(sidecar["waypoint"]["dims"])
        _load_prefixed(waypoint, os.path.join(directory, "waypoint.safetensors"), "waypoint.")
    return sidecar, policy.eval(), waypoint.eval() if waypoint else None
