"""Writes a small local Minari dataset with the real `minari` DataCollector (no network), for
the Minari reader's test and for benchmark checkpoints (uniform random actions; `antmaze-large`
gives benches/farm.sh an AntMaze checkpoint). usage: make_minari_dataset.py ROOT EPISODES SEED
[pointmaze|antmaze|antmaze-large]
Prints JSON with the dataset directory and what the reader must find in it (for antmaze the
first state as D4RL lays it out: achieved_goal ++ observation)."""
import json
import os
import sys

from wt_tasks import TASKS


def main():
    root, episodes, seed = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
    kind = sys.argv[4] if len(sys.argv) > 4 else "pointmaze"
    # Short episodes keep the fixture small; the env ids are the registry's.
    task, steps_max, name = {"pointmaze": ("pointmaze-umaze", 40, "pointmaze/umaze-wttest-v0"), "antmaze": ("antmaze-umaze", 15, "antmaze/umaze-wttest-v0"), "antmaze-large": ("antmaze-large", 15, "antmaze/large-wttest-v0")}[kind]
    env_id = TASKS[task]["env_id"]
    os.environ["MINARI_DATASETS_PATH"] = root
    import gymnasium as gym
    import gymnasium_robotics
    import minari
    import numpy as np

    gym.register_envs(gymnasium_robotics)
    env = minari.DataCollector(gym.make(env_id, max_episode_steps=steps_max))
    act_dim = env.action_space.shape[0]
    rng = np.random.default_rng(seed)
    steps, actions_sum, first_obs = 0, 0.0, None
    for ep in range(episodes):
        obs, _ = env.reset(seed=seed + ep)
        if first_obs is None:
            first_obs = (np.concatenate([obs["achieved_goal"], obs["observation"]]) if kind.startswith("antmaze") else obs["observation"]).tolist()
        done = False
        while not done:
            a = rng.uniform(-1, 1, size=act_dim).astype(np.float32)
            obs, _, term, trunc, _ = env.step(a)
            steps += 1
            actions_sum += float(a.sum())
            done = term or trunc
    dataset_id = name
    env.create_dataset(dataset_id=dataset_id, algorithm_name="uniform-random", author="wt tests", author_email="wt@example.invalid", code_permalink="https://example.invalid/wt")
    directory = os.path.join(root, *name.split("/"))
    print(json.dumps({"dir": directory, "steps": steps, "episodes": episodes, "actions_sum": actions_sum, "first_obs": first_obs}))


if __name__ == "__main__":
    main()
