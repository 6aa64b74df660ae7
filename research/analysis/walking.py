"""Walking trials: run a controller on a batch of seeds and measure the gait.

One env per seed, all in one batched env. Every seed starts from its own randomized initial
state (joint noise, yaw), in double support with the feet planted and the torso moving
forward at ``LAUNCH_SPEED_MPS`` (or the command, if lower); the controller accelerates to
the command. Metrics, all measured from the simulation:

* ``falls`` / ``fell_at_s``: torso centre below the env's fall height;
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
  target, heading frame; lateral positive to the left).
"""

from __future__ import annotations

import csv
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from research.control.core import CONTROLLERS as CORE_CONTROLLERS
from research.control.core import CoreController, load_params
from research.control.custom import CustomControllerError, NotSteerableError, is_custom, make_custom
from research.control.gait import SINGLE, GaitState
from research.envs.exo_env import CONTROL_DT, EnvConfig, ExoBipedEnv, fall_height, yaw

CONTROLLERS = (*CORE_CONTROLLERS, "global", "local")
LEARNED = ("global", "local")
"""Every controller the trials run: the core ones and the learned ones."""
LAUNCH_SPEED_MPS = 0.2
"""Initial torso speed of a trial (or the command, if lower), m/s: the feet planted side by
side, the first steps accelerate the body to the command. None launches at the command.
A body moving with its feet together is an artificial start, and a fast one tests the launch
rather than the walking: with stage 8's parameters, 30 seeds x 15 s at 0.7 m/s, a launch
at 0.2 / 0.3 / 0.4 / 0.5 / 0.6 / 0.7 m/s gave 0 / 1 / 1 / 4 / 22 / 20 falls, all in the first
6.3 s (0 / 1 / 1 at 1.0 m/s for 0.2 / 0.3 / 0.5, and 0 / 1 / 0 at 1.3 m/s). Tuning stages 8-17
launched at 0.5 m/s."""
PATH_LOOKAHEAD_M = 3.0
"""On a path, the target is the first waypoint this far ahead (training drew targets 3-6 m)."""
PLACEMENT_SATURATED_M = 1e-3
"""An Eq. 17 forward target closer than this to the COM counts as clamped (m)."""


@dataclass(frozen=True)
class Push:
    """A push for every seed: magnitude (N), direction (rad, Fig. 7 convention), duration (s), and
    start time of seed k: ``start_s + k * phase_step_s`` (a different gait phase per seed)."""

    force_n: float
    direction_rad: float
    duration_s: float = 0.1
    start_s: float = 6.0
    phase_step_s: float = 0.07


def make_controller(name: str, heights, params_path=None, params=None, checkpoint=None):
    """The named controller: a core one with the committed parameters (or ``params``: one
    CoreParams for every env, or a list of one per env), a learned one from ``checkpoint``
    (default: the committed policy), or a user's ``MODULE:FACTORY`` (``control.custom``).
    Every one is called ``action, state, raw = c(obs, state)``."""
    if is_custom(name):
        if params is not None or params_path is not None or checkpoint is not None:
            raise ValueError(f"controller {name!r} takes no core parameters or checkpoint")
        return make_custom(name, heights)
    if name not in CONTROLLERS:
        raise ValueError(f"unknown controller {name!r}; choose one of {', '.join(CONTROLLERS)} or MODULE:FACTORY")
    if name in LEARNED:
        from research.algos.policy import load_policy

        return load_policy(heights, checkpoint, name)
    if params is not None:
        clip = name == "core-clipped"
        if isinstance(params, (list, tuple)):
            return CoreController(heights, [replace(p, clip=clip) for p in params])
        return CoreController(heights, replace(params, clip=clip))
    return CoreController(heights, load_params(name, params_path))


