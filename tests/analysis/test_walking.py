"""Behaviour: the tuned core controller walks (a short trial that fails if the biped falls)."""

import pytest
import torch

from research.analysis.walking import Push, Trial, run_walk


def test_core_clipped_walks_six_seconds_on_three_seeds():
    res = run_walk(Trial("core-clipped", 1.8, 1.0, seconds=6.0, seeds=3, seed0=0, settle_s=2.0), progress=False)
    assert res["falls"] == 0, res["fell_at_s"]
    assert res["mean_speed_mps"] > 0.3  # it walks forward, not in place
    assert res["min_swing_clearance_m"] > 0.01  # steps, not a shuffle
    assert res["max_torso_angle_rad"] < 0.15
    assert 0.0 < res["torso_yaw_rms_rad"] <= res["max_torso_yaw_rad"] < 0.8  # measured; the torso does not spin
    # Steps, cadence and speed come from the same window: step x cadence is the speed.
    stepping_speed = res["step_length_m"] * res["cadence_steps_per_min"] / 60.0
    assert abs(stepping_speed - res["mean_speed_mps"]) < 0.05 * res["mean_speed_mps"], (stepping_speed, res)


def test_placement_saturation_is_measured_at_touchdown():
    from dataclasses import replace

    from research.control.core import load_params

    base = load_params()
    # A desired midstance speed far above any reachable one clamps Eq. 17's forward term at
    # every touchdown; a lower one places the foot ahead of the COM at some of them.
    high, low = replace(base, midstance_speed_ratio=3.0), replace(base, midstance_speed_ratio=0.8)
    res_high, res_low = run_walk(Trial("core-clipped", 1.8, 1.0, seconds=4.0, seeds=2, settle_s=1.5,
                                       params=[high, low]), progress=False)
    assert res_high["placement_saturated_fraction"] == 1.0
    assert res_high["placement_forward_m"] == 0.0
    assert res_low["placement_saturated_fraction"] < 1.0
    assert res_low["placement_forward_m"] > 0.0


@pytest.mark.slow  # two 5 s walks (12 s); the metric itself: test_metrics.py::test_drift_clearance_placement_and_landing
def test_touchdown_target_error_measures_how_far_the_sole_lands_from_the_target():
    from dataclasses import replace

    from research.control.core import load_params
    from research.control.speed import SpeedParams

    base = replace(load_params(), speed=SpeedParams())  # the metric's test, on the gait it was measured on
    # The committed swing leg's PD lags its trajectory and overshoots the target forward; the
    # full inverse-dynamics feedforward tracks it (measured, 20 s x 4 seeds: 9.3 cm and 1.8 cm).
    exact = replace(base, swing_inertia_ff=1.0)
    res_base, res_exact = run_walk(Trial("core-clipped", 1.8, 1.0, seconds=5.0, seeds=2, settle_s=2.0,
                                         params=[base, exact]), progress=False)
    assert 0.04 < res_base["touchdown_error_forward_m"] < 0.2, res_base
    assert res_exact["touchdown_target_error_m"] < 0.5 * res_base["touchdown_target_error_m"], res_exact
    for res in (res_base, res_exact):  # the median distance bounds each signed median
        assert res["touchdown_target_error_m"] >= abs(res["touchdown_error_forward_m"])
        assert res["touchdown_target_error_m"] >= abs(res["touchdown_error_lateral_m"])


def test_groups_of_statures_and_speeds_walk_in_one_batch():
    res = run_walk(Trial("core-clipped", [1.7, 1.9], [0.7, 1.0], seconds=3.0, seeds=2, settle_s=1.0), progress=False)
    assert [(r["height_m"], r["speed_cmd_mps"], r["seeds"]) for r in res] == [(1.7, 0.7, 2), (1.9, 1.0, 2)]
    assert all(r["falls"] == 0 for r in res)


def test_a_biped_thrown_clear_of_the_ground_has_not_survived():
    # 100 kN for 0.1 s throws the body tens of metres: its torso stays above the fall height,
    # but it is neither in its height band nor touching the ground, nor below 3 m/s.
    res = run_walk(Trial("core-clipped", 1.8, 1.0, seconds=2.5, seeds=2, settle_s=0.5,
                         push=Push(100000.0, 0.0, start_s=1.0, phase_step_s=0.1)), progress=False)
    assert res["survived"] == 0 and res["falls"] == 2
    assert all(1.0 < t < 1.3 for t in res["fell_at_s"]), res["fell_at_s"]  # within a few ticks of the push


