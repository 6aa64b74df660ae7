"""Stance-leg controller of Sec. 4.1 (Eqs. 1-14): the single-support biped as a 3D double
inverted pendulum whose torso is held upright by the hip torques while the ankle is passive.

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
differentiable (``stance_torques`` aside, which returns plain values). The controller's hot path
(``stance_torques``, ``stance_accelerations``, ``zero_torque_accelerations``,
``ground_reaction_force``) differentiates T, V, X, Y and the COM by batched reverse-mode
autograd (``_stance_terms``, ~3 ms for B = 64 on a 2-core CPU); ``dynamics`` gives the full
matrices (torch.func transforms inside ``vmap``, ~0.1 s a call) and is the reference the tests
hold the hot path to.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import astuple, dataclass, fields
from functools import wraps
from math import pi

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


DEFAULT_NATURAL_FREQ_HZ = 2.0
"""Default natural frequency of the X, Y loops of Eq. 9 (Hz): settles within a ~0.4 s stance."""
DEFAULT_DAMPING_RATIO = 1.0
"""Default damping ratio: critically damped, since torso oscillation upsets foot placement."""


def _pole_gains(natural_freq_hz: float, damping_ratio: float) -> tuple[float, float]:
    """kp = w^2 (1/s^2), kv = 2 zeta w (1/s), w = 2 pi natural_freq_hz: s^2 + kv s + kp = 0."""
    w = 2 * pi * natural_freq_hz
    return w * w, 2 * damping_ratio * w


_DEFAULT_KP, _DEFAULT_KV = _pole_gains(DEFAULT_NATURAL_FREQ_HZ, DEFAULT_DAMPING_RATIO)


@dataclass(frozen=True)
class StanceGains:
    """Feedback gains of Eq. 9 on the torso axis's x and y components (defaults: 2 Hz,
    critically damped)."""

    kp_x: float = _DEFAULT_KP
    """Position gain on X (1/s^2)."""
    kv_x: float = _DEFAULT_KV
    """Velocity gain on X (1/s)."""
    kp_y: float = _DEFAULT_KP
    """Position gain on Y (1/s^2)."""
    kv_y: float = _DEFAULT_KV
    """Velocity gain on Y (1/s)."""

    @classmethod
    def from_poles(cls, natural_freq_hz: float, damping_ratio: float) -> StanceGains:
        """Pole placement for Eq. 9 / the matrix A_X of Eq. 12 (eigenvalues = the poles of
        s^2 + kv s + kp): kp = w^2, kv = 2 zeta w, w = 2 pi natural_freq_hz; same for X and Y."""
        kp, kv = _pole_gains(natural_freq_hz, damping_ratio)
        return cls(kp_x=kp, kv_x=kv, kp_y=kp, kv_y=kv)


@dataclass(frozen=True)
class _StanceTerms:
    """Everything Eqs. 2, 8, 10 and the ground reaction force need at one (q, qd), B envs."""

    D: torch.Tensor
    """(B, 4, 4) inertia matrix of Eq. 2 (kg m^2)."""
    bias_force: torch.Tensor
    """(B, 4) C qd + G of Eq. 2 (N m)."""
    tilt_xy: torch.Tensor
    """(B, 2) X, Y of Eq. 8."""
    tilt_jacobian: torch.Tensor
    """(B, 2, 4) dX/dq, dY/dq (1/rad)."""
    tilt_curvature: torch.Tensor
    """(B, 2) qd^T (d^2X/dq^2) qd, qd^T (d^2Y/dq^2) qd (1/s^2)."""
    com_jacobian: torch.Tensor
    """(B, 3, 4) J_com of the pendulum COM (m/rad, world)."""
    com_bias: torch.Tensor
    """(B, 3) (dJ_com/dt) qd = qd^T (d^2 com/dq^2) qd (m/s^2, world)."""


_KINETIC_COPIES = 4
"""Copies of the batch in ``_stance_terms`` that differentiate T: copy i gives row i of D and
of dp/dq."""
_POSITION_COPIES = 6
"""Copies after those, differentiating X, Y, the COM's x, y, z and V (functions of q alone)."""
_CURVED_COPIES = 5
"""The first position copies, whose curvature qd^T (d^2 s/dq^2) qd is needed (all but V)."""


