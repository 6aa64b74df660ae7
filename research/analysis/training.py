"""Training curves: the evaluation a run writes every few iterations (``eval.csv``), and
milestones of a run's ``progress.csv`` (one row per iteration).

**The evaluation** (``evaluate``): the deterministic policy (its mean) on one fixed set of
trials, in one batch, the same at every iteration and for every run: along the straight line
at 1.8 m, ``EVAL_SEEDS`` seeds at each of 0.7 / 1.0 / 1.3 m/s unpushed, and ``EVAL_SEEDS``
seeds at 1.0 m/s pushed once with 300 N forward, rearward, left and right (at 4 s, one gait
phase per seed), each ``EVAL_SECONDS`` long, with ``analysis.survival``'s criterion. The
training batch's reward is not a measure of learning (the launch of every episode, the
random pushes and targets move it); these trials are, beside the core's own result on the
same trials (``evaluate("core-clipped")``).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from research.algos.train import read_progress
from research.analysis.configs import PUSH_DIRECTIONS, Push
from research.analysis.walking import Trial, run_walk

EVAL_SPEEDS_MPS = (0.7, 1.0, 1.3)
"""Commands of the unpushed evaluation trials (m/s)."""
EVAL_PUSHES = PUSH_DIRECTIONS
"""Directions of the 300 N evaluation pushes (rad, Fig. 7's convention)."""
EVAL_PUSH_N = 300.0
EVAL_PUSH_AT_S = 4.0
EVAL_SEEDS = 2
"""Seeds per evaluation trial (1000, 1001: none of the protocols' seeds)."""
EVAL_SEED0 = 1000
EVAL_SECONDS = 20.0
"""Each trial's length (s). 20 s, not 10: the first retrain's policies fell at a held 1.3 m/s
after 6-19 s (paper_figures/results.md, "held-fast-command"), most of them past 10 s."""
EVAL_SETTLE_S = 4.0
"""The evaluation's speed is measured after this (s): the launch at 0.2 m/s is behind it."""
EVAL_COLUMNS = ("eval_speed_error_mps", *(f"eval_speed_error_{v:.1f}_mps" for v in EVAL_SPEEDS_MPS),
                "eval_walk_falls", "eval_push_falls", *(f"eval_push_falls_{d}" for d in EVAL_PUSHES))
"""eval.csv's measurements (after ``iteration`` and ``env_steps``): the mean |speed - command|
over the unpushed trials and per command (m/s; over the seeds that did not fall, NaN where
every seed fell), and the seeds that fell, unpushed and pushed (of ``EVAL_SEEDS`` x 3 and x 4)."""


def evaluate(controller: str, checkpoint: str | Path | None = None, progress: bool = False) -> dict:
    """``EVAL_COLUMNS`` of ``controller`` (``global``, ``local`` with its ``checkpoint``, or a
    core) on the fixed evaluation trials (module docstring), in one batch."""
    pushes = (None,) * len(EVAL_SPEEDS_MPS) + tuple(Push(EVAL_PUSH_N, d, start_s=EVAL_PUSH_AT_S)
                                                    for d in EVAL_PUSHES.values())
    speeds = EVAL_SPEEDS_MPS + (1.0,) * len(EVAL_PUSHES)
    groups = run_walk(Trial(controller, 1.8, speeds, EVAL_SECONDS, EVAL_SEEDS, push=pushes, seed0=EVAL_SEED0,
                            checkpoint=checkpoint, path="straight", settle_s=EVAL_SETTLE_S), progress=progress)
    walks, pushed = groups[:len(EVAL_SPEEDS_MPS)], groups[len(EVAL_SPEEDS_MPS):]
    errors = [abs(g["mean_speed_mps"] - v) if g.get("mean_speed_mps") is not None else math.nan
              for g, v in zip(walks, EVAL_SPEEDS_MPS)]
    out = {"eval_speed_error_mps": float(np.mean(errors)),
           **{f"eval_speed_error_{v:.1f}_mps": e for v, e in zip(EVAL_SPEEDS_MPS, errors)},
           "eval_walk_falls": sum(g["falls"] for g in walks), "eval_push_falls": sum(g["falls"] for g in pushed),
           **{f"eval_push_falls_{d}": g["falls"] for d, g in zip(EVAL_PUSHES, pushed)}}
    return {k: round(v, 5) if isinstance(v, float) else v for k, v in out.items()}


def evaluate_policy_file(path: str | Path) -> dict:
    """``evaluate`` of a run's policy file (the run loop's evaluator, ``algos.run``): the global
    or the local controller, whichever the file holds."""
    from research.algos.policy import load_policy_file

    method = load_policy_file(path).get("method", "global")
    return evaluate(method, path)


def reward_milestone(path: str | Path, fraction: float = 0.9, key: str = "mean_step_reward",
                     until: int | None = None) -> dict:
    """The first iteration whose reward reaches ``fraction`` of the final value, the final value
    being the mean over the last 10% of iterations (of those up to ``until``, if given). The
    reward is measured from the first iteration's value, ``first + fraction (final - first)``,
    so that a curve starting below zero (the launch of every episode at iteration 1) has a
    meaningful 90% point."""
    rows = [r for r in read_progress(path) if until is None or r["iteration"] <= until]
    if not rows:
        raise ValueError(f"{path} has no iterations")
    r = np.array([row[key] for row in rows])
    final = float(r[-max(1, len(r) // 10):].mean())
    level = r[0] + fraction * (final - r[0])
    reached = np.flatnonzero(r >= level) if final >= r[0] else np.flatnonzero(r <= level)
    k = int(reached[0])
    return {"final": round(final, 5), "first": round(float(r[0]), 5), "level": round(float(level), 5),
            "iteration": rows[k]["iteration"], "env_steps": rows[k]["env_steps"], "wall_s": rows[k]["wall_s"]}


def eval_milestone(run_eval: list[dict], core_eval: list[dict], key: str = "eval_speed_error_mps",
                   fraction: float = 0.9) -> dict:
    """When a run's evaluation ``key`` (lower is better: a speed error, falls) had improved on
    the core's by ``fraction`` of the run's final improvement: the core's value is the mean of
    ``core_eval``'s rows (its core-only run's eval.csv: the same trials at every row), the final
    improvement the mean over the last 10% of ``run_eval``'s rows after its first (iteration 0,
    the untrained policy). ``iteration`` None: the run never improved on the core (its final
    value is not below the core's)."""
    core = float(np.mean([r[key] for r in core_eval]))
    rows = [r for r in run_eval if r["iteration"] > 0]
    if not rows:
        raise ValueError("the run has no evaluation after iteration 0")
    values = np.array([r[key] for r in rows])
    final = float(values[-max(1, len(values) // 10):].mean())
    out = {"key": key, "core": round(core, 5), "final": round(final, 5), "iteration": None, "env_steps": None}
    if not final < core:
        return out
    level = core - fraction * (core - final)
    k = int(np.flatnonzero(values <= level)[0])
    return {**out, "level": round(level, 5), "iteration": rows[k]["iteration"], "env_steps": rows[k]["env_steps"]}


def evaluate_run(run_dir: str | Path, every: int = 50, progress: bool = True) -> Path:
    """Write the eval.csv of a run trained without one (``--eval-every 0``) afterwards, from its
    kept policies: the same rows the run loop writes with ``eval_every`` = ``every``. Iteration
    0 is the run's starting policy (its config's trainer before the first update, built in a
    temporary folder: a fine-tune's parent in this run's action space), iteration K its
    ``policies/iter_K.pt`` (``every`` must be a multiple of the run's ``save_every``)."""
    import json
    import tempfile

    import torch
    from tqdm import tqdm

    from research.algos.run import RunError, _append_csv
    from research.algos.train import TrainConfig, trainer_class

    run_dir = Path(run_dir)
    if not (run_dir / "config.json").exists():
        raise RunError(f"no run in {run_dir} (config.json is missing)")
    out = run_dir / "eval.csv"
    if out.exists():
        raise RunError(f"{out} exists: the run has its evaluation (move it aside to write it anew)")
    cfg = TrainConfig.from_dict(json.loads((run_dir / "config.json").read_text()))
    if every <= 0 or every % cfg.save_every:
        raise RunError(f"every must be a positive multiple of the run's save_every ({cfg.save_every}), got {every}")
    steps = {r["iteration"]: r["env_steps"] for r in read_progress(run_dir / "progress.csv")}
    points = [k for k in sorted(steps) if k % every == 0]
    missing = [k for k in points if not (run_dir / "policies" / f"iter_{k:04d}.pt").exists()]
    if missing:
        raise RunError(f"{run_dir}/policies lacks iterations {missing}")
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        start = Path(tmp) / "policy.pt"
        trainer = trainer_class(cfg)(cfg, Path(tmp) / "run", wandb_mode="disabled", progress=False)
        try:
            torch.save(trainer.policy(), start)
        finally:
            trainer.close()
        files = [(0, 0, start)] + [(k, steps[k], run_dir / "policies" / f"iter_{k:04d}.pt") for k in points]
        for k, env_steps, path in tqdm(files, desc=f"evaluate {run_dir.name}", disable=not progress):
            rows.append({"iteration": k, "env_steps": env_steps, **evaluate_policy_file(path)})
    tmp_out = out.with_suffix(".csv.tmp")  # all rows or none
    tmp_out.unlink(missing_ok=True)
    for row in rows:
        _append_csv(tmp_out, row, ())
    tmp_out.replace(out)
    return out
