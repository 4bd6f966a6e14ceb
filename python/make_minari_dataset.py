"""Writes a small local Minari dataset with the real `minari` DataCollector (no network), for
the Minari reader's test. usage: make_minari_dataset.py ROOT EPISODES SEED
Prints JSON with the dataset directory and what the reader must find in it."""
import json
import os
import sys


def main():
    root, episodes, seed = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
    os.environ["MINARI_DATASETS_PATH"] = root
    import gymnasium as gym
    import gymnasium_robotics
    import minari
    import numpy as np

    gym.register_envs(gymnasium_robotics)
    env = minari.DataCollector(gym.make("PointMaze_UMaze-v3", max_episode_steps=40))
    rng = np.random.default_rng(seed)
    steps, actions_sum, first_obs = 0, 0.0, None
    for ep in range(episodes):
        obs, _ = env.reset(seed=seed + ep)
        if first_obs is None:
            first_obs = obs["observation"].tolist()
        done = False
        while not done:
            a = rng.uniform(-1, 1, size=2).astype(np.float32)
            obs, _, term, trunc, _ = env.step(a)
            steps += 1
            actions_sum += float(a.sum())
            done = term or trunc
    dataset_id = "pointmaze/umaze-wttest-v0"
    env.create_dataset(dataset_id=dataset_id, algorithm_name="uniform-random", author="wt tests", author_email="wt@example.invalid", code_permalink="https://example.invalid/wt")
    directory = os.path.join(root, "pointmaze", "umaze-wttest-v0")
    print(json.dumps({"dir": directory, "steps": steps, "episodes": episodes, "actions_sum": actions_sum, "first_obs": first_obs}))


if __name__ == "__main__":
    main()
