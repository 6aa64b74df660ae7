"""Survival: whether a trial's biped is still walking, judged at every control instant.

One criterion for every trial and protocol (``research walk`` and ``push``, the impact and
stature scans, the persistent force, the speed range, the waypoints) and every controller.
The biped walks at an instant when

* its torso centre is within ``HEIGHT_BAND`` of the standing torso height of its stature
  (``envs.body.BodySpec.standing_torso_height_m``): below, it has fallen or sits; above, it
  has been thrown off the ground;
* a sole touched the ground within the last ``CONTACT_WINDOW_S``;
* its horizontal COM speed is below ``MAX_SPEED_MPS``;
* the simulation did not blow up (``unstable``).

A trial that fails it at any checked instant (every control step, 50 Hz) counts as a fall at
that instant: ``fell_at_s`` is the time since the start at the end of that control step. A
trial that never fails it was still walking at its end.

Normal walking stays far inside the bounds (main of December 2026, 20 s x 4 seeds at 0.7, 1.0
and 1.3 m/s each): the global policy at 1.4, 1.8 and 2.2 m (along the straight line) kept its
torso centre at 0.938-1.001 of the standing height, a sole on the ground at least every
0.04 s, and its COM below 1.14 m/s; the core at 1.8 m 0.923-1.000, 0.02 s, 1.07 m/s (at 1.4
and 2.2 m it falls within the 20 s, under the torso-below-fall-height rule too). Pushed 300 N
forward or to the left (6 seeds each), the survivors (the global policy's 5 and 6, the core's
0 and 5) dipped to 0.894 of the standing height at the lowest and reached 1.52 m/s.
"""

from __future__ import annotations

import numpy as np

from research.envs.body import body_spec
from research.envs.exo_env import CONTROL_DT

HEIGHT_BAND = (0.6, 1.15)
"""The torso centre's height as a fraction of the standing torso height of its stature (1.8 m:
0.747-1.432 m; the env's fall height, where training ends an episode, is lower, 0.6 m)."""
CONTACT_WINDOW_S = 1.0
"""A walking biped has a sole on the ground at least this often (s)."""
MAX_SPEED_MPS = 3.0
"""A walking biped's horizontal COM speed stays below this (m/s)."""


def walking(torso_z_m, low_m, high_m, since_contact_s, speed_mps) -> np.ndarray:
    """(N,) True where the biped walks: torso centre height ``torso_z_m`` within
    [``low_m``, ``high_m``], the last sole contact ``since_contact_s`` at most
    ``CONTACT_WINDOW_S`` ago, the horizontal COM speed ``speed_mps`` below ``MAX_SPEED_MPS``
    (all (N,), m, s, m/s)."""
    z = np.asarray(torso_z_m)
    return ((z >= low_m) & (z <= high_m) & (np.asarray(since_contact_s) <= CONTACT_WINDOW_S + 1e-9)
            & (np.asarray(speed_mps) < MAX_SPEED_MPS))


def height_band(heights_m) -> tuple[np.ndarray, np.ndarray]:
    """(low, high) torso centre heights (m) of the band at each stature ``heights_m`` (N,)."""
    heights = np.asarray(heights_m, float).reshape(-1)
    standing = np.array([body_spec(h).standing_torso_height_m for h in heights])
    return HEIGHT_BAND[0] * standing, HEIGHT_BAND[1] * standing


class Survival:
    """The criterion of the module docstring, followed through a trial of N envs (one stature
    each, ``heights_m``): call it once per control step with the step's observations; it
    returns (N,) whether each biped walks at that instant and keeps ``fell_at`` (N,), the
    first instant it did not (NaN while it has not)."""

    def __init__(self, heights_m):
        self.low, self.high = height_band(heights_m)
        n = self.low.size
        self.since_contact = np.zeros(n)  # the trials start with both feet planted
        self.fell_at = np.full(n, np.nan)

    def __call__(self, t: float, obs) -> np.ndarray:
        contact = obs["contact"].numpy().max(axis=1) > 0.5
        self.since_contact = np.where(contact, 0.0, self.since_contact + CONTROL_DT)
        com_v = (obs["torso_linvel"] + obs["com_vel"]).numpy()[:, :2]
        ok = walking(obs["torso_pos"][:, 2].numpy(), self.low, self.high, self.since_contact,
                     np.linalg.norm(com_v, axis=-1)) & ~obs["unstable"].numpy().reshape(-1)
        self.fell_at[np.isnan(self.fell_at) & ~ok] = t
        return ok

    def alive(self) -> np.ndarray:
        """(N,) True where the biped has walked at every instant so far."""
        return np.isnan(self.fell_at)
