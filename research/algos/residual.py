"""The residual layer of Fig. 4: the core controller plus a policy's bounded residual.

    residual = bounds * clamp(a, -1, 1)          a: the policy's action (B, 6)
    action, state, raw = layer.act(obs, state, a)

The layer owns the ``CoreController`` and its state, the global policy's 5-frame history
(Sec. 5.2) and the core's raw outputs of the last tick. The residual enters the core's own
quantities (``core.Residual``): a swing-foot placement residual added to Eq. 17's target,
and a stance-leg joint-velocity residual (hip-y, hip-x, knee) acting through the joints'
damping. A zero residual gives the core's actions bitwise.

The global policy's input (``policy_input``), all float32, heading frame = the torso's yaw::

    history   (B, 5 * 42)  the last 5 frames (0.1 s at 50 Hz), oldest first, each:
        torso height (1) m; gravity direction in the torso frame (3); torso linear velocity
        (3) m/s, heading frame; torso angular velocity (3) rad/s, torso frame; COM minus torso
        centre (3) m and its velocity (3) m/s, heading frame; joint angles (12) rad and
        velocities (12) rad/s; contacts (2)
    core_raw  (B, 8)   the core's outputs of the last tick: stance hip torques (3) N m / 100,
                       swing-foot target minus COM (3) m, heading frame; phase (1); stance leg (1)
    target    (B, 2)   target coordinate minus torso position (m), heading frame
    speed     (B, 1)   target speed (m/s)

The raw outputs are those of the tick that produced the last action (20 ms old): the
residual enters the core's tick, so this tick's outputs exist only after the policy has
acted. A fresh env sees zeros there and its first frame repeated in the history.
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace

import torch
from tensordict import TensorDict

from research.algos.config import ACTION_SIZE, ResidualBounds  # noqa: F401  (the bounds live with the config)
from research.control import gait
from research.control.core import ControllerState, CoreController, Residual, load_params, quat_to_mat
from research.control.steering import steer_heading, with_heading
from research.envs.exo_env import CONTROL_DT

HISTORY_FRAMES = 5
"""0.1 s of motion in a 50 Hz loop (Sec. 5.2)."""
FRAME_SIZE = 42
RAW_SIZE = 8
POLICY_INPUT_SIZE = HISTORY_FRAMES * FRAME_SIZE + RAW_SIZE + 3
HIP_TORQUE_SCALE_NM = 100.0
RAW_STANCE = RAW_SIZE - 1
"""Where ``core_raw`` holds the core's stance leg (0 left, 1 right)."""
STANCE_INPUT = HISTORY_FRAMES * FRAME_SIZE + RAW_STANCE
"""The same in the policy input."""


def _mirror_maps() -> tuple[torch.Tensor, torch.Tensor]:
    """Index and sign of every policy-input component under the left-right mirror (the
    reflection y -> -y of the model frame): mirrored[:, i] = sign[i] * x[:, index[i]].

    Polar vectors (gravity, velocities, COM offsets, the swing target, the target) flip their
    y; the torso's angular velocity, an axial vector, flips x and z; the legs swap, joint by
    joint, with their angles unchanged (the right leg's hinge axes are the left's mirrored,
    ``envs.mjcf``), and so do the contacts. The stance leg (``STANCE_INPUT``) is not a sign
    flip: ``mirror_input`` sets it to 1 - stance."""
    frame_index, frame_sign = list(range(FRAME_SIZE)), [1.0] * FRAME_SIZE
    for i in (2, 5, 11, 14):  # gravity y, linear velocity y, COM offset y, COM velocity y
        frame_sign[i] = -1.0
    for i in (7, 9):  # angular velocity x and z
        frame_sign[i] = -1.0
    for start in (16, 28):  # joint angles, joint velocities: left 6 then right 6
        frame_index[start:start + 12] = [*range(start + 6, start + 12), *range(start, start + 6)]
    frame_index[40:42] = [41, 40]  # contacts
    index = [k * FRAME_SIZE + i for k in range(HISTORY_FRAMES) for i in frame_index]
    sign = frame_sign * HISTORY_FRAMES
    raw0 = HISTORY_FRAMES * FRAME_SIZE  # stance hip torques (joint axes: unchanged), swing target, phase, stance
    index += list(range(raw0, raw0 + RAW_SIZE + 3))
    sign += [1.0, 1.0, 1.0, 1.0, -1.0, 1.0, 1.0, 1.0] + [1.0, -1.0, 1.0]  # ... target y flips, speed not
    return torch.tensor(index), torch.tensor(sign)


