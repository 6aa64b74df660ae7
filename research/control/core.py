"""The composed core controller (Fig. 4's "core"): one batched call per 50 Hz tick.

    action, state, raw = controller(obs, state)

``obs`` is the env's observation TensorDict; ``action`` the env's joint command (targets,
feedforward torques and gains for the 12 joints); ``raw`` the controller's own outputs that
the global policy takes as input and adds its residual to (stance hip torques, stance-leg
joint velocities and the swing foot target, Sec. 5.2).

Roles of the legs follow the gait phases (``gait.py``):

* stance leg: hip x/y torques from the double-pendulum torso stabilizer (``pendulum.py``,
  ``stance.py``, Eqs. 1-14), the hip yaw held (Sec. 4.1 locks hip-z), a soft, heavily damped knee;
* swing leg: the foot target of Eq. 17 (``foot_placement.py``), a swing trajectory with
  clearance, and joint velocities from Eq. 26 (``swing.py``), integrated to joint targets,
  with gravity compensation;
* double support: the leading leg keeps stabilizing the torso, the trailing leg holds.

Corrections where the paper's assumptions do not hold in simulation (documented in
``CoreParams``): the ankle keeps the foot level (zero torque while the foot is flat, so the
pendulum's un-actuated ankle still holds); the stance hip also cancels the swing hip's
reaction on the torso (the paper neglects it, assumption 3) and the gravity moment of the
upper body's off-axis COM; optionally (``heading_hold``) the stance hip-z holds the walking
heading within the sole's torsional friction; the stance knee bears the body's weight by
a Jacobian-transpose feedforward (``stance_knee_support``); the swing leg gets an
inverse-dynamics feedforward (``swing_inertia_ff``); the core regulates its speed beyond
Eq. 17 (``speed.py``: a stance-leg virtual force, a cadence, the stance hip-y damping and the
torso lean by speed, on in the committed file since 2026-12-21; a one-sided lag force, off
in it). Experiments that did not earn their
place (push-off, an ankle spring, SIMBICON-like forward terms) are retired (``RETIRED``).

Every float parameter may differ per env (``CoreController(heights, [params, ...])``), so
that a CMA-ES generation walks in one batch.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path

import torch
from tensordict import TensorDict

from research.control import foot_placement as fp
from research.control import gait
from research.control import pendulum as pm
from research.control import speed as sp
from research.control import stance as st
from research.control import swing as sw
from research.control.pendulum_terms import single_threaded
from research.envs.body import body_spec
from research.envs.exo_env import CONTROL_DT
from research.envs.kinematics import Kinematics, KinematicsOutput
from research.envs.mjcf import ARMATURE_KG_M2, GRAVITY_M_S2 as GRAVITY, JOINTS

PARAMS_DIR = Path(__file__).with_name("params")
CONTROLLERS = ("core-clipped", "raw-core")
MIN_SWING_S = 0.15
"""Floor on the speed-dependent swing duration (s)."""
# Indices within a leg's 6 joints (mjcf.JOINTS order).
HIP_Z, HIP_Y, HIP_X, KNEE, ANKLE_Y, ANKLE_X = range(6)


@dataclass(frozen=True)
class CoreParams:
    """Free parameters of the core controller beyond the paper's equations (SI units).

    The defaults are hand-set from short trials on the 1.8 m model and do not give a stable
    gait on their own; ``params/core_1.8m.json`` (CMA-ES, ``analysis/tune.py``) overrides
    them. The corrections to the paper's structure are switches or scales (the README's
    corrections table, each measured off). Most default to off (``heading_hold``,
    ``stance_knee_support``, ``swing_inertia_ff``, ``no_crossing``,
    ``lateral_swing_speedup_s_per_mps``); four default to on, so the defaults are not the
    paper's structure: ``ankle_level_kp``, ``swing_reaction_compensation``,
    ``offset_gravity_compensation`` and ``foot_feedback_per_s`` (without the last every seed
    falls). The committed file has every one of them on. Two switches give the paper's own
    structure by default, ``ds_torso_speed`` and ``reflex_knee_free``; the committed file
    sets both False (tuned without them; measured in the README's corrections table).
    """

    gait: gait.GaitParams = field(default_factory=gait.GaitParams)
    """Phase timing."""
    speed: sp.SpeedParams = field(default_factory=sp.SpeedParams)
    """Correction (off: every term at its neutral default; on in the committed file): speed
    regulation beyond Eq. 17 (``speed.py``): a reference speed ramping to the command, a
    stance-leg virtual force, a cadence, and the stance hip-y damping and torso lean by speed."""
    clip: bool = True
    """core-clipped (Eq. 14 decay loop enforcing Eq. 11) if True, raw-core if False."""
    friction_mu: float = 0.8
    """Friction coefficient of the Eq. 11 cone."""
    decay: float = 0.5
    """lambda of Eq. 14."""
    torso_freq_hz: float = 1.2
    """Natural frequency of the torso-angle error dynamics (Eq. 9, pole placement)."""
    torso_damping: float = 1.2
    """Damping ratio of the same (over-damped: oscillation hurts foot placement)."""
    torso_lean_rad: float = 0.0
    """Correction (0: off): Eq. 9 holds the torso leaned forward, along Eq. 17's heading, by
    ``torso_lean_rad + torso_lean_per_mps * command + torso_lean_per_speed_error * (command -
    COM speed)`` (rad; clamped to +-``MAX_TORSO_LEAN_RAD``) instead of upright. With the ankle
    unactuated, the stance hip's torque that holds a forward lean does positive work as the
    leg rotates over the foot: the energy source of a hip-actuated, passive-ankle gait."""
    torso_lean_per_mps: float = 0.0
    """Lean per m/s of commanded speed (rad s/m)."""
    torso_lean_per_speed_error: float = 0.0
    """Lean per m/s by which the COM is slower than the command (rad s/m)."""
    stance_hip_kd: float = 20.0
    """Extra damping on the torque-controlled stance hips (N m s/rad)."""
    hip_yaw_kp: float = 300.0
    hip_yaw_kd: float = 20.0
    """Stance hip yaw PD (N m/rad, N m s/rad)."""
    heading_hold: bool = False
    """False: the paper's locked hip-z (target 0), Eq. 17 and the swing foot in the torso's
    heading frame. Locked, the torso's yaw follows the stance foot and the swing foot lands
    along the torso, so the heading random-walks (the torso turned 0.5 rad within 3 s,
    measured). True (correction): the stance hip's target is the angle that turns the torso
    to the walking heading ``ControllerState.heading``, Eq. 17 and the swing foot use that
    heading, and the hip-z torque is applied at the control rate within a torsional friction
    cone (``yaw_torque_per_newton``)."""
    max_yaw_step_rad: float = 0.3
    """Clamp on the hip-z target's distance from the current angle (rad), heading_hold only."""
    yaw_torque_per_newton: float = 0.04
    """Torsional friction cone: |stance hip-z torque| <= this * sole normal force (m). A
    loaded foot slips at 60-80 N m under 900 N (measured on a lone sole box)."""
    stance_knee_rad: float = 0.10
    """Stance knee target: slightly flexed."""
    stance_knee_kp: float = 500.0
    stance_knee_kd: float = 150.0
    """A soft, heavily damped stance knee (a stiff one hops)."""
    stance_knee_support: float = 0.0
    """Scale of the stance knee's weight-bearing feedforward (``_knee_support_torque``)."""
    ankle_level_kp: float = 80.0
    """Correction: ankle torque per rad of foot tilt from level (zero when flat)."""
    ankle_level_kd: float = 4.0
    swing_kp: float = 600.0
    swing_kd: float = 30.0
    swing_ankle_kp: float = 150.0
    swing_ankle_kd: float = 6.0
    trailing_kp: float = 300.0
    trailing_kd: float = 30.0
    clearance_m: float = 0.07
    """Peak swing foot lift above the straight line from liftoff to target."""
    touchdown_depth_m: float = 0.0
    """The swing trajectory ends this far below the ground so that the foot lands."""
    swing_retraction: float = 0.0
    """Correction (0: off): swing-leg retraction. The swing trajectory (relative to the COM)
    ends with velocity -``swing_retraction`` x the COM's horizontal velocity instead of 0, so
    the foot swings ahead of Eq. 17's target and comes back to it: at 1 its world velocity at
    the nominal touchdown is zero (ground-speed matching), at 0 the COM's. A quintic Hermite
    term, zero at both ends (Seyfarth, Geyer and Herr 2003; Wisse et al. 2005)."""
    descent_speed_mps: float = 0.4
    """After the nominal swing time, the foot target keeps descending at this speed."""
    foot_feedback_per_s: float = 15.0
    """Task-space feedback on the swing foot position (1/s)."""
    foot_orientation_per_s: float = 8.0
    """Feedback keeping the swing foot level and pointing along the heading (1/s)."""
    midstance_speed_ratio: float = 0.85
    """Forward orbital energy: that of a LIPM passing the stance foot at this fraction of the command."""
    max_forward_placement_m: float = 0.0
    """Correction (0: off): Eq. 17's forward target at most this far ahead of the COM (m). Eq. 16's
    square root has an unbounded slope where the pendulum's energy first exceeds the target's,
    so a body a little faster than ``midstance_speed_ratio`` x the command (a forward push or
    force) gets its foot placed 0.1 m or more ahead at once, a braking step that trips this
    gait; bounded, the placement still brakes, by a step the gait can take (the field's
    placement laws are linear in the speed error and bounded by the step, Raibert 1986)."""
    max_rear_placement_m: float = 0.0
    """Correction (0: off, Eq. 17's clamp at the COM): where the pendulum is slower than Eq. 17's
    forward energy, the foot goes behind the COM by Eq. 16 continued to that side
    (``foot_placement.placement_deficit``), at most this far (m): speed feedback in the placement
    of a gait whose target is otherwise clamped at the COM on every step."""
    step_feedback_s: float = 0.0
    """Correction (0: off): step-to-step speed feedback on the forward target, K (s): at each
    lift-off the foot's target moves K (e - e_slow) forward for the whole swing, e the forward
    COM speed minus the speed regulation's reference (the command where it is off) and e_slow e
    low-passed over ``step_feedback_filter_s``: a body faster than it has walked lately steps
    further ahead, a slower one less far, as Raibert's placement and the H-LIP stepping
    controller (Xiong and Ames 2021) correct each step from the one before, about the gait as it
    walks rather than the command. Eq. 17's target is clamped at the COM at every touchdown, so
    without it no step corrects the last (paper_figures/results.md, "core-dither")."""
    step_feedback_filter_s: float = 2.0
    """The low-pass time constant of ``step_feedback_s``'s slow speed error (s)."""
    placement_bound_fade_from_mps: float = 0.0
    """0: ``max_forward_placement_m`` bounds Eq. 17 at every command. Otherwise the bound acts
    fully at commands up to this speed and fades out linearly to ``placement_bound_fade_to_mps``,
    above which Eq. 17 is unbounded: a fast gait whose body the residual speeds up keeps the
    full braking step, a slow one under a forward push or force gets the bounded one."""
    placement_bound_fade_to_mps: float = 0.0
    """The command from which Eq. 17's forward target is unbounded (m/s; above
    ``placement_bound_fade_from_mps``; unused when that is 0)."""
    lateral_energy: float = -0.08
    """Lateral orbital energy (J/kg): negative, so the COM does not cross the stance foot."""
    reflex_knee_nm: float = 40.0
    """Reflexive knee-flexion torque after a premature contact."""
    ik_damping: float = 0.01
    """Damped least squares of Eq. 26: keeps the joint rates bounded near the straight knee."""
    max_joint_speed: float = 8.0
    """Clamp on the swing joint velocities from Eq. 26 (rad/s)."""
    swing_inertia_ff: float = 0.0
    """Scale of the swing leg's inverse-dynamics feedforward (0: PD and gravity only)."""
    swing_reaction_compensation: bool = True
    """Stance hip also cancels the swing hip's reaction torque on the torso."""
    offset_gravity_compensation: bool = True
    """Correction (True: on): the stance hip also cancels the gravity moment of the upper
    body's COM off the pendulum's axis (``_offset_gravity_torque``), which the double
    pendulum does not model."""
    no_crossing: bool = False
    """Correction (False: off): Eq. 17's lateral target stays at least ``min_foot_separation_m``
    from the stance foot, on the swing leg's side. Eq. 17 clips relative to the COM only:
    after a lateral push towards the stance side it aims the swing foot across the stance
    foot, the legs collide, the foot never lands, and the body rolls over the stance foot
    (traced: 300 N to the left in right stance, the right foot hung 0.12-0.25 m above the
    ground for 0.5 s). Landing beside the stance foot lets the next step go out sideways."""
    min_foot_separation_m: float = 0.1
    """Lateral distance the swing foot keeps from the stance foot when ``no_crossing`` (m)."""
    lateral_swing_speedup_s_per_mps: float = 0.0
    """Correction (0: off): the swing time shortens by this much per m/s of lateral COM speed
    towards the swing leg above ``lateral_swing_speed_mps`` (s per m/s)."""
    lateral_swing_speed_mps: float = 0.25
    """Lateral COM speed towards the swing leg that normal walking reaches (m/s)."""
    ds_torso_speed: bool = True
    """True (the paper): the double-support duration is linear in the torso's horizontal
    speed; False: in the COM's (the committed file, which the committed policies were trained
    on; the two differ by a tick at some touchdowns, see the README's corrections table)."""
    cone_on_measured_force: bool = False
    """Eq. 11's cone tested on the ground's measured force on the stance foot in single support
    (the env's ``sole_grf``) plus the change each decay step makes to the model's force,
    instead of on the model's force alone (``stance.stance_torques``' ``measured_grf``); in
    double support the model's."""
    reflex_knee_free: bool = True
    """True (the paper): during the reflexive knee flexion after a premature contact the
    knee's target controller is off, kp and kd 0, and the reflex torque acts alone; False:
    kp 0 only, the damping still tracking Eq. 26's knee rate (the committed file)."""

    def to_json(self) -> str:
        return json.dumps(asdict(self), indent=2)

    @staticmethod
    def from_dict(d: dict) -> "CoreParams":
        d = _without_retired(d, RETIRED)
        known = {f.name for f in fields(CoreParams)}
        unknown = set(d) - known
        if unknown:
            raise ValueError(f"unknown core parameters: {sorted(unknown)}")
        if "gait" in d:
            d["gait"] = gait.GaitParams(**_without_retired(d["gait"], gait.RETIRED))
        if "speed" in d:
            d["speed"] = sp.SpeedParams(**d["speed"])
        lo, hi = d.get("placement_bound_fade_from_mps", 0.0), d.get("placement_bound_fade_to_mps", 0.0)
        if lo and not hi > lo:
            raise ValueError(f"placement_bound_fade_to_mps ({hi}) must exceed placement_bound_fade_from_mps ({lo})")
        k, tau = d.get("step_feedback_s", 0.0), d.get("step_feedback_filter_s", 2.0)
        if not (k >= 0 and tau > 0):
            raise ValueError(f"step_feedback_s ({k}) must be >= 0 and step_feedback_filter_s ({tau}) > 0")
        return CoreParams(**d)


MAX_STEP_FEEDBACK_M = 0.1
"""Bound on ``CoreParams.step_feedback_s``'s offset of the forward target (m)."""

MAX_TORSO_LEAN_RAD = 0.35
"""Bound on the torso lean of ``CoreParams.torso_lean_rad`` (rad, about 20 degrees)."""


RETIRED = {"forward_target_offset_m": 0.0, "forward_target_per_mps": 0.0, "ankle_spring_nm_per_rad": 0.0,
           "ankle_spring_from_rad": None, "push_off_nm_per_mps": 0.0, "push_off_start": None,
           "push_off_speed_gain": 0.0}
"""Experiments that did not earn their place (their trials: ``params/tuning/`` and
paper_figures/results.md): a SIMBICON-like forward target (offset and velocity term), a
stance-ankle spring, an ankle push-off. Files that carry them load when each is at its
neutral value (None: any value, the parameter being inert when its gain is 0)."""


def _without_retired(d: dict, retired: dict) -> dict:
    """``d`` without the retired keys; a retired parameter away from its neutral value is an error."""
    active = {k: d[k] for k, neutral in retired.items() if k in d and neutral is not None and d[k] != neutral}
    if active:
        raise ValueError(f"retired core parameters set: {active} (each had to be {[retired[k] for k in active]})")
    return {k: v for k, v in d.items() if k not in retired}


def load_params(controller: str = "core-clipped", path: str | Path | None = None) -> CoreParams:
    """The committed, tuned parameters (``params/core_1.8m.json``) for a named controller."""
    if controller not in CONTROLLERS:
        raise ValueError(f"unknown controller {controller!r}; choose one of {', '.join(CONTROLLERS)}")
    path = Path(path) if path else PARAMS_DIR / "core_1.8m.json"
    params = CoreParams.from_dict(json.loads(path.read_text())) if path.exists() else CoreParams()
    return replace(params, clip=(controller == "core-clipped"))


UNIFORM_FIELDS = ("clip", "friction_mu", "decay", "heading_hold", "swing_reaction_compensation", "no_crossing",
                  "offset_gravity_compensation", "ds_torso_speed", "reflex_knee_free", "cone_on_measured_force")
"""CoreParams fields that must be the same for every env of one controller."""


def _per_env_params(per_env: Sequence[CoreParams], dtype) -> CoreParams:
    """One CoreParams whose float fields (and the gait's) are (B,) tensors from B parameter sets."""

    def stack(objs, names):
        return {n: torch.tensor([float(getattr(o, n)) for o in objs], dtype=dtype) for n in names}

    first = per_env[0]
    for name in UNIFORM_FIELDS:
        if any(getattr(o, name) != getattr(first, name) for o in per_env):
            raise ValueError(f"core parameter {name!r} must be the same for every env")
    floats = [f.name for f in fields(CoreParams) if f.name not in UNIFORM_FIELDS and f.name not in ("gait", "speed")]
    gait_params = gait.GaitParams(**stack([o.gait for o in per_env], [f.name for f in fields(gait.GaitParams)]))
    speed_params = sp.SpeedParams(**stack([o.speed for o in per_env], sp.FLOAT_FIELDS))
    return replace(first, gait=gait_params, speed=speed_params, **stack(per_env, floats))


@dataclass(frozen=True)
class Residual:
    """What a residual policy adds to the core's own quantities (Fig. 4), batch B.

    The core's trajectory, IK and integrators see the sum, so the residual changes what the
    core does rather than overriding its joint commands.
    """

    foot: torch.Tensor | None = None
    """(B, 3) swing-foot placement residual (m), heading frame (forward, left, up): added to
    Eq. 17's target (after its corrections) before the swing trajectory and Eq. 26."""
    stance_qd: torch.Tensor | None = None
    """(B, 3) stance-leg joint-velocity residual (rad/s) of hip-y, hip-x and knee. The core
    drives the stance hips by torque (Eqs. 10-14) with damping ``stance_hip_kd``, and the
    knee by a damped PD: the residual is their velocity target, acting through that damping
    (tau += kd * residual). Integrated into a position target instead, it would have to fight
    the hips' torque control (which has no position target) and carry an integrator that the
    stance-swing switches must reset; through the damping it acts at once, needs no state, and
    its torque is bounded by kd times the residual's bound."""
    swing_s: torch.Tensor | None = None
    """(B,) swing-duration residual (s), every tick: added to the swing duration that the
    phase machine and the swing trajectory use (the extended action space)."""
    stance_ankle: torch.Tensor | None = None
    """(B,) stance ankle-y torque residual (N m), every tick (the extended action space)."""
    step: torch.Tensor | None = None
    """(B, 3) a once-per-footstep decision (the local method's foot-placement net): the swing
    leg's angle about the hip's lateral axis beyond the core's placement (rad; the foot goes
    ``leg length x sin`` further forward), the swing-duration change (s), and the timing of
    the knee extension: the shift of the swing's clearance peak, where the knee stops
    flexing and extends towards the target (fraction of the swing; the core's peak is at
    0.5). The core latches it at lift-off (``ControllerState.step``) and holds it to
    touchdown: a value given at any other tick is ignored."""


@dataclass(frozen=True)
class ControllerState:
    """Per-env memory of the controller (leading batch dimension B)."""

    gait: gait.GaitState
    q_des: torch.Tensor
    """(B, 12) integrated joint targets (the swing leg's come from Eq. 26)."""
    liftoff_xf: torch.Tensor
    """(B, 3) swing foot X_f (Eq. 18) at liftoff."""
    heading: torch.Tensor
    """(B,) walking direction, world yaw (rad): the frame of Eq. 17 and the torso's and swing
    foot's yaw target. Set at reset to the world +x (0); a path follower may steer it."""
    step: torch.Tensor | None = None
    """(B, 3) the step decision held since the last lift-off (``Residual.step``); zeros."""
    speed_ref: torch.Tensor | None = None
    """(B,) the speed regulation's reference speed (``speed.reference``), m/s: the forward COM
    speed at reset (within [0, command]), ramping to the command where regulation is on."""
    speed_avg: torch.Tensor | None = None
    """(B,) the low-passed forward COM speed of the lag force (``speed.filtered_speed``), m/s:
    the forward COM speed at reset."""
    speed_int: torch.Tensor | None = None
    """(B,) the speed regulation's integral offset (``speed.integral``), m/s: 0 at reset."""
    speed_err_slow: torch.Tensor | None = None
    """(B,) the low-passed speed error of ``CoreParams.step_feedback_s``, m/s: 0 at reset."""
    step_offset: torch.Tensor | None = None
    """(B,) the forward target's step feedback held since the last lift-off, m: 0 at reset."""


def _held(state: ControllerState, batch: int, dtype) -> torch.Tensor:
    """The state's held step decision (zeros for a state made before the field existed)."""
    return state.step if state.step is not None else torch.zeros(batch, 3, dtype=dtype)


def quat_to_mat(q: torch.Tensor) -> torch.Tensor:
    """(B, 3, 3) rotation (world <- body) from quaternions (B, 4) w, x, y, z."""
    w, x, y, z = q.unbind(-1)
    return torch.stack([
        1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
        2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
        2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y),
    ], dim=-1).reshape(*q.shape[:-1], 3, 3)


