"""External forces on the torso centre: impulses (pushes), persistent forces, escalating schedules.

Direction convention (the paper's Fig. 7), an angle theta in the torso's heading frame:
-pi/2 is a force on the front of the torso directed rearward, 0 is lateral (towards the
biped's left, +y), +pi/2 is a force on the back pushing forward. The force is horizontal:
``(sin theta, cos theta, 0)`` in the heading frame (+x forward, +y left), rotated by the
torso's yaw into the world.

Every env holds a table of force slots (start, duration, magnitude, direction); the force at
time t is the sum of the active slots. One mechanism serves a 0.1 s push, a 20 s persistent
force and an escalating impact scan, for every controller alike.
"""

from __future__ import annotations

import numpy as np

DEFAULT_PUSH_DURATION_S = 0.1
"""Duration of an impact in the paper's tests (s)."""


def push_direction(direction_rad: np.ndarray, heading_rad: np.ndarray) -> np.ndarray:
    """(N, 3) world-frame unit force direction for Fig. 7's angle and the torso yaw (rad)."""
    direction_rad, heading_rad = np.broadcast_arrays(np.asarray(direction_rad, float), np.asarray(heading_rad, float))
    fwd, left = np.sin(direction_rad), np.cos(direction_rad)
    c, s = np.cos(heading_rad), np.sin(heading_rad)
    return np.stack([c * fwd - s * left, s * fwd + c * left, np.zeros_like(fwd)], axis=-1)


def _check(name: str, values, minimum: float, strict: bool = False) -> np.ndarray:
    arr = np.asarray(values, dtype=np.float64)
    bad = ~np.isfinite(arr) | ((arr <= minimum) if strict else (arr < minimum))
    if bad.any():
        raise ValueError(f"{name} must be {'>' if strict else '>='} {minimum:g}, got {float(arr[bad].ravel()[0]):g}")
    return arr


class Perturbations:
    """Per-env table of horizontal forces at the torso centre.

    Args:
        num_envs: batch size N.
    """

    def __init__(self, num_envs: int):
        self.num_envs = num_envs
        self.start = np.zeros((num_envs, 0))
        self.duration = np.zeros((num_envs, 0))
        self.magnitude = np.zeros((num_envs, 0))
        self.direction = np.zeros((num_envs, 0))

    def clear(self, env_ids=None) -> None:
        """Remove every force from ``env_ids`` (all envs if None)."""
        ids = slice(None) if env_ids is None else np.asarray(env_ids)
        self.magnitude[ids] = 0.0
        self.duration[ids] = 0.0

    def add(self, env_ids, magnitude_n, direction_rad, start_s, duration_s=DEFAULT_PUSH_DURATION_S) -> None:
        """Schedule one force per listed env (arguments broadcast against ``env_ids``).

        A 0.1 s push is the default; pass ``duration_s=20.0`` for a persistent force.
        Times are the env's simulated time since its last reset (s).
        """
        ids = np.atleast_1d(np.asarray(env_ids, dtype=np.int64))
        if ids.size and (ids.min() < 0 or ids.max() >= self.num_envs):
            raise ValueError(f"env ids must be in [0, {self.num_envs}), got {ids.min()}..{ids.max()}")
        magnitude = np.broadcast_to(_check("force magnitude (N)", magnitude_n, 0.0), ids.shape)
        duration = np.broadcast_to(_check("duration (s)", duration_s, 0.0, strict=True), ids.shape)
        start = np.broadcast_to(_check("start time (s)", start_s, 0.0), ids.shape)
        direction = np.broadcast_to(np.asarray(direction_rad, dtype=np.float64), ids.shape)
        if not np.isfinite(direction).all():
            raise ValueError(f"direction (rad) must be finite, got {float(direction[~np.isfinite(direction)][0]):g}")
        # One new column per call keeps the table rectangular; unused cells have zero force.
        col = np.zeros((self.num_envs, 1))
        self.start = np.hstack([self.start, col.copy()])
        self.duration = np.hstack([self.duration, col.copy()])
        self.magnitude = np.hstack([self.magnitude, col.copy()])
        self.direction = np.hstack([self.direction, col.copy()])
        self.start[ids, -1], self.duration[ids, -1] = start, duration
        self.magnitude[ids, -1], self.direction[ids, -1] = magnitude, direction
        self._compact()

    def add_escalating(self, env_ids, direction_rad, first_n, step_n, count, start_s, delay_s,
                       duration_s=DEFAULT_PUSH_DURATION_S) -> None:
        """Impacts of first_n, first_n + step_n, ... (``count`` of them), ``delay_s`` apart.

        The delay between impacts lets the biped return to normal walking before the next
        one (the paper's impact-scan protocol, Sec. 6).
        """
        _check("delay (s)", delay_s, 0.0, strict=True)
        _check("step (N)", step_n, 0.0)
        for k in range(int(count)):
            self.add(env_ids, np.asarray(first_n) + k * np.asarray(step_n), direction_rad,
                     np.asarray(start_s) + k * np.asarray(delay_s), duration_s)

    def _compact(self) -> None:
        """Drop columns that no env uses."""
        used = (self.magnitude > 0).any(axis=0) | (self.duration > 0).any(axis=0)
        if not used.all():
            self.start, self.duration = self.start[:, used], self.duration[:, used]
            self.magnitude, self.direction = self.magnitude[:, used], self.direction[:, used]

    def active_magnitude(self, time_s: np.ndarray) -> np.ndarray:
        """(N, slots) magnitude of each slot at ``time_s`` (N,), zero where inactive."""
        t = np.asarray(time_s)[:, None]
        active = (t >= self.start - 1e-9) & (t < self.start + self.duration - 1e-9)
        return np.where(active, self.magnitude, 0.0)

    def force(self, time_s: np.ndarray, heading_rad: np.ndarray) -> np.ndarray:
        """(N, 3) world-frame force (N) on the torso centre at ``time_s`` (N,) for torso yaw (N,)."""
        if self.magnitude.shape[1] == 0:
            return np.zeros((self.num_envs, 3))
        mag = self.active_magnitude(time_s)  # (N, K)
        dirs = push_direction(self.direction, np.asarray(heading_rad)[:, None])  # (N, K, 3)
        return (mag[..., None] * dirs).sum(axis=1)
