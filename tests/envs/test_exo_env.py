"""Env contract: specs, determinism, batching, termination, targets, blow-ups, bad input."""

import numpy as np
import pytest
import torch
from tensordict import TensorDict
from torchrl.envs.utils import check_env_specs

from research.envs import rewards
from research.envs.exo_env import FALL_HEIGHT_M, EnvConfig, ExoBipedEnv


def _random_actions(env, steps, seed=0):
    """Small random joint targets around zero: the body moves but keeps standing for a while."""
    g = torch.Generator().manual_seed(seed)
    out = []
    for _ in range(steps):
        a = env.zero_action()
        a["q_target"] = 0.05 * torch.randn(a["q_target"].shape, generator=g)
        out.append(a)
    return out


def _run(env, actions):
    td = env.reset()
    obs = []
    for a in actions:
        td = env.step(td.update(a))["next"]
        obs.append(td["torso_pos"].clone())
    return torch.stack(obs), env.physics.state.copy()


def test_specs_hold():
    env = ExoBipedEnv(EnvConfig(num_envs=3, heights_m=(1.4, 1.8, 2.2)))
    check_env_specs(env)


def test_same_seed_same_trajectory_and_initial_states_are_randomized():
    actions = _random_actions(ExoBipedEnv(EnvConfig(num_envs=4)), 25)
    a, state_a = _run(ExoBipedEnv(EnvConfig(num_envs=4), seed=11), actions)
    b, state_b = _run(ExoBipedEnv(EnvConfig(num_envs=4), seed=11), actions)
    assert torch.equal(a, b) and np.array_equal(state_a, state_b)
    c, _ = _run(ExoBipedEnv(EnvConfig(num_envs=4), seed=12), actions)
    assert not torch.equal(a, c)
    env = ExoBipedEnv(EnvConfig(num_envs=4), seed=3)
    env.reset()
    joints = env.physics.qpos[:, 7:]
    assert np.ptp(joints, axis=0).min() > 0  # envs start in different poses
    assert np.abs(joints).max() <= env.config.init_joint_noise_rad + 1e-12


def test_a_batch_of_n_equals_n_batches_of_one():
    n, steps = 3, 30
    batch = ExoBipedEnv(EnvConfig(num_envs=n, heights_m=(1.5, 1.8, 2.1)), seed=5)
    td = batch.reset()
    singles = []
    for i, h in enumerate((1.5, 1.8, 2.1)):
        one = ExoBipedEnv(EnvConfig(num_envs=1, heights_m=(h,), threads=1), seed=99)
        one.reset()
        one.physics.state[0] = batch.physics.state[i]
        one.physics.sensordata[0] = batch.physics.sensordata[i]
        one.target_xy[0], one.target_speed[0] = batch.target_xy[i], batch.target_speed[i]
        singles.append(one)
    for a in _random_actions(batch, steps, seed=1):
        batch.step(td.update(a))
        for i, one in enumerate(singles):
            one.step(a[i : i + 1].clone())
    for i, one in enumerate(singles):
        assert np.array_equal(one.physics.state[0], batch.physics.state[i]), i


def test_mixed_statures_stand_with_joints_held():
    env = ExoBipedEnv(EnvConfig(num_envs=3, heights_m=(1.4, 1.8, 2.2), init_joint_noise_rad=0.0))
    td = env.reset()
    z0 = td["torso_pos"][:, 2].clone()
    for _ in range(50):
        td = env.step(td.update(env.zero_action()))["next"]
    assert (td["torso_pos"][:, 2] - z0).abs().max() < 0.02
    assert not td["done"].any()
    assert (td["contact"] == 1).all()
    assert td["contact_force"].sum(-1).numpy() == pytest.approx(
        [m.body_mass.sum() * 9.81 for m in env.physics.models], rel=0.03)
    # The contact sensor's whole force on each foot: its normal part is the touch sensor's, and
    # standing still, the two feet carry the weight with next to no net sideways force.
    grf = td["sole_grf"].reshape(3, 2, 3)
    assert torch.allclose(grf[..., 2], td["contact_force"], rtol=1e-4, atol=1e-3)
    assert grf[..., :2].sum(1).norm(dim=-1).max() < 0.03 * grf[..., 2].sum(1).min()


