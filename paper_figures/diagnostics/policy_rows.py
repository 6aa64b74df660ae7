"""The global policy's rows of issue 29's must-show, for every training seed of a policy, with the
mean and spread over the seeds beside the core's own numbers on the same trials.

    .venv/bin/python paper_figures/diagnostics/policy_rows.py \\
        --policies runs/global_sym_explore_seed0/policy.pt,runs/global_sym_explore_seed1/policy.pt,...
    .venv/bin/python paper_figures/diagnostics/policy_rows.py --policies P0,P1,P2 --rows speeds,pushes --seeds 4 --seconds 20

Each row is one batch per policy file (and one for ``core-clipped``, the committed core, on the
same seeds), at 1.8 m unless the row says otherwise:

- ``speeds``: 0.7, 1.0, 1.15 and 1.3 m/s along the line (seeds 100-), 60 s: speed and falls;
  met where every seed's file walks within 0.1 m/s of the command with no fall.
- ``statures``: 1.4-2.2 m every 0.1 m at 1.0 m/s, along the line and towards random targets
  (as in training): falls; met with none.
- ``payload``: 10 and 20 kg on the backpack at 1.0 m/s along the line: speed and falls; met with
  no fall.
- ``pushes``: one 300 N, 0.1 s push per seed forward, rearward, left and right (seed k at
  6 + 0.07 k s, as ``research push``), 6 seeds: seeds that walk on; met where every file's count
  is at least the core's in each direction.

The impact scan and the persistent force of the must-show are protocols
(``reproduce.py --recompute``). Prints one JSON line per controller, row and group, then a
markdown table: per file, then the mean and the range over the files. ``--json-out FILE``
also writes the rows to FILE (atomically). ``--from-json F1,F2`` prints the table of files
measured apart (their rows side by side, the core's from the first), measuring nothing:

    .venv/bin/python paper_figures/diagnostics/policy_rows.py --from-json seed0.json,seeds12.json
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

from research.analysis.configs import PushConfig
from research.analysis.walking import Push, Trial, run_walk

SPEEDS_MPS = (0.7, 1.0, 1.15, 1.3)
STATURES_M = tuple(round(1.4 + 0.1 * i, 1) for i in range(9))
PAYLOADS_KG = (10.0, 20.0)
PUSH_DIRECTIONS = {"forward": math.pi / 2, "rearward": -math.pi / 2, "left": 0.0, "right": math.pi}
PUSH_N, PUSH_SEEDS = 300.0, 6
SEED0 = 100
ROWS = ("speeds", "statures", "payload", "pushes")
CORE = "core"


def _walk(controller: str, checkpoint: Path | None, **trial) -> list[dict]:
    result = run_walk(Trial(controller, checkpoint=checkpoint, seed0=SEED0, **trial), progress=False)
    return result if isinstance(result, list) else [result]


def measure(row: str, controller: str, checkpoint: Path | None, seeds: int, seconds: float) -> list[dict]:
    """One row's groups for one controller: a dict per group with ``group`` naming it."""
    if row == "speeds":
        res = _walk(controller, checkpoint, height_m=1.8, speed_mps=SPEEDS_MPS, seconds=seconds, seeds=seeds,
                    path="straight")
        return [{"group": f"{v} m/s", "target": v, **r} for v, r in zip(SPEEDS_MPS, res)]
    if row == "statures":
        out = []
        for path, name in (("straight", "line"), (None, "targets")):
            res = _walk(controller, checkpoint, height_m=STATURES_M, speed_mps=1.0, seconds=seconds, seeds=seeds,
                        path=path)
            out += [{"group": f"{h} m, {name}", **r} for h, r in zip(STATURES_M, res)]
        return out
    if row == "payload":
        return [{"group": f"{kg:g} kg", "target": 1.0,
                 **_walk(controller, checkpoint, height_m=1.8, speed_mps=1.0, seconds=seconds, seeds=seeds,
                         path="straight", payload_kg=kg)[0]} for kg in PAYLOADS_KG]
    if row == "pushes":
        pushes = tuple(Push(PUSH_N, d) for d in PUSH_DIRECTIONS.values())
        res = _walk(controller, checkpoint, height_m=1.8, speed_mps=1.0, seeds=PUSH_SEEDS, path="straight",
                    push=pushes, seconds=PushConfig(seeds=PUSH_SEEDS).seconds())  # research push's trial length
        return [{"group": name, "survived": PUSH_SEEDS - r["falls"], **r} for name, r in zip(PUSH_DIRECTIONS, res)]
    raise ValueError(f"unknown row {row!r}; choose from {', '.join(ROWS)}")


def met(row: str, groups: list[dict], core: list[dict]) -> list[bool]:
    """Per group: does this controller meet the row's criterion (module docstring)?"""
    if row in ("speeds", "payload"):
        return [g["falls"] == 0 and (row == "payload" or abs(value(row, g) - g["target"]) <= 0.1) for g in groups]
    if row == "statures":
        return [g["falls"] == 0 for g in groups]
    return [g["survived"] >= c["survived"] for g, c in zip(groups, core)]


def value(row: str, g: dict) -> float:
    """The number a row's table shows: survivors for pushes, falls for statures, else the speed."""
    v = g["survived"] if row == "pushes" else g["falls"] if row == "statures" else g.get("mean_speed_mps")
    return math.nan if v is None else float(v)  # no speed: every seed fell before it was measured


