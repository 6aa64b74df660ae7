"""A trained residual policy as a controller: ``action, state, raw = policy(obs, state)``.

The same call as ``CoreController``'s, on the exo env's observations, so that every trial
loop and protocol runs core and learned controllers alike. The policy acts
deterministically (the Gaussian's mean) through the frozen observation normaliser saved
with it; the core under it and the residual bounds come from the checkpoint's config.
"""

from __future__ import annotations

from pathlib import Path

import torch
from tensordict import TensorDict

from research.algos.networks import ObsNorm, make_actor
from research.algos.residual import POLICY_INPUT_SIZE, LayerState, ResidualLayer
from research.algos.config import TrainConfig
from research.control.core import PARAMS_DIR, CoreParams, load_params

CHECKPOINT_DIR = Path(__file__).with_name("checkpoints")
DEFAULT_CHECKPOINTS = {"global": CHECKPOINT_DIR / "global_sym_explore.pt", "local": CHECKPOINT_DIR / "local.pt"}
"""The committed policy of each learned controller. ``global_sym_explore.pt``: the symmetric
chain of ``research/algos/experiments.py`` (``--symmetric`` at every stage, training seed 0 of
the last stage's three; retrained on the speed-regulated core on 2026-12-25, through the swing
foot's forward residual alone in 30 s episodes, half the envs holding one command per episode):
``global_sym_statures.pt`` (``paper`` preset, 1.4-2.2 m, 350 iterations), fine-tuned 150
iterations on the steered core (0.25 rad/s, ``global_sym_steered.pt``), then 300 iterations with
random 0.1 s pushes (0.5 per s, 100-400 N, any direction; ``global_sym_pushes.pt``), then 150
more with the actor's std reset to 0.3 (``--restart-std``; its other training seeds
``global_sym_explore_seed1.pt`` and ``_seed2.pt``). The default before the retrain, trained on
the core before the speed regulation and run on it: ``global_sym_explore_before_speed_regulation.pt``.
Recipes: ``paper_figures/reproduce.py --retrain``."""


class CheckpointError(Exception):
    """A missing or unreadable policy checkpoint."""


def load_policy_file(path: str | Path) -> dict:
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"no policy checkpoint at {path}")
    try:
        data = torch.load(path, weights_only=True, map_location="cpu")  # tensors, dicts and numbers only
    except Exception as e:  # a truncated or foreign file, or one that would run code when unpickled
        raise CheckpointError(f"cannot read the policy checkpoint {path}: {e}") from None
    if not isinstance(data, dict) or not ({"actor", "norm", "config"} <= set(data) or LOCAL_KEYS <= set(data)):
        raise CheckpointError(f"{path} is not a policy checkpoint (needs actor, norm and config)")
    return data


LOCAL_KEYS = {"step_actor", "step_norm", "stance_actor", "stance_norm", "config"}
LEGACY_CORE_PARAMS = PARAMS_DIR / "core_1.8m_before_speed_regulation.json"
"""The committed core parameters until 2026-12-21 (the speed regulation off): the core of the
policy files that do not carry their own (``core_params``), which were trained on it."""


def core_params(data: dict, controller: str):
    """The core parameters a policy file's policy trained on: its ``core_params``, or for a file
    from before they were stored, ``LEGACY_CORE_PARAMS``."""
    if "core_params" in data:
        return CoreParams.from_dict(dict(data["core_params"]))
    return load_params(controller, LEGACY_CORE_PARAMS)


def load_policy(heights_m, checkpoint: str | Path | None = None, method: str = "global"):
    """The learned controller in ``checkpoint`` (default: the committed one of ``method``); a
    file of the other method is a CheckpointError."""
    path = Path(checkpoint) if checkpoint else DEFAULT_CHECKPOINTS[method]
    kind = "local" if LOCAL_KEYS <= set(load_policy_file(path)) else "global"
    if kind != method:
        raise CheckpointError(f"{path} holds a {kind} policy, not a {method} one")
    return LocalPolicy(heights_m, path) if kind == "local" else GlobalPolicy(heights_m, path)


