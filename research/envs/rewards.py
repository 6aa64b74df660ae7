"""Reward terms: pure functions of the state, each returning (N,); one documented total.

Eq. 28 (global method, waypoint following), exactly as printed::

    r = min(z_torso, 1.2) - ((x - x_t)^2 + (y - y_t)^2) / (x_t^2 + y_t^2)
        - 0.05 (sqrt(v_x^2 + v_y^2) - v_target)

The printed speed term is signed: it rewards walking *slower* than the target. The preset
``eq28_abs_speed`` reads it as the absolute error ``-0.05 |speed - v_target|`` instead, and
``eq28_tracking`` weighs that absolute error by 1.0 instead of 0.05 (``speed_tracking``): at
0.05 a 0.3 m/s error costs 1% of the height term, too little for a policy to learn to walk
at the commanded speed, which the paper reports its global policy doing.
The height cap 1.2 m belongs to the 1.8 m model; it scales with stature (1.2 h / 1.8), so at
1.8 m the term is exactly as printed. Target coordinates are in the world frame whose origin
is the episode's start. Read so, the target term fades as the biped walks away from the
start (at 50 m from it a 1.5 m miss costs 0.001): the committed ``eq28_tracking`` policies
learned to ignore their targets (they drift 0.12 m sideways per metre walked whatever the
target, measured on Fig. 10's paths). ``eq28_waypoints`` reads the coordinates as relative
to where the torso was when the target was set (``target_leg``): then the term is -1 at
every new target and a miss costs the same wherever it happens. Neither scale is Markov: the
policy observes the target relative to its torso, not the target's distance from the start
or from where the leg began, so the same observation earns different rewards. ``eq28_markov``
(the training default) divides by a fixed scale instead, ``TARGET_SCALE_M`` squared: the term
is then a function of what the policy observes, about -1 where a new target is set (as
Eq. 28's is at the start of an episode) and the same for a miss anywhere.

``eq28_markov_no_touch`` adds a penalty of ``LEG_CONTACT_WEIGHT`` for every control step in
which a geom of one leg touched one of the other (``leg_contact``; the self-collision term of
legged_gym's rewards, Rudin et al. 2022, and Humanoid-Gym's). The paper's Gazebo model most
likely let the legs pass through each other (a Gazebo model's links do not collide with each
other unless it sets ``self_collide``); here they collide, as a real exoskeleton's do, and a
policy trained on ``eq28_markov`` narrowed its steps until a shank touched the other on about
5% of its steps, which at 1.15-1.3 m/s tripped it into a fall after seconds to a minute
(paper_figures/results.md, "held-fast-command"). The core's legs never touch in plain walking.

Local method (Sec. 5.1): the foot-placement network is rewarded by forward travel (summed
over a footstep, per control step here), the stance network by the norm of the torso angle
and angular velocity (a penalty).
"""

from __future__ import annotations

import numpy as np

HEIGHT_CAP_M = 1.2
"""Eq. 28's torso-height cap for the 1.8 m model (m)."""
SPEED_WEIGHT = 0.05
"""Eq. 28's speed coefficient."""
SPEED_TRACKING_WEIGHT = 1.0
"""The speed coefficient of the ``eq28_tracking`` preset."""
LEG_CONTACT_WEIGHT = 5.0
"""The ``leg_contact`` penalty per control step with a leg-to-leg touch: about the return a
touch loses on average through the falls it causes (a policy trained without the term at
1.15 m/s: about 0.7-2.5% of touches led to a fall, each costing the discounted return of
0.85 per step, 170-425 at gamma 0.995-0.998), which the critic cannot see seconds ahead."""
TARGET_SCALE_M = 4.5
"""The fixed distance scale of the ``target_fixed`` term (m): the middle of
``commands.TARGET_AHEAD_RANGE_M``, where a new random target lies ahead of the torso."""


def height(torso_z: np.ndarray, scale: np.ndarray) -> np.ndarray:
    """min(z_torso, 1.2 * h / 1.8); torso_z (N,) m, scale = h / 1.8 (N,)."""
    return np.minimum(torso_z, HEIGHT_CAP_M * scale)


def target_error(torso_xy: np.ndarray, target_xy: np.ndarray) -> np.ndarray:
    """-|p - p_t|^2 / |p_t|^2 with torso and target (N, 2) in the world frame (m)."""
    return -((torso_xy - target_xy) ** 2).sum(-1) / np.maximum((target_xy**2).sum(-1), 1e-9)


def target_error_fixed(torso_xy: np.ndarray, target_xy: np.ndarray, scale_m: float = TARGET_SCALE_M) -> np.ndarray:
    """-|p - p_t|^2 / scale^2 (Markov: a function of the target relative to the torso);
    torso and target (N, 2) m, ``scale_m`` m."""
    return -((torso_xy - target_xy) ** 2).sum(-1) / scale_m**2


def speed(torso_vel_xy: np.ndarray, target_speed: np.ndarray, absolute: bool = False,
          weight: float = SPEED_WEIGHT) -> np.ndarray:
    """-w (|v| - v_target), or -w ||v| - v_target| when ``absolute``; v (N, 2) m/s, w = 0.05
    (Eq. 28) unless given."""
    err = np.linalg.norm(torso_vel_xy, axis=-1) - target_speed
    return -weight * (np.abs(err) if absolute else err)


def forward_travel(x_before: np.ndarray, x_after: np.ndarray) -> np.ndarray:
    """Forward displacement of the torso over the control step (m)."""
    return x_after - x_before


def leg_contact(touch: np.ndarray, weight: float = LEG_CONTACT_WEIGHT) -> np.ndarray:
    """-w where a leg touched the other during the control step (``touch`` (N,) bool), else 0."""
    return -weight * np.asarray(touch, dtype=np.float64)


def torso_stability(torso_angle: np.ndarray, torso_angvel: np.ndarray) -> np.ndarray:
    """-||(P, omega)||: torso angle P (N,) rad and angular velocity (N, 3) rad/s."""
    return -np.sqrt(torso_angle**2 + (torso_angvel**2).sum(-1))


REWARD_PRESETS = {
    "eq28": ("height", "target", "speed"),
    "eq28_abs_speed": ("height", "target", "speed_abs"),
    "eq28_tracking": ("height", "target", "speed_tracking"),
    "eq28_waypoints": ("height", "target_leg", "speed_tracking"),
    "eq28_markov": ("height", "target_fixed", "speed_tracking"),
    "eq28_markov_no_touch": ("height", "target_fixed", "speed_tracking", "leg_contact"),
    "local_swing": ("forward_travel",),
    "local_stance": ("torso_stability",),
}
"""Which named terms add up to the reward of each preset (unit weights: the weights are
inside the terms, as printed in the paper)."""


def total(terms: dict[str, np.ndarray], preset: str) -> np.ndarray:
    """The reward: the plain sum of the preset's terms (N,). Every term is logged regardless."""
    return sum(terms[name] for name in REWARD_PRESETS[preset])
