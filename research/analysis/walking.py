"""Walking trials: run a controller on a batch of seeds and measure the gait.

One env per seed, all in one batched env. Every seed starts from its own randomized initial
state (joint noise, yaw), in double support with the feet planted and the torso moving
forward at ``commands.LAUNCH_SPEED_MPS`` (or the command, if lower); the controller
accelerates to the command. A trial is a ``Trial`` record; ``run_walk`` walks it and returns
the metrics, each a pure function of the recorded arrays (``metrics``):

* ``falls`` / ``fell_at_s``: seeds that stopped walking (``survival``: torso out of its
  height band, no sole contact for a second, or flying off faster than 3 m/s) and the
  first instant each did (s, None for a seed that walked to the end);
* ``mean_speed_mps``: forward COM travel over the measured window divided by its duration,
  averaged over seeds that did not fall (window: after ``settle_s``);
* ``speed_std_mps``: standard deviation of the 1 s forward COM speeds in the window;
* ``path_speed_mps``: mean horizontal COM speed along the walked path (1 s displacements):
  the speed of a controller that turns towards its targets, where ``mean_speed_mps`` counts
  forward travel only;
* ``step_length_m``: mean forward distance between consecutive touchdown positions of
  opposite feet; ``cadence_steps_per_min``: touchdowns per minute (both over the measured
  window, as the speed: the launch's short first steps are not steady walking);
* ``max_torso_angle_rad``: largest torso angle P during single support;
* ``min_swing_clearance_m``: over all steps, the smallest peak sole height reached during a
  swing (a shuffling gait would have ~0);
* ``lateral_drift_m``: largest |lateral torso displacement| from the start;
* ``max_torso_yaw_rad`` / ``torso_yaw_rms_rad``: largest and root-mean-square angle between
  the torso's heading (yaw) and the controller's walking heading (``ControllerState.heading``:
  world +x unless a path follower steers it, also when ``heading_hold`` is off), over the
  measured window (the swinging legs twist the armless torso about the vertical at every step);
* ``placement_forward_m``: mean forward distance of Eq. 17's swing-foot target ahead of the
  COM at the tick before touchdown, and ``placement_saturated_fraction``: the fraction of
  touchdowns at which that target was clamped at the COM (Eq. 16's radicand <= 0: the COM
  is slower than the desired orbital energy allows, and foot placement no longer regulates
  speed);
* ``touchdown_target_error_m``: the median distance, in the ground plane, between the sole at
  touchdown and the target the controller commanded for that step (Eq. 17's, with any
  residual: the swing-foot target relative to the COM at the tick before touchdown, against
  the landed sole relative to the COM at the touchdown tick), with its signed forward and
  lateral medians ``touchdown_error_forward_m`` / ``touchdown_error_lateral_m`` (sole minus
  target, heading frame; lateral positive to the left);
* what explains the speed (issue 29), over the measured window: ``knee_at_touchdown_rad``, the
  landing knee's angle; ``stance_knee_work_j``, the stance knee's work per step (the command's
  knee torque at each tick times the knee's angle change over it); ``forward_impulse_quarters_n_s``,
  the ground's forward impulse on the stance foot in each quarter of single support;
  ``ankle_at_stop_fraction``, the single-support ticks with the stance ankle at its 20 degree
  dorsiflexion stop; ``trailing_load_n``, the mean normal force on the trailing foot in
  double support (``metrics``);
* ``leg_touch_fraction``: the fraction of the measured window's control steps in which a geom
  of one leg touched one of the other at some substep (``physics.leg_touch``, the
  ``leg_contact`` reward term; a policy that narrows its steps trips on such touches).

``walk`` and ``push`` run the ``research walk`` and ``research push`` commands from their
configs (``configs.WalkConfig``, ``configs.PushConfig``).
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from research.analysis import metrics
from research.analysis.configs import PATH_LOOKAHEAD_M, Push, PushConfig, WalkConfig
from research.analysis.controllers import CONTROLLERS, LEARNED, make_controller
from research.analysis.metrics import PLACEMENT_SATURATED_M
from research.analysis.survival import Survival
from research.control.custom import CustomControllerError, NotSteerableError, is_custom
from research.control.gait import SINGLE, GaitState
from research.envs.commands import LAUNCH_SPEED_MPS
from research.envs.exo_env import CONTROL_DT, EnvConfig, ExoBipedEnv, yaw
from research.envs.mjcf import JOINTS

KNEE_INDEX, ANKLE_Y_INDEX = ([j.name for j in JOINTS].index(n) for n in ("knee", "ankle_y"))
"""Within a leg's six joints (``mjcf.JOINTS`` order)."""
KNEES = [KNEE_INDEX, 6 + KNEE_INDEX]
KNEE_LIMIT_NM = JOINTS[KNEE_INDEX].torque_limit_nm
ANKLE_STOP_RAD = JOINTS[ANKLE_Y_INDEX].range_rad[1]
"""The ankle's dorsiflexion stop (rad, 20 degrees)."""