def start_trials(controller: str, heights, speeds, seed0: int = 0, checkpoint=None, params_path=None, params=None,
                 launch_speed_mps: float | None = LAUNCH_SPEED_MPS, path: str | None = None,
                 lookahead_m: float = 0.0, steer: bool = False):
    """One batched env with an env per trial (``heights`` and ``speeds``: one stature and target
    speed per env), the controller for it and the reset observations: ``env, ctrl, obs``.
    Launch as the module docstring says; ``path``: None for random targets (as in training),
    or a waypoint path of ``commands.ALL_PATHS`` with its target ``lookahead_m`` ahead;
    ``steer``: the controller's walking heading turned towards the target
    (``control.steering.SteerToTarget``; a policy trained on the steered core steers at its
    training's rate whether asked or not)."""
    heights, speeds = list(heights), list(speeds)
    if len(heights) != len(speeds):
        raise ValueError(f"one stature and one speed per trial: got {len(heights)} and {len(speeds)}")
    ctrl = make_controller(controller, heights, params_path, params, checkpoint)
    launch = min(speeds) if launch_speed_mps is None else min(min(speeds), launch_speed_mps)
    cfg = EnvConfig(num_envs=len(heights), heights_m=tuple(heights), target_speeds_mps=tuple(speeds),
                    init_forward_speed_mps=(launch, launch), max_forward_m=1e6, max_episode_steps=10**9,
                    path=path, path_lookahead_m=lookahead_m)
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
    """(N,) True where the torso centre is above ``fall_h`` (N,) m and the env did not blow up."""
    return (obs["torso_pos"][:, 2].numpy() >= fall_h) & ~obs["unstable"].numpy().reshape(-1)


def trial_loop(env, controller, obs, steps: int, on_step, desc: str = "trial", progress: bool = True, stop=None):
    """The one trial loop for any controller ``(obs, state) -> (action, state, raw)``: ``steps``
    control steps of the batched ``env`` from its reset observations ``obs``;
    ``on_step(k, obs, state, raw)`` sees every step's result, and the loop ends early when
    ``stop()`` is true."""
    state = controller.initial_state(obs)
    for k in tqdm(range(steps), desc=desc, disable=not progress, mininterval=2.0):
        action, state, raw = controller(obs, state)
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
    """Accumulates the gait metrics of the module docstring from a trial's steps (n envs).
    The gait events come from the controller's state (``state.gait``) where it has one, else
    from the contacts (``ContactGait``)."""

    def __init__(self, n: int, heights_m, settle_s: float, start_xy: np.ndarray, seed0: int = 0,
                 log: bool = False):
        self.n, self.settle_s, self.seed0 = n, settle_s, seed0
        self.fall_h = np.broadcast_to(fall_height(heights_m), (n,))
        self.start_xy = start_xy
        self.fell_at = np.full(n, np.nan)
        self.com_xy, self.torso_y, self.times = [], [], []
        self.max_angle = np.zeros(n)
        self.max_yaw, self.yaw_sq, self.yaw_count = np.zeros(n), np.zeros(n), np.zeros(n)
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

    def _gait(self, obs, state):
        """(single, swing, touchdown, stance), each (n,): the controller's phase, or the contacts'."""
        g = getattr(state, "gait", None)
        if isinstance(g, GaitState):
            return ((g.phase == SINGLE).numpy(), g.swing.numpy(), g.touchdown.numpy(), g.stance.numpy())
        if self.contact_gait is None:
            self.contact_gait = ContactGait(self.n)
        return self.contact_gait(obs["contact"].numpy() > 0.5)

    def alive(self) -> np.ndarray:
        return np.isnan(self.fell_at)

    def __call__(self, k, obs, state, raw) -> None:
        n = self.n
        t = (k + 1) * CONTROL_DT
        pos = obs["torso_pos"].numpy()
        com = pos + obs["com_pos"].numpy()
        alive = self.alive()
        newly = alive & (pos[:, 2] < self.fall_h)
        self.fell_at[newly] = t
        alive &= ~newly
        single, swing, td, stance = self._gait(obs, state)
        angle = obs["torso_angle"][:, 0].numpy()
        measuring = t > self.settle_s
        self.max_angle = np.where(alive & single & measuring, np.maximum(self.max_angle, angle), self.max_angle)
        heading = getattr(state, "heading", None)  # the controller's walking heading; world +x without one
        heading = heading.numpy() if isinstance(heading, torch.Tensor) else np.zeros(n)
        yaw_err = yaw(obs["torso_quat"].numpy()) - heading
        yaw_err = np.abs(np.remainder(yaw_err + np.pi, 2 * np.pi) - np.pi)
        counted = alive & measuring
        self.max_yaw = np.where(counted, np.maximum(self.max_yaw, yaw_err), self.max_yaw)
        self.yaw_sq += np.where(counted, yaw_err**2, 0.0)
        self.yaw_count += counted
        soles = obs["sole_pos"].numpy().reshape(n, 2, 3)
        self.peak = np.where(single, np.maximum(self.peak, soles[np.arange(n), swing, 2]), self.peak)
        targeted = "foot_target" in raw  # the landing metrics need the commanded foot target
        for i in np.nonzero(td & alive)[0]:
            if measuring:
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
        self.com_xy.append(com[:, :2].copy())
        self.torso_y.append(pos[:, 1].copy())
        self.times.append(t)
        if self.rows is not None:
            contact = obs["contact"].numpy()
            for i in range(n):
                self.rows.append((self.seed0 + i, round(t, 4), *pos[i], *com[i], int(contact[i, 0]),
                                  int(contact[i, 1]), float(angle[i]), int(single[i]), int(stance[i])))

    def summary(self, envs: slice, **info) -> dict:
        """The metrics of the envs ``envs`` (a slice: one group of seeds)."""
        times, com_xy, torso_y = np.array(self.times), np.array(self.com_xy), np.array(self.torso_y)
        g = envs
        return _summary(info, self.settle_s, self.fell_at[g], times, com_xy[:, g], torso_y[:, g], self.start_xy[g],
                        self.max_angle[g], self.touch_x[g], self.clearances[g], self.placements[g],
                        self.landing_errors[g], (self.max_yaw[g], self.yaw_sq[g], self.yaw_count[g]))


