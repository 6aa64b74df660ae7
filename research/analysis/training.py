"""Training curves: milestones of a run's ``progress.csv`` (one row per iteration)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from research.algos.train import read_progress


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
