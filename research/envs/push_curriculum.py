"""A push curriculum for training: each push direction is trained at the force it is just
able to survive.

Uniform random pushes (``EnvConfig.random_push_range_n``) spend most of their draws where
the policy already succeeds (rearward pushes of 400 N are survived, measured) or where it
cannot yet (300 N sideways is mostly a fall). This curriculum keeps one force level per
direction bin and moves it like a staircase in psychophysics: up by ``up_n`` after a
survived push, down by ``up_n * target / (1 - target)`` after a fall, so that each level
settles where the survival rate is ``target`` and every bin trains at its own frontier.

A push is judged ``judge_s`` after its start: survived if the biped is still up, failed if
it fell before. An env under judgement takes no new push, so each outcome belongs to one
push. Directions follow Fig. 7's convention (0: to the biped's left, pi/2: forward), drawn
uniformly within a uniformly drawn bin; magnitudes uniform in ``level +- spread_n``, within
``range_n``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class PushCurriculumConfig:
    bins: int = 16
    """Direction bins over (-pi, pi]."""
    up_n: float = 10.0
    """Level change after a survived push (N)."""
    target: float = 0.7
    """Survival rate each level settles at."""
    spread_n: float = 25.0
    """Half-width of the magnitudes drawn around a bin's level (N)."""
    judge_s: float = 2.0
    """A push is survived if the biped is still up this long after its start (s)."""


class PushCurriculum:
    """Per-direction force levels and the pushes under judgement of N envs.

    Args:
        num_envs: N.
        range_n: (low, high) bounds of the levels and magnitudes (N); the levels start at low.
        config: the staircase's settings.
    """

    def __init__(self, num_envs: int, range_n: tuple[float, float], config: PushCurriculumConfig = PushCurriculumConfig()):
        lo, hi = range_n
        if not 0 <= lo <= hi:
            raise ValueError(f"push curriculum needs 0 <= low <= high N, got {range_n}")
        if not 0 < config.target < 1 or config.bins < 1 or config.up_n <= 0 or config.judge_s <= 0:
            raise ValueError(f"push curriculum needs 0 < target < 1, bins >= 1, up_n > 0, judge_s > 0: {config}")
        self.config, self.range_n = config, (float(lo), float(hi))
        self.level = np.full(config.bins, float(lo))
        """(bins,) each direction bin's force level (N)."""
        self.pending_bin = np.full(num_envs, -1, dtype=np.int64)
        """(N,) the bin of each env's push under judgement, -1 for none."""
        self.pending_start = np.zeros(num_envs)
        """(N,) that push's start time (s, env time)."""
        self.survived = np.zeros(config.bins, dtype=np.int64)
        self.fell = np.zeros(config.bins, dtype=np.int64)
        """(bins,) outcomes judged so far."""

    @property
    def down_n(self) -> float:
        """Level change after a fall (N)."""
        c = self.config
        return c.up_n * c.target / (1 - c.target)

    def idle(self) -> np.ndarray:
        """(N,) bool: envs with no push under judgement."""
        return self.pending_bin < 0

    def draw(self, rng: np.random.Generator, ids: np.ndarray, now: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Magnitudes (N) and directions (rad) of new pushes in envs ``ids`` starting at ``now``."""
        c, (lo, hi) = self.config, self.range_n
        k = len(ids)
        b = rng.integers(0, c.bins, k)
        width = 2 * np.pi / c.bins
        direction = -np.pi + width * (b + rng.random(k))
        magnitude = np.clip(self.level[b] + rng.uniform(-c.spread_n, c.spread_n, k), lo, hi)
        self.pending_bin[ids], self.pending_start[ids] = b, now
        return magnitude, direction

    def judge(self, now: np.ndarray, fallen: np.ndarray) -> None:
        """Settle the pushes whose biped fell, or that it survived for ``judge_s``."""
        pending = self.pending_bin >= 0
        failed = pending & fallen
        passed = pending & ~fallen & (now - self.pending_start >= self.config.judge_s)
        lo, hi = self.range_n
        np.add.at(self.level, self.pending_bin[passed], self.config.up_n)
        np.add.at(self.level, self.pending_bin[failed], -self.down_n)
        np.clip(self.level, lo, hi, out=self.level)
        np.add.at(self.survived, self.pending_bin[passed], 1)
        np.add.at(self.fell, self.pending_bin[failed], 1)
        self.pending_bin[failed | passed] = -1

    def forget(self, ids: np.ndarray) -> None:
        """Drop the pushes under judgement in envs ``ids`` (reset without a fall: no outcome)."""
        self.pending_bin[ids] = -1

    def state(self) -> dict:
        return {k: getattr(self, k).copy() for k in ("level", "pending_bin", "pending_start", "survived", "fell")}

    def load(self, state: dict) -> None:
        for k, v in state.items():
            setattr(self, k, np.array(v, copy=True))