THREADED_MIN_BATCH = 256
"""Batches at least this large keep the caller's intra-op threads (``single_threaded``)."""


def _batch_size(args) -> int:
    """The batch size of a hot-path call: an argument's ``batch`` (the controller) or the
    leading dimension of its first tensor argument; 0 if neither is found."""
    for a in args:
        if isinstance(getattr(a, "batch", None), int):
            return a.batch
        if isinstance(a, torch.Tensor) and a.dim() > 0:
            return a.shape[0]
    return 0


def single_threaded(function: Callable) -> Callable:
    """Runs ``function`` with one intra-op thread for batches below ``THREADED_MIN_BATCH``
    (the caller's setting is restored after); larger batches keep the caller's threads.

    At B = 64 the hot path's tensors are too small to gain from threads, but some ops (sin,
    cos, the LU solves) pass ATen's parallel grain and wake the thread pool, which on a
    loaded 2-core machine has been seen to stall a call from ~3 ms to ~90 ms. Larger batches
    gain from two threads (the controller's tick on the idle 2-core machine: 69-73 against
    46-52 ms at B = 1024, 18-19 against 15-16 ms at B = 256; at B = 128 and 64 the two were
    within noise, 12-16 ms and 9-10 ms).
    """

    @wraps(function)
    def wrapper(*args, **kwargs):
        if _batch_size(args) >= THREADED_MIN_BATCH:
            return function(*args, **kwargs)
        threads = torch.get_num_threads()
        torch.set_num_threads(1)
        try:
            return function(*args, **kwargs)
        finally:
            torch.set_num_threads(threads)

    return wrapper


def _shallow_tuple(obj) -> tuple[torch.Tensor, ...]:
    """A dataclass's fields in order, without ``astuple``'s deep copy."""
    return tuple(getattr(obj, f.name) for f in fields(obj))


def _requires_grad(*tensors: torch.Tensor) -> bool:
    """Whether an output should carry the autograd graph of its inputs."""
    return torch.is_grad_enabled() and any(t.requires_grad for t in tensors)


class _CopySetup:
    """The constant weights of ``_stance_terms``' copies, for one (q, qd) of B envs."""

    def __init__(self, q: torch.Tensor, qd: torch.Tensor):
        n_kinetic, n_position = _KINETIC_COPIES, _POSITION_COPIES
        to = dict(dtype=q.dtype, device=q.device)
        self.select = torch.eye(n_position, **to).unsqueeze(-1)  # scalar c from copy c
        self.momentum_select = torch.eye(4, **to).unsqueeze(-1)  # p_i from copy i
        self.rates = qd.T.unsqueeze(1)  # (4, 1, B)
        self.curvature_weight = torch.zeros(4, n_kinetic + n_position, q.shape[0], **to)
        self.curvature_weight[:, n_kinetic:n_kinetic + _CURVED_COPIES] = self.rates
        # Joint index first, as _frame_columns and _kinetic_energy take it: q (4, copies, B),
        # qd (4, n_kinetic, B).
        self.q_copies = q.T.unsqueeze(1).repeat(1, n_kinetic + n_position, 1)
        self.qd_copies = qd.T.unsqueeze(1).repeat(1, n_kinetic, 1)


def _copy_kinetic_energy(frames, qd_copies, p) -> torch.Tensor:
    """The sum over the kinetic copies and the batch of T, from ``_frame_columns`` of every
    copy's q and the kinetic copies' qd (as in ``_CopySetup``)."""
    n_kinetic = _KINETIC_COPIES
    kinetic_p = tuple(t.expand(n_kinetic, *t.shape) for t in p)  # the batch shape (n_kinetic, B)
    kinetic_frames = tuple(tuple(column[:, :n_kinetic] for column in frame) for frame in frames)
    return _kinetic_energy(kinetic_frames, qd_copies, kinetic_p).sum()


