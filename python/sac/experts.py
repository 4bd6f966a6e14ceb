"""The environments the SAC experts train in, and the expert's actor without SB3.

- `ant-xy`: OGBench's directional task (`GymXYWrapper`: reward = the step's xy displacement
  dotted with a unit direction z, redrawn every 100 steps; the observation is the ant's without
  its xy, plus z) on Gymnasium's `Ant-v4`, whose `assets/ant.xml`, timestep (0.01) and frame skip
  (5) are those of the `AntMaze_*-v4` environments the farm evaluates in: one body for the data
  and the evaluation.
- `ogbench-ant-xy`: the same task on OGBench's own ant (`online-ant-v0`: restricted joint ranges,
  10 Hz control), its recipe unchanged, for OGBench's antmaze datasets.
- `terminate_upside_down` (an option of both ant tasks, off in OGBench's recipe): an episode also
  ends when the torso turns over (its z axis below the horizon). OGBench's healthy range
  (torso height 0.2-1.0) still counts an ant on its back as healthy (it rests at 0.27), and
  Gymnasium's ant (gear 150) trained without this turns over within 1000 steps in 9 of 10 open-arena
  episodes; AntMaze does not end an episode for it, so a turned ant is stuck there for good.
- `alive_bonus` (with `terminate_upside_down`; 0 in OGBench's recipe): added to the reward of
  every step, so that turning over costs the bonus's future too. Ant-v4's healthy reward is 1 per
  step against a forward reward in m/s; 0.05 is the same ratio in this task's reward (the
  displacement of a 0.05 s step).
- `hopper`, `walker2d`, `halfcheetah`: `*-v4`, D4RL's locomotion tasks (reference notes: v4 has
  the dynamics of D4RL's v2 data).
"""

import gymnasium as gym
import numpy as np
import torch

ENVS = ("ant-xy", "ogbench-ant-xy", "hopper", "walker2d", "halfcheetah")
LOCOMOTION = {"hopper": "Hopper-v4", "walker2d": "Walker2d-v4", "halfcheetah": "HalfCheetah-v4"}


def torso_up(qpos):
    """The z component of the ant torso's z axis, from qpos (or a state that begins with it, as
    AntMaze's observation does; [..., 3:7] is the torso's quaternion): 1 upright, below 0 on its
    back."""
    qpos = np.asarray(qpos)
    x, y = qpos[..., 4], qpos[..., 5]
    return 1.0 - 2.0 * (x * x + y * y)


class UpsideDownTerminates(gym.Wrapper):
    """Ends the episode (terminated) when the ant's torso turns over."""

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        upside_down = torso_up(self.unwrapped.data.qpos) < 0.0
        info["upside_down"] = upside_down
        return obs, reward, terminated or upside_down, truncated, info


class AliveBonus(gym.Wrapper):
    """Adds `bonus` to every step's reward."""

    def __init__(self, env, bonus):
        super().__init__(env)
        self.bonus = bonus

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        return obs, reward + self.bonus, terminated, truncated, info


def make_env(name, terminate_upside_down=False, alive_bonus=0.0):
    """The training environment `name` (one of ENVS), with its 1000-step time limit."""
    if name in LOCOMOTION:
        return gym.make(LOCOMOTION[name])
    from ogbench.online_locomotion.wrappers import GymXYWrapper

    if name == "ant-xy":
        base = gym.make("Ant-v4", max_episode_steps=1000)
    elif name == "ogbench-ant-xy":
        import ogbench.online_locomotion  # noqa: F401  (registers online-ant-v0)

        base = gym.make("online-ant-v0")
    else:
        raise SystemExit(f"unknown env `{name}`; known: {', '.join(ENVS)}")
    if terminate_upside_down:
        base = UpsideDownTerminates(base)
    env = GymXYWrapper(base, resample_interval=100)
    return AliveBonus(env, alive_bonus) if alive_bonus else env


class Actor(torch.nn.Module):
    """SB3's SAC actor as the shipped expert holds it: a 256 x 256 ReLU MLP, a Gaussian's mean
    and log std (clamped to [-20, 2] as SB3 does), squashed by tanh. `forward` is the mean's
    action (the AntMaze recipe adds its own noise); `sample` draws from the policy as D4RL's
    locomotion datasets were collected, with the log-probability they record."""

    def __init__(self, obs_dim, act_dim, hidden=(256, 256)):
        super().__init__()
        layers, width = [], obs_dim
        for h in hidden:
            layers += [torch.nn.Linear(width, h), torch.nn.ReLU()]
            width = h
        self.latent = torch.nn.Sequential(*layers)
        self.mu = torch.nn.Linear(width, act_dim)
        self.log_std = torch.nn.Linear(width, act_dim)

    def forward(self, obs):
        return torch.tanh(self.mu(self.latent(obs)))

    def sample(self, obs, generator):
        """(actions, log-probabilities) drawn with `generator` (a torch.Generator)."""
        if self.log_std is None:
            raise ValueError("this actor was saved with its mean alone and cannot sample")
        h = self.latent(obs)
        mean, log_std = self.mu(h), self.log_std(h).clamp(-20.0, 2.0)
        u = mean + log_std.exp() * torch.randn(mean.shape, generator=generator)
        logp = torch.distributions.Normal(mean, log_std.exp()).log_prob(u).sum(-1)
        a = torch.tanh(u)
        return a, logp - torch.log(1.0 - a.pow(2) + 1e-6).sum(-1)


def actor_state(model):
    """The SB3 SAC model's actor weights, renamed for `Actor`, with its sizes."""
    sd = model.actor.state_dict()
    state = {k.replace("latent_pi.", "latent."): v.clone() for k, v in sd.items()
             if k.startswith(("latent_pi.", "mu.", "log_std."))}
    obs_dim = model.observation_space.shape[0]
    act_dim = model.action_space.shape[0]
    return {"obs_dim": obs_dim, "act_dim": act_dim, "state_dict": state}


def load_actor(path):
    """A shipped expert (`torch.save` of `actor_state`), ready to act."""
    blob = torch.load(path, map_location="cpu", weights_only=True)
    actor = Actor(blob["obs_dim"], blob["act_dim"])
    if not any(k.startswith("log_std.") for k in blob["state_dict"]):
        actor.log_std = None  # saved with the mean alone: it acts, it cannot sample
    actor.load_state_dict(blob["state_dict"])
    actor.eval()
    return actor


def act(actor, obs):
    """Deterministic actions for a batch of observations (float64 in, float64 out)."""
    with torch.no_grad():
        return actor(torch.as_tensor(np.asarray(obs), dtype=torch.float32)).numpy().astype(np.float64)