def _skew(w: torch.Tensor) -> torch.Tensor:
    z = torch.zeros_like(w[..., 0])
    return torch.stack([z, -w[..., 2], w[..., 1], w[..., 2], z, -w[..., 0], -w[..., 1], w[..., 0], z],
                       dim=-1).reshape(*w.shape[:-1], 3, 3)


def _leg(x: torch.Tensor, side: torch.Tensor) -> torch.Tensor:
    """Pick one leg's 6 entries from (B, 12, ...) by side (B,) 0/1."""
    idx = (side[:, None] * 6 + torch.arange(6, device=side.device)).long()
    shape = idx.shape + x.shape[2:]
    return x.gather(1, idx.reshape(*idx.shape, *([1] * (x.dim() - 2))).expand(shape))


def _assemble(stance_cmd: torch.Tensor, other_cmd: torch.Tensor, stance: torch.Tensor) -> torch.Tensor:
    """(B, 12) from per-role (B, 6) commands, left leg first."""
    left_is_stance = (stance == gait.LEFT)[:, None]
    left = torch.where(left_is_stance, stance_cmd, other_cmd)
    right = torch.where(left_is_stance, other_cmd, stance_cmd)
    return torch.cat([left, right], dim=-1)


def _min_jerk(s: torch.Tensor):
    """Blend b(s) and db/ds of a minimum-jerk profile on s in [0, 1]."""
    return s**3 * (10 - 15 * s + 6 * s**2), 30 * s**2 * (1 - s) ** 2


