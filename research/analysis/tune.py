"""CMA-ES tuning of the core controller's free parameters on the nominal 1.8 m model.

The paper's equations fix the structure; gains, timings and the gait's shape parameters
(``core.CoreParams``) are searched by CMA-ES (the ``cma`` package, as Song & Geyer 2015
tuned their reflex controller). Nothing is tuned per test or per stature.

Objective of a candidate (lower is better), from ``seeds`` walking trials of ``seconds`` at
the commanded speed, launched at ``commands.LAUNCH_SPEED_MPS`` (or the command, if lower):

    cost = -mean(time before falling) / seconds + speed_weight * |mean speed - command|
           + max(0, 0.45 m - step length) + max(0, step length - 0.85 m)
           + max(0, cadence - max_cadence) / 100 + 0.05 * max(0, lateral drift - 1 m) / m
           + placement_weight * (fraction of touchdowns with Eq. 17's forward target clamped)
           + fall_weight * (fraction of seeds that fell)
           + torso_weight * max(0, max torso angle in single support - 0.15 rad) / rad
           + landing_weight * (median distance of the landed sole from the commanded target) / m

(the four weights are 0 unless ``--placement-weight``, ``--fall-weight``, ``--torso-weight``
or ``--landing-weight`` is given; ``speed_weight`` is 0.5 and ``max_cadence`` 140 steps/min
unless ``--speed-weight`` or ``--max-cadence`` is given: the survival term alone barely tells a fall at 14 s of 15 from
none, and the torso angle is one of the walking criteria; the landing error,
``walking.run_walk``'s ``touchdown_target_error_m``, says whether Eq. 17 places the foot)

(the step terms keep the search away from the short, fast shuffle that a passive-ankle biped
falls into; 0.45-0.85 m and at most 140 steps/min are a normal gait at 1 m/s).

The search starts from ``params/core_1.8m.json`` if it exists (so stages with longer trials
can follow a first, short one), writes the best parameters so far back to it after every
generation (the file ``core.load_params`` reads), and appends every evaluation to
``params/tuning_log.csv``. With ``--confirm-seeds K`` a generation's lowest cost is walked again on K
other seeds before it can become the written best (see ``tune``): with 6 seeds per push
trial, the lowest of 16 noisy costs is often a lucky draw.

    .venv/bin/research tune-core --generations 40 --popsize 12 --seconds 6 --seeds 4 --speeds 0.7,1.0,1.15,1.3

Give a command between 1.0 and 1.3 m/s too: the speed regulation's terms blend in there, and a
lean tuned at 1.0 and 1.3 m/s alone felled the core at 1.15-1.2 (paper_figures/results.md,
"Between the commands").
"""

from __future__ import annotations

import csv
import json
import math
import time
from dataclasses import asdict, replace
from pathlib import Path

import cma
import numpy as np

from research.analysis.walking import Push, Trial, run_walk
from research.control.core import PARAMS_DIR, CoreParams, load_params

