"""Persistent forces (Fig. 9): a constant horizontal force at the torso centre for 20 s.

Every trial (one env of one batched env) walks ``settle_s`` along the straight path, takes
a force of ``force_n`` in one of Fig. 8's directions (forward, rearward, lateral; the torso's
heading frame) from ``settle_s + k * phase_step_s`` (repeat k) for ``force_s``, and walks
``after_s`` more. Measured, from the COM's 1 s displacements along (forward) and across
(lateral) the walking line:

* ``survived``: the biped walked to the trial's end (``survival``);
* ``speed_before_mps``: mean forward speed over the 3 s before the force;
* ``speed_change_mps``: mean forward speed over the force's last 10 s (its second half, if
  shorter than 20 s) minus that;
* ``lateral_offset_m``: the COM's lateral displacement over the force;
* ``recovery_s``: time from the release until the forward speed is back within
  ``recovery_band_mps`` of ``speed_before_mps`` and stays there for ``recovery_hold_s``
  (None: not within the trial).

``persistent_force`` takes its config (``configs.PersistentForceConfig``, holding the
protocol's timing, ``PersistentForce``).
"""

from __future__ import annotations

import math
from dataclasses import asdict

import numpy as np

from research.analysis.configs import (PATH_LOOKAHEAD_M, STATURE_DIRECTIONS, PersistentForce, PersistentForceConfig,
                                       from_arguments)
from research.analysis.survival import Survival
from research.analysis.walking import start_trials, trial_loop, write_csv
from research.envs.exo_env import CONTROL_DT

__all__ = ["PersistentForce", "persistent_force", "recovery_time"]
COLUMNS = ("controller", "height_m", "direction", "force_n", "repeat", "t", "speed_mps", "lateral_speed_mps",
           "lateral_m", "force_on", "survived")
SAMPLE_EVERY = 5
"""CSV rows every this many control steps (10 Hz)."""
PERSISTENT_ARGS = ("controller", "forces_n", "directions", "repeats", "height_m", "protocol", "speed_mps", "seed0",
                   "checkpoint", "out", "progress")
"""The parameters before the config, in order (``configs.from_arguments``)."""


def persistent_force(cfg: PersistentForceConfig | str | None = None, *args, progress: bool = True, **kwargs) -> dict:
    """Every (direction, force, repeat) as one env; rows (10 Hz) to ``cfg.out`` and a summary per
    direction and force. (The arguments of the signature before the config, ``PERSISTENT_ARGS``,
    are taken too.)"""
    if not isinstance(cfg, PersistentForceConfig):
        cfg, progress = from_arguments(PersistentForceConfig, PERSISTENT_ARGS, args if cfg is None else (cfg, *args),
                                       kwargs, progress=progress)
    cfg.validate()
    controller, height_m, speed_mps, repeats = cfg.controller, cfg.height_m, cfg.speed_mps, cfg.repeats
    directions, forces = list(cfg.directions), [float(f) for f in cfg.forces_n]
    p = cfg.protocol
    combos = [(d, f, r) for d in directions for f in forces for r in range(repeats)]
    n = len(combos)
    env, ctrl, obs = start_trials(controller, [height_m] * n, [speed_mps] * n, cfg.seed0, cfg.checkpoint, cfg.params,
                                  path="straight", lookahead_m=PATH_LOOKAHEAD_M, payload_kg=cfg.payload_kg)
    onset = p.settle_s + p.phase_step_s * np.array([c[2] for c in combos], float)
    env.perturbations.add(np.arange(n), [c[1] for c in combos], [STATURE_DIRECTIONS[c[0]] for c in combos], onset,
                          p.force_s)
    survival = Survival([height_m] * n)
    window = int(round(1.0 / CONTROL_DT))
    steps = int(math.ceil((onset.max() + p.force_s + p.after_s) / CONTROL_DT))
    com = np.zeros((steps, n, 2))
    alive = np.ones(n, dtype=bool)
    rows = []

    def on_step(k, obs, state, raw):
        pos = obs["torso_pos"].numpy()
        com[k] = pos[:, :2] + obs["com_pos"].numpy()[:, :2]
        alive[:] &= survival((k + 1) * CONTROL_DT, obs)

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
    if cfg.out is not None:
        write_csv(cfg.out, COLUMNS, rows)
    return {"controller": controller, "height_m": height_m, "speed_cmd_mps": speed_mps, "repeats": repeats,
            "seed0": cfg.seed0, "protocol": asdict(p), "results": summary,
            "out": None if cfg.out is None else str(cfg.out)}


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
