"""Orbital-energy foot placement of the 3-D linear inverted pendulum (Sec. 4.2, Eqs. 15-17).

Frames: the paper walks along its +y and sways along its x; this codebase walks along +x.
Every (..., 2) tensor here is therefore ordered [forward, lateral] = [paper y, paper x], in
the torso **heading frame** (the world frame turned by the torso yaw only: forward
horizontal, left horizontal). Lateral is positive to the left.

Units: m, m/s, s; orbital energies are per unit mass (J/kg = m^2/s^2).
"""

from __future__ import annotations

import torch

from research.envs.mjcf import GRAVITY_M_S2  # g of Eqs. 15-17: the model's gravity (m/s^2), defined once

TORSO_ANGLE_GAIN = 0.1
"""Coefficient of |P| in Eq. 17's torso-angle compensation (1 + 0.1 |P|), 1/rad."""


def orbital_energy(pos, vel, com_height, g: float = GRAVITY_M_S2):
    """Eq. 15: LIPM orbital energy E = vel^2 / 2 - g / (2 z) pos^2, elementwise.

    Args:
        pos: COM position relative to the stance foot along one axis (m), any shape.
        vel: COM velocity along that axis (m/s), same shape.
        com_height: z, the constant COM height above the foot (m), broadcastable.
        g: gravity (m/s^2).

    Returns:
        E (J/kg), the broadcast shape. E > 0: the COM passes over the foot; E < 0: it turns
        back before reaching it; E = 0: it comes to rest above it (capture point).
    """
    return 0.5 * vel**2 - g / (2.0 * com_height) * pos**2


def placement_from_energy(vel, desired_energy, com_height, g: float = GRAVITY_M_S2):
    """Eq. 16: distance |y| = sqrt((vel^2 / 2 - E) 2 z / g) between COM and foot, elementwise.

    Eq. 15 solved for the position at which a COM moving at ``vel`` has orbital energy
    ``desired_energy``. When vel^2 / 2 < E no position reaches E (the pendulum is too slow);
    the radicand is then clamped at 0 and the foot goes under the COM, the placement that
    keeps the most energy. The gradient there is 0 rather than NaN.

    Args:
        vel: COM velocity (m/s), any shape.
        desired_energy: E (J/kg), broadcastable.
        com_height: z (m), broadcastable.
        g: gravity (m/s^2).

    Returns:
        The non-negative distance (m), the broadcast shape.
    """
    radicand = (0.5 * vel**2 - desired_energy) * (2.0 * com_height / g)
    positive = radicand > 0
    return torch.where(positive, torch.sqrt(torch.where(positive, radicand, torch.ones_like(radicand))), 0.0)


def placement_deficit(vel, desired_energy, com_height, g: float = GRAVITY_M_S2):
    """Eq. 16 continued to a pendulum too slow for ``desired_energy``: sqrt((E - vel^2 / 2) 2 z / g)
    where vel^2 / 2 < E, else 0 (m, non-negative); ``placement_from_energy``'s mirror image. A
    foot placed that far behind the COM (instead of under it) starts the pendulum past its
    midstance, so it accelerates the body where a foot ahead brakes it: the continuation gives
    the placement speed feedback of either sign (as Raibert's placement law has)."""
    return placement_from_energy(vel, vel**2 - desired_energy, com_height, g)  # radicand (E - vel^2 / 2) 2z/g


def foot_placement(
    com_vel,
    com_height,
    torso_angle,
    desired_energy,
    hip_offset,
    swing_is_left,
    clip_limit: float = 1.0,
    g: float = GRAVITY_M_S2,
    max_rear_m=None,
):
    """Eq. 17: swing-foot target relative to the COM, in the heading frame.

        forward = clip(v_f, -c, c) sqrt((v_f^2 / 2 - E_f) 2 z / g) (1 + 0.1 |P|)
        lateral = ±d + clip(v_l, -c, c) sqrt((v_l^2 / 2 - E_l) 2 z / g) (1 + 0.1 |P|)

    with +d for a left swing foot and -d for a right one (+lateral is left). Each square
    root is Eq. 16 (clamped at 0, see ``placement_from_energy``). For |v| >= c = 1 and P = 0
    (and d = 0) the COM then sits, relative to the new foot, at exactly the position where
    its orbital energy (Eq. 15) equals E.

    Args:
        com_vel: (B, 2) COM velocity [forward, lateral], heading frame, m/s.
        com_height: (B,) z, COM height above the ground, m.
        torso_angle: (B,) P, torso angle, rad.
        desired_energy: (B, 2) [E_f (> 0, walk on), E_l (< 0, sway back)], J/kg.
        hip_offset: (B,) d, lateral distance between hip joint and COM, m (> 0).
        swing_is_left: (B,) bool, True where the left leg swings.
        clip_limit: c, the velocity clip of Eq. 17 (m/s; the paper's 1).
        g: gravity (m/s^2).
        max_rear_m: None (the paper's clamp), or (B,) bounds (m): where the forward radicand is
            negative the foot goes behind the COM by the same gain times ``placement_deficit``,
            at most this far (``CoreParams.max_rear_placement_m``).

    Returns:
        (B, 2) foot minus COM [forward, lateral], heading frame, m.
    """
    z = com_height[:, None]
    magnitude = placement_from_energy(com_vel, desired_energy, z, g)  # (B, 2)
    gain = torch.clamp(com_vel, -clip_limit, clip_limit) * (1.0 + TORSO_ANGLE_GAIN * torso_angle.abs())[:, None]
    side_offset = torch.where(swing_is_left, hip_offset, -hip_offset)
    place = gain * magnitude + torch.stack([torch.zeros_like(side_offset), side_offset], dim=-1)
    if max_rear_m is None:
        return place
    behind = gain[:, 0] * placement_deficit(com_vel[:, 0], desired_energy[:, 0], com_height, g)
    return torch.stack([place[:, 0] - torch.minimum(behind, max_rear_m), place[:, 1]], -1)


def desired_energies(speed_cmd, midstance_speed_ratio: float, lateral_energy):
    """Orbital energies [E_f, E_l] that Eq. 17 aims for, from the commanded speed.

    Design (the paper does not give its values): forward, the COM should pass over the
    stance foot at ``midstance_speed_ratio * speed_cmd``, the LIPM's slowest point; by Eq. 15
    at pos = 0 that is E_f = (ratio v_cmd)^2 / 2. Lateral, a constant E_l < 0 makes the COM
    turn back towards the swing side before it reaches the stance foot; it turns at a
    lateral distance sqrt(-2 E_l z / g) from the foot.

    Args:
        speed_cmd: (B,) commanded forward speed v_cmd, m/s.
        midstance_speed_ratio: COM speed over the stance foot as a fraction of v_cmd.
        lateral_energy: E_l, J/kg (< 0), a float or (B,).

    Returns:
        (B, 2) [E_f, E_l], J/kg.
    """
    forward = 0.5 * (midstance_speed_ratio * speed_cmd) ** 2
    lateral = torch.as_tensor(lateral_energy, dtype=forward.dtype, device=forward.device).expand_as(forward)
    return torch.stack([forward, lateral], dim=-1)
