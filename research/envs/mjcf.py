"""MJCF of the exo-biped at any stature: bodies, joints, actuators, sensors, ground.

Kinematic tree (model frame: +x forward, +y left, +z up), one joint per body so that
pytorch-kinematics can read it (light intermediate bodies carry the extra hip and ankle axes)::

    torso (free joint in simulation; the root of the kinematic chain)
    ├── backpack                                       (welded, Table 1)
    └── {left,right}_hip_z_link   hip_z   internal(+)/external rotation
        └── {side}_hip_y_link     hip_y   flexion(+)/extension
            └── {side}_thigh      hip_x   abduction(+)/adduction
                ├── {side}_exo_thigh                      (welded)
                └── {side}_shank  knee    flexion(+)
                    ├── {side}_exo_shank                  (welded)
                    └── {side}_ankle_y_link  ankle_y  dorsiflexion(+)/plantarflexion
                        └── {side}_foot      ankle_x  inversion(+)/eversion

Axes are mirrored between the legs so that equal angles give mirrored poses. The hip order
(z, then y, then x from the torso) makes the stance chain read from the ground
ankle_x, ankle_y, [knee], hip_x, hip_y, hip_z: the torso tilt of Eq. 3,
k' = R_ankle_x R_ankle_y R_hip_x R_hip_y k, with hip_z locked and the knee straight.

Joint ranges are the full human range of motion: the American Academy of Orthopaedic
Surgeons' norms (Greene & Heckman, The Clinical Measurement of Joint Motion, AAOS 1994).
The paper cites Zoss et al. (2005) for the same purpose.

Actuation: a PD loop with commanded gains, evaluated by MuJoCo at every physics step
(500 Hz) beneath a 50 Hz controller::

    tau = kp (q* - q) + kd (qd* - qd) + tau_ff

Each joint has three actuators whose forces add: ``{joint}_stiffness`` (affine gain
``q``, control ``-kp``), ``{joint}_damping`` (affine gain ``qd``, control ``-kd``) and
``{joint}_drive`` (a motor, control ``kp q* + kd qd* + tau_ff``). A controller therefore sets
targets, feedforward torques *and* gains per joint and per step: kp = kd = 0 makes a joint
purely torque-controlled (the paper's stance hips), large gains make it a stiff position
servo. The joint's ``actuatorfrcrange`` clamps the sum to the torque limit.
``mjcf.actuator_controls`` maps (q*, qd*, tau_ff, kp, kd) to the 36 controls.

Timestep and integrator: 2 ms with ``implicitfast``. 2 ms resolves MuJoCo's default contact
time constant (20 ms needs at least 2 steps; we get 10) and divides the 20 ms control period
into 10 substeps; ``implicitfast`` integrates the velocity actuators and joint damping
implicitly, which keeps the stiff PD loops stable without a smaller step.
"""

from __future__ import annotations

from dataclasses import dataclass
from math import radians

import mujoco
import numpy as np
import torch

from research.envs.body import BodySpec, body_spec, check_payload

TIMESTEP_S = 0.002
"""Physics timestep (s)."""
GRAVITY_M_S2 = 9.81
"""Gravitational acceleration (m/s^2), world -z: the model's and every controller model's."""
LIGHT_LINK_MASS_KG = 1e-3
"""Mass of the massless-in-spirit bodies that carry a second or third joint axis (kg)."""
LIGHT_LINK_INERTIA = 1e-6
"""Their principal inertia (kg m^2)."""
ARMATURE_KG_M2 = 0.05
"""Reflected rotor inertia of each exoskeleton drive (kg m^2); a geared motor of 1e-5 kg m^2
at 70:1 gives 0.05. It also keeps the light distal joints (the feet) well conditioned."""
JOINT_DAMPING_NMS = 1.0
"""Passive joint damping (N m s/rad)."""
SOLE_FRICTION = (1.0, 0.02, 0.0001)
"""Sliding, torsional, rolling friction at the soles; torsional friction (condim 4) keeps the
heavy swinging legs from spinning the stance foot about the vertical."""
SOLE_PAD_THICKNESS_M = 0.01
"""Height of the touch-sensor volume around each sole (m)."""


@dataclass(frozen=True)
class JointSpec:
    """One hinge: name suffix, axis (left leg, model frame), range (rad), torque limit (N m), PD gains."""

    name: str
    axis_left: tuple[float, float, float]
    range_rad: tuple[float, float]
    torque_limit_nm: float
    kp: float
    """Default position stiffness (N m/rad)."""
    kd: float
    """Default velocity damping (N m s/rad)."""