def test_eq28_reward_matches_hand_computation_from_the_observation():
    env = ExoBipedEnv(EnvConfig(num_envs=4, init_forward_speed_mps=(0.5, 1.0)), seed=2)
    td = env.reset()
    td = env.step(td.update(env.zero_action()))["next"]
    p = td["torso_pos"].double().numpy()
    v = td["torso_linvel"].double().numpy()
    t = env.target_xy
    vt = td["target_speed"].double().numpy()[:, 0]
    expected = (np.minimum(p[:, 2], 1.2) - ((p[:, :2] - t) ** 2).sum(-1) / (t**2).sum(-1)
                - 0.05 * (np.linalg.norm(v[:, :2], axis=-1) - vt))
    np.testing.assert_allclose(td["reward"][:, 0].numpy(), expected, rtol=1e-5, atol=1e-5)
    terms = sum(td["reward_terms", k] for k in rewards.REWARD_PRESETS["eq28"])
    torch.testing.assert_close(td["reward"], terms)


def test_fall_terminates_and_scales_with_stature():
    env = ExoBipedEnv(EnvConfig(num_envs=2, heights_m=(1.4, 2.2), init_joint_noise_rad=0.0))
    td = env.reset()
    # Lay each body flat (pitched 90 deg), torso centre 0.25 m up: below both statures'
    # fall heights (0.6 m x h / 1.8 = 0.47 and 0.73 m), above the ground.
    qpos = env.physics.qpos.copy()
    qpos[:, 2] = 0.25
    qpos[:, 3:7] = (np.cos(np.pi / 4), 0.0, np.sin(np.pi / 4), 0.0)
    assert (qpos[:, 2] < FALL_HEIGHT_M * env.scale).all()
    env.physics.set_state(np.arange(2), qpos, np.zeros((2, env.physics.nv)))
    td = env.step(td.update(env.zero_action()))["next"]
    assert td["terminated"].all() and td["done"].all() and not td["truncated"].any()


def test_passing_max_forward_terminates_and_max_steps_truncates():
    env = ExoBipedEnv(EnvConfig(num_envs=2, max_forward_m=0.01, init_forward_speed_mps=(2.0, 2.0)))
    td = env.reset()
    td = env.step(td.update(env.zero_action()))["next"]
    assert td["terminated"].all()
    env = ExoBipedEnv(EnvConfig(num_envs=2, max_episode_steps=3))
    td = env.reset()
    flags = [env.step(td.update(env.zero_action()))["next", "truncated"].all().item() for _ in range(3)]
    assert flags == [False, False, True]


def test_random_start_ages_spread_the_truncations_and_a_later_reset_starts_at_zero():
    env = ExoBipedEnv(EnvConfig(num_envs=64, max_episode_steps=1000, random_start_age=True), seed=1)
    env.reset()
    ages = env.step_count.copy()
    assert ages.min() >= 0 and ages.max() < 1000 and len(set(ages.tolist())) > 50
    env._reset(TensorDict({"_reset": torch.tensor([True] + [False] * 63)[:, None]}, batch_size=[64]))
    assert env.step_count[0] == 0 and (env.step_count[1:] == ages[1:]).all()
    plain = ExoBipedEnv(EnvConfig(num_envs=4, max_episode_steps=1000))
    plain.reset()
    assert (plain.step_count == 0).all()


def test_targets_regenerate_when_the_torso_passes_them():
    env = ExoBipedEnv(EnvConfig(num_envs=2, init_forward_speed_mps=(1.0, 1.0)), seed=4)
    td = env.reset()
    assert (env.target_xy[:, 0] >= env.physics.qpos[:, 0] + 3.0).all()  # random targets ahead
    env.target_xy[:, 0] = env.physics.qpos[:, 0] + 0.005  # just ahead: passed within a step
    old = env.target_xy.copy()
    td = env.step(td.update(env.zero_action()))["next"]
    assert (env.target_xy[:, 0] > old[:, 0] + 2.9).all()
    np.testing.assert_allclose(td["target_xy"].numpy(), env.target_xy, rtol=1e-6)


