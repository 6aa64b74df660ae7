import numpy as np
import pytest

from research.envs import commands


def test_speeds_and_targets_are_in_range():
    rng = np.random.default_rng(0)
    v = commands.sample_target_speed(rng, 1000)
    assert v.min() >= 0.7 and v.max() <= 1.3 and v.std() > 0.1
    torso = np.array([[2.0, -1.0]] * 500)
    t = commands.sample_targets(rng, torso)
    ahead, side = t[:, 0] - 2.0, t[:, 1] + 1.0
    assert ahead.min() >= 3.0 and ahead.max() <= 6.0 and np.abs(side).max() <= 1.5


def test_paths_of_fig_10():
    step = commands.waypoint_path("step")
    assert step[0].tolist() == [1.0, 0.0] and step[-1, 1] == 1.0
    assert set(np.unique(step[:, 1])) == {0.0, 1.0}
    for name, wavelength in commands.PATH_WAVELENGTHS_M.items():
        path = commands.waypoint_path(name)
        assert np.all(np.diff(path[:, 0]) > 0) and np.abs(path[:, 1]).max() <= 1.0 + 1e-12
        # zero crossings every half wavelength
        assert path[np.isclose(path[:, 0], wavelength / 2), 1] == pytest.approx(0.0, abs=1e-12)


def test_unknown_path_names_the_choices():
    with pytest.raises(ValueError, match="unknown path preset .spiral.; choose one of straight, step, low_frequency"):
        commands.waypoint_path("spiral")


def test_straight_path_and_lookahead_targets():
    from research.envs.exo_env import EnvConfig, ExoBipedEnv

    straight = commands.waypoint_path("straight")
    assert (straight[:, 1] == 0).all() and straight[-1, 0] == commands.STRAIGHT_LENGTH_M
    env = ExoBipedEnv(EnvConfig(num_envs=1, path="step", path_lookahead_m=3.0))
    env.reset()
    np.testing.assert_allclose(env.target_xy[0], (4.0, 0.0))  # the first waypoint more than 3 m ahead
    env.close()