# Ranges: AAOS norms (deg): hip flexion 120 / extension 30, abduction 45 / adduction 30,
# internal 45 / external 45 rotation; knee flexion 135 from full extension; ankle
# dorsiflexion 20 / plantarflexion 50; inversion 35 / eversion 15.
# Torque limits: above human peak torques in gait (about 1.5-2 N m/kg at hip and knee and
# 1.6 N m/kg at the ankle for a 78 kg person), as a powered exoskeleton's drives plus the
# wearer's muscles could deliver.
JOINTS = (
    JointSpec("hip_z", (0.0, 0.0, -1.0), (radians(-45), radians(45)), 200.0, 600.0, 30.0),
    JointSpec("hip_y", (0.0, -1.0, 0.0), (radians(-30), radians(120)), 200.0, 1000.0, 50.0),
    JointSpec("hip_x", (1.0, 0.0, 0.0), (radians(-30), radians(45)), 200.0, 1000.0, 50.0),
    JointSpec("knee", (0.0, 1.0, 0.0), (radians(0), radians(135)), 200.0, 1000.0, 50.0),
    JointSpec("ankle_y", (0.0, -1.0, 0.0), (radians(-50), radians(20)), 150.0, 2000.0, 40.0),
    JointSpec("ankle_x", (-1.0, 0.0, 0.0), (radians(-15), radians(35)), 150.0, 2000.0, 40.0),
)
SIDES = ("left", "right")
JOINT_NAMES = tuple(f"{side}_{j.name}" for side in SIDES for j in JOINTS)
"""The 12 actuated joints in qpos order: left leg hip_z..ankle_x, then the right leg."""


def _axis(joint: JointSpec, side: str) -> tuple[float, float, float]:
    """Mirror the left-leg axis for the right leg: axes along x and z flip, those along y do not."""
    if side == "left":
        return joint.axis_left
    x, y, z = joint.axis_left
    return (-x, y, -z)


def _v(v) -> str:
    return " ".join(f"{float(c):.17g}" for c in v)


def _box(name, seg_size, pos, mass, rgba, contype, conaffinity, extra=""):
    half = tuple(0.5 * s for s in seg_size)
    return (
        f'<geom name="{name}" type="box" size="{_v(half)}" pos="{_v(pos)}" mass="{mass:.17g}" '
        f'rgba="{rgba}" contype="{contype}" conaffinity="{conaffinity}" {extra}/>'
    )


SKIN = "0.87 0.72 0.62 1"
EXO = "0.35 0.38 0.42 1"
PACK = "0.15 0.2 0.3 1"
# Collision bits: 1 ground, 2 left leg, 4 right leg, 8 torso. Legs touch the ground and the
# other leg; the torso touches only the ground (it meets the thighs at the hips by design).
# The exoskeleton boxes touch the other leg but not the ground: at full segment length and
# 5 cm in front of the shank, the exo shank box reaches down to the ankle and its front
# edge would dig into the ground whenever the shank leans forward in stance, where a real
# exoskeleton's shank link ends above the ankle joint.
_LEG_BITS = {"left": (2, 1 | 4), "right": (4, 1 | 2)}
_EXO_BITS = {"left": (2, 4), "right": (4, 2)}