class GlobalPolicy:
    """The global residual policy on the core controller, for B envs.

    Args:
        heights_m: (B,) statures.
        checkpoint: a ``policy.pt`` of a training run (default: the committed one).
    """

    def __init__(self, heights_m, checkpoint: str | Path | None = None):
        self.checkpoint = Path(checkpoint) if checkpoint else DEFAULT_CHECKPOINTS["global"]
        data = load_policy_file(self.checkpoint)
        cfg = TrainConfig.from_dict(data["config"])
        self.config, self.iteration = cfg, data.get("iteration")
        self.layer = ResidualLayer(heights_m, cfg.controller, cfg.bounds, steer=cfg.steer, symmetric=cfg.symmetric,
                                   params=core_params(data, cfg.controller))
        self.batch = self.layer.batch
        self.norm = ObsNorm(POLICY_INPUT_SIZE)
        self.norm.load_state_dict(data["norm"])
        actor = make_actor(POLICY_INPUT_SIZE, cfg.bounds.action_size, cfg.ppo.hidden, cfg.ppo.activation, cfg.ppo.init_std)
        actor.load_state_dict(data["actor"])
        self.mean = actor.module[0]  # obs_norm -> loc, scale
        self.mean.eval()
        self.last_action: torch.Tensor | None = None
        """(B, action size) the deterministic action of the last call, in [-1, 1] of each bound
        before the layer clips it (for diagnostics)."""

    @property
    def steers(self) -> bool:
        """Whether the core under the policy is steered towards the target (its training's setting)."""
        return self.layer.steer > 0

    def initial_state(self, obs: TensorDict) -> LayerState:
        return self.layer.initial_state(obs)

    def reset_where(self, state: LayerState, mask: torch.Tensor, obs: TensorDict) -> LayerState:
        return self.layer.reset_where(state, mask, obs)

    @torch.no_grad()
    def __call__(self, obs: TensorDict, state: LayerState):
        x, state = self.layer.observe(obs, state)
        loc = self.mean(TensorDict({"obs_norm": self.norm(x)}, batch_size=[self.batch]))["loc"]
        self.last_action = loc
        return self.layer.act(obs, state, loc)


class LocalPolicy:
    """The local method's two nets on the core controller, for B envs (``algos.local``).

    Args:
        heights_m: (B,) statures.
        checkpoint: a local run's ``policy.pt`` (default: the committed one).
    """

    steers = False

    def __init__(self, heights_m, checkpoint: str | Path | None = None):
        from research.algos.local import (STANCE_ACTION_SIZE, STANCE_INPUT_SIZE, STEP_ACTION_SIZE, STEP_INPUT_SIZE,
                                          LocalLayer)

        self.checkpoint = Path(checkpoint) if checkpoint else DEFAULT_CHECKPOINTS["local"]
        data = load_policy_file(self.checkpoint)
        cfg = TrainConfig.from_dict(data["config"])
        self.config, self.iteration = cfg, data.get("iteration")
        self.layer = LocalLayer(heights_m, cfg.controller, cfg.local_bounds, params=core_params(data, cfg.controller))
        self.batch = self.layer.batch
        self.nets = {}
        for name, size, act in (("step", STEP_INPUT_SIZE, STEP_ACTION_SIZE), ("stance", STANCE_INPUT_SIZE,
                                                                              STANCE_ACTION_SIZE)):
            norm = ObsNorm(size)
            norm.load_state_dict(data[f"{name}_norm"])
            actor = make_actor(size, act, cfg.ppo.hidden, cfg.ppo.activation, cfg.ppo.init_std)
            actor.load_state_dict(data[f"{name}_actor"])
            mean = actor.module[0]
            mean.eval()
            self.nets[name] = (norm, mean)

    def initial_state(self, obs: TensorDict):
        return self.layer.initial_state(obs)

    def reset_where(self, state, mask: torch.Tensor, obs: TensorDict):
        return self.layer.reset_where(state, mask, obs)

    def _mean(self, name: str, x: torch.Tensor) -> torch.Tensor:
        norm, mean = self.nets[name]
        return mean(TensorDict({"obs_norm": norm(x)}, batch_size=[self.batch]))["loc"]

    @torch.no_grad()
    def __call__(self, obs: TensorDict, state):
        xs, xt = self.layer.inputs(obs, state)
        return self.layer.act(obs, state, self._mean("step", xs), self._mean("stance", xt))
