"""Collection in K worker processes: TorchRL's ``MultiSyncCollector`` on this machine
(``--workers K``), or its ``RayCollector`` on a Ray cluster (``--ray ADDRESS|local``, K remote
collectors; ``pip install -e ".[distributed]"``).

    research train --method global --workers 4 --iterations 300 --seed 0 --run-dir runs/g0
    research train --method global --workers 8 --ray 10.0.0.5:6379 --iterations 300 --run-dir runs/g0

Each worker owns a ``ResidualEnv`` of ``num_envs / K`` envs (its share of the training
statures, in order) on one thread, and runs the policy, the normaliser in front of the actor,
for ``steps_per_env`` steps; the trainer receives their batches concatenated along the env
dimension, [N, T], as the in-process loop collects them, and updates the networks while the
workers wait (``MultiSyncCollector`` sends its workers "continue" only when the next batch is
asked for: the data stay on-policy).

What differs from the in-process loop (``--workers 1``, ``train.Trainer.collect``):

- **The normaliser is frozen for a batch.** Every worker normalises with the statistics the
  trainer sent, and the batch's observations are folded into them after the batch (not tick by
  tick). The stored ``obs_norm`` and log-probabilities are what the loss sees, so the
  probability ratio is 1 before the first step, as in the loop. A new run's first batch is
  normalised by the empty statistics (mean 0, variance 1); a new actor's mean is zero
  whatever its input, so only the critic's first update sees raw inputs.
- **Its random streams.** Worker k seeds its env and torch with ``worker_seed(seed, k, start)``;
  worker 0 of a new run uses the run's seed, but its envs are fewer, so no trajectory equals
  the loop's.
- **A resume restarts the episodes.** The workers' env states stay in the workers; a resumed
  run starts fresh episodes (their random start ages decorrelate them again) with seeds from
  the iteration it resumes at, and keeps everything else (networks, normaliser, optimiser,
  random states of the update).
- **No push-curriculum columns** in progress.csv: each worker's curriculum is its own.

On a machine with few cores this pays nothing: on 2 cores, 2 workers of one thread stepped the
256 envs no faster than one process on two threads (the update runs while the workers wait).
The lever is a machine with many cores, where K workers step K slices at once.
"""

from __future__ import annotations

from functools import partial

import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictModule, TensorDictSequential

from research.algos.config import TrainConfig


def worker_seed(seed: int, worker: int, start_iteration: int = 0) -> int:
    """Worker ``worker``'s env and torch seed for a collector started at ``start_iteration``
    (a new run: 0, and worker 0 gets ``seed`` itself)."""
    return seed + 100_003 * worker + 1_000_003 * start_iteration


def worker_env(cfg: TrainConfig, worker: int, workers: int, seed: int):
    """Worker ``worker``'s share of the training env (built in the worker process)."""
    from dataclasses import replace

    from research.algos.run import exo_env_config, make_env

    torch.set_num_threads(1)
    torch.manual_seed(seed)  # the policy's exploration noise in this worker
    full = exo_env_config(cfg)
    n = full.num_envs // workers
    return make_env(cfg, seed, replace(full, num_envs=n, heights_m=full.heights_m[worker * n:(worker + 1) * n],
                                       threads=1))


class _ZeroAction(torch.nn.Module):
    """The core-only baseline's action: the samples drawn, then replaced by zeros."""

    def forward(self, action: torch.Tensor) -> torch.Tensor:
        return torch.zeros_like(action)


def rollout_policy(norm, actor, core_only: bool = False) -> TensorDictSequential:
    """What a worker runs: ``observation`` -> ``obs_norm`` (the trainer's normaliser) -> the
    actor's sample, ``action_log_prob``, ``loc``, ``scale``."""
    modules = [TensorDictModule(norm, in_keys=["observation"], out_keys=["obs_norm"]), actor]
    if core_only:
        modules.append(TensorDictModule(_ZeroAction(), in_keys=["action"], out_keys=["action"]))
    return TensorDictSequential(*modules)


def check_ray() -> None:
    """A ``RunError`` unless Ray can be imported (before a run writes anything)."""
    import importlib.util

    if importlib.util.find_spec("ray") is None:
        from research.algos.run import RunError

        raise RunError('--ray needs Ray, an optional extra: pip install -e ".[distributed]"')


