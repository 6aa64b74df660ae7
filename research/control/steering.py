"""A path follower for any controller: the walking heading turned towards the target.

The core controller walks along ``ControllerState.heading`` (with ``heading_hold`` its
stance hip-z turns the torso there, and Eq. 17's frame and the swing foot follow it). Left
at its reset value, world +x, the heading hold resists every turn, and a policy can only
drift sideways by foot placement. ``SteerToTarget`` sets the heading each tick to the
bearing from the torso to the env's current target (``obs["target_xy"]``), turning at most
``max_rate_rad_s``: the commanded direction, as ``target_speed`` is the commanded speed.
It wraps a core controller or a learned policy alike (both carry the core's state).
"""

from __future__ import annotations

from dataclasses import replace

import torch

from research.control.core import ControllerState
from research.envs.exo_env import CONTROL_DT
MAX_TURN_RATE_RAD_S = 0.5
"""Default turning-rate limit of the commanded heading (rad/s)."""


def with_heading(state, heading: torch.Tensor):
    """``state`` (a ControllerState, or a state holding one as ``.core``) with a new heading."""
    if isinstance(state, ControllerState):
        return replace(state, heading=heading.to(state.heading.dtype))
    return replace(state, core=with_heading(state.core, heading))


class SteerToTarget:
    """``controller`` with its walking heading steered towards the target (module docstring)."""

    def __init__(self, controller, max_rate_rad_s: float = MAX_TURN_RATE_RAD_S):
        if not max_rate_rad_s > 0:
            raise ValueError(f"max_rate_rad_s must be > 0, got {max_rate_rad_s}")
        self.controller, self.max_step = controller, max_rate_rad_s * CONTROL_DT

    def initial_state(self, obs):
        return self.controller.initial_state(obs)

    def __call__(self, obs, state):
        return self.controller(obs, with_heading(state, steer_heading(obs, state.heading, self.max_step)))


def steer_heading(obs, heading: torch.Tensor, max_step_rad: float = MAX_TURN_RATE_RAD_S * CONTROL_DT):
    """(B,) the walking heading ``heading`` turned towards the bearing of the target, by at
    most ``max_step_rad``."""
    d = (obs["target_xy"] - obs["torso_pos"][:, :2]).double()
    bearing = torch.atan2(d[:, 1], d[:, 0])
    current = heading.double()
    err = torch.remainder(bearing - current + torch.pi, 2 * torch.pi) - torch.pi
    return current + err.clamp(-max_step_rad, max_step_rad)
