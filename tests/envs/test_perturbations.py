"""Pushes: momentum, where and which way they land, schedules, and bad input."""

import numpy as np
import pytest

from research.envs.exo_env import EnvConfig, ExoBipedEnv
from research.envs.perturbations import Perturbations, push_direction


def _airborne(env):
    """Lift every biped 3 m into the air at rest, so no contact acts during the push."""
    qpos = env.physics.qpos.copy()
    qpos[:, 2] += 3.0
    env.physics.set_state(np.arange(env.config.num_envs), qpos, np.zeros((env.config.num_envs, env.physics.nv)))


@pytest.mark.parametrize("direction, heading", [(np.pi / 2, 0.0), (-np.pi / 2, 0.0), (0.0, 0.0), (np.pi / 2, np.pi / 2)])
def test_a_push_gives_momentum_f_times_duration_in_the_stated_direction(direction, heading):
    env = ExoBipedEnv(EnvConfig(num_envs=1, init_joint_noise_rad=0.0, init_yaw_noise_rad=0.0))
    td = env.reset()
    _airborne(env)
    qpos = env.physics.qpos.copy()
    qpos[0, 3:7] = (np.cos(heading / 2), 0, 0, np.sin(heading / 2))
    env.physics.set_state([0], qpos, np.zeros((1, env.physics.nv)))
    force, duration = 500.0, 0.1
    env.perturbations.add([0], force, direction, start_s=0.0, duration_s=duration)
    for _ in range(7):  # 0.14 s: the push (0.1 s) and a little free flight after it
        td = env.step(td.update(env.zero_action()))["next"]
    mass = env.physics.models[0].body_mass.sum()
    com_vel = (td["com_vel"] + td["torso_linvel"]).double().numpy()[0]
    momentum = mass * com_vel[:2]
    expected = force * duration * push_direction(direction, heading)[:2]
    assert np.linalg.norm(momentum - expected) < 0.02 * force * duration


def test_direction_convention_of_fig_7():
    np.testing.assert_allclose(push_direction(np.pi / 2, 0.0), (1, 0, 0), atol=1e-12)  # pushes forward
    np.testing.assert_allclose(push_direction(-np.pi / 2, 0.0), (-1, 0, 0), atol=1e-12)  # rearward
    np.testing.assert_allclose(push_direction(0.0, 0.0), (0, 1, 0), atol=1e-12)  # lateral
    np.testing.assert_allclose(push_direction(np.pi / 2, np.pi / 2), (0, 1, 0), atol=1e-12)  # heading frame


def test_the_push_lands_at_the_torso_centre():
    """xfrc_applied acts at the torso body's COM; that COM is the torso centre site."""
    env = ExoBipedEnv(EnvConfig(num_envs=1))
    env.reset()
    model = env.physics.models[0]
    import mujoco

    data = mujoco.MjData(model)
    mujoco.mj_setState(model, data, env.physics.state[0], mujoco.mjtState.mjSTATE_FULLPHYSICS)
    mujoco.mj_forward(model, data)
    np.testing.assert_allclose(data.xipos[env.physics.torso_id], data.site("torso_center").xpos, atol=1e-12)
    # ... and a push on a walking-height biped produces no torque about that point.
    env.perturbations.add([0], 800.0, 0.3, start_s=0.0)
    force = env.perturbations.force(np.zeros(1), np.zeros(1))
    data.xfrc_applied[env.physics.torso_id, :3] = force[0]
    mujoco.mj_forward(model, data)
    assert np.abs(data.xfrc_applied[env.physics.torso_id, 3:]).max() == 0.0
    assert np.linalg.norm(force[0]) == pytest.approx(800.0)


