"""Each reward term against hand-computed values."""

import numpy as np
import pytest

from research.envs import rewards


def test_height_term_caps_at_1_2_m_scaled_with_stature():
    assert rewards.height(np.array([1.3, 1.0]), np.array([1.0, 1.0])).tolist() == [1.2, 1.0]
    assert rewards.height(np.array([1.3]), np.array([0.5]))[0] == pytest.approx(0.6)


def test_target_term():
    # torso (1, 1), target (3, 1): -(2^2 + 0) / (9 + 1) = -0.4
    assert rewards.target_error(np.array([[1.0, 1.0]]), np.array([[3.0, 1.0]]))[0] == pytest.approx(-0.4)


def test_the_fixed_scale_target_term_depends_only_on_the_target_relative_to_the_torso():
    # a 3 m miss, scale 4.5 m: -9 / 20.25, wherever the pair lies (Eq. 28's own term fades with it)
    near, far = np.array([[0.0, 0.0], [3.0, 0.0]]), np.array([[50.0, 2.0], [53.0, 2.0]])
    for torso, target in (near, far):
        assert rewards.target_error_fixed(torso[None], target[None])[0] == pytest.approx(-9.0 / 4.5**2)
    assert rewards.target_error(far[:1], far[1:])[0] > -0.01
    assert rewards.REWARD_PRESETS["eq28_markov"] == ("height", "target_fixed", "speed_tracking")


def test_speed_term_is_signed_as_printed_and_absolute_on_request():
    v = np.array([[0.6, 0.8]])  # |v| = 1.0
    assert rewards.speed(v, np.array([1.2]))[0] == pytest.approx(+0.01)  # slower than target: rewarded
    assert rewards.speed(v, np.array([1.2]), absolute=True)[0] == pytest.approx(-0.01)
    assert rewards.speed(v, np.array([0.8]))[0] == pytest.approx(-0.01)


def test_local_terms():
    assert rewards.forward_travel(np.array([1.0]), np.array([1.25]))[0] == pytest.approx(0.25)
    assert rewards.torso_stability(np.array([0.3]), np.array([[0.4, 0.0, 0.0]]))[0] == pytest.approx(-0.5)


def test_total_is_the_plain_sum_of_the_preset():
    terms = {k: np.array([float(i + 1)]) for i, k in enumerate(["height", "target", "speed", "speed_abs",
                                                                 "forward_travel", "torso_stability"])}
    assert rewards.total(terms, "eq28")[0] == 1 + 2 + 3
    assert rewards.total(terms, "eq28_abs_speed")[0] == 1 + 2 + 4
    assert rewards.total(terms, "local_swing")[0] == 5


def test_the_leg_contact_term_charges_each_step_where_the_legs_touched():
    touch = np.array([True, False])
    assert rewards.leg_contact(touch).tolist() == [-rewards.LEG_CONTACT_WEIGHT, 0.0]
    assert rewards.leg_contact(touch, weight=2.0).tolist() == [-2.0, 0.0]
    assert rewards.REWARD_PRESETS["eq28_markov_no_touch"] == rewards.REWARD_PRESETS["eq28_markov"] + ("leg_contact",)
