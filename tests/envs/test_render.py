"""The one tracking renderer: videos and gymnasium's render() show the body, wherever it walked."""

import numpy as np

from research.envs.exo_env import EnvConfig, ExoBipedEnv
from research.envs.render import TrackingRenderer


def _skin(image: np.ndarray) -> int:
    return int(((abs(image[..., 0].astype(int) - 200) < 40) & (image[..., 2] < 170)
                & (image[..., 0] > image[..., 2] + 30)).sum())


def test_the_tracking_camera_follows_the_torso():
    env = ExoBipedEnv(EnvConfig(num_envs=2), seed=0)
    env.reset()
    env.physics.qpos[1, 0] += 5.0  # env 1 five metres ahead (qpos is a view of the state): the camera tracks it
    renderer = TrackingRenderer(env.physics, width=160, height=120)
    near, far = renderer.frame(0), renderer.frame(1)
    renderer.close()
    assert near.shape == far.shape == (120, 160, 3)
    assert _skin(near) > 50 and _skin(far) > 50


def test_gym_render_returns_a_frame_of_the_body():
    import gymnasium

    import research.envs.gym_env  # noqa: F401  (registers ExoBiped-v0)

    env = gymnasium.make("ExoBiped-v0", render_mode="rgb_array")
    env.reset(seed=0)
    image = env.render()
    env.close()
    assert image.shape == (480, 640, 3) and _skin(image) > 200