def table(results: dict[str, dict[str, list[dict]]], files: list[str]) -> str:
    lines = ["| row | group | " + " | ".join(f"seed file {i}" for i in range(len(files)))
             + " | mean (min-max) | core | met in every file |", "|" + " --- |" * (len(files) + 5)]
    for row, per in results.items():
        core = per[CORE]
        met_by_file = {f: met(row, per[f], core) for f in files}
        for j, c in enumerate(core):
            vals = [value(row, per[f][j]) for f in files]
            falls = [per[f][j]["falls"] for f in files]
            cells = [f"{v:.3f}" if row in ("speeds", "payload") else f"{v:g}" for v in vals]
            if row in ("speeds", "payload"):
                cells = [f"{c_} ({n} fell)" for c_, n in zip(cells, falls)]
            ok = all(met_by_file[f][j] for f in files)
            spread = f"{np.mean(vals):.3f} ({np.min(vals):.3f}-{np.max(vals):.3f})"
            core_cell = f"{value(row, c):.3f} ({c['falls']} fell)" if row in ("speeds", "payload") else f"{value(row, c):g}"
            lines.append(f"| {row} | {c['group']} | " + " | ".join(cells) + f" | {spread} | {core_cell} | "
                         + ("yes" if ok else "no") + " |")
    return "\n".join(lines)


def merge(saved: list[dict]) -> tuple[dict[str, dict[str, list[dict]]], list[str]]:
    """The rows and files of several ``--json-out`` files side by side: the rows every file
    measured, the core's from the first. A ``ValueError`` where their trials differ (seeds,
    length, first seed) or the core's groups differ (not the same trials)."""
    first = saved[0]
    for d in saved[1:]:
        if (d["seeds"], d["seconds"], d["seed0"]) != (first["seeds"], first["seconds"], first["seed0"]):
            raise ValueError(f"trials differ: {d['seeds']} seeds x {d['seconds']} s from {d['seed0']} against "
                             f"{first['seeds']} x {first['seconds']} s from {first['seed0']}")
    rows = [r for r in first["rows"] if all(r in d["rows"] for d in saved)]
    results = {}
    for row in rows:
        core = [(g["group"], g["falls"]) for g in first["rows"][row][CORE]]
        if any([(g["group"], g["falls"]) for g in d["rows"][row][CORE]] != core for d in saved[1:]):
            raise ValueError(f"the core's {row} rows differ between the files: not the same trials")
        results[row] = {CORE: first["rows"][row][CORE]}
        for d in saved:
            results[row].update({f: d["rows"][row][f] for f in d["policies"]})
    return results, [f for d in saved for f in d["policies"]]


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--policies", help="comma-separated policy files, one per training seed")
    p.add_argument("--from-json", help="comma-separated --json-out files: their table, nothing measured")
    p.add_argument("--rows", default=",".join(ROWS), help=f"from {', '.join(ROWS)} (default all)")
    p.add_argument("--seeds", type=int, default=10, help="walking seeds per group (pushes: always 6)")
    p.add_argument("--seconds", type=float, default=60.0, help="walking trial length, s")
    p.add_argument("--json-out", type=Path, help="also write every row to this JSON file")
    args = p.parse_args(argv)
    if args.from_json is not None:
        paths = [Path(f) for f in args.from_json.split(",") if f]
        missing = [str(f) for f in paths if not f.is_file()]
        if args.policies or not paths or missing:
            p.error("--from-json takes existing --json-out files, without --policies"
                    + (f": none at {', '.join(missing)}" if missing else ""))
        try:
            results, files = merge([json.loads(f.read_text()) for f in paths])
        except (ValueError, KeyError, json.JSONDecodeError) as e:
            p.error(f"--from-json: {e}")
        if not results:
            p.error("--from-json: the files share no row")
        print(table(results, files))
        return 0
    files = [f for f in (args.policies or "").split(",") if f]
    rows = [r for r in args.rows.split(",") if r]
    missing = [f for f in files if not Path(f).is_file()]
    if not files or missing:
        p.error(f"--policies: no policy file at {', '.join(missing) or '(none given)'}")
    if not rows or set(rows) - set(ROWS):
        p.error(f"--rows takes {', '.join(ROWS)}, got {args.rows}")
    if args.seeds < 1 or not args.seconds > 6.0:
        p.error(f"--seeds must be >= 1 and --seconds > 6 (the speed is measured after 5 s), got {args.seeds}, "
                f"{args.seconds}")
    results: dict[str, dict[str, list[dict]]] = {}
    for row in rows:
        results[row] = {}
        for name, controller, ckpt in [(CORE, "core-clipped", None)] + [(f, "global", Path(f)) for f in files]:
            results[row][name] = measure(row, controller, ckpt, args.seeds, args.seconds)
            for g in results[row][name]:
                print(json.dumps({"row": row, "controller": name, "group": g["group"],
                                  **{k: g.get(k) for k in ("mean_speed_mps", "falls", "survived", "max_torso_angle_rad")}}),
                      flush=True)
    print(table(results, files))
    if args.json_out is not None:
        tmp = args.json_out.with_suffix(args.json_out.suffix + ".tmp")
        tmp.write_text(json.dumps({"policies": files, "seeds": args.seeds, "seconds": args.seconds, "seed0": SEED0,
                                   "rows": results}, indent=1, default=float) + "\n")
        tmp.replace(args.json_out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