SEARCH_SPACE = {
    "torso_freq_hz": (0.5, 3.0, False),
    "torso_damping": (0.7, 2.0, False),
    "stance_hip_kd": (0.0, 60.0, False),
    "stance_knee_rad": (0.0, 0.3, False),
    "stance_knee_kp": (100.0, 3000.0, True),
    "stance_knee_kd": (10.0, 300.0, True),
    "ankle_level_kp": (0.0, 400.0, False),
    "hip_yaw_kp": (100.0, 1500.0, True),
    "swing_kp": (300.0, 4000.0, True),
    "swing_kd": (10.0, 200.0, True),
    "clearance_m": (0.02, 0.12, False),
    "touchdown_depth_m": (0.0, 0.03, False),
    "foot_feedback_per_s": (2.0, 30.0, False),
    "ik_damping": (0.003, 0.1, True),
    "midstance_speed_ratio": (0.5, 1.1, False),
    "max_rear_placement_m": (0.0, 0.08, False),
    "step_feedback_s": (0.0, 0.2, False),
    "lateral_energy": (-0.2, -0.005, False),
    "gait.swing_s": (0.25, 0.5, False),
    "gait.ds_base_s": (0.02, 0.2, False),
    "hip_yaw_kd": (5.0, 100.0, True),
    "yaw_torque_per_newton": (0.02, 0.07, False),
    "stance_knee_support": (0.0, 1.2, False),
    "swing_inertia_ff": (0.0, 1.2, False),
    "min_foot_separation_m": (0.0, 0.25, False),
    "lateral_swing_speedup_s_per_mps": (0.0, 0.6, False),
    "lateral_swing_speed_mps": (0.1, 0.5, False),
    "torso_lean_rad": (-0.05, 0.15, False),
    "torso_lean_per_mps": (0.0, 0.15, False),
    "torso_lean_per_speed_error": (0.0, 0.4, False),
    "speed.ramp_mps2": (0.05, 1.0, False),
    "speed.force_gain_n_s_per_m": (0.0, 3000.0, False),
    "speed.force_max_n": (50.0, 400.0, False),
    "speed.force_gain_floor": (0.0, 1.0, False),
    "speed.swing_shortening_s_per_mps": (0.0, 0.6, False),
    "speed.max_swing_shortening_s": (0.02, 0.15, False),
    "speed.fast_hip_y_kd_scale": (0.0, 1.0, False),
    "speed.fast_torso_lean_rad": (0.0, 0.15, False),
    "speed.lag_gain_n_s_per_m": (0.0, 4000.0, False),
    "speed.lag_deadband_mps": (0.05, 0.3, False),
    "speed.lag_filter_s": (0.0, 2.0, False),
    "speed.fast_torso_lean_power": (0.5, 4.0, False),
    "swing_retraction": (-0.3, 1.0, False),
}
"""name: (low, high, log-scale). ``gait.x`` entries live in ``CoreParams.gait``, ``speed.x``
ones in ``CoreParams.speed`` (the speed regulation, ``control/speed.py``)."""
NESTED = ("gait", "speed")


MIN_STEP_LENGTH_M, MAX_STEP_LENGTH_M = 0.45, 0.85
"""Steps outside this range are penalized (m)."""
MAX_CADENCE_PER_MIN = 140.0
"""Cadences above this are penalized (steps/min), unless ``max_cadence`` says otherwise."""
MAX_TORSO_ANGLE_RAD = 0.15
"""Torso angles in single support above this are penalized with ``torso_weight`` (rad)."""
PUSH_START_S = 4.0
"""Pushes in tuning trials start here (s), after the launch has settled."""
SETTLE_S = 3.0
"""Speed, steps and drift are measured after this much of a trial (s): the trials launch at
``commands.LAUNCH_SPEED_MPS`` and accelerate to the command."""


class TuningLogError(ValueError):
    """An ``--out-dir`` whose tuning log has other columns than this search space (exit 2)."""


def _get(params: CoreParams, name: str) -> float:
    group, _, field = name.rpartition(".")
    return float(getattr(getattr(params, group) if group else params, field))


def _space(names=None) -> dict:
    """SEARCH_SPACE, or its entries ``names`` (in SEARCH_SPACE order)."""
    if names is None:
        return SEARCH_SPACE
    unknown = sorted(set(names) - set(SEARCH_SPACE))
    if unknown:
        raise ValueError(f"not in the search space: {unknown}; choose from {', '.join(SEARCH_SPACE)}")
    return {n: b for n, b in SEARCH_SPACE.items() if n in names}


def encode(params: CoreParams, names=None) -> np.ndarray:
    """Parameters -> the unit cube CMA-ES searches (all of SEARCH_SPACE, or ``names``)."""
    x = []
    for name, (lo, hi, log) in _space(names).items():
        v = _get(params, name)
        if log:
            x.append((math.log(v) - math.log(lo)) / (math.log(hi) - math.log(lo)))
        else:
            x.append((v - lo) / (hi - lo))
    return np.clip(np.array(x), 0.0, 1.0)


