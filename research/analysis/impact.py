"""Impact scans (Figs. 7 and 8): 0.1 s pushes at the torso centre, escalated until the biped falls.

Every trial is one env of one batched env: a stature, a push direction (Fig. 7's angle in
the torso's heading frame, ``perturbations.push_direction``) and a repeat index. A trial
walks ``settle_s`` unpushed, then takes impacts of ``first_n``, ``first_n + step_n``, ...
The first impact of repeat k comes at ``settle_s + k * phase_step_s``, so that the repeats
hit different gait phases; every later one a random 0-``jitter_s`` s after the biped has
recovered (so that recovery, which tends to complete at one gait phase, does not fix the
phase of the next impact).

**Every trial draws from its own random stream**, seeded with (seed, its index in the scan):
its start (``EnvConfig.trial_index0``) and its jitters. So a trial's draws do not depend on
the batch it runs in, and ``workers`` K > 1 splits the trials into K contiguous shares, each
a batched env of its own in a process of its own (one thread each), with the same draws.

**Recovery** from an impact, judged from the simulation: at least ``min_gap_s`` after the
impact ended, the biped has walked normally for ``hold_s`` without a break, where normal is
a torso angle P below ``max_angle_rad`` and a 1 s COM path speed within ``speed_band_mps``
of the trial's own unpushed speed (its 1 s path speed averaged over the 2 s before the
first impact). A trial ends at the first impact it does not recover from: a fall (the biped
stops walking: ``survival``), or no recovery within ``timeout_s`` after the impact.
Its score, ``max_force_survived_n``, is the largest impact it recovered from (0 if none);
a trial that falls before its first impact scores 0 with ``walked_unpushed`` false. A trial
that recovers from ``max_n`` ends there (outcome ``cap``).

The protocols walk along the straight path y = 0 (``commands.ALL_PATHS``), the learned
policies' target ``PATH_LOOKAHEAD_M`` ahead, so that forward and lateral mean the same for every
controller; the core controllers ignore targets.

``impact_scan`` and ``stature_scan`` take their configs (``configs.ImpactScanConfig``,
``configs.StatureScanConfig``, holding the ``Escalation``).
"""

from __future__ import annotations

import math
from dataclasses import asdict

import numpy as np
from tqdm import tqdm

from research.analysis import configs
from research.analysis.configs import (PATH_LOOKAHEAD_M, STATURE_DIRECTIONS, Escalation, ImpactScanConfig,
                                       StatureScanConfig, from_arguments)
from research.analysis.survival import Survival
from research.analysis.walking import start_trials, trial_loop, write_csv
from research.envs.exo_env import CONTROL_DT

__all__ = ["Escalation", "STATURE_DIRECTIONS", "direction_range", "impact_scan", "run_escalation", "stature_scan"]
OUTCOMES = ("fell", "not_recovered", "cap", "fell_unpushed", "unstable")
IMPACT_COLUMNS = ("controller", "height_m", "direction_rad", "direction", "repeat", "max_force_survived_n",
                  "ended_at_force_n", "outcome", "walked_unpushed", "impacts_survived", "end_s",
                  "eq14_engaged_fraction")
"""``eq14_engaged_fraction``: the fraction of the trial's control ticks on which Eq. 10's
stance solution asked for a ground reaction force outside Eq. 11's friction cone (core-clipped:
its decay loop, Eq. 14, engaged; raw-core: it would have), over the whole trial from launch
to its end, pushes and recoveries included."""


def direction_range(start: float, stop: float, step: float) -> np.ndarray:
    """``configs.direction_range`` as an array: ``start`` to ``stop`` inclusive every ``step`` rad."""
    return np.asarray(configs.direction_range(start, stop, step))


