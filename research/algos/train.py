"""Training runs: build env, build networks, build loss, loop (collect, GAE, update, log, save).

    research train --method global --height 1.8 --num-envs 256 --iterations 600 --seed 0 --run-dir runs/g0
    research train --gym Hopper-v5 --steps 1000000 --seed 0 --run-dir runs/hopper0

A run directory holds::

    config.json        the resolved TrainConfig (its EnvConfig and PPOConfig nested; seed)
    git.txt            the git SHA and diff of the working tree at the start
    progress.csv       one row per iteration (``CSV_COLUMNS``)
    eval.csv           the deterministic policy on fixed trials, every ``eval_every`` iterations
                       and before the first (``analysis.training``; with an evaluator)
    checkpoint.pt      everything to resume: networks, normaliser, optimiser, random states,
                       the env's full state and the collector's carry; written atomically
    policy.pt          actor + normaliser + config (small; what evaluation loads)
    policies/iter_K.pt policy.pt as it was at iteration K (every ``save_every`` iterations)
    wandb/             the offline wandb run (``--wandb offline``; never the network)

Collection is a plain batched rollout loop over the one batched env (``step_and_maybe_reset``):
no per-env Python. ``--workers K`` collects in K processes instead (``algos.collect``:
TorchRL's ``MultiSyncCollector``; what it changes is listed there).

TorchRL's parts used: the env (``EnvBase``, specs that ``check_env_specs`` accepts), the actor
and critic modules, ``ClipPPOLoss``, ``GAE``, ``group_optimizers``, and the collectors for
``--workers`` / ``--ray``. Hand-written, each for one reason:

- the in-process rollout loop: it folds each tick into the normaliser before the actor reads
  it, and it measured as fast as ``Collector`` on the same env and policy (4547 against 4468
  steps/s; results.md, training throughput);
- ``networks.ObsNorm``: exact running (Welford) statistics, which ``VecNormV2``'s moving
  average is not; the committed policies' normalisers are Welford sums;
- the minibatches (``ppo.update``): one permutation per pass, sliced, as
  ``SamplerWithoutReplacement`` would draw them, without a gather per minibatch;
- ``run.RunLog``: falls, numerical restarts, speed and target errors and every reward term per
  iteration, which ``RewardSum`` and ``StepCounter`` do not give;
- progress.csv and the wandb run (``run.py``): one CSV row per iteration (``CSVLogger`` writes
  a file per scalar) and an offline run that leaves the process's environment alone
  (``WandbLogger`` sets ``WANDB_MODE`` for the process);
- no padding masks: every batch is [N, T], unpadded;
- the local method's loop (``local_train``): a semi-MDP whose foot-placement decisions span a
  varying number of ticks, assembled per env into [N, K] between lift-offs, which a
  collector's fixed [N, T] ticks do not give; it steps the bare ``ExoBipedEnv`` in process
  (``--workers`` refuses the method).

Transitions whose env blew up numerically (``unstable``) are left out of the loss; they are
truncations, so GAE does not carry values across them either.
"""

from __future__ import annotations

import json
import math
import pickle
import time
from dataclasses import asdict, replace
from pathlib import Path

import numpy as np
import torch
from tensordict import TensorDict

from research.algos import ppo
from research.algos.config import (ACTION_SPACES, METHODS, TrainConfig, resolve,  # noqa: F401  (imported from here too)
                                   validate)
from research.algos.networks import ObsNorm, make_actor, make_critic
from research.algos.residual import POLICY_INPUT_SIZE
from research.algos.run import (CSV_COLUMNS, EPISODE_WINDOW, RunBase, RunError, RunLog,  # noqa: F401
                                _append_csv, _atomic_save, _git_info, _wandb_run, exo_env_config, iteration_row,
                                make_env, make_exo_env, peak_rss_mb, read_progress)
from research.control.core import load_params

