"""The CMA-ES tuner's parameter encoding and objective."""

import numpy as np
import pytest

from research.control.core import CoreParams
from research.analysis.tune import MIN_STEP_LENGTH_M, SEARCH_SPACE, _get, decode, encode, evaluate


def test_encode_decode_round_trip_and_bounds():
    base = CoreParams()
    x = encode(base)
    assert x.shape == (len(SEARCH_SPACE),) and (x >= 0).all() and (x <= 1).all()
    back = decode(x, base)
    for name, (lo, hi, _) in SEARCH_SPACE.items():
        value, original = _get(back, name), _get(base, name)
        assert value == pytest.approx(np.clip(original, lo, hi), rel=1e-9), name
    low = decode(np.full(len(SEARCH_SPACE), -3.0), base)
    assert low.swing_kp == pytest.approx(SEARCH_SPACE["swing_kp"][0])
    assert low.gait.swing_s == pytest.approx(SEARCH_SPACE["gait.swing_s"][0])


def test_objective_counts_survival_time():
    cost, res = evaluate(CoreParams(), seconds=0.3, seeds=2)
    assert res["falls"] == 0 and "mean_speed_mps" not in res and "step_length_m" not in res
    # Nobody fell in 0.3 s (survival part -1); too short to measure speed (+0.5) or steps (+0.45).
    assert cost == pytest.approx(-1.0 + 0.5 + MIN_STEP_LENGTH_M)


def test_a_generation_walks_in_one_batch_and_scores_each_candidate():
    """The first candidate of a batch scores what it scores alone (its envs start alike)."""
    from dataclasses import replace

    from research.analysis.tune import UNMEASURED_LANDING_ERROR_M, _cost

    good = CoreParams()
    bad = replace(good, stance_knee_kp=100.0, stance_knee_rad=0.3)
    batch = evaluate([good, bad], seconds=0.5, seeds=2)
    assert len(batch) == 2 and all(len(r["fell_at_s"]) == 2 for _, r in batch)
    alone, _ = evaluate(good, seconds=0.5, seeds=2)
    assert batch[0][0] == pytest.approx(alone)
    assert _cost({"fell_at_s": [None], "mean_speed_mps": 1.0, "step_length_m": 0.5, "cadence_steps_per_min": 150,
                  "lateral_drift_m": 3.0}, 10.0, 1.0) == pytest.approx(-1.0 + 0.1 + 0.1)
    assert _cost({"fell_at_s": [None], "mean_speed_mps": 1.0, "step_length_m": 0.5, "cadence_steps_per_min": 100,
                  "placement_saturated_fraction": 0.5}, 10.0, 1.0, placement_weight=0.4) == pytest.approx(-1.0 + 0.2)
    # one of two seeds fell at 5 s; the torso reached 0.25 rad
    two = {"fell_at_s": [None, 5.0], "mean_speed_mps": 1.0, "step_length_m": 0.5, "cadence_steps_per_min": 100,
           "max_torso_angle_rad": 0.25}
    assert _cost(two, 10.0, 1.0) == pytest.approx(-0.75)
    assert _cost(two, 10.0, 1.0, fall_weight=1.0, torso_weight=2.0) == pytest.approx(-0.75 + 0.5 + 0.2)
    # the landing error, and the unmeasured one scored at its ceiling
    landed = {**two, "touchdown_target_error_m": 0.05}
    assert _cost(landed, 10.0, 1.0, landing_weight=4.0) == pytest.approx(-0.75 + 0.2)
    assert _cost(two, 10.0, 1.0, landing_weight=4.0) == pytest.approx(-0.75 + 4.0 * UNMEASURED_LANDING_ERROR_M)


def test_a_push_trial_is_scored_by_its_falls_not_by_the_walking_cost():
    import math

    from research.analysis.walking import Push

    score, res = evaluate(CoreParams(), seconds=0.4, seeds=2, push=Push(300.0, math.pi / 2, start_s=0.1))
    assert res["force_n"] == 300.0 and score == res["falls"] / 2  # the walking cost of 0.4 s would be < 0