__all__ = ["CONTROLLERS", "LAUNCH_SPEED_MPS", "LEARNED", "PATH_LOOKAHEAD_M", "PLACEMENT_SATURATED_M", "Push",
           "Trial", "make_controller", "push", "run_walk", "start_trials", "trial_loop", "walk"]


@dataclass(frozen=True)
class Trial:
    """A walking trial: ``seeds`` envs of one controller for ``seconds``.

    Groups of ``seeds`` envs walk in one batch when ``height_m`` and / or ``speed_mps`` are
    lists of K statures and speeds (one value broadcasts), or ``params`` a list of K
    CoreParams (e.g. CMA-ES candidates); ``run_walk`` then returns one metric dict per group.
    """

    controller: str = "core-clipped"
    """a name of ``controllers.CONTROLLERS`` or a user's ``MODULE:FACTORY``"""
    height_m: float | tuple[float, ...] = 1.8
    """stature(s), m"""
    speed_mps: float | tuple[float, ...] = 1.0
    """commanded speed(s), m/s"""
    seconds: float = 60.0
    """trial length, s"""
    seeds: int = 10
    """envs per group, one seed each (seeds ``seed0``, ``seed0 + 1``, ...)"""
    push: Push | tuple[Push | None, ...] | None = None
    """one push per seed, or none; or a list of K (one per group, None: that group unpushed)"""
    seed0: int = 0
    """first seed"""
    checkpoint: str | Path | None = None
    """the policy file of a learned controller (default: the committed one)"""
    path: str | None = None
    """None: random targets 3-6 m ahead (as in training); or a path of ``commands.ALL_PATHS``
    (e.g. 'straight') with the target ``PATH_LOOKAHEAD_M`` ahead on it"""
    settle_s: float = 5.0
    """speed, steps, cadence and the torso's angles are measured after this, s"""
    params: object = None
    """core controllers: one CoreParams for every env, or a list of one per group (default:
    the committed parameters)"""
    params_path: str | Path | None = None
    """core controllers: the parameter file (default: the committed one)"""
    launch_speed_mps: float | None = LAUNCH_SPEED_MPS
    """initial forward torso speed, m/s, or the command if lower; None: the command"""
    payload_kg: float = 0.0
    """mass added to every env's backpack, kg (``EnvConfig.payload_kg``)"""
    foot_dither_m: float = 0.0
    """core controllers: the swing foot's forward target moved by a fresh uniform draw in
    [-foot_dither_m, foot_dither_m] on every control tick and env (``ForwardDither``), as a
    feedback policy's residual moves it; 0: none"""

    def groups(self) -> int | None:
        """K, the number of groups, or None for a trial of one."""
        lists = [len(v) for v in (self.params, self.height_m, self.speed_mps, self.push)
                 if isinstance(v, (list, tuple))]
        if len(set(lists)) > 1:
            raise ValueError(f"params, height_m, speed_mps and push lists must have one length, got {lists}")
        return lists[0] if lists else None

    def per_group(self, name: str) -> list:
        """The field ``name`` for each group (a single value repeated)."""
        v = getattr(self, name)
        return list(v) if isinstance(v, (list, tuple)) else [v] * (self.groups() or 1)


