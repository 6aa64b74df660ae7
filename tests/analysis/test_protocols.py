"""The stress-test protocols (impact scans, persistent force, waypoints, speed range) on tiny batches."""

import math
from dataclasses import replace

import numpy as np
import pytest

from research.analysis import impact, persistent, speed_range, waypoints
from research.analysis.configs import (Escalation, ImpactScanConfig, PersistentForce, PersistentForceConfig,
                                       SpeedRangeConfig, WaypointsConfig)
from research.envs.exo_env import yaw
from research.envs.perturbations import push_direction


def test_an_escalation_stops_at_the_first_fall():
    # 1500 N forward at once: the core cannot take it; the trial ends there, scoring 0.
    esc = Escalation(first_n=1500.0, step_n=25.0, max_n=2000.0, settle_s=2.0, timeout_s=3.0)
    res = impact.run_escalation("core-clipped", [1.8], [math.pi / 2], [0], esc, progress=False)
    assert res["outcome"].tolist() == ["fell"]
    assert res["max_force_survived_n"][0] == 0.0 and res["impacts_survived"][0] == 0
    assert res["ended_at_force_n"][0] == 1500.0 and res["end_s"][0] < 2.0 + 3.0
    # The push drives Eq. 10's ground reaction force out of the friction cone: Eq. 14 engages
    # (in unpushed walking it did on no tick: 6 seeds x 5 s, committed parameters).
    assert 0.0 < res["eq14_engaged_fraction"][0] < 1.0


def test_an_escalation_steps_the_force_and_ends_at_its_cap():
    # 50 N then 75 N rearward: small pushes the core recovers from; the cap ends the trial. The
    # unpushed speed is measured once the commanded-speed ramp (speed.py) has reached 1.0 m/s.
    esc = Escalation(first_n=50.0, step_n=25.0, max_n=75.0, settle_s=4.0, min_gap_s=1.0, hold_s=0.5, jitter_s=0.2)
    res = impact.run_escalation("core-clipped", [1.8], [-math.pi / 2], [0], esc, progress=False)
    assert res["outcome"].tolist() == ["cap"]
    assert res["max_force_survived_n"][0] == 75.0 and res["impacts_survived"][0] == 2


def test_impact_scan_writes_one_row_per_trial(tmp_path):
    esc = Escalation(first_n=1500.0, max_n=1500.0, settle_s=2.0, timeout_s=2.0)
    out = tmp_path / "scan.csv"
    r = impact.impact_scan(ImpactScanConfig(directions_rad=(0.0, 1.0), repeats=2, escalation=esc, out=str(out)),
                           progress=False)
    lines = out.read_text().splitlines()
    assert lines[0].split(",")[:6] == ["controller", "height_m", "direction_rad", "direction", "repeat",
                                        "max_force_survived_n"]
    assert len(lines) == 1 + 4
    assert [d["direction_rad"] for d in r["directions"]] == [0.0, 1.0]
    assert {"mean_n", "min_n", "max_n", "eq14_engaged_fraction"} <= set(r["directions"][0])
    assert lines[0].split(",")[-1] == "eq14_engaged_fraction"


SHORT = Escalation(first_n=300.0, step_n=300.0, max_n=600.0, settle_s=3.0, min_gap_s=1.0, hold_s=0.5, timeout_s=2.0,
                  jitter_s=0.5)


@pytest.mark.parametrize("controller", [pytest.param("core-clipped", marks=pytest.mark.slow), "global"])
def test_a_trial_scores_alike_alone_and_in_a_batch(controller):
    # Every trial draws its start and its jitters from its own stream (seed, its index): the
    # second of two trials, run alone as trial 1, gives the same row, to the bit. This is what
    # lets --workers split a scan without changing a number.
    args = (controller, SHORT, 1.0, 0, None, None, 0.0, int(math.ceil(SHORT.max_seconds(2) / impact.CONTROL_DT)))
    both = impact._escalate(*args, np.array([1.8, 1.8]), np.array([0.0, -1.5]), np.array([0, 1]), 0, "", False)
    alone = impact._escalate(*args, np.array([1.8]), np.array([-1.5]), np.array([1]), 1, "", False)
    for key, value in alone.items():
        np.testing.assert_array_equal(value, both[key][1:], err_msg=key)
    assert both["impacts_survived"].sum() > 0  # the jitters were drawn


@pytest.mark.slow
def test_an_impact_scan_in_two_workers_writes_the_rows_of_one(tmp_path):
    cfg = ImpactScanConfig(directions_rad=(0.0, 1.5), repeats=2, escalation=SHORT)
    impact.impact_scan(replace(cfg, out=str(tmp_path / "one.csv")), progress=False)
    impact.impact_scan(replace(cfg, out=str(tmp_path / "two.csv"), workers=2), progress=False)
    assert (tmp_path / "one.csv").read_text() == (tmp_path / "two.csv").read_text()


def test_direction_range_of_fig_7_and_bad_ranges():
    assert impact.direction_range(-math.pi / 2, math.pi / 2, 0.1).size == 32
    with pytest.raises(ValueError, match="empty"):
        impact.direction_range(1.0, 0.0, 0.1)
    with pytest.raises(ValueError, match="STEP > 0"):
        impact.direction_range(0.0, 1.0, 0.0)