def _leg(spec: BodySpec, side: str) -> str:
    s = spec.segments
    sign = 1.0 if side == "left" else -1.0
    hx, hy, hz = spec.hip_offset_m
    thigh_len, shank_len = s["thigh"].size_m[2], s["shank"].size_m[2]
    foot = s["foot"]
    foot_fwd = 0.25 * foot.size_m[0]
    contype, conaff = _LEG_BITS[side]
    exo_type, exo_aff = _EXO_BITS[side]
    light = (
        f'<inertial pos="0 0 0" mass="{LIGHT_LINK_MASS_KG}" '
        f'diaginertia="{_v((LIGHT_LINK_INERTIA,) * 3)}"/>'
    )

    def joint(j: JointSpec) -> str:
        lo, hi = j.range_rad
        return (
            f'<joint name="{side}_{j.name}" type="hinge" axis="{_v(_axis(j, side))}" '
            f'range="{lo:.17g} {hi:.17g}" actuatorfrcrange="{-j.torque_limit_nm} {j.torque_limit_nm}"/>'
        )

    jz, jy, jx, jk, jay, jax = JOINTS
    exo_thigh, exo_shank = s["exo_thigh"], s["exo_shank"]
    sole_z = -foot.size_m[2]
    # 10% wider than the sole so that contacts at its corners fall inside.
    pad = (1.1 * foot.size_m[0], 1.1 * foot.size_m[1], 2 * SOLE_PAD_THICKNESS_M * spec.scale)
    return f"""
    <body name="{side}_hip_z_link" pos="{_v((hx, sign * hy, hz))}">
      {light}{joint(jz)}
      <body name="{side}_hip_y_link">
        {light}{joint(jy)}
        <body name="{side}_thigh">
          {joint(jx)}
          {_box(f"{side}_thigh", s["thigh"].size_m, (0, 0, -thigh_len / 2), s["thigh"].mass_kg, SKIN, contype, conaff)}
          <body name="{side}_exo_thigh" pos="{_v((exo_thigh.offset_m[0], 0, -thigh_len / 2))}">
            {_box(f"{side}_exo_thigh", exo_thigh.size_m, (0, 0, 0), exo_thigh.mass_kg, EXO, exo_type, exo_aff)}
          </body>
          <body name="{side}_shank" pos="0 0 {-thigh_len:.17g}">
            {joint(jk)}
            {_box(f"{side}_shank", s["shank"].size_m, (0, 0, -shank_len / 2), s["shank"].mass_kg, SKIN, contype, conaff)}
            <body name="{side}_exo_shank" pos="{_v((exo_shank.offset_m[0], 0, -shank_len / 2))}">
              {_box(f"{side}_exo_shank", exo_shank.size_m, (0, 0, 0), exo_shank.mass_kg, EXO, exo_type, exo_aff)}
            </body>
            <body name="{side}_ankle_y_link" pos="0 0 {-shank_len:.17g}">
              {light}{joint(jay)}
              <body name="{side}_foot">
                {joint(jax)}
                {_box(f"{side}_foot", foot.size_m, (foot_fwd, 0, sole_z / 2), foot.mass_kg, SKIN, contype, conaff,
                      'condim="4" friction="' + _v(SOLE_FRICTION) + '"')}
                <site name="{side}_sole" pos="{_v((foot_fwd, 0, sole_z))}" size="0.01" rgba="1 0 0 1"/>
                <site name="{side}_sole_pad" type="box" pos="{_v((foot_fwd, 0, sole_z))}"
                      size="{_v(tuple(0.5 * p for p in pad))}" rgba="0 0 0 0"/>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>"""


MAX_KP = 5000.0
"""Largest commandable stiffness (N m/rad)."""
MAX_KD = 500.0
"""Largest commandable damping (N m s/rad)."""
ACTUATORS_PER_JOINT = 3
"""stiffness, damping, drive: joint-major, in JOINT_NAMES order."""


def _actuators() -> str:
    lines = []
    for name in JOINT_NAMES:
        lines.append(f'<general name="{name}_stiffness" joint="{name}" gaintype="affine" gainprm="0 1 0" '
                     f'ctrlrange="{-MAX_KP} 0"/>')
        lines.append(f'<general name="{name}_damping" joint="{name}" gaintype="affine" gainprm="0 0 1" '
                     f'ctrlrange="{-MAX_KD} 0"/>')
        lines.append(f'<motor name="{name}_drive" joint="{name}" ctrllimited="false"/>')
    return "\n    ".join(lines)


def actuator_controls(q_target, qd_target, tau_ff, kp, kd):
    """(..., 36) MuJoCo controls from per-joint targets, feedforward torques and gains (..., 12).

    Works on numpy arrays and torch tensors alike (joint-major: stiffness, damping, drive).
    """
    drive = kp * q_target + kd * qd_target + tau_ff
    parts = (-kp, -kd, drive)
    if isinstance(drive, torch.Tensor):
        return torch.stack(parts, dim=-1).flatten(-2)
    return np.stack(parts, axis=-1).reshape(*drive.shape[:-1], -1)


def default_gains():
    """(kp, kd) tuples of the 12 joints' default gains, in JOINT_NAMES order."""
    specs = [next(j for j in JOINTS if name.endswith(j.name)) for name in JOINT_NAMES]
    return tuple(j.kp for j in specs), tuple(j.kd for j in specs)