def grow_actions(source: dict, target: dict, init_std: float) -> dict:
    """An actor's state dict for ``target``'s action size from ``source``'s, which may have
    fewer actions: the paper's six into the extended eight (its first six are the paper's). The
    added outputs start as a new actor's do (zero mean, std ``init_std``), so that the grown
    actor acts as the source does on the shared outputs (up to float rounding) and adds nothing
    at first."""
    grown = dict(source)
    for key, value in target.items():
        old = source.get(key)
        if old is None or old.shape == value.shape:
            continue
        if old.dim() != value.dim() or old.shape[0] >= value.shape[0] or old.shape[1:] != value.shape[1:]:
            return source  # not a growth of the output: load_state_dict reports the mismatch
        fill = torch.full_like(value[old.shape[0]:], math.log(init_std)) if key.endswith("scale") \
            else torch.zeros_like(value[old.shape[0]:])
        grown[key] = torch.cat([old, fill])
    return grown


def _sizes(cfg: TrainConfig, env) -> tuple[int, int]:
    if cfg.gym:
        return env.observation_spec["observation"].shape[-1], env.action_spec.shape[-1]
    return POLICY_INPUT_SIZE, cfg.bounds.action_size


# ---- the run ------------------------------------------------------------------------------------
class Trainer(RunBase):
    """Everything a run holds; ``run(until)`` trains to ``until`` iterations."""

    def __init__(self, cfg: TrainConfig, run_dir: Path, wandb_mode: str = "disabled", progress: bool = True,
                 fresh: bool = True):
        self.cfg, self.run_dir, self.progress = cfg, Path(run_dir), progress
        torch.manual_seed(cfg.seed)
        np.random.seed(cfg.seed)
        torch.set_num_threads(cfg.threads)
        # K worker processes own the envs (``algos.collect``, started at the first collection,
        # after a resume has set the iteration); else the one env lives here.
        self.env = make_env(cfg, cfg.seed) if cfg.workers == 1 and not cfg.ray else None
        self.workers = None
        obs_size, act_size = _sizes(cfg, self.env)
        p = cfg.ppo
        self.norm = ObsNorm(obs_size)
        self.actor = make_actor(obs_size, act_size, p.hidden, p.activation, p.init_std)
        self.critic = make_critic(obs_size, p.hidden, p.activation)
        self.loss, self.gae = ppo.make_loss(self.actor, self.critic, p)
        if cfg.init_from and fresh:  # a resumed run loads its own checkpoint instead
            self._init_from(cfg.init_from)
        self.optimizer = ppo.make_optimizer(self.actor, self.critic, p)
        self.sampler = torch.Generator().manual_seed(cfg.seed + 1)
        self.iteration, self.env_steps, self.wall_s = 0, 0, 0.0
        self.td = self.env.reset() if self.env is not None else None
        self.log = RunLog(self.env.batch_size if self.env is not None else (cfg.ppo.num_envs,))
        self.wandb = _wandb_run(cfg, self.run_dir, wandb_mode)

    def _init_from(self, path: str) -> None:
        path = Path(path)
        if not path.is_file():
            raise RunError(f"--init-from: no checkpoint at {path}")
        try:
            try:  # a policy.pt loads safely; a run's checkpoint.pt holds numpy random states too
                data = torch.load(path, weights_only=True, map_location="cpu")
            except pickle.UnpicklingError:
                data = torch.load(path, weights_only=False, map_location="cpu")
            self.actor.load_state_dict(grow_actions(data["actor"], self.actor.state_dict(), self.cfg.ppo.init_std))
            if self.cfg.restart_std is not None:
                with torch.no_grad():
                    for name, value in self.actor.named_parameters():
                        if name.endswith("state_independent_scale"):
                            value.fill_(math.log(self.cfg.restart_std))
            self.norm.load_state_dict(data["norm"])
            if "critic" in data:
                self.critic.load_state_dict(data["critic"])
        except Exception as e:  # a foreign file, or networks of another shape
            raise RunError(f"--init-from: cannot load {path}: {e}") from None

    # ---- checkpoints ----------------------------------------------------------------------------
    def state(self) -> dict:
        return {
            "iteration": self.iteration, "env_steps": self.env_steps, "wall_s": self.wall_s,
            "actor": self.actor.state_dict(), "critic": self.critic.state_dict(), "norm": self.norm.state_dict(),
            "optimizer": self.optimizer.state_dict(), "torch_rng": torch.get_rng_state(),
            "sampler_rng": self.sampler.get_state(), "td": None if self.td is None else self.td.clone(),
            **self.log.state(), "env": self.env.snapshot() if hasattr(self.env, "snapshot") else None,
        }

    def load(self, st: dict) -> None:
        self.iteration, self.env_steps, self.wall_s = st["iteration"], st["env_steps"], st["wall_s"]
        self.actor.load_state_dict(st["actor"])
        self.critic.load_state_dict(st["critic"])
        self.norm.load_state_dict(st["norm"])
        self.optimizer.load_state_dict(st["optimizer"])
        torch.set_rng_state(st["torch_rng"])
        self.sampler.set_state(st["sampler_rng"])
        self.log.load(st, episodes_in_flight=st["env"] is not None)
        if st["env"] is not None:
            self.env.restore(st["env"])
            self.td = st["td"]
        elif self.env is not None:  # a gymnasium task's state is not saved: its episodes restart
            self.td = self.env.reset()

    def policy(self) -> dict:
        return policy_state(self)

    def save(self) -> None:
        _atomic_save(self.state(), self.run_dir / "checkpoint.pt")
        policy = self.policy()
        _atomic_save(policy, self.run_dir / "policy.pt")
        if self.iteration % self.cfg.save_every == 0:
            (self.run_dir / "policies").mkdir(exist_ok=True)
            _atomic_save(policy, self.run_dir / "policies" / f"iter_{self.iteration:04d}.pt")

    # ---- one iteration --------------------------------------------------------------------------
    def collect(self) -> TensorDict:
        """steps_per_env batched env steps with the current policy; the stacked batch [..., T]
        (the ticks' statistics in ``self.log``)."""
        self.log.start()
        if self.env is None:  # --workers / --ray
            return self._collect_in_workers()
        frames = []
        td = self.td
        with torch.no_grad():
            for _ in range(self.cfg.ppo.steps_per_env):
                self.norm.update(td["observation"])
                td["obs_norm"] = self.norm(td["observation"])
                self.actor(td)
                if self.cfg.core_only:  # the baseline: the core alone, the samples drawn all the same
                    td["action"] = torch.zeros_like(td["action"])
                step, td = self.env.step_and_maybe_reset(td)
                nxt = step["next"]
                nxt["obs_norm"] = self.norm(nxt["observation"])
                frames.append(step)
                self.log.observe(nxt)
        self.td = td
        return torch.stack(frames, dim=-1)

    def _collect_in_workers(self) -> TensorDict:
        from research.algos.collect import WorkerCollection

        if self.workers is None:
            self.workers = WorkerCollection(self.cfg, self.norm, self.actor, self.iteration)
        batch = self.workers.collect()
        for t in range(batch.shape[-1]):  # the ticks' statistics, as the loop logs them
            self.log.observe(batch[..., t]["next"])
        return batch

    def close(self) -> None:
        if self.workers is not None:
            self.workers.close()
        super().close()

    def iterate(self) -> dict:
        t0 = time.perf_counter()
        batch = self.collect()
        t1 = time.perf_counter()
        batch = ppo.advantages(self.gae, batch)
        critic_only = self.iteration < self.cfg.critic_warmup_iterations
        losses = {} if self.cfg.core_only else ppo.update(self.loss, self.optimizer, ppo.trainable(batch),
                                                           self.cfg.ppo, self.sampler, critic_only=critic_only)
        t2 = time.perf_counter()
        self.iteration += 1
        self.env_steps += batch.numel()
        self.wall_s += t2 - t0
        extra = {"critic_only": int(critic_only)} if self.cfg.critic_warmup_iterations else {}
        return iteration_row(self, losses, t1 - t0, t2 - t1, **extra, **self._curriculum_columns())

    def _curriculum_columns(self) -> dict:
        """The push curriculum's weakest and mean force level (N), where there is one."""
        curriculum = getattr(getattr(self.env, "inner", None), "push_curriculum", None)  # not with workers
        if curriculum is None:
            return {}
        return {"push_level_min_n": float(curriculum.level.min()), "push_level_mean_n": float(curriculum.level.mean())}