def _min_jerk_acc(s: torch.Tensor) -> torch.Tensor:
    """d^2 b / ds^2 of the same profile."""
    return 60 * s * (1 - s) * (1 - 2 * s)


_OBS_KEYS = ("torso_pos", "torso_quat", "torso_angvel", "torso_linvel", "joint_pos", "joint_vel", "contact",
             "com_vel", "target_speed")
"""The observations a tick reads (``contact_force`` too, with ``heading_hold``)."""
_GAIT_FIELDS = tuple(f.name for f in fields(gait.GaitState))


@dataclass(frozen=True)
class _Frame:
    """What one tick measures and derives before any leg's command (``CoreController._measure``
    and ``_with_kinematics``), batch B, world frame unless said."""

    pos: torch.Tensor
    """(B, 3) torso centre, m."""
    R: torch.Tensor
    """(B, 3, 3) torso-to-world rotation."""
    w_world: torch.Tensor
    """(B, 3) torso angular velocity, rad/s."""
    v_torso: torch.Tensor
    """(B, 3) torso linear velocity, m/s."""
    q: torch.Tensor
    """(B, 12) joint angles, rad."""
    qd: torch.Tensor
    """(B, 12) joint velocities, rad/s."""
    contact: torch.Tensor
    """(B, 2) bool, left and right sole in contact."""
    com_vel: torch.Tensor
    """(B, 3) COM velocity, m/s."""
    speed_cmd: torch.Tensor
    """(B,) commanded forward speed, m/s."""
    yaw: torch.Tensor
    """(B,) torso yaw, rad."""
    cy: torch.Tensor
    sy: torch.Tensor
    """(B,) cosine and sine of the yaw of Eq. 17's heading frame (the walking heading with
    ``heading_hold``, else the torso's yaw)."""
    contact_force: torch.Tensor | None = None
    """(B, 2) normal force at each sole, N (read with ``heading_hold``)."""
    sole_grf: torch.Tensor | None = None
    """(B, 2, 3) the ground's force on each foot, world, N (read with ``cone_on_measured_force``)."""
    kin: KinematicsOutput | None = None
    """Kinematics at the measured pose (torso frame)."""
    kin_des: KinematicsOutput | None = None
    """Kinematics at the swing model's pose: stance leg measured, swing leg at its target."""
    q_prev: torch.Tensor | None = None
    """(B, 6) the swing leg's integrated target of the last tick (measured at lift-off), rad."""
    com: torch.Tensor | None = None
    """(B, 3) COM position, m."""
    axes_w: torch.Tensor | None = None
    """(B, 12, 3) joint axes in the world."""
    speed_ref: torch.Tensor | None = None
    """(B,) the speed regulation's reference speed, m/s (``speed.reference``; None: regulation off)."""
    speed_avg: torch.Tensor | None = None
    """(B,) the low-passed forward COM speed, m/s (``speed.filtered_speed``; None: no lag force)."""
    speed_int: torch.Tensor | None = None
    """(B,) the integral's speed offset, m/s (``speed.integral``; None: no integral)."""
    speed_sched: torch.Tensor | None = None
    """(B,) the reference the cadence, hip-damping and lean schedules read, m/s
    (``speed.schedule_reference``, once per tick; None: regulation off)."""