def _sensors() -> str:
    touch = "\n    ".join(f'<touch name="{side}_touch" site="{side}_sole_pad"/>' for side in SIDES)
    soles = "\n    ".join(f'<framepos name="{side}_sole_pos" objtype="site" objname="{side}_sole"/>' for side in SIDES)
    # The ground's whole force on each foot (world frame, N): MuJoCo's contact sensor, floor first.
    grf = "\n    ".join(f'<contact name="{side}_grf" geom1="floor" geom2="{side}_foot" data="force" '
                        f'reduce="netforce" num="1"/>' for side in SIDES)
    # Whether any geom of one leg touches one of the other (MuJoCo's contact sensor, the number
    # of such contacts): the legs collide, as a real exoskeleton's do (``_LEG_BITS``).
    legs = '<contact name="leg_touch" subtree1="left_hip_z_link" subtree2="right_hip_z_link" data="found" num="1"/>'
    return f"""
    {touch}
    {soles}
    {grf}
    {legs}
    <framequat name="torso_quat" objtype="site" objname="imu"/>
    <gyro name="torso_gyro" site="imu"/>
    <velocimeter name="torso_linvel" site="imu"/>
    <accelerometer name="torso_accel" site="imu"/>
    <subtreecom name="com_pos" body="torso"/>
    <subtreelinvel name="com_vel" body="torso"/>"""


def build_mjcf(spec: BodySpec | float, free_joint: bool = True, payload_kg: float = 0.0) -> str:
    """MJCF text of the exo-biped.

    Args:
        spec: a BodySpec, or a stature in metres.
        free_joint: True for simulation (torso floats, ground and actuators present);
            False for the kinematic chain rooted at the torso centre (pytorch-kinematics).
        payload_kg: mass added to the backpack's box (kg; its inertia grows with it, the box's
            size and place unchanged): a load the controllers do not model (their kinematics
            is built without it).
    """
    if not isinstance(spec, BodySpec):
        spec = body_spec(spec)
    seg = spec.segments
    torso, pack = seg["torso"], seg["backpack"]
    # Soles 1 mm above the ground at the start.
    torso_z = spec.standing_torso_height_m + 0.001 if free_joint else 0.0
    root_joint = '<freejoint name="root"/>' if free_joint else ""
    world_extras = (
        f"""
    <light name="sun" pos="0 0 6" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" size="0 0 0.05" material="grid" contype="1" conaffinity="0"
          condim="4" friction="{_v(SOLE_FRICTION)}"/>"""
        if free_joint
        else ""
    )
    body = f"""
    <body name="torso" pos="0 0 {torso_z:.17g}">
      {root_joint}
      {_box("torso", torso.size_m, (0, 0, 0), torso.mass_kg, SKIN, 8, 1)}
      <site name="torso_center" pos="0 0 0" size="0.02" rgba="0 0 1 1"/>
      <site name="imu" pos="0 0 0" size="0.01"/>
      <body name="backpack" pos="{_v(pack.offset_m)}">
        {_box("backpack", pack.size_m, (0, 0, 0), pack.mass_kg + check_payload(payload_kg), PACK, 8, 1)}
      </body>
      {_leg(spec, "left")}
      {_leg(spec, "right")}
    </body>"""
    sim_only = (
        f"""
  <actuator>
    {_actuators()}
  </actuator>
  <sensor>{_sensors()}
  </sensor>"""
        if free_joint
        else ""
    )
    return f"""<mujoco model="exo_biped_{spec.height_m:.3f}m">
  <compiler angle="radian" inertiafromgeom="true" autolimits="true"/>
  <option timestep="{TIMESTEP_S}" gravity="0 0 {-GRAVITY_M_S2}" integrator="implicitfast"/>
  <default>
    <joint armature="{ARMATURE_KG_M2}" damping="{JOINT_DAMPING_NMS}"/>
  </default>
  <visual>
    <headlight ambient="0.35 0.35 0.35" diffuse="0.6 0.6 0.6"/>
    <global offwidth="1920" offheight="1080"/>
  </visual>
  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.82 0.84 0.86" rgb2="0.7 0.72 0.75"
             width="512" height="512"/>
    <material name="grid" texture="grid" texrepeat="8 8" texuniform="true"/>
    <texture name="sky" type="skybox" builtin="gradient" rgb1="0.9 0.93 0.97" rgb2="0.6 0.7 0.8"
             width="256" height="256"/>
  </asset>
  <worldbody>{world_extras}{body}
  </worldbody>{sim_only}
</mujoco>
"""


def load_model(height_m: float, payload_kg: float = 0.0) -> mujoco.MjModel:
    """Compiled simulation model at a stature (m), with ``payload_kg`` added to the backpack."""
    return mujoco.MjModel.from_xml_string(build_mjcf(height_m, payload_kg=payload_kg))
