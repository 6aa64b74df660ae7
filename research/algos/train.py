"""Training runs: build env, build networks, build loss, loop (collect, GAE, update, log, save).

    research train --method global --height 1.8 --num-envs 256 --iterations 600 --seed 0 --run-dir runs/g0
    research train --env gym:Hopper-v5 --steps 1000000 --seed 0 --run-dir runs/hopper0

A run directory holds::

    config.json        the resolved TrainConfig (env, PPO preset and overrides, seed)
    git.txt            the git SHA and diff of the working tree at the start
    progress.csv       one row per iteration (``CSV_COLUMNS``)
    checkpoint.pt      everything to resume: networks, normaliser, optimiser, random states,
                       the env's full state and the collector's carry; written atomically
    policy.pt          actor + normaliser + config (small; what evaluation loads)
    policies/iter_K.pt policy.pt as it was at iteration K (every ``save_every`` iterations)
    wandb/             the offline wandb run (``--wandb offline``; never the network)

Collection is a plain batched rollout loop over the one batched env (``step_and_maybe_reset``):
no per-env Python. Transitions whose env blew up numerically (``unstable``) are left out of
the loss; they are truncations, so GAE does not carry values across them either.
"""

from __future__ import annotations

import csv
import json
import math
import os
import subprocess
import time
from collections import deque
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np
import torch
from tensordict import TensorDict
from tqdm import tqdm

from research.algos import ppo
from research.algos.local import LocalBounds
from research.algos.networks import ObsNorm, make_actor, make_critic
from research.algos.residual import POLICY_INPUT_SIZE, ResidualBounds
from research.analysis.walking import LAUNCH_SPEED_MPS  # training episodes launch as the trials do
from research.control.steering import MAX_TURN_RATE_RAD_S
from research.envs.body import NOMINAL_HEIGHT_M

METHODS = ("global", "local")
ACTION_SPACES = ("paper", "extended", "push-off", "sagittal")
"""The residual's action spaces (``ResidualBounds``: the paper's, and its named variants)."""
CSV_COLUMNS = ("iteration", "env_steps", "wall_s", "mean_step_reward", "mean_episode_reward", "mean_episode_length",
               "episodes", "falls", "unstable", "mean_speed_error_mps", "mean_target_error_m", "policy_loss",
               "value_loss", "approx_kl", "clip_fraction", "entropy", "collect_s", "update_s")
EPISODE_WINDOW = 100
"""Completed episodes averaged for ``mean_episode_reward`` and ``mean_episode_length``."""


class RunError(Exception):
    """A bad run request (unknown method, missing checkpoint, occupied run dir): exit 2."""