def test_held_envs_keep_their_target_speed_at_a_new_target_and_the_rest_redraw():
    cfg = dict(num_envs=64, init_forward_speed_mps=(1.0, 1.0), resample_speed_with_target=True)
    env = ExoBipedEnv(EnvConfig(**cfg, held_speed_fraction=0.5), seed=4)
    td = env.reset()
    held, before = env.speed_held.copy(), env.target_speed.copy()
    assert 16 < held.sum() < 48  # about half
    snap = env.snapshot()
    env.target_xy[:, 0] = env.physics.qpos[:, 0] + 0.005  # every target passed within a step
    env.step(td.update(env.zero_action()))
    np.testing.assert_array_equal(env.target_speed[held], before[held])
    assert (env.target_speed[~held] != before[~held]).all()
    env.restore(snap)
    np.testing.assert_array_equal(env.speed_held, held)
    # 0 (the default) draws nothing more: the same initial commands and states as without it
    a, b = ExoBipedEnv(EnvConfig(**cfg), seed=4), ExoBipedEnv(EnvConfig(**cfg, held_speed_fraction=0.0), seed=4)
    a.reset(), b.reset()
    np.testing.assert_array_equal(a.target_speed, b.target_speed)
    np.testing.assert_array_equal(a.physics.state, b.physics.state)
    assert not b.speed_held.any()


def test_held_envs_draw_from_their_own_range_and_the_rest_from_the_full_one():
    cfg = dict(num_envs=64, init_forward_speed_mps=(1.0, 1.0), resample_speed_with_target=True,
               target_speed_range_mps=(0.7, 1.3), held_speed_fraction=0.5)
    env = ExoBipedEnv(EnvConfig(**cfg, held_speed_range_mps=(1.15, 1.3)), seed=4)
    td = env.reset()
    held = env.speed_held.copy()
    assert ((env.target_speed[held] >= 1.15) & (env.target_speed[held] <= 1.3)).all()
    assert (env.target_speed[~held] < 1.15).any()  # the full range: about a quarter below 1.15
    env.target_xy[:, 0] = env.physics.qpos[:, 0] + 0.005  # every target passed within a step
    before = env.target_speed.copy()
    env.step(td.update(env.zero_action()))
    np.testing.assert_array_equal(env.target_speed[held], before[held])
    assert (env.target_speed[~held] < 1.15).any()
    # without it the held envs draw as before (no extra draw): the default's stream unchanged
    a, b = ExoBipedEnv(EnvConfig(**cfg), seed=4), ExoBipedEnv(EnvConfig(**cfg, held_speed_range_mps=None), seed=4)
    a.reset(), b.reset()
    np.testing.assert_array_equal(a.target_speed, b.target_speed)


def test_the_speed_tracking_weight_scales_its_term_and_only_it():
    terms = []
    for w in (1.0, 3.0):
        env = ExoBipedEnv(EnvConfig(num_envs=3, init_forward_speed_mps=(1.0, 1.0), reward="eq28_markov",
                                    speed_tracking_weight=w), seed=5)
        td = env.reset()
        terms.append(env.step(td.update(env.zero_action()))["next"]["reward_terms"])
    one, three = terms
    assert (one["speed_tracking"] < 0).all()
    torch.testing.assert_close(three["speed_tracking"], 3.0 * one["speed_tracking"])
    torch.testing.assert_close(three["height"], one["height"])


def test_waypoint_path_advances():
    env = ExoBipedEnv(EnvConfig(num_envs=1, path="step", init_forward_speed_mps=(1.0, 1.0)))
    td = env.reset()
    np.testing.assert_allclose(env.target_xy[0], (1.0, 0.0))
    qpos = env.physics.qpos.copy()
    qpos[0, 0] = 1.5  # past the first waypoint
    env.physics.set_state([0], qpos, env.physics.qvel.copy())
    env.step(td.update(env.zero_action()))
    np.testing.assert_allclose(env.target_xy[0], (2.0, 0.0))