def uniform_draws(rng: torch.Generator, n: int) -> torch.Tensor:
    """(n,) fresh uniform draws in [-1, 1) from ``rng``: the dither of ``ForwardDither`` and of
    ``paper_figures/diagnostics/core_margin.py``."""
    return 2.0 * torch.rand(n, generator=rng) - 1.0


class ForwardDither:
    """A core controller whose swing-foot forward target moves by a fresh uniform draw in
    [-amplitude_m, amplitude_m] on every tick and env (``Trial.foot_dither_m``; a generator seeded
    with ``seed``): the core's margin for a residual that moves from tick to tick
    (paper_figures/results.md, "core-dither")."""

    def __init__(self, core, amplitude_m: float, seed: int = 0):
        from research.control.core import CoreController

        if not isinstance(core, CoreController):
            raise ValueError("a foot dither moves a core controller's target: core-clipped or raw-core only")
        self.core, self.amplitude_m = core, float(amplitude_m)
        self.rng = torch.Generator().manual_seed(seed)

    def __getattr__(self, name):
        return getattr(self.core, name)

    def initial_state(self, obs):
        return self.core.initial_state(obs)

    def __call__(self, obs, state):
        from research.control.core import Residual

        b = self.core.batch
        foot = torch.zeros(b, 3)
        foot[:, 0] = self.amplitude_m * uniform_draws(self.rng, b)
        return self.core(obs, state, Residual(foot=foot, stance_qd=torch.zeros(b, 3)))


def start_trials(controller: str, heights, speeds, seed0: int = 0, checkpoint=None, params_path=None, params=None,
                 launch_speed_mps: float | None = LAUNCH_SPEED_MPS, path: str | None = None,
                 lookahead_m: float = 0.0, steer: bool = False, payload_kg: float = 0.0,
                 trial_index0: int | None = None, threads: int | None = None):
    """One batched env with an env per trial (``heights`` and ``speeds``: one stature and target
    speed per env), the controller for it and the reset observations: ``env, ctrl, obs``.
    Launch as the module docstring says; ``path``: None for random targets (as in training),
    or a waypoint path of ``commands.ALL_PATHS`` with its target ``lookahead_m`` ahead;
    ``steer``: the controller's walking heading turned towards the target
    (``control.steering.SteerToTarget``; a policy trained on the steered core steers at its
    training's rate whether asked or not); ``payload_kg``: added to every env's backpack;
    ``trial_index0``: each env's random draws from its own stream (``EnvConfig.trial_index0``);
    ``threads``: the physics threads (default: EnvConfig's)."""
    heights, speeds = list(heights), list(speeds)
    if len(heights) != len(speeds):
        raise ValueError(f"one stature and one speed per trial: got {len(heights)} and {len(speeds)}")
    ctrl = make_controller(controller, heights, params_path, params, checkpoint)
    launch = min(speeds) if launch_speed_mps is None else min(min(speeds), launch_speed_mps)
    cfg = EnvConfig(num_envs=len(heights), heights_m=tuple(heights), target_speeds_mps=tuple(speeds),
                    init_forward_speed_mps=(launch, launch), max_forward_m=1e6, max_episode_steps=10**9,
                    path=path, path_lookahead_m=lookahead_m, payload_kg=payload_kg, trial_index0=trial_index0,
                    **({} if threads is None else {"threads": threads}))
    env = ExoBipedEnv(cfg, seed=seed0)
    obs = env.reset()
    if steer and not getattr(ctrl, "steers", False):  # a policy trained on the steered core steers itself
        from research.control.steering import SteerToTarget

        try:
            steerable = not is_custom(controller) or _steerable(ctrl.initial_state(obs))
        except CustomControllerError:
            env.close()
            raise
        if not steerable:
            env.close()
            raise NotSteerableError(f"controller {controller!r}: steering turns the core's walking heading, and "
                                        "its state is not the core's ControllerState (nor holds one as .core)")
        ctrl = SteerToTarget(ctrl)
    return env, ctrl, obs


def _steerable(state) -> bool:
    """Whether ``steering.with_heading`` can turn this state's heading."""
    import dataclasses

    from research.control.core import ControllerState

    return isinstance(state, ControllerState) or (dataclasses.is_dataclass(state) and not isinstance(state, type)
                                                  and isinstance(getattr(state, "core", None), ControllerState))


