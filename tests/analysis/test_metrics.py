"""The gait metrics and the survival criterion on hand-made arrays."""

import numpy as np
import pytest

from research.analysis import metrics, survival


def test_mean_speed_is_the_window_travel_over_its_duration():
    times = np.arange(1, 11) * 1.0  # 1..10 s
    com_x = np.stack([2.0 * times, 0.5 * times**2], axis=1)  # 2 m/s; and accelerating
    window = times > 4.0  # 5..10 s
    # seed 0: 2 m/s; seed 1: (50 - 12.5) / 5 = 7.5 m/s
    assert metrics.mean_speed(times, com_x, window) == pytest.approx((2.0 + 7.5) / 2)


def test_one_second_moves_speed_std_and_path_speed():
    per_s = 2  # two samples a second
    x = np.array([0.0, 0.5, 1.0, 2.0, 3.0, 3.0, 3.0])[:, None]  # 1 s moves: 1, 2, 0
    np.testing.assert_allclose(metrics.one_second_moves(x, per_s)[:, 0], [1.0, 2.0, 0.0])
    assert metrics.speed_std(x, per_s) == pytest.approx(np.std([1.0, 2.0, 0.0]))
    xy = np.zeros((5, 1, 2))
    xy[:, 0, 0] = [0, 0, 3, 3, 3]
    xy[:, 0, 1] = [0, 0, 4, 4, 4]  # a 3-4-5 move in the first second, none in the second
    assert metrics.path_speed(xy, per_s) == pytest.approx(2.5)
    assert metrics.speed_std(x[:2], per_s) is None and metrics.path_speed(xy[:2], per_s) is None


def test_step_length_and_cadence_count_seeds_with_more_than_two_touchdowns():
    touch_x = [np.array([0.0, 0.6, 1.2, 1.8]),  # 0.6 m steps, 4 touchdowns
               np.array([0.0, 0.8, 1.6]),  # 0.8 m steps, 3 touchdowns
               np.array([5.0, 9.0])]  # two touchdowns: not counted
    assert metrics.step_length(touch_x) == pytest.approx(0.7)
    assert metrics.cadence(touch_x, 2.0) == pytest.approx((120.0 + 90.0) / 2)  # per minute over 2 s
    assert metrics.step_length([np.array([1.0])]) is None and metrics.cadence([[]], 2.0) is None


def test_torso_angle_and_yaw():
    angle = np.array([[0.1, 0.3], [0.5, 0.2]])
    single = np.array([[True, True], [False, True]])  # the 0.5 rad comes in double support
    assert metrics.max_torso_angle(angle, single) == pytest.approx(0.3)
    assert metrics.max_torso_angle(angle, np.zeros_like(single)) == 0.0
    err = metrics.yaw_error(np.array([3.0, -3.0, 0.1]), np.array([-3.0, 3.0, 0.0]))  # across +-pi
    np.testing.assert_allclose(err, [2 * np.pi - 6.0, 2 * np.pi - 6.0, 0.1])
    yaw_err = np.array([[0.1, 0.2], [0.3, 0.4]])
    assert metrics.max_torso_yaw(yaw_err) == pytest.approx(0.4)
    assert metrics.torso_yaw_rms(yaw_err) == pytest.approx(np.sqrt((0.01 + 0.04 + 0.09 + 0.16) / 4))


def test_drift_clearance_placement_and_landing():
    torso_y = np.array([[0.0, 1.0], [0.3, 0.2], [-0.4, 1.1]])
    assert metrics.lateral_drift(torso_y, np.array([0.0, 1.0])) == pytest.approx(0.8)  # seed 1 at 0.2
    assert metrics.min_swing_clearance([np.array([0.05, 0.07]), np.array([]), np.array([0.04])]) == pytest.approx(0.04)
    assert metrics.min_swing_clearance([[], []]) is None
    placements = [np.array([0.0, 0.2]), np.array([0.0005, 0.1])]
    assert metrics.placement_forward(placements) == pytest.approx(0.300_5 / 4)
    assert metrics.placement_saturated_fraction(placements) == pytest.approx(0.5)  # 0 and 0.5 mm: clamped
    assert metrics.placement_forward([[]]) is None
    e = metrics.touchdown_errors([np.array([[0.3, 0.4], [0.1, 0.0]]), np.array([[-0.6, 0.8]])])
    assert e == pytest.approx({"distance": 0.5, "forward": 0.1, "lateral": 0.4})
    assert metrics.touchdown_errors([np.zeros((0, 2))]) is None


