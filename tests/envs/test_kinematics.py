"""Torso-rooted kinematics (pytorch-kinematics) against MuJoCo's own mj_jac* functions."""

import mujoco
import numpy as np
import pytest
import torch

from research.envs.kinematics import Kinematics, _nominal_tables
from research.envs.mjcf import JOINT_NAMES, load_model

HEIGHTS = (1.3, 1.4, 1.8, 2.2, 2.3)
CONFIGS = 20
TOL = 1e-9


def _random_state(model, rng):
    """Random joint angles within range and a random torso pose (position, orientation)."""
    q = rng.uniform(model.jnt_range[1:, 0], model.jnt_range[1:, 1])
    quat = rng.normal(size=4)
    return q, rng.normal(size=3), quat / np.linalg.norm(quat)


def _mujoco_reference(model, data, q, pos, quat):
    data.qpos[:3], data.qpos[3:7], data.qpos[7:] = pos, quat, q
    mujoco.mj_forward(model, data)
    tid = model.body("torso").id
    R = data.xmat[tid].reshape(3, 3)  # torso -> world
    to_torso = lambda v: R.T @ v  # noqa: E731
    ref = {"com": to_torso(data.subtree_com[tid] - data.xpos[tid])}
    jac = np.zeros((3, model.nv))
    mujoco.mj_jacSubtreeCom(model, data, jac, tid)
    ref["com_jacobian"] = R.T @ jac[:, 6:]
    for k, side in enumerate(("left", "right")):
        sid = model.site(f"{side}_sole").id
        jp, jr = np.zeros((3, model.nv)), np.zeros((3, model.nv))
        mujoco.mj_jacSite(model, data, jp, jr, sid)
        cols = slice(6 + 6 * k, 12 + 6 * k)
        ref[f"{side}_sole"] = to_torso(data.site_xpos[sid] - data.xpos[tid])
        ref[f"{side}_jac"] = np.vstack([R.T @ jp[:, cols], R.T @ jr[:, cols]])
        ref[f"{side}_hip"] = to_torso(data.xpos[model.body(f"{side}_hip_z_link").id] - data.xpos[tid])
    return ref


@pytest.mark.parametrize("height", HEIGHTS)
def test_kinematics_match_mujoco(height):
    model = load_model(height)
    data = mujoco.MjData(model)
    rng = np.random.default_rng(int(height * 100))
    states = [_random_state(model, rng) for _ in range(CONFIGS)]
    kin = Kinematics([height] * CONFIGS)
    out = kin(torch.tensor(np.array([s[0] for s in states])))
    errors = {k: 0.0 for k in ("sole", "foot_jacobian", "com", "com_jacobian", "hip")}
    for i, state in enumerate(states):
        ref = _mujoco_reference(model, data, *state)
        errors["com"] = max(errors["com"], np.abs(out.com[i].numpy() - ref["com"]).max())
        errors["com_jacobian"] = max(errors["com_jacobian"], np.abs(out.com_jacobian[i].numpy() - ref["com_jacobian"]).max())
        for k, side in enumerate(("left", "right")):
            errors["sole"] = max(errors["sole"], np.abs(out.sole_pos[i, k].numpy() - ref[f"{side}_sole"]).max())
            errors["foot_jacobian"] = max(
                errors["foot_jacobian"], np.abs(out.foot_jacobian[i, k].numpy() - ref[f"{side}_jac"]).max()
            )
            errors["hip"] = max(errors["hip"], np.abs(out.hip_pos[i, k].numpy() - ref[f"{side}_hip"]).max())
    print(f"height {height}: max abs error vs MuJoCo", {k: f"{v:.1e}" for k, v in errors.items()})
    assert max(errors.values()) < TOL, errors


def test_a_mixed_batch_equals_one_at_a_time():
    heights = [1.4, 1.8, 2.2, 1.55]
    q = torch.tensor(np.random.default_rng(0).uniform(-0.4, 0.4, (4, 12)))
    batch = Kinematics(heights)(q)
    for i, h in enumerate(heights):
        one = Kinematics([h])(q[i : i + 1])
        for field in ("sole_pos", "foot_jacobian", "com", "com_jacobian", "hip_pos"):
            torch.testing.assert_close(getattr(batch, field)[i], getattr(one, field)[0], rtol=0, atol=1e-14)


def test_gradients_flow_and_agree_with_the_jacobians():
    kin = Kinematics([1.8])
    q = torch.tensor(np.random.default_rng(3).uniform(-0.4, 0.4, (1, 12)), requires_grad=True)
    j_com = torch.autograd.functional.jacobian(lambda x: kin(x).com[0], q)[:, 0]
    torch.testing.assert_close(j_com, kin(q).com_jacobian[0], rtol=0, atol=1e-12)
    j_sole = torch.autograd.functional.jacobian(lambda x: kin(x).sole_pos[0, 1], q)[:, 0, 6:]
    torch.testing.assert_close(j_sole, kin(q).foot_jacobian[0, 1, :3], rtol=0, atol=1e-12)
    kin(q).com_jacobian.sum().backward()  # second derivatives pass too (Eq. 6 needs them)
    assert q.grad is not None and torch.isfinite(q.grad).all() and q.grad.abs().sum() > 0


