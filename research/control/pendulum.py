"""The stance leg's model of Sec. 4.1 (Eqs. 1-4): the single-support biped as a 3D double
inverted pendulum with a passive ankle, its mass properties, frames, energies and reference
dynamics, and the map from measured directions to its coordinates.

The pendulum (world frame: +x forward, +y left, +z up; SI units, rad):

- **link 1, the stance leg**: a rigid link from the ankle, a fixed point on the ground at the
  origin, to the hip at ``leg_length * leg_dir``;
- **link 2, the upper body**: torso, backpack and the swing leg lumped (assumption 3), hinged
  at the hip.

Generalized coordinates ``q = [ankle_x, ankle_y, hip_x, hip_y]`` (rad): rotations about x
then y at the ankle (world-fixed base), then about x then y at the hip (in the leg frame), so
the leg frame is ``R1 = R_x(q0) R_y(q1)``, the upper-body frame is ``R2 = R1 R_x(q2) R_y(q3)``
and the torso's z axis is ``k' = R2 e_z`` (Eq. 3). The paper lists the hip joints first; the
order here follows the chain from the ground. Rotation matrices are the standard
right-handed ones, not the biped's joint sign conventions: ``pendulum_state`` maps measured
directions into this q.

Every function is batched over a leading dimension B, works in float32 and float64 and is
differentiable. ``dynamics`` gives the full matrices of Eq. 2 (torch.func transforms inside
``vmap``, ~0.1 s a call): the reference that the controller's hot path
(``pendulum_terms``) is held to in the tests, and itself checked against MuJoCo.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import astuple, dataclass

import torch
from torch.func import grad, hessian, jacfwd, vmap

from research.envs.body import ANKLE_TO_FOOT_CENTRE_FRACTION, body_spec
from research.envs.mjcf import GRAVITY_M_S2  # the model's gravity (m/s^2, along -z), defined once


@dataclass(frozen=True)
class PendulumParams:
    """Mass properties of the double pendulum, one row per env (link frames at zero angles
    coincide with the world frame: z along the link)."""

    leg_mass: torch.Tensor
    """(B,) stance-leg mass (kg)."""
    leg_length: torch.Tensor
    """(B,) ankle to hip (m)."""
    leg_com: torch.Tensor
    """(B,) ankle to the leg COM along the leg (m)."""
    leg_inertia: torch.Tensor
    """(B,) leg inertia about its COM about either transverse axis (kg m^2)."""
    leg_inertia_axial: torch.Tensor
    """(B,) leg inertia about its COM about the leg axis (kg m^2)."""
    upper_mass: torch.Tensor
    """(B,) upper-body mass (kg)."""
    upper_com: torch.Tensor
    """(B,) hip to the upper-body COM along the upper body's z axis (m)."""
    upper_inertia: torch.Tensor
    """(B, 3) principal inertia of the upper body about its COM, upper-body frame (kg m^2)."""


def _box_inertia(mass: float, size: Sequence[float]) -> torch.Tensor:
    """(3, 3) inertia of a uniform box about its centre, box frame (kg m^2): m/12 (b^2 + c^2) ..."""
    a, b, c = size
    return torch.diag(torch.tensor([b * b + c * c, a * a + c * c, a * a + b * b], dtype=torch.float64)) * mass / 12


def _lump(parts: list[tuple[float, Sequence[float], Sequence[float]]]) -> tuple[float, float, torch.Tensor]:
    """Mass (kg), on-axis COM height (m) and diagonal inertia (3,) (kg m^2) of boxes
    (mass, size, centre) in a link frame whose z axis is the link axis.

    The inertia is taken (parallel axis) about the COM's projection onto the link axis,
    ``(0, 0, z_com)``, where the pendulum places the point mass, so that the link's diagonal
    inertia about its proximal joint is exact. What the pendulum drops is the COM's off-axis
    offset and the products of inertia.
    """
    mass = sum(m for m, _, _ in parts)
    centres = torch.tensor([c for _, _, c in parts], dtype=torch.float64)
    masses = torch.tensor([m for m, _, _ in parts], dtype=torch.float64)
    z_com = float((masses * centres[:, 2]).sum() / mass)
    inertia = torch.zeros(3, 3, dtype=torch.float64)
    for (m, size, _), centre in zip(parts, centres):
        d = centre - torch.tensor([0.0, 0.0, z_com], dtype=torch.float64)
        inertia += _box_inertia(m, size) + m * (d.dot(d) * torch.eye(3, dtype=torch.float64) - torch.outer(d, d))
    return mass, z_com, inertia.diagonal()