class _Escalator:
    """Per-trial escalation state, advanced once per control step (all arrays (N,))."""

    def __init__(self, env, heights, directions, repeats_idx, esc: Escalation, seed: int, trial_index0: int = 0):
        n = len(heights)
        self.env, self.esc, self.n = env, esc, n
        self.directions = np.asarray(directions, float)
        impacts = 2 + int((esc.max_n - esc.first_n) // esc.step_n)
        # Trial i's jitters, drawn from its own stream: the same in any batch (the module docstring).
        self.jitters = np.array([np.random.default_rng([seed + 7919, trial_index0 + i]).uniform(0.0, esc.jitter_s, impacts)
                                 for i in range(n)]).reshape(n, impacts)
        self.survival = Survival(heights)
        self.window = int(round(1.0 / CONTROL_DT))
        self.xy = np.zeros((self.window + 1, n, 2))  # ring buffer of COM xy, 1 s
        self.ref_sum, self.ref_count = np.zeros(n), 0
        self.force = np.full(n, esc.first_n)  # the impact scheduled or last applied
        self.impact_start = esc.settle_s + esc.phase_step_s * np.asarray(repeats_idx, float)
        self.survived = np.zeros(n)
        self.impacts = np.zeros(n, dtype=np.int64)
        self.normal_since = np.full(n, np.nan)
        self.done = np.zeros(n, dtype=bool)
        self.outcome = np.array([""] * n, dtype=object)
        self.end_s = np.full(n, np.nan)
        self.walked_unpushed = np.ones(n, dtype=bool)
        self.cone_ticks, self.ticks = np.zeros(n), np.zeros(n)  # Eq. 14's engagement while the trial runs
        env.perturbations.add(np.arange(n), self.force, self.directions, self.impact_start, esc.duration_s)

    def _end(self, ids, outcome, t):
        self.done[ids] = True
        self.outcome[ids] = outcome
        self.end_s[ids] = t

    def __call__(self, k, obs, state, raw) -> None:
        esc, t = self.esc, (k + 1) * CONTROL_DT
        if "left_cone" in raw:  # a core controller, or a policy on one
            self.ticks += ~self.done
            self.cone_ticks += raw["left_cone"].numpy() & ~self.done
        self.survival(t, obs)
        pos = obs["torso_pos"].numpy()
        com_xy = pos[:, :2] + obs["com_pos"].numpy()[:, :2]
        self.xy[k % (self.window + 1)] = com_xy
        if k < self.window:
            return
        speed = np.linalg.norm(com_xy - self.xy[(k + 1) % (self.window + 1)], axis=-1) / (self.window * CONTROL_DT)
        if esc.settle_s - 2.0 < t <= esc.settle_s:
            self.ref_sum += speed
            self.ref_count += 1
        live = ~self.done
        unstable = obs["unstable"].numpy().reshape(-1) & live
        self._end(np.nonzero(unstable)[0], "unstable", t)
        fell = live & ~unstable & ~self.survival.alive()
        unpushed = fell & (self.impacts == 0) & (t < self.impact_start)
        self.walked_unpushed[unpushed] = False
        self._end(np.nonzero(unpushed)[0], "fell_unpushed", t)
        self._end(np.nonzero(fell & ~unpushed)[0], "fell", t)
        live = ~self.done
        if self.ref_count == 0:
            return
        ref = self.ref_sum / self.ref_count
        angle = obs["torso_angle"][:, 0].numpy()
        normal = (angle < esc.max_angle_rad) & (np.abs(speed - ref) < esc.speed_band_mps)
        self.normal_since = np.where(normal, np.where(np.isnan(self.normal_since), t, self.normal_since), np.nan)
        impact_end = self.impact_start + esc.duration_s
        waiting = live & (t >= impact_end)
        recovered = waiting & (t >= impact_end + esc.min_gap_s) & (self.normal_since <= t - esc.hold_s + 1e-9)
        timed_out = waiting & ~recovered & (t > impact_end + esc.timeout_s)
        self._end(np.nonzero(timed_out)[0], "not_recovered", t)
        if recovered.any():
            ids = np.nonzero(recovered)[0]
            self.survived[ids] = self.force[ids]
            self.impacts[ids] += 1
            capped = ids[self.force[ids] + esc.step_n > esc.max_n + 1e-9]
            self._end(capped, "cap", t)
            ids = ids[self.force[ids] + esc.step_n <= esc.max_n + 1e-9]
            if ids.size:
                self.force[ids] += esc.step_n
                self.impact_start[ids] = t + CONTROL_DT + self.jitters[ids, self.impacts[ids]]
                self.env.perturbations.clear(ids)  # their last impact is over
                self.env.perturbations.add(ids, self.force[ids], self.directions[ids], self.impact_start[ids],
                                           esc.duration_s)


def run_escalation(controller: str, heights, directions, repeats_idx, esc: Escalation = Escalation(),
                   speed_mps: float = 1.0, seed0: int = 0, checkpoint=None, progress: bool = True,
                   desc: str = "impact scan", payload_kg: float = 0.0, workers: int = 1,
                   params_path=None) -> dict[str, np.ndarray]:
    """Escalate every trial (one env each: ``heights``, ``directions``, ``repeats_idx`` per trial)
    until its end, ``payload_kg`` on every backpack, in one batch or split across ``workers``
    processes; ``params_path`` a core controller's parameter file (None: the committed one);
    returns per-trial arrays (the module docstring's quantities)."""
    esc.validate()
    n = len(heights)
    if not (len(directions) == len(repeats_idx) == n) or n == 0:
        raise ValueError("give one stature, direction and repeat index per trial (at least one trial)")
    steps = int(math.ceil(esc.max_seconds(int(np.max(repeats_idx)) + 1) / CONTROL_DT))
    args = (controller, esc, speed_mps, seed0, checkpoint, params_path, payload_kg, steps)
    heights, directions, repeats_idx = (np.asarray(a) for a in (heights, directions, repeats_idx))
    if workers <= 1:
        return _escalate(*args, heights, directions, repeats_idx, 0, desc, progress)
    from concurrent.futures import ProcessPoolExecutor
    from multiprocessing import get_context

    bounds = np.linspace(0, n, min(workers, n) + 1).round().astype(int)
    shares = [(a, b) for a, b in zip(bounds[:-1], bounds[1:]) if b > a]
    with ProcessPoolExecutor(len(shares), mp_context=get_context("spawn")) as pool:
        futures = [pool.submit(_escalate, *args, heights[a:b], directions[a:b], repeats_idx[a:b], a, desc, False,
                               threads=1) for a, b in shares]
        parts = [f.result() for f in tqdm(futures, desc=f"{desc} ({len(shares)} workers)", disable=not progress)]
    return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}