RAY_WEIGHT_SYNC_TIMEOUT_S = 900.0
"""How long the Gloo group that carries the weights to Ray's workers waits for all of them
(TorchRL's own: 60 s, which a loaded machine's workers, each importing torch, TorchRL and
MuJoCo and building its env, overran in 2 of 4 test runs; results.md, throughput)."""


def longer_weight_sync_timeout() -> None:
    """Set TorchRL's Ray weight-sync timeout (a module constant, read at each rendezvous) to
    ``RAY_WEIGHT_SYNC_TIMEOUT_S``; run in the driver and, as Ray's worker setup hook, in every
    worker, since both ends of the rendezvous wait with it. Hand-written: TorchRL 0.15 takes no
    timeout argument for it."""
    from datetime import timedelta

    import torchrl.weight_update._ray as ray_sync

    ray_sync._DIST_TIMEOUT = timedelta(seconds=RAY_WEIGHT_SYNC_TIMEOUT_S)


def ray_collector(cfg: TrainConfig, fns, policy, frames: int):
    """TorchRL's ``RayCollector`` of ``len(fns)`` remote collectors, one CPU each, in sync mode
    (one batch from each per call, the workers idle in between: on-policy); ``cfg.ray`` is
    ``local`` (a Ray instance started here, as many CPUs as workers) or a cluster's address.
    The weights go by TorchRL's default for Ray (a Gloo group set up at the first update),
    with its rendezvous timeout raised (``longer_weight_sync_timeout``)."""
    check_ray()
    from torchrl.collectors.distributed import RayCollector

    longer_weight_sync_timeout()
    hook = {"worker_process_setup_hook": f"{__name__}.longer_weight_sync_timeout"}
    init = {"num_cpus": len(fns), "include_dashboard": False, "log_to_driver": False} if cfg.ray == "local" \
        else {"address": cfg.ray, "log_to_driver": False}
    init["runtime_env"] = hook
    return RayCollector(fns, policy, frames_per_batch=frames, total_frames=2**62, sync=True, num_collectors=len(fns),
                        ray_init_config=init, remote_configs={"num_cpus": 1, "memory": 2 * 1024**3})


class WorkerCollection:
    """K worker processes collecting one iteration's batch each time ``collect`` is called.

    Args:
        cfg: the run's TrainConfig (``workers`` >= 2; ``num_envs`` a multiple of it).
        norm: the trainer's ``ObsNorm`` (frozen during a batch, updated after it here).
        actor: the trainer's actor.
        start_iteration: the run's iteration when the workers start (seeds, ``worker_seed``).
    """

    def __init__(self, cfg: TrainConfig, norm, actor, start_iteration: int = 0):
        from torchrl.collectors import MultiSyncCollector
        from torchrl.weight_update import SharedMemWeightSyncScheme

        k, n, t = cfg.workers, cfg.ppo.num_envs, cfg.ppo.steps_per_env
        self.norm, self.steps, self.collected = norm, t, 0
        fns = [partial(worker_env, cfg, w, k, worker_seed(cfg.seed, w, start_iteration)) for w in range(k)]
        policy = rollout_policy(norm, actor, cfg.core_only)
        if cfg.ray:
            self.collector = ray_collector(cfg, fns, policy, n * t)
        else:
            self.collector = MultiSyncCollector(fns, policy, frames_per_batch=n * t, total_frames=-1, cat_results=0,
                                                num_sub_threads=1,
                                                num_threads=cfg.threads,  # the update runs while the workers wait
                                                # a private copy in each worker, refreshed by update_policy_weights_()
                                                weight_sync_schemes={"policy": SharedMemWeightSyncScheme(atomic=True)})
        self._batches = iter(self.collector)

    def collect(self) -> TensorDict:
        """One batch [N, T] with the current networks: ``obs_norm`` of the next states with the
        statistics the workers used, then the batch's observations folded into the normaliser."""
        if self.collected:  # the workers start with the networks as they are now
            self.collector.update_policy_weights_()  # the actor's last update and the normaliser's statistics
        self.collected += 1
        batch = next(self._batches).reshape(-1, self.steps)  # Ray stacks its collectors' [n, T]: [K, n, T]
        with torch.no_grad():
            batch["next", "obs_norm"] = self.norm(batch["next", "observation"])
            self.norm.update(batch["observation"])
        return batch.exclude("collector")

    def close(self) -> None:
        self.collector.shutdown()
