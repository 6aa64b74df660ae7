"""Anthropometry of the exoskeleton-wearing biped: segment sizes and masses for any stature.

The nominal body is Table 1 of Liu, Audu, Triolo & Quinn (Front. Robot. AI 2021), a 1.8 m
male proportioned after Yu-Cheng et al. (2004), wearing a lower-limb exoskeleton (thigh and
shank links) and a backpack of electronics. Other statures follow three documented rules:

1. **Lengths.** Every human segment dimension is proportional to stature
   (geometric similarity, ``scale = height_m / 1.8``). The device is strapped to the
   segments, so its dimensions and offsets follow the same scale.
2. **Human mass.** Constant body-mass index (Quetelet's relation ``m = BMI * h**2``) with
   ``BMI = 77.825 kg / (1.8 m)**2 = 24.02 kg/m^2``, which gives Table 1's human mass at 1.8 m.
3. **Segment masses.** Fixed fractions of human mass, taken from Table 1 itself (the
   paper's own proportioning of Yu-Cheng et al. 2004): torso (head, arms and trunk, braced
   by the corset) 0.6534, thigh 0.0964, shank 0.0577, foot 0.0193 per side. For
   comparison, Winter's table (Biomechanics and Motor Control of Human Movement, 4th ed.,
   Table 4.1) gives HAT 0.678, thigh 0.100, leg 0.0465, foot 0.0145.

The exoskeleton and backpack are the same device at every stature: their masses are constant.

Frames. The paper's frame has +y forward, +x to the right and +z up. This codebase uses
MuJoCo's usual frame: **+x forward, +y left, +z up**. A paper vector (x_p, y_p, z_p) maps to
(y_p, -x_p, z_p); a paper box of size (w_x, w_y, w_z) becomes (w_y, w_x, w_z). So the
backpack's paper offset (0, -0.1, 0) is 0.1 m behind the torso centre and the exoskeleton's
(0, 0.05, 0) is 0.05 m in front of the segment it is strapped to.
"""

from __future__ import annotations

from dataclasses import dataclass

NOMINAL_HEIGHT_M = 1.8
"""Stature of Table 1's model (m)."""

MIN_HEIGHT_M = 1.3
"""Smallest supported stature (m)."""

MAX_HEIGHT_M = 2.3
"""Largest supported stature (m)."""

# Table 1 in the paper's frame: mass (kg), box size (m, paper x/y/z), offset (m, paper x/y/z).
TABLE_1 = {
    "torso": (50.85, (0.36, 0.18, 0.72), (0.0, 0.0, 0.0)),
    "thigh": (7.5, (0.1, 0.1, 0.441), (0.0, 0.0, 0.0)),
    "shank": (4.4875, (0.1, 0.1, 0.414), (0.0, 0.0, 0.0)),
    "foot": (1.5, (0.11, 0.17, 0.03), (0.0, 0.0, 0.0)),
    "backpack": (5.0, (0.36, 0.1, 0.18), (0.0, -0.1, 0.0)),
    "exo_thigh": (2.0, (0.1, 0.1, 0.441), (0.0, 0.05, 0.0)),
    "exo_shank": (2.0, (0.1, 0.1, 0.414), (0.0, 0.05, 0.0)),
}
HUMAN_SEGMENTS = ("torso", "thigh", "shank", "foot")
DEVICE_SEGMENTS = ("backpack", "exo_thigh", "exo_shank")
BILATERAL_SEGMENTS = ("thigh", "shank", "foot", "exo_thigh", "exo_shank")

NOMINAL_HUMAN_MASS_KG = TABLE_1["torso"][0] + 2 * sum(TABLE_1[s][0] for s in ("thigh", "shank", "foot"))
"""77.825 kg: the human part of Table 1."""

BMI_KG_PER_M2 = NOMINAL_HUMAN_MASS_KG / NOMINAL_HEIGHT_M**2
"""Body-mass index that reproduces Table 1 at 1.8 m (kg/m^2)."""

# Where the joints sit, as fractions of the scaled segment sizes (model frame).
HIP_LATERAL_FRACTION = 0.25
"""Hip joint centre at +-(torso width / 4) from the mid-sagittal plane."""
ANKLE_TO_FOOT_CENTRE_FRACTION = 0.25
"""The foot box centre lies this fraction of foot length in front of the ankle axis."""


class HeightOutOfRangeError(ValueError):
    """A stature outside [MIN_HEIGHT_M, MAX_HEIGHT_M]."""


