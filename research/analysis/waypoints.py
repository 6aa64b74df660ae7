"""Waypoint following (Fig. 10): walk a path of waypoints and measure how closely the torso follows.

Each trial walks one of the four paths of ``commands.PATHS`` (waypoints 1 m apart over
30 m) until the torso passes the last waypoint (or stops walking, ``survival``, or
``max_seconds`` pass); its
torso path is recorded until then (NaN after). The target is the
first waypoint more than ``lookahead_m`` ahead of the torso (training drew targets 3-6 m
ahead; 0 gives the next waypoint). The path's lateral coordinate as a function of the
forward one, ``y_path(x)``, is the waypoints' polyline from the start (0, 0). With the
torso at ``(x(t), y(t))`` and the reference ``r(t) = y_path(x(t))`` (where the path is as
the torso passes it):

* ``mean_error_m``: mean |y(t) - r(t)|;
* ``lag_s``: the delay tau in [-5, 5] s minimising the standard deviation of y(t) - r(t - tau)
  (r beyond the trace: its first or last value): how late the torso follows the path's
  turns, whatever its constant offset; negative: it turns early, cutting towards a target
  that lies ``lookahead_m`` ahead;
* ``static_error_m``: mean |y(t) - r(t - lag)|: the error that remains once the lag is
  taken out (for the step path, the steady offset after the step and the overshoot);
* ``final_error_m``: |y - y_path| at the end of the path.

All measured over the samples with 1 m <= x <= the last waypoint. ``waypoints`` takes its
config (``configs.WaypointsConfig``).
"""

from __future__ import annotations

import math

import numpy as np

from research.analysis.configs import WaypointsConfig, from_arguments
from research.analysis.survival import Survival
from research.analysis.walking import (tracking_renderer, start_trials, trial_loop, walk_overlay,
                                      write_csv, write_video)
from research.envs import commands
from research.envs.exo_env import CONTROL_DT

COLUMNS = ("controller", "steer", "path", "kind", "seed", "t", "torso_x", "torso_y", "waypoint_x", "waypoint_y")
"""Rows of kind ``torso`` (10 Hz samples: the torso and its current target waypoint) and of
kind ``waypoint`` (the path's waypoints, once per path: no seed, time or torso)."""
MAX_LAG_S = 5.0
"""Lags are searched within +-this (s)."""


def path_reference(path_name: str):
    """``y_path(x)`` of a path: its waypoints' polyline from (0, 0), constant beyond the ends."""
    wp = np.vstack([[0.0, 0.0], commands.waypoint_path(path_name)])
    return lambda x: np.interp(x, wp[:, 0], wp[:, 1])


def tracking_errors(t, x, y, reference, x_end: float, max_lag_s: float = MAX_LAG_S) -> dict:
    """The module docstring's errors of one torso trace ``(t, x, y)`` against ``reference``."""
    t, x, y = (np.asarray(a, float) for a in (t, x, y))
    sel = (x >= commands.WAYPOINT_SPACING_M) & (x <= x_end)
    if sel.sum() < 10:
        return {"mean_error_m": None, "static_error_m": None, "lag_s": None, "final_error_m": None}
    r = reference(x)
    dt = t[1] - t[0]
    idx = np.nonzero(sel)[0]
    best = (math.inf, 0)
    end = int(np.nonzero(np.isfinite(x))[0].max())  # the trace's last sample (NaN after a fall)
    m = int(round(max_lag_s / dt))
    for shift in sorted(range(-m, m + 1), key=abs):  # ties go to the smaller |lag|
        rms = float(np.std(y[idx] - r[np.clip(idx - shift, 0, end)]))  # r beyond the trace: its end values
        if rms < best[0] - 1e-12:
            best = (rms, shift)
    shift = best[1]
    late = r[np.clip(idx - shift, 0, end)]
    last = idx[-1]
    return {"mean_error_m": round(float(np.abs(y[sel] - r[sel]).mean()), 4),
            "static_error_m": round(float(np.abs(y[idx] - late).mean()), 4),
            "lag_s": round(shift * dt, 3), "final_error_m": round(float(abs(y[last] - r[last])), 4)}


WAYPOINTS_ARGS = ("controller", "paths", "seeds", "height_m", "speed_mps", "lookahead_m", "max_seconds", "seed0",
                  "checkpoint", "out", "progress", "video_path", "steer")
"""The parameters before the config, in order (``configs.from_arguments``)."""


