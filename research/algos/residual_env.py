"""The residual env for training (Fig. 4): ``ExoBipedEnv`` driven by the core plus a policy's residual.

A TorchRL ``EnvBase`` with ``batch_size=[N]``. The action is the residual layer's
``action`` (N, 6; 8 with the extended bounds) in [-1, 1] (clamped there); the observation ``observation`` is the global
policy's input (``residual.policy_input``, unnormalised). The reward, ``done``,
``terminated``, ``truncated`` and ``unstable`` flags and the reward terms are the inner
env's; ``action_penalty`` w > 0 adds -w mean(a^2) to the reward (and as the reward term
``action_penalty``): a cost on how far the residual moves the core (paper_figures/results.md,
"held-fast-command"); ``action_rate_penalty`` w > 0 adds -w mean((a_t - a_{t-1})^2) over the
swing foot's three components (the reward term ``action_rate``; legged_gym's ``action_rate``,
Rudin et al. 2022), a cost on moving the foot's target from one control tick to the next, with
a_t the policy's own action (the mirrored world's, with ``symmetric``), 0 at an env's first step
after a reset; ``fall_penalty`` w > 0 adds -w on the step that ends in a fall (the reward term
``fall``; legged_gym's ``termination`` term, -200 in its Cassie config against 1.0 for the
velocity tracking, both scaled by the step: one fall costs 200 steps of the full tracking
reward), a price on a fall that the discount alone lets the critic see only seconds ahead.
The layer's state (core controller, history) is reset with the env's ``_reset`` mask, and
where the inner env reset an env itself after a numerical blow-up (``unstable``).

``snapshot()`` / ``restore()`` carry the whole mutable state (physics, commands, random
generator, controller, history) so that a resumed training run continues the same episodes.
"""

from __future__ import annotations

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Bounded, Composite, Unbounded
from torchrl.envs import EnvBase

from research.algos.residual import (POLICY_INPUT_SIZE, ResidualBounds, ResidualLayer,
                                     state_fields, state_from_fields)
from research.envs.exo_env import EnvConfig, ExoBipedEnv

PASSED_KEYS = ("reward", "done", "terminated", "truncated", "unstable")
FOOT = slice(0, 3)
"""The swing foot's components of the action (forward, lateral, vertical)."""
TRACKED_KEYS = ("torso_pos", "torso_linvel", "target_speed", "target_xy")
"""Inner observations passed through for the training metrics (speed and target errors)."""