MIRROR_INDEX, MIRROR_SIGN = _mirror_maps()


def mirror_input(x: torch.Tensor) -> torch.Tensor:
    """The policy input (B, POLICY_INPUT_SIZE) of the mirrored world (``_mirror_maps``)."""
    out = x[:, MIRROR_INDEX] * MIRROR_SIGN.to(x.dtype)
    out[:, STANCE_INPUT] = 1.0 - x[:, STANCE_INPUT]
    return out


def mirror_action(a: torch.Tensor) -> torch.Tensor:
    """The action (B, 6 or 8) of the mirrored world: the foot residual's lateral component
    flips; the stance-joint terms (and the extended swing duration and ankle pitch) keep
    theirs, since they act on the stance leg's own, mirrored, joints."""
    out = a.clone()
    out[:, 1] = -a[:, 1]
    return out


def outward_only(action: torch.Tensor, right_stance: torch.Tensor) -> torch.Tensor:
    """``action`` (B, 6 or 8) with its lateral foot component (1; +y = left, heading frame) cut
    to zero where it points towards the stance leg: the swing foot is the left one, outward +y,
    where the right leg stands (``right_stance`` (B,) bool), and the right one, outward -y,
    elsewhere (``ResidualBounds.lateral_outward``)."""
    outward = torch.where(right_stance, 1.0, -1.0).to(action.dtype)
    out = action.clone()
    out[:, 1] = outward * (outward * action[:, 1].clamp(-1.0, 1.0)).clamp(min=0.0)
    return out


def fast_weight(command: torch.Tensor, bounds: ResidualBounds, dtype: torch.dtype) -> torch.Tensor:
    """(B,) how far the fast-command schedule has closed at ``command`` (B,) m/s: 0 below it, 1
    from ``fast_ahead_from_mps``; linear from ``fast_blend_from_mps`` when that is set, a step
    at ``fast_ahead_from_mps`` otherwise."""
    command = command.to(dtype)
    if bounds.fast_blend_from_mps is None:
        return (command >= bounds.fast_ahead_from_mps).to(dtype)
    span = bounds.fast_ahead_from_mps - bounds.fast_blend_from_mps
    return ((command - bounds.fast_blend_from_mps) / span).clamp(0.0, 1.0)


def fast_scaled(action: torch.Tensor, command: torch.Tensor, bounds: ResidualBounds) -> torch.Tensor:
    """``action`` (B, A) clamped to [-1, 1] and multiplied by 1 + w (``fast_scale`` - 1), w the
    schedule's weight at ``command`` (``fast_weight``): the residual's authority on the command.
    Where w is 0 the action as it was."""
    w = fast_weight(command, bounds, action.dtype)
    scaled = action.clamp(-1.0, 1.0) * (1.0 + w * (bounds.fast_scale - 1.0))[:, None]
    return torch.where((w > 0)[:, None], scaled, action)