def still_up(obs, fall_h) -> np.ndarray:
    """(N,) True where the torso centre is above ``fall_h`` (N,) m and the env did not blow up
    (paper_figures/diagnostics; the trials judge survival with ``survival.Survival``)."""
    return (obs["torso_pos"][:, 2].numpy() >= fall_h) & ~obs["unstable"].numpy().reshape(-1)


def trial_loop(env, controller, obs, steps: int, on_step, desc: str = "trial", progress: bool = True, stop=None,
               on_action=None):
    """The one trial loop for any controller ``(obs, state) -> (action, state, raw)``: ``steps``
    control steps of the batched ``env`` from its reset observations ``obs``;
    ``on_step(k, obs, state, raw)`` sees every step's result, ``on_action(obs, action)`` (if
    given) each step's observation and the command computed from it, before the step, and the
    loop ends early when ``stop()`` is true."""
    state = controller.initial_state(obs)
    for k in tqdm(range(steps), desc=desc, disable=not progress, mininterval=2.0):
        action, state, raw = controller(obs, state)
        if on_action is not None:
            on_action(obs, action)
        obs = env.step(obs.update(action))["next"]
        on_step(k, obs, state, raw)
        if stop is not None and stop():
            break


def _heading_frame(xy: np.ndarray, heading: np.ndarray) -> np.ndarray:
    """World (..., 2) horizontal vectors as [forward, left] along ``heading`` (broadcast to (...,))."""
    c, s = np.cos(heading), np.sin(heading)
    return np.stack([c * xy[..., 0] + s * xy[..., 1], -s * xy[..., 0] + c * xy[..., 1]], axis=-1)


class ContactGait:
    """Gait events from the feet's contacts, for a controller whose state carries no gait phase
    (a user's ``MODULE:FACTORY``, ``control.custom``): single support where exactly one foot
    is in contact, the other foot swinging; a touchdown where a foot makes contact after at
    least ``min_air_s`` in the air (a bouncing contact is one landing), that foot the stance
    foot from then on (both in one tick: the foot that was swinging). The trials start with
    both feet planted."""

    def __init__(self, n: int, min_air_s: float = 0.1):
        self.min_air_s = min_air_s
        self.air_s = np.zeros((n, 2))
        self.stance = np.zeros(n, dtype=np.int64)

    def __call__(self, contact: np.ndarray):
        """(N, 2) contacts (left, right) -> (single, swing, touchdown, stance), each (N,)."""
        contact = contact.astype(bool)
        landed = contact & (self.air_s >= self.min_air_s - 1e-9)
        touchdown = landed.any(1)
        both = landed.all(1)  # both in one tick: the one that was swinging takes over
        self.stance = np.where(both, 1 - self.stance, np.where(landed[:, 0], 0, np.where(landed[:, 1], 1, self.stance)))
        self.air_s = np.where(contact, 0.0, self.air_s + CONTROL_DT)
        single = contact.sum(1) == 1
        swing = np.where(single, np.argmin(contact, axis=1), 1 - self.stance)
        return single, swing, touchdown, self.stance.copy()