@dataclass(frozen=True)
class TrainConfig:
    """One training run."""

    method: str | None = "global"
    """Residual method (``global`` or ``local``), or None with ``env`` set."""
    env: str | None = None
    """``gym:NAME`` (e.g. ``gym:Hopper-v5``): a gymnasium task, without the residual layer."""
    heights_m: tuple[float, ...] = (NOMINAL_HEIGHT_M,)
    """Training statures; envs cycle through them (several: mixed statures)."""
    controller: str = "core-clipped"
    """The core under the residual."""
    reward: str = "eq28_tracking"
    """Reward preset of the exo env (``rewards.REWARD_PRESETS``)."""
    speed_range_mps: tuple[float, float] = (0.7, 1.3)
    """Target speeds, drawn at reset and with every new target."""
    max_episode_steps: int = 32_000
    """Table 2."""
    preset: str = "paper"
    """PPO preset (``ppo.PRESETS``)."""
    ppo: ppo.PPOConfig = field(default_factory=ppo.PPOConfig)
    """The resolved PPO settings (the preset with overrides)."""
    bounds: ResidualBounds = field(default_factory=ResidualBounds)
    seed: int = 0
    iterations: int = 100
    save_every: int = 25
    """Keep a copy of the policy every this many iterations (policies/iter_K.pt)."""
    compile: bool = False
    """Compile the core controller's tick (about a minute first; faster after)."""
    threads: int = 2
    """CPU threads of the physics and of torch (1 lets two runs share a 2-core machine
    without their thread pools contending)."""
    steer: float = 0.0
    """> 0: turn the core's walking heading towards the target at most this fast (rad/s;
    ``control.steering``), in training and in every evaluation of the policy; 0: no steering."""
    symmetric: bool = False
    """A left-right symmetric policy (``ResidualLayer``'s ``symmetric``): the input mirrored
    while the right leg stands, the action mirrored back."""
    random_pushes_per_s: float = 0.0
    """Random 0.1 s pushes in training, per env and second (``EnvConfig.random_pushes_per_s``)."""
    random_push_range_n: tuple[float, float] = (0.0, 0.0)
    """Their magnitudes (N)."""
    push_curriculum: bool = False
    """Draw them from a per-direction staircase within that range (``envs.push_curriculum``)."""
    random_push_sector: tuple[float, float] = (0.0, 0.0)
    """A direction sector (rad, Fig. 7's convention) that takes ``random_push_sector_share`` of
    the random pushes (``EnvConfig.random_push_sector``)."""
    random_push_sector_share: float = 0.0
    """That share (0: every push's direction uniform)."""
    random_push_mass_scaled: bool = False
    """Scale the random pushes by each stature's total mass over the 1.8 m biped's
    (``EnvConfig.random_push_mass_scaled``)."""
    init_from: str | None = None
    """Start from another run's networks: a ``checkpoint.pt`` (actor, critic, normaliser) or a
    ``policy.pt`` (actor and normaliser; the critic starts fresh). The optimiser, iteration
    count and env start fresh: a fine-tuning run (e.g. on another reward)."""
    restart_std: float | None = None
    """With ``init_from``: set the actor's state-independent std to this (action units) instead
    of keeping the source's, so that a fine-tune explores further from a trained policy (the
    committed policies end their training near their initial 0.1)."""
    critic_warmup_iterations: int = 0
    """With ``init_from``: the first this many iterations update the critic alone, the actor
    frozen, so that a fine-tune from a ``policy.pt`` (whose critic starts fresh) takes its
    first policy steps on fitted values, not on a zero critic's advantages. They count in
    ``iterations`` and collect as any other iteration."""

    schedule_block: int = 25
    """Local method: iterations per phase of the alternation (foot-placement net first)."""
    local_bounds: LocalBounds = field(default_factory=LocalBounds)
    """Local method: the two nets' residual bounds."""

    @property
    def task(self) -> str:
        return self.env if self.env else f"exo_{self.method}"

    def to_dict(self) -> dict:
        return asdict(self)

    @staticmethod
    def from_dict(d: dict) -> "TrainConfig":
        d = dict(d)
        d["ppo"] = ppo.PPOConfig(**{**d["ppo"], "hidden": tuple(d["ppo"]["hidden"])})
        b = d["bounds"]
        d["bounds"] = ResidualBounds(foot_m=tuple(b["foot_m"]), stance_qd_rad_s=tuple(b["stance_qd_rad_s"]),
                                     swing_s=b.get("swing_s", 0.0), stance_ankle_nm=b.get("stance_ankle_nm", 0.0))
        d["heights_m"], d["speed_range_mps"] = tuple(d["heights_m"]), tuple(d["speed_range_mps"])
        if "local_bounds" in d:
            lb = d["local_bounds"]
            d["local_bounds"] = LocalBounds(**{**lb, "stance_qd_rad_s": tuple(lb["stance_qd_rad_s"])})
        for key in ("random_push_range_n", "random_push_sector"):
            if key in d:
                d[key] = tuple(d[key])
        if d.get("steer") is True:  # runs of 2026-12-16 stored a flag for the 0.5 rad/s default
            d["steer"] = MAX_TURN_RATE_RAD_S
        return TrainConfig(**d)