def pendulum_params(heights_m: Sequence[float] | torch.Tensor, dtype: torch.dtype = torch.float64) -> PendulumParams:
    """PendulumParams of the exo-biped at statures ``heights_m`` (B,) (m), straight-leg standing pose.

    Built from ``research.envs.body.body_spec`` and the joint placement of
    ``research.envs.mjcf`` (hips at ``hip_offset_m`` from the torso centre, exoskeleton links
    ``offset_m`` in front of their segments, the foot centre ahead of the ankle):

    - leg = thigh + shank + exo_thigh + exo_shank of the stance leg (assumption 1: the knee
      is straight); the stance foot lies below the ankle, does not move, and is excluded.
      Leg length = thigh + shank lengths.
    - upper body = torso + backpack + the whole swing leg (thigh, shank, foot, exo links),
      all joints at zero, in a frame at the stance hip with the torso's axes.

    Approximations (see ``_lump``): each COM is replaced by its projection onto the link axis
    (at 1.8 m, leg: the exo links put it 1.3 cm forward of the axis; upper body: the torso
    and the swing leg put it 0.11 m to the swing side of the stance hip, the backpack and
    swing foot 0.3 cm back, a lateral gravity moment the pendulum does not see); products of
    inertia are dropped; the leg's two transverse inertias (which differ only by the exo
    links' forward offset) are averaged. The upper-body inertia is the same for either stance
    side (mirroring flips only products of inertia). The 1 g joint links of the MJCF are left
    out.
    """
    rows = []
    for h in torch.as_tensor(heights_m, dtype=torch.float64).reshape(-1).tolist():
        spec = body_spec(h)
        s = spec.segments
        thigh_len, shank_len = s["thigh"].size_m[2], s["shank"].size_m[2]
        exo_thigh_x, exo_shank_x = s["exo_thigh"].offset_m[0], s["exo_shank"].offset_m[0]
        foot_x = ANKLE_TO_FOOT_CENTRE_FRACTION * s["foot"].size_m[0]

        def box(name, x, y, z):
            return s[name].mass_kg, s[name].size_m, (x, y, z)

        shank_z, thigh_z = shank_len / 2, shank_len + thigh_len / 2  # above the ankle
        leg = [box("shank", 0.0, 0.0, shank_z), box("exo_shank", exo_shank_x, 0.0, shank_z),
               box("thigh", 0.0, 0.0, thigh_z), box("exo_thigh", exo_thigh_x, 0.0, thigh_z)]
        _, hip_y, hip_z = spec.hip_offset_m
        swing_y = -2 * hip_y  # the swing hip, seen from the stance hip
        swing_thigh_z, swing_shank_z = -thigh_len / 2, -thigh_len - shank_len / 2  # below the hip
        swing_foot_z = -thigh_len - shank_len - s["foot"].size_m[2] / 2
        pack_x, pack_y, pack_z = s["backpack"].offset_m  # from the torso centre
        upper = [box("torso", 0.0, -hip_y, -hip_z), box("backpack", pack_x, pack_y - hip_y, pack_z - hip_z),
                 box("thigh", 0.0, swing_y, swing_thigh_z), box("exo_thigh", exo_thigh_x, swing_y, swing_thigh_z),
                 box("shank", 0.0, swing_y, swing_shank_z), box("exo_shank", exo_shank_x, swing_y, swing_shank_z),
                 box("foot", foot_x, swing_y, swing_foot_z)]
        leg_mass, leg_com, leg_inertia = _lump(leg)
        upper_mass, upper_com, upper_inertia = _lump(upper)
        rows.append((leg_mass, thigh_len + shank_len, leg_com, float(leg_inertia[:2].mean()), float(leg_inertia[2]),
                     upper_mass, upper_com, upper_inertia))
    columns = list(zip(*rows))
    scalars = [torch.tensor(c, dtype=dtype) for c in columns[:-1]]
    return PendulumParams(*scalars, upper_inertia=torch.stack(columns[-1]).to(dtype))


def _rot_x(a: torch.Tensor) -> torch.Tensor:
    """(..., 3, 3) right-handed rotation about x by ``a`` (...,) (rad)."""
    c, s, one, zero = torch.cos(a), torch.sin(a), torch.ones_like(a), torch.zeros_like(a)
    return torch.stack([one, zero, zero, zero, c, -s, zero, s, c], -1).reshape(*a.shape, 3, 3)


