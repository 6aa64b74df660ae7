"""The one tracking renderer: videos and gymnasium's render() show the body, wherever it walked."""

import numpy as np

from research.envs.exo_env import EnvConfig, ExoBipedEnv, yaw
from research.envs.render import PUSH_ARROW_M_PER_N, FrameOverlay, TrackingRenderer, WalkOverlay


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


# ---- the overlay of videos: the push arrow and the text -------------------------------------

W, H = 320, 200


def _arrow_red(image: np.ndarray) -> np.ndarray:
    """Pixels of the push arrow's saturated red (nothing else in the scene is)."""
    r, g, b = (image[..., k].astype(int) for k in range(3))
    return (r > 170) & (g < 90) & (b < 90)


def _changed(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Pixels that differ by more than OSMesa's few levels between two renders of one scene."""
    return (np.abs(a.astype(int) - b.astype(int)) > 8).any(axis=-1)


def _text_box(image: np.ndarray) -> np.ndarray:
    """The corner the text is written in: its top-left quarter."""
    return image[: image.shape[0] // 2, : image.shape[1] // 2]


def _pixel(renderer: TrackingRenderer, point) -> tuple[float, float]:
    """(column, row) of a world point in the renderer's last frame (its scene's GL camera)."""
    cam = renderer.renderer.scene.camera[0]
    fwd, up = np.array(cam.forward), np.array(cam.up)
    v = np.asarray(point) - np.array(cam.pos)
    z = v @ fwd
    x, y = cam.frustum_near * (v @ np.cross(fwd, up)) / z, cam.frustum_near * (v @ up) / z
    half_w = (cam.frustum_top - cam.frustum_bottom) / 2 * W / H
    return (x - cam.frustum_center + half_w) / (2 * half_w) * W, (cam.frustum_top - y) / (cam.frustum_top - cam.frustum_bottom) * H


def _standing():
    env = ExoBipedEnv(EnvConfig(num_envs=1), seed=0)
    env.reset()
    return env, TrackingRenderer(env.physics, width=W, height=H)


def test_a_push_draws_a_red_arrow_from_its_tail_to_the_torso_and_none_without():
    env, renderer = _standing()
    force = np.array([500.0, 0.0, 0.0])  # forward: seen side-on by the tracking camera
    quiet = renderer.frame(0, overlay=FrameOverlay(time_s=0.0, command_mps=1.0))
    pushed = renderer.frame(0, overlay=FrameOverlay(time_s=0.0, command_mps=1.0, push_force_world=force))
    torso = renderer.data.xipos[env.physics.torso_id].copy()
    half = renderer.model.geom_size[renderer.model.body_geomadr[env.physics.torso_id]]
    tip = torso - np.array([np.hypot(half[0], half[1]) + 0.03, 0.0, 0.0])
    tail = tip - force * PUSH_ARROW_M_PER_N
    (tail_c, tail_r), (tip_c, tip_r) = _pixel(renderer, tail), _pixel(renderer, tip)
    renderer.close()
    below_text = np.s_[H // 2 - 30:, :]  # the arrow is at the torso's height, not in the text corner
    assert _arrow_red(quiet).sum() == 0
    red = _arrow_red(pushed)
    red[: H // 2 - 30, : W // 2] = False  # the text corner ("push 500 N" is red there)
    rows, cols = np.nonzero(red)
    assert rows.size > 100, "no arrow"
    assert abs(cols.min() - tail_c) < 8 and abs(cols.max() - tip_c) < 8, (cols.min(), cols.max(), tail_c, tip_c)
    assert abs(rows.mean() - (tail_r + tip_r) / 2) < 6
    assert _changed(pushed[below_text], quiet[below_text]).sum() > 100


def test_the_overlay_text_fills_the_top_left_corner_and_names_the_push_in_red():
    env, renderer = _standing()
    plain = renderer.frame(0)
    text = renderer.frame(0, overlay=FrameOverlay(time_s=3.04, command_mps=1.0, walked_mps=0.96))
    force = renderer.frame(0, overlay=FrameOverlay(time_s=3.04, command_mps=1.0, walked_mps=0.96,
                                                   push_force_world=np.array([0.0, 300.0, 0.0])))
    renderer.close()
    changed = _changed(text, plain)
    assert changed[: H // 4, : W // 4].mean() > 0.5  # the darkened box and its letters
    rows, cols = np.nonzero(changed)
    assert rows.max() < H // 3 and cols.max() < 0.7 * W  # nothing else moves
    white = (_text_box(text) > 230).all(axis=-1).sum()
    assert white > 150  # white letters on the darkened box
    assert _arrow_red(_text_box(text)).sum() == 0 and _arrow_red(_text_box(force)).sum() > 30  # "push 300 N"


def test_walk_overlay_reads_time_command_walked_speed_and_push_from_the_env():
    env = ExoBipedEnv(EnvConfig(num_envs=2), seed=0)
    env.reset()
    env.perturbations.add([0], 300.0, np.pi / 2, 0.5)  # from behind, 0.5-0.6 s
    ph, overlay = env.physics, WalkOverlay(env, 0)
    heading = float(yaw(ph.qpos[:1, 3:7])[0])
    ph.qvel[0, :2] = 0.0
    first = overlay()
    assert first.time_s == 0.0 and first.command_mps == env.target_speed[0] and first.push_force_world is None
    ph.state[:, 0] = 0.55  # time, s
    ph.qvel[0, :2] = 2.0 * np.array([np.cos(heading), np.sin(heading)]) + 0.7 * np.array([-np.sin(heading),
                                                                                            np.cos(heading)])
    during = overlay()
    assert abs(during.walked_mps - 1.0) < 1e-9  # forward only: the mean of 0 and 2 m/s, both within the last second
    force = during.push_force_world
    assert abs(np.linalg.norm(force) - 300.0) < 1e-9 and abs(np.arctan2(force[1], force[0]) - heading) < 1e-9
    assert ("push 300 N", True) in during.lines()
    assert ("walked 1.00 m/s (torso, 1 s mean)", False) in during.lines()
    ph.state[:, 0] = 1.8
    after = overlay()
    assert after.push_force_world is None and after.last_push == (300.0, 0.5)
    assert abs(after.walked_mps - 2.0) < 1e-9  # the t = 0 sample has left the 1 s window
    assert ("last push 300 N at 0.50 s", False) in after.lines()
    ph.state[:, 0] = 3.0
    assert overlay().last_push is None  # 2 s after the push ended
