"""The exo-biped env's settings (``EnvConfig``): stdlib and numpy only, so that the command
line and the training config can build and check one without importing torch or MuJoCo."""

from __future__ import annotations

from dataclasses import dataclass, field

from research.envs import commands
from research.envs.body import NOMINAL_HEIGHT_M
from research.envs.rewards import SPEED_TRACKING_WEIGHT

CONTROL_HZ = 50.0
"""The control rate of the paper (Hz), the env's default."""


@dataclass(frozen=True)
class EnvConfig:
    """Settings of the exo-biped environment."""

    num_envs: int = 16
    """Simulations in the batch (N)."""
    heights_m: tuple[float, ...] = field(default=(NOMINAL_HEIGHT_M,), metadata={"flag": "--height"})
    """Statures (m): one for every env, or one per env (length N) to mix them."""
    control_hz: float = CONTROL_HZ
    """Control rate (Hz); physics substeps at the model's 2 ms timestep in between."""
    max_episode_steps: int = 32_000
    """Truncation (control steps), Table 2."""
    random_start_age: bool = False
    """At the first reset of the batch, draw each env's step count uniformly in
    [0, ``max_episode_steps``) (rsl_rl's ``init_at_random_ep_len``): the truncations, and the
    relaunches after them, then spread over training instead of coming all at once."""
    max_forward_m: float = 100.0
    """Episodes end when the torso passes this forward coordinate (m)."""
    reward: str = "eq28"
    """Reward preset: one of rewards.REWARD_PRESETS."""
    path: str | None = None
    """None: random targets (training); else a path preset of commands.ALL_PATHS (the Fig. 10
    paths, or 'straight')."""
    path_lookahead_m: float = 0.0
    """On a path, the target is the first waypoint more than this far ahead of the torso (m,
    forward coordinate); 0: the next waypoint. Training drew targets 3-6 m ahead."""
    target_speed_range_mps: tuple[float, float] = field(default=commands.TARGET_SPEED_RANGE_MPS,
                                                        metadata={"flag": "--target-speeds"})
    """Target speeds are drawn uniformly from this range at reset (m/s)."""
    target_speeds_mps: tuple[float, ...] | None = None
    """One fixed target speed per env (length N), in place of the range (m/s): a batch of
    trials at several speeds."""
    resample_speed_with_target: bool = False
    """Draw a new target speed with every new random target as well (training: speed changes
    every few metres, not once per episode)."""
    held_speed_fraction: float = 0.0
    """With ``resample_speed_with_target``: at each reset, each env holds its target speed for
    the whole episode with this probability instead (a long walk at one command, as in the
    60 s trials; a target 3-6 m ahead lasts 2.3-4.6 s at 1.3 m/s). 0: every env redraws."""
    held_speed_range_mps: tuple[float, float] | None = field(default=None, metadata={"flag": "--held-speeds"})
    """With ``held_speed_fraction``: the held speeds drawn uniformly from this range instead
    of ``target_speed_range_mps`` (m/s), e.g. the fastest commands, where the long walks fall
    (paper_figures/results.md, "held-fast-command"); the envs that redraw keep the full range.
    None: the same range for both."""
    init_joint_noise_rad: float = 0.02
    """Initial joint angles are uniform in +-this (rad)."""
    init_yaw_noise_rad: float = 0.05
    """Initial torso yaw is uniform in +-this (rad)."""
    init_forward_speed_mps: tuple[float, float] = (0.0, 0.0)
    """Initial torso velocity along its heading, uniform in this range (m/s); the legs' joint
    velocities are set so that both feet stand still on the ground (a launch from double
    support, not a slide)."""
    random_pushes_per_s: float = field(default=0.0, metadata={"flag": "--pushes", "metavar": "RATE"})
    """Training perturbations: each env takes random 0.1 s pushes at the torso centre at this
    mean rate (a Poisson process, one push at a time), of a magnitude uniform in
    ``random_push_range_n`` and a direction uniform in (-pi, pi] (Fig. 7's convention); 0: none."""
    random_push_range_n: tuple[float, float] = field(default=(0.0, 0.0), metadata={"flag": "--push-range"})
    """Magnitudes of the random pushes (N)."""
    random_push_curriculum: bool = field(default=False, metadata={"flag": "--push-curriculum"})
    """Draw the random pushes from a per-direction staircase (``push_curriculum``) within
    ``random_push_range_n`` instead of uniformly: each direction trains at the force it
    survives 70% of the time."""
    random_push_sector: tuple[float, float] = field(default=(0.0, 0.0), metadata={"flag": "--push-sector"})
    """A direction sector (rad, Fig. 7's convention, LOW < HIGH) that takes a share
    ``random_push_sector_share`` of the uniform random pushes, the rest staying uniform in
    (-pi, pi]: e.g. (0.6, 2.54) trains forward-left and forward-right pushes more often."""
    random_push_sector_share: float = field(default=0.0, metadata={"flag": "--push-sector-share"})
    """The share of the random pushes drawn in ``random_push_sector`` (0: none, all uniform)."""
    random_push_mass_scaled: bool = field(default=False, metadata={"flag": "--push-mass-scaled"})
    """Scale each random push by the env's total mass over the 1.8 m biped's (0.66 at 1.4 m,
    1.42 at 2.2 m), so that a push changes the COM velocity alike at every stature; False:
    the same newtons at every stature, as the stress tests push."""
    threads: int = 2
    """Threads stepping the physics."""
    trial_index0: int | None = None
    """None: every reset draws from the env's one random stream (training). An int: env i
    draws its resets from a stream of its own, seeded with (seed, ``trial_index0`` + i), so that a
    trial starts alike in whichever batch it runs (the impact scans split their trials across
    processes: ``analysis.impact``)."""
    speed_tracking_weight: float = SPEED_TRACKING_WEIGHT
    """w of the ``speed_tracking`` reward term, -w ||v| - v_target| per control step (the
    ``eq28_tracking`` presets' 1.0 by default): what a step's speed error costs against the
    height term's 1.2 (m/s of error times w)."""
    payload_kg: float = 0.0
    """Mass added to every env's backpack (kg, 0-50, ``body.check_payload``): a load the
    controllers do not model (the paper's backpack claim)."""
    random_payload_kg: tuple[float, float] = field(default=(0.0, 0.0), metadata={"flag": "--payload-range"})
    """Training: each env's backpack also carries a payload drawn uniformly from this range
    (kg, in 0.5 kg steps), once, when the env is built (a body of its own, as the statures):
    dynamics randomisation over the loads the policy should carry. (0, 0): none."""