def _rot_y(a: torch.Tensor) -> torch.Tensor:
    """(..., 3, 3) right-handed rotation about y by ``a`` (...,) (rad)."""
    c, s, one, zero = torch.cos(a), torch.sin(a), torch.ones_like(a), torch.zeros_like(a)
    return torch.stack([c, zero, s, zero, one, zero, -s, zero, c], -1).reshape(*a.shape, 3, 3)


Columns = tuple[torch.Tensor, torch.Tensor, torch.Tensor]
"""A frame as its x, y, z axes in the world, each (3, ...) (component first)."""

_JOINT_AXES = (0, 1, 0, 1)
"""The local axis (0: x, 1: y) of each joint of q; the first is the world x axis."""


def _times_rotation(frame: Columns, c: torch.Tensor, s: torch.Tensor, axis: int) -> Columns:
    """The frame times R_axis(a) (cos a = c, sin a = s; axis 0: x, 1: y), which mixes the two
    columns other than the axis."""
    x, y, z = frame
    if axis == 0:
        return x, c * y + s * z, c * z - s * y
    return c * x - s * z, y, s * x + c * z


def _frame_columns(angles: torch.Tensor) -> tuple[Columns, Columns, Columns]:
    """Leg frame R1, frame after the hip-x joint R1 R_x(q2), upper-body frame R2, as Columns,
    from angles (4, ...) (q with the joint index first, rad).

    Keeping the 3-vector components first makes every op elementwise over the batch,
    several times faster on the CPU than broadcasting over trailing 3 x 3 blocks, and so are
    the autograd passes of ``_stance_terms``.
    """
    cos, sin = angles.cos().unbind(0), angles.sin().unbind(0)
    one, zero = torch.ones_like(cos[0]), torch.zeros_like(cos[0])
    frame = torch.stack([one, zero, zero]), torch.stack([zero, cos[0], sin[0]]), torch.stack([zero, -sin[0], cos[0]])
    frames = []
    for c, s, axis in zip(cos[1:], sin[1:], _JOINT_AXES[1:]):
        frame = _times_rotation(frame, c, s, axis)
        frames.append(frame)
    return frames[0], frames[1], frames[2]


