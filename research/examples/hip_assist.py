"""A worked example of your own controller (``research/control/custom.py``): the committed
core controller with a swing-phase hip-flexion assist, the kind of device torque profile an
exoskeleton study tries first.

    research walk --controller research.examples.hip_assist:make --seconds 20 --seeds 4
    research walk --controller "research.examples.hip_assist:make(assist_nm=20)" --seconds 20 --seeds 4
    research impact-scan --controller research.examples.hip_assist:make --out hip_assist.csv

Through single support the swing leg's hip gets ``assist_nm`` of flexion torque on top of
the core's command, shaped by ``sin(pi s)`` over the swing (s: the swing's elapsed fraction),
so it rises from zero at lift-off and is gone again before touchdown. Everything else is the
core's: its state carries the gait phase, so the gait metrics are the core's own. With
``base='global'`` the assist acts under the committed global policy instead, which was
trained without it.
"""

from __future__ import annotations

import math

import torch

from research.analysis.controllers import make_controller
from research.control.core import HIP_Y
from research.control.gait import SINGLE

JOINTS_PER_LEG = 6
DEFAULT_ASSIST_NM = 10.0


class HipAssist:
    """A controller of the trials plus a swing hip-flexion torque.

    Args:
        heights_m: (N,) statures, one per env.
        assist_nm: peak assist torque (N m); 0 gives the base controller's actions exactly.
        base: ``core-clipped`` (the committed parameters) or ``global`` (the committed
            policy, whose state and raw outputs carry the core's gait phase and swing time).
    """

    def __init__(self, heights_m, assist_nm: float = DEFAULT_ASSIST_NM, base: str = "core-clipped"):
        if base not in ("core-clipped", "global"):
            raise ValueError(f"base must be core-clipped or global, got {base!r}")
        self.base = make_controller(base, heights_m)
        self.assist_nm = float(assist_nm)

    @property
    def steers(self) -> bool:  # the committed policy steers itself
        return getattr(self.base, "steers", False)

    def initial_state(self, obs):
        return self.base.initial_state(obs)

    def __call__(self, obs, state):
        action, state, raw = self.base(obs, state)
        g = state.gait
        s = (g.t_phase / raw["swing_s"]).clamp(0.0, 1.0)  # the swing's elapsed fraction
        profile = torch.where(g.phase == SINGLE, torch.sin(math.pi * s), torch.zeros_like(s))
        column = (g.swing * JOINTS_PER_LEG + HIP_Y).long()
        tau = action["tau_ff"].clone()
        rows = torch.arange(tau.shape[0])
        tau[rows, column] += self.assist_nm * profile.to(tau.dtype)
        action = action.clone()
        action["tau_ff"] = tau
        return action, state, raw


def make(heights_m, assist_nm: float = DEFAULT_ASSIST_NM, base: str = "core-clipped") -> HipAssist:
    """The factory that ``--controller research.examples.hip_assist:make`` calls
    (``...:make(assist_nm=20)`` for another peak torque, ``...:make(base='global')`` under
    the committed policy)."""
    return HipAssist(heights_m, assist_nm, base)