def resolve(method: str | None = "global", env: str | None = None, preset: str | None = None, **kwargs) -> TrainConfig:
    """A TrainConfig from a method or gym env, a PPO preset (default: ``paper`` for the residual
    method, ``gym_mujoco`` for gym) and overrides (``num_envs`` goes to the PPO settings)."""
    if env is not None:
        if not env.startswith("gym:") or len(env) <= 4:
            raise RunError(f"unknown env {env!r}; expected gym:NAME, e.g. gym:Hopper-v5")
        if kwargs.get("symmetric"):
            raise RunError("--symmetric mirrors the exo-biped's residual policy; a gym task has none")
        method = None
    elif method not in METHODS:
        raise RunError(f"unknown method {method!r}; choose one of {', '.join(METHODS)}")
    preset = preset or ("gym_mujoco" if env else "paper")
    space = kwargs.pop("action_space", None)
    if space not in (None, *ACTION_SPACES):
        raise RunError(f"unknown action space {space!r}; choose one of {', '.join(ACTION_SPACES)}")
    if space not in (None, "paper"):
        kwargs["bounds"] = getattr(ResidualBounds, space.replace("-", "_"))()
    if method == "local":  # the paper's local nets see no speed or target: one stature, one speed
        unsupported = [k for k in ("steer", "init_from", "symmetric", "critic_warmup_iterations") if kwargs.get(k)] + (["action_space"] if space else [])
        if unsupported:
            raise RunError(f"the local method takes no {', '.join('--' + k.replace('_', '-').removesuffix('-iterations') for k in unsupported)}")
        kwargs["heights_m"] = kwargs.get("heights_m") or (NOMINAL_HEIGHT_M,)
        kwargs["speed_range_mps"] = kwargs.get("speed_range_mps") or (1.0, 1.0)
    ppo_overrides = {k: kwargs.pop(k) for k in list(kwargs) if k in ppo.PPOConfig.__dataclass_fields__}
    try:
        ppo_cfg = ppo.preset(preset, **{k: v for k, v in ppo_overrides.items() if v is not None})
    except ValueError as e:
        raise RunError(str(e)) from None
    return TrainConfig(method=method, env=env, preset=preset, ppo=ppo_cfg,
                       **{k: v for k, v in kwargs.items() if v is not None})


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


# ---- env ----------------------------------------------------------------------------------------
def make_env(cfg: TrainConfig, seed: int):
    """The training env: the residual env (batch [N]) or a gymnasium task (batch [])."""
    if cfg.env:
        from torchrl.envs import DoubleToFloat, GymEnv, TransformedEnv

        try:
            env = GymEnv(cfg.env[4:])
        except Exception as e:  # gymnasium raises several types for unknown or broken ids
            raise RunError(f"cannot make {cfg.env}: {e}") from None
        env.set_seed(seed)
        return TransformedEnv(env, DoubleToFloat())  # MuJoCo tasks observe float64
    from research.algos.residual_env import ResidualEnv

    return ResidualEnv(exo_env_config(cfg), seed=seed, controller=cfg.controller, bounds=cfg.bounds,
                       compile=cfg.compile, steer=cfg.steer, symmetric=cfg.symmetric)


def exo_env_config(cfg: TrainConfig):
    """The exo env's EnvConfig of a residual run: envs cycling through the training statures,
    launched as the walking trials are, targets and speeds drawn as ``cfg`` says."""
    from research.envs.exo_env import EnvConfig

    n = cfg.ppo.num_envs
    heights = tuple(cfg.heights_m[i % len(cfg.heights_m)] for i in range(n))
    return EnvConfig(num_envs=n, heights_m=heights, reward=cfg.reward, target_speed_range_mps=cfg.speed_range_mps,
                     resample_speed_with_target=True, init_forward_speed_mps=(LAUNCH_SPEED_MPS,) * 2,
                     max_forward_m=1e9, max_episode_steps=cfg.max_episode_steps, threads=cfg.threads,
                     random_pushes_per_s=cfg.random_pushes_per_s, random_push_range_n=cfg.random_push_range_n,
                     random_push_curriculum=cfg.push_curriculum, random_push_sector=cfg.random_push_sector,
                     random_push_sector_share=cfg.random_push_sector_share,
                     random_push_mass_scaled=cfg.random_push_mass_scaled)