def _frames(q: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Leg frame R1, frame after the hip-x joint R1 R_x(q2), upper-body frame R2, each (..., 3, 3)
    (link -> world), from q (..., 4) (rad)."""
    return tuple(torch.stack(columns, dim=-1).movedim(0, -2) for columns in _frame_columns(q.movedim(-1, 0)))


def tilt_vector(q: torch.Tensor) -> torch.Tensor:
    """Eq. 3: the torso's z axis in the world, k' = R_ankle_x R_ankle_y R_hip_x R_hip_y k, (B, 3),
    from q (B, 4) (rad)."""
    return _frame_columns(q.movedim(-1, 0))[2][2].movedim(0, -1)


def torso_angle(q: torch.Tensor) -> torch.Tensor:
    """Eq. 4: P, the angle between the torso's z axis and the world z axis (B,) (rad).

    The z component is clamped to [-1, 1] against rounding; the gradient of acos is
    singular at P = 0, which is why the controller works with X and Y (Eq. 8) instead.
    """
    return torch.acos(tilt_vector(q)[..., 2].clamp(-1.0, 1.0))


def tilt_x(q: torch.Tensor) -> torch.Tensor:
    """Eq. 8: X = [1, 0, 0] . k'(q), the torso axis's forward component (B,) (dimensionless)."""
    return tilt_vector(q)[..., 0]


def tilt_y(q: torch.Tensor) -> torch.Tensor:
    """Eq. 8: Y = [0, 1, 0] . k'(q), the torso axis's leftward component (B,) (dimensionless)."""
    return tilt_vector(q)[..., 1]


def _link_coms(frames: tuple[Columns, ...], p: tuple[torch.Tensor, ...]) -> tuple[torch.Tensor, torch.Tensor]:
    """World positions (m) of the leg and the upper-body COMs, each (3, ...), from
    ``_frame_columns``.

    ``p`` is the PendulumParams fields in order, each (upper_inertia: its last dim aside)
    broadcasting against the batch shape ``...`` (one env under ``vmap``: scalars).
    """
    leg, _, upper = frames
    _, leg_length, leg_com, _, _, _, upper_com, _ = p
    return leg_com * leg[2], leg_length * leg[2] + upper_com * upper[2]


def _kinetic_energy(frames: tuple[Columns, ...], qd: torch.Tensor, p: tuple[torch.Tensor, ...]) -> torch.Tensor:
    """T of Eq. 1 (J), shape ``...``, from ``_frame_columns`` and qd (4, ...) (rad/s, joint
    index first): each link's COM translation plus its rotation with the link-frame inertia
    tensor (diag(I, I, I_axial) for the leg, diag(upper_inertia) above). ``p`` as in
    ``_link_coms``, but every field of the batch shape ``...`` (upper_inertia (..., 3)).

    The angular velocities are the joint rates times their world axes (e_x; R_x(q0) e_y =
    R1 e_y; R1 e_x; R1 R_x(q2) e_y = R2 e_y); a COM at r on a link moves as omega x r about
    the link's (moving) joint. Writing the velocities this way rather than as a jvp of the
    COM positions is exact and keeps one transform out of the derivatives of T.
    """
    leg_mass, leg_length, leg_com, leg_inertia, leg_inertia_axial, upper_mass, upper_com, upper_inertia = p
    leg, _, upper = frames
    ankle_x_rate, ankle_y_rate, hip_x_rate, hip_y_rate = qd.unbind(0)
    zero = torch.zeros_like(ankle_x_rate)
    omega_leg = torch.stack([ankle_x_rate, zero, zero]) + ankle_y_rate * leg[1]
    omega_upper = omega_leg + hip_x_rate * leg[0] + hip_y_rate * upper[1]
    leg_swing = torch.linalg.cross(omega_leg, leg[2], dim=0)  # velocity of the point leg[2] on the leg
    upper_swing = torch.linalg.cross(omega_upper, upper[2], dim=0)
    velocity = torch.stack([leg_com * leg_swing, leg_length * leg_swing + upper_com * upper_swing])  # (2, 3, ...)
    # Angular velocity components about the six link axes (leg x, y, z; upper x, y, z), (6, ...).
    spin = torch.stack([(axis * omega).sum(0) for axes, omega in ((leg, omega_leg), (upper, omega_upper))
                        for axis in axes])
    inertia = torch.stack([leg_inertia, leg_inertia, leg_inertia_axial, *upper_inertia.unbind(-1)])
    mass = torch.stack([leg_mass, upper_mass])
    return 0.5 * ((mass * velocity.square().sum(1)).sum(0) + (inertia * spin.square()).sum(0))


def _com(frames: tuple[Columns, ...], p: tuple[torch.Tensor, ...]) -> torch.Tensor:
    """(3, ...) world position of the whole pendulum's COM (m); ``p`` as in ``_link_coms``."""
    leg_com, upper_com = _link_coms(frames, p)
    return (p[0] * leg_com + p[5] * upper_com) / (p[0] + p[5])


def _potential_energy(com: torch.Tensor, p: tuple[torch.Tensor, ...]) -> torch.Tensor:
    """V of Eq. 1 (J), shape ``...``, from the COM (3, ...) (m): gravity on both links, zero at
    the ankle height."""
    return GRAVITY_M_S2 * (p[0] + p[5]) * com[2]


def _dynamics_one(q: torch.Tensor, qd: torch.Tensor, p: tuple[torch.Tensor, ...]):
    """D (4, 4), C (4, 4), G (4,) of Eq. 2 for one env, by differentiating L = T - V (Eq. 1)."""

    def inertia_matrix(q_):
        # T is quadratic in qd, so its Hessian in qd is the same at every qd.
        mass_matrix = hessian(lambda qd_: _kinetic_energy(_frame_columns(q_), qd_, p))(torch.zeros_like(qd))
        return mass_matrix, mass_matrix

    dD, D = jacfwd(inertia_matrix, has_aux=True)(q)  # dD[i, j, k] = dD_ij / dq_k
    christoffel = 0.5 * (dD + dD.transpose(1, 2) - dD.permute(2, 0, 1))
    C = christoffel @ qd
    G = grad(lambda q_: _potential_energy(_com(_frame_columns(q_), p), p))(q)
    return D, C, G


def dynamics(q: torch.Tensor, qd: torch.Tensor, params: PendulumParams):
    """Eq. 2, D qdd + C qd + G = Q, derived by automatic differentiation of L = T - V (Eq. 1):
    the full matrices, for reference and tests (the controller uses ``_stance_terms``).

    T is the exact rigid-body kinetic energy of the two links. D = d^2T/dqd^2; C is the
    Christoffel form, C_ij = sum_k c_ijk qd_k with c_ijk = (dD_ij/dq_k + dD_ik/dq_j - dD_jk/dq_i)/2,
    so that C qd is the Coriolis-centrifugal vector d/dt(dT/dqd) - dT/dq - D qdd; G = dV/dq.

    Args:
        q, qd: (B, 4) joint angles (rad) and rates (rad/s).
        params: PendulumParams of B envs.

    Returns:
        D (B, 4, 4) (kg m^2), C (B, 4, 4) (kg m^2/s), G (B, 4) (N m).
    """
    return vmap(_dynamics_one)(q, qd, astuple(params))


def _direction_angles(v: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """(a, b) (rad) with R_x(a) R_y(b) e_z parallel to v (..., 3), b in [-pi/2, pi/2]:
    R_x(a) R_y(b) e_z = (sin b, -sin a cos b, cos a cos b)."""
    return torch.atan2(-v[..., 1], v[..., 2]), torch.atan2(v[..., 0], torch.linalg.vector_norm(v[..., 1:], dim=-1))


def _forward_directions(q: torch.Tensor) -> torch.Tensor:
    """(6,) leg direction and torso z axis (world, unit) of one env: the map pendulum_state inverts."""
    leg, _, upper = _frames(q)
    return torch.cat([leg[:, 2], upper[:, 2]])


def pendulum_state(leg_dir: torch.Tensor, leg_dir_rate: torch.Tensor, torso_z: torch.Tensor,
                   torso_z_rate: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Pendulum coordinates from measured directions: the inverse of the forward maps
    leg_dir = R_x(q0) R_y(q1) e_z and k' = R1 R_x(q2) R_y(q3) e_z (Eq. 3).

    q: closed-form atan2 inversion, first of the leg direction, then of the torso axis in the
    leg frame (R1^T k'); the y-angles come out in [-pi/2, pi/2]. qd: least-squares solution of
    J(q) qd = [leg_dir_rate, torso_z_rate], J (6, 4) the Jacobian of the forward map
    (the measured rates need not be exactly tangent to the unit sphere). A rotation about a
    world axis a moves a direction v at a x v, so J's columns are the four joint axes (world
    x, then the leg frame's y, the leg frame's x, the hip-x frame's y) crossed with the
    directions they move (``forward_jacobian``; checked against autodiff in the tests).

    Args:
        leg_dir: (B, 3) unit vector ankle -> hip (world).
        leg_dir_rate: (B, 3) its time derivative (1/s).
        torso_z: (B, 3) the torso's z axis (world, unit).
        torso_z_rate: (B, 3) its time derivative (1/s).

    Returns:
        q (B, 4) (rad), qd (B, 4) (rad/s).
    """
    ankle_x, ankle_y = _direction_angles(leg_dir)
    leg = _rot_x(ankle_x) @ _rot_y(ankle_y)
    hip_x, hip_y = _direction_angles((leg.transpose(-1, -2) @ torso_z.unsqueeze(-1)).squeeze(-1))
    q = torch.stack([ankle_x, ankle_y, hip_x, hip_y], dim=-1)
    J = forward_jacobian(q)
    rates = torch.cat([leg_dir_rate, torso_z_rate], dim=-1).unsqueeze(-1)
    Jt = J.transpose(-1, -2)
    qd = torch.linalg.solve(Jt @ J, Jt @ rates).squeeze(-1)  # normal equations: J has full column rank
    return q, qd


def forward_jacobian(q: torch.Tensor) -> torch.Tensor:
    """(B, 6, 4) Jacobian of [leg direction, torso z axis] (the map pendulum_state inverts) in q."""
    leg, hip_x_frame, upper = _frames(q)
    x_axis = torch.zeros_like(leg[..., 0])
    x_axis[..., 0] = 1.0
    ankle_y_axis = _rot_x(q[..., 0])[..., :, 1]
    axes = (x_axis, ankle_y_axis, leg[..., :, 0], hip_x_frame[..., :, 1])
    leg_dir, torso_z = leg[..., :, 2], upper[..., :, 2]
    zero = torch.zeros_like(leg_dir)
    cols = [torch.cat([torch.linalg.cross(a, leg_dir) if k < 2 else zero, torch.linalg.cross(a, torso_z)], -1)
            for k, a in enumerate(axes)]
    return torch.stack(cols, dim=-1)