def test_persistent_force_and_escalating_schedule():
    p = Perturbations(2)
    p.add([0], 100.0, 0.0, start_s=1.0, duration_s=20.0)
    t = lambda s: np.array([s, s])  # noqa: E731
    assert np.linalg.norm(p.force(t(0.5), np.zeros(2))[0]) == 0.0
    assert np.linalg.norm(p.force(t(10.0), np.zeros(2))[0]) == pytest.approx(100.0)
    assert np.linalg.norm(p.force(t(21.5), np.zeros(2))[0]) == 0.0
    q = Perturbations(1)
    q.add_escalating([0], direction_rad=np.pi / 2, first_n=300.0, step_n=50.0, count=4, start_s=2.0, delay_s=3.0)
    for k in range(4):
        mid = 2.0 + 3.0 * k + 0.05
        assert q.force(np.array([mid]), np.zeros(1))[0, 0] == pytest.approx(300.0 + 50.0 * k)
        assert q.force(np.array([mid + 0.1]), np.zeros(1))[0, 0] == 0.0
    q.clear()
    assert np.abs(q.force(np.array([2.05]), np.zeros(1))).max() == 0.0


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(magnitude_n=300.0, direction_rad=0.0, start_s=1.0, duration_s=-0.1), r"duration \(s\) must be > 0, got -0.1"),
        (dict(magnitude_n=-5.0, direction_rad=0.0, start_s=1.0), r"force magnitude \(N\) must be >= 0, got -5"),
        (dict(magnitude_n=5.0, direction_rad=float("nan"), start_s=1.0), "direction"),
    ],
)
def test_bad_push_is_a_clear_error(kwargs, message):
    with pytest.raises(ValueError, match=message):
        Perturbations(1).add([0], **kwargs)


def test_random_training_pushes_one_at_a_time_within_their_range():
    env = ExoBipedEnv(EnvConfig(num_envs=6, random_pushes_per_s=2.0, random_push_range_n=(100.0, 300.0)), seed=3)
    td = env.reset()
    pushed_ticks = 0
    for _ in range(150):  # 3 s
        td = env.step(td.update(env.zero_action()))["next"]
        mag = env.perturbations.active_magnitude(env.physics.time)
        assert ((mag > 0).sum(axis=1) <= 1).all()  # never two pushes at once in one env
        active = mag[mag > 0]
        assert ((active >= 100.0) & (active <= 300.0)).all()
        pushed_ticks += int((mag > 0).any(axis=1).sum())
    # about 2 pushes/s x 3 s x 6 envs = 36 pushes of 5 ticks (fewer: one at a time)
    assert 60 < pushed_ticks < 300
    with pytest.raises(ValueError, match="random pushes"):
        ExoBipedEnv(EnvConfig(num_envs=1, random_pushes_per_s=1.0, random_push_range_n=(300.0, 100.0)))


def test_a_push_sector_takes_its_share_of_the_random_pushes():
    def directions(share):
        env = ExoBipedEnv(EnvConfig(num_envs=8, random_pushes_per_s=10.0, random_push_range_n=(100.0, 300.0),
                                    random_push_sector=(1.0, 1.2), random_push_sector_share=share), seed=1)
        drawn, add = [], env.perturbations.add
        env.perturbations.add = lambda ids, magnitude, direction, start: (drawn.extend(direction),
                                                                          add(ids, magnitude, direction, start))
        td = env.reset()
        for _ in range(50):  # 1 s at 10 pushes per s and env
            td = env.step(td.update(env.zero_action()))["next"]
        return np.array(drawn)

    every = directions(1.0)
    assert every.size > 5 and ((every >= 1.0) & (every <= 1.2)).all()
    half = directions(0.5)
    inside = ((half >= 1.0) & (half <= 1.2)).mean()
    assert 0.3 < inside < 0.9  # about 0.5 + 0.5 * 0.2 / (2 pi)
    with pytest.raises(ValueError, match="push sector"):
        ExoBipedEnv(EnvConfig(num_envs=1, random_pushes_per_s=1.0, random_push_range_n=(100.0, 300.0),
                              random_push_sector=(1.2, 1.0), random_push_sector_share=0.5))
    with pytest.raises(ValueError, match="share"):
        ExoBipedEnv(EnvConfig(num_envs=1, random_push_sector_share=1.5))


def test_mass_scaled_training_pushes_give_every_stature_the_same_velocity_change():
    from research.envs.body import body_spec

    env = ExoBipedEnv(EnvConfig(num_envs=3, heights_m=(1.4, 1.8, 2.2), random_pushes_per_s=1000.0,
                                random_push_range_n=(200.0, 200.0), random_push_mass_scaled=True), seed=0)
    env.reset()
    env._random_pushes()  # at 1000 per s every env starts one on this tick
    drawn = env.perturbations.magnitude[:, -1]
    masses = np.array([body_spec(h).total_mass_kg for h in (1.4, 1.8, 2.2)])
    assert drawn == pytest.approx(200.0 * masses / masses[1])
    assert drawn[0] == pytest.approx(132.3, abs=0.1) and drawn[2] == pytest.approx(284.6, abs=0.1)