def _copy_positions(frames, p, select) -> tuple[torch.Tensor, torch.Tensor]:
    """The position copies' own scalar (X, Y, COM x, y, z, V), summed, and their tilt vector
    (3, position copies, B), from ``_frame_columns`` of every copy's q."""
    n_kinetic = _KINETIC_COPIES
    tilt, com = frames[2][2][:, n_kinetic:], _com(frames, p)[:, n_kinetic:]
    tilt_x, tilt_y, _ = tilt.unbind(0)
    positions = torch.stack([tilt_x, tilt_y, *com.unbind(0), _potential_energy(com, p)])
    return (positions * select).sum(), tilt


def _assemble_terms(qd, setup, tilt, dq, ddq, ddqd) -> _StanceTerms:
    """_StanceTerms from the three derivative passes of ``_stance_terms`` (copy-first layouts)."""
    n_kinetic = _KINETIC_COPIES
    rows = lambda x: x.permute(2, 1, 0)  # noqa: E731  (4, copies, B) -> (B, copies, 4): row c from copy c
    momentum_jacobian = rows(ddq[:, :n_kinetic])  # dp/dq
    momentum_rate = (momentum_jacobian @ qd.unsqueeze(-1)).squeeze(-1)  # (dp/dq) qd
    kinetic_q = 0.5 * (qd.unsqueeze(-2) @ momentum_jacobian).squeeze(-2)  # dT/dq
    jacobian = rows(dq[:, n_kinetic:])  # (B, 6, 4): X, Y, com, V
    curvature = (ddq[:, n_kinetic:n_kinetic + _CURVED_COPIES] * setup.rates).sum(0).T  # (B, 5)
    return _StanceTerms(D=rows(ddqd), bias_force=momentum_rate - kinetic_q + jacobian[:, 5],
                        tilt_xy=tilt[:2, 0].T, tilt_jacobian=jacobian[:, :2], tilt_curvature=curvature[:, :2],
                        com_jacobian=jacobian[:, 2:5], com_bias=curvature[:, 2:])


def _stance_terms(q: torch.Tensor, qd: torch.Tensor, params: PendulumParams) -> _StanceTerms:
    """D and C qd + G of Eq. 2 by automatic differentiation of T and V (Eq. 1), the X, Y terms
    of Eq. 8 and the COM Jacobian and bias, from q, qd (B, 4) (rad, rad/s), by batched
    reverse-mode autograd (no vmap).

    The envs are independent, so the gradient of a sum over the batch is every env's own
    gradient. The batch is replicated into copies (a leading dim) that each differentiate one
    scalar, so that three passes give all rows at once:

    - p = dT/dqd in copies 0-3 (``_KINETIC_COPIES``);
    - dX/dq, dY/dq, J_com and G = dV/dq in one copy each (``_POSITION_COPIES``);
    - then copy i < 4 differentiates p_i, giving row i of D = dp/dqd and of dp/dq, and the X, Y
      and COM copies differentiate (ds/dq) qd, giving (d^2s/dq^2) qd (qd held fixed).

    Lagrange's equation (Eq. 1) with d/dt p = D qdd + (dp/dq) qd gives
    C qd = (dp/dq) qd - dT/dq, and as T = qd^T D(q) qd / 2, dT/dq = qd^T (dp/dq) / 2, so T
    is differentiated with respect to q only through p, which keeps the last pass short.
    The result equals the Christoffel form of ``dynamics`` (tested).

    Works under ``torch.no_grad``; the terms carry the graph back to q, qd and params only
    where grad is enabled and one of them requires it.
    """
    p = _shallow_tuple(params)
    differentiable = _requires_grad(q, qd, *p)
    if not differentiable:
        q, qd, p = q.detach(), qd.detach(), tuple(t.detach() for t in p)
    setup = _CopySetup(q, qd)
    q_copies, qd_copies = setup.q_copies, setup.qd_copies
    with torch.enable_grad():
        for x in (q_copies, qd_copies):
            if not x.requires_grad:
                x.requires_grad_()
        frames = _frame_columns(q_copies)
        position_sum, tilt = _copy_positions(frames, p, setup.select)
        momentum, = torch.autograd.grad(_copy_kinetic_energy(frames, qd_copies, p), qd_copies, create_graph=True)
        dq, = torch.autograd.grad(position_sum, q_copies, create_graph=True)
        second = (momentum * setup.momentum_select).sum() + (dq * setup.curvature_weight).sum()
        ddq, ddqd = torch.autograd.grad(second, (q_copies, qd_copies), create_graph=differentiable)
    terms = _assemble_terms(qd, setup, tilt, dq, ddq, ddqd)
    if differentiable:
        return terms
    return _StanceTerms(*(t.detach() for t in _shallow_tuple(terms)))