def decode(x: np.ndarray, base: CoreParams, names=None) -> CoreParams:
    """Unit cube -> parameters (values outside [0, 1] are clipped to the bounds); the ones not
    searched keep ``base``'s values."""
    values = {group: {} for group in ("", *NESTED)}
    for xi, (name, (lo, hi, log)) in zip(np.clip(x, 0.0, 1.0), _space(names).items()):
        v = math.exp(math.log(lo) + xi * (math.log(hi) - math.log(lo))) if log else lo + xi * (hi - lo)
        group, _, field = name.rpartition(".")
        values[group][field] = float(v)
    nested = {group: replace(getattr(base, group), **values[group]) for group in NESTED}
    return replace(base, **nested, **values[""])


UNMEASURED_LANDING_ERROR_M = 0.3
"""The landing error scored where no touchdown was measured (every seed fell), m."""


def evaluate(params, seconds: float, seeds: int, speed: float = 1.0, seed0: int = 0, push: Push | None = None,
             placement_weight: float = 0.0, fall_weight: float = 0.0, torso_weight: float = 0.0,
             landing_weight: float = 0.0, speed_weight: float = 0.5, max_cadence: float = 140.0,
             payload_kg: float = 0.0, foot_dither_m: float = 0.0):
    """The objective of one candidate (see module docstring) and its trial's summary; for a
    list of candidates, a list of (cost, summary), all walked in one batch. With a ``push``,
    or a ``payload_kg`` on the backpack, the cost is the fraction of seeds that fell."""
    many = isinstance(params, (list, tuple))
    trial = Trial("core-clipped", 1.8, speed, seconds, seeds, push=push, seed0=seed0, settle_s=SETTLE_S,
                  params=list(params) if many else params, payload_kg=payload_kg, foot_dither_m=foot_dither_m)
    res = run_walk(trial, progress=False, stop_when_all_fell=True)
    score = (lambda r: r["falls"] / seeds) if push is not None or payload_kg > 0 else (
        lambda r: _cost(r, seconds, speed, placement_weight, fall_weight, torso_weight, landing_weight,
                        speed_weight, max_cadence))
    out = [(score(r), r) for r in (res if many else [res])]
    return out if many else out[0]


def _cost(res: dict, seconds: float, speed: float, placement_weight: float = 0.0, fall_weight: float = 0.0,
          torso_weight: float = 0.0, landing_weight: float = 0.0, speed_weight: float = 0.5,
          max_cadence: float = 140.0) -> float:
    survive = np.array([seconds if f is None else f for f in res["fell_at_s"]])
    speed_err = abs(res["mean_speed_mps"] - speed) if res.get("mean_speed_mps") is not None else 1.0
    step = res.get("step_length_m")
    step_cost = (max(0.0, MIN_STEP_LENGTH_M - step) + max(0.0, step - MAX_STEP_LENGTH_M) if step is not None
                 else MIN_STEP_LENGTH_M)
    cadence = res.get("cadence_steps_per_min") or 0.0
    cadence_cost = max(0.0, cadence - max_cadence) / 100.0
    drift_cost = 0.05 * max(0.0, (res.get("lateral_drift_m") or 0.0) - 1.0)
    placement_cost = placement_weight * res.get("placement_saturated_fraction", 1.0)
    fall_cost = fall_weight * float(np.mean([f is not None for f in res["fell_at_s"]]))
    torso = res.get("max_torso_angle_rad")
    torso_cost = torso_weight * (max(0.0, torso - MAX_TORSO_ANGLE_RAD) if torso is not None else 1.0)
    landing_cost = landing_weight * res.get("touchdown_target_error_m", UNMEASURED_LANDING_ERROR_M)
    return float(-survive.mean() / seconds + speed_weight * speed_err + step_cost + cadence_cost + drift_cost + placement_cost
                 + fall_cost + torso_cost + landing_cost)