def make_exo_env(cfg: TrainConfig, seed: int):
    """The bare exo env of a residual run (the local method drives the core itself)."""
    from research.envs.exo_env import ExoBipedEnv

    return ExoBipedEnv(exo_env_config(cfg), seed=seed)


def _sizes(cfg: TrainConfig, env) -> tuple[int, int]:
    if cfg.env:
        return env.observation_spec["observation"].shape[-1], env.action_spec.shape[-1]
    return POLICY_INPUT_SIZE, cfg.bounds.action_size


# ---- the run ------------------------------------------------------------------------------------
class Trainer:
    """Everything a run holds; ``run(until)`` trains to ``until`` iterations."""

    def __init__(self, cfg: TrainConfig, run_dir: Path, wandb_mode: str = "disabled", progress: bool = True,
                 fresh: bool = True):
        self.cfg, self.run_dir, self.progress = cfg, Path(run_dir), progress
        torch.manual_seed(cfg.seed)
        np.random.seed(cfg.seed)
        torch.set_num_threads(cfg.threads)
        self.env = make_env(cfg, cfg.seed)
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
        self.td = self.env.reset()
        shape = self.env.batch_size
        self.ep_return, self.ep_length = torch.zeros(shape), torch.zeros(shape, dtype=torch.long)
        self.episodes: deque = deque(maxlen=EPISODE_WINDOW)
        self.wandb = _wandb_run(cfg, self.run_dir, wandb_mode)

    def _init_from(self, path: str) -> None:
        path = Path(path)
        if not path.is_file():
            raise RunError(f"--init-from: no checkpoint at {path}")
        try:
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
            "sampler_rng": self.sampler.get_state(), "td": self.td.clone(),
            "ep_return": self.ep_return.clone(), "ep_length": self.ep_length.clone(), "episodes": list(self.episodes),
            "env": self.env.snapshot() if hasattr(self.env, "snapshot") else None,
        }

    def load(self, st: dict) -> None:
        self.iteration, self.env_steps, self.wall_s = st["iteration"], st["env_steps"], st["wall_s"]
        self.actor.load_state_dict(st["actor"])
        self.critic.load_state_dict(st["critic"])
        self.norm.load_state_dict(st["norm"])
        self.optimizer.load_state_dict(st["optimizer"])
        torch.set_rng_state(st["torch_rng"])
        self.sampler.set_state(st["sampler_rng"])
        self.ep_return, self.ep_length = st["ep_return"], st["ep_length"]
        self.episodes = deque(st["episodes"], maxlen=EPISODE_WINDOW)
        if st["env"] is not None:
            self.env.restore(st["env"])
            self.td = st["td"]
        else:  # a gymnasium task's state is not saved: its episodes restart
            self.td = self.env.reset()
            self.ep_return, self.ep_length = torch.zeros_like(self.ep_return), torch.zeros_like(self.ep_length)

    def save(self) -> None:
        _atomic_save(self.state(), self.run_dir / "checkpoint.pt")
        policy = policy_state(self)
        _atomic_save(policy, self.run_dir / "policy.pt")
        if self.iteration % self.cfg.save_every == 0:
            (self.run_dir / "policies").mkdir(exist_ok=True)
            _atomic_save(policy, self.run_dir / "policies" / f"iter_{self.iteration:04d}.pt")

    # ---- one iteration --------------------------------------------------------------------------
    def collect(self) -> tuple[TensorDict, dict]:
        """steps_per_env batched env steps with the current policy; the stacked batch [..., T]."""
        frames, stats = [], {"falls": 0, "unstable": 0, "speed_err": [], "target_err": [], "reward": []}
        td = self.td
        with torch.no_grad():
            for _ in range(self.cfg.ppo.steps_per_env):
                self.norm.update(td["observation"])
                td["obs_norm"] = self.norm(td["observation"])
                self.actor(td)
                step, td = self.env.step_and_maybe_reset(td)
                nxt = step["next"]
                nxt["obs_norm"] = self.norm(nxt["observation"])
                frames.append(step)
                self._episode_stats(nxt, stats)
        self.td = td
        return torch.stack(frames, dim=-1), stats

    def _episode_stats(self, nxt: TensorDict, stats: dict) -> None:
        reward = nxt["reward"].reshape(self.ep_return.shape)
        done = nxt["done"].reshape(self.ep_return.shape)
        unstable = nxt.get("unstable", torch.zeros_like(done)).reshape(done.shape)
        self.ep_return += reward
        self.ep_length += 1
        stats["reward"].append(float(reward.float().mean()))
        stats["falls"] += int((nxt["terminated"].reshape(done.shape) & ~unstable).sum())
        stats["unstable"] += int(unstable.sum())
        if "torso_linvel" in nxt.keys():
            speed = nxt["torso_linvel"][..., :2].norm(dim=-1)
            stats["speed_err"].append(float((speed - nxt["target_speed"][..., 0]).abs().mean()))
            stats["target_err"].append(float((nxt["torso_pos"][..., :2] - nxt["target_xy"]).norm(dim=-1).mean()))
        finished = done & ~unstable
        for r, n in zip(self.ep_return[finished].tolist(), self.ep_length[finished].tolist()):
            self.episodes.append((r, n))
        self.ep_return = torch.where(done, torch.zeros_like(self.ep_return), self.ep_return)
        self.ep_length = torch.where(done, torch.zeros_like(self.ep_length), self.ep_length)

    def iterate(self) -> dict:
        t0 = time.perf_counter()
        batch, stats = self.collect()
        t1 = time.perf_counter()
        batch = ppo.advantages(self.gae, batch)
        critic_only = self.iteration < self.cfg.critic_warmup_iterations
        losses = ppo.update(self.loss, self.optimizer, ppo.trainable(batch), self.cfg.ppo, self.sampler,
                            critic_only=critic_only)
        t2 = time.perf_counter()
        self.iteration += 1
        self.env_steps += batch.numel()
        self.wall_s += t2 - t0
        extra = {"critic_only": int(critic_only)} if self.cfg.critic_warmup_iterations else {}
        return iteration_row(self, stats, losses, t1 - t0, t2 - t1, **extra, **self._curriculum_columns())

    def _curriculum_columns(self) -> dict:
        """The push curriculum's weakest and mean force level (N), where there is one."""
        curriculum = getattr(getattr(self.env, "inner", None), "push_curriculum", None)
        if curriculum is None:
            return {}
        return {"push_level_min_n": float(curriculum.level.min()), "push_level_mean_n": float(curriculum.level.mean())}

    def run(self, until: int) -> dict:
        return run_iterations(self, until)

    def summary(self) -> dict:
        rows = read_progress(self.run_dir / "progress.csv")
        tail = rows[-max(1, len(rows) // 10):] if rows else []
        finals = [r["mean_episode_reward"] for r in tail if not math.isnan(r["mean_episode_reward"])]
        return {"task": self.cfg.task, "iterations": self.iteration, "env_steps": self.env_steps,
                "wall_s": round(self.wall_s, 2),
                "final_mean_return": round(float(np.mean(finals)), 4) if finals else None,
                "final_mean_step_reward": round(float(np.mean([r["mean_step_reward"] for r in tail])), 5)
                if tail else None,
                "checkpoint": str(self.run_dir / "checkpoint.pt"), "policy": str(self.run_dir / "policy.pt"),
                "run_dir": str(self.run_dir), "peak_rss_mb": round(peak_rss_mb(), 1)}

    def close(self) -> None:
        if self.wandb is not None:
            self.wandb.finish()
        self.env.close()


def iteration_row(trainer, stats: dict, losses: dict, collect_s: float, update_s: float, **extra) -> dict:
    """One progress.csv row (``CSV_COLUMNS``, then ``extra``) after an iteration of ``trainer``."""
    eps = list(trainer.episodes)
    mean = lambda xs: float(np.mean(xs)) if xs else math.nan  # noqa: E731
    return {
        "iteration": trainer.iteration, "env_steps": trainer.env_steps, "wall_s": round(trainer.wall_s, 3),
        "mean_step_reward": mean(stats["reward"]), "mean_episode_reward": mean([r for r, _ in eps]),
        "mean_episode_length": mean([n for _, n in eps]), "episodes": len(eps), "falls": stats["falls"],
        "unstable": stats["unstable"], "mean_speed_error_mps": mean(stats["speed_err"]),
        "mean_target_error_m": mean(stats.get("target_err", [])), "policy_loss": losses.get("loss_objective", math.nan),
        "value_loss": losses.get("loss_critic", math.nan), "approx_kl": losses.get("kl_approx", math.nan),
        "clip_fraction": losses.get("clip_fraction", math.nan), "entropy": losses.get("entropy", math.nan),
        "collect_s": round(collect_s, 4), "update_s": round(update_s, 4), **extra,
    }


def run_iterations(trainer, until: int) -> dict:
    """Train ``trainer`` to ``until`` iterations: iterate, save, a CSV row and a wandb log each."""
    csv_path = trainer.run_dir / "progress.csv"
    _truncate_csv(csv_path, trainer.iteration)
    bar = tqdm(total=until, initial=trainer.iteration, desc=f"train {trainer.cfg.task}", disable=not trainer.progress,
               mininterval=2.0)
    while trainer.iteration < until:
        row = trainer.iterate()
        trainer.save()
        _append_csv(csv_path, row)
        if trainer.wandb is not None:
            trainer.wandb.log({f"charts/{k}": v for k, v in row.items() if isinstance(v, (int, float))
                               and k != "iteration"}, step=row["iteration"])
        bar.update(1)
        bar.set_postfix(reward=f"{row['mean_step_reward']:.3f}", **({"phase": row["phase"]} if "phase" in row else {}),
                        steps_per_s=f"{row['env_steps'] / max(row['wall_s'], 1e-9):.0f}")
    bar.close()
    return trainer.summary()


def trainer_class(cfg: TrainConfig):
    """``Trainer``, or the local method's ``LocalTrainer`` (two nets, alternating)."""
    if cfg.method == "local":
        from research.algos.local_train import LocalTrainer

        return LocalTrainer
    return Trainer


def policy_state(trainer: Trainer) -> dict:
    """What evaluation needs: the actor, the frozen normaliser and the config."""
    return {"actor": trainer.actor.state_dict(), "norm": trainer.norm.state_dict(), "config": trainer.cfg.to_dict(),
            "iteration": trainer.iteration, "env_steps": trainer.env_steps}


# ---- entry points -------------------------------------------------------------------------------
def train(cfg: TrainConfig, run_dir: str | Path, wandb_mode: str = "disabled", progress: bool = True) -> dict:
    """A new run in ``run_dir`` (empty or absent) for ``cfg.iterations`` iterations."""
    run_dir = Path(run_dir)
    if (run_dir / "config.json").exists() or (run_dir / "checkpoint.pt").exists():
        raise RunError(f"{run_dir} already holds a run; use --resume {run_dir} to continue it")
    if wandb_mode not in ("offline", "disabled"):
        raise RunError(f"wandb mode must be offline or disabled, got {wandb_mode!r}")
    trainer = trainer_class(cfg)(cfg, run_dir, wandb_mode="disabled", progress=progress)  # builds first
    run_dir.mkdir(parents=True, exist_ok=True)
    (run_dir / "config.json").write_text(json.dumps(cfg.to_dict(), indent=2))
    (run_dir / "git.txt").write_text(_git_info())
    trainer.wandb = _wandb_run(cfg, run_dir, wandb_mode)
    try:
        return trainer.run(cfg.iterations)
    finally:
        trainer.close()


def resume(run_dir: str | Path, iterations: int | None = None, wandb_mode: str = "disabled",
           progress: bool = True) -> dict:
    """Continue the run in ``run_dir`` to ``iterations`` (default: its configured number)."""
    run_dir = Path(run_dir)
    ckpt, conf = run_dir / "checkpoint.pt", run_dir / "config.json"
    if not conf.exists() or not ckpt.exists():
        raise RunError(f"no run to resume in {run_dir} (config.json and checkpoint.pt are needed)")
    cfg = TrainConfig.from_dict(json.loads(conf.read_text()))
    until = iterations or cfg.iterations
    trainer = trainer_class(cfg)(replace(cfg, iterations=until), run_dir, wandb_mode=wandb_mode, progress=progress,
                                 fresh=False)
    trainer.load(torch.load(ckpt, weights_only=False))
    try:
        return trainer.run(until)
    finally:
        trainer.close()


def read_progress(path: str | Path) -> list[dict]:
    path = Path(path)
    if not path.exists():
        return []
    with path.open() as f:
        return [{k: _parse(k, v) for k, v in row.items()} for row in csv.DictReader(f)]


def _parse(key: str, value: str):
    if key in ("iteration", "env_steps", "episodes", "falls", "unstable", "decisions"):
        return int(value)
    try:
        return float(value)
    except ValueError:  # the local method's phase
        return value


def peak_rss_mb() -> float:
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


# ---- files --------------------------------------------------------------------------------------
def _atomic_save(obj, path: Path) -> None:
    tmp = path.with_suffix(path.suffix + ".tmp")
    torch.save(obj, tmp)
    os.replace(tmp, path)


def _append_csv(path: Path, row: dict) -> None:
    new = not path.exists()
    with path.open("a", newline="") as f:
        w = csv.DictWriter(f, fieldnames=[*CSV_COLUMNS, *(k for k in row if k not in CSV_COLUMNS)])
        if new:
            w.writeheader()
        w.writerow(row)


def _truncate_csv(path: Path, iteration: int) -> None:
    """Drop rows past ``iteration`` (a run killed between its CSV row and its checkpoint)."""
    rows = [r for r in read_progress(path) if r["iteration"] <= iteration]
    if path.exists():
        path.unlink()
    for r in rows:
        _append_csv(path, r)


def _git_info() -> str:
    root = Path(__file__).resolve().parents[2]
    try:
        sha = subprocess.run(["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True).stdout.strip()
        diff = subprocess.run(["git", "diff", "HEAD"], cwd=root, capture_output=True, text=True).stdout
    except OSError:
        return "git unavailable\n"
    return f"sha {sha or 'unknown'}\n\n{diff}"


def _wandb_run(cfg: TrainConfig, run_dir: Path, mode: str):
    """An offline wandb run under ``run_dir/wandb`` (None when disabled). Never the network."""
    if mode == "disabled":
        return None
    os.environ["WANDB_MODE"] = "offline"
    os.environ.setdefault("WANDB_SILENT", "true")
    import wandb

    name = f"{cfg.task}__{cfg.preset}__{cfg.seed}__{int(time.time())}"
    run = wandb.init(project="exo-biped", name=name, dir=str(run_dir), mode="offline", config=cfg.to_dict(),
                     reinit="create_new")
    (run_dir / "wandb").mkdir(exist_ok=True)
    run.config.update({"git": _git_info()[:20000]}, allow_val_change=True)
    return run
