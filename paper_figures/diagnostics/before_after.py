"""The core and the global policy before and after the speed regulation (issue 29; results.md,
"Before and after the speed regulation"): 1.8 m along the straight line, every command.

    .venv/bin/python paper_figures/diagnostics/before_after.py                  # all four arms
    .venv/bin/python paper_figures/diagnostics/before_after.py --arms core      # the two cores
    .venv/bin/python paper_figures/diagnostics/before_after.py --policy-after runs/global_sym_explore_seed0/policy.pt

The arms: the core with ``core_1.8m_before_speed_regulation.json`` and with the committed
``core_1.8m.json`` (one batch, the two files side by side), the global policy before (the
default until the retrain, kept as ``global_sym_explore_before_speed_regulation.pt``, which runs
on the parameters it trained on) and after (``--policy-after``: a policy trained on the
regulated core, e.g. the committed ``global_sym_explore.pt``). 10 seeds (100-109) × 60 s at 0.7,
1.0, 1.15 and 1.3 m/s. Prints one JSON line per arm and command, then the markdown table.
"""

import argparse
import json
from pathlib import Path

from research.algos.policy import CHECKPOINT_DIR
from research.analysis.walking import Trial, run_walk
from research.control.core import load_params

PARAMS = Path(__file__).resolve().parents[2] / "research" / "control" / "params"
CORES = {"core before": PARAMS / "core_1.8m_before_speed_regulation.json", "core after": PARAMS / "core_1.8m.json"}
POLICY_BEFORE = CHECKPOINT_DIR / "global_sym_explore_before_speed_regulation.pt"
SPEEDS_MPS = (0.7, 1.0, 1.15, 1.3)
COLUMNS = (("mean_speed_mps", "speed (m/s)"), ("step_length_m", "step (m)"), ("cadence_steps_per_min", "cadence (/min)"),
           ("max_torso_angle_rad", "torso max (rad)"), ("stance_knee_work_j", "knee work (J)"), ("falls", "falls"))


def core_rows(seeds: int, seconds: float) -> list[dict]:
    names = list(CORES)
    params = [load_params("core-clipped", CORES[n]) for n in names for _ in SPEEDS_MPS]
    res = run_walk(Trial("core-clipped", 1.8, [v for _ in names for v in SPEEDS_MPS], seconds, seeds, seed0=100,
                         path="straight", params=params), progress=False)
    return [{"arm": n, "speed_cmd": v, **res[i * len(SPEEDS_MPS) + j]} for i, n in enumerate(names)
            for j, v in enumerate(SPEEDS_MPS)]


def policy_rows(arm: str, checkpoint: Path, seeds: int, seconds: float) -> list[dict]:
    res = run_walk(Trial("global", 1.8, list(SPEEDS_MPS), seconds, seeds, seed0=100, path="straight",
                         checkpoint=checkpoint), progress=False)
    return [{"arm": arm, "speed_cmd": v, **r} for v, r in zip(SPEEDS_MPS, res)]


def table(rows: list[dict]) -> str:
    head = "| arm | command (m/s) | " + " | ".join(c for _, c in COLUMNS) + " |"
    lines = [head, "|" + " --- |" * (2 + len(COLUMNS))]
    for r in rows:
        cells = [r["arm"], f"{r['speed_cmd']:.2f}"] + [_cell(r.get(k)) for k, _ in COLUMNS]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _cell(value) -> str:
    if value is None:
        return "—"
    return str(value) if isinstance(value, int) else f"{value:.3f}"


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--arms", default="core,policy", help="core, policy or both (default core,policy)")
    p.add_argument("--policy-after", type=Path, help="a policy trained on the regulated core (default: none)")
    p.add_argument("--seeds", type=int, default=10)
    p.add_argument("--seconds", type=float, default=60.0)
    args = p.parse_args()
    arms = set(args.arms.split(","))
    if not arms <= {"core", "policy"}:
        p.error(f"--arms takes core and policy, got {args.arms}")
    if args.policy_after is not None and not args.policy_after.is_file():
        p.error(f"--policy-after: no policy file at {args.policy_after}")
    rows = core_rows(args.seeds, args.seconds) if "core" in arms else []
    if "policy" in arms:
        rows += policy_rows("global before", POLICY_BEFORE, args.seeds, args.seconds)
        if args.policy_after is not None:
            rows += policy_rows("global after", args.policy_after, args.seeds, args.seconds)
    for r in rows:
        print(json.dumps({k: r.get(k) for k in ("arm", "speed_cmd", *(c for c, _ in COLUMNS))}), flush=True)
    print(table(rows))


if __name__ == "__main__":
    main()
