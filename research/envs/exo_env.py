"""The batched exo-biped environment (TorchRL ``EnvBase``, ``batch_size=[N]``).

N MuJoCo simulations in one process (``physics.BatchedMujoco``), a 50 Hz control loop
(Sec. 5), pushes at the torso centre (Sec. 6), random target coordinates and speeds
(Sec. 5.2), resets when the torso falls (Sec. 6). The action is the low-level joint command
-- position targets, velocity targets, feedforward torques and PD gains for the 12 joints,
``tau = kp (q* - q) + kd (qd* - qd) + tau_ff`` at the physics rate -- so any
controller, classical or learned, drives the same physics; composing the core controller
with a residual policy happens in a layer above this env.

Observations (all float32, world frame unless noted; +x forward, +y left, +z up)::

    torso_pos      (N, 3)  m
    torso_quat     (N, 4)  w, x, y, z
    torso_angle    (N, 1)  P of Eq. 4: angle between torso z and world z, rad
    torso_linvel   (N, 3)  m/s
    torso_angvel   (N, 3)  torso frame (gyro), rad/s
    com_pos        (N, 3)  whole-body COM minus torso centre, m
    com_vel        (N, 3)  COM velocity minus torso velocity, m/s
    joint_pos      (N, 12) rad, ordered as mjcf.JOINT_NAMES
    joint_vel      (N, 12) rad/s
    contact        (N, 2)  left, right sole in contact (1.0) or not (0.0)
    contact_force  (N, 2)  normal force at each sole, N
    sole_pos       (N, 6)  left then right sole centre, m
    target_xy      (N, 2)  target coordinate, m
    target_speed   (N, 1)  m/s
    time           (N, 1)  s since reset
    sole_grf       (N, 6)  the ground's force on the left then the right foot, world frame, N
                           (MuJoCo's contact sensor, at the end of the control period)
    unstable       (N, 1)  bool: a numerical blow-up ended this step (keep out of training)
    reward_terms/* (N, 1)  every reward term of rewards.py, whatever the preset

Episodes end (``terminated``) when the torso centre drops below 0.6 m x (h / 1.8) or passes
``max_forward_m``; they are ``truncated`` at ``max_episode_steps`` (Table 2: 32,000) and when
the env blew up numerically. A new random target is drawn whenever the torso passes the
current target's forward coordinate (Sec. 6); on a waypoint path, the next waypoint ahead
(the first more than ``path_lookahead_m`` ahead of the torso).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from research.envs import commands, rewards
from research.envs.body import NOMINAL_HEIGHT_M, body_spec, check_height, check_payload
from research.envs.config import CONTROL_HZ, EnvConfig  # noqa: F401  (EnvConfig: imported from here too)
from research.envs.mjcf import JOINTS, MAX_KD, MAX_KP, TIMESTEP_S, actuator_controls, default_gains
from research.envs.perturbations import Perturbations
from research.envs.push_curriculum import PushCurriculum
from research.envs.physics import BatchedMujoco

FALL_HEIGHT_M = 0.6
"""Torso height below which the 1.8 m biped has fallen (m); scales with stature."""
CONTROL_DT = 1.0 / CONTROL_HZ
"""Its period (s): one env step."""
CONTACT_THRESHOLD_N = 1.0
"""A sole touches the ground when its normal force exceeds this (N)."""

OBS_SIZES = {
    "torso_pos": 3, "torso_quat": 4, "torso_angle": 1, "torso_linvel": 3, "torso_angvel": 3,
    "com_pos": 3, "com_vel": 3, "joint_pos": 12, "joint_vel": 12, "contact": 2,
    "contact_force": 2, "sole_pos": 6, "target_xy": 2, "target_speed": 1, "time": 1, "sole_grf": 6,
}
REWARD_TERMS = ("height", "target", "target_leg", "target_fixed", "speed", "speed_abs", "speed_tracking",
                "forward_travel", "torso_stability", "leg_contact")


def substeps(config: EnvConfig, timestep_s: float) -> int:
    """Physics steps per control step; the control period must be a whole number of them."""
    n = 1.0 / (config.control_hz * timestep_s)
    if abs(n - round(n)) > 1e-9 or round(n) < 1:
        raise ValueError(f"control_hz={config.control_hz} is not a whole divisor of 1/{timestep_s} s")
    return int(round(n))


def _validate(config: EnvConfig) -> np.ndarray:
    if config.num_envs < 1:
        raise ValueError(f"num_envs must be >= 1, got {config.num_envs}")
    heights = np.asarray(config.heights_m, dtype=np.float64).reshape(-1)
    if heights.size == 1:
        heights = np.full(config.num_envs, heights[0])
    if heights.size != config.num_envs:
        raise ValueError(f"heights_m has {heights.size} entries; give 1 or num_envs={config.num_envs}")
    for h in heights:
        check_height(h)
    check_payload(config.payload_kg)
    low, high = config.random_payload_kg
    if not 0 <= low <= high:
        raise ValueError(f"random_payload_kg must satisfy 0 <= LOW <= HIGH kg, got {config.random_payload_kg}")
    check_payload(config.payload_kg + high)
    if config.reward not in rewards.REWARD_PRESETS:
        raise ValueError(f"unknown reward preset {config.reward!r}; choose one of {', '.join(rewards.REWARD_PRESETS)}")
    if config.path is not None:
        commands.waypoint_path(config.path)  # raises on an unknown preset
    if not config.path_lookahead_m >= 0:
        raise ValueError(f"path_lookahead_m must be >= 0, got {config.path_lookahead_m}")
    if config.target_speeds_mps is not None and len(config.target_speeds_mps) != config.num_envs:
        raise ValueError(f"target_speeds_mps has {len(config.target_speeds_mps)} entries; give num_envs={config.num_envs}")
    lo, hi = config.random_push_range_n
    if not (config.random_pushes_per_s >= 0 and 0 <= lo <= hi):
        raise ValueError(f"random pushes need a rate >= 0 and 0 <= low <= high N, got {config.random_pushes_per_s}, "
                         f"{config.random_push_range_n}")
    if config.random_push_curriculum and not config.random_pushes_per_s > 0:
        raise ValueError("random_push_curriculum needs random pushes (random_pushes_per_s > 0)")
    share, (s_lo, s_hi) = config.random_push_sector_share, config.random_push_sector
    if not 0 <= share <= 1:
        raise ValueError(f"random_push_sector_share must be in [0, 1], got {share}")
    if share > 0 and not (config.random_pushes_per_s > 0 and not config.random_push_curriculum
                          and -2 * np.pi <= s_lo < s_hi <= 2 * np.pi):
        raise ValueError("a random push sector needs uniform random pushes (no curriculum) and a sector "
                         f"LOW < HIGH within +-2 pi rad, got {config.random_push_sector}")
    if config.max_episode_steps < 1:
        raise ValueError(f"max_episode_steps must be >= 1, got {config.max_episode_steps}")
    return heights


def fall_height(heights_m) -> np.ndarray:
    """Torso height below which a biped of stature ``heights_m`` (m) has fallen (m)."""
    return FALL_HEIGHT_M * np.asarray(heights_m, dtype=np.float64) / NOMINAL_HEIGHT_M


def yaw(quat: np.ndarray) -> np.ndarray:
    """(N,) heading angle about world z (rad) of (N, 4) quaternions w, x, y, z."""
    w, x, y, z = quat.T
    return np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def zero_command(n: int) -> TensorDict:
    """The joint command of ``n`` envs that holds every joint at zero with the model's default
    gains, zero velocity target and no feedforward."""
    z = torch.zeros((n, 12))
    kp, kd = (torch.tensor(g, dtype=torch.float32).expand(n, 12).clone() for g in default_gains())
    return TensorDict({"q_target": z, "qd_target": z.clone(), "tau_ff": z.clone(), "kp": kp, "kd": kd}, batch_size=[n])


def random_payloads(config: EnvConfig, seed: int) -> np.ndarray:
    """(N,) each env's random payload (``EnvConfig.random_payload_kg``), in 0.5 kg steps (so that
    envs share compiled models), from a stream of its own: the env's other draws are as without."""
    low, high = config.random_payload_kg
    if high == 0:
        return np.zeros(config.num_envs)
    draws = np.random.default_rng([seed, 0x9A710AD]).uniform(low, high, config.num_envs)
    return np.clip(np.round(draws * 2) / 2, low, high)


