"""Commands: target speeds, random target coordinates (training) and the waypoint paths of Fig. 10.

World frame: +x forward (the paper's +y), +y left. The biped starts at the origin facing +x.
"""

from __future__ import annotations

import numpy as np

TARGET_SPEED_RANGE_MPS = (0.7, 1.3)
"""Commanded walking speeds of the paper (m/s)."""
LAUNCH_SPEED_MPS = 0.2
"""Initial torso speed of a walking trial and of a training episode (or the command, if lower),
m/s: the feet planted side by side, the first steps accelerate the body to the command. A body
moving with its feet together is an artificial start, and a fast one tests the launch rather
than the walking (the launch speeds measured: ``paper_figures/results.md``)."""
TARGET_AHEAD_RANGE_M = (3.0, 6.0)
"""A new random target lies this far ahead of the torso (m)."""
TARGET_LATERAL_RANGE_M = (-1.5, 1.5)
"""... and this far to its side (m)."""
WAYPOINT_SPACING_M = 1.0
"""Forward distance between consecutive waypoints of a path (m)."""
PATH_LENGTH_M = 30.0
"""Forward extent of every test path (m)."""
PATH_AMPLITUDE_M = 1.0
"""Lateral amplitude of the sinusoidal paths and height of the step (m)."""
PATH_WAVELENGTHS_M = {"low_frequency": 20.0, "medium_frequency": 10.0, "high_frequency": 5.0}
"""Forward wavelength of the three sinusoidal paths of Fig. 10 B-D (m)."""
STEP_AT_M = 5.0
"""Where the step path of Fig. 10 A steps sideways (m)."""
PATHS = ("step", *PATH_WAVELENGTHS_M)
"""The four test paths of Fig. 10."""
STRAIGHT_LENGTH_M = 1000.0
"""Forward extent of the 'straight' path (m): the protocols' walking line along +x, long
enough that no trial reaches its end."""
ALL_PATHS = ("straight", *PATHS)


def sample_target_speed(rng: np.random.Generator, n: int, speed_range=TARGET_SPEED_RANGE_MPS) -> np.ndarray:
    """(n,) target speeds drawn uniformly from ``speed_range`` (m/s)."""
    lo, hi = speed_range
    if not (0 <= lo <= hi):
        raise ValueError(f"speed range must satisfy 0 <= low <= high, got {speed_range!r}")
    return rng.uniform(lo, hi, n)


def sample_targets(rng: np.random.Generator, torso_xy: np.ndarray) -> np.ndarray:
    """(n, 2) random target coordinates ahead of ``torso_xy`` (n, 2) (m, world)."""
    n = torso_xy.shape[0]
    ahead = rng.uniform(*TARGET_AHEAD_RANGE_M, n)
    side = rng.uniform(*TARGET_LATERAL_RANGE_M, n)
    return torso_xy + np.stack([ahead, side], axis=-1)


def waypoint_path(name: str) -> np.ndarray:
    """(K, 2) waypoints (m, world) of a Fig. 10 test path ('step', 'low_frequency',
    'medium_frequency' or 'high_frequency') or of 'straight', the line y = 0 that the
    protocols walk along."""
    length = STRAIGHT_LENGTH_M if name == "straight" else PATH_LENGTH_M
    x = np.arange(WAYPOINT_SPACING_M, length + 1e-9, WAYPOINT_SPACING_M)
    if name == "straight":
        y = np.zeros_like(x)
    elif name == "step":
        y = np.where(x >= STEP_AT_M, PATH_AMPLITUDE_M, 0.0)
    elif name in PATH_WAVELENGTHS_M:
        y = PATH_AMPLITUDE_M * np.sin(2 * np.pi * x / PATH_WAVELENGTHS_M[name])
    else:
        raise ValueError(f"unknown path preset {name!r}; choose one of {', '.join(ALL_PATHS)}")
    return np.stack([x, y], axis=-1)