def test_survival_needs_the_height_band_a_recent_contact_and_a_bounded_speed():
    z = np.array([1.2, 0.5, 1.6, 1.2, 1.2, 1.2])
    since = np.array([0.2, 0.2, 0.2, 1.5, 0.2, 1.0])
    speed = np.array([1.0, 1.0, 1.0, 1.0, 3.5, 2.9])
    # walking; fallen; thrown up; a second in the air; too fast; at the limits
    assert survival.walking(z, 0.6, 1.43, since, speed).tolist() == [True, False, False, False, False, True]
    low, high = survival.height_band([1.4, 1.8, 2.2])  # standing torso heights 0.968, 1.245, 1.522 m
    np.testing.assert_allclose(low, 0.6 * np.array([0.9683, 1.245, 1.5217]), atol=1e-3)
    np.testing.assert_allclose(high, 1.15 * np.array([0.9683, 1.245, 1.5217]), atol=1e-3)


def test_knee_at_touchdown_is_the_mean_over_touchdown_instants():
    knee = np.array([[0.3, 0.1], [0.8, 0.2], [0.4, 0.7], [0.2, 0.5]])
    td = np.array([[0, 0], [1, 0], [0, 1], [0, 1]], bool)
    assert metrics.knee_at_touchdown(knee, td) == pytest.approx((0.8 + 0.7 + 0.5) / 3)
    assert metrics.knee_at_touchdown(knee, np.zeros_like(td)) is None


def test_stance_knee_work_sums_each_complete_step():
    # seed 0: touchdowns at 1, 4, 6 -> steps (2..4) and (5..6); seed 1: one touchdown, no complete step
    work = np.array([[9.0, 1.0], [1.0, 1.0], [2.0, 1.0], [3.0, 1.0], [-1.0, 1.0], [0.5, 1.0], [0.5, 1.0], [7.0, 1.0]])
    td = np.zeros((8, 2), bool)
    td[[1, 4, 6], 0] = True
    td[3, 1] = True
    assert metrics.stance_knee_work_per_step(work, td) == pytest.approx(((2 + 3 - 1) + (0.5 + 0.5)) / 2)
    assert metrics.stance_knee_work_per_step(work, td[:, 1:]) is None


def test_forward_impulse_is_split_into_quarters_of_each_complete_single_support():
    dt = 0.02
    single = np.array([1, 0, 1, 1, 1, 1, 1, 1, 1, 1, 0, 1, 1, 1, 1, 0, 1], bool)[:, None]
    force = np.arange(17, dtype=float)[:, None]
    # complete phases: instants 2-9 (8: two per quarter) and 11-14 (4: one each); both ends' runs are cut
    first = np.array([2 + 3, 4 + 5, 6 + 7, 8 + 9]) * dt
    second = np.array([11, 12, 13, 14]) * dt
    got = metrics.forward_impulse_quarters(force, single, dt)
    assert got == pytest.approx(list((first + second) / 2))
    assert metrics.forward_impulse_quarters(force, np.zeros_like(single), dt) is None


def test_ankle_at_stop_counts_single_support_instants_at_or_past_the_stop():
    stop = np.radians(20)
    ankle = np.array([[0.40, 0.10], [stop - 0.005, 0.45], [0.2, 0.5]])
    single = np.array([[1, 1], [1, 0], [1, 1]], bool)
    assert metrics.ankle_at_stop_fraction(ankle, single, stop) == pytest.approx(3 / 5)
    assert metrics.ankle_at_stop_fraction(ankle, np.zeros_like(single), stop) is None


def test_trailing_load_is_the_mean_over_double_support():
    force = np.array([[0.0, 50.0], [120.0, 10.0], [30.0, 300.0]])
    double = np.array([[1, 0], [1, 1], [0, 0]], bool)
    assert metrics.trailing_load(force, double) == pytest.approx((0 + 120 + 10) / 3)
    assert metrics.trailing_load(force, np.zeros_like(double)) is None
