"""PPO with TorchRL: the settings (named presets), the loss, GAE, two optimisers, one update.

Table 2 of the paper, and how this codebase reads it (preset ``paper``):

=====================  ======================  =============================================
Table 2                here                    reading
=====================  ======================  =============================================
clipped surrogate 0.2  ``ClipPPOLoss`` 0.2     as printed
discount 0.995         GAE gamma 0.995         as printed
GAE lambda 0.95        GAE lambda 0.95         as printed
actor lr 1e-5          Adam 1e-5 (actor)       two optimisers, one per network, grouped;
critic lr 1e-4         Adam 1e-4 (critic)      nothing rewrites one rate into both
minibatch 512          512                     as printed
100 minibatches        100 per iteration       as printed
3 x 400 Leaky-ReLU     actor and critic        as printed (``torchrl.modules.MLP``)
max episode 32,000     EnvConfig 32,000        truncation, bootstrapped
(collected / iter)     256 envs x 20 steps     not in the paper. Its global method reached a
                                               stable gait at ~100 iterations / 500k steps:
                                               ~5,000 steps per iteration. 5,120 here, so the
                                               100 minibatches of 512 are 10 epochs.
(epochs)               10                      follows from the two lines above
(value loss)           L1                      the paper's critic loss (TorchRL's default
                                               is smooth L1); no value clipping
(entropy bonus)        0                       not in the paper
(advantages)           normalised per minibatch
(gradient clipping)    1.0 per network         not in the paper; a common safeguard
(initial std)          0.1 (action units)      small, so iteration 0 walks as the core does
(precision)            float32                 ``bf16_update``: the update's matrix products
                                               in bfloat16 autocast, on by default where the
                                               CPU has bfloat16 hardware (``config.resolve``)
=====================  ======================  =============================================

Preset ``paper_fast_actor``: ``paper`` with the actor's learning rate raised to the critic's,
1e-4 (an ablation of Table 2's one setting that most limits how far a policy moves in a
few million steps).

Preset ``gym_mujoco``: the standard PPO settings for gymnasium MuJoCo tasks (Schulman et al.
2017; CleanRL's ``ppo_continuous_action``): 1 env x 2048 steps, 10 epochs of 32 minibatches
of 64, Adam 3e-4 for both networks, gamma 0.99, lambda 0.95, clip 0.2, 2 x 64 tanh, MSE value
loss x 0.5, gradient clipping 0.5, initial std 1, no learning-rate annealing.
"""

from __future__ import annotations

import sys

import torch
from tensordict import TensorDictBase
from torchrl.objectives import ClipPPOLoss, group_optimizers
from torchrl.objectives.value import GAE

from research.algos.config import (PRESETS, PPOConfig, bf16_matmul_supported,  # noqa: F401  (the presets live with
                                   preset)  # the config)


def make_loss(actor, critic, cfg: PPOConfig) -> tuple[ClipPPOLoss, GAE]:
    """The clipped-surrogate loss and GAE (value targets recomputed under no_grad); with
    ``bf16_update`` on a CPU without bfloat16 hardware a one-line warning on stderr."""
    if cfg.bf16_update and not bf16_matmul_supported():
        print("warning: --bf16-update on a CPU without bfloat16 matrix instructions (AVX512-BF16 or AMX): "
              "the update runs many times slower than in float32", file=sys.stderr)
    loss = ClipPPOLoss(actor, critic, clip_epsilon=cfg.clip_epsilon, entropy_coeff=cfg.entropy_coeff,
                       critic_coeff=cfg.critic_coeff, loss_critic_type=cfg.critic_loss, normalize_advantage=True,
                       clip_value=False)
    gae = GAE(gamma=cfg.gamma, lmbda=cfg.lmbda, value_network=critic, average_gae=False)
    return loss, gae


def make_optimizer(actor, critic, cfg: PPOConfig) -> torch.optim.Optimizer:
    """One Adam per network, grouped: each param group keeps its own learning rate. The fused
    kernel (the same update rule; 0.55 against 1.45 ms a step for a 3 x 400 network here)."""
    return group_optimizers(torch.optim.Adam(actor.parameters(), lr=cfg.actor_lr, fused=True),
                            torch.optim.Adam(critic.parameters(), lr=cfg.critic_lr, fused=True))


@torch.no_grad()
def advantages(gae: GAE, batch: TensorDictBase) -> TensorDictBase:
    """GAE over a [..., T] batch: ``advantage`` and ``value_target``. Termination does not
    bootstrap; truncation (done, not terminated) bootstraps V(next) and cuts the trace. The
    step before a numerically unstable one is made a truncation first (``cut_before_unstable``)."""
    return gae(cut_before_unstable(batch))