class GaitRecorder:
    """Records a trial's steps (n envs) for the metrics of the module docstring: the survival
    (``survival.Survival``), the series of every instant and the gait events of the measured
    window (after ``settle_s``). The gait events come from the controller's state
    (``state.gait``) where it has one, else from the contacts (``ContactGait``)."""

    def __init__(self, n: int, heights_m, settle_s: float, seed0: int = 0, log: bool = False):
        self.n, self.settle_s, self.seed0 = n, settle_s, seed0
        self.survival = Survival(np.broadcast_to(np.asarray(heights_m, float), (n,)))
        self.times, self.com_xy, self.torso_y, self.angle, self.single, self.yaw_err = [], [], [], [], [], []
        self.touch_x = [[] for _ in range(n)]
        self.peak = np.zeros(n)
        self.clearances = [[] for _ in range(n)]
        self.placements = [[] for _ in range(n)]
        self.prev_place = np.zeros(n)
        self.landing_errors = [[] for _ in range(n)]
        self.prev_target = np.zeros((n, 2))  # [forward, lateral] target of the last tick, heading frame
        self.prev_sole_rel = np.zeros((n, 2, 2))  # both soles minus the COM at the last observation, heading frame
        self.rows = [] if log else None
        self.contact_gait = None
        self.knee_tau = self.knee_before = None  # (n, 2) each leg's knee torque and angle at the last command
        self.touchdown, self.stance_knee, self.knee_work, self.stance_ankle = [], [], [], []
        self.forward_grf, self.trailing_force = [], []
        self.leg_touch = []

    def command(self, obs, action) -> None:
        """The knees' torques of the command ``action`` given at ``obs`` (N m; its PD at the
        measured state plus the feedforward, clamped to the torque limit as the joint's
        actuator force range clamps it: the control tick's estimate, the substeps' PD differ)
        and their angles then."""
        q, qd = obs["joint_pos"].numpy(), obs["joint_vel"].numpy()
        tau = (action["kp"].numpy() * (action["q_target"].numpy() - q)
               + action["kd"].numpy() * (action["qd_target"].numpy() - qd) + action["tau_ff"].numpy())
        self.knee_tau = np.clip(tau[:, KNEES], -KNEE_LIMIT_NM, KNEE_LIMIT_NM)
        self.knee_before = q[:, KNEES]

    def _gait(self, obs, state):
        """(single, swing, touchdown, stance), each (n,): the controller's phase, or the contacts'."""
        g = getattr(state, "gait", None)
        if isinstance(g, GaitState):
            return ((g.phase == SINGLE).numpy(), g.swing.numpy(), g.touchdown.numpy(), g.stance.numpy())
        if self.contact_gait is None:
            self.contact_gait = ContactGait(self.n)
        return self.contact_gait(obs["contact"].numpy() > 0.5)

    def alive(self) -> np.ndarray:
        """(n,) True where the biped has walked at every instant so far."""
        return self.survival.alive()

    def __call__(self, k, obs, state, raw) -> None:
        n = self.n
        t = (k + 1) * CONTROL_DT
        pos = obs["torso_pos"].numpy()
        com = pos + obs["com_pos"].numpy()
        self.survival(t, obs)
        alive = self.alive()
        single, swing, td, stance = self._gait(obs, state)
        angle = obs["torso_angle"][:, 0].numpy()
        heading = getattr(state, "heading", None)  # the controller's walking heading; world +x without one
        heading = heading.numpy() if isinstance(heading, torch.Tensor) else np.zeros(n)
        soles = obs["sole_pos"].numpy().reshape(n, 2, 3)
        self.peak = np.where(single, np.maximum(self.peak, soles[np.arange(n), swing, 2]), self.peak)
        targeted = "foot_target" in raw  # the landing metrics need the commanded foot target
        for i in np.nonzero(td & alive)[0]:
            if t > self.settle_s:
                self.touch_x[i].append(soles[i, stance[i], 0])
                self.clearances[i].append(self.peak[i])
                if targeted:
                    self.placements[i].append(self.prev_place[i])
                    self.landing_errors[i].append(self.prev_sole_rel[i, stance[i]] - self.prev_target[i])
            self.peak[i] = 0.0
        if targeted:
            self.prev_target = _heading_frame(raw["foot_target"].numpy()[:, :2], heading)
        self.prev_place = self.prev_target[:, 0]
        self.prev_sole_rel = _heading_frame(soles[..., :2] - com[:, None, :2], heading[:, None])
        self.times.append(t)
        self.com_xy.append(com[:, :2].copy())
        self.torso_y.append(pos[:, 1].copy())
        self.angle.append(angle.copy())
        self.single.append(np.asarray(single, bool).copy())
        self.yaw_err.append(metrics.yaw_error(yaw(obs["torso_quat"].numpy()), heading))
        touch = obs.get(("reward_terms", "leg_contact"), None)  # absent in a hand-built observation
        self.leg_touch.append(np.zeros(n, bool) if touch is None else touch[:, 0].numpy() < 0)
        self._stance_leg(obs, single, td, stance, heading)
        if self.rows is not None:
            contact = obs["contact"].numpy()
            for i in range(n):
                self.rows.append((self.seed0 + i, round(t, 4), *pos[i], *com[i], int(contact[i, 0]),
                                  int(contact[i, 1]), float(angle[i]), int(single[i]), int(stance[i])))

    def _stance_leg(self, obs, single, td, stance, heading) -> None:
        """The series of the stance leg's metrics (``metrics.knee_at_touchdown`` ...), this instant."""
        rows = np.arange(self.n)
        q = obs["joint_pos"].numpy()
        knees = q[:, KNEES]
        self.touchdown.append(np.asarray(td, bool).copy())
        self.stance_knee.append(knees[rows, stance])
        work = np.full(self.n, np.nan) if self.knee_tau is None else \
            (self.knee_tau * (knees - self.knee_before))[rows, stance]
        self.knee_work.append(work)
        self.stance_ankle.append(q[rows, 6 * stance + ANKLE_Y_INDEX])
        grf = obs["sole_grf"].numpy().reshape(self.n, 2, 3)[rows, stance, :2]
        self.forward_grf.append(_heading_frame(grf, heading)[:, 0])
        self.trailing_force.append(obs["contact_force"].numpy()[rows, 1 - stance])

    def summary(self, envs: slice, start_y: np.ndarray, measured_s: float) -> dict:
        """The survival and metrics of the envs ``envs`` (a slice: one group of seeds), the gait
        metrics over its seeds that walked to the end; ``start_y`` (n,) their lateral start (m),
        ``measured_s`` the length of the measured window (s)."""
        fell_at = self.survival.fell_at[envs]
        alive = np.isnan(fell_at)
        res = {"falls": int((~alive).sum()), "fell_at_s": [None if np.isnan(f) else round(float(f), 2) for f in fell_at]}
        times = np.array(self.times)
        window = times > self.settle_s
        if not (alive.any() and window.sum() > 50):
            return res
        ids = np.arange(self.n)[envs][alive]
        com_xy = np.array(self.com_xy)[:, ids]
        measured = lambda series: np.array(series)[window][:, ids]  # noqa: E731
        per_s = int(round(1.0 / CONTROL_DT))
        events = lambda lists: [lists[i] for i in ids]  # noqa: E731
        landing = metrics.touchdown_errors(events(self.landing_errors))
        found = {
            "mean_speed_mps": (metrics.mean_speed(times, com_xy[..., 0], window), 4),
            "speed_std_mps": (metrics.speed_std(com_xy[window][..., 0], per_s), 4),
            "path_speed_mps": (metrics.path_speed(com_xy[window], per_s), 4),
            "step_length_m": (metrics.step_length(events(self.touch_x)), 4),
            "cadence_steps_per_min": (metrics.cadence(events(self.touch_x), measured_s), 2),
            "max_torso_angle_rad": (metrics.max_torso_angle(measured(self.angle), measured(self.single)), 4),
            "min_swing_clearance_m": (metrics.min_swing_clearance(events(self.clearances)), 4),
            "lateral_drift_m": (metrics.lateral_drift(np.array(self.torso_y)[:, ids], start_y[ids]), 4),
            "max_torso_yaw_rad": (metrics.max_torso_yaw(measured(self.yaw_err)), 4),
            "torso_yaw_rms_rad": (metrics.torso_yaw_rms(measured(self.yaw_err)), 4),
            "placement_forward_m": (metrics.placement_forward(events(self.placements)), 4),
            "placement_saturated_fraction": (metrics.placement_saturated_fraction(events(self.placements)), 4),
            "touchdown_target_error_m": (landing and landing["distance"], 4),
            "touchdown_error_forward_m": (landing and landing["forward"], 4),
            "touchdown_error_lateral_m": (landing and landing["lateral"], 4),
            "knee_at_touchdown_rad": (metrics.knee_at_touchdown(measured(self.stance_knee), measured(self.touchdown)), 4),
            "stance_knee_work_j": (metrics.stance_knee_work_per_step(measured(self.knee_work),
                                                                     measured(self.touchdown)), 2),
            "ankle_at_stop_fraction": (metrics.ankle_at_stop_fraction(measured(self.stance_ankle), measured(self.single),
                                                                      ANKLE_STOP_RAD), 4),
            "trailing_load_n": (metrics.trailing_load(measured(self.trailing_force), ~measured(self.single)), 2),
            "leg_touch_fraction": (float(measured(self.leg_touch).mean()), 4),
        }
        quarters = metrics.forward_impulse_quarters(measured(self.forward_grf), measured(self.single), CONTROL_DT)
        found["forward_impulse_quarters_n_s"] = (quarters, 3)
        optional = ("placement_forward_m", "placement_saturated_fraction", "touchdown_target_error_m",
                    "touchdown_error_forward_m", "touchdown_error_lateral_m")  # absent without a foot target
        rounded = lambda v, digits: [round(x, digits) for x in v] if isinstance(v, list) else round(v, digits)  # noqa: E731
        res.update({k: None if v is None else rounded(v, digits) for k, (v, digits) in found.items()
                    if v is not None or k not in optional})
        return res