def trainer_class(cfg: TrainConfig):
    """``Trainer``, or the local method's ``LocalTrainer`` (two nets, alternating)."""
    if cfg.method == "local":
        from research.algos.local_train import LocalTrainer

        return LocalTrainer
    return Trainer


def policy_state(trainer: Trainer) -> dict:
    """What evaluation needs: the actor, the frozen normaliser, the config and the core's
    parameters it trained on (``policy.core_params``)."""
    cfg = trainer.cfg
    layer = getattr(trainer.env, "layer", None)
    # workers (no layer here): the run's core file, as they load it
    params = layer.params if layer is not None else None if cfg.gym else load_params(cfg.controller, cfg.core_params)
    return {"actor": trainer.actor.state_dict(), "norm": trainer.norm.state_dict(), "config": cfg.to_dict(),
            "iteration": trainer.iteration, "env_steps": trainer.env_steps,
            **({"core_params": asdict(params)} if params is not None else {})}


# ---- entry points -------------------------------------------------------------------------------
def train(cfg: TrainConfig, run_dir: str | Path, wandb_mode: str = "disabled", progress: bool = True,
          evaluator=None) -> dict:
    """A new run in ``run_dir`` (empty or absent) for ``cfg.iterations`` iterations;
    ``evaluator`` (``analysis.training.evaluate_policy_file``): the eval.csv measurements of a
    policy file."""
    validate(cfg)
    run_dir = Path(run_dir)
    if (run_dir / "config.json").exists() or (run_dir / "checkpoint.pt").exists():
        raise RunError(f"{run_dir} already holds a run; use --resume {run_dir} to continue it")
    if wandb_mode not in ("offline", "disabled"):
        raise RunError(f"wandb mode must be offline or disabled, got {wandb_mode!r}")
    if cfg.ray:
        from research.algos.collect import check_ray

        check_ray()
    trainer = trainer_class(cfg)(cfg, run_dir, wandb_mode="disabled", progress=progress)  # builds first
    run_dir.mkdir(parents=True, exist_ok=True)
    (run_dir / "config.json").write_text(json.dumps(cfg.to_dict(), indent=2))
    (run_dir / "git.txt").write_text(_git_info())
    trainer.wandb = _wandb_run(cfg, run_dir, wandb_mode)
    trainer.evaluator = evaluator
    try:
        return trainer.run(cfg.iterations)
    finally:
        trainer.close()


def resume(run_dir: str | Path, iterations: int | None = None, wandb_mode: str = "disabled",
           progress: bool = True, evaluator=None) -> dict:
    """Continue the run in ``run_dir`` to ``iterations`` (default: its configured number)."""
    run_dir = Path(run_dir)
    ckpt, conf = run_dir / "checkpoint.pt", run_dir / "config.json"
    if not conf.exists() or not ckpt.exists():
        raise RunError(f"no run to resume in {run_dir} (config.json and checkpoint.pt are needed)")
    cfg = TrainConfig.from_dict(json.loads(conf.read_text()))
    until = iterations or cfg.iterations
    trainer = trainer_class(cfg)(replace(cfg, iterations=until), run_dir, wandb_mode=wandb_mode, progress=progress,
                                 fresh=False)
    trainer.load(torch.load(ckpt, weights_only=False))  # the run's own file: numpy random states, the env's state
    trainer.evaluator = evaluator
    try:
        return trainer.run(until)
    finally:
        trainer.close()