@pytest.mark.slow  # two 8 s walks (~30 s): the push comes in the settled gait, after 6 s
def test_a_push_trial_scores_the_fraction_of_seeds_that_fell():
    from research.analysis.walking import Push

    import math

    from research.control.core import load_params

    # With the committed parameters, 300 N from behind topples the core's gait and 300 N from
    # the front does not (paper_figures/results.md)
    params = load_params()
    forward, res_f = evaluate(params, seconds=8.0, seeds=2, push=Push(300.0, math.pi / 2))
    rearward, res_r = evaluate(params, seconds=8.0, seeds=2, push=Push(300.0, -math.pi / 2))
    assert res_f["force_n"] == 300.0 and res_f["falls"] >= 1 and forward == res_f["falls"] / 2
    assert res_r["falls"] == 0 and rearward == 0.0


def test_a_search_subset_varies_only_the_named_parameters():
    base = CoreParams()
    names = ("midstance_speed_ratio", "gait.swing_s")
    x = encode(base, names)
    assert x.shape == (2,)
    moved = decode(np.ones(2), base, names)
    assert moved.midstance_speed_ratio == pytest.approx(SEARCH_SPACE["midstance_speed_ratio"][1])
    assert moved.gait.swing_s == pytest.approx(SEARCH_SPACE["gait.swing_s"][1])
    assert moved.swing_kp == base.swing_kp and moved.torso_freq_hz == base.torso_freq_hz
    with pytest.raises(ValueError, match="not in the search space"):
        encode(base, ("no_such_parameter",))


def test_the_speed_regulation_is_searched_in_its_own_block():
    base = CoreParams()
    names = ("gait.swing_s", "speed.force_gain_n_s_per_m", "speed.fast_torso_lean_rad")  # SEARCH_SPACE's order
    moved = decode(np.array([0.0, 1.0, 0.5]), base, names)
    assert moved.speed.force_gain_n_s_per_m == pytest.approx(SEARCH_SPACE["speed.force_gain_n_s_per_m"][1])
    lo, hi, _ = SEARCH_SPACE["speed.fast_torso_lean_rad"]
    assert moved.speed.fast_torso_lean_rad == pytest.approx((lo + hi) / 2)
    assert moved.gait.swing_s == pytest.approx(SEARCH_SPACE["gait.swing_s"][0])
    assert moved.speed.ramp_mps2 == base.speed.ramp_mps2 and moved.gait.ds_base_s == base.gait.ds_base_s
    assert encode(moved, names) == pytest.approx([0.0, 1.0, 0.5])


def test_confirmation_rewalks_the_generation_best_on_other_seeds(tmp_path, monkeypatch):
    """With confirm_seeds, each generation's lowest cost is re-walked on other seeds, and only
    the confirmed (seed-weighted) cost competes for the written best: a candidate that was
    lucky on its first seeds is not written. Without it, no confirm rows are logged."""
    import csv
    import json

    import research.analysis.tune as tune_module

    calls = []

    def fake_costs(candidates, seconds, seeds, seed0, **_):
        calls.append((len(candidates), seeds, seed0))
        res = {"fell_at_s": [None] * seeds}
        generation = sum(1 for c in calls if c[0] > 1)
        if len(candidates) == 1:  # the confirmation: the lucky one scores badly, the honest one not
            return [(10.0 if generation == 1 else -1.0, res)]
        # generation 1: candidate 0 is lucky (-5); generation 2: candidate 1 is honest (-1)
        costs = [-5.0, 0.0] if generation == 1 else [0.0, -1.0]
        return [(c, res) for c in costs]

    monkeypatch.setattr(tune_module, "_candidate_costs", fake_costs)
    result = tune_module.tune(generations=2, popsize=2, seconds=1.0, seeds=2, sigma=0.05, out_dir=tmp_path,
                              confirm_seeds=6)
    rows = list(csv.DictReader((tmp_path / "tuning_log.csv").open()))
    assert [r["candidate"] for r in rows] == ["0", "1", "confirm", "0", "1", "confirm"]
    confirmed = [float(r["cost"]) for r in rows if r["candidate"] == "confirm"]
    assert confirmed == pytest.approx([(-5.0 * 2 + 10.0 * 6) / 8, -1.0])
    assert result["best_cost"] == pytest.approx(-1.0)  # the honest candidate, not the lucky -5
    assert (1, 6, 2) in calls  # confirmed on 6 seeds after the 2 it was scored on
    assert json.loads((tmp_path / "core_1.8m.json").read_text()) == result["params"]

    plain = tmp_path / "plain"
    calls.clear()
    result = tune_module.tune(generations=1, popsize=2, seconds=1.0, seeds=2, sigma=0.05, out_dir=plain)
    rows = list(csv.DictReader((plain / "tuning_log.csv").open()))
    assert [r["candidate"] for r in rows] == ["0", "1"] and result["best_cost"] == -5.0