def _stance_terms_func(q: torch.Tensor, qd: torch.Tensor, params: PendulumParams) -> _StanceTerms:
    """``_stance_terms`` by ``torch.func.grad`` instead of ``torch.autograd.grad``: the same
    three derivative passes of T and the position scalars, as pure functions, so that
    ``torch.compile`` traces them into one graph (the controller's ``compile=True``). No graph
    is returned. Slower than ``_stance_terms`` in eager mode (tested equal)."""
    p = tuple(t.detach() for t in _shallow_tuple(params))
    q, qd = q.detach(), qd.detach()
    setup = _CopySetup(q, qd)

    def positions(q_copies):
        return _copy_positions(_frame_columns(q_copies), p, setup.select)

    def second(q_copies, qd_copies):
        frames = _frame_columns(q_copies)
        momentum = grad(lambda qd_: _copy_kinetic_energy(frames, qd_, p))(qd_copies)
        dq, tilt = grad(positions, has_aux=True)(q_copies)
        total = (momentum * setup.momentum_select).sum() + (dq * setup.curvature_weight).sum()
        return total, (dq, tilt)

    (ddq, ddqd), (dq, tilt) = grad(second, argnums=(0, 1), has_aux=True)(setup.q_copies, setup.qd_copies)
    return _assemble_terms(qd, setup, tilt, dq, ddq, ddqd)


def _constrained_accelerations(qd: torch.Tensor, terms: _StanceTerms, gains: StanceGains) -> torch.Tensor:
    """Eq. 10 from precomputed terms; shapes as in ``stance_accelerations``."""
    to = dict(dtype=qd.dtype, device=qd.device)
    kp = torch.stack(torch.broadcast_tensors(*(torch.as_tensor(g, **to) for g in (gains.kp_x, gains.kp_y))), -1)
    kv = torch.stack(torch.broadcast_tensors(*(torch.as_tensor(g, **to) for g in (gains.kv_x, gains.kv_y))), -1)
    xy_rate = (terms.tilt_jacobian @ qd.unsqueeze(-1)).squeeze(-1)
    lhs = torch.cat([terms.D[:, :2], terms.tilt_jacobian], dim=1)
    rhs = torch.cat([-terms.bias_force[:, :2], -kp * terms.tilt_xy - kv * xy_rate - terms.tilt_curvature], dim=1)
    return torch.linalg.solve(lhs, rhs)


@single_threaded
def stance_accelerations(q: torch.Tensor, qd: torch.Tensor, params: PendulumParams, gains: StanceGains) -> torch.Tensor:
    """Eq. 10: joint accelerations qdd (B, 4) (rad/s^2) with zero ankle torque and the torso
    axis's X, Y following Eq. 9.

    Rows 1-2: the ankle rows of Eq. 2 with Q_ankle = 0, D_u qdd + C_u qd + G_u = 0.
    Rows 3-4: Xddot = dX/dq qdd + qd^T (d^2X/dq^2) qd = -kp_x X - kv_x dX/dq qd (Eq. 8, 9), and
    the same for Y; gradients and Hessians of X, Y by automatic differentiation.

    Args:
        q, qd: (B, 4) joint angles (rad) and rates (rad/s).
    """
    return _constrained_accelerations(qd, _stance_terms(q, qd, params), gains)