def run_walk(trial: Trial | None = None, *fields_, progress: bool = True, log_path: str | Path | None = None,
             video_path: str | Path | None = None, stop_when_all_fell: bool = False, **field_values):
    """Walk the ``trial`` and return its metrics (module docstring): a dict, or a list of one
    per group (``Trial``). ``log_path``: a CSV of every control step and env; ``video_path``:
    an MP4 of the first env; ``stop_when_all_fell``: end the trial once every seed fell.

    ``run_walk(controller, height_m, ..., name=value)`` (a Trial's fields in its order) is the
    form from before the Trial record, kept for the callers that use it (paper_figures).
    """
    if not isinstance(trial, Trial):
        trial = Trial(*(() if trial is None else (trial,)), *fields_, **field_values)
    elif fields_ or field_values:
        raise TypeError("run_walk takes a Trial or a Trial's fields, not both")
    groups = trial.groups()
    seeds, k = trial.seeds, groups or 1
    if seeds < 1:
        raise ValueError(f"seeds must be >= 1, got {seeds}")
    group_heights, group_speeds = trial.per_group("height_m"), trial.per_group("speed_mps")
    n = seeds * k
    params = trial.params
    if isinstance(params, (list, tuple)):
        params = [p for p in params for _ in range(seeds)]
    heights = [h for h in group_heights for _ in range(seeds)]
    speeds = [v for v in group_speeds for _ in range(seeds)]
    env, ctrl, obs = start_trials(trial.controller, heights, speeds, trial.seed0, trial.checkpoint, trial.params_path,
                                  params, trial.launch_speed_mps, path=trial.path,
                                  lookahead_m=PATH_LOOKAHEAD_M if trial.path else 0.0, payload_kg=trial.payload_kg)
    if trial.foot_dither_m > 0:
        ctrl = ForwardDither(ctrl, trial.foot_dither_m, trial.seed0)
    launch = env.config.init_forward_speed_mps[0]
    group_pushes = trial.per_group("push")
    for g, push in enumerate(group_pushes):
        if push is not None:
            ids = np.arange(g * seeds, (g + 1) * seeds)
            env.perturbations.add(ids, push.force_n, push.direction_rad,
                                  push.start_s + push.phase_step_s * np.arange(seeds), push.duration_s)
    start_y = obs["torso_pos"][:, 1].numpy().copy()
    rec = GaitRecorder(n, heights, trial.settle_s, trial.seed0, log=log_path is not None)
    frames, renderer, overlay = ([], tracking_renderer(env), walk_overlay(env)) if video_path else (None, None, None)

    def on_step(k, obs, state, raw):
        rec(k, obs, state, raw)
        if frames is not None and k % 2 == 0:
            frames.append(renderer.frame(0, overlay=overlay()))

    desc = (f"walk {trial.controller} {trial.height_m} m {trial.speed_mps} m/s" if not groups
            else f"walk {trial.controller} x{groups} groups")
    trial_loop(env, ctrl, obs, int(round(trial.seconds / CONTROL_DT)), on_step, desc,
               progress, stop=(lambda: not rec.alive().any()) if stop_when_all_fell else None, on_action=rec.command)
    env.close()
    if rec.rows is not None:
        _write_csv(log_path, rec.rows)
    if frames is not None:
        write_video(video_path, frames)

    def summary(g: int, height_m, speed_mps, push: Push | None) -> dict:
        got = rec.summary(slice(g * seeds, (g + 1) * seeds), start_y, trial.seconds - trial.settle_s)
        res = {"controller": trial.controller, "height_m": height_m, "speed_cmd_mps": speed_mps,
               "seconds": trial.seconds, "seeds": seeds, "seed0": trial.seed0, "falls": got.pop("falls"),
               "fell_at_s": got.pop("fell_at_s"), "payload_kg": trial.payload_kg}
        if push is not None:
            res.update(force_n=push.force_n, direction_rad=push.direction_rad, duration_s=push.duration_s,
                       survived=seeds - res["falls"])
        return {**res, **got}

    if not groups:
        return {**summary(0, trial.height_m, trial.speed_mps, trial.push), "launch_speed_mps": launch}
    return [summary(g, group_heights[g], group_speeds[g], group_pushes[g]) for g in range(groups)]