def paper_to_model(v: tuple[float, float, float]) -> tuple[float, float, float]:
    """Map a paper-frame vector (x right, y forward, z up) to the model frame (x forward, y left, z up)."""
    x_p, y_p, z_p = v
    return (y_p, -x_p + 0.0, z_p)


def paper_size_to_model(size: tuple[float, float, float]) -> tuple[float, float, float]:
    """A box size has no sign: the paper's (x, y, z) extents become (y, x, z)."""
    return (size[1], size[0], size[2])


MAX_PAYLOAD_KG = 50.0
"""The heaviest payload a trial may add to the backpack (kg): a heavy bag, about two thirds of
the person's mass at 1.8 m."""


def check_payload(payload_kg: float) -> float:
    """Return ``payload_kg`` as float, or raise ValueError (one line) naming the supported range."""
    m = float(payload_kg)
    if not (0.0 <= m <= MAX_PAYLOAD_KG):  # also rejects NaN
        raise ValueError(f"payload {m:g} kg is outside the supported range [0, {MAX_PAYLOAD_KG:g}] kg")
    return m


def check_height(height_m: float) -> float:
    """Return ``height_m`` as float, or raise HeightOutOfRangeError naming the supported range."""
    h = float(height_m)
    if not (MIN_HEIGHT_M <= h <= MAX_HEIGHT_M):  # also rejects NaN
        raise HeightOutOfRangeError(
            f"height {h:g} m is outside the supported range "
            f"[{MIN_HEIGHT_M}, {MAX_HEIGHT_M}] m"
        )
    return h


@dataclass(frozen=True)
class Segment:
    """One rigid box: mass (kg), full size (m, model frame x/y/z), offset of its centre (m, model frame)."""

    mass_kg: float
    size_m: tuple[float, float, float]
    offset_m: tuple[float, float, float]


@dataclass(frozen=True)
class BodySpec:
    """Segment masses and sizes of the exo-biped at one stature (model frame, SI units)."""

    height_m: float
    """Stature of the wearer (m)."""
    segments: dict[str, Segment]
    """Per-side segments (thigh, shank, foot, exo_*) are listed once; each leg has one."""

    @property
    def scale(self) -> float:
        """Length scale relative to Table 1 (dimensionless)."""
        return self.height_m / NOMINAL_HEIGHT_M

    @property
    def human_mass_kg(self) -> float:
        return sum(self.segments[s].mass_kg * (2 if s in BILATERAL_SEGMENTS else 1) for s in HUMAN_SEGMENTS)

    @property
    def device_mass_kg(self) -> float:
        return sum(self.segments[s].mass_kg * (2 if s in BILATERAL_SEGMENTS else 1) for s in DEVICE_SEGMENTS)

    @property
    def total_mass_kg(self) -> float:
        return self.human_mass_kg + self.device_mass_kg

    @property
    def leg_length_m(self) -> float:
        """Hip joint to sole with straight joints (m): thigh + shank + foot height."""
        return sum(self.segments[s].size_m[2] for s in ("thigh", "shank", "foot"))

    @property
    def hip_offset_m(self) -> tuple[float, float, float]:
        """Torso centre to the left hip joint (m, torso frame); the right hip mirrors y. X_GC-hip of Eq. 19."""
        torso = self.segments["torso"].size_m
        return (0.0, HIP_LATERAL_FRACTION * torso[1], -0.5 * torso[2])

    @property
    def standing_torso_height_m(self) -> float:
        """Height of the torso centre above flat ground with every joint at zero (m)."""
        return self.leg_length_m - self.hip_offset_m[2]


def human_mass_kg(height_m: float) -> float:
    """Human body mass at a stature (kg), constant BMI; 77.825 kg at 1.8 m."""
    return BMI_KG_PER_M2 * check_height(height_m) ** 2


def body_spec(height_m: float = NOMINAL_HEIGHT_M) -> BodySpec:
    """Segment masses and sizes at ``height_m`` (m); Table 1 exactly at 1.8 m."""
    h = check_height(height_m)
    scale = h / NOMINAL_HEIGHT_M
    mass_ratio = human_mass_kg(h) / NOMINAL_HUMAN_MASS_KG
    segments = {}
    for name, (mass, size, offset) in TABLE_1.items():
        segments[name] = Segment(
            mass_kg=mass * mass_ratio if name in HUMAN_SEGMENTS else mass,
            size_m=tuple(scale * v for v in paper_size_to_model(size)),
            offset_m=tuple(scale * v for v in paper_to_model(offset)),
        )
    return BodySpec(height_m=h, segments=segments)
