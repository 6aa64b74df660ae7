"""Core parameter files side by side, each in one batch with the others (results.md, "Speed
regulation"): core-clipped at 1.8 m along the straight line.

    .venv/bin/python paper_figures/diagnostics/speed_regulation.py walk FILE [FILE ...]
    .venv/bin/python paper_figures/diagnostics/speed_regulation.py push FILE [FILE ...]

``walk``: 10 seeds (100-109) × 60 s at 0.7, 1.0 and 1.3 m/s, the gait measurements of
``research walk --json``. ``push``: 300 N for 0.1 s at 1.0 m/s forward, rearward, left and
right, 6 seeds (0-5, pushed at 6 + 0.07 k s), 11 s trials. One JSON line per file and group.
The batch holds every file's groups, so a file's numbers depend (to the last bits, which 60 s
of walking can amplify into a fall) on the files beside it: the results name the files walked
together. The files of results.md: the committed ``research/control/params/core_1.8m.json``,
``core_1.8m_before_speed_regulation.json`` beside it, and the first committed settings (the
force from 0.7 m/s), ``git show b927c1e:research/control/params/core_1.8m.json``.
"""

import json
import sys

from research.analysis.configs import PUSH_DIRECTIONS, Push
from research.analysis.walking import Trial, run_walk
from research.control.core import load_params

SPEEDS_MPS = (0.7, 1.0, 1.3)
WALK_KEYS = ("mean_speed_mps", "falls", "fell_at_s", "max_torso_angle_rad", "step_length_m", "cadence_steps_per_min",
             "knee_at_touchdown_rad", "stance_knee_work_j", "ankle_at_stop_fraction", "trailing_load_n",
             "forward_impulse_quarters_n_s", "lateral_drift_m")


def walk(files: list[str]) -> list[dict]:
    params = [load_params("core-clipped", f) for f in files for _ in SPEEDS_MPS]
    res = run_walk(Trial("core-clipped", 1.8, [v for _ in files for v in SPEEDS_MPS], 60.0, 10, seed0=100,
                         path="straight", params=params), progress=False)
    return [{"file": f, "speed_cmd": v, **{k: res[i * len(SPEEDS_MPS) + j].get(k) for k in WALK_KEYS}}
            for i, f in enumerate(files) for j, v in enumerate(SPEEDS_MPS)]


def push(files: list[str]) -> list[dict]:
    groups = [(f, d) for f in files for d in PUSH_DIRECTIONS]
    pushes = tuple(Push(300.0, PUSH_DIRECTIONS[d]) for _, d in groups)
    res = run_walk(Trial("core-clipped", 1.8, 1.0, 11.0, 6, push=pushes, path="straight",
                         params=[load_params("core-clipped", f) for f, _ in groups]), progress=False)
    return [{"file": f, "direction": d, "survived": 6 - r["falls"], "of": 6, "fell_at_s": r["fell_at_s"]}
            for (f, d), r in zip(groups, res)]


if __name__ == "__main__":
    if len(sys.argv) < 3 or sys.argv[1] not in ("walk", "push"):
        sys.exit(__doc__)
    for row in {"walk": walk, "push": push}[sys.argv[1]](sys.argv[2:]):
        print(json.dumps(row), flush=True)