def _one_or_list(values):
    """A command's tuple of statures or speeds as a Trial's: one value, or a list (groups)."""
    return values[0] if len(values) == 1 else list(values)


def walk(cfg: WalkConfig, progress: bool = True):
    """``research walk``: the gait metrics of ``cfg``'s trial (``run_walk``)."""
    cfg.validate()
    trial = Trial(cfg.controller, _one_or_list(cfg.height_m), _one_or_list(cfg.speed_mps), cfg.seconds, cfg.seeds,
                  seed0=cfg.seed0, checkpoint=cfg.checkpoint, path=cfg.path, params_path=cfg.params,
                  payload_kg=cfg.payload_kg)
    return run_walk(trial, progress=progress, log_path=cfg.log, video_path=cfg.video)


PUSH_KEYS = ("controller", "height_m", "speed_cmd_mps", "force_n", "direction_rad", "duration_s", "seeds",
             "survived", "falls", "fell_at_s")
"""What ``push`` reports of each group's trial."""


def push(cfg: PushConfig, progress: bool = True):
    """``research push``: one push per seed (seed k at 6 + 0.07 k s) and how many walked on
    to the trial's end (``survival``), per group."""
    cfg.validate()
    trial = Trial(cfg.controller, _one_or_list(cfg.height_m), _one_or_list(cfg.speed_mps), cfg.seconds(), cfg.seeds,
                  push=cfg.push(), seed0=cfg.seed0, checkpoint=cfg.checkpoint, path=cfg.path,
                  params_path=cfg.params, payload_kg=cfg.payload_kg)
    result = run_walk(trial, progress=progress, video_path=cfg.video)
    pick = lambda r: {k: r[k] for k in PUSH_KEYS}  # noqa: E731
    return [pick(r) for r in result] if isinstance(result, list) else pick(result)


LOG_COLUMNS = ("seed", "t", "torso_x", "torso_y", "torso_z", "com_x", "com_y", "com_z", "left_contact",
               "right_contact", "torso_angle", "single_support", "stance")


def _write_csv(path, rows):
    write_csv(path, LOG_COLUMNS, rows)


def write_csv(path, header, rows) -> Path:
    """Write a CSV atomically (a temporary file renamed into place): never a half-written file."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    with tmp.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(header)
        w.writerows(rows)
    tmp.replace(path)
    return path


def tracking_renderer(env):
    from research.envs.render import TrackingRenderer  # offscreen GL only when a video is asked for

    return TrackingRenderer(env.physics)


def walk_overlay(env, i: int = 0):
    """The text and push arrow of env ``i``'s video frames (``render.WalkOverlay``): call it once per frame."""
    from research.envs.render import WalkOverlay

    return WalkOverlay(env, i)


def write_video(path, frames, fps=25):
    import imageio.v2 as imageio

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    imageio.mimwrite(path, frames, fps=fps, macro_block_size=8)
