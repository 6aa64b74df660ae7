"""Speed range: commanded against walked speed, 0.7 to 1.3 m/s (Sec. 6's "steady pace" claim).

Every (speed, seed) is one env of one batched env, walking along the straight path (the
learned policies' target ``PATH_LOOKAHEAD_M`` ahead, as in the impact protocols) for
``seconds``. A seed's walked speed is its forward COM travel after ``settle_s`` divided by
the time; the spread is the standard deviation over the seeds that did not fall (that walked
to the trial's end: ``survival``). ``speed_range`` takes its config
(``configs.SpeedRangeConfig``).
"""

from __future__ import annotations

import numpy as np

from research.analysis.configs import PATH_LOOKAHEAD_M, SpeedRangeConfig, from_arguments
from research.analysis.survival import Survival
from research.analysis.walking import start_trials, trial_loop, write_csv
from research.envs.exo_env import CONTROL_DT

COLUMNS = ("controller", "height_m", "speed_cmd_mps", "seed", "speed_mps", "fell")
SPEED_RANGE_ARGS = ("controller", "speeds_mps", "seeds", "seconds", "settle_s", "height_m", "seed0", "checkpoint", "out",
                    "progress")
"""The parameters before the config, in order (``configs.from_arguments``)."""


def speed_range(cfg: SpeedRangeConfig | str | None = None, *args, progress: bool = True, **kwargs) -> dict:
    """Every commanded speed of ``cfg`` on ``cfg.seeds`` seeds, in one batch; rows to ``cfg.out``.
    (The arguments of the signature before the config, ``SPEED_RANGE_ARGS``, are taken too.)"""
    if not isinstance(cfg, SpeedRangeConfig):
        cfg, progress = from_arguments(SpeedRangeConfig, SPEED_RANGE_ARGS, args if cfg is None else (cfg, *args),
                                       kwargs, progress=progress)
    cfg.validate()
    controller, height_m, seeds, seconds, settle_s = cfg.controller, cfg.height_m, cfg.seeds, cfg.seconds, cfg.settle_s
    speeds, seed0 = np.asarray(cfg.speeds_mps, float), cfg.seed0
    cmd = np.repeat(speeds, seeds)
    n = cmd.size
    env, ctrl, obs = start_trials(controller, [height_m] * n, cmd.tolist(), seed0, cfg.checkpoint, path="straight",
                                  lookahead_m=PATH_LOOKAHEAD_M, payload_kg=cfg.payload_kg)
    survival = Survival([height_m] * n)
    steps = int(round(seconds / CONTROL_DT))
    settle_k = int(round(settle_s / CONTROL_DT)) - 1
    x = np.zeros((steps, n))
    alive = np.ones(n, dtype=bool)

    def on_step(k, obs, state, raw):
        pos = obs["torso_pos"].numpy()
        x[k] = pos[:, 0] + obs["com_pos"].numpy()[:, 0]
        alive[:] &= survival((k + 1) * CONTROL_DT, obs)

    trial_loop(env, ctrl, obs, steps, on_step, f"speed range {controller} {height_m} m", progress)
    env.close()
    walked = (x[-1] - x[settle_k]) / ((steps - 1 - settle_k) * CONTROL_DT)
    seed_of = np.tile(np.arange(seeds), speeds.size) + seed0
    rows = [[controller, height_m, float(cmd[i]), int(seed_of[i]), round(float(walked[i]), 4) if alive[i] else "",
             int(not alive[i])] for i in range(n)]
    if cfg.out is not None:
        write_csv(cfg.out, COLUMNS, rows)
    per = []
    for j, v in enumerate(speeds):
        sel = slice(j * seeds, (j + 1) * seeds)
        ok = walked[sel][alive[sel]]
        per.append({"speed_cmd_mps": float(v), "falls": int((~alive[sel]).sum()),
                    "mean_speed_mps": round(float(ok.mean()), 4) if ok.size else None,
                    "speed_std_mps": round(float(ok.std()), 4) if ok.size else None})
    return {"controller": controller, "height_m": height_m, "seeds": seeds, "seconds": seconds, "settle_s": settle_s,
            "seed0": seed0, "speeds": per, "out": None if cfg.out is None else str(cfg.out)}