class ResidualEnv(EnvBase):
    """N exo-bipeds, each driven by the core controller plus the action's residual.

    Args:
        config: the inner env's EnvConfig.
        seed: the inner env's seed.
        controller: the core under the residual (``core-clipped`` or ``raw-core``).
        bounds: ResidualBounds.
        compile: compile the core's tick.
        steer, symmetric: as ``ResidualLayer``'s.
        action_penalty: w of the reward's -w mean(a^2) (a: the action clamped to [-1, 1]); 0: none.
        action_rate_penalty: w of the reward's -w mean((a_t - a_{t-1})^2) over the foot's
            components (``FOOT``); 0: none.
        fall_penalty: w of the reward's -w on a step whose ``terminated`` is a fall (not the
            inner env's ``max_forward_m`` stop); 0: none.
        params: the core's ``CoreParams`` (default: the committed file's for ``controller``).
    """

    def __init__(self, config: EnvConfig, seed: int = 0, controller: str = "core-clipped",
                 bounds: ResidualBounds = ResidualBounds(), compile: bool = False, steer: float = 0.0,
                 symmetric: bool = False, action_penalty: float = 0.0, action_rate_penalty: float = 0.0,
                 fall_penalty: float = 0.0, params=None):
        inner = ExoBipedEnv(config, seed=seed)
        super().__init__(device="cpu", batch_size=inner.batch_size)
        self.inner = inner
        self.layer = ResidualLayer(self.inner.heights, controller, bounds, compile=compile, steer=steer,
                                   symmetric=symmetric, params=params)
        self.action_penalty = float(action_penalty)
        self.action_rate_penalty = float(action_rate_penalty)
        self.fall_penalty = float(fall_penalty)
        n = self.batch_size
        terms = self.inner.observation_spec["reward_terms"].clone()
        for name in self._added_terms():
            terms[name] = Unbounded(shape=(*n, 1), dtype=torch.float32)
        obs = {"observation": Unbounded(shape=(*n, POLICY_INPUT_SIZE), dtype=torch.float32),
               "unstable": self.inner.observation_spec["unstable"].clone(),
               "reward_terms": terms}
        obs.update({k: self.inner.observation_spec[k].clone() for k in TRACKED_KEYS})
        self.observation_spec = Composite(obs, shape=n)
        self.action_spec = Bounded(low=-1.0, high=1.0, shape=(*n, bounds.action_size), dtype=torch.float32)
        self.reward_spec = self.inner.reward_spec.clone()
        self.done_spec = self.inner.done_spec.clone()
        self._obs = None
        self._state = None
        self._last_foot = torch.zeros(*n, 3)
        """The policy's last foot action (``FOOT``, for ``action_rate_penalty``), unused where ``_fresh``."""
        self._fresh = torch.ones(*n, dtype=torch.bool)
        """(N,) the envs whose next step is their first since a reset (no rate cost)."""

    def _added_terms(self) -> list[str]:
        """The reward terms this wrapper adds to the inner env's."""
        return [name for name, w in (("action_penalty", self.action_penalty),
                                     ("action_rate", self.action_rate_penalty),
                                     ("fall", self.fall_penalty)) if w > 0]

    def _set_seed(self, seed: int | None) -> None:
        self.inner._set_seed(seed)

    def _out(self, inner_td: TensorDictBase, x: torch.Tensor, keys=()) -> TensorDict:
        terms = inner_td["reward_terms"]
        for name in self._added_terms():
            if name not in terms.keys():  # a reset: no action yet
                terms = terms.copy().set(name, torch.zeros(*self.batch_size, 1))
        out = {"observation": x, "reward_terms": terms}
        out.update({k: inner_td[k] for k in (*TRACKED_KEYS, *keys, "unstable")})
        return TensorDict(out, batch_size=self.batch_size)

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        mask = None if tensordict is None else tensordict.get("_reset", None)
        inner_in = None if mask is None else TensorDict({"_reset": mask}, batch_size=self.batch_size)
        obs = self.inner._reset(inner_in)
        if self._state is None or mask is None:
            self._state, mask = self.layer.initial_state(obs), None
            self._fresh = torch.ones_like(self._fresh)
        else:
            self._state = self.layer.reset_where(self._state, mask.reshape(-1), obs)
            self._fresh = self._fresh | mask.reshape(-1)
        self._obs = obs
        # The envs not reset took this tick's frame into their history at the step.
        x, self._state = self.layer.observe_where(obs, self._state, mask)
        return self._out(obs, x, ("done", "terminated", "truncated"))

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        action = tensordict["action"].detach()
        command, self._state, _ = self.layer.act(self._obs, self._state, action)
        nxt = self.inner._step(command)
        if self.action_penalty > 0:
            penalty = -self.action_penalty * action.clamp(-1.0, 1.0).pow(2).mean(-1, keepdim=True)
            nxt["reward"] = nxt["reward"] + penalty.to(nxt["reward"].dtype)
            nxt["reward_terms"]["action_penalty"] = penalty.to(torch.float32)
        if self.action_rate_penalty > 0:
            foot = action[:, FOOT].clamp(-1.0, 1.0)
            change = (foot - self._last_foot).pow(2).mean(-1, keepdim=True)
            rate = -self.action_rate_penalty * torch.where(self._fresh[:, None], torch.zeros_like(change), change)
            nxt["reward"] = nxt["reward"] + rate.to(nxt["reward"].dtype)
            nxt["reward_terms"]["action_rate"] = rate.to(torch.float32)
            self._last_foot, self._fresh = foot, torch.zeros_like(self._fresh)
        if self.fall_penalty > 0:
            fell = nxt["terminated"] & (nxt["torso_pos"][:, :1] <= self.inner.config.max_forward_m)
            cost = -self.fall_penalty * fell.to(torch.float32)
            nxt["reward"] = nxt["reward"] + cost.to(nxt["reward"].dtype)
            nxt["reward_terms"]["fall"] = cost
        unstable = nxt["unstable"].reshape(-1)
        if unstable.any():  # the inner env already restarted these envs
            self._state = self.layer.reset_where(self._state, unstable, nxt)
            self._fresh = self._fresh | unstable
        self._obs = nxt
        x, self._state = self.layer.observe(nxt, self._state)
        return self._out(nxt, x, PASSED_KEYS)

    # ---- checkpoints --------------------------------------------------------------------------
    def snapshot(self) -> dict:
        """Everything that a resumed run needs to continue these episodes exactly: the inner
        env's state (``ExoBipedEnv.snapshot``), the last observation and the layer's state."""
        return {**self.inner.snapshot(), "obs": self._obs.clone(),
                "layer": {k: v.clone() for k, v in state_fields(self._state).items()},
                "last_foot": self._last_foot.clone(), "fresh": self._fresh.clone()}

    def restore(self, snap: dict) -> None:
        self.inner.restore(snap)
        self._obs = snap["obs"].clone()
        self._state = state_from_fields(snap["layer"])
        if "last_foot" in snap:  # snapshots of older runs carry no rate state
            self._last_foot, self._fresh = snap["last_foot"].clone(), snap["fresh"].clone()

    def close(self, *, raise_if_closed: bool = True) -> None:
        self.inner.close()
        super().close(raise_if_closed=raise_if_closed)