class _TrialDraws:
    """``Generator.uniform`` for k envs of their own streams (``EnvConfig.trial_index0``): row i
    of a (k, ...) draw comes from generator i."""

    def __init__(self, generators):
        self.generators = generators

    def uniform(self, low, high, size):
        size = (size,) if np.isscalar(size) else tuple(size)
        return np.array([g.uniform(low, high, size[1:]) for g in self.generators]).reshape(size)


class ExoBipedEnv(EnvBase):
    """N exo-bipeds in one process. See the module docstring for keys and units."""

    def __init__(self, config: EnvConfig = EnvConfig(), seed: int = 0, device="cpu"):
        heights = _validate(config)
        super().__init__(device=device, batch_size=torch.Size([config.num_envs]))
        self.config = config
        self.payload_kg = config.payload_kg + random_payloads(config, seed)
        """(N,) the mass added to each env's backpack (kg)."""
        self.physics = BatchedMujoco(
            heights, substeps=substeps(config, TIMESTEP_S), threads=min(config.threads, config.num_envs),
            payload_kg=self.payload_kg)
        self.heights = heights
        self.scale = heights / NOMINAL_HEIGHT_M
        self.perturbations = Perturbations(config.num_envs)
        nominal_mass = body_spec(NOMINAL_HEIGHT_M).total_mass_kg
        self.push_scale = (np.array([body_spec(h).total_mass_kg / nominal_mass for h in heights])
                           if config.random_push_mass_scaled else np.ones(config.num_envs))
        self.push_curriculum = (PushCurriculum(config.num_envs, config.random_push_range_n)
                                if config.random_push_curriculum else None)
        self.path = None if config.path is None else commands.waypoint_path(config.path)
        n = config.num_envs
        self.target_xy = np.zeros((n, 2))
        self.target_origin = np.zeros((n, 2))
        """Torso position when each env's current target was set (m, world)."""
        self.target_speed = np.zeros(n)
        self.speed_held = np.zeros(n, dtype=bool)
        """Envs that keep their target speed at a new target (``held_speed_fraction``)."""
        self.waypoint_index = np.zeros(n, dtype=np.int64)
        self.step_count = np.zeros(n, dtype=np.int64)
        self.unstable_count = 0
        self._make_specs()
        self._make_gather()
        self._set_seed(seed)

    # ---- specs ------------------------------------------------------------------------------
    def _make_specs(self) -> None:
        n, f32 = self.batch_size, torch.float32
        obs = {k: Unbounded(shape=(*n, d), dtype=f32) for k, d in OBS_SIZES.items()}
        obs["unstable"] = Unbounded(shape=(*n, 1), dtype=torch.bool)
        obs["reward_terms"] = Composite({k: Unbounded(shape=(*n, 1), dtype=f32) for k in REWARD_TERMS}, shape=n)
        self.observation_spec = Composite(obs, shape=n)
        lo = torch.tensor([j.range_rad[0] for j in JOINTS] * 2, dtype=f32).expand(*n, 12)
        hi = torch.tensor([j.range_rad[1] for j in JOINTS] * 2, dtype=f32).expand(*n, 12)
        tau = torch.tensor([j.torque_limit_nm for j in JOINTS] * 2, dtype=f32).expand(*n, 12)
        self.action_spec = Composite(
            q_target=Bounded(low=lo, high=hi, shape=(*n, 12), dtype=f32),
            qd_target=Bounded(low=-20.0, high=20.0, shape=(*n, 12), dtype=f32),
            tau_ff=Bounded(low=-tau, high=tau, shape=(*n, 12), dtype=f32),
            kp=Bounded(low=0.0, high=MAX_KP, shape=(*n, 12), dtype=f32),
            kd=Bounded(low=0.0, high=MAX_KD, shape=(*n, 12), dtype=f32),
            shape=n,
        )
        self.reward_spec = Unbounded(shape=(*n, 1), dtype=f32)
        flag = lambda: Categorical(n=2, shape=(*n, 1), dtype=torch.bool)  # noqa: E731
        self.done_spec = Composite(done=flag(), terminated=flag(), truncated=flag(), shape=n)

    def _set_seed(self, seed: int | None) -> None:
        self.rng = np.random.default_rng(seed)
        first = self.config.trial_index0
        self.trial_rngs = None if first is None else \
            [np.random.default_rng([seed or 0, first + i]) for i in range(self.config.num_envs)]

    # ---- reset ------------------------------------------------------------------------------
    def _reset_envs(self, ids: np.ndarray) -> None:
        """Randomized initial state, commands and an empty force table for envs ``ids``."""
        cfg, k = self.config, len(ids)
        rng = self.rng if self.trial_rngs is None else _TrialDraws([self.trial_rngs[i] for i in ids])
        qpos = self.physics.default_qpos()[ids]
        qpos[:, 7:] += rng.uniform(-cfg.init_joint_noise_rad, cfg.init_joint_noise_rad, (k, 12))
        yaw = rng.uniform(-cfg.init_yaw_noise_rad, cfg.init_yaw_noise_rad, k)
        qpos[:, 3:7] = np.stack([np.cos(yaw / 2), 0 * yaw, 0 * yaw, np.sin(yaw / 2)], axis=-1)
        qvel = np.zeros((k, self.physics.nv))
        speed = rng.uniform(*cfg.init_forward_speed_mps, k)
        qvel[:, 0], qvel[:, 1] = speed * np.cos(yaw), speed * np.sin(yaw)
        self.physics.set_state(ids, qpos, qvel)
        # Drop the body so that its lowest sole sits 1 mm above the ground.
        soles = np.stack([self.physics.sensor("left_sole_pos")[ids, 2], self.physics.sensor("right_sole_pos")[ids, 2]])
        qpos[:, 2] -= soles.min(axis=0) - 0.001
        self.physics.set_state(ids, qpos, self.physics.feet_at_rest(ids, qpos, qvel))
        self.target_speed[ids] = commands.sample_target_speed(rng, k, cfg.target_speed_range_mps)
        if cfg.held_speed_fraction > 0:  # no draw at 0: the default's random stream is unchanged
            self.speed_held[ids] = rng.uniform(0.0, 1.0, k) < cfg.held_speed_fraction
            if cfg.held_speed_range_mps is not None:  # the held envs' own range (no draw without it)
                held_speed = commands.sample_target_speed(rng, k, cfg.held_speed_range_mps)
                self.target_speed[ids] = np.where(self.speed_held[ids], held_speed, self.target_speed[ids])
        if cfg.target_speeds_mps is not None:
            self.target_speed[ids] = np.asarray(cfg.target_speeds_mps, dtype=np.float64)[ids]
        self.target_xy[ids] = self._new_targets(ids, rng)
        self.step_count[ids] = 0
        self.perturbations.clear(ids)
        if self.push_curriculum is not None:
            self.push_curriculum.forget(ids)

    def _new_targets(self, ids: np.ndarray, rng=None) -> np.ndarray:
        self.target_origin[ids] = self.physics.qpos[ids, :2]
        if self.path is None:
            return commands.sample_targets(self.rng if rng is None else rng, self.physics.qpos[ids, :2])
        ahead = self.physics.qpos[ids, 0] + self.config.path_lookahead_m
        self.waypoint_index[ids] = np.searchsorted(self.path[:, 0], ahead, side="right")
        return self.path[np.minimum(self.waypoint_index[ids], len(self.path) - 1)]

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        mask = None if tensordict is None else tensordict.get("_reset", None)
        ids = np.arange(self.config.num_envs) if mask is None else np.nonzero(mask.reshape(-1).cpu().numpy())[0]
        self._reset_envs(ids)
        if mask is None and self.config.random_start_age:
            self.step_count[:] = self.rng.integers(0, self.config.max_episode_steps, self.config.num_envs)
        zeros = np.zeros(self.config.num_envs)
        out = self._observe(unstable=np.zeros(self.config.num_envs, dtype=bool),
                            terms={k: zeros for k in REWARD_TERMS})
        done = torch.zeros((*self.batch_size, 1), dtype=torch.bool)
        out.update({"done": done, "terminated": done.clone(), "truncated": done.clone()})
        return out

    # ---- checkpoints --------------------------------------------------------------------------
    def snapshot(self) -> dict:
        """The whole mutable state (physics, commands, counters, random generator, pushes, push
        curriculum): ``restore`` of it continues these episodes exactly (a resumed training run)."""
        ph, pert = self.physics, self.perturbations
        return {
            "physics_state": ph.state.copy(), "sensordata": ph.sensordata.copy(),
            "target_xy": self.target_xy.copy(), "target_origin": self.target_origin.copy(),
            "target_speed": self.target_speed.copy(), "speed_held": self.speed_held.copy(),
            "waypoint_index": self.waypoint_index.copy(), "step_count": self.step_count.copy(),
            "unstable_count": self.unstable_count, "rng": self.rng.bit_generator.state,
            "perturbations": {k: getattr(pert, k).copy() for k in ("start", "duration", "magnitude", "direction")},
            "push_curriculum": None if self.push_curriculum is None else self.push_curriculum.state(),
        }

    def restore(self, snap: dict) -> None:
        ph = self.physics
        ph.state[:] = snap["physics_state"]
        ph.sensordata[:] = snap["sensordata"]
        for k in ("target_xy", "target_speed", "waypoint_index", "step_count"):
            getattr(self, k)[:] = snap[k]
        self.target_origin[:] = snap.get("target_origin", self.target_origin)
        self.speed_held[:] = snap.get("speed_held", self.speed_held)  # older snapshots: none held
        self.unstable_count = snap["unstable_count"]
        self.rng.bit_generator.state = snap["rng"]
        for k, v in snap["perturbations"].items():
            setattr(self.perturbations, k, v.copy())
        if snap.get("push_curriculum") is not None:
            self.push_curriculum.load(snap["push_curriculum"])

    # ---- step -------------------------------------------------------------------------------
    def control_from_action(self, tensordict: TensorDictBase) -> np.ndarray:
        """(N, 36) MuJoCo controls from the action's targets, torques and gains (mjcf.actuator_controls)."""
        parts = [tensordict.get(k).detach() for k in ("q_target", "qd_target", "tau_ff", "kp", "kd")]
        return actuator_controls(*parts).to("cpu", torch.float64).numpy()

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        ctrl = self.control_from_action(tensordict)
        ph = self.physics
        x_before = ph.qpos[:, 0].copy()
        force = self.perturbations.force(ph.time, yaw(ph.qpos[:, 3:7]))
        unstable = ph.step(ctrl, force).unstable
        self.step_count += 1
        if self.config.random_pushes_per_s > 0:
            self._random_pushes()
        any_unstable = unstable.any()
        if any_unstable:
            ids = np.nonzero(unstable)[0]
            self.unstable_count += len(ids)
            self._reset_envs(ids)
            x_before[ids] = ph.qpos[ids, 0]
        terms = self._reward_terms(x_before)
        if any_unstable:
            terms = {k: np.where(unstable, 0.0, v) for k, v in terms.items()}
        reward = rewards.total(terms, self.config.reward)

        torso = ph.qpos[:, :3]
        lookahead = self.config.path_lookahead_m if self.path is not None else 0.0
        passed = torso[:, 0] + lookahead > self.target_xy[:, 0]
        if passed.any():
            ids = np.nonzero(passed)[0]
            self.target_xy[ids] = self._new_targets(ids)
            if self.config.resample_speed_with_target and self.path is None:
                ids = ids[~self.speed_held[ids]]
                self.target_speed[ids] = commands.sample_target_speed(self.rng, len(ids),
                                                                      self.config.target_speed_range_mps)
        fallen = torso[:, 2] < self._fall_height
        if self.push_curriculum is not None:
            self.push_curriculum.judge(ph.time, fallen & ~unstable)
        terminated = (fallen | (torso[:, 0] > self.config.max_forward_m)) & ~unstable
        truncated = (self.step_count >= self.config.max_episode_steps) | unstable
        return self._observe(unstable, terms, reward, terminated, truncated)

    def _random_pushes(self) -> None:
        """Start a random push (``EnvConfig.random_pushes_per_s``) in envs not being pushed."""
        cfg, ph, pert = self.config, self.physics, self.perturbations
        idle = ~(pert.active_magnitude(ph.time) > 0).any(axis=1)
        if self.push_curriculum is not None:
            idle &= self.push_curriculum.idle()
        start = idle & (self.rng.random(cfg.num_envs) < cfg.random_pushes_per_s / cfg.control_hz)
        if start.any():
            ids = np.nonzero(start)[0]
            pert.clear(ids)  # their earlier pushes are over
            if self.push_curriculum is not None:
                magnitude, direction = self.push_curriculum.draw(self.rng, ids, ph.time[ids])
            else:
                magnitude = self.rng.uniform(*cfg.random_push_range_n, ids.size)
                direction = self.rng.uniform(-np.pi, np.pi, ids.size)
                if cfg.random_push_sector_share > 0:  # no extra draws without a sector: the same stream as before
                    in_sector = self.rng.random(ids.size) < cfg.random_push_sector_share
                    direction[in_sector] = self.rng.uniform(*cfg.random_push_sector, int(in_sector.sum()))
            pert.add(ids, magnitude * self.push_scale[ids], direction, ph.time[ids])

    def _reward_terms(self, x_before: np.ndarray) -> dict[str, np.ndarray]:
        ph = self.physics
        torso_xy, vel_xy = ph.qpos[:, :2], ph.qvel[:, :2]
        return {
            "height": rewards.height(ph.qpos[:, 2], self.scale),
            "target": rewards.target_error(torso_xy, self.target_xy),
            "target_leg": rewards.target_error(torso_xy - self.target_origin, self.target_xy - self.target_origin),
            "target_fixed": rewards.target_error_fixed(torso_xy, self.target_xy),
            "speed": rewards.speed(vel_xy, self.target_speed),
            "speed_abs": rewards.speed(vel_xy, self.target_speed, absolute=True),
            "speed_tracking": rewards.speed(vel_xy, self.target_speed, absolute=True,
                                            weight=self.config.speed_tracking_weight),
            "forward_travel": rewards.forward_travel(x_before, ph.qpos[:, 0]),
            "torso_stability": rewards.torso_stability(self.torso_angle(), ph.qvel[:, 3:6]),
            "leg_contact": rewards.leg_contact(ph.leg_touch),
        }

    # ---- observations -----------------------------------------------------------------------
    def torso_angle(self) -> np.ndarray:
        """(N,) P of Eq. 4: acos of the world-z component of the torso's z axis (rad)."""
        _, x, y, _ = self.physics.qpos[:, 3:7].T
        return np.arccos(np.clip(1.0 - 2.0 * (x * x + y * y), -1.0, 1.0))

    def _make_gather(self) -> None:
        """Column map from [MuJoCo state | sensordata] to the flat observation (one fancy index per step)."""
        ph = self.physics
        q, v, nstate = ph._qpos0, ph._qvel0, ph.nstate
        sens = lambda name: list(range(nstate + ph.sensor_slices[name].start, nstate + ph.sensor_slices[name].stop))  # noqa: E731
        sources = {
            "torso_pos": range(q, q + 3), "torso_quat": range(q + 3, q + 7), "torso_linvel": range(v, v + 3),
            "torso_angvel": sens("torso_gyro"), "com_pos": sens("com_pos"), "com_vel": sens("com_vel"),
            "joint_pos": range(q + 7, q + ph.nq), "joint_vel": range(v + 6, v + ph.nv),
            "contact_force": sens("left_touch") + sens("right_touch"),
            "sole_pos": sens("left_sole_pos") + sens("right_sole_pos"), "time": [0],
            "sole_grf": sens("left_grf") + sens("right_grf"),
        }
        offsets = np.cumsum([0, *OBS_SIZES.values()])
        self._cols = {k: slice(offsets[i], offsets[i + 1]) for i, k in enumerate(OBS_SIZES)}
        dst, src = [], []
        for key, cols in sources.items():
            dst += list(range(self._cols[key].start, self._cols[key].stop))
            src += list(cols)
        self._gather_dst, self._gather_src = np.array(dst), np.array(src)
        self._flat = np.zeros((self.config.num_envs, offsets[-1]))
        self._fall_height = fall_height(self.heights)

    def _observe(self, unstable, terms, reward=None, terminated=None, truncated=None) -> TensorDict:
        """The step's TensorDict: observations, reward terms, and (after a step) reward and flags."""
        ph, c, flat = self.physics, self._cols, self._flat
        flat[:, self._gather_dst] = np.concatenate([ph.state, ph.sensordata], axis=1)[:, self._gather_src]
        flat[:, c["torso_angle"]] = self.torso_angle()[:, None]
        flat[:, c["com_pos"]] -= flat[:, c["torso_pos"]]
        flat[:, c["com_vel"]] -= flat[:, c["torso_linvel"]]
        flat[:, c["contact"]] = flat[:, c["contact_force"]] > CONTACT_THRESHOLD_N
        flat[:, c["target_xy"]] = self.target_xy
        flat[:, c["target_speed"]] = self.target_speed[:, None]
        obs = torch.from_numpy(flat.astype(np.float32)).split(list(OBS_SIZES.values()), dim=-1)
        out = dict(zip(OBS_SIZES, obs))
        scalars = np.stack([terms[k] for k in REWARD_TERMS] + ([] if reward is None else [reward]), axis=-1)
        scalars = torch.from_numpy(scalars.astype(np.float32)).split(1, dim=-1)
        out["reward_terms"] = dict(zip(REWARD_TERMS, scalars))
        if reward is not None:
            out["reward"] = scalars[-1]
            flags = torch.from_numpy(np.stack([terminated, truncated, terminated | truncated, unstable], axis=-1))
            out["terminated"], out["truncated"], out["done"], out["unstable"] = flags.split(1, dim=-1)
        else:
            out["unstable"] = torch.from_numpy(unstable.copy()).reshape(*self.batch_size, 1)
        return TensorDict(out, batch_size=self.batch_size)

    # ---- helpers for controllers and tests --------------------------------------------------
    def zero_action(self) -> TensorDict:
        """Hold every joint at zero with the default gains, zero velocity target, no feedforward."""
        return zero_command(self.batch_size[0])

    def close(self, *, raise_if_closed: bool = True) -> None:
        self.physics.close()
        super().close(raise_if_closed=raise_if_closed)
