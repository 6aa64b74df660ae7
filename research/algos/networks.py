"""Actor, critic and the running observation normalisation of the PPO policies (Table 2).

Actor: ``obs_norm`` -> MLP -> ``loc``; a state-independent ``scale``; a Gaussian
(``IndependentNormal``) ``action`` with its ``action_log_prob``. The MLP's last layer starts
at exactly zero, so the mean action is 0 at iteration 0: a residual policy then walks as the
core does, up to the exploration noise ``init_std``. Critic: ``obs_norm`` -> MLP ->
``state_value``.

``ObsNorm`` keeps a running mean and variance of the observations (Welford over batches),
updated during collection only, frozen for evaluation, and saved with the checkpoint.
"""

from __future__ import annotations

import math

import torch
from tensordict.nn import AddStateIndependentNormalScale, InteractionType, TensorDictModule
from torch import nn
from torchrl.modules import MLP, IndependentNormal, ProbabilisticActor, ValueOperator

ACTIVATIONS = {"leaky_relu": nn.LeakyReLU, "tanh": nn.Tanh, "relu": nn.ReLU}
OBS_CLIP = 10.0
"""Normalised observations are clipped to +-this (standard deviations)."""


class ObsNorm(nn.Module):
    """Running mean / variance normaliser: ``(x - mean) / sqrt(var + eps)``, clipped.

    Args:
        size: observation size D.
        eps: added to the variance.
    """

    def __init__(self, size: int, eps: float = 1e-8):
        super().__init__()
        self.eps = eps
        self.register_buffer("mean", torch.zeros(size, dtype=torch.float64))
        self.register_buffer("var", torch.ones(size, dtype=torch.float64))
        self.register_buffer("count", torch.zeros((), dtype=torch.float64))

    @torch.no_grad()
    def update(self, x: torch.Tensor) -> None:
        """Fold a batch (..., D) into the running statistics (parallel Welford)."""
        x = x.reshape(-1, x.shape[-1]).to(torch.float64)
        n = x.shape[0]
        mean, var = x.mean(0), x.var(0, unbiased=False)
        total = self.count + n
        delta = mean - self.mean
        self.var.copy_((self.var * self.count + var * n + delta**2 * self.count * n / total) / total)
        self.mean.add_(delta * n / total)
        self.count.copy_(total)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        z = (x.to(torch.float64) - self.mean) / torch.sqrt(self.var + self.eps)
        return z.clamp(-OBS_CLIP, OBS_CLIP).to(x.dtype)


def _float32_output(module, args, out):
    """Forward hook: the MLP's output in float32, so that under the update's bfloat16 autocast
    (``ppo.PPOConfig.bf16_update``) only the matrix products run in bfloat16 and the
    distribution, log-probabilities and losses stay float32 (a no-op on a float32 output)."""
    return out.float()


def _mlp(in_size: int, out_size: int, hidden: tuple[int, ...], activation: str) -> MLP:
    if activation not in ACTIVATIONS:
        raise ValueError(f"unknown activation {activation!r}; choose one of {', '.join(ACTIVATIONS)}")
    mlp = MLP(in_features=in_size, out_features=out_size, num_cells=list(hidden),
              activation_class=ACTIVATIONS[activation])
    mlp.register_forward_hook(_float32_output)
    return mlp


def make_actor(obs_size: int, action_size: int, hidden=(400, 400, 400), activation="leaky_relu",
               init_std: float = 0.1) -> ProbabilisticActor:
    """Gaussian actor on ``obs_norm``; zero initial mean, state-independent std ``init_std``."""
    mlp = _mlp(obs_size, action_size, hidden, activation)
    last = [m for m in mlp.modules() if isinstance(m, nn.Linear)][-1]
    nn.init.zeros_(last.weight)
    nn.init.zeros_(last.bias)
    body = nn.Sequential(mlp, AddStateIndependentNormalScale(action_size, init_value=math.log(init_std)))
    module = TensorDictModule(body, in_keys=["obs_norm"], out_keys=["loc", "scale"])
    # Sampling is the default (TorchRL's is the mean): collection explores, and evaluation
    # reads ``loc`` itself (``policy.GlobalPolicy``).
    return ProbabilisticActor(module, in_keys=["loc", "scale"], distribution_class=IndependentNormal,
                              return_log_prob=True, default_interaction_type=InteractionType.RANDOM)


def make_critic(obs_size: int, hidden=(400, 400, 400), activation="leaky_relu") -> ValueOperator:
    return ValueOperator(_mlp(obs_size, 1, hidden, activation), in_keys=["obs_norm"])