def run_walk(controller: str = "core-clipped", height_m: float = 1.8, speed_mps: float = 1.0, seconds: float = 60.0,
             seeds: int = 10, push: Push | None = None, log_path: str | Path | None = None, settle_s: float = 5.0,
             seed0: int = 0, params_path=None, video_path: str | Path | None = None, progress: bool = True,
             params=None, stop_when_all_fell: bool = False, launch_speed_mps: float | None = LAUNCH_SPEED_MPS,
             checkpoint=None, path: str | None = None):
    """Walk ``seeds`` envs for ``seconds`` and return the metrics (see module docstring).

    Groups of ``seeds`` envs walk in one batch, and the result is then a list of one metric
    dict per group: ``params`` a list of K CoreParams (e.g. CMA-ES candidates), or
    ``height_m`` and / or ``speed_mps`` lists of K statures and speeds (one broadcasts).
    ``checkpoint``: the policy file of a learned controller (default: the committed one).
    ``path``: None for random targets 3-6 m ahead (as in training), or a path of
    ``commands.ALL_PATHS`` (e.g. 'straight') with the target ``PATH_LOOKAHEAD_M`` ahead on it.
    """
    lists = [len(v) for v in (params, height_m, speed_mps) if isinstance(v, (list, tuple))]
    if len(set(lists)) > 1:
        raise ValueError(f"params, height_m and speed_mps lists must have one length, got {lists}")
    groups = lists[0] if lists else None
    k = groups or 1
    per_group = lambda v: list(v) if isinstance(v, (list, tuple)) else [v] * k  # noqa: E731
    group_heights, group_speeds = per_group(height_m), per_group(speed_mps)
    n = seeds * k
    if isinstance(params, (list, tuple)):
        params = [p for p in params for _ in range(seeds)]
    heights = [h for h in group_heights for _ in range(seeds)]
    speeds = [v for v in group_speeds for _ in range(seeds)]
    env, ctrl, obs = start_trials(controller, heights, speeds, seed0, checkpoint, params_path, params,
                                  launch_speed_mps, path=path, lookahead_m=PATH_LOOKAHEAD_M if path else 0.0)
    launch = env.config.init_forward_speed_mps[0]
    if push is not None:
        env.perturbations.add(np.arange(n), push.force_n, push.direction_rad,
                              push.start_s + push.phase_step_s * (np.arange(n) % seeds), push.duration_s)
    start_xy = obs["torso_pos"][:, :2].numpy().copy()
    rec = GaitRecorder(n, heights, settle_s, start_xy, seed0, log=log_path is not None)
    frames, renderer, overlay = ([], tracking_renderer(env), walk_overlay(env)) if video_path else (None, None, None)

    def on_step(k, obs, state, raw):
        rec(k, obs, state, raw)
        if frames is not None and k % 2 == 0:
            frames.append(renderer.frame(0, overlay=overlay()))

    desc = f"walk {controller} {height_m} m {speed_mps} m/s" if not groups else f"walk {controller} x{groups} groups"
    trial_loop(env, ctrl, obs, int(round(seconds / CONTROL_DT)), on_step, desc,
               progress, stop=(lambda: not rec.alive().any()) if stop_when_all_fell else None)
    env.close()
    if rec.rows is not None:
        _write_csv(log_path, rec.rows)
    if frames is not None:
        write_video(video_path, frames)
    info = dict(controller=controller, seconds=seconds, seeds=seeds, seed0=seed0, push=push)
    if not groups:
        return {**rec.summary(slice(None), height_m=height_m, speed_cmd_mps=speed_mps, **info),
                "launch_speed_mps": launch}
    return [rec.summary(slice(g * seeds, (g + 1) * seeds), height_m=group_heights[g], speed_cmd_mps=group_speeds[g],
                        **info) for g in range(groups)]


