import gymnasium
import numpy as np
from gymnasium.utils.env_checker import check_env

import research.envs.gym_env  # noqa: F401  (registers ExoBiped-v0)


def test_gymnasium_make_and_env_checker():
    env = gymnasium.make("ExoBiped-v0", height_m=1.6)
    check_env(env.unwrapped, skip_render_check=True)
    obs, info = env.reset(seed=3)
    assert obs.shape == env.observation_space.shape and np.isfinite(obs).all()
    obs2, reward, terminated, truncated, info = env.step(np.zeros(36, dtype=np.float32))
    assert np.isfinite(reward) and not terminated and not truncated and "height" in info
    env.close()


def test_same_seed_same_observations():
    a, b = gymnasium.make("ExoBiped-v0"), gymnasium.make("ExoBiped-v0")
    assert np.array_equal(a.reset(seed=5)[0], b.reset(seed=5)[0])
    assert not np.array_equal(a.reset(seed=5)[0], a.reset(seed=6)[0])