@single_threaded
def zero_torque_accelerations(q: torch.Tensor, qd: torch.Tensor, params: PendulumParams) -> torch.Tensor:
    """Joint accelerations (B, 4) (rad/s^2) with no torque at any joint, qdd0 = D^-1 (-C qd - G)
    (Eq. 2 with Q = 0): the target of the decay loop of Eq. 14."""
    terms = _stance_terms(q, qd, params)
    return torch.linalg.solve(terms.D, -terms.bias_force)


def _grf(terms: _StanceTerms, qdd: torch.Tensor, total_mass: torch.Tensor) -> torch.Tensor:
    """F = M (J_com qdd + Jdot_com qd + g e_z), (..., B, 3) (N), from qdd (..., B, 4)."""
    gravity = torch.tensor([0.0, 0.0, GRAVITY_M_S2], dtype=qdd.dtype, device=qdd.device)
    com_acceleration = (terms.com_jacobian @ qdd.unsqueeze(-1)).squeeze(-1) + terms.com_bias
    return total_mass.unsqueeze(-1) * (com_acceleration + gravity)


@single_threaded
def ground_reaction_force(q: torch.Tensor, qd: torch.Tensor, qdd: torch.Tensor, params: PendulumParams) -> torch.Tensor:
    """Force the ground exerts on the pendulum at the ankle, (B, 3) (N, world frame):
    F = M (a_com + [0, 0, g]), M = leg_mass + upper_mass, a_com = J_com qdd + (dJ_com/dt) qd.

    The stance foot is not part of the pendulum; being at rest it adds only its weight to F_z
    at the sole.
    """
    return _grf(_stance_terms(q, qd, params), qdd, params.leg_mass + params.upper_mass)


def _in_friction_cone(force: torch.Tensor, mu: float) -> torch.Tensor:
    """Eq. 11: F_x^2 + F_y^2 < mu^2 F_z^2 and F_z > 0, (...,) bool, from force (..., 3) (N)."""
    fz = force[..., 2]
    return (force[..., :2].square().sum(-1) < mu * mu * fz * fz) & (fz > 0)


@dataclass(frozen=True)
class StanceOutput:
    """Result of ``stance_torques`` for B envs."""

    torque: torch.Tensor
    """(B, 4) generalized forces Q = D qdd + C qd + G (N m); the ankle entries are ~0."""
    qdd: torch.Tensor
    """(B, 4) joint accelerations that Q produces (rad/s^2)."""
    grf: torch.Tensor
    """(B, 3) ground reaction force on the pendulum (N, world)."""
    iterations: torch.Tensor
    """(B,) int64 decay steps of Eq. 14 applied: 0 where the raw solution met Eq. 11,
    max_iters where the bound was reached first."""
    torso_torque_world: torch.Tensor
    """(B, 3) torque the leg applies to the upper body at the hip (N m, world), without yaw."""


def _torso_torque_world(q: torch.Tensor, hip_torque: torch.Tensor) -> torch.Tensor:
    """(B, 3) world torque tau with a_hx . tau = Q_hip_x, a_hy . tau = Q_hip_y, k' . tau = 0,
    where a_hx, a_hy are the hip joints' world axes; hip_torque (B, 2) (N m). Singular only
    at hip_y = +-pi/2, where k' lies along a_hx.

    Cramer's rule for the 3 x 3 system with rows a_hx, a_hy, k' (right-hand side
    (Q_hip_x, Q_hip_y, 0)): tau = (Q_hip_x a_hy x k' + Q_hip_y k' x a_hx) / (a_hx . a_hy x k').
    """
    leg, hip_x, upper = _frame_columns(q.T)
    a_hx, a_hy, k = leg[0].T, hip_x[1].T, upper[2].T
    a_hy_cross_k, k_cross_a_hx = torch.linalg.cross(a_hy, k), torch.linalg.cross(k, a_hx)
    determinant = (a_hx * a_hy_cross_k).sum(-1, keepdim=True)
    return (hip_torque[:, :1] * a_hy_cross_k + hip_torque[:, 1:] * k_cross_a_hx) / determinant


