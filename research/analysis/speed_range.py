"""Speed range: commanded against walked speed, 0.7 to 1.3 m/s (Sec. 6's "steady pace" claim).

Every (speed, seed) is one env of one batched env, walking along the straight path (the
learned policies' target ``PATH_LOOKAHEAD_M`` ahead, as in the impact protocols) for
``seconds``. A seed's walked speed is its forward COM travel after ``settle_s`` divided by
the time; the spread is the standard deviation over the seeds that did not fall.
"""

from __future__ import annotations

import numpy as np

from research.analysis.walking import PATH_LOOKAHEAD_M, start_trials, still_up, trial_loop, write_csv
from research.envs.exo_env import CONTROL_DT, fall_height

COLUMNS = ("controller", "height_m", "speed_cmd_mps", "seed", "speed_mps", "fell")


def speed_range(controller: str = "core-clipped", speeds_mps=None, seeds: int = 6, seconds: float = 30.0,
                settle_s: float = 5.0, height_m: float = 1.8, seed0: int = 0, checkpoint=None, out=None,
                progress: bool = True) -> dict:
    speeds = np.round(np.arange(0.7, 1.3 + 1e-9, 0.1), 2) if speeds_mps is None else np.asarray(speeds_mps, float)
    if speeds.size == 0 or not np.all((speeds > 0) & (speeds < 3)):
        raise ValueError(f"speeds must be in (0, 3) m/s, got {speeds_mps}")
    if seeds < 1 or not seconds > settle_s + 1.0:
        raise ValueError(f"need seeds >= 1 and seconds > settle_s + 1, got {seeds}, {seconds}, {settle_s}")
    cmd = np.repeat(speeds, seeds)
    n = cmd.size
    env, ctrl, obs = start_trials(controller, [height_m] * n, cmd.tolist(), seed0, checkpoint, path="straight",
                                  lookahead_m=PATH_LOOKAHEAD_M)
    fall_h = fall_height(height_m)
    steps = int(round(seconds / CONTROL_DT))
    settle_k = int(round(settle_s / CONTROL_DT)) - 1
    x = np.zeros((steps, n))
    alive = np.ones(n, dtype=bool)

    def on_step(k, obs, state, raw):
        pos = obs["torso_pos"].numpy()
        x[k] = pos[:, 0] + obs["com_pos"].numpy()[:, 0]
        alive[:] &= still_up(obs, fall_h)

    trial_loop(env, ctrl, obs, steps, on_step, f"speed range {controller} {height_m} m", progress)
    env.close()
    walked = (x[-1] - x[settle_k]) / ((steps - 1 - settle_k) * CONTROL_DT)
    seed_of = np.tile(np.arange(seeds), speeds.size) + seed0
    rows = [[controller, height_m, float(cmd[i]), int(seed_of[i]), round(float(walked[i]), 4) if alive[i] else "",
             int(not alive[i])] for i in range(n)]
    if out is not None:
        write_csv(out, COLUMNS, rows)
    per = []
    for j, v in enumerate(speeds):
        sel = slice(j * seeds, (j + 1) * seeds)
        ok = walked[sel][alive[sel]]
        per.append({"speed_cmd_mps": float(v), "falls": int((~alive[sel]).sum()),
                    "mean_speed_mps": round(float(ok.mean()), 4) if ok.size else None,
                    "speed_std_mps": round(float(ok.std()), 4) if ok.size else None})
    return {"controller": controller, "height_m": height_m, "seeds": seeds, "seconds": seconds, "settle_s": settle_s,
            "seed0": seed0, "speeds": per, "out": None if out is None else str(out)}