def _candidate_costs(candidates, seconds, seeds, seed0, speeds, pushes, placement_weight, fall_weight,
                     torso_weight, landing_weight=0.0, speed_weight=0.5, max_cadence=140.0, payloads=(),
                     foot_dither_m=0.0):
    """Each candidate's cost (module docstring; averaged over ``speeds``, plus one fall
    fraction per push and per payload) and its first speed's trial summary with every
    walking trial's falls."""
    per_speed = [evaluate(candidates, seconds, seeds, speed=v, seed0=seed0, placement_weight=placement_weight,
                          fall_weight=fall_weight, torso_weight=torso_weight, landing_weight=landing_weight,
                          speed_weight=speed_weight, max_cadence=max_cadence, foot_dither_m=foot_dither_m)
                 for v in speeds]
    per_push = [evaluate(candidates, seconds, seeds, seed0=seed0, push=Push(f, d, start_s=PUSH_START_S))
                for f, d in pushes]
    per_payload = [evaluate(candidates, seconds, seeds, seed0=seed0, payload_kg=kg) for kg in payloads]
    out = []
    for k in range(len(candidates)):
        cost = float(np.mean([trials[k][0] for trials in per_speed]))
        cost += float(sum(trials[k][0] for trials in (*per_push, *per_payload)))
        res = per_speed[0][k][1]
        res = {**res, "fell_at_s": [f for trials in per_speed for f in trials[k][1]["fell_at_s"]]}
        out.append((cost, res))
    return out