def _summary(info, settle_s, fell_at, times, com_xy, torso_y, start_xy, max_angle, touch_x, clearances, placements,
             landing_errors, yaw_stats):
    controller, height_m, speed_mps, seconds = info["controller"], info["height_m"], info["speed_cmd_mps"], info["seconds"]
    seeds, seed0, push = info["seeds"], info["seed0"], info["push"]
    alive = np.isnan(fell_at)
    window = times > settle_s
    res = {
        "controller": controller, "height_m": height_m, "speed_cmd_mps": speed_mps, "seconds": seconds,
        "seeds": seeds, "seed0": seed0, "falls": int((~alive).sum()),
        "fell_at_s": [None if np.isnan(f) else round(float(f), 2) for f in fell_at],
    }
    if push is not None:
        res.update(force_n=push.force_n, direction_rad=push.direction_rad, duration_s=push.duration_s,
                   survived=int(alive.sum()))
    if alive.any() and window.sum() > 50:
        xy = com_xy[window][:, alive]
        x = xy[..., 0]
        tw = times[window]
        res["mean_speed_mps"] = round(float(((x[-1] - x[0]) / (tw[-1] - tw[0])).mean()), 4)
        per_s = int(round(1.0 / CONTROL_DT))
        v1 = (x[per_s::per_s] - x[:-per_s:per_s][: len(x[per_s::per_s])]) / 1.0
        res["speed_std_mps"] = round(float(v1.std()), 4) if v1.size else None
        d1 = np.linalg.norm(xy[per_s::per_s] - xy[:-per_s:per_s][: len(xy[per_s::per_s])], axis=-1)
        res["path_speed_mps"] = round(float(d1.mean()), 4) if d1.size else None
        lengths, cadence = [], []
        for i in np.nonzero(alive)[0]:
            tx = np.array(touch_x[i])
            if tx.size > 2:
                lengths.append(np.diff(tx).mean())
                cadence.append(60.0 * tx.size / (seconds - settle_s))
        res["step_length_m"] = round(float(np.mean(lengths)), 4) if lengths else None
        res["cadence_steps_per_min"] = round(float(np.mean(cadence)), 2) if cadence else None
        res["max_torso_angle_rad"] = round(float(max_angle[alive].max()), 4)
        clear = [min(c) for i, c in enumerate(clearances) if alive[i] and c]
        res["min_swing_clearance_m"] = round(float(min(clear)), 4) if clear else None
        res["lateral_drift_m"] = round(float(np.abs(torso_y[:, alive] - start_xy[alive, 1]).max()), 4)
        max_yaw, yaw_sq, yaw_count = (a[alive] for a in yaw_stats)
        res["max_torso_yaw_rad"] = round(float(max_yaw.max()), 4)
        res["torso_yaw_rms_rad"] = round(float(np.sqrt(yaw_sq.sum() / max(yaw_count.sum(), 1))), 4)
        place = np.concatenate([placements[i] for i in np.nonzero(alive)[0]] + [np.zeros(0)])
        if place.size:
            res["placement_forward_m"] = round(float(place.mean()), 4)
            res["placement_saturated_fraction"] = round(float((np.abs(place) <= PLACEMENT_SATURATED_M).mean()), 4)
        errors = np.array([e for i in np.nonzero(alive)[0] for e in landing_errors[i]]).reshape(-1, 2)
        if errors.size:
            res["touchdown_target_error_m"] = round(float(np.median(np.linalg.norm(errors, axis=-1))), 4)
            res["touchdown_error_forward_m"] = round(float(np.median(errors[:, 0])), 4)
            res["touchdown_error_lateral_m"] = round(float(np.median(errors[:, 1])), 4)
    return res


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
