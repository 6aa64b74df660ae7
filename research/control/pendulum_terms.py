"""The terms of the stance controller's hot path (Eqs. 2, 8, 10 and the ground reaction
force) by batched reverse-mode autograd of the pendulum's T, V, X, Y and COM
(``pendulum.py``): ~3 ms for B = 64 on a 2-core CPU, where ``pendulum.dynamics``' full
matrices take ~0.1 s. The tests hold the two equal. Also the hot path's thread setting
(``single_threaded``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, fields
from functools import wraps

import torch
from torch.func import grad

from research.control.pendulum import PendulumParams, _com, _frame_columns, _kinetic_energy, _potential_energy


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