def _escalate(controller, esc, speed_mps, seed0, checkpoint, params_path, payload_kg, steps, heights, directions,
              repeats_idx, trial_index0, desc, progress, threads=None) -> dict[str, np.ndarray]:
    """``run_escalation``'s trials ``trial_index0``, ``trial_index0 + 1``, ... in one batched env."""
    if threads is not None:  # a worker process: one thread, as many workers as cores
        import torch

        torch.set_num_threads(threads)
    n = len(heights)
    env, ctrl, obs = start_trials(controller, heights, [speed_mps] * n, seed0, checkpoint, params_path, path="straight",
                                  lookahead_m=PATH_LOOKAHEAD_M, payload_kg=payload_kg, trial_index0=trial_index0,
                                  threads=threads)
    esc_state = _Escalator(env, heights, directions, repeats_idx, esc, seed0, trial_index0)
    trial_loop(env, ctrl, obs, steps, esc_state, desc, progress, stop=lambda: bool(esc_state.done.all()))
    env.close()
    s = esc_state
    return {"max_force_survived_n": s.survived, "ended_at_force_n": np.where(s.walked_unpushed, s.force, 0.0),
            "outcome": s.outcome, "walked_unpushed": s.walked_unpushed, "impacts_survived": s.impacts,
            "end_s": s.end_s,
            "eq14_engaged_fraction": np.divide(s.cone_ticks, s.ticks, out=np.full(n, np.nan), where=s.ticks > 0)}


def _rows(controller, heights, directions, names, repeats_idx, res) -> list[dict]:
    return [{"controller": controller, "height_m": round(float(heights[i]), 4),
             "direction_rad": round(float(directions[i]), 6), "direction": names[i], "repeat": int(repeats_idx[i]),
             "max_force_survived_n": float(res["max_force_survived_n"][i]),
             "ended_at_force_n": float(res["ended_at_force_n"][i]), "outcome": res["outcome"][i],
             "walked_unpushed": bool(res["walked_unpushed"][i]), "impacts_survived": int(res["impacts_survived"][i]),
             "end_s": round(float(res["end_s"][i]), 2),
             "eq14_engaged_fraction": round(float(res["eq14_engaged_fraction"][i]), 5)} for i in range(len(heights))]


def _stats(values) -> dict:
    v = np.asarray(values, float)
    return {"mean_n": round(float(v.mean()), 1), "min_n": float(v.min()), "max_n": float(v.max())}


IMPACT_ARGS = ("controller", "height_m", "directions", "repeats", "esc", "speed_mps", "seed0", "checkpoint", "out",
               "progress")
STATURE_ARGS = ("controller", "heights_m", "repeats", "esc", "speed_mps", "seed0", "checkpoint", "out", "progress")
"""The protocols' parameters before their configs, in order (``configs.from_arguments``)."""
RENAMES = {"directions": "directions_rad", "esc": "escalation"}