class CoreController:
    """The paper's core controller for a batch of exo-bipeds (statures may differ).

    Args:
        heights_m: (B,) statures; the nominal parameters are used for every stature (the paper
            re-tunes nothing; it reports the core controller as brittle off-nominal).
        params: CoreParams (``load_params`` gives the committed ones).
        dt: control period (s): the env's (``exo_env.CONTROL_DT``, the paper's 50 Hz).
        dtype: of the controller's arithmetic. float32 by default: a tick costs about 30% less
            than in float64 at 1024 envs, and walking, pushes and statures gave the same
            outcomes in the acceptance runs (10 seeds x 60 s; see paper_figures/results.md).
            Tests that differentiate numerically ask for float64.
        compile: run the tick's tensor arithmetic (``_tick``) through ``torch.compile``
            (inductor, shapes fixed to this batch). Opt-in: the first call compiles for about a
            minute on a 2-core CPU (less from inductor's on-disk cache); after that a tick at
            B = 64 costs a fraction of the eager one. The outputs equal the eager ones to
            float round-off.
    """

    def __init__(self, heights_m, params: CoreParams | Sequence[CoreParams] | None = None, dt: float = CONTROL_DT,
                 dtype=torch.float32, compile: bool = False):
        self.dt, self.dtype = dt, dtype
        heights = torch.as_tensor(heights_m, dtype=torch.float64).reshape(-1)
        self.batch = heights.numel()
        per_env = [params or load_params()] * self.batch if not isinstance(params, (list, tuple)) else list(params)
        if len(per_env) != self.batch:
            raise ValueError(f"{len(per_env)} parameter sets for {self.batch} envs")
        self.params = per_env[0]
        """The first env's parameters (every env's, unless a list was given)."""
        self.p = _per_env_params(per_env, dtype)
        """The same with every float as a (B,) tensor, one value per env."""
        self.kin = Kinematics(heights, dtype=dtype)
        self._kin_pair = Kinematics(torch.cat([heights, heights]), dtype=dtype)
        """The same kinematics for 2B envs: the measured and the swing model's pose in one call."""
        self.pendulum = pm.pendulum_params(heights, dtype=dtype)
        p = self.p
        self.torso_gains = st.StanceGains.from_poles(p.torso_freq_hz, p.torso_damping)
        to = dict(dtype=dtype)
        self.hip_lateral = torch.tensor([body_spec(float(h)).hip_offset_m[1] for h in heights], **to)
        """(B,) d of Eq. 17 (m): the paper's lateral distance between the hip joint and the COM,
        taken as the hip's lateral offset from the torso centre (0.09 m at 1.8 m), a constant.
        The two differ by the COM's lateral offset from the torso centre, which in single
        support at 1.0 m/s averages 2 mm towards the stance leg (measured, committed
        parameters, one seed, 3-8 s), so the measured hip-to-COM distance would move Eq. 17's
        lateral target by about 2 mm."""
        self.q_low = torch.tensor([j.range_rad[0] for j in JOINTS] * 2, **to)
        self.q_high = torch.tensor([j.range_rad[1] for j in JOINTS] * 2, **to)
        self.tau_limit = torch.tensor([j.torque_limit_nm for j in JOINTS] * 2, **to)
        self.leg_length = torch.tensor([body_spec(float(h)).leg_length_m for h in heights], **to)
        """(B,) hip-to-sole length (m): the lever of a step decision's angle."""
        self._lean = bool(any((getattr(p, k) != 0).any() for k in
                              ("torso_lean_rad", "torso_lean_per_mps", "torso_lean_per_speed_error")))
        """Whether any env leans its torso (the parameters are fixed)."""
        self._speed = p.speed.terms()
        """Which speed-regulation terms act in any env (``speed.SpeedParams.terms``)."""
        self._lean = self._lean or self._speed["lean"]
        self._lateral_speedup = bool((p.lateral_swing_speedup_s_per_mps > 0).any())
        """Whether any env shortens its swing with lateral speed (the parameters are fixed)."""
        self._retraction = bool((p.swing_retraction != 0).any())
        """Whether any env retracts its swing foot (the parameters are fixed)."""
        self._placement_cap = bool((p.max_forward_placement_m > 0).any())
        """Whether any env bounds Eq. 17's forward target (the parameters are fixed)."""
        self._rear_placement = bool((p.max_rear_placement_m > 0).any())
        """Whether any env continues Eq. 16 behind the COM (the parameters are fixed)."""
        self._step_feedback = bool((torch.as_tensor(p.step_feedback_s) > 0).any())
        """Whether any env corrects its forward target from step to step (the parameters are fixed)."""
        self.compiled = compile
        self._tick_fn = torch.compile(self._tick, dynamic=False) if compile else self._tick

    # ---- state --------------------------------------------------------------------------------
    def initial_state(self, obs: TensorDict) -> ControllerState:
        q = obs["joint_pos"].to(self.dtype)
        z3 = torch.zeros(self.batch, 3, dtype=self.dtype)
        forward_speed = (obs["com_vel"] + obs["torso_linvel"])[:, 0].to(self.dtype)  # the heading is world +x
        return ControllerState(gait=gait.GaitState.initial(self.batch), q_des=q.clone(), liftoff_xf=z3,
                               heading=torch.zeros(self.batch, dtype=self.dtype), step=z3.clone(),
                               speed_ref=sp.launch_reference(forward_speed, obs["target_speed"][:, 0].to(self.dtype)),
                               speed_avg=forward_speed.clone(), speed_int=torch.zeros_like(forward_speed),
                               speed_err_slow=torch.zeros_like(forward_speed),
                               step_offset=torch.zeros_like(forward_speed))

    def reset_where(self, state: ControllerState, mask: torch.Tensor, obs: TensorDict) -> ControllerState:
        """Fresh state for the envs in ``mask`` (B,) bool, e.g. after the env reset them."""
        fresh = self.initial_state(obs)
        m = mask.reshape(-1)
        return ControllerState(
            gait=gait.reset_where(state.gait, m, fresh.gait),
            q_des=torch.where(m[:, None], fresh.q_des, state.q_des),
            liftoff_xf=torch.where(m[:, None], fresh.liftoff_xf, state.liftoff_xf),
            heading=torch.where(m, fresh.heading, state.heading),
            step=torch.where(m[:, None], fresh.step, _held(state, self.batch, self.dtype)),
            speed_ref=fresh.speed_ref if state.speed_ref is None else torch.where(m, fresh.speed_ref, state.speed_ref),
            speed_avg=fresh.speed_avg if state.speed_avg is None else torch.where(m, fresh.speed_avg, state.speed_avg),
            speed_int=fresh.speed_int if state.speed_int is None else torch.where(m, fresh.speed_int, state.speed_int),
            speed_err_slow=(fresh.speed_err_slow if state.speed_err_slow is None
                            else torch.where(m, fresh.speed_err_slow, state.speed_err_slow)),
            step_offset=fresh.step_offset if state.step_offset is None else torch.where(m, fresh.step_offset, state.step_offset),
        )

    # ---- the tick -----------------------------------------------------------------------------
    @single_threaded
    def __call__(self, obs: TensorDict, state: ControllerState, residual: Residual | None = None):
        """One tick: ``(action, new_state, raw)``; ``residual`` (optional) enters the core's own
        quantities (see ``Residual``). Without it, or with zeros, the core's actions are unchanged
        bitwise."""
        inputs = {k: obs[k] for k in _OBS_KEYS}
        if self.p.heading_hold:
            inputs["contact_force"] = obs["contact_force"]
        if self.p.cone_on_measured_force:
            inputs["sole_grf"] = obs["sole_grf"]
        gait_state = {f: getattr(state.gait, f) for f in _GAIT_FIELDS}
        r = {}
        if residual is not None:  # the given fields, by the tick's argument names
            names = {"foot": "foot_residual", "stance_qd": "stance_qd_residual", "swing_s": "swing_s_residual",
                     "stance_ankle": "stance_ankle", "step": "step"}
            r = {arg: getattr(residual, f).to(self.dtype) for f, arg in names.items() if getattr(residual, f) is not None}
        action, new_state, raw = self._tick_fn(inputs, gait_state, state.q_des, state.liftoff_xf, state.heading,
                                               held_step=_held(state, self.batch, self.dtype),
                                               speed_ref=state.speed_ref, speed_avg=state.speed_avg,
                                               speed_int=state.speed_int, speed_err_slow=state.speed_err_slow,
                                               step_offset=state.step_offset, **r)
        new_state = ControllerState(gait=gait.GaitState(**new_state.pop("gait")), **new_state)
        return TensorDict(action, batch_size=[self.batch]), new_state, raw

    def _tick(self, obs: dict[str, torch.Tensor], gait_state: dict[str, torch.Tensor], q_des: torch.Tensor,
              liftoff_xf: torch.Tensor, heading: torch.Tensor, foot_residual: torch.Tensor | None = None,
              stance_qd_residual: torch.Tensor | None = None, held_step: torch.Tensor | None = None,
              swing_s_residual: torch.Tensor | None = None, stance_ankle: torch.Tensor | None = None,
              step: torch.Tensor | None = None, speed_ref: torch.Tensor | None = None,
              speed_avg: torch.Tensor | None = None, speed_int: torch.Tensor | None = None,
              speed_err_slow: torch.Tensor | None = None, step_offset: torch.Tensor | None = None):
        """The tick on plain tensors: the observations ``_OBS_KEYS`` (and ``contact_force``
        with ``heading_hold``), the state's fields and the residual's (None: none); returns the
        action's, the new state's (``gait`` a dict of the GaitState's fields) and the raw
        outputs, as dicts. Pure tensor code without data-dependent Python branches, so that
        ``torch.compile`` takes it whole.

        The paper's steps, in order: measure (``_measure``); advance the gait phases
        (``_phase``); the kinematics at the measured and the swing model's pose
        (``_with_kinematics``); the stance pendulum's torques (Eqs. 1-14, ``_pendulum``); the
        swing leg (Eqs. 15-26, ``_swing``); the stance leg's joints, which also cancel the swing
        hip's reaction (``_stance_leg``); the trailing leg's hold in double support
        (``_trailing_hold``); the legs' commands assembled by role."""
        state = ControllerState(gait=gait.GaitState(**gait_state), q_des=q_des, liftoff_xf=liftoff_xf,
                                heading=heading, step=held_step)
        f = self._measure(obs, state)
        if any(self._speed.values()):  # the regulation's reference, this tick (``speed.py``)
            f = replace(f, speed_ref=sp.reference(speed_ref, f.speed_cmd, self.p.speed, self.dt))
        if self._speed["lag"] or self._speed["lead"] or self._speed["integral"]:  # the low-passed forward speed
            f = replace(f, speed_avg=sp.filtered_speed(speed_avg, sp.forward_speed(f.com_vel, f.cy, f.sy),
                                                       self.p.speed, self.dt))
        if self._speed["lead"]:  # the reference no further ahead of the body than the lead
            f = replace(f, speed_ref=sp.led_reference(f.speed_ref, f.speed_avg, self.p.speed))
        if self._speed["integral"]:  # the PI loop's offset, once the reference has reached the command
            f = replace(f, speed_int=sp.integral(speed_int, f.speed_ref, f.speed_cmd, f.speed_avg, self.p.speed, self.dt))
        if any(self._speed.values()):  # what the schedules read, once for the tick
            f = replace(f, speed_sched=sp.schedule_reference(f.speed_ref, f.speed_int, self.p.speed))
        g_state, swing_s, held_step = self._phase(f, state, swing_s_residual, held_step, step)
        if self._step_feedback:  # the forward target's step-to-step correction, decided at lift-off
            speed_err_slow, step_offset = self._step_feedback_update(f, g_state, speed_err_slow, step_offset)
        f = self._with_kinematics(f, state, g_state)
        stance, swing_side, single = g_state.stance, g_state.swing, g_state.swinging()
        q_p, pend = self._pendulum(f, stance, single)
        # Swing leg command first: its hip reaction on the torso is cancelled by the stance hip.
        swing_cmd, xf_target, q_des_swing, xf_now, xf_traj, xf_model = self._swing(
            f, state, g_state, q_p, swing_s, foot_residual, held_step if step is not None else None,
            step_offset if self._step_feedback else None)
        stance_cmd, hip_tau = self._stance_leg(f, state, g_state, pend, swing_cmd, stance_qd_residual, stance_ankle)
        hold = self._trailing_hold(f, state, swing_side)
        other = {k: torch.where(single[:, None], swing_cmd[k], hold[k]) for k in hold}
        cmd = {k: _assemble(stance_cmd[k], other[k], stance) for k in stance_cmd}

        # Integrated targets: swing leg from Eq. 26; the other leg follows its measurement.
        q_st = _leg(f.q[..., None], stance)[..., 0]
        q_des = _assemble(q_st, torch.where(single[:, None], q_des_swing, hold["q"]), stance)
        q_des = torch.where(g_state.touchdown[:, None], f.q, q_des)  # freeze the landing pose for DS
        new_state = dict(gait={name: getattr(g_state, name) for name in _GAIT_FIELDS}, q_des=q_des,
                         liftoff_xf=torch.where(g_state.liftoff[:, None], xf_now, state.liftoff_xf),
                         heading=state.heading, step=held_step,
                         speed_ref=speed_ref if f.speed_ref is None else f.speed_ref,
                         speed_avg=speed_avg if f.speed_avg is None else f.speed_avg,
                         speed_int=speed_int if f.speed_int is None else f.speed_int,
                         speed_err_slow=speed_err_slow, step_offset=step_offset)
        f32 = torch.float32
        action = {
            "q_target": cmd["q"].clamp(self.q_low, self.q_high).to(f32),
            "qd_target": cmd["qd"].clamp(-20, 20).to(f32),
            "tau_ff": cmd["tau"].clamp(-self.tau_limit, self.tau_limit).to(f32),
            "kp": cmd["kp"].to(f32), "kd": cmd["kd"].to(f32),
        }
        raw = {"stance_pendulum_torque": pend.torque, "stance_hip_torque": hip_tau, "foot_target": xf_target,
               "swing_foot": xf_now, "swing_foot_traj": xf_traj, "swing_foot_model": xf_model,
               "grf": pend.grf, "clip_iterations": pend.iterations, "left_cone": pend.left_cone,
               "torso_angle_P": pm.torso_angle(q_p),
               "phase": g_state.phase, "toe_off": g_state.toe_off(self.p.gait), "stance": stance,
               "touchdown": g_state.touchdown, "liftoff": g_state.liftoff,
               "swing_s": swing_s}
        return action, new_state, raw

    # ---- the tick's steps -------------------------------------------------------------------------
    def _measure(self, obs, state) -> "_Frame":
        """The tick's measurements and the heading frame of Eq. 17 (``_Frame``, no kinematics yet)."""
        get = lambda k: obs[k].to(self.dtype)  # noqa: E731
        R = quat_to_mat(get("torso_quat"))
        v_torso = get("torso_linvel")
        yaw = torch.atan2(R[:, 1, 0], R[:, 0, 0])
        frame_yaw = state.heading if self.p.heading_hold else yaw
        return _Frame(pos=get("torso_pos"), R=R, w_world=(R @ get("torso_angvel")[..., None])[..., 0],
                      v_torso=v_torso, q=get("joint_pos"), qd=get("joint_vel"), contact=obs["contact"] > 0.5,
                      com_vel=get("com_vel") + v_torso, speed_cmd=get("target_speed")[:, 0], yaw=yaw,
                      cy=torch.cos(frame_yaw), sy=torch.sin(frame_yaw),
                      contact_force=get("contact_force") if "contact_force" in obs else None,
                      sole_grf=get("sole_grf").unflatten(-1, (2, 3)) if "sole_grf" in obs else None)

    def _phase(self, f: "_Frame", state, swing_s_residual, held_step, step):
        """Sec. 5.1: the swing duration of each env and the gait phases advanced one tick;
        returns the new GaitState, the swing duration (s, (B,)) and the held step decision."""
        p = self.p
        swing_s = p.gait.swing_s
        if self._lateral_speedup:  # per env; skipped where all are off
            # Quicker swings while the COM moves sideways towards the swing leg faster than in
            # normal walking (after a lateral push): the foot lands before the body outruns it.
            v_lat = -f.sy * f.com_vel[:, 0] + f.cy * f.com_vel[:, 1]
            toward_swing = torch.where(state.gait.swing == gait.LEFT, v_lat, -v_lat)
            swing_s = swing_s - p.lateral_swing_speedup_s_per_mps * (toward_swing - p.lateral_swing_speed_mps).clamp(min=0)
        if self._speed["cadence"]:
            swing_s = swing_s - sp.swing_shortening(f.speed_sched, p.speed)
        if swing_s_residual is not None:
            swing_s = swing_s + swing_s_residual
        base_swing_s = swing_s
        if step is not None:  # the held decision's duration (the new one is latched below)
            swing_s = swing_s + held_step[:, 1]
        gait_params = replace(p.gait, swing_s=swing_s.clamp(min=MIN_SWING_S))
        speed = (f.v_torso if p.ds_torso_speed else f.com_vel)[:, :2].norm(dim=-1)  # sets the double support
        g_state = gait.advance(state.gait, gait_params, f.contact, speed, self.dt)
        if step is not None:  # a new decision at lift-off, held to touchdown
            held_step = torch.where(g_state.liftoff[:, None], step, held_step)
            swing_s = base_swing_s + held_step[:, 1]
        return g_state, swing_s.clamp(min=MIN_SWING_S), held_step

    def _with_kinematics(self, f: "_Frame", state, g_state) -> "_Frame":
        """``f`` with the kinematics at the measured pose and at the swing model's pose (stance
        leg measured, swing leg at its integrated target, where Eq. 26's Jacobians are
        evaluated), from one call, and the COM."""
        swing_side, stance = g_state.swing, g_state.stance
        q_prev = torch.where(g_state.liftoff[:, None], _leg(f.q[..., None], swing_side)[..., 0],
                             _leg(state.q_des[..., None], swing_side)[..., 0])
        q_model = _assemble(_leg(f.q[..., None], stance)[..., 0], q_prev, stance)
        kin, kin_des = self._kinematics(f.q, q_model)
        com = f.pos + (f.R @ kin.com[..., None])[..., 0]
        axes_w = (f.R[:, None] @ kin.joint_axis[..., None])[..., 0]  # (B, 12, 3) world joint axes
        return replace(f, kin=kin, kin_des=kin_des, q_prev=q_prev, com=com, axes_w=axes_w)

    def _pendulum(self, f: "_Frame", stance, single):
        """Eqs. 1-14 on the stance pendulum: its state from the measured leg and torso
        directions, and its torques (``stance.StanceOutput``); returns (q_p, output). With
        ``cone_on_measured_force``, Eq. 11 reads the stance foot's measured force in single
        support (``single`` (B,) bool) and the model's in double support."""
        p = self.p
        R, kin, w_world = f.R, f.kin, f.w_world
        ankle_t = _leg(kin.joint_pos, stance)[:, ANKLE_Y]
        hip_t = _leg(kin.joint_pos, stance)[:, HIP_Z]
        leg_vec = (R @ (hip_t - ankle_t)[..., None])[..., 0]
        leg_len = leg_vec.norm(dim=-1, keepdim=True)
        hip_vel = f.v_torso + torch.linalg.cross(w_world, (R @ hip_t[..., None])[..., 0])
        leg_dir = leg_vec / leg_len
        leg_dir_rate = (hip_vel - (hip_vel * leg_dir).sum(-1, keepdim=True) * leg_dir) / leg_len
        torso_z = R[:, :, 2]
        q_p, qd_p = pm.pendulum_state(leg_dir, leg_dir_rate, torso_z, torch.linalg.cross(w_world, torso_z))
        measured_grf = None
        if p.cone_on_measured_force:
            measured_grf = f.sole_grf[torch.arange(self.batch), stance]
            measured_grf = torch.where(single[:, None], measured_grf, torch.full_like(measured_grf, float("nan")))
        tilt_ref = None
        if self._lean:
            forward_speed = f.cy * f.com_vel[:, 0] + f.sy * f.com_vel[:, 1]
            lean = (p.torso_lean_rad + p.torso_lean_per_mps * f.speed_cmd
                    + p.torso_lean_per_speed_error * (f.speed_cmd - forward_speed))
            if self._speed["lean"]:
                lean = lean + sp.torso_lean(f.speed_sched, p.speed)
            lean = lean.clamp(-MAX_TORSO_LEAN_RAD, MAX_TORSO_LEAN_RAD)
            tilt_ref = torch.sin(lean)[:, None] * torch.stack([f.cy, f.sy], -1)
        if self.compiled:
            pend = st._stance_torques(q_p, qd_p, self.pendulum, self.torso_gains, mu=p.friction_mu, clip=p.clip,
                                      decay=p.decay, max_iters=st.MAX_DECAY_ITERS, traced=True,
                                      measured_grf=measured_grf, tilt_ref=tilt_ref)
        else:
            pend = st.stance_torques(q_p, qd_p, self.pendulum, self.torso_gains, mu=p.friction_mu, clip=p.clip,
                                     decay=p.decay, measured_grf=measured_grf, tilt_ref=tilt_ref)
        return q_p, pend

    def _stance_leg(self, f: "_Frame", state, g_state, pend, swing_cmd, stance_qd_residual, stance_ankle):
        """The stance leg's command (dict of (B, 6) q, qd, tau, kp, kd) and its hip torques
        (B, 3): the pendulum's torso torque (less the swing hip's reaction and plus the
        offset-gravity moment, where switched on) mapped to the hip joints, the hip yaw, the
        soft knee, the level-keeping ankle, and the residual's stance terms."""
        p, B, dtype = self.p, self.batch, self.dtype
        R, kin, q, qd, axes_w = f.R, f.kin, f.q, f.qd, f.axes_w
        stance, swing_side, single = g_state.stance, g_state.swing, g_state.swinging()
        swing_tau_est = (swing_cmd["kp"] * (swing_cmd["q"] - _leg(q[..., None], swing_side)[..., 0])
                         + swing_cmd["kd"] * (swing_cmd["qd"] - _leg(qd[..., None], swing_side)[..., 0])
                         + swing_cmd["tau"])
        swing_axes = _leg(axes_w, swing_side)[:, :3]  # hip z, y, x
        reaction = -(swing_tau_est[:, :3, None] * swing_axes).sum(1)  # torque on torso from swing hip
        use_reaction = (single & torch.tensor(p.swing_reaction_compensation))[:, None]
        torso_torque = pend.torso_torque_world - torch.where(use_reaction, reaction, torch.zeros_like(reaction))
        if p.offset_gravity_compensation:
            torso_torque = torso_torque + self._offset_gravity_torque(kin, R, f.pos, f.com, stance, R[:, :, 2])
        stance_axes = _leg(axes_w, stance)[:, :3]  # (B, 3 joints, 3)
        hip_tau = -torch.linalg.solve(stance_axes.transpose(1, 2), torso_torque)

        q_st = _leg(q[..., None], stance)[..., 0]
        zeros6 = torch.zeros(B, 6, dtype=dtype)
        st_q, st_qd, st_tau = q_st.clone(), zeros6.clone(), zeros6.clone()
        st_kp, st_kd = zeros6.clone(), zeros6.clone()
        st_tau[:, HIP_Y], st_tau[:, HIP_X] = hip_tau[:, 1], hip_tau[:, 2]
        st_kd[:, HIP_Y] = st_kd[:, HIP_X] = p.stance_hip_kd
        if self._speed["hip_y"]:
            st_kd[:, HIP_Y] = sp.stance_hip_y_kd(p.stance_hip_kd, f.speed_sched, p.speed)
        if stance_qd_residual is not None:  # velocity targets through the joints' damping (Residual)
            st_qd[:, [HIP_Y, HIP_X, KNEE]] = stance_qd_residual
        if p.heading_hold:
            # Stance hip yaw: a PD whose target turns the torso (the stance foot held by friction)
            # to the walking heading: foot yaw = torso yaw + a_z q_z, a_z the hip-z axis' vertical
            # part. The torque is applied at the control rate and clipped to what the sole's
            # friction can resist about the vertical (a torsional friction cone, alongside
            # Eq. 11's): past it the stance foot spins (a loaded foot slips at 60-80 N m, 900 N).
            yaw_err = torch.remainder(f.yaw - state.heading + torch.pi, 2 * torch.pi) - torch.pi
            a_z = _leg(kin.joint_axis, stance)[:, HIP_Z, 2]
            hip_z_err = (yaw_err / a_z).clamp(-p.max_yaw_step_rad, p.max_yaw_step_rad)
            qd_st = _leg(qd[..., None], stance)[..., 0]
            yaw_tau = p.hip_yaw_kp * hip_z_err - p.hip_yaw_kd * qd_st[:, HIP_Z] + hip_tau[:, 0]
            normal = f.contact_force.gather(1, stance[:, None])[:, 0]
            yaw_limit = p.yaw_torque_per_newton * normal
            st_tau[:, HIP_Z] = yaw_tau.clamp(-yaw_limit, yaw_limit)
        else:  # the paper's locked hip-z
            st_q[:, HIP_Z], st_kp[:, HIP_Z], st_kd[:, HIP_Z] = 0.0, p.hip_yaw_kp, p.hip_yaw_kd
            st_tau[:, HIP_Z] = hip_tau[:, 0]
        st_q[:, KNEE], st_kp[:, KNEE], st_kd[:, KNEE] = p.stance_knee_rad, p.stance_knee_kp, p.stance_knee_kd
        st_tau[:, KNEE] = p.stance_knee_support * self._knee_support_torque(kin, R, stance, single)
        level = self._ankle_level_torque(kin, R, stance, axes_w)
        st_tau[:, ANKLE_Y:] = p.ankle_level_kp[:, None] * level
        st_kd[:, ANKLE_Y:] = p.ankle_level_kd[:, None]
        if stance_ankle is not None:
            st_tau[:, ANKLE_Y] = st_tau[:, ANKLE_Y] + stance_ankle
        if self._speed["force"] or self._speed["lag"]:  # the virtual force at the hip, by the knee and ankle
            st_tau = st_tau + sp.stance_force_torques(kin, R, stance, single, f.speed_ref, f.com_vel, f.cy, f.sy,
                                                      p.speed, f.speed_avg if self._speed["lag"] else None,
                                                      f.speed_int)[0]
        return {"q": st_q, "qd": st_qd, "tau": st_tau, "kp": st_kp, "kd": st_kd}, hip_tau

    def _trailing_hold(self, f: "_Frame", state, side):
        """Double support: the trailing leg ``side`` holds where it landed (its integrated
        target), the ankle keeping the foot level."""
        p, B = self.p, self.batch
        zeros6 = torch.zeros(B, 6, dtype=self.dtype)
        hold = {"q": _leg(state.q_des[..., None], side)[..., 0], "qd": zeros6, "tau": zeros6.clone(),
                "kp": p.trailing_kp[:, None].expand(B, 6).clone(), "kd": p.trailing_kd[:, None].expand(B, 6).clone()}
        hold["tau"][:, ANKLE_Y:] = p.ankle_level_kp[:, None] * self._ankle_level_torque(f.kin, f.R, side, f.axes_w)
        hold["kp"][:, ANKLE_Y:] = 0.0
        return hold

    # ---- pieces ---------------------------------------------------------------------------------
    def _offset_gravity_torque(self, kin, R, pos, com, stance, torso_z):
        """(B, 3) world torque the stance hip must add on the upper body: the moment of gravity
        about the hip due to the upper body's COM lying off the pendulum's axis (the swing leg
        and the hip offset put it ~0.1 m to the side), which the double pendulum does not see."""
        hip_idx = stance * 6 + HIP_Z
        m_leg = kin.subtree_mass.gather(1, hip_idx[:, None])[:, 0]
        c_leg = pos + (R @ kin.subtree_com[torch.arange(self.batch), hip_idx][..., None])[..., 0]
        hip = pos + (R @ kin.joint_pos[torch.arange(self.batch), hip_idx][..., None])[..., 0]
        total = self.kin.total_mass
        m_up = total - m_leg
        c_up = (total[:, None] * com - m_leg[:, None] * c_leg) / m_up[:, None]
        c_model = hip + self.pendulum.upper_com[:, None] * torso_z
        weight = torch.zeros_like(c_up)
        weight[:, 2] = -GRAVITY * m_up
        return -torch.linalg.cross(c_up - c_model, weight)


    def _knee_support_torque(self, kin, R, stance, single):
        """(B,) stance knee torque that carries the body's weight at the sole (Jacobian transpose:
        tau = -J_knee^T F for the ground's upward force F on the sole; the whole weight in
        single support, half in double support). Without it a soft stance knee folds under
        the load (measured: 55 deg of flexion and 12 cm of sinking within two steps)."""
        share = torch.where(single, 1.0, 0.5).to(self.dtype)
        up = torch.zeros(self.batch, 3, dtype=self.dtype)
        up[:, 2] = GRAVITY * self.kin.total_mass * share
        force_torso = (R.transpose(1, 2) @ up[..., None])[..., 0]
        lin = kin.foot_jacobian[torch.arange(self.batch), stance][:, :3, KNEE]  # (B, 3) d sole / d q_knee
        return -(lin * force_torso).sum(-1)

    def _ankle_level_torque(self, kin, R, side, axes_w):
        """(B, 2) ankle (y, x) torque directions that rotate the foot's sole normal back to vertical."""
        foot_R = R @ kin.foot_rot.gather(1, side[:, None, None, None].expand(-1, 1, 3, 3))[:, 0]
        normal = foot_R[:, :, 2]
        up = torch.zeros_like(normal)
        up[:, 2] = 1.0
        err = torch.linalg.cross(normal, up)
        ankle_axes = _leg(axes_w, side)[:, ANKLE_Y:]
        return (ankle_axes * err[:, None, :]).sum(-1)

    def _kinematics(self, q, q_model):
        """Kinematics outputs at ``q`` and at ``q_model`` (both (B, 12)), from one batched call."""
        both = self._kin_pair(torch.cat([q, q_model]))
        B = self.batch
        halves = [{f.name: getattr(both, f.name)[k * B:(k + 1) * B] for f in fields(both)} for k in (0, 1)]
        return type(both)(**halves[0]), type(both)(**halves[1])

    def _step_feedback_update(self, f: "_Frame", g_state, err_slow, offset):
        """``CoreParams.step_feedback_s``: the slow speed error after this tick, and the forward
        offset (m), set at this tick's lift-off and held otherwise."""
        p = self.p
        ref = f.speed_ref if f.speed_ref is not None else f.speed_cmd
        err = sp.forward_speed(f.com_vel, f.cy, f.sy) - ref
        if err_slow is None:
            err_slow, offset = torch.zeros_like(err), torch.zeros_like(err)
        new = (p.step_feedback_s * (err - err_slow)).clamp(-MAX_STEP_FEEDBACK_M, MAX_STEP_FEEDBACK_M)
        offset = torch.where(g_state.liftoff, new, offset)
        err_slow = err_slow + self.dt / (p.step_feedback_filter_s + self.dt) * (err - err_slow)
        return err_slow, offset

    def _swing(self, f: "_Frame", state, g_state, q_p, swing_s, foot_residual=None, step=None, step_offset=None):
        """Swing-leg command: Eq. 17 target (plus the foot residual, heading frame, and the held
        step decision's angle and clearance timing, ``Residual.step``), a clearance trajectory
        in X_f, Eq. 26 velocities."""
        p, dt = self.p, self.dt
        kin, kin_des, q_prev, R, w_world = f.kin, f.kin_des, f.q_prev, f.R, f.w_world
        com, com_vel, qd, cy, sy, speed_cmd = f.com, f.com_vel, f.qd, f.cy, f.sy, f.speed_cmd
        B, dtype = self.batch, self.dtype
        side = g_state.swing
        xf_now = sw.foot_position_rel_com(kin, R, com[:, 2], side)
        # Eq. 17 in the heading frame.
        v_head = torch.stack([cy * com_vel[:, 0] + sy * com_vel[:, 1], -sy * com_vel[:, 0] + cy * com_vel[:, 1]], -1)
        com_height = com[:, 2]
        energy = fp.desired_energies(speed_cmd, p.midstance_speed_ratio, p.lateral_energy)
        place = fp.foot_placement(v_head, com_height, pm.torso_angle(q_p), energy, self.hip_lateral,
                                  side == gait.LEFT,  # Eq. 16 behind the COM, bounded (0: that env clamped)
                                  max_rear_m=p.max_rear_placement_m if self._rear_placement else None)
        if self._placement_cap:  # the correction's bound on the forward target (0: that env unbounded)
            cap, lo, hi = p.max_forward_placement_m, p.placement_bound_fade_from_mps, p.placement_bound_fade_to_mps
            bounded = torch.where(cap > 0, torch.minimum(place[:, 0], cap), place[:, 0])
            # The fade: 0 at commands up to lo (the bound), 1 from hi on (Eq. 17 unbounded).
            fade = torch.where(lo > 0, ((speed_cmd - lo) / (hi - lo).clamp_min(1e-6)).clamp(0.0, 1.0),
                               torch.zeros_like(speed_cmd))
            place = torch.stack([bounded + fade * (place[:, 0] - bounded), place[:, 1]], -1)
        if p.no_crossing:
            stance_rel = sw.foot_position_rel_com(kin, R, com[:, 2], g_state.stance)
            stance_lateral = -sy * stance_rel[:, 0] + cy * stance_rel[:, 1]
            sign = torch.where(side == gait.LEFT, 1.0, -1.0).to(dtype)
            lateral = sign * torch.maximum(sign * place[:, 1], sign * stance_lateral + p.min_foot_separation_m)
            place = torch.stack([place[:, 0], lateral], -1)
        depth = -p.touchdown_depth_m
        if step_offset is not None:  # the step-to-step correction, ahead of the clamped target
            place = torch.stack([place[:, 0] + step_offset, place[:, 1]], -1)
        if foot_residual is not None:
            place = place + foot_residual[:, :2]
            depth = depth + foot_residual[:, 2]
        if step is not None:  # the step angle, as a forward offset of the foot at the leg's length
            place = torch.stack([place[:, 0] + self.leg_length * torch.sin(step[:, 0]), place[:, 1]], -1)
        target_xy = torch.stack([cy * place[:, 0] - sy * place[:, 1], sy * place[:, 0] + cy * place[:, 1]], -1)
        target = torch.cat([target_xy, depth[:, None]], -1)

        start = torch.where(g_state.liftoff[:, None], xf_now, state.liftoff_xf)
        s = (g_state.t_phase / swing_s).clamp(0.0, 1.0)
        blend, dblend = _min_jerk(s)
        traj = start + (target - start) * blend[:, None]
        vel = (target - start) * (dblend / swing_s)[:, None]
        # Clearance: a sine arch, peaking at half the swing.
        lift = torch.sin(torch.pi * s)
        lift_rate = p.clearance_m * torch.pi / swing_s * torch.cos(torch.pi * s)
        lift_acc = p.clearance_m * (torch.pi / swing_s) ** 2 * lift
        if step is not None:  # a step decision moves the peak: the arch of a warped time u(s), u = 1/2 at the peak
            peak = (0.5 + step[:, 2]).clamp(0.2, 0.8)
            first = s <= peak
            u = torch.where(first, 0.5 * s / peak, 0.5 + 0.5 * (s - peak) / (1 - peak))
            du = torch.where(first, 0.5 / peak, 0.5 / (1 - peak))  # du/ds
            shifted = step[:, 2] != 0  # elsewhere the core's own arithmetic, bitwise
            lift_u = torch.sin(torch.pi * u)
            lift_rate = torch.where(shifted, p.clearance_m * torch.pi * du / swing_s * torch.cos(torch.pi * u),
                                    lift_rate)
            lift_acc = torch.where(shifted, p.clearance_m * (torch.pi * du / swing_s) ** 2 * lift_u, lift_acc)
            lift = torch.where(shifted, lift_u, lift)
        traj = traj.clone()
        traj[:, 2] = traj[:, 2] + p.clearance_m * lift
        vel[:, 2] = vel[:, 2] + lift_rate * (s < 1)
        acc = (target - start) * (_min_jerk_acc(s) / swing_s**2)[:, None] * (s < 1)[:, None]
        acc[:, 2] = acc[:, 2] - lift_acc * (s < 1)
        if self._retraction:  # the end velocity's quintic Hermite term h(s) = -3s^5 + 7s^4 - 4s^3
            # (h = h' = h'' = 0 at s = 0; h = h'' = 0, h' = 1 at s = 1); per env, 0 adds nothing
            v_end = -p.swing_retraction[:, None] * com_vel[:, :2]
            h = s**3 * (-3 * s**2 + 7 * s - 4)
            dh = s**2 * (-15 * s**2 + 28 * s - 12)
            ddh = s * (-60 * s**2 + 84 * s - 24)
            traj[:, :2] = traj[:, :2] + v_end * (swing_s * h)[:, None]
            vel[:, :2] = vel[:, :2] + v_end * (dh * (s < 1))[:, None]
            acc[:, :2] = acc[:, :2] + v_end * (ddh / swing_s * (s < 1))[:, None]
        # Past the nominal swing the foot keeps descending until it touches down.
        overdue = (g_state.t_phase - swing_s).clamp(min=0.0)
        traj[:, 2] = traj[:, 2] - p.descent_speed_mps * overdue
        vel[:, 2] = torch.where(overdue > 0, -p.descent_speed_mps, vel[:, 2])
        # Closed-loop IK on the integrated targets (no wind-up): the feedback and Eq. 26's
        # Jacobians are evaluated at the commanded swing pose, the stance leg as measured.
        com_des = com + (R @ (kin_des.com - kin.com)[..., None])[..., 0]
        xf_model = sw.foot_position_rel_com(kin_des, R, com_des[:, 2], side)
        foot_vel = vel + p.foot_feedback_per_s[:, None] * (traj - xf_model)

        # Foot orientation: level, toes along the walking heading.
        foot_R = R @ kin_des.foot_rot.gather(1, side[:, None, None, None].expand(-1, 1, 3, 3))[:, 0]
        heading = torch.zeros(B, 3, 3, dtype=dtype)
        heading[:, 0, 0], heading[:, 0, 1], heading[:, 1, 0], heading[:, 1, 1] = cy, -sy, sy, cy
        heading[:, 2, 2] = 1.0
        orient_err = 0.5 * torch.linalg.cross(foot_R, heading, dim=1).sum(-1)
        R_dot = _skew(w_world) @ R
        com_z_rate = com_vel[:, 2]
        qd_sw = sw.swing_joint_velocities(kin_des, R, R_dot, qd, side, foot_vel, com_z_rate,
                                          p.foot_orientation_per_s[:, None] * orient_err, damping=p.ik_damping)
        qd_sw = qd_sw.clamp(-p.max_joint_speed[:, None], p.max_joint_speed[:, None])
        q_des = q_prev + qd_sw * dt
        lo, hi = _leg(self.q_low[None, :, None].expand(B, 12, 1), side)[..., 0], _leg(
            self.q_high[None, :, None].expand(B, 12, 1), side)[..., 0]
        q_des = torch.maximum(torch.minimum(q_des, hi), lo)

        gravity_torso = (R.transpose(1, 2) @ torch.tensor([0.0, 0.0, -GRAVITY], dtype=dtype)[:, None])[..., 0]
        tau_g = _leg(kin.gravity_torques(gravity_torso)[..., None], side)[..., 0]
        kp = p.swing_kp[:, None].expand(B, 6).clone()
        kd = p.swing_kd[:, None].expand(B, 6).clone()
        kp[:, ANKLE_Y:], kd[:, ANKLE_Y:] = p.swing_ankle_kp[:, None], p.swing_ankle_kd[:, None]
        # Inverse-dynamics feedforward: the leg's inertia times the trajectory's joint
        # accelerations (Eq. 26's map applied to the foot acceleration; velocity-product terms
        # neglected). PD alone lags a 17.5 kg leg by 0.1-0.2 m at touchdown.
        zero3 = torch.zeros(B, 3, dtype=dtype)
        qdd = sw.swing_joint_velocities(kin_des, R, torch.zeros_like(R), torch.zeros_like(qd), side, acc,
                                        zero3[:, 0], zero3, damping=p.ik_damping)
        inertia = self.kin.leg_mass_matrix(kin_des, side) + ARMATURE_KG_M2 * torch.eye(6, dtype=dtype)
        tau_inertia = (inertia @ qdd[..., None])[..., 0].clamp(-self.tau_limit[:6], self.tau_limit[:6])
        tau = tau_g + p.swing_inertia_ff[:, None] * tau_inertia
        reflex = g_state.reflex_t > 0
        kp[:, KNEE] = torch.where(reflex, torch.zeros_like(kp[:, KNEE]), kp[:, KNEE])
        if p.reflex_knee_free:  # the knee's target controller off altogether
            kd[:, KNEE] = torch.where(reflex, torch.zeros_like(kd[:, KNEE]), kd[:, KNEE])
        tau[:, KNEE] = torch.where(reflex, tau[:, KNEE] + p.reflex_knee_nm, tau[:, KNEE])
        cmd = {"q": q_des, "qd": qd_sw, "tau": tau, "kp": kp, "kd": kd}
        return cmd, target, q_des, xf_now, traj, xf_model

