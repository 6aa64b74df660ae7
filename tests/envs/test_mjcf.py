"""The simulation model compiles, stands, senses and respects its limits at every stature."""

import mujoco
import numpy as np
import pytest

from research.envs.body import body_spec
from research.envs.mjcf import JOINT_NAMES, JOINTS, actuator_controls, build_mjcf, default_gains, load_model

HEIGHTS = (1.3, 1.4, 1.8, 2.2, 2.3)


@pytest.mark.parametrize("height", HEIGHTS)
def test_stands_for_one_second_with_joints_held_at_zero(height):
    model = load_model(height)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    z0 = data.qpos[2]
    assert z0 == pytest.approx(body_spec(height).standing_torso_height_m + 0.001, abs=1e-12)
    zs = []
    kp, kd = (np.array(g) for g in default_gains())
    zero = np.zeros(len(JOINT_NAMES))
    for _ in range(int(1.0 / model.opt.timestep)):
        data.ctrl[:] = actuator_controls(zero, zero, zero, kp, kd)  # hold zero, default gains
        mujoco.mj_step(model, data)
        zs.append(data.qpos[2])
    assert np.all(np.isfinite(data.qpos)) and np.all(np.isfinite(data.qvel))
    assert np.max(np.abs(np.array(zs) - z0)) < 0.02
    assert np.abs(data.qpos[7:]).max() < 0.02  # joints stay near zero
    # Both soles carry the weight: touch sensors sum to m g.
    weight = mujoco.mj_getTotalmass(model) * 9.81
    touch = data.sensor("left_touch").data[0] + data.sensor("right_touch").data[0]
    assert touch == pytest.approx(weight, rel=0.02)


def test_angles_are_radians_and_ranges_are_full_human_range():
    model = load_model(1.8)
    knee = model.joint("left_knee").range
    assert knee[1] == pytest.approx(np.deg2rad(135))  # degrees would give 2.36 deg
    for name in JOINT_NAMES:
        lo, hi = model.joint(name).range
        assert lo <= 0.0 <= hi and hi - lo > np.deg2rad(45), name


def test_commanded_pd_law_and_torque_limit():
    model = load_model(1.8)
    data = mujoco.MjData(model)
    knee = JOINT_NAMES.index("left_knee")
    dof = model.joint("left_knee").dofadr[0]
    n = len(JOINT_NAMES)
    q_t, qd_t, tau, kp, kd = (np.zeros(n) for _ in range(5))
    data.qpos[7 + knee], data.qvel[6 + knee] = 0.3, -0.5
    q_t[knee], qd_t[knee], tau[knee], kp[knee], kd[knee] = 0.4, 0.2, 7.0, 300.0, 20.0
    data.ctrl[:] = actuator_controls(q_t, qd_t, tau, kp, kd)
    mujoco.mj_forward(model, data)
    expected = 300.0 * (0.4 - 0.3) + 20.0 * (0.2 - (-0.5)) + 7.0
    assert data.qfrc_actuator[dof] == pytest.approx(expected, rel=1e-12)
    # Zero gains: a pure torque.
    data.ctrl[:] = actuator_controls(q_t, qd_t, tau, 0 * kp, 0 * kd)
    mujoco.mj_forward(model, data)
    assert data.qfrc_actuator[dof] == pytest.approx(7.0, rel=1e-12)
    # The sum is clamped to the joint's torque limit.
    limit = next(j for j in JOINTS if j.name == "knee").torque_limit_nm
    q_t[knee], kp[knee], tau[knee] = 2.0, 5000.0, limit
    data.ctrl[:] = actuator_controls(q_t, qd_t, tau, kp, kd)
    mujoco.mj_forward(model, data)
    assert data.qfrc_actuator[dof] == pytest.approx(limit, rel=1e-9)


def test_sensors_and_sites_are_present():
    model = load_model(1.8)
    for name in ("left_touch", "right_touch", "torso_quat", "torso_gyro", "torso_linvel", "com_pos", "com_vel"):
        assert mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SENSOR, name) >= 0, name
    for name in ("torso_center", "left_sole", "right_sole", "imu"):
        assert mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, name) >= 0, name
    assert model.nu == 3 * len(JOINT_NAMES)
    assert model.opt.timestep == 0.002