def ahead_capped(action: torch.Tensor, command: torch.Tensor, bounds: ResidualBounds) -> torch.Tensor:
    """``action`` (B, 6 or 8) with its forward foot component (0) at most ``fast_ahead_m`` ahead
    and ``fast_rear_m`` behind the core's target where the ``command`` (B,) m/s is
    ``fast_ahead_from_mps`` or above (``ResidualBounds.fast_ahead_m``; a cap that is None keeps
    the full bound); with ``fast_blend_from_mps`` the caps close linearly between the two
    commands. The slower commands, and the other components, unchanged."""
    full = bounds.foot_m[0]
    ahead = 1.0 if bounds.fast_ahead_m is None else bounds.fast_ahead_m / full
    rear = 1.0 if bounds.fast_rear_m is None else bounds.fast_rear_m / full
    w = fast_weight(command, bounds, action.dtype)
    a = action[:, 0].clamp(-1.0, 1.0)
    a = torch.minimum(torch.maximum(a, -(1.0 + w * (rear - 1.0))), 1.0 + w * (ahead - 1.0))
    out = action.clone()
    out[:, 0] = torch.where(w > 0, a, action[:, 0])
    return out


def to_residual(action: torch.Tensor, bounds: ResidualBounds) -> Residual:
    """The core's residual from the policy's action (B, 6 or 8), clamped to [-1, 1] and scaled."""
    r = action.clamp(-1.0, 1.0) * bounds.scale().to(action.device)
    if bounds.is_extended:
        return Residual(foot=r[:, :3], stance_qd=r[:, 3:6], swing_s=r[:, 6], stance_ankle=r[:, 7])
    return Residual(foot=r[:, :3], stance_qd=r[:, 3:])


@dataclass(frozen=True)
class LayerState:
    """Per-env memory of the residual layer (batch B)."""

    core: ControllerState
    history: torch.Tensor
    """(B, 5, 42) the last frames, oldest first."""
    core_raw: torch.Tensor
    """(B, 8) the core's raw outputs of the last tick (``policy_input``)."""
    foot_hold: torch.Tensor | None = None
    """(B, 3) the foot residual's action taken at the swing's lift-off (``ResidualBounds.foot_held``;
    None: not held)."""
    holding: torch.Tensor | None = None
    """(B,) bool: the swing is under way and ``foot_hold`` stands in for the policy's foot action."""
    foot_filtered: torch.Tensor | None = None
    """(B, 3) the low-passed foot action (``ResidualBounds.foot_filter_s``; None: not filtered)."""

    @property
    def gait(self) -> gait.GaitState:
        return self.core.gait

    @property
    def heading(self) -> torch.Tensor:
        return self.core.heading


def _yaw_rotation(quat: torch.Tensor):
    """cos and sin (B,) of the torso's yaw, and the (B, 3, 3) torso rotation (world <- torso)."""
    R = quat_to_mat(quat)
    yaw = torch.atan2(R[:, 1, 0], R[:, 0, 0])
    return torch.cos(yaw), torch.sin(yaw), R


def _to_heading(v: torch.Tensor, c: torch.Tensor, s: torch.Tensor) -> torch.Tensor:
    """World vectors (B, 3) or (B, 2) rotated into the heading frame (by minus the yaw)."""
    x, y = c * v[:, 0] + s * v[:, 1], -s * v[:, 0] + c * v[:, 1]
    return torch.stack([x, y, *v[:, 2:].unbind(-1)], -1)


def frame(obs: TensorDict, rotation=None) -> torch.Tensor:
    """(B, 42) one history frame from the env's observations (see the module docstring);
    ``rotation``: ``_yaw_rotation`` of the torso, if already at hand."""
    c, s, R = rotation if rotation is not None else _yaw_rotation(obs["torso_quat"])
    gravity = -R[:, 2, :]  # world -z in the torso frame: the third row of R
    return torch.cat([
        obs["torso_pos"][:, 2:], gravity, _to_heading(obs["torso_linvel"], c, s), obs["torso_angvel"],
        _to_heading(obs["com_pos"], c, s), _to_heading(obs["com_vel"], c, s),
        obs["joint_pos"], obs["joint_vel"], obs["contact"],
    ], -1)


def _core_raw(raw: dict, obs: TensorDict) -> torch.Tensor:
    c, s, _ = _yaw_rotation(obs["torso_quat"])
    return torch.cat([
        raw["stance_hip_torque"].float() / HIP_TORQUE_SCALE_NM, _to_heading(raw["foot_target"].float(), c, s),
        raw["phase"].float()[:, None], raw["stance"].float()[:, None],
    ], -1)


