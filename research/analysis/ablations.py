"""Ablations of the residual methods (Sec. 7): arms of training runs, measured alike.

    research ablate local-vs-global --arm local=runs/l0,runs/l1,runs/l2 --arm global=runs/g0,... --out CSV
    research ablate action-space --arm paper=... --arm extended=... --out CSV
    research ablate statures --arm 1.8m=... --arm mixed=... --out CSV
    research ablate push-training --arm uniform=... --arm curriculum=... --iteration 150 --out CSV

An arm is a list of training runs that differ only in their seed (3 seeds per arm). Each
run's policy, taken at ``iteration`` (``policies/iter_K.pt``; default its final
``policy.pt``), goes through the suites its ablation names (``ABLATIONS``), each a batched
trial of ``walking.run_walk``:

    walk      1.8 m, 1.0 m/s, along the straight line y = 0, 10 seeds x 60 s: falls, mean
              speed, step length
    push      300 N for 0.1 s forward, rearward, left and right, 6 seeds each (pushed at
              6 + 0.07 k s, 5 s of walking after the last push): survived of 24
    statures  1.4-2.2 m every 0.1 m, 1.0 m/s, straight, 5 seeds x 30 s: falls per stature

and its training: iterations, env steps and wall-clock to ``iteration``, and the reward
milestone (``training.reward_milestone``: the first iteration at 90% of the way from the
first iteration's mean step reward to the final one) with its env steps.

The CSV is tidy, one row per run and metric: ``ablation, arm, seed, run_dir, iteration,
metric, value``. ``summarize`` gives per arm and metric the mean, min and max over seeds.
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np

from research.analysis import configs
from research.analysis.training import reward_milestone
from research.analysis.walking import Push, Trial, run_walk

PUSH_DIRECTIONS = configs.PUSH_DIRECTIONS
PUSH_N, PUSH_SEEDS, PUSH_AFTER_S = 300.0, 6, 5.0
WALK_SEEDS, WALK_S = 10, 60.0
STATURES_M = (1.4, 1.5, 1.6, 1.7, 1.8, 1.9, 2.0, 2.1, 2.2)
STATURE_SEEDS, STATURE_S = 5, 30.0
ABLATIONS = {
    "local-vs-global": ("walk", "push"),
    "action-space": ("walk", "push", "statures"),
    "statures": ("walk", "statures"),
    "push-training": ("walk", "push"),
}
COLUMNS = ("ablation", "arm", "seed", "run_dir", "iteration", "metric", "value")


class AblationError(Exception):
    """A bad arm (a missing run, a run without the asked iteration's policy): exit 2."""


def run_policy(run_dir: Path, iteration: int | None) -> tuple[str, Path, dict]:
    """The run's method, its policy file at ``iteration`` (None: the final one) and its config."""
    conf = run_dir / "config.json"
    if not conf.is_file():
        raise AblationError(f"{run_dir} is not a training run (no config.json)")
    cfg = json.loads(conf.read_text())
    path = run_dir / "policy.pt" if iteration is None else run_dir / "policies" / f"iter_{iteration:04d}.pt"
    if not path.is_file():
        raise AblationError(f"{run_dir} has no policy at iteration {iteration} ({path.name})")
    return cfg["method"], path, cfg


def training_metrics(run_dir: Path, iteration: int | None) -> dict:
    from research.algos.train import read_progress

    rows = read_progress(run_dir / "progress.csv")
    if iteration is not None:
        rows = [r for r in rows if r["iteration"] <= iteration]
    if not rows:
        raise AblationError(f"{run_dir} has no progress rows")
    m = reward_milestone(run_dir / "progress.csv", until=iteration)
    last = rows[-1]
    out = {"iterations": last["iteration"], "env_steps": last["env_steps"], "wall_s": last["wall_s"],
           "milestone_iteration": m["iteration"], "milestone_env_steps": m["env_steps"],
           "final_mean_step_reward": m["final"]}
    if "decisions" in last:  # the local method: footstep decisions trained on, in all and to the milestone
        out["footstep_decisions"] = int(sum(r["decisions"] for r in rows))
        out["milestone_footstep_decisions"] = int(sum(r["decisions"] for r in rows if r["iteration"] <= m["iteration"]))
    return out


def evaluate(method: str, policy: Path, suites, progress: bool = False) -> dict:
    """The suites' metrics of one policy (module docstring)."""
    out = {}
    common = dict(checkpoint=policy, path="straight")
    if "walk" in suites:
        r = run_walk(Trial(method, 1.8, 1.0, WALK_S, WALK_SEEDS, **common), progress=progress)
        out.update(walk_falls=r["falls"], walk_speed_mps=r.get("mean_speed_mps", math.nan),
                   walk_step_length_m=r.get("step_length_m", math.nan))
    if "push" in suites:
        survived = 0
        for name, direction in PUSH_DIRECTIONS.items():
            push = Push(force_n=PUSH_N, direction_rad=direction)
            r = run_walk(Trial(method, 1.8, 1.0, push.start_s + push.phase_step_s * PUSH_SEEDS + PUSH_AFTER_S,
                               PUSH_SEEDS, push=push, **common), progress=progress)
            out[f"push_{name}_survived"] = PUSH_SEEDS - r["falls"]
            survived += PUSH_SEEDS - r["falls"]
        out["push_survived"] = survived
    if "statures" in suites:
        rs = run_walk(Trial(method, list(STATURES_M), 1.0, STATURE_S, STATURE_SEEDS, **common), progress=progress)
        for h, r in zip(STATURES_M, rs):
            out[f"falls_at_{h:.1f}m"] = r["falls"]
        out["stature_falls"] = sum(r["falls"] for r in rs)
    return out


def run_ablation(ablation: str, arms: dict[str, list[Path]], iteration: int | None = None,
                 progress: bool = True) -> list[dict]:
    """Every run of every arm, trained and evaluated: the tidy rows (``COLUMNS``)."""
    if ablation not in ABLATIONS:
        raise AblationError(f"unknown ablation {ablation!r}; choose one of {', '.join(ABLATIONS)}")
    if not arms:
        raise AblationError("give at least one --arm NAME=RUN_DIR[,RUN_DIR...]")
    runs = [(arm, Path(d), *run_policy(Path(d), iteration)) for arm, dirs in arms.items() for d in dirs]
    rows = []
    from tqdm import tqdm

    for arm, d, method, policy, cfg in tqdm(runs, desc=f"ablate {ablation}", disable=not progress):
        metrics = {**training_metrics(d, iteration), **evaluate(method, policy, ABLATIONS[ablation])}
        it = metrics["iterations"]
        rows += [{"ablation": ablation, "arm": arm, "seed": cfg["seed"], "run_dir": str(d), "iteration": it,
                  "metric": k, "value": v} for k, v in metrics.items()]
    return rows


def write_rows(path: str | Path, rows: list[dict]) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    with tmp.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=COLUMNS)
        w.writeheader()
        w.writerows(rows)
    tmp.replace(path)
    return path


def read_rows(path: str | Path) -> list[dict]:
    with Path(path).open() as f:
        return [{**r, "seed": int(r["seed"]), "iteration": int(r["iteration"]), "value": float(r["value"])}
                for r in csv.DictReader(f)]


def summarize(rows: list[dict]) -> dict:
    """Per arm and metric: mean, min, max over the arm's seeds, and the seeds."""
    out: dict = {}
    for arm in dict.fromkeys(r["arm"] for r in rows):
        mine = [r for r in rows if r["arm"] == arm]
        out[arm] = {"seeds": sorted({r["seed"] for r in mine})}
        for metric in dict.fromkeys(r["metric"] for r in mine):
            v = np.array([r["value"] for r in mine if r["metric"] == metric])
            out[arm][metric] = {"mean": round(float(v.mean()), 4), "min": round(float(v.min()), 4),
                                "max": round(float(v.max()), 4)}
    return out