def test_com_sensor_is_the_whole_body_com():
    model = load_model(1.8)
    data = mujoco.MjData(model)
    data.qpos[7:] = np.random.default_rng(1).uniform(-0.3, 0.3, 12)
    mujoco.mj_forward(model, data)
    manual = (model.body_mass[:, None] * data.xipos).sum(0) / model.body_mass.sum()
    np.testing.assert_allclose(data.sensor("com_pos").data, manual, atol=1e-12)


def test_kinematic_variant_has_no_free_joint_and_same_bodies():
    kin = mujoco.MjModel.from_xml_string(build_mjcf(1.8, free_joint=False))
    sim = load_model(1.8)
    assert kin.nq == 12 and sim.nq == 19
    np.testing.assert_allclose(kin.body_mass, sim.body_mass)


def test_exoskeleton_boxes_touch_the_other_leg_but_not_the_ground():
    model = load_model(1.8)
    floor = model.geom("floor")
    for side, other in (("left", "right"), ("right", "left")):
        exo = model.geom(f"{side}_exo_shank")
        assert not (floor.contype & exo.conaffinity or exo.contype & floor.conaffinity)
        leg = model.geom(f"{other}_shank")
        assert exo.contype & leg.conaffinity or leg.contype & exo.conaffinity
        foot = model.geom(f"{side}_foot")
        assert foot.contype & floor.conaffinity or floor.contype & foot.conaffinity


def test_a_payload_adds_exactly_its_mass_to_the_backpack_of_the_simulated_model():
    import math

    from research.envs.exo_env import EnvConfig, ExoBipedEnv

    def masses(model):
        return float(model.body_subtreemass[0]), float(model.body("backpack").mass[0])

    for payload in (10.0, 17.25, 50.0):
        (total, pack), (loaded_total, loaded_pack) = masses(load_model(1.8)), masses(load_model(1.8, payload))
        assert loaded_total - total == pytest.approx(payload, abs=1e-9)
        assert loaded_pack - pack == pytest.approx(payload, abs=1e-9)
    env = ExoBipedEnv(EnvConfig(num_envs=2, heights_m=(1.6, 2.0), payload_kg=20.0))
    for h, model in zip((1.6, 2.0), env.physics.models):
        assert masses(model)[0] - masses(load_model(h))[0] == pytest.approx(20.0, abs=1e-9)
    env.close()
    for bad in (-1.0, math.nan, 50.01):
        with pytest.raises(ValueError, match=r"^payload .* kg is outside the supported range \[0, 50\] kg$"):
            ExoBipedEnv(EnvConfig(num_envs=1, payload_kg=bad))


def test_random_payloads_give_each_env_its_own_load_and_leave_the_other_draws_alone():
    import numpy as np

    from research.envs.exo_env import EnvConfig, ExoBipedEnv

    cfg = EnvConfig(num_envs=6, heights_m=(1.8,), random_payload_kg=(0.0, 20.0))
    env = ExoBipedEnv(cfg, seed=3)
    base = float(load_model(1.8).body_subtreemass[0])
    added = np.array([float(m.body_subtreemass[0]) - base for m in env.physics.models])
    np.testing.assert_allclose(added, env.payload_kg, atol=1e-9)
    assert ((0.0 <= added) & (added <= 20.0)).all() and len(set(added.round(6))) > 1
    assert np.allclose(env.payload_kg * 2, np.round(env.payload_kg * 2))  # 0.5 kg steps
    np.testing.assert_array_equal(ExoBipedEnv(cfg, seed=3).payload_kg, env.payload_kg)  # from the seed
    # The loads come from a stream of their own: the resets draw as without them.
    plain = ExoBipedEnv(EnvConfig(num_envs=6, heights_m=(1.8,)), seed=3)
    env.reset(), plain.reset()
    np.testing.assert_array_equal(env.physics.qpos[:, 7:], plain.physics.qpos[:, 7:])
    for e in (env, plain):
        e.close()
    with pytest.raises(ValueError, match="random_payload_kg must satisfy"):
        ExoBipedEnv(EnvConfig(num_envs=1, random_payload_kg=(5.0, 1.0)))
    with pytest.raises(ValueError, match="outside the supported range"):
        ExoBipedEnv(EnvConfig(num_envs=1, payload_kg=40.0, random_payload_kg=(0.0, 20.0)))