class ResidualLayer:
    """Core controller + residual + the policy's input, for B envs.

    Args:
        heights_m: (B,) statures.
        controller: ``core-clipped`` or ``raw-core`` (the core under the residual).
        bounds: ResidualBounds.
        compile: compile the core's tick (``CoreController(compile=True)``).
        steer: > 0: turn the core's walking heading towards the target every tick, at most
            this fast (rad/s; ``control.steering``); 0 keeps it at world +x, where the core's
            heading hold resists every turn.
        symmetric: the policy sees every env as if its left leg stood: while the right leg is
            in stance (the last tick's), the input is mirrored left-right and the action
            mirrored back (``mirror_input``, ``mirror_action``), so that one network serves both
            legs and the policy is left-right symmetric by construction.
        params: the core's ``CoreParams`` (default: the committed file's for ``controller``).
    """

    def __init__(self, heights_m, controller: str = "core-clipped", bounds: ResidualBounds = ResidualBounds(),
                 compile: bool = False, steer: float = 0.0, symmetric: bool = False, params=None):
        self.params = load_params(controller) if params is None else params
        self.core = CoreController(heights_m, self.params, compile=compile)
        self.batch, self.bounds, self.steer = self.core.batch, bounds, float(steer)
        self.symmetric = bool(symmetric)

    def _right_stance(self, state: "LayerState") -> torch.Tensor:
        """(B, 1) bool: the envs whose last tick had the right leg in stance (``symmetric``)."""
        return state.core_raw[:, RAW_STANCE:RAW_STANCE + 1] > 0.5

    def initial_state(self, obs: TensorDict) -> LayerState:
        first = frame(obs)
        held = self.bounds.foot_held
        return LayerState(core=self.core.initial_state(obs),
                          history=first[:, None].expand(-1, HISTORY_FRAMES, -1).clone(),
                          core_raw=torch.zeros(self.batch, RAW_SIZE),
                          foot_hold=torch.zeros(self.batch, 3) if held else None,
                          holding=torch.zeros(self.batch, dtype=torch.bool) if held else None,
                          foot_filtered=torch.zeros(self.batch, 3) if self.bounds.foot_filter_s > 0 else None)

    def reset_where(self, state: LayerState, mask: torch.Tensor, obs: TensorDict) -> LayerState:
        """Fresh state for the envs in ``mask`` (B,) bool (the env reset them)."""
        m = mask.reshape(-1)
        fresh = self.initial_state(obs)
        held = {}
        if self.bounds.foot_held:
            held = dict(foot_hold=torch.where(m[:, None], fresh.foot_hold, state.foot_hold),
                        holding=torch.where(m, fresh.holding, state.holding))
        if self.bounds.foot_filter_s > 0:
            held["foot_filtered"] = torch.where(m[:, None], fresh.foot_filtered, state.foot_filtered)
        return LayerState(core=self.core.reset_where(state.core, m, obs),
                          history=torch.where(m[:, None, None], fresh.history, state.history),
                          core_raw=torch.where(m[:, None], fresh.core_raw, state.core_raw), **held)

    def observe(self, obs: TensorDict, state: LayerState) -> tuple[torch.Tensor, LayerState]:
        """The policy's input (B, POLICY_INPUT_SIZE) at ``obs``, and the state with ``obs`` in
        its history. Call once per tick, before ``act``."""
        return self.observe_where(obs, state, None)

    def observe_where(self, obs: TensorDict, state: LayerState,
                      mask: torch.Tensor | None) -> tuple[torch.Tensor, LayerState]:
        """``observe``, with ``obs`` entering the history of the envs in ``mask`` (B,) bool
        only (None: all): after a partial reset, the other envs already hold this tick's frame."""
        rotation = _yaw_rotation(obs["torso_quat"])
        history = torch.cat([state.history[:, 1:], frame(obs, rotation)[:, None]], 1)
        if mask is not None:
            history = torch.where(mask.reshape(-1, 1, 1), history, state.history)
        c, s, _ = rotation
        target = _to_heading(obs["target_xy"] - obs["torso_pos"][:, :2], c, s)
        x = torch.cat([history.reshape(self.batch, -1), state.core_raw, target, obs["target_speed"]], -1)
        if self.symmetric:  # every env seen as if its left leg stood: one policy for both legs
            x = torch.where(self._right_stance(state), mirror_input(x), x)
        return x, replace(state, history=history)

    def act(self, obs: TensorDict, state: LayerState, action: torch.Tensor | None):
        """The env's joint command with the residual of ``action`` (B, 6 or 8) in [-1, 1] (None: the
        core alone): ``(command, state, raw)``."""
        if action is not None and self.symmetric:  # the policy acted in the mirrored world
            action = torch.where(self._right_stance(state), mirror_action(action), action)
        if action is not None and self.bounds.lateral_outward:  # the step only widened
            action = outward_only(action, self._right_stance(state)[:, 0])
        if action is not None and self.bounds.fast_capped:  # at speed, the foot near the core's target
            action = ahead_capped(action, obs["target_speed"][:, 0], self.bounds)
        if action is not None and self.bounds.fast_scale is not None:  # at speed, less authority
            action = fast_scaled(action, obs["target_speed"][:, 0], self.bounds)
        if action is not None and self.bounds.foot_held:  # the lift-off's foot action, to touchdown
            action = torch.cat([torch.where(state.holding[:, None], state.foot_hold, action[:, :3]), action[:, 3:]], -1)
        filtered = {}
        if self.bounds.foot_filter_s > 0:  # the foot's target smoothed over ticks
            foot = state.foot_filtered
            if action is not None:
                k = CONTROL_DT / (self.bounds.foot_filter_s + CONTROL_DT)
                foot = foot + k * (action[:, :3].clamp(-1.0, 1.0) - foot)
                action = torch.cat([foot, action[:, 3:]], -1)
            filtered = dict(foot_filtered=foot)
        residual = None if action is None else to_residual(action, self.bounds)
        core_state = state.core
        if self.steer > 0:
            core_state = with_heading(core_state, steer_heading(obs, core_state.heading, self.steer * CONTROL_DT))
        command, core_state, raw = self.core(obs, core_state, residual)
        held = {}
        if self.bounds.foot_held:
            lift = raw["liftoff"].reshape(-1)
            foot = state.foot_hold if action is None else torch.where(lift[:, None], action[:, :3], state.foot_hold)
            held = dict(foot_hold=foot, holding=(state.holding | lift) & ~raw["touchdown"].reshape(-1))
        return command, LayerState(core=core_state, history=state.history, core_raw=_core_raw(raw, obs), **held,
                                   **filtered), raw


def state_fields(state: LayerState) -> dict:
    """The layer state as a flat dict of tensors (for checkpoints)."""
    out = {"history": state.history, "core_raw": state.core_raw}
    if state.foot_hold is not None:
        out.update(foot_hold=state.foot_hold, holding=state.holding)
    if state.foot_filtered is not None:
        out["foot_filtered"] = state.foot_filtered
    for f in fields(ControllerState):
        value = getattr(state.core, f.name)
        if f.name == "gait":
            out.update({f"gait.{g.name}": getattr(value, g.name) for g in fields(gait.GaitState)})
        else:
            out[f.name] = value
    return out


def state_from_fields(d: dict) -> LayerState:
    g = gait.GaitState(**{k.split(".", 1)[1]: v for k, v in d.items() if k.startswith("gait.")})
    core = ControllerState(gait=g, **{f.name: d.get(f.name) for f in fields(ControllerState) if f.name != "gait"})
    return LayerState(core=core, history=d["history"], core_raw=d["core_raw"], foot_hold=d.get("foot_hold"),
                      holding=d.get("holding"), foot_filtered=d.get("foot_filtered"))