def tune(generations: int = 40, popsize: int = 12, seconds: float = 6.0, seeds: int = 4, sigma: float = 0.2,
         seed: int = 0, out_dir: Path = PARAMS_DIR, budget_s: float | None = None,
         speeds: tuple[float, ...] = (1.0,), pushes: tuple[tuple[float, float], ...] = (),
         search: tuple[str, ...] | None = None, placement_weight: float = 0.0, fall_weight: float = 0.0,
         torso_weight: float = 0.0, confirm_seeds: int = 0, landing_weight: float = 0.0,
         speed_weight: float = 0.5, max_cadence: float = MAX_CADENCE_PER_MIN,
         payloads: tuple[float, ...] = (), foot_dither_m: float = 0.0) -> dict:
    """Run CMA-ES from the current parameter file (or the defaults); return the best cost and parameters.

    A candidate's cost is the mean of its costs at the commanded ``speeds``, plus, for each
    (force N, direction rad) of ``pushes``, the fraction of its seeds that fall after a 0.1 s
    push at 1 m/s (at 4 s + 0.07 s per seed, within the trial), and for each mass (kg) of
    ``payloads`` the fraction that fall at 1 m/s with it on the backpack. ``foot_dither_m`` > 0
    walks the speeds' trials with the swing foot's forward target dithered by up to that much on
    every tick (``walking.ForwardDither``): the candidates are scored for the margin a feedback
    residual needs (robust tuning, as Wang, Fleet and Hertzmann 2010 optimised walking
    controllers under noise). Each generation
    walks all its candidates and seeds in one batch per speed, push and payload. ``search`` names the
    SEARCH_SPACE entries to vary (default: all); the others keep the starting file's values.
    ``placement_weight`` adds that weight times the fraction of touchdowns at which Eq. 17's
    forward target was clamped at the COM (``walking.run_walk``'s
    ``placement_saturated_fraction``; 1 where nothing was measured). ``fall_weight`` and
    ``torso_weight`` weigh the fraction of fallen seeds and the torso angle in single support
    above ``MAX_TORSO_ANGLE_RAD`` (1 rad where nothing was measured); ``landing_weight`` the
    median touchdown distance from the commanded target (``UNMEASURED_LANDING_ERROR_M`` where
    nothing was measured).

    ``confirm_seeds`` > 0: the costs are noisy (a push trial over 6 seeds scores in steps of
    1/6), so the generation's lowest cost is often a lucky draw. Its candidate then walks the
    same speeds and pushes again on ``confirm_seeds`` other seeds (their push times step by
    0.07 s per seed as usual), and only the confirmed cost, the seed-weighted average of its
    two costs, competes for the best that is written to the parameter file. CMA-ES itself
    still sees the generation's own costs. The log's ``confirm`` row holds the confirmed cost
    beside the survival, speed, step and cadence of the confirming seeds alone.
    """
    _space(search)  # validates the names before any trial
    base = load_params("core-clipped", out_dir / "core_1.8m.json")
    log_path = out_dir / "tuning_log.csv"
    header = ["stage_seconds", "generation", "candidate", "cost", "mean_survival_s", "mean_speed_mps",
              "step_length_m", "cadence_steps_per_min", *SEARCH_SPACE]
    if log_path.exists():
        with log_path.open(newline="") as f:
            old = next(csv.reader(f), None)
        if old is not None and old != header:
            raise TuningLogError(f"{log_path} has other columns ({len(old)}) than this search space writes "
                                 f"({len(header)}): give a new --out-dir")
    out_dir.mkdir(parents=True, exist_ok=True)
    es = cma.CMAEvolutionStrategy(encode(base, search), sigma,
                                  {"popsize": popsize, "bounds": [0.0, 1.0], "seed": seed + 1, "verbose": -9})
    best_cost, best = math.inf, base
    new_log = not log_path.exists()
    t0 = time.time()
    trials = dict(seconds=seconds, speeds=speeds, pushes=pushes, placement_weight=placement_weight,
                  fall_weight=fall_weight, torso_weight=torso_weight, landing_weight=landing_weight,
                  speed_weight=speed_weight, max_cadence=max_cadence, payloads=tuple(payloads),
                  foot_dither_m=foot_dither_m)

    def log(writer, gen, k, cost, res, params):
        surv = np.mean([seconds if v is None else v for v in res["fell_at_s"]])
        writer.writerow([seconds, gen, k, round(cost, 5), round(float(surv), 3), res.get("mean_speed_mps"),
                         res.get("step_length_m"), res.get("cadence_steps_per_min"),
                         *[round(_get(params, n), 6) for n in SEARCH_SPACE]])

    with log_path.open("a", newline="") as f:
        writer = csv.writer(f)
        if new_log:
            writer.writerow(header)
        for gen in range(generations):
            xs = es.ask()
            candidates = [decode(x, base, search) for x in xs]
            scored = _candidate_costs(candidates, seeds=seeds, seed0=seed, **trials)
            costs = [c for c, _ in scored]
            for k, (params, (cost, res)) in enumerate(zip(candidates, scored)):
                log(writer, gen, k, cost, res, params)
            es.tell(xs, costs)
            k = int(np.nanargmin(costs)) if not np.isnan(costs).all() else 0
            if confirm_seeds > 0:
                (again, res), = _candidate_costs([candidates[k]], seeds=confirm_seeds, seed0=seed + seeds, **trials)
                confirmed = (costs[k] * seeds + again * confirm_seeds) / (seeds + confirm_seeds)
                log(writer, gen, "confirm", confirmed, res, candidates[k])
            else:
                confirmed = costs[k]
            if confirmed < best_cost:
                best_cost, best = confirmed, candidates[k]
            f.flush()
            (out_dir / "core_1.8m.json").write_text(json.dumps(asdict(best), indent=2))
            print(f"generation {gen}: best cost {best_cost:.4f}, this generation {min(costs):.4f}"
                  + (f" (confirmed {confirmed:.4f})" if confirm_seeds > 0 else "") + f", {time.time() - t0:.0f} s",
                  flush=True)
            if budget_s is not None and time.time() - t0 > budget_s:
                break
    return {"best_cost": best_cost, "params": asdict(best), "generations": gen + 1}
