"""The global policy's input: a flat state vector and its 5-frame (0.1 s at 50 Hz) history.

Sec. 5.2: torso position and velocity, mass-centre relative position and velocity, joint
angles and velocities, left and right contact, the target coordinate and the target speed
(the core controller's raw output joins in the residual layer above). TorchRL transforms
build it: ``CatTensors`` into ``observation``, then ``CatFrames`` stacks the last frames
into ``observation_history``.
"""

from __future__ import annotations

from torchrl.envs import CatFrames, CatTensors, Compose, EnvBase, TransformedEnv

HISTORY_FRAMES = 5
"""0.1 s of motion in a 50 Hz loop, about a human's reaction time to touch (Sec. 5.2)."""

POLICY_KEYS = (
    "torso_pos", "torso_quat", "torso_linvel", "torso_angvel", "com_pos", "com_vel",
    "joint_pos", "joint_vel", "contact", "target_xy", "target_speed",
)


def with_history(env: EnvBase, frames: int = HISTORY_FRAMES, keys=POLICY_KEYS) -> TransformedEnv:
    """``env`` with ``observation`` (N, D) and ``observation_history`` (N, frames * D) added."""
    if frames < 1:
        raise ValueError(f"frames must be >= 1, got {frames}")
    return TransformedEnv(
        env,
        Compose(
            CatTensors(in_keys=list(keys), out_key="observation", del_keys=False),
            CatFrames(N=frames, dim=-1, in_keys=["observation"], out_keys=["observation_history"]),
        ),
    )