def cut_before_unstable(batch: TensorDictBase) -> TensorDictBase:
    """Mark the transition before each unstable one (``next.unstable`` at t) truncated (done,
    bootstrapped from its own next state): the unstable transition's next state is the env's
    fresh restart, and without the cut the step before would take gamma lambda A_t, an
    advantage that holds the restart's value. In place; a batch without the key as it is."""
    key = ("next", "unstable")
    if key not in batch.keys(include_nested=True):
        return batch
    unstable = batch[key]  # [..., T, 1]
    time = batch.batch_dims - 1
    before = torch.zeros_like(unstable)
    before.narrow(time, 0, unstable.shape[time] - 1).copy_(unstable.narrow(time, 1, unstable.shape[time] - 1))
    before &= ~unstable
    batch["next", "done"] = batch["next", "done"] | before
    if ("next", "truncated") in batch.keys(include_nested=True):
        batch["next", "truncated"] = batch["next", "truncated"] | before
    return batch


@torch.no_grad()
def ratio_deviation(actor, data: TensorDictBase) -> float:
    """mean |r - 1| of the probability ratio r = pi(a | s) / pi_old(a | s) on ``data`` (flat),
    ``pi_old`` the stored ``action_log_prob``. Before an iteration's first gradient step the
    policy is the one that sampled, so this is 0 up to float rounding unless the stored inputs
    differ from the ones sampled with (progress.csv's ``ratio_dev_first_minibatch``)."""
    logp = actor.get_dist(data.clone(False)).log_prob(data["action"])  # a shallow copy takes loc, scale
    return float((logp - data["action_log_prob"]).exp().sub(1.0).abs().mean())


def trainable(batch: TensorDictBase) -> TensorDictBase:
    """The batch [..., T] flattened, without the transitions whose env blew up numerically
    (``next.unstable``; the paper drops such trajectories). Call after ``advantages``."""
    flat = batch.reshape(-1)
    if ("next", "unstable") in flat.keys(include_nested=True):
        flat = flat[~flat["next", "unstable"].reshape(-1)]
    return flat


def loss_inputs(loss_module: ClipPPOLoss) -> list:
    """The keys the loss reads from a batch whose advantages are computed (``advantages``):
    the networks' inputs, the action, its sampled log-probability, the advantage and the value
    target; the rest of the batch (the raw and next observations, the reward terms) is left
    out of the minibatches' gathers."""
    k = loss_module.tensor_keys
    keys = [*loss_module.actor_network.in_keys, *loss_module.critic_network.in_keys, k.action, k.sample_log_prob,
            k.advantage, k.value_target]
    return list(dict.fromkeys(keys))


def update(loss_module: ClipPPOLoss, optimizer, data: TensorDictBase, cfg: PPOConfig,
           generator: torch.Generator | None = None, critic_only: bool = False) -> dict[str, float]:
    """``minibatches_per_iteration`` gradient steps on minibatches of ``data`` (flat [F]),
    drawn without replacement and reshuffled once every sample was seen. Returns the means of
    the logged losses (the surrogate's too) and ``ratio_dev_first_minibatch``
    (``ratio_deviation`` on the first minibatch, before any step). ``critic_only``: the critic's loss alone is
    stepped; the actor gets no gradient and Adam leaves it, and its moments, untouched."""
    actor_params = list(loss_module.actor_network.parameters())
    critic_params = list(loss_module.critic_network.parameters())
    data = data.select(*loss_inputs(loss_module), strict=False)  # gathered 10 times an iteration
    n = data.shape[0]
    size = min(cfg.minibatch_size, n)
    # One gather per pass over the data, then contiguous slices of it (views): the same
    # minibatches as indexing ``data`` by each slice of the permutation, without 100 gathers.
    shuffled, cursor = data[torch.randperm(n, generator=generator)], 0
    logs: dict[str, list[float]] = {}
    first = ratio_deviation(loss_module.actor_network, shuffled[:size])
    for _ in range(cfg.minibatches_per_iteration):
        if cursor + size > n:
            shuffled, cursor = data[torch.randperm(n, generator=generator)], 0
        mb = shuffled[cursor:cursor + size]
        cursor += size
        with torch.autocast("cpu", dtype=torch.bfloat16, enabled=cfg.bf16_update):
            out = loss_module(mb)
        total = out["loss_critic"] if critic_only else out["loss_objective"] + out["loss_critic"]
        if "loss_entropy" in out.keys() and not critic_only:
            total = total + out["loss_entropy"]
        optimizer.zero_grad()
        total.backward()
        torch.nn.utils.clip_grad_norm_(actor_params, cfg.max_grad_norm)
        torch.nn.utils.clip_grad_norm_(critic_params, cfg.max_grad_norm)
        optimizer.step()
        for key in ("loss_objective", "loss_critic", "kl_approx", "clip_fraction", "entropy"):
            if key in out.keys():
                logs.setdefault(key, []).append(float(out[key].detach().mean()))
    return {**{k: sum(v) / len(v) for k, v in logs.items()}, "ratio_dev_first_minibatch": first}
