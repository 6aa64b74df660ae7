"""Swing-leg inverse kinematics relative to the centre of mass (Sec. 4.2, Eqs. 18-26).

The swing foot is placed relative to the COM in the horizontal plane and relative to the
ground vertically (Eq. 18), so that sudden COM motion does not drive the foot into the
ground. Joint velocities follow from the time derivative of Eq. 18 (Eqs. 20-26).

Frames and symbols (B = batch size; legs 0 = left, 1 = right):
    torso frame: +x forward, +y left, +z up, origin at the torso's geometric centre; every
        ``KinematicsOutput`` field is in it.
    R: (B, 3, 3) torso-to-world rotation (world = R @ torso). The paper calls R the "rotation
        from global to body-fixed coordinates" but multiplies body-frame vectors by it; the
        rotation that does so is this one.
    R_dot: (B, 3, 3) its time derivative; for a body-frame angular velocity w,
        R_dot = R [w]x and the world angular velocity is vee(R_dot R^T) = R w.
    X_f: (B, 3) world frame; x, y: swing foot minus COM (m); z: absolute foot height (m).
"""

from __future__ import annotations

import torch

from research.envs.kinematics import LEG_DOF, KinematicsOutput


def _of_leg(x: torch.Tensor, side) -> torch.Tensor:
    """Per-env leg selection: x (B, 2, ...) -> (B, ...) at leg ``side`` (int or (B,) long)."""
    batch = torch.arange(x.shape[0], device=x.device)
    return x[batch, torch.as_tensor(side, device=x.device).expand(x.shape[0])]


def _foot_minus_com(kin_out: KinematicsOutput, side) -> torch.Tensor:
    """X_c-h + F = (X_GC-hip - X_GC-COM) + (sole - X_GC-hip) of Eqs. 18-19, (B, 3), torso frame, m."""
    hip = _of_leg(kin_out.hip_pos, side)
    com_to_hip = hip - kin_out.com  # X_c-h, Eq. 19
    hip_to_foot = _of_leg(kin_out.sole_pos, side) - hip  # F(q)
    return com_to_hip + hip_to_foot


def _vertical(z: torch.Tensor) -> torch.Tensor:
    """[0, 0, z] for z (B,) -> (B, 3)."""
    zero = torch.zeros_like(z)
    return torch.stack([zero, zero, z], dim=-1)


def foot_position_rel_com(kin_out: KinematicsOutput, R, com_height_world, side) -> torch.Tensor:
    """Eq. 18: X_f = [0, 0, z_c] + R (X_c-h + F(q)).

    Args:
        kin_out: ``Kinematics`` output at the current joint angles (torso frame).
        R: (B, 3, 3) torso-to-world rotation.
        com_height_world: (B,) z_c, the COM's world height, m.
        side: which foot, 0 left / 1 right: an int, or a (B,) long tensor per env.

    Returns:
        (B, 3) X_f, world frame: [foot - COM in x, foot - COM in y, foot height], m.
    """
    rel = (R @ _foot_minus_com(kin_out, side)[..., None]).squeeze(-1)
    return _vertical(com_height_world) + rel


def swing_joint_velocities(
    kin_out: KinematicsOutput,
    R,
    R_dot,
    qd,
    swing_side,
    foot_vel_des,
    com_height_rate,
    foot_angvel_des=None,
    damping: float = 1e-3,
) -> torch.Tensor:
    """Eq. 26: swing-leg joint velocities that move X_f (Eq. 18) at ``foot_vel_des``.

    Differentiating Eq. 18 with X_c-h-dot = -J_GC-COM qd (Eqs. 21-23) and F-dot = J_k qd_swing
    (Eq. 24) gives Eq. 25, whose position rows are

        R (J_k - J_GC-COM-swing) qd_swing
            = X_f-dot - [0, 0, z_c-dot] - R_dot (X_GC-hip - X_GC-COM + F) + R J_GC-COM-stance qd_stance.

    (The hip-relative term enters with the sign of Eq. 18: X_c-h + F = sole - COM.)
    These are 3 equations in 6 unknowns. The foot's angular velocity pins the rest: it is
    w_torso + R J_k,ang qd_swing in the world, with w_torso = vee(R_dot R^T), and is set to
    ``foot_angvel_des`` (zero by default: the foot keeps its world orientation). The stacked
    6 x 6 system A qd_swing = b is solved by damped least squares,
    qd_swing = A^T (A A^T + damping^2 I)^-1 b, which bounds |qd_swing| by |b| / (2 damping)
    near singular poses (knee straight); damping = 0 is the exact inverse of Eq. 26.

    Args:
        kin_out: ``Kinematics`` output at the current joint angles (torso frame).
        R: (B, 3, 3) torso-to-world rotation.
        R_dot: (B, 3, 3) its time derivative, 1/s.
        qd: (B, 12) joint velocities, rad/s; only the stance leg's six are used.
        swing_side: (B,) long, 0 where the left leg swings, 1 where the right does.
        foot_vel_des: (B, 3) X_f-dot, the desired rate of Eq. 18's X_f, world, m/s.
        com_height_rate: (B,) z_c-dot, the COM's vertical world velocity, m/s.
        foot_angvel_des: (B, 3) desired swing-foot angular velocity, world, rad/s; None: zero.
        damping: damped-least-squares factor (same units as A: m and dimensionless), a float
            or (B,).

    Returns:
        (B, 6) swing-leg joint velocities, rad/s, ordered hip_z, hip_y, hip_x, knee,
        ankle_y, ankle_x.
    """
    stance_side = 1 - swing_side
    j_foot = _of_leg(kin_out.foot_jacobian, swing_side)  # (B, 6, 6) J_k, rows [v; w]
    j_com = kin_out.com_jacobian.unflatten(-1, (2, LEG_DOF)).transpose(1, 2)  # (B, 2, 3, 6)
    qd_stance = _of_leg(qd.unflatten(-1, (2, LEG_DOF)), stance_side)  # (B, 6)

    a_lin = R @ (j_foot[:, :3] - _of_leg(j_com, swing_side))
    b_lin = (
        foot_vel_des
        - _vertical(com_height_rate)
        - (R_dot @ _foot_minus_com(kin_out, swing_side)[..., None]).squeeze(-1)
        + (R @ _of_leg(j_com, stance_side) @ qd_stance[..., None]).squeeze(-1)
    )

    spin = R_dot @ R.transpose(-1, -2)  # [w_torso]x, world
    spin = 0.5 * (spin - spin.transpose(-1, -2))
    w_torso = torch.stack([spin[:, 2, 1], spin[:, 0, 2], spin[:, 1, 0]], dim=-1)
    a_ang = R @ j_foot[:, 3:]
    b_ang = -w_torso if foot_angvel_des is None else foot_angvel_des - w_torso

    a = torch.cat([a_lin, a_ang], dim=-2)  # (B, 6, 6)
    b = torch.cat([b_lin, b_ang], dim=-1)  # (B, 6)
    eye = torch.eye(a.shape[-1], dtype=a.dtype, device=a.device)
    damping = torch.as_tensor(damping, dtype=a.dtype, device=a.device)
    damping = damping.reshape(-1, 1, 1) if damping.dim() else damping  # a float, or one per env
    y = torch.linalg.solve(a @ a.transpose(-1, -2) + damping**2 * eye, b[..., None])
    return (a.transpose(-1, -2) @ y).squeeze(-1)