def impact_scan(cfg: ImpactScanConfig | str | None = None, *args, progress: bool = True, **kwargs) -> dict:
    """Fig. 7: every direction ``cfg.repeats`` times at one stature; rows to ``cfg.out`` (CSV)
    and the per-direction mean, min and max of the largest force survived. (The arguments of
    the signature before the config, ``IMPACT_ARGS``, are taken too.)"""
    if not isinstance(cfg, ImpactScanConfig):
        cfg, progress = from_arguments(ImpactScanConfig, IMPACT_ARGS, args if cfg is None else (cfg, *args), kwargs,
                                       RENAMES, progress)
    cfg.validate()
    directions, repeats, esc = np.asarray(cfg.directions_rad, float), cfg.repeats, cfg.escalation
    dirs = np.repeat(directions, repeats)
    reps = np.tile(np.arange(repeats), len(directions))
    heights = np.full(dirs.size, cfg.height_m)
    res = run_escalation(cfg.controller, heights, dirs, reps, esc, cfg.speed_mps, cfg.seed0, cfg.checkpoint, progress,
                         f"impact scan {cfg.controller} {cfg.height_m} m", cfg.payload_kg, cfg.workers, cfg.params)
    rows = _rows(cfg.controller, heights, dirs, [""] * dirs.size, reps, res)
    if cfg.out is not None:
        write_csv(cfg.out, IMPACT_COLUMNS, [[r[c] for c in IMPACT_COLUMNS] for r in rows])
    per_dir = []
    for j, d in enumerate(directions):
        sel = res["max_force_survived_n"][j * repeats:(j + 1) * repeats]
        engaged = res["eq14_engaged_fraction"][j * repeats:(j + 1) * repeats]
        per_dir.append({"direction_rad": round(float(d), 4), **_stats(sel),
                        "eq14_engaged_fraction": None if np.isnan(engaged).all() else round(float(np.nanmean(engaged)), 5)})
    means = [p["mean_n"] for p in per_dir]
    return {"controller": cfg.controller, "height_m": cfg.height_m, "speed_cmd_mps": cfg.speed_mps, "repeats": repeats,
            "seed0": cfg.seed0, "escalation": asdict(esc), "directions": per_dir,
            "weakest_direction_rad": per_dir[int(np.argmin(means))]["direction_rad"],
            "min_mean_n": float(min(means)), "outcomes": _count(res["outcome"]),
            "out": None if cfg.out is None else str(cfg.out)}


def stature_scan(cfg: StatureScanConfig | str | None = None, *args, progress: bool = True, **kwargs) -> dict:
    """Fig. 8: forward, rearward and lateral escalations at every stature, in one batch. (The
    arguments of the signature before the config, ``STATURE_ARGS``, are taken too.)"""
    if not isinstance(cfg, StatureScanConfig):
        cfg, progress = from_arguments(StatureScanConfig, STATURE_ARGS, args if cfg is None else (cfg, *args), kwargs,
                                       RENAMES, progress)
    cfg.validate()
    heights_m, repeats, esc = np.asarray(cfg.heights_m, float), cfg.repeats, cfg.escalation
    names = list(STATURE_DIRECTIONS)
    combos = [(h, name, r) for h in heights_m for name in names for r in range(repeats)]
    heights = np.array([c[0] for c in combos], float)
    dnames = [c[1] for c in combos]
    dirs = np.array([STATURE_DIRECTIONS[c] for c in dnames])
    reps = np.array([c[2] for c in combos])
    res = run_escalation(cfg.controller, heights, dirs, reps, esc, cfg.speed_mps, cfg.seed0, cfg.checkpoint, progress,
                         f"stature scan {cfg.controller}", cfg.payload_kg, cfg.workers, cfg.params)
    rows = _rows(cfg.controller, heights, dirs, dnames, reps, res)
    if cfg.out is not None:
        write_csv(cfg.out, IMPACT_COLUMNS, [[r[c] for c in IMPACT_COLUMNS] for r in rows])
    per = []
    for h in heights_m:
        entry = {"height_m": round(float(h), 2)}
        for name in names:
            sel = [i for i, c in enumerate(combos) if c[0] == h and c[1] == name]
            entry[name] = _stats(res["max_force_survived_n"][sel])
        sel = [i for i, c in enumerate(combos) if c[0] == h]
        entry["walked_unpushed"] = int(res["walked_unpushed"][sel].sum())
        entry["trials"] = len(sel)
        per.append(entry)
    return {"controller": cfg.controller, "speed_cmd_mps": cfg.speed_mps, "repeats": repeats, "seed0": cfg.seed0,
            "escalation": asdict(esc), "statures": per, "outcomes": _count(res["outcome"]),
            "out": None if cfg.out is None else str(cfg.out)}


def _count(outcomes) -> dict:
    return {o: int((np.asarray(outcomes) == o).sum()) for o in OUTCOMES if (np.asarray(outcomes) == o).any()}