def waypoints(cfg: WaypointsConfig | str | None = None, *args, progress: bool = True, **kwargs) -> dict:
    """Walk every path of ``cfg`` with ``cfg.seeds`` seeds. All paths in one batch needs one path
    per env, so each path is its own batch of seeds; rows at 10 Hz to ``cfg.out``;
    ``cfg.video``: an MP4 of the first path's first seed. (The arguments of the signature
    before the config, ``WAYPOINTS_ARGS``, are taken too.)"""
    if not isinstance(cfg, WaypointsConfig):
        cfg, progress = from_arguments(WaypointsConfig, WAYPOINTS_ARGS, args if cfg is None else (cfg, *args), kwargs,
                                       {"video_path": "video"}, progress)
    cfg.validate()
    controller, seeds, height_m, seed0, steer, video_path = (cfg.controller, cfg.seeds, cfg.height_m, cfg.seed0,
                                                             cfg.steer, cfg.video)
    paths = list(commands.PATHS if cfg.paths is None else cfg.paths)
    rows, results = [], []
    for name in paths:
        env, ctrl, obs = start_trials(controller, [height_m] * seeds, [cfg.speed_mps] * seeds, seed0, cfg.checkpoint,
                                      path=name, lookahead_m=cfg.lookahead_m, steer=steer, payload_kg=cfg.payload_kg)
        survival = Survival([height_m] * seeds)
        x_end = float(env.path[-1, 0])
        trace, targets = [], []
        alive = np.ones(seeds, dtype=bool)
        active = np.ones(seeds, dtype=bool)  # up and not yet past the last waypoint
        frames, renderer, overlay = (([], tracking_renderer(env), walk_overlay(env)) if video_path and name == paths[0]
                                     else (None, None, None))

        def on_step(k, obs, state, raw):
            pos = obs["torso_pos"].numpy()
            alive[:] &= survival((k + 1) * CONTROL_DT, obs) | ~active  # a fall after the path's end is not counted
            active[:] &= alive & (pos[:, 0] <= x_end)
            trace.append(np.where(active[:, None], pos[:, :2], np.nan))
            targets.append(obs["target_xy"].numpy().copy())
            if frames is not None and k % 2 == 0:
                frames.append(renderer.frame(0, overlay=overlay()))

        trial_loop(env, ctrl, obs, int(round(cfg.max_seconds / CONTROL_DT)), on_step, f"waypoints {controller} {name}",
                   progress, stop=lambda: not active.any())
        env.close()
        if frames is not None:
            write_video(video_path, frames)
        trace, targets = np.array(trace), np.array(targets)
        t = (np.arange(len(trace)) + 1) * CONTROL_DT
        ref = path_reference(name)
        per_seed = []
        for s in range(seeds):
            e = tracking_errors(t, trace[:, s, 0], trace[:, s, 1], ref, x_end)
            per_seed.append({"seed": seed0 + s, "fell": bool(not alive[s]), "reached_end": bool(alive[s]), **e})
            for k in np.nonzero(np.isfinite(trace[:, s, 0]))[0][::5]:
                rows.append([controller, int(steer), name, "torso", seed0 + s, round(float(t[k]), 2), round(float(trace[k, s, 0]), 4),
                             round(float(trace[k, s, 1]), 4), round(float(targets[k, s, 0]), 4),
                             round(float(targets[k, s, 1]), 4)])
        rows += [[controller, int(steer), name, "waypoint", "", "", "", "", float(wx), float(wy)] for wx, wy in env.path]
        good = [p for p in per_seed if not p["fell"] and p["mean_error_m"] is not None]
        agg = {k: (round(float(np.mean([p[k] for p in good])), 4) if good else None)
               for k in ("mean_error_m", "static_error_m", "lag_s", "final_error_m")}
        agg_max = {f"{k}_max": (round(float(np.max([p[k] for p in good])), 4) if good else None)
                   for k in ("static_error_m", "lag_s")}
        results.append({"path": name, "falls": int((~alive).sum()), **agg, **agg_max, "seeds": per_seed})
    if cfg.out is not None:
        write_csv(cfg.out, COLUMNS, rows)
    return {"controller": controller, "steer": steer, "height_m": height_m, "speed_cmd_mps": cfg.speed_mps,
            "lookahead_m": cfg.lookahead_m,
            "seeds": seeds, "seed0": seed0, "paths": results, "out": None if cfg.out is None else str(cfg.out)}
