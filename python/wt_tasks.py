"""The task registry (the Rust crate `tasks`) for the Python scripts, read from tasks.json
beside this file. Edit the registry in tasks/src/lib.rs, not the JSON:
regenerate with WT_WRITE_TASKS=1 cargo test -p tasks tasks_json."""
import json
import os

with open(os.path.join(os.path.dirname(os.path.abspath(__file__)), "tasks.json")) as _f:
    TASKS = {t["name"]: t for t in json.load(_f)}
"""Every task wt knows, by canonical name: env_id, kwargs, obs_dim, conditioning, act_dim,
max_episode_steps, success, ref_min, ref_max, split, maze (start and goal cells), frame."""


def make_env(name):
    """The task's gymnasium env with the registry's kwargs (gymnasium_robotics must be
    registered for the mazes and kitchen)."""
    import gymnasium as gym

    spec = TASKS[name]
    return gym.make(spec["env_id"], **spec["kwargs"])


def normalised_score(name, ret):
    """100 (R - ref_min) / (ref_max - ref_min): D4RL's for locomotion, 100 x success for mazes."""
    spec = TASKS[name]
    return 100.0 * (ret - spec["ref_min"]) / (spec["ref_max"] - spec["ref_min"])