MAX_DECAY_ITERS = 20
"""Bound on the decay steps of Eq. 14."""


@single_threaded
@torch.no_grad()
def stance_torques(q: torch.Tensor, qd: torch.Tensor, params: PendulumParams, gains: StanceGains,
                   mu: float = 0.8, clip: bool = True, decay: float = 0.5,
                   max_iters: int = MAX_DECAY_ITERS) -> StanceOutput:
    """The stance-leg core controller: Eq. 10 for qdd, Eq. 2 for the torques, Eq. 11/14 for
    the friction cone. Runs with or without grad enabled; the outputs carry no graph.

    ``clip=False`` ("raw-core") returns the Eq. 10 solution as is. ``clip=True``
    ("core-clipped") runs the decay loop of Eq. 14 on the envs whose ground reaction force
    leaves the cone of Eq. 11: ``qdd <- qdd - decay (qdd - qdd0)``, qdd0 the zero-torque
    accelerations, at most ``max_iters`` times. The paper prints ``qdd + lambda (qdd - qdd0)``,
    which would move away from qdd0 and increase the torques; the text ("the control output
    is reduced") says the opposite, so we decay toward qdd0. Both ends have zero ankle
    torque and Q is affine in qdd, so the ankle stays unactuated throughout; the X, Y
    tracking of Eq. 9 is what is given up.

    The loop is evaluated in closed form, without recomputing the dynamics: after n steps
    qdd = qdd0 + (1 - decay)^n (qdd - qdd0), and the force is affine in qdd, so every n in
    0..max_iters is tested at once and each env keeps the first n inside the cone (max_iters
    where there is none).

    Args:
        q, qd: (B, 4) joint angles (rad) and rates (rad/s).
        params: PendulumParams of B envs.
        gains: Eq. 9 gains.
        mu: foot-ground friction coefficient of Eq. 11.
        clip: run the decay loop.
        decay: lambda of Eq. 14, in (0, 1).
        max_iters: bound on the decay steps.
    """
    return _stance_torques(q, qd, params, gains, mu, clip, decay, max_iters)


def _stance_torques(q: torch.Tensor, qd: torch.Tensor, params: PendulumParams, gains: StanceGains, mu: float,
                    clip: bool, decay: float, max_iters: int, traced: bool = False) -> StanceOutput:
    """``stance_torques`` without its thread and grad settings. ``traced=True`` is the form
    ``torch.compile`` takes whole: the terms by ``_stance_terms_func`` and the decay loop run
    on every call, without the data-dependent check of whether any env left the cone (the
    outputs are the same: an env inside the cone keeps n = 0 and its qdd)."""
    terms = (_stance_terms_func if traced else _stance_terms)(q, qd, params)
    qdd = _constrained_accelerations(qd, terms, gains)
    total_mass = params.leg_mass + params.upper_mass
    grf = _grf(terms, qdd, total_mass)
    iterations = torch.zeros(q.shape[0], dtype=torch.int64, device=q.device)
    if clip and (traced or not bool(_in_friction_cone(grf, mu).all())):
        qdd0 = torch.linalg.solve(terms.D, -terms.bias_force)
        shrink = 1 - (1 - decay) ** torch.arange(max_iters + 1, dtype=q.dtype, device=q.device)  # after n steps
        grf_steps = grf - shrink[:, None, None] * (grf - _grf(terms, qdd0, total_mass))  # (max_iters + 1, B, 3)
        inside = _in_friction_cone(grf_steps, mu)  # (max_iters + 1, B)
        iterations = torch.where(inside.any(0), inside.long().argmax(0), max_iters)
        qdd = qdd - shrink[iterations].unsqueeze(-1) * (qdd - qdd0)
        grf = _grf(terms, qdd, total_mass)
    torque = (terms.D @ qdd.unsqueeze(-1)).squeeze(-1) + terms.bias_force
    return StanceOutput(torque=torque, qdd=qdd, grf=grf, iterations=iterations,
                        torso_torque_world=_torso_torque_world(q, torque[:, 2:]))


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
