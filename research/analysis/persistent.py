"""Persistent forces (Fig. 9): a constant horizontal force at the torso centre for 20 s.

Every trial (one env of one batched env) walks ``settle_s`` along the straight path, takes
a force of ``force_n`` in one of Fig. 8's directions (forward, rearward, lateral; the torso's
heading frame) from ``settle_s + k * phase_step_s`` (repeat k) for ``force_s``, and walks
``after_s`` more. Measured, from the COM's 1 s displacements along (forward) and across
(lateral) the walking line:

* ``survived``: the torso centre never dropped below the fall height;
* ``speed_before_mps``: mean forward speed over the 3 s before the force;
* ``speed_change_mps``: mean forward speed over the force's last 10 s (its second half, if
  shorter than 20 s) minus that;
* ``lateral_offset_m``: the COM's lateral displacement over the force;
* ``recovery_s``: time from the release until the forward speed is back within
  ``recovery_band_mps`` of ``speed_before_mps`` and stays there for ``recovery_hold_s``
  (None: not within the trial).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from research.analysis.impact import STATURE_DIRECTIONS
from research.analysis.walking import PATH_LOOKAHEAD_M, start_trials, still_up, trial_loop, write_csv
from research.envs.exo_env import CONTROL_DT, fall_height

COLUMNS = ("controller", "height_m", "direction", "force_n", "repeat", "t", "speed_mps", "lateral_speed_mps",
           "lateral_m", "force_on", "survived")
SAMPLE_EVERY = 5
"""CSV rows every this many control steps (10 Hz)."""


@dataclass(frozen=True)
class PersistentForce:
    """Timing of the protocol (s) and its recovery criterion (m/s, s)."""

    settle_s: float = 8.0
    force_s: float = 20.0
    after_s: float = 15.0
    phase_step_s: float = 0.15
    recovery_band_mps: float = 0.1
    recovery_hold_s: float = 2.0

    def __post_init__(self):
        if self.settle_s < 4.0:
            raise ValueError(f"settle_s must be >= 4 s (1 s speeds and a 3 s reference), got {self.settle_s}")
        for name in ("force_s", "after_s", "recovery_band_mps", "recovery_hold_s"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)}")


FORCES_N = (10.0, 20.0, 30.0, 40.0)
"""Default magnitudes (N). The core walks under 20 N rearward and lateral for 20 s but falls
under 20 N forward and under 40 N in every direction (3 repeats each, measured)."""


def persistent_force(controller: str = "core-clipped", forces_n=FORCES_N, directions=None,
                     repeats: int = 3, height_m: float = 1.8, protocol: PersistentForce = PersistentForce(),
                     speed_mps: float = 1.0, seed0: int = 0, checkpoint=None, out=None,
                     progress: bool = True) -> dict:
    """Every (direction, force, repeat) as one env; rows (10 Hz) to ``out`` and a summary per
    direction and force."""
    directions = list(STATURE_DIRECTIONS) if directions is None else list(directions)
    unknown = [d for d in directions if d not in STATURE_DIRECTIONS]
    if unknown or not directions:
        raise ValueError(f"unknown directions {unknown}; choose from {', '.join(STATURE_DIRECTIONS)}")
    forces = [float(f) for f in forces_n]
    if not forces or not all(math.isfinite(f) and f >= 0 for f in forces):
        raise ValueError(f"forces must be >= 0 N, got {forces_n}")
    if repeats < 1:
        raise ValueError(f"repeats must be >= 1, got {repeats}")
    p = protocol
    combos = [(d, f, r) for d in directions for f in forces for r in range(repeats)]
    n = len(combos)
    env, ctrl, obs = start_trials(controller, [height_m] * n, [speed_mps] * n, seed0, checkpoint, path="straight",
                                  lookahead_m=PATH_LOOKAHEAD_M)
    onset = p.settle_s + p.phase_step_s * np.array([c[2] for c in combos], float)
    env.perturbations.add(np.arange(n), [c[1] for c in combos], [STATURE_DIRECTIONS[c[0]] for c in combos], onset,
                          p.force_s)
    fall_h = fall_height(height_m)
    window = int(round(1.0 / CONTROL_DT))
    steps = int(math.ceil((onset.max() + p.force_s + p.after_s) / CONTROL_DT))
    com = np.zeros((steps, n, 2))
    alive = np.ones(n, dtype=bool)
    rows = []

    def on_step(k, obs, state, raw):
        pos = obs["torso_pos"].numpy()
        com[k] = pos[:, :2] + obs["com_pos"].numpy()[:, :2]
        alive[:] &= still_up(obs, fall_h)

    trial_loop(env, ctrl, obs, steps, on_step, f"persistent force {controller} {height_m} m", progress)
    env.close()
    t = (np.arange(steps) + 1) * CONTROL_DT
    v = np.full((steps, n, 2), np.nan)
    v[window:] = (com[window:] - com[:-window]) / (window * CONTROL_DT)  # 1 s speeds, ending at t
    summary = []
    for i, (d, f, r) in enumerate(combos):
        on = (t >= onset[i]) & (t < onset[i] + p.force_s)
        for k in range(window, steps, SAMPLE_EVERY):
            rows.append([controller, height_m, d, f, r, round(float(t[k]), 2), round(float(v[k, i, 0]), 4),
                         round(float(v[k, i, 1]), 4), round(float(com[k, i, 1] - com[0, i, 1]), 4), int(on[k]),
                         int(alive[i])])
    for d in directions:
        for f in forces:
            idx = [i for i, c in enumerate(combos) if c[0] == d and c[1] == f]
            stats = [_trial_stats(t, v[:, i], com[:, i], onset[i], p) for i in idx if alive[i]]
            rec = [s["recovery_s"] for s in stats if s["recovery_s"] is not None]
            summary.append({
                "direction": d, "force_n": f, "survived": int(alive[idx].sum()), "trials": len(idx),
                "speed_before_mps": _mean([s["speed_before_mps"] for s in stats]),
                "speed_change_mps": _mean([s["speed_change_mps"] for s in stats]),
                "lateral_offset_m": _mean([s["lateral_offset_m"] for s in stats]),
                "recovery_s": _mean(rec), "recovered": len(rec),
            })
    if out is not None:
        write_csv(out, COLUMNS, rows)
    return {"controller": controller, "height_m": height_m, "speed_cmd_mps": speed_mps, "repeats": repeats,
            "seed0": seed0, "protocol": asdict(p), "results": summary, "out": None if out is None else str(out)}


def _trial_stats(t, v, com, onset, p: PersistentForce) -> dict:
    """One surviving trial's numbers (module docstring); v (T, 2) 1 s speeds, com (T, 2)."""
    before = (t > onset - 3.0) & (t <= onset)
    late = (t > onset + p.force_s - min(10.0, p.force_s / 2)) & (t <= onset + p.force_s)
    ref = float(np.nanmean(v[before, 0]))
    release = onset + p.force_s
    return {"speed_before_mps": ref, "speed_change_mps": float(np.nanmean(v[late, 0])) - ref,
            "lateral_offset_m": float(com[np.searchsorted(t, release) - 1, 1] - com[np.searchsorted(t, onset), 1]),
            "recovery_s": recovery_time(t, v[:, 0], ref, release, p.recovery_band_mps, p.recovery_hold_s)}


def recovery_time(t, speed, reference: float, release_s: float, band: float, hold_s: float) -> float | None:
    """Seconds from ``release_s`` to the first time the speed is within ``band`` of
    ``reference`` and stays there for ``hold_s`` (None if never within the series)."""
    after = t >= release_s
    inside = after & (np.abs(speed - reference) < band)
    hold = int(round(hold_s / (t[1] - t[0])))
    for k in np.nonzero(inside)[0]:
        if k + hold <= len(t) and inside[k:k + hold].all():
            return round(float(t[k] - release_s), 2)
    return None


def _mean(values):
    return round(float(np.mean(values)), 4) if len(values) else None
