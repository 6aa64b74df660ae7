"""The path follower: the walking heading turns towards the target, rate-limited."""

import math

import numpy as np
import pytest
import torch
from tensordict import TensorDict

from research.analysis.walking import start_trials, trial_loop
from research.control.steering import SteerToTarget, steer_heading, with_heading


def _obs(torso_xy, target_xy):
    n = len(torso_xy)
    pos = torch.zeros(n, 3)
    pos[:, :2] = torch.tensor(torso_xy, dtype=torch.float32)
    return TensorDict({"torso_pos": pos, "target_xy": torch.tensor(target_xy, dtype=torch.float32)}, batch_size=[n])


def test_heading_turns_towards_the_bearing_at_most_the_rate_limit():
    obs = _obs([(0.0, 0.0), (1.0, 1.0), (0.0, 0.0)], [(1.0, 1.0), (1.0, 3.0), (-1.0, 0.01)])
    heading = torch.tensor([math.pi / 4 - 0.001, 0.0, 3.0], dtype=torch.float64)
    out = steer_heading(obs, heading, max_step_rad=0.01)
    assert out[0].item() == pytest.approx(math.pi / 4, abs=1e-6)  # within the step: reaches the bearing
    assert out[1].item() == pytest.approx(0.01)  # bearing +pi/2: one limited step left
    # bearing ~ +pi (just above): the short way round from 3.0 is up, not down through 0
    assert out[2].item() == pytest.approx(3.01)


def test_with_heading_reaches_the_core_state_inside_a_layer_state():
    from research.algos.residual import ResidualLayer

    env, ctrl, obs = start_trials("core-clipped", [1.8], [1.0])
    layer = ResidualLayer([1.8])
    for state in (ctrl.initial_state(obs), layer.initial_state(obs)):
        new = with_heading(state, torch.tensor([0.3]))
        assert new.heading.tolist() == pytest.approx([0.3]) and new.heading.dtype == state.heading.dtype
    env.close()


def test_a_steered_trial_wraps_the_core_and_an_unsteered_one_does_not():
    for steer in (False, True):
        env, ctrl, obs = start_trials("core-clipped", [1.8], [1.0], path="step", lookahead_m=3.0, steer=steer)
        assert isinstance(ctrl, SteerToTarget) == steer
        trial_loop(env, ctrl, obs, 2, lambda k, o, s, r: None, progress=False)
        env.close()


@pytest.mark.slow  # two 8 s walks (~30 s): the step is 5 m down the path
def test_the_steered_core_walks_towards_a_step_in_the_path():
    ys = {}
    for steer in (False, True):
        env, ctrl, obs = start_trials("core-clipped", [1.8], [1.0], path="step", lookahead_m=3.0, steer=steer)
        assert isinstance(ctrl, SteerToTarget) == steer
        last = {}
        trial_loop(env, ctrl, obs, 400, lambda k, o, s, r: last.update(y=float(o["torso_pos"][0, 1])), progress=False)
        env.close()
        ys[steer] = last["y"]
    # 8 s in (x ~ 7 m) the step path is at y = 1 m; the unsteered core ignores it
    assert ys[True] > 0.5 and abs(ys[False]) < 0.4, ys