def test_foot_jacobian_agrees_with_pytorch_kinematics_serial_chain():
    import pytorch_kinematics as pk

    chain = _nominal_tables()[0]
    q = torch.tensor(np.random.default_rng(5).uniform(-0.4, 0.4, (3, 12)))
    out = Kinematics([1.8] * 3)(q)
    for k, side in enumerate(("left", "right")):
        serial = pk.SerialChain(chain, f"{side}_sole", "torso", dtype=torch.float64)  # float32 offsets: ~1e-8
        assert serial.get_joint_parameter_names() == list(JOINT_NAMES[6 * k : 6 * k + 6])
        torch.testing.assert_close(serial.jacobian(q[:, 6 * k : 6 * k + 6]), out.foot_jacobian[:, k], rtol=0, atol=1e-7)


def test_bad_shape_and_stature_are_clear_errors():
    with pytest.raises(ValueError, match=r"q must have shape \(2, 12\)"):
        Kinematics([1.8, 1.8])(torch.zeros(2, 6, dtype=torch.float64))
    with pytest.raises(ValueError, match="supported range"):
        Kinematics([2.9])


def test_gravity_torques_match_mujoco_for_a_leg_in_the_air():
    """With the torso held still (qvel = 0), MuJoCo's bias force on the leg joints is gravity."""
    model = load_model(1.8)
    data = mujoco.MjData(model)
    rng = np.random.default_rng(7)
    q, pos, quat = _random_state(model, rng)
    data.qpos[:3], data.qpos[3:7], data.qpos[7:] = pos, quat, q
    mujoco.mj_forward(model, data)
    R = data.xmat[model.body("torso").id].reshape(3, 3)
    out = Kinematics([1.8])(torch.tensor(q[None]))
    tau = out.gravity_torques(torch.tensor((R.T @ model.opt.gravity)[None]))
    np.testing.assert_allclose(tau[0].numpy(), data.qfrc_bias[6:], atol=1e-9)


def test_foot_rotation_matches_mujoco():
    model = load_model(1.8)
    data = mujoco.MjData(model)
    q, pos, quat = _random_state(model, np.random.default_rng(8))
    data.qpos[:3], data.qpos[3:7], data.qpos[7:] = pos, quat, q
    mujoco.mj_forward(model, data)
    R = data.xmat[model.body("torso").id].reshape(3, 3)
    out = Kinematics([1.8])(torch.tensor(q[None]))
    for k, side in enumerate(("left", "right")):
        foot = data.xmat[model.body(f"{side}_foot").id].reshape(3, 3)
        np.testing.assert_allclose(out.foot_rot[0, k].numpy(), R.T @ foot, atol=1e-12)


def test_a_float32_instance_leaves_float64_ones_exact():
    q = torch.tensor(np.random.default_rng(9).uniform(-0.4, 0.4, (2, 12)))
    before = Kinematics([1.8, 1.8])(q).sole_pos
    Kinematics([1.8, 1.8], dtype=torch.float32)(q.float())
    after = Kinematics([1.8, 1.8])(q).sole_pos
    assert after.dtype == torch.float64 and torch.equal(before, after)


@pytest.mark.parametrize("height", (1.4, 1.8, 2.2))
def test_leg_mass_matrix_matches_mujoco(height):
    """The leg block of MuJoCo's floating-base mass matrix (mj_fullM) is the fixed-torso leg inertia."""
    model = load_model(height)
    model.dof_armature[:] = 0.0
    data = mujoco.MjData(model)
    rng = np.random.default_rng(11)
    kin = Kinematics([height])
    for _ in range(5):
        q, pos, quat = _random_state(model, rng)
        data.qpos[:3], data.qpos[3:7], data.qpos[7:] = pos, quat, q
        mujoco.mj_forward(model, data)
        full = np.zeros((model.nv, model.nv))
        mujoco.mj_fullM(model, data, full)
        out = kin(torch.tensor(q[None]))
        for side in (0, 1):
            cols = slice(6 + 6 * side, 12 + 6 * side)
            # Exact at 1.8 m; elsewhere the 1 g joint links' inertia does not follow the scaling (~1e-6).
            atol = 1e-10 if height == 1.8 else 1e-5
            np.testing.assert_allclose(kin.leg_mass_matrix(out, side)[0].numpy(), full[cols, cols], atol=atol)
