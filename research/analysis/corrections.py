"""Each correction of the core controller switched off alone (the README's corrections table).

    .venv/bin/python -m research.analysis.corrections [--out JSON]

Core-clipped at 1.8 m and 1.0 m/s, the committed parameters with one switch at its "off"
value: 10 seeds x 20 s of walking, and 6 seeds of a 300 N push to the left (0.1 s at
6 + 0.07 k s), the trials of ``research walk`` and ``research push``.
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import replace
from pathlib import Path

from research.analysis.walking import Push, Trial, run_walk
from research.control.core import load_params

OFF = {
    "heading_hold": False, "stance_knee_support": 0.0, "foot_feedback_per_s": 0.0,
    "offset_gravity_compensation": False, "swing_inertia_ff": 0.0, "swing_reaction_compensation": False,
    "no_crossing": False, "lateral_swing_speedup_s_per_mps": 0.0, "ankle_level_kp": 0.0,
    "ds_torso_speed": True, "reflex_knee_free": True,
}
"""Each correction's switch and its off value (the last two: the paper's double support from the
torso's speed and its reflex without knee damping, where the committed file keeps the COM's
speed and the damping)."""


def measure(walk_seeds: int = 10, walk_s: float = 20.0, push_seeds: int = 6, progress: bool = False) -> list[dict]:
    base = load_params()
    rows = []
    for name, value in {"none (committed)": None, **OFF}.items():
        p = base if value is None else replace(base, **{name: value})
        w = run_walk(Trial("core-clipped", 1.8, 1.0, walk_s, walk_seeds, params=p), progress=progress)
        push = Push(300.0, 0.0)
        q = run_walk(Trial("core-clipped", 1.8, 1.0, push.start_s + push.phase_step_s * push_seeds + 5.0, push_seeds,
                           push=push, params=p), progress=progress)
        rows.append({"off": name, "walk_falls": w["falls"], "speed_mps": w.get("mean_speed_mps"),
                     "lateral_drift_m": w.get("lateral_drift_m"), "torso_yaw_rms_rad": w.get("torso_yaw_rms_rad"),
                     "left_300n_survived": push_seeds - q["falls"]})
    return rows


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, help="write the rows as JSON here too")
    args = parser.parse_args(argv)
    rows = measure(progress=True)
    text = json.dumps(rows, indent=1)
    if args.out:
        args.out.write_text(text + "\n")
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
