"""Swing-leg IK relative to the COM (Eqs. 18-26) against finite differences and MuJoCo."""

from dataclasses import fields

import mujoco
import numpy as np
import pytest
import torch

from research.control.swing import foot_position_rel_com, swing_joint_velocities
from research.envs.kinematics import Kinematics, KinematicsOutput
from research.envs.mjcf import JOINT_NAMES, load_model

F64 = torch.float64
KNEE_MIN_RAD = 0.3
"""Random poses keep the knee this far from straight, the leg's singularity, so that the exact
inverse (damping 0) is well conditioned."""
FD_STEP_S = 1e-6
"""Central-difference time step (s). Truncation grows as (|qd| h)^2 and near-singular random poses
ask for |qd_swing| of a few hundred rad/s; round-off is ~1e-10 in float64."""


def _skew(w):
    """[w]x for w (B, 3) -> (B, 3, 3)."""
    zero = torch.zeros_like(w[:, 0])
    return torch.stack([
        torch.stack([zero, -w[:, 2], w[:, 1]], -1),
        torch.stack([w[:, 2], zero, -w[:, 0]], -1),
        torch.stack([-w[:, 1], w[:, 0], zero], -1),
    ], -2)


def _vee(m):
    """Axial vector of the skew part of m (B, 3, 3) -> (B, 3)."""
    s = 0.5 * (m - m.transpose(-1, -2))
    return torch.stack([s[:, 2, 1], s[:, 0, 2], s[:, 1, 0]], -1)


def _random_rotation(rng, batch):
    quat = rng.normal(size=(batch, 4))
    quat /= np.linalg.norm(quat, axis=1, keepdims=True)
    mats = np.zeros((batch, 9))
    for i in range(batch):
        mujoco.mju_quat2Mat(mats[i], quat[i])
    return torch.tensor(mats.reshape(batch, 3, 3)), quat


def _random_joints(rng, batch):
    lo, hi = load_model(1.8).jnt_range[1:].T.copy()
    lo[[JOINT_NAMES.index(f"{s}_knee") for s in ("left", "right")]] = KNEE_MIN_RAD
    return torch.tensor(rng.uniform(lo, hi, size=(batch, 12)))


def _random_problem(seed, heights):
    """Joint angles, torso rotation and body angular velocity, joint rates, targets; mixed swing sides."""
    rng = np.random.default_rng(seed)
    B = len(heights)
    R, _ = _random_rotation(rng, B)
    w_body = torch.tensor(rng.normal(size=(B, 3)))
    return dict(
        kin=Kinematics(heights),
        q=_random_joints(rng, B),
        R=R,
        w_body=w_body,
        R_dot=R @ _skew(w_body),
        qd=torch.tensor(rng.normal(size=(B, 12))),
        swing_side=torch.tensor(rng.integers(0, 2, size=B)),
        foot_vel_des=torch.tensor(rng.normal(size=(B, 3))),
        com_height=torch.tensor(rng.uniform(0.8, 1.2, size=B)),
        com_height_rate=torch.tensor(rng.normal(scale=0.2, size=B)),
        foot_angvel_des=torch.tensor(rng.normal(size=(B, 3))),
    )


def _solve(p, foot_angvel_des, damping=0.0):
    return swing_joint_velocities(
        p["kin"](p["q"]), p["R"], p["R_dot"], p["qd"], p["swing_side"], p["foot_vel_des"],
        p["com_height_rate"], foot_angvel_des, damping=damping,
    )


def _with_swing(p, qd_swing):
    """(B, 12) joint rates: the stance leg's from p, the swing leg's replaced by qd_swing."""
    legs = p["qd"].reshape(-1, 2, 6).clone()
    legs[torch.arange(legs.shape[0]), p["swing_side"]] = qd_swing
    return legs.reshape(-1, 12)


def _state_at(p, qd_full, t):
    """Joint angles, torso rotation and COM height at time t along the test motion."""
    q = p["q"] + t * qd_full
    R = p["R"] @ torch.linalg.matrix_exp(t * _skew(p["w_body"]))
    return q, R, p["com_height"] + t * p["com_height_rate"]


def _foot_rotation(p, qd_full, t):
    """(B, 3, 3) world orientation of the swing sole at time t."""
    q, R, _ = _state_at(p, qd_full, t)
    fk = p["kin"].chain.forward_kinematics(q)
    soles = torch.stack([fk[f"{s}_sole"].get_matrix()[:, :3, :3] for s in ("left", "right")], 1)
    return R @ soles[torch.arange(q.shape[0]), p["swing_side"]]


@pytest.mark.parametrize("target", ["zero", "random"])
def test_eq26_reproduces_the_commanded_foot_velocity(target):
    """Finite differences of Eq. 18 along q(t) = q0 + t qd, R(t) = R0 expm(t [w]x),
    z_c(t) = z_c0 + t z_c-dot reproduce X_f-dot and the foot angular velocity target."""
    p = _random_problem(0, [1.8, 1.5, 2.1, 1.8, 1.65, 1.95, 1.4, 2.2])
    angvel_des = p["foot_angvel_des"] if target == "random" else None
    qd_full = _with_swing(p, _solve(p, angvel_des))

    def x_f(t):
        q, R, z = _state_at(p, qd_full, t)
        return foot_position_rel_com(p["kin"](q), R, z, p["swing_side"])

    h = FD_STEP_S
    vel = (x_f(h) - x_f(-h)) / (2 * h)
    rot_rate = (_foot_rotation(p, qd_full, h) - _foot_rotation(p, qd_full, -h)) / (2 * h)
    angvel = _vee(rot_rate @ _foot_rotation(p, qd_full, 0.0).transpose(-1, -2))
    angvel_target = torch.zeros_like(angvel) if angvel_des is None else angvel_des
    lin_err = ((vel - p["foot_vel_des"]).norm(dim=-1) / p["foot_vel_des"].norm(dim=-1)).max().item()
    ang_err = (angvel - angvel_target).norm(dim=-1).max().item()
    print(f"target {target}: max relative foot-velocity error {lin_err:.1e}, max angular-velocity error {ang_err:.1e} rad/s")
    assert lin_err < 1e-6
    assert ang_err < 1e-6


