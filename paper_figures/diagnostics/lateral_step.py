"""Where the feet land after a 300 N push to the left (paper_figures/results.md, "Why the
policies lose laterally"): per touchdown, the landing foot and its target relative to the COM
(world y, m) and the COM's sideways speed, for 6 seeds pushed at 6 + 0.07 k s, 1.8 m.

    .venv/bin/python paper_figures/diagnostics/lateral_step.py core-clipped|global [CHECKPOINT]
"""

import json
import sys

import numpy as np

from research.analysis.walking import PATH_LOOKAHEAD_M, start_trials, still_up, trial_loop
from research.envs.exo_env import CONTROL_DT, fall_height

SEEDS = 6


def main(controller: str, checkpoint: str | None = None) -> dict:
    env, ctrl, obs = start_trials(controller, [1.8] * SEEDS, [1.0] * SEEDS, 0, checkpoint, path="straight",
                                  lookahead_m=PATH_LOOKAHEAD_M)
    for k in range(SEEDS):
        env.perturbations.add(np.array([k]), 300.0, 0.0, 6.0 + 0.07 * k)
    fall_h = fall_height([1.8] * SEEDS)
    touchdowns, fell, prev = {k: [] for k in range(SEEDS)}, [None] * SEEDS, {}

    def on_step(i, obs, state, raw):
        t = (i + 1) * CONTROL_DT
        up = still_up(obs, fall_h)
        # The landing leg's foot and target one tick before touchdown: at the touchdown tick
        # the raw outputs already belong to the next swing leg.
        foot, target = prev.get("foot"), prev.get("target")
        prev["foot"], prev["target"] = raw["swing_foot"].numpy(), raw["foot_target"].numpy()
        if foot is None:
            return
        com_vy = (obs["torso_linvel"] + obs["com_vel"]).numpy()[:, 1]
        for k in range(SEEDS):
            if fell[k] is None and not up[k]:
                fell[k] = round(t, 2)
            if raw["touchdown"][k] and 5.8 < t < 9.0 and fell[k] is None:
                touchdowns[k].append({"t": round(t, 2), "stance": int(raw["stance"][k]),
                                      "foot_y": round(float(foot[k, 1]), 3), "target_y": round(float(target[k, 1]), 3),
                                      "com_vy": round(float(com_vy[k]), 3)})

    trial_loop(env, ctrl, obs, 500, on_step, progress=False)
    return {"controller": controller, "fell_at_s": fell, "touchdowns_seed_0": touchdowns[0],
            "touchdowns_seed_1": touchdowns[1]}


if __name__ == "__main__":
    print(json.dumps(main(*sys.argv[1:3]), indent=1))
