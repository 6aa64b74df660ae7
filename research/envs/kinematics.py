"""Batched, differentiable leg and centre-of-mass kinematics relative to the torso.

Forward kinematics comes from pytorch-kinematics, built from the same MJCF as the
simulation (``build_mjcf(..., free_joint=False)``), rooted at the torso's geometric centre.
Every quantity is expressed in the **torso frame** (+x forward, +y left, +z up; m, rad).

Mixed statures in one batch: every length of the body scales with ``height / 1.8``
(``research.envs.body``), so positions at stature h are ``h / 1.8`` times those of the
nominal chain at the same joint angles, rotations are unchanged, and only the segment masses
need evaluating per stature. One chain therefore serves a whole batch of different bodies.

Jacobians are geometric: for a revolute joint j with world axis a_j at point p_j, the
column for a point c downstream is a_j x (c - p_j). For the whole-body COM this sums over
the bodies below j, which is (m_below_j / M) a_j x (com_below_j - p_j).
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from functools import lru_cache

import mujoco
import numpy as np
import pytorch_kinematics as pk
import torch

from research.envs.body import NOMINAL_HEIGHT_M, body_spec
from research.envs.mjcf import JOINT_NAMES, SIDES, build_mjcf

LEG_DOF = 6
"""Joints per leg; q is ordered left leg then right leg, as JOINT_NAMES."""


@lru_cache(maxsize=1)
def _nominal_tables():
    """Chain, joint axes and body inertial data of the nominal 1.8 m model (cached, float64, CPU)."""
    xml = build_mjcf(NOMINAL_HEIGHT_M, free_joint=False)
    model = mujoco.MjModel.from_xml_string(xml)
    chain = pk.build_chain_from_mjcf(xml, body="torso").to(dtype=torch.float64)
    assert tuple(chain.get_joint_parameter_names()) == JOINT_NAMES
    _offsets_in_float64(chain, model)
    bodies = [model.body(i).name for i in range(1, model.nbody)]  # skip world
    body_ids = list(range(1, model.nbody))
    # Which joint each body hangs below: below[j, b] = 1 if body b moves with joint j.
    below = torch.zeros(len(JOINT_NAMES), len(bodies), dtype=torch.float64)
    for bi, b in enumerate(body_ids):
        node = b
        while node > 0:
            for k in range(model.body_jntnum[node]):
                below[JOINT_NAMES.index(model.joint(model.body_jntadr[node] + k).name), bi] = 1.0
            node = model.body_parentid[node]
    joint_bodies = [model.body(model.joint(name).bodyid[0]).name for name in JOINT_NAMES]
    axes = torch.stack([chain.find_frame(b).joint.axis.to(torch.float64) for b in joint_bodies])
    ipos = torch.tensor(model.body_ipos[1:], dtype=torch.float64)
    nominal_mass = torch.tensor(model.body_mass[1:], dtype=torch.float64)
    inertia = []  # rotational inertia about each body's COM, body frame
    for b in body_ids:
        rot = np.zeros(9)
        mujoco.mju_quat2Mat(rot, model.body_iquat[b])
        rot = rot.reshape(3, 3)
        inertia.append(rot @ np.diag(model.body_inertia[b]) @ rot.T)
    inertia = torch.tensor(np.array(inertia), dtype=torch.float64)
    return chain, bodies, joint_bodies, below, axes, ipos, nominal_mass, inertia


def _offsets_in_float64(chain: pk.Chain, model: mujoco.MjModel) -> None:
    """Re-read each frame's fixed offset from the compiled model in float64.

    pytorch-kinematics 0.10's MJCF loader stores link offsets in float32 whatever the chain's
    dtype, which limits its positions to ~1e-8 m; the checks against MuJoCo want ~1e-12.
    Every joint sits at its body's origin (joint pos 0), so a frame's offset is the body's
    (or site's) pos and quat.
    """
    for idx, name in chain.idx_to_frame.items():
        if idx == 0:
            continue  # the root: identity
        obj = model.body(name) if mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name) >= 0 else model.site(name)
        rot = np.zeros(9)
        mujoco.mju_quat2Mat(rot, obj.quat)
        offset = np.eye(4)
        offset[:3, :3], offset[:3, 3] = rot.reshape(3, 3), obj.pos
        chain._static_offsets[idx] = torch.from_numpy(offset)


def _segment_of(body: str) -> str | None:
    """Table 1 segment whose mass a body carries, or None for a light joint link."""
    if body.endswith("_link"):
        return None
    for side in SIDES:
        if body.startswith(side + "_"):
            return body[len(side) + 1 :]
    return body


@dataclass
class KinematicsOutput:
    """All torso-frame kinematics of a batch at one configuration (B = batch size).

    sole_pos: (B, 2, 3) left and right sole centres, m.
    foot_jacobian: (B, 2, 6, 6) J_k of Eq. 24: rows [v; w] of each sole w.r.t. its own leg's
        six joints (left leg: q[:, :6]; right leg: q[:, 6:]).
    com: (B, 3) X_GC-COM of Eq. 19, whole-body COM relative to the torso centre, m.
    com_jacobian: (B, 3, 12) J_GC-COM of Eq. 22, w.r.t. all 12 joints; ``[..., :6]`` is
        J_GC-COM-l and ``[..., 6:]`` is J_GC-COM-r of Eq. 23.
    hip_pos: (B, 2, 3) X_GC-hip, torso centre to each hip joint, m (configuration-independent).
    foot_rot: (B, 2, 3, 3) orientation of each foot (torso frame <- foot frame).
    joint_pos: (B, 12, 3) position of each joint's axis point, m.
    joint_axis: (B, 12, 3) unit axis of each joint.
    subtree_mass: (B, 12) mass moved by each joint (the bodies below it), kg.
    subtree_com: (B, 12, 3) COM of the bodies below each joint, m.
    body_com: (B, nb, 3) each body's COM, m; body_rot: (B, nb, 3, 3) its orientation.
    """

    sole_pos: torch.Tensor
    foot_jacobian: torch.Tensor
    com: torch.Tensor
    com_jacobian: torch.Tensor
    hip_pos: torch.Tensor
    foot_rot: torch.Tensor
    joint_pos: torch.Tensor
    joint_axis: torch.Tensor
    subtree_mass: torch.Tensor
    subtree_com: torch.Tensor
    body_com: torch.Tensor
    body_rot: torch.Tensor

    def gravity_torques(self, gravity_torso: torch.Tensor) -> torch.Tensor:
        """(B, 12) joint torques that hold each joint's subtree against gravity, N m.

        gravity_torso: (B, 3) gravitational acceleration in the torso frame (R^T [0, 0, -9.81]).
        Exact for a leg in the air (its subtree is all that the joint carries); meaningless for
        a stance leg, which carries the body through the ground.
        """
        weight = self.subtree_mass[..., None] * gravity_torso[:, None, :]
        moment = torch.linalg.cross(self.subtree_com - self.joint_pos, weight)
        return -(moment * self.joint_axis).sum(-1)


class Kinematics:
    """Torso-rooted kinematics for a batch of exo-bipeds, possibly of different statures.

    Args:
        heights_m: (B,) statures (m), or one float for every env.
        dtype, device: of every returned tensor; float64 for tests against MuJoCo.
    """

    def __init__(self, heights_m, dtype=torch.float64, device="cpu"):
        chain, bodies, joint_bodies, below, axes, ipos, nominal_mass, inertia = _nominal_tables()
        heights = torch.as_tensor(heights_m, dtype=torch.float64).reshape(-1)
        specs = [body_spec(float(h)) for h in heights]  # validates each stature
        self.dtype, self.device = dtype, torch.device(device)
        # .to() converts a chain in place: copy the cached float64 chain first.
        self.chain = copy.deepcopy(chain).to(dtype=dtype, device=self.device)
        self.bodies, self.joint_bodies = bodies, joint_bodies
        self._body_frames = self.chain.get_frame_indices(*bodies)
        self._sole_frames = self.chain.get_frame_indices("left_sole", "right_sole")
        self._joint_body_idx = torch.tensor([bodies.index(b) for b in joint_bodies], device=self.device)
        self._foot_body_idx = torch.tensor([bodies.index(b) for b in ("left_foot", "right_foot")], device=self.device)
        masses = []
        for spec in specs:
            masses.append([
                spec.segments[seg].mass_kg if (seg := _segment_of(b)) else float(nominal_mass[i])
                for i, b in enumerate(bodies)
            ])
        to = dict(dtype=dtype, device=self.device)
        self.mass = torch.tensor(masses, **to)  # (B, nb) kg
        self.total_mass = self.mass.sum(-1)  # (B,) kg
        self.scale = (heights / NOMINAL_HEIGHT_M).to(**to)  # (B,)
        self.below = below.to(**to)  # (12, nb)
        self.axes = axes.to(**to)  # (12, 3), in each joint's body frame
        self.ipos = ipos.to(**to)  # (nb, 3), nominal, body frame
        # Every body is a box (or a light link) scaled uniformly with stature: its inertia is the
        # nominal one times its mass ratio times the length scale squared.
        ratio = self.mass / nominal_mass.to(**to)
        self.inertia = inertia.to(**to)[None] * (ratio * self.scale[:, None] ** 2)[..., None, None]  # (B, nb, 3, 3)
        hips = torch.tensor([s.hip_offset_m for s in specs], **to)  # (B, 3), left hip
        self.hip_pos = torch.stack([hips, hips * torch.tensor([1.0, -1.0, 1.0], **to)], dim=1)
        # Each leg's bodies are contiguous and alike in order (hip links ... foot): the swing-leg
        # mass matrix sums over them only, with below[j, b] as seen from the leg's own joints.
        leg0 = [bodies.index(f"{side}_hip_z_link") for side in ("left", "right")]
        self._leg_bodies = leg0[1] - leg0[0]
        self._leg_body0 = torch.tensor(leg0, device=self.device)
        self._leg_below = self.below[:LEG_DOF, leg0[0]:leg0[1]]  # (6, nl)
        assert torch.equal(self._leg_below, self.below[LEG_DOF:, leg0[1]:leg0[1] + self._leg_bodies])
        assert leg0[1] + self._leg_bodies == len(bodies) and self.below[:, :leg0[0]].sum() == 0

    @property
    def batch_size(self) -> int:
        return self.scale.shape[0]

    def __call__(self, q: torch.Tensor) -> KinematicsOutput:
        """Kinematics at joint angles ``q`` (B, 12) rad, ordered as JOINT_NAMES."""
        if q.shape != (self.batch_size, len(JOINT_NAMES)):
            raise ValueError(f"q must have shape ({self.batch_size}, {len(JOINT_NAMES)}), got {tuple(q.shape)}")
        # Every frame's torso-frame transform in one (frames, B, 4, 4) tensor; the frames we
        # need are gathered by index (cheaper than pytorch-kinematics' per-frame Transform3d dict).
        fk = self.chain.forward_kinematics_tensor(q.to(self.dtype))
        s = self.scale[:, None, None]
        mat_b = fk[self._body_frames].transpose(0, 1)  # (B, nb, 4, 4)
        # Nominal-geometry positions; scaled to each stature below.
        rot_b, org_b = mat_b[..., :3, :3], mat_b[..., :3, 3]  # (B, nb, 3, 3), (B, nb, 3)
        com_b = org_b + (rot_b @ self.ipos[None, :, :, None]).squeeze(-1)  # (B, nb, 3)
        joint_org, joint_rot = org_b[:, self._joint_body_idx], rot_b[:, self._joint_body_idx]  # (B, 12, 3 [, 3])
        joint_axis = (joint_rot @ self.axes[None, :, :, None]).squeeze(-1)  # (B, 12, 3)

        m = self.mass  # (B, nb)
        com = (m[..., None] * com_b).sum(1) / self.total_mass[:, None]  # (B, 3) nominal geometry
        m_below = m @ self.below.T  # (B, 12)
        com_below = torch.einsum("jn,bn,bnk->bjk", self.below, m, com_b) / m_below[..., None]
        j_com = (m_below / self.total_mass[:, None])[..., None] * torch.linalg.cross(joint_axis, com_below - joint_org)

        sole = fk[self._sole_frames, :, :3, 3].transpose(0, 1)  # (B, 2, 3)
        legs = joint_org.reshape(-1, 2, LEG_DOF, 3), joint_axis.reshape(-1, 2, LEG_DOF, 3)
        lin = torch.linalg.cross(legs[1], sole[:, :, None, :] - legs[0])  # (B, 2, 6, 3)
        foot_jac = torch.cat([s[..., None] * lin.transpose(-1, -2), legs[1].transpose(-1, -2)], dim=-2)
        return KinematicsOutput(
            sole_pos=s * sole,
            foot_jacobian=foot_jac,
            com=s[:, 0] * com,
            com_jacobian=s * j_com.transpose(-1, -2),
            hip_pos=self.hip_pos,
            foot_rot=rot_b[:, self._foot_body_idx],
            joint_pos=s * joint_org,
            joint_axis=joint_axis,
            subtree_mass=m_below,
            subtree_com=s * com_below,
            body_com=s * com_b,
            body_rot=rot_b,
        )

    def leg_mass_matrix(self, out: "KinematicsOutput", side) -> torch.Tensor:
        """(B, 6, 6) joint-space inertia of one leg with the torso held fixed, kg m^2.

        M = sum over the leg's bodies of m J_v^T J_v + J_w^T I J_w, with J_v, J_w the body
        COM's linear and angular Jacobians in the leg's six joints. It is the leg block of
        the floating-base mass matrix (which does not depend on the base's motion), so
        ``tau = M qdd`` is the inertial torque of a swing-leg motion.

        Args:
            out: this object's output at the current joint angles.
            side: 0 left / 1 right, an int or (B,) long tensor per env.
        """
        batch = torch.arange(self.batch_size, device=self.device)[:, None]
        side = torch.as_tensor(side, device=self.device).expand(self.batch_size)[:, None]
        jidx = side * LEG_DOF + torch.arange(LEG_DOF, device=self.device)  # (B, 6)
        bidx = self._leg_body0[side] + torch.arange(self._leg_bodies, device=self.device)  # (B, nl) the leg's bodies
        p, a = out.joint_pos[batch, jidx], out.joint_axis[batch, jidx]  # (B, 6, 3)
        r = out.body_com[batch, bidx][:, None] - p[:, :, None]  # (B, 6, nl, 3)
        jv = torch.linalg.cross(a[:, :, None].expand_as(r), r) * self._leg_below[..., None]  # (B, 6, nl, 3)
        jw = a[:, :, None] * self._leg_below[..., None]
        rot = out.body_rot[batch, bidx]  # (B, nl, 3, 3)
        inertia = rot @ self.inertia[batch, bidx] @ rot.transpose(-1, -2)  # (B, nl, 3, 3) torso frame
        m_lin = torch.einsum("bn,binx,bjnx->bij", self.mass[batch, bidx], jv, jv)
        m_rot = torch.einsum("binx,bnxy,bjny->bij", jw, inertia, jw)
        return m_lin + m_rot