def test_foot_position_matches_mujoco():
    rng = np.random.default_rng(2)
    for height in (1.8, 1.5):
        model = load_model(height)
        data = mujoco.MjData(model)
        B = 6
        q = _random_joints(rng, B)
        _, quat = _random_rotation(rng, B)
        kin_out = Kinematics([height] * B)(q)
        torso = model.body("torso").id
        R, com_z, ref = [], [], {0: [], 1: []}
        for i in range(B):
            data.qpos[:3], data.qpos[3:7], data.qpos[7:] = rng.normal(size=3), quat[i], q[i].numpy()
            mujoco.mj_forward(model, data)
            R.append(data.xmat[torso].reshape(3, 3).copy())
            com = data.subtree_com[torso].copy()
            com_z.append(com[2])
            for side, name in enumerate(("left_sole", "right_sole")):
                foot = data.site_xpos[model.site(name).id]
                ref[side].append([foot[0] - com[0], foot[1] - com[1], foot[2]])
        R, com_z = torch.tensor(np.array(R)), torch.tensor(com_z)
        sides = torch.tensor(rng.integers(0, 2, size=B))
        mixed = foot_position_rel_com(kin_out, R, com_z, sides)
        for side in (0, 1):
            out = foot_position_rel_com(kin_out, R, com_z, side)
            err = (out - torch.tensor(ref[side])).abs().max().item()
            print(f"height {height} side {side}: max |X_f - MuJoCo| {err:.1e} m")
            assert err < 1e-9
            torch.testing.assert_close(mixed[sides == side], out[sides == side], rtol=0, atol=0)


def test_a_mixed_batch_equals_one_at_a_time():
    heights = [1.8, 1.5, 2.1, 1.65, 1.95]
    p = _random_problem(3, heights)
    p["swing_side"] = torch.tensor([0, 1, 1, 0, 1])
    batch = _solve(p, p["foot_angvel_des"], damping=1e-3)
    for i, h in enumerate(heights):
        one = {k: v[i : i + 1] for k, v in p.items() if isinstance(v, torch.Tensor)}
        one["kin"] = Kinematics([h])
        torch.testing.assert_close(batch[i : i + 1], _solve(one, one["foot_angvel_des"], damping=1e-3), rtol=0, atol=1e-12)


def test_damping_bounds_the_rates_at_the_straight_knee():
    """Straight leg (q = 0) is near-singular; damped least squares keeps |qd| <= |b| / (2 damping)."""
    kin = Kinematics([1.8])
    out = kin(torch.zeros(1, 12, dtype=F64))
    eye, zero = torch.eye(3, dtype=F64)[None], torch.zeros(1, 3, 3, dtype=F64)
    foot_vel = torch.tensor([[0.0, 0.0, 0.1]], dtype=F64)  # b = [0, 0, 0.1, 0, 0, 0]
    args = (out, eye, zero, torch.zeros(1, 12, dtype=F64), torch.tensor([0]), foot_vel, torch.zeros(1, dtype=F64))
    damping = 1e-2
    damped = swing_joint_velocities(*args, damping=damping)
    exact = swing_joint_velocities(*args, damping=0.0)
    assert damped.norm() <= foot_vel.norm() / (2 * damping)
    assert exact.norm() > 10 * foot_vel.norm() / (2 * damping)


def test_float32_and_gradients():
    """float32 kinematics in, float32 rates out, close to float64. (The float32 inputs are cast
    from a float64 ``Kinematics``: ``Kinematics(dtype=float32)`` converts the chain it shares
    with every other instance in place.)"""
    p = _random_problem(4, [1.8, 1.6, 2.0])
    ref = _solve(p, p["foot_angvel_des"], damping=1e-3)
    kin_out = p["kin"](p["q"])
    out32_kin = KinematicsOutput(**{f.name: getattr(kin_out, f.name).float() for f in fields(kin_out)})
    f32 = {k: p[k].float() for k in ("R", "R_dot", "qd", "foot_vel_des", "com_height_rate", "foot_angvel_des")}
    out32 = swing_joint_velocities(
        out32_kin, f32["R"], f32["R_dot"], f32["qd"], p["swing_side"], f32["foot_vel_des"],
        f32["com_height_rate"], f32["foot_angvel_des"], damping=1e-3,
    )
    assert out32.dtype == torch.float32
    print("float32 vs float64 max abs difference:", (out32.double() - ref).abs().max().item())
    torch.testing.assert_close(out32.double(), ref, rtol=1e-3, atol=1e-3)
    q = p["q"].clone().requires_grad_()
    _solve(dict(p, q=q), p["foot_angvel_des"], damping=1e-3).square().sum().backward()
    assert torch.isfinite(q.grad).all() and q.grad.abs().max() > 0
