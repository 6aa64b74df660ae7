"""A single exo-biped as a gymnasium env, for users of other RL libraries.

The same physics, model, rewards and perturbations as ``ExoBipedEnv`` (a batch of one).
Observation: the env's named observations concatenated in ``exo_env.OBS_SIZES`` order
(float32, 64 values; ``OBS_SIZE``). Action: 36 values, [q_target (12, rad), qd_target (12, rad/s),
tau_ff (12, N m)], bounded by the joint ranges, 20 rad/s and the torque limits; the PD gains
are the model's defaults (``mjcf.JOINTS``).
``info`` carries every reward term and the ``unstable`` flag.
"""

from __future__ import annotations

import gymnasium
import numpy as np
import torch
from gymnasium import spaces
from tensordict import TensorDict

from research.envs.exo_env import OBS_SIZES, REWARD_TERMS, EnvConfig, ExoBipedEnv, zero_command

if "ExoBiped-v0" not in gymnasium.registry:
    gymnasium.register(id="ExoBiped-v0", entry_point="research.envs.gym_env:ExoBipedGymEnv")

OBS_SIZE = sum(OBS_SIZES.values())
"""Observation length: the named observations of ``exo_env.OBS_SIZES``, concatenated."""
ACTION_SIZE = 36
"""[q_target (12, rad), qd_target (12, rad/s), tau_ff (12, N m)]."""


def observation_vector(td: TensorDict) -> np.ndarray:
    """(N, OBS_SIZE) float32: a batch of the env's observations flattened as this env's are."""
    return torch.cat([td[k].reshape(td.batch_size[0], -1) for k in OBS_SIZES], -1).float().numpy()


def joint_command(action: np.ndarray) -> TensorDict:
    """The env's joint command for (N, 36) actions of this env, with the model's default gains."""
    a = torch.as_tensor(np.asarray(action, dtype=np.float32))
    if a.ndim != 2 or a.shape[1] != ACTION_SIZE:
        raise ValueError(f"actions must be (N, {ACTION_SIZE}), got {tuple(a.shape)}")
    return zero_command(a.shape[0]).update({"q_target": a[:, :12].clone(), "qd_target": a[:, 12:24].clone(),
                                            "tau_ff": a[:, 24:].clone()})


class ExoBipedGymEnv(gymnasium.Env):
    """gymnasium.make("research.envs.gym_env:ExoBiped-v0", height_m=1.8, reward="eq28", path=None,
    max_episode_steps=32000)."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 50}

    def __init__(self, height_m: float = 1.8, reward: str = "eq28", path: str | None = None,
                 max_episode_steps: int = 32_000, render_mode: str | None = None, **config):
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        cfg = EnvConfig(num_envs=1, heights_m=(height_m,), reward=reward, path=path,
                        max_episode_steps=max_episode_steps, threads=1, **config)
        self._env = ExoBipedEnv(cfg)
        self.render_mode = render_mode
        self._renderer = None
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(OBS_SIZE,), dtype=np.float32)
        spec = self._env.action_spec
        low = np.concatenate([spec[k].space.low[0].numpy() for k in ("q_target", "qd_target", "tau_ff")])
        high = np.concatenate([spec[k].space.high[0].numpy() for k in ("q_target", "qd_target", "tau_ff")])
        self.action_space = spaces.Box(low.astype(np.float32), high.astype(np.float32), dtype=np.float32)

    @staticmethod
    def _flat(td: TensorDict) -> np.ndarray:
        return observation_vector(td)[0]

    def _info(self, td: TensorDict) -> dict:
        info = {k: float(td["reward_terms", k][0, 0]) for k in REWARD_TERMS}
        info["unstable"] = bool(td["unstable"][0, 0])
        return info

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is not None:
            self._env.set_seed(seed)
        td = self._env.reset()
        return self._flat(td), self._info(td)

    def step(self, action):
        out = self._env.step(joint_command(np.asarray(action, dtype=np.float32).reshape(1, -1)))["next"]
        return (self._flat(out), float(out["reward"][0, 0]), bool(out["terminated"][0, 0]),
                bool(out["truncated"][0, 0]), self._info(out))

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        from research.envs.render import TrackingRenderer

        if self._renderer is None:
            self._renderer = TrackingRenderer(self._env.physics, 640, 480, distance_m=4.0, elevation_deg=-10.0,
                                              azimuth_deg=90.0)
        return self._renderer.frame(0)

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        self._env.close()