def test_per_env_target_speeds_and_their_length_check():
    import numpy as np
    import pytest

    from research.envs.exo_env import EnvConfig, ExoBipedEnv

    env = ExoBipedEnv(EnvConfig(num_envs=3, target_speeds_mps=(0.7, 1.0, 1.3)))
    assert np.allclose(env.reset()["target_speed"][:, 0].numpy(), [0.7, 1.0, 1.3])
    with pytest.raises(ValueError, match="target_speeds_mps has 2 entries"):
        ExoBipedEnv(EnvConfig(num_envs=3, target_speeds_mps=(0.7, 1.0)))


@pytest.mark.slow  # a walk at three speeds (15 s); each measurement on a hand-made array: test_metrics.py
def test_the_stance_legs_gait_measurements_are_reported():
    """The committed core's trace (shared/probes/speed_ceiling): the knee lands bent, the stance
    ankle rests at its stop, the trailing foot carries little in double support, and the
    ground pushes the stance foot forward early in single support."""
    res = run_walk(Trial("core-clipped", 1.8, 1.0, seconds=6.0, seeds=2, settle_s=2.0, path="straight"),
                   progress=False)
    assert 0.5 < res["knee_at_touchdown_rad"] < 1.0  # the target is 0.30
    assert res["ankle_at_stop_fraction"] > 0.9
    assert 0.0 <= res["trailing_load_n"] < 100.0  # of about 900 N
    first, second, third, fourth = res["forward_impulse_quarters_n_s"]
    assert first > 0 and second > 0 and fourth < second
    assert -50.0 < res["stance_knee_work_j"] < 50.0


def test_start_trials_puts_the_payload_on_every_envs_backpack_not_in_the_controller():
    from research.analysis.walking import start_trials
    from research.envs.mjcf import load_model

    env, ctrl, _ = start_trials("core-clipped", [1.6, 1.8], [1.0, 1.0], payload_kg=12.0)
    for h, model in zip((1.6, 1.8), env.physics.models):
        assert float(model.body_subtreemass[0] - load_model(h).body_subtreemass[0]) == pytest.approx(12.0, abs=1e-9)
    env.close()
    _, bare, _ = start_trials("core-clipped", [1.6, 1.8], [1.0, 1.0])
    assert torch.equal(ctrl.kin.total_mass, bare.kin.total_mass)  # the controller's model is the same


def test_the_leg_touch_fraction_is_reported_and_zero_for_the_core_at_1_8_m():
    """The core's legs never touch in plain walking at 1.8 m (10 seeds x 20 s at 1.15 m/s, where a
    trained policy's touched on 4-20 control steps each); the touch itself is tested on crossed
    legs in tests/envs/test_exo_env.py."""
    res = run_walk(Trial("core-clipped", 1.8, 1.0, seconds=6.0, seeds=2, settle_s=2.0, path="straight", seed0=100),
                   progress=False)
    assert res["falls"] == 0 and res["leg_touch_fraction"] == 0.0


def test_a_foot_dither_moves_the_cores_forward_target_from_tick_to_tick():
    from research.analysis.walking import ForwardDither, start_trials
    from research.control.core import CoreController

    env, ctrl, obs = start_trials("core-clipped", [1.8, 1.8], [1.0, 1.0], 0, path="straight")
    assert isinstance(ctrl, CoreController)
    dithered = ForwardDither(ctrl, 0.03, seed=1)
    state = ctrl.initial_state(obs)
    _, _, plain = ctrl(obs, state)
    targets = [dithered(obs, state)[2]["foot_target"] - plain["foot_target"] for _ in range(2)]
    env.close()
    for d in targets:  # heading world +x at reset: the offset is along x, within the amplitude
        assert (d[:, 0].abs() <= 0.03 + 1e-6).all() and (d[:, 0].abs() > 0).all()
        assert torch.allclose(d[:, 1:], torch.zeros(2, 2), atol=1e-6)
    assert not torch.equal(targets[0], targets[1])  # a fresh draw every tick
    with pytest.raises(ValueError, match="core controller"):
        ForwardDither(object(), 0.03)
    walked = run_walk(Trial("core-clipped", 1.8, 1.0, 3.0, 1, path="straight", foot_dither_m=0.03), progress=False)
    assert walked["falls"] == 0
