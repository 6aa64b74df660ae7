"""Behaviour: the tuned core controller walks (a short trial that fails if the biped falls)."""

from research.analysis.walking import run_walk


def test_core_clipped_walks_six_seconds_on_three_seeds():
    res = run_walk("core-clipped", 1.8, 1.0, seconds=6.0, seeds=3, seed0=0, settle_s=2.0, progress=False)
    assert res["falls"] == 0, res["fell_at_s"]
    assert res["mean_speed_mps"] > 0.3  # it walks forward, not in place
    assert res["min_swing_clearance_m"] > 0.01  # steps, not a shuffle
    assert res["max_torso_angle_rad"] < 0.15
