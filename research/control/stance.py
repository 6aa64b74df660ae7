"""Stance-leg controller of Sec. 4.1 (Eqs. 9-14): the hip torques that hold the torso of the
double pendulum (``pendulum.py``) upright while the ankle stays passive, and the friction-cone
decay loop of core-clipped.

Eq. 9 sets the torso axis's X, Y dynamics by pole placement (``StanceGains``); Eq. 10 solves
for the accelerations with zero ankle torque (``stance_accelerations``); Eq. 2 gives the
torques; Eqs. 11 and 14 keep the ground reaction force inside the friction cone
(``stance_torques``). The terms come from ``pendulum_terms`` (autograd, batched). Every
function is batched over a leading dimension B and works in float32 and float64;
``stance_torques`` returns plain values, the others are differentiable.
"""

from __future__ import annotations

from dataclasses import dataclass
from math import pi

import torch

from research.control.pendulum import PendulumParams, _frame_columns
from research.control.pendulum_terms import _stance_terms, _stance_terms_func, _StanceTerms, single_threaded
from research.envs.mjcf import GRAVITY_M_S2  # the model's gravity (m/s^2, along -z), defined once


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


def _constrained_accelerations(qd: torch.Tensor, terms: _StanceTerms, gains: StanceGains,
                               tilt_ref: torch.Tensor | None = None) -> torch.Tensor:
    """Eq. 10 from precomputed terms; shapes as in ``stance_accelerations``. ``tilt_ref``
    (B, 2): the torso axis's X, Y that Eq. 9 holds (None: 0, upright)."""
    to = dict(dtype=qd.dtype, device=qd.device)
    kp = torch.stack(torch.broadcast_tensors(*(torch.as_tensor(g, **to) for g in (gains.kp_x, gains.kp_y))), -1)
    kv = torch.stack(torch.broadcast_tensors(*(torch.as_tensor(g, **to) for g in (gains.kv_x, gains.kv_y))), -1)
    xy_rate = (terms.tilt_jacobian @ qd.unsqueeze(-1)).squeeze(-1)
    lhs = torch.cat([terms.D[:, :2], terms.tilt_jacobian], dim=1)
    tilt_err = terms.tilt_xy if tilt_ref is None else terms.tilt_xy - tilt_ref
    rhs = torch.cat([-terms.bias_force[:, :2], -kp * tilt_err - kv * xy_rate - terms.tilt_curvature], dim=1)
    qdd, info = torch.linalg.solve_ex(lhs, rhs)
    singular = info != 0
    if bool(singular.any()):  # a degenerate pendulum (e.g. a fallen torso lying flat): least squares there
        lstsq = torch.linalg.lstsq(lhs[singular], rhs[singular].unsqueeze(-1), driver="gelsd").solution.squeeze(-1)
        qdd = qdd.clone()
        qdd[singular] = lstsq
    return qdd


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
    left_cone: torch.Tensor
    """(B,) bool: Eq. 10's solution asked for a ground reaction force outside Eq. 11's cone, so
    that core-clipped's decay loop engaged (raw-core: would have engaged)."""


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
                   max_iters: int = MAX_DECAY_ITERS, measured_grf: torch.Tensor | None = None,
                   tilt_ref: torch.Tensor | None = None) -> StanceOutput:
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
        measured_grf: (B, 3) the ground's measured force on the stance foot (N, world), NaN
            where none is to be used; None: Eq. 11 on the model's force alone. Given, the cone
            is tested on ``measured + (F(qdd_n) - F(qdd))``: the measured force, with the
            change of the model's force that n decay steps make.
        tilt_ref: (B, 2) the torso axis's world X, Y that Eq. 9 holds (a leaned torso); None:
            0, the paper's upright torso.
    """
    return _stance_torques(q, qd, params, gains, mu, clip, decay, max_iters, measured_grf=measured_grf,
                           tilt_ref=tilt_ref)


def _stance_torques(q: torch.Tensor, qd: torch.Tensor, params: PendulumParams, gains: StanceGains, mu: float,
                    clip: bool, decay: float, max_iters: int, traced: bool = False,
                    measured_grf: torch.Tensor | None = None, tilt_ref: torch.Tensor | None = None) -> StanceOutput:
    """``stance_torques`` without its thread and grad settings. ``traced=True`` is the form
    ``torch.compile`` takes whole: the terms by ``_stance_terms_func`` and the decay loop run
    on every call, without the data-dependent check of whether any env left the cone (the
    outputs are the same: an env inside the cone keeps n = 0 and its qdd).

    ``measured_grf`` (B, 3), NaN where there is none: Eq. 11 is tested on the measured force
    plus the change that each decay step makes to the model's (the model's own force where
    NaN), so that the loop acts on the real contact (``stance_torques``)."""
    terms = (_stance_terms_func if traced else _stance_terms)(q, qd, params)
    qdd = _constrained_accelerations(qd, terms, gains, tilt_ref)
    total_mass = params.leg_mass + params.upper_mass
    grf = _grf(terms, qdd, total_mass)
    iterations = torch.zeros(q.shape[0], dtype=torch.int64, device=q.device)
    offset = 0.0 if measured_grf is None else torch.nan_to_num(measured_grf - grf)  # unmodelled force, or 0
    left_cone = ~_in_friction_cone(grf if measured_grf is None else grf + offset, mu)
    if clip and (traced or bool(left_cone.any())):
        qdd0 = torch.linalg.solve(terms.D, -terms.bias_force)
        shrink = 1 - (1 - decay) ** torch.arange(max_iters + 1, dtype=q.dtype, device=q.device)  # after n steps
        grf_steps = grf - shrink[:, None, None] * (grf - _grf(terms, qdd0, total_mass))  # (max_iters + 1, B, 3)
        inside = _in_friction_cone(grf_steps + offset, mu)  # (max_iters + 1, B)
        iterations = torch.where(inside.any(0), inside.long().argmax(0), max_iters)
        qdd = qdd - shrink[iterations].unsqueeze(-1) * (qdd - qdd0)
        grf = _grf(terms, qdd, total_mass)
    torque = (terms.D @ qdd.unsqueeze(-1)).squeeze(-1) + terms.bias_force
    return StanceOutput(torque=torque, qdd=qdd, grf=grf, iterations=iterations,
                        torso_torque_world=_torso_torque_world(q, torque[:, 2:]), left_cone=left_cone)