def test_the_persistent_force_is_what_was_asked_at_the_torso(monkeypatch):
    """Spy on the forces handed to the physics: the asked magnitude, in the asked direction,
    exactly while the protocol says, and nothing otherwise."""
    seen = []
    real_start = persistent.start_trials

    def spying_start(*a, **k):
        env, ctrl, obs = real_start(*a, **k)
        step = env.physics.step

        def spy(ctrl_, force):
            seen.append((env.physics.time.copy(), np.array(force), yaw(env.physics.qpos[:, 3:7])))
            return step(ctrl_, force)

        env.physics.step = spy
        return env, ctrl, obs

    monkeypatch.setattr(persistent, "start_trials", spying_start)
    proto = PersistentForce(settle_s=4.0, force_s=1.0, after_s=0.5, phase_step_s=0.0)
    r = persistent.persistent_force(PersistentForceConfig(forces_n=(40.0,), directions=("forward", "lateral"),
                                                          repeats=1, protocol=proto), progress=False)
    times = np.array([t[0] for t, _, _ in seen])  # both envs share the clock
    forces = np.array([f for _, f, _ in seen])  # (T, 2 envs, 3)
    yaws = np.array([h for _, _, h in seen])
    on = (times >= 4.0 - 1e-9) & (times < 5.0 - 1e-9)
    np.testing.assert_allclose(np.linalg.norm(forces[on], axis=-1), 40.0, rtol=1e-9)
    assert np.abs(forces[~on]).max() == 0.0
    # forward along the torso's heading, lateral to its left, horizontal
    expected = 40.0 * np.stack([push_direction(np.pi / 2, yaws[on, 0]), push_direction(0.0, yaws[on, 1])], axis=1)
    np.testing.assert_allclose(forces[on], expected, atol=1e-9)
    assert [x["direction"] for x in r["results"]] == ["forward", "lateral"]


def test_recovery_time_by_hand():
    t = np.arange(0, 10, 0.02) + 0.02
    speed = np.where(t < 6.0, 0.5, 1.0)  # back to 1.0 m/s at t = 6 s
    assert persistent.recovery_time(t, speed, 1.0, 5.0, 0.1, 2.0) == pytest.approx(1.0, abs=0.021)
    assert persistent.recovery_time(t, np.full_like(t, 0.5), 1.0, 5.0, 0.1, 2.0) is None


def test_waypoint_errors_against_a_hand_computation():
    dt = 0.02
    t = np.arange(0, 30, dt) + dt
    x = 1.0 * t  # walking 1 m/s along x
    ref = lambda xx: np.sin(2 * np.pi * xx / 10.0)  # noqa: E731
    lag = 0.5
    y = ref(x - lag * 1.0) + 0.1  # the reference half a second late, 0.1 m to the left
    e = waypoints.tracking_errors(t, x, y, ref, x_end=29.0)
    assert e["lag_s"] == pytest.approx(lag, abs=dt)
    assert e["static_error_m"] == pytest.approx(0.1, abs=1e-3)
    sel = (x >= 1.0) & (x <= 29.0)
    assert e["mean_error_m"] == pytest.approx(np.abs(y[sel] - ref(x[sel])).mean(), abs=1e-4)


def test_path_reference_is_the_waypoint_polyline():
    ref = waypoints.path_reference("step")
    assert ref(0.0) == 0.0 and ref(4.0) == 0.0 and ref(5.0) == 1.0 and ref(4.5) == pytest.approx(0.5)


def test_waypoints_and_speed_range_run_and_write(tmp_path):
    out = tmp_path / "wp.csv"
    r = waypoints.waypoints(WaypointsConfig("core-clipped", paths=("step",), seeds=1, max_seconds=1.0, out=str(out)),
                            progress=False)
    assert r["paths"][0]["path"] == "step"
    text = out.read_text()
    assert text.splitlines()[0] == "controller,steer,path,kind,seed,t,torso_x,torso_y,waypoint_x,waypoint_y"
    assert text.count(",waypoint,") == 30  # the path's 30 waypoints
    out2 = tmp_path / "speed.csv"
    s = speed_range.speed_range(SpeedRangeConfig(speeds_mps=(0.7, 1.0), seeds=1, seconds=7.0, out=str(out2)),
                                progress=False)
    assert [p["speed_cmd_mps"] for p in s["speeds"]] == [0.7, 1.0]
    assert len(out2.read_text().splitlines()) == 3


def test_protocols_reject_bad_input_before_any_work():
    with pytest.raises(ValueError, match="unknown paths"):
        waypoints.waypoints(WaypointsConfig(paths=("spiral",)))
    with pytest.raises(ValueError, match=r"--forces must be a finite number in \[0, 200\] N"):
        persistent.persistent_force(PersistentForceConfig(forces_n=(-1.0,)))
    with pytest.raises(ValueError, match="--directions: unknown"):
        persistent.persistent_force(PersistentForceConfig(directions=("up",)))
    with pytest.raises(ValueError, match="--first must be"):
        impact.run_escalation("core-clipped", [1.8], [0.0], [0], Escalation(first_n=0.0))
    with pytest.raises(ValueError, match=r"--speeds must be a finite number in \(0, 2\] m/s"):
        speed_range.speed_range(SpeedRangeConfig(speeds_mps=(3.0,)))


def test_the_protocols_take_their_arguments_from_before_the_configs(tmp_path):
    """paper_figures/reproduce.py calls ``impact_scan(controller, 1.8, out=...)``."""
    esc = Escalation(first_n=1500.0, max_n=1500.0, settle_s=2.0, timeout_s=2.0)
    out = tmp_path / "scan.csv"
    r = impact.impact_scan("core-clipped", 1.8, [1.0], 1, esc, out=out, progress=False)
    assert r["escalation"]["first_n"] == 1500.0 and [d["direction_rad"] for d in r["directions"]] == [1.0]
    assert r["out"] == str(out) and out.is_file()
