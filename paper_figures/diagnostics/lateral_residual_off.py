"""The committed global policy with its lateral foot residual scaled at evaluation (0: off),
the policy otherwise as trained: 300 N pushes forward, left and right (6 seeds each) and a
60 s walk (10 seeds), 1.8 m, along the straight line (paper_figures/results.md).

    .venv/bin/python paper_figures/diagnostics/lateral_residual_off.py SCALE
"""

import json
import math
import sys
from dataclasses import replace

from research.algos.policy import GlobalPolicy
from research.analysis import walking


def main(scale: float) -> dict:
    make = walking.make_controller

    def scaled(name, heights, *args, **kwargs):
        ctrl = make(name, heights, *args, **kwargs)
        if isinstance(ctrl, GlobalPolicy):
            b = ctrl.layer.bounds
            ctrl.layer.bounds = replace(b, foot_m=(b.foot_m[0], b.foot_m[1] * scale, b.foot_m[2]))
        return ctrl

    walking.make_controller = scaled
    out = {"lateral_scale": scale}
    for name, direction in {"forward": math.pi / 2, "left": 0.0, "right": math.pi}.items():
        push = walking.Push(force_n=300.0, direction_rad=direction)
        r = walking.run_walk("global", 1.8, 1.0, push.start_s + push.phase_step_s * 6 + 5.0, 6, push=push,
                             path="straight", progress=False)
        out[f"{name}_survived_of_6"] = 6 - r["falls"]
    r = walking.run_walk("global", 1.8, 1.0, 60.0, 10, path="straight", progress=False)
    out["walk_falls_of_10"], out["lateral_drift_m"] = r["falls"], r["lateral_drift_m"]
    return out


if __name__ == "__main__":
    print(json.dumps(main(float(sys.argv[1]))))