def test_nan_in_one_env_is_flagged_and_reset_and_others_are_untouched():
    cfg = EnvConfig(num_envs=4)
    reference, poisoned = ExoBipedEnv(cfg, seed=8), ExoBipedEnv(cfg, seed=8)
    td_r, td_p = reference.reset(), poisoned.reset()
    actions = _random_actions(reference, 10, seed=2)
    for k, a in enumerate(actions):
        if k == 4:
            poisoned.physics.qvel[2, 7] = np.nan
        reference.step(td_r.update(a))
        out_p = poisoned.step(td_p.update(a.clone()))["next"]
        if k == 4:
            assert out_p["unstable"][:, 0].tolist() == [False, False, True, False]
            assert out_p["truncated"][2].item() and not out_p["terminated"][2].item()
            assert poisoned.unstable_count == 1
            assert out_p["reward"][2].item() == 0.0
        for key in ("torso_pos", "joint_pos", "joint_vel"):
            assert torch.isfinite(out_p[key]).all()
    others = [0, 1, 3]
    assert np.array_equal(reference.physics.state[others], poisoned.physics.state[others])
    assert not np.array_equal(reference.physics.state[2], poisoned.physics.state[2])


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(path="zigzag"), "unknown path preset 'zigzag'"),
        (dict(reward="fast"), "unknown reward preset 'fast'"),
        (dict(heights_m=(2.6,)), r"height 2.6 m is outside the supported range"),
        (dict(num_envs=2, heights_m=(1.8, 1.8, 1.8)), "heights_m has 3 entries"),
        (dict(control_hz=33.0), "not a whole divisor"),
    ],
)
def test_bad_config_is_a_clear_error(kwargs, message):
    with pytest.raises(ValueError, match=message):
        ExoBipedEnv(EnvConfig(**kwargs))


def test_a_launch_moves_the_torso_with_the_feet_planted():
    import mujoco

    from research.envs.physics import STATE_SPEC

    env = ExoBipedEnv(EnvConfig(num_envs=3, init_forward_speed_mps=(0.7, 1.3)), seed=5)
    obs = env.reset()
    for i in range(3):
        model = env.physics.models[i]
        data = mujoco.MjData(model)
        mujoco.mj_setState(model, data, env.physics.state[i], STATE_SPEC)
        mujoco.mj_forward(model, data)
        speed = np.linalg.norm(data.qvel[:2])
        assert 0.7 <= speed <= 1.3
        vel = np.zeros(6)
        for side in ("left", "right"):
            mujoco.mj_objectVelocity(model, data, mujoco.mjtObj.mjOBJ_SITE, model.site(f"{side}_sole").id, vel, 0)
            # Linear part (rotation first): no slide; a few cm/s vertically near a straight knee.
            assert np.abs(vel[3:5]).max() < 0.01 and abs(vel[5]) < 0.05, (side, vel)
    assert obs["torso_linvel"][:, 0].min() > 0.69


def test_crossed_legs_touch_and_pay_the_leg_contact_term():
    env = ExoBipedEnv(EnvConfig(num_envs=2, reward="eq28_markov_no_touch"), seed=0)
    td = env.reset()
    assert not env.physics.leg_touch.any() and (td["reward_terms", "leg_contact"] == 0).all()
    ph = env.physics
    qpos, qvel = ph.qpos.copy(), ph.qvel.copy()
    qpos[0, 7 + 2] = qpos[0, 7 + 8] = -0.26  # both hips adducted: the knees cross
    ph.set_state(np.array([0]), qpos[:1], qvel[:1])
    td = env.step(td.update(env.zero_action()))["next"]
    assert ph.leg_touch.tolist() == [True, False]
    assert td["reward_terms", "leg_contact"][:, 0].tolist() == [-rewards.LEG_CONTACT_WEIGHT, 0.0]
    terms = sum(td["reward_terms", k] for k in rewards.REWARD_PRESETS["eq28_markov_no_touch"])
    torch.testing.assert_close(td["reward"], terms)
    ph.set_state(np.array([0]), qpos[1:], qvel[1:])
    assert not ph.leg_touch.any()
