"""The local residual method (Sec. 5.1, Fig. 5 lower): two small policies on the core controller.

    step, stance = layer.inputs(obs, state)        the two nets' inputs, before the tick
    action, state, raw = layer.act(obs, state, step_action, stance_action)

* **Foot-placement net**, once per footstep. Input (``STEP_INPUT_SIZE`` = 8): torso linear
  velocity x, y (m/s, heading frame) and angular velocity x, y (rad/s, torso frame), torso
  tilt (the world vertical in the torso frame, x and y: about pitch and minus roll, rad),
  torso height (m), which leg swings (+1 left, -1 right). Output (3, in [-1, 1], scaled by
  ``LocalBounds``): the swing leg's angle about the hip's lateral axis (how far it steps;
  the core turns it into a forward placement of ``leg length x sin``), the step duration,
  and the timing of the knee extension (``core.Residual.step``). The net is evaluated every
  tick on the current state; the core latches its output at lift-off and holds it to
  touchdown, so a decision is the output at the lift-off tick. Reward: the forward travel of
  the torso over the step (m, along the walking heading), summed over the step's ticks with
  the discount (a semi-MDP decision, ``local_train``).
* **Stance net**, every 50 Hz tick (a stance leg exists in single and double support).
  Input (``STANCE_INPUT_SIZE`` = 20): the foot-placement input and the stance leg's 6 joint
  angles and 6 velocities. Output (2): the stance hip-y and hip-x velocity residuals,
  acting through the joints' damping as the global method's (``core.Residual.stance_qd``;
  the knee's stays 0). Reward: ``ALIVE_BONUS`` minus the norm of the torso tilt and angular
  velocity (x, y). The paper's reward is the norm's negative alone; with falls ending an
  episode, an always-negative reward pays for falling early, so each tick alive earns 1.

Zero actions give the core's joint commands bitwise (test). The core is not steered here:
the local method walks the world +x as the core does.
"""

from __future__ import annotations

import torch
from tensordict import TensorDict

from research.algos.config import LocalBounds  # noqa: F401  (the bounds live with the config)
from research.control import gait
from research.control.core import ControllerState, CoreController, Residual, _leg, load_params, quat_to_mat

STEP_INPUT_SIZE = 8
STANCE_INPUT_SIZE = STEP_INPUT_SIZE + 12
STEP_ACTION_SIZE = 3
STANCE_ACTION_SIZE = 2
ALIVE_BONUS = 1.0
"""Stance reward per tick alive (see the module docstring)."""


def to_residual(step_action: torch.Tensor, stance_action: torch.Tensor, bounds: LocalBounds) -> Residual:
    """The core's residual from the nets' actions (B, 3) and (B, 2), clamped to [-1, 1], scaled."""
    step = step_action.clamp(-1.0, 1.0) * bounds.step_scale()
    hips = stance_action.clamp(-1.0, 1.0) * bounds.stance_scale()
    return Residual(step=step, stance_qd=torch.cat([hips, torch.zeros_like(hips[:, :1])], -1))


def _tilt_and_heading(obs: TensorDict):
    R = quat_to_mat(obs["torso_quat"])
    yaw = torch.atan2(R[:, 1, 0], R[:, 0, 0])
    return R[:, 2, :2], torch.cos(yaw), torch.sin(yaw)


def step_input(obs: TensorDict, state: ControllerState) -> torch.Tensor:
    """(B, 8) the foot-placement net's input (module docstring)."""
    tilt, c, s = _tilt_and_heading(obs)
    v = obs["torso_linvel"]
    v_head = torch.stack([c * v[:, 0] + s * v[:, 1], -s * v[:, 0] + c * v[:, 1]], -1)
    swing_left = torch.where(state.gait.swing == gait.LEFT, 1.0, -1.0)
    return torch.cat([v_head, obs["torso_angvel"][:, :2], tilt, obs["torso_pos"][:, 2:], swing_left[:, None]], -1)


def stance_input(obs: TensorDict, state: ControllerState, step_x: torch.Tensor | None = None) -> torch.Tensor:
    """(B, 20) the stance net's input: ``step_input`` and the stance leg's joint angles and velocities."""
    step_x = step_input(obs, state) if step_x is None else step_x
    stance = state.gait.stance
    leg = lambda x: _leg(x[..., None], stance)[..., 0]  # noqa: E731
    return torch.cat([step_x, leg(obs["joint_pos"]), leg(obs["joint_vel"])], -1)


def stance_reward(obs: TensorDict) -> torch.Tensor:
    """(B,) ``ALIVE_BONUS`` minus the norm of the torso tilt (x, y) and angular velocity (x, y)."""
    tilt, _, _ = _tilt_and_heading(obs)
    return ALIVE_BONUS - torch.cat([tilt, obs["torso_angvel"][:, :2]], -1).norm(dim=-1)


def forward_travel(obs: TensorDict, nxt: TensorDict, heading: torch.Tensor) -> torch.Tensor:
    """(B,) the torso's displacement along the walking heading over one tick (m)."""
    d = nxt["torso_pos"][:, :2] - obs["torso_pos"][:, :2]
    return torch.cos(heading) * d[:, 0] + torch.sin(heading) * d[:, 1]


class LocalLayer:
    """Core controller + the two nets' residuals, for B envs (the module docstring).

    Args:
        heights_m: (B,) statures.
        controller: ``core-clipped`` or ``raw-core`` (the core under the residuals).
        bounds: LocalBounds.
        params: the core's ``CoreParams`` (default: the committed file's for ``controller``).
    """

    def __init__(self, heights_m, controller: str = "core-clipped", bounds: LocalBounds = LocalBounds(),
                 params=None):
        self.params = load_params(controller) if params is None else params
        self.core = CoreController(heights_m, self.params)
        self.batch, self.bounds = self.core.batch, bounds

    def initial_state(self, obs: TensorDict) -> ControllerState:
        return self.core.initial_state(obs)

    def reset_where(self, state: ControllerState, mask: torch.Tensor, obs: TensorDict) -> ControllerState:
        return self.core.reset_where(state, mask.reshape(-1), obs)

    def inputs(self, obs: TensorDict, state: ControllerState) -> tuple[torch.Tensor, torch.Tensor]:
        """The foot-placement and stance nets' inputs (B, 8) and (B, 20) at ``obs``."""
        x = step_input(obs, state)
        return x, stance_input(obs, state, x)

    def act(self, obs: TensorDict, state: ControllerState, step_action: torch.Tensor,
            stance_action: torch.Tensor):
        """The env's joint command with both residuals: ``(command, state, raw)``; ``raw["liftoff"]``
        marks the envs whose step decision was latched at this tick."""
        return self.core(obs, state, to_residual(step_action, stance_action, self.bounds))