def test_a_payload_trial_is_scored_by_its_falls_and_enters_the_cost(monkeypatch, tmp_path):
    import research.analysis.tune as tune_module

    score, res = evaluate(CoreParams(), seconds=0.4, seeds=2, payload_kg=20.0)
    assert res["payload_kg"] == 20.0 and score == res["falls"] / 2  # the walking cost of 0.4 s would be < 0
    asked = []

    def fake_evaluate(candidates, seconds, seeds, speed=1.0, seed0=0, push=None, placement_weight=0.0,
                      fall_weight=0.0, torso_weight=0.0, landing_weight=0.0, speed_weight=0.5, max_cadence=140.0,
                      payload_kg=0.0, foot_dither_m=0.0):  # evaluate's own signature: a keyword it does not take fails here
        asked.append(payload_kg)
        return [(0.25 * payload_kg / 10 if payload_kg else -1.0, {"fell_at_s": [None] * seeds})
                for _ in candidates]

    monkeypatch.setattr(tune_module, "evaluate", fake_evaluate)
    (cost, res), = tune_module._candidate_costs([CoreParams()], 1.0, 2, 0, (1.0,), (), 0.0, 0.0, 0.0,
                                                payloads=(10.0, 20.0))
    assert asked == [0.0, 10.0, 20.0] and cost == pytest.approx(-1.0 + 0.25 + 0.5)
    assert res["fell_at_s"] == [None, None]  # the walking trials' falls only
    calls = []

    def fake_costs(candidates, **kw):
        calls.append(kw["payloads"])
        return [(0.0, {"fell_at_s": [None]})] * len(candidates)

    monkeypatch.setattr(tune_module, "_candidate_costs", fake_costs)
    tune_module.tune(generations=1, popsize=2, seconds=1.0, seeds=1, out_dir=tmp_path, payloads=(10.0,))
    assert calls == [(10.0,)]  # tune hands its payloads to every generation's costs


def test_a_log_with_other_columns_is_refused_before_any_trial(tmp_path, monkeypatch):
    import research.analysis.tune as tune_module
    from research.cli import main

    (tmp_path / "tuning_log.csv").write_text("stage_seconds,generation,candidate,cost,a,b\n")
    monkeypatch.setattr(tune_module, "_candidate_costs", lambda *a, **k: pytest.fail("a trial ran"))
    assert main(["tune-core", "--generations", "1", "--out-dir", str(tmp_path)]) == 2
    assert (tmp_path / "tuning_log.csv").read_text() == "stage_seconds,generation,candidate,cost,a,b\n"


@pytest.mark.parametrize("text", ["0", "-5", "nan", "60", "10,x"])
def test_bad_payload_lists_exit_2(text):
    from research.cli import main

    with pytest.raises(SystemExit) as e:
        main(["tune-core", "--payloads", text])
    assert e.value.code == 2


def test_tune_core_passes_its_foot_dither_to_the_walking_trials(monkeypatch):
    from research.analysis import tune as tune_mod

    seen = []
    real = tune_mod.run_walk
    monkeypatch.setattr(tune_mod, "run_walk", lambda trial, **kw: seen.append(trial.foot_dither_m) or real(trial, **kw))
    base = tune_mod.load_params("core-clipped")
    tune_mod._candidate_costs([base], seconds=1.0, seeds=1, seed0=0, speeds=(1.0,), pushes=(), placement_weight=0,
                              fall_weight=0, torso_weight=0, foot_dither_m=0.02)
    assert seen == [0.02]
