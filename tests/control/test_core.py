"""The composed core controller: one batched call, valid commands, both variants, resets."""

import numpy as np
import pytest
import torch

from research.control.core import CONTROLLERS, CoreController, load_params
from research.control.gait import DOUBLE
from research.envs.exo_env import EnvConfig, ExoBipedEnv
from research.envs.mjcf import JOINTS


@pytest.fixture(scope="module")
def rollout():
    env = ExoBipedEnv(EnvConfig(num_envs=3, heights_m=(1.6, 1.8, 2.0), init_forward_speed_mps=(1.0, 1.0)), seed=1)
    ctrl = CoreController([1.6, 1.8, 2.0], load_params("core-clipped"))
    obs = env.reset()
    state = ctrl.initial_state(obs)
    out = []
    for _ in range(15):
        action, state, raw = ctrl(obs, state)
        out.append((action, raw))
        obs = env.step(obs.update(action))["next"]
    return out, state


def test_commands_are_finite_and_within_the_action_spec(rollout):
    steps, _ = rollout
    env = ExoBipedEnv(EnvConfig(num_envs=3))
    for action, _ in steps:
        for key in ("q_target", "qd_target", "tau_ff", "kp", "kd"):
            assert action[key].shape == (3, 12) and torch.isfinite(action[key]).all(), key
        assert env.action_spec.is_in(action.select("q_target", "qd_target", "tau_ff", "kp", "kd"))


def test_the_gait_leaves_double_support_and_the_swing_leg_gets_eq_26_targets(rollout):
    steps, state = rollout
    phases = torch.stack([raw["phase"] for _, raw in steps])
    assert (phases[0] == DOUBLE).all() and (phases != DOUBLE).any(dim=0).all()
    targets = torch.stack([raw["foot_target"] for _, raw in steps])
    assert torch.isfinite(targets).all() and targets[..., 0].abs().max() > 0.05


def test_stance_hips_are_torque_controlled(rollout):
    steps, _ = rollout
    action, raw = steps[-1]
    stance = raw["stance"]
    for i in range(3):
        hips = slice(6 * int(stance[i]) + 1, 6 * int(stance[i]) + 3)  # hip_y, hip_x
        assert (action["kp"][i, hips] == 0).all()
    limits = torch.tensor([j.torque_limit_nm for j in JOINTS] * 2)
    assert (action["tau_ff"].abs() <= limits + 1e-4).all()


def test_unknown_controller_is_a_clear_error():
    with pytest.raises(ValueError, match="unknown controller 'pid'; choose one of core-clipped, raw-core"):
        load_params("pid")
    assert CONTROLLERS == ("core-clipped", "raw-core")
    assert load_params("core-clipped").clip and not load_params("raw-core").clip


def test_reset_where_restores_only_the_masked_envs(rollout):
    _, state = rollout
    env = ExoBipedEnv(EnvConfig(num_envs=3))
    ctrl = CoreController([1.8] * 3)
    obs = env.reset()
    fresh = ctrl.reset_where(state, torch.tensor([True, False, False]), obs)
    assert fresh.gait.phase[0] == DOUBLE and fresh.gait.steps[0] == 0
    assert fresh.gait.steps[1] == state.gait.steps[1]
    np.testing.assert_array_equal(fresh.q_des[0].numpy(), obs["joint_pos"][0].double().numpy())
