"""A training run's bookkeeping, shared by both trainers (``train.Trainer``, the global method
and gym tasks; ``local_train.LocalTrainer``): the exo env a run derives from its config, the
progress CSV, atomic checkpoint files, the git record and the offline wandb run, and the loop
that iterates, saves and logs.
"""

from __future__ import annotations

import csv
import math
import os
import secrets
import subprocess
import time
from collections import deque
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from research.algos.config import TrainConfig
from research.configs import ConfigError


CSV_COLUMNS = ("iteration", "env_steps", "wall_s", "mean_step_reward", "mean_episode_reward", "mean_episode_length",
               "episodes", "falls", "unstable", "mean_speed_error_mps", "mean_target_error_m", "policy_loss",
               "value_loss", "approx_kl", "clip_fraction", "entropy", "ratio_dev_first_minibatch", "collect_s",
               "update_s")
EPISODE_WINDOW = 100
"""Completed episodes averaged for ``mean_episode_reward`` and ``mean_episode_length``."""


class RunError(ConfigError):
    """A bad run request that the run itself finds (an occupied run dir, no run to resume, a
    checkpoint that does not load, an unknown gym task): exit 2."""


def exo_env_config(cfg: TrainConfig):
    """The exo env of a residual run, derived from ``cfg.env`` in this one place: one env per
    collected trajectory (``ppo.num_envs``), cycling through the training statures, stepped on
    the run's threads."""
    n, heights = cfg.ppo.num_envs, cfg.env.heights_m
    return replace(cfg.env, num_envs=n, heights_m=tuple(heights[i % len(heights)] for i in range(n)),
                   threads=cfg.threads)


def make_env(cfg: TrainConfig, seed: int, exo_env=None):
    """The training env: the residual env (batch [N]; ``exo_env``: its inner EnvConfig, default
    ``exo_env_config(cfg)``, a worker's share in ``algos.collect``) or a gymnasium task (batch [])."""
    if cfg.gym:
        from torchrl.envs import DoubleToFloat, GymEnv, TransformedEnv

        try:
            env = GymEnv(cfg.gym)
        except Exception as e:  # gymnasium raises several types for unknown or broken ids
            raise RunError(f"cannot make {cfg.task}: {e}") from None
        env.set_seed(seed)
        return TransformedEnv(env, DoubleToFloat())  # MuJoCo tasks observe float64
    from research.algos.residual_env import ResidualEnv  # noqa: PLC0415  (built only when a run starts)

    return ResidualEnv(exo_env or exo_env_config(cfg), seed=seed, controller=cfg.controller, bounds=cfg.bounds,
                       compile=cfg.compile, steer=cfg.steer, symmetric=cfg.symmetric,
                       action_penalty=cfg.action_penalty, action_rate_penalty=cfg.action_rate_penalty,
                       fall_penalty=cfg.fall_penalty, params=train_core_params(cfg))


def train_core_params(cfg: TrainConfig):
    """The CoreParams a residual run trains on: ``cfg.core_params``' file, or None (the committed
    file's, ``control.core.load_params``)."""
    if cfg.core_params is None:
        return None
    from research.control.core import load_params  # noqa: PLC0415

    return load_params(cfg.controller, cfg.core_params)


def make_exo_env(cfg: TrainConfig, seed: int):
    """The bare exo env of a residual run (the local method drives the core itself)."""
    from research.envs.exo_env import ExoBipedEnv  # noqa: PLC0415  (the env is built only when a run starts)

    return ExoBipedEnv(exo_env_config(cfg), seed=seed)


class RunBase:
    """What both trainers share: train to an iteration, summarise, close. A subclass holds
    ``cfg``, ``run_dir``, ``progress``, ``iteration``, ``env_steps``, ``wall_s``, ``env``,
    ``wandb`` and ``log`` (``RunLog``) and defines ``iterate``, ``save`` and ``policy``. ``evaluator``:
    a function of a policy file to a dict of measurements (``analysis.training.evaluate_policy_file``), or
    None (no eval.csv)."""

    evaluator = None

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
        if self.env is not None:  # with --workers the envs live in the workers
            self.env.close()


LOSS_COLUMNS = ("policy_loss", "value_loss", "approx_kl", "clip_fraction", "entropy", "ratio_dev_first_minibatch")
"""progress.csv columns that wandb logs under ``losses/`` (the rest: ``charts/``, ``reward/<term>``)."""


class RunLog:
    """A run's rollout bookkeeping, one owner for both trainers: the episodes in flight (return
    and length so far, (N,) each) and the last ``EPISODE_WINDOW`` completed, and one iteration's
    statistics of the ticks collected (``observe`` each tick's next tensordict): the reward,
    falls, numerical restarts, speed and target errors, and the mean of every reward term the
    env reports (``reward_<term>`` columns, whichever preset the run trains on). ``start``
    begins an iteration; ``stats`` is what ``iteration_row`` reads."""

    def __init__(self, shape):
        self.ep_return, self.ep_length = torch.zeros(shape), torch.zeros(shape, dtype=torch.long)
        self.episodes: deque = deque(maxlen=EPISODE_WINDOW)
        self.start()

    def start(self) -> None:
        self.stats = {"falls": 0, "unstable": 0, "speed_err": [], "target_err": [], "reward": [], "terms": {}}

    def observe(self, nxt) -> None:
        shape = self.ep_return.shape
        reward, done = nxt["reward"].reshape(shape), nxt["done"].reshape(shape)
        unstable = nxt.get("unstable", torch.zeros_like(done)).reshape(shape)
        stats = self.stats
        self.ep_return += reward
        self.ep_length += 1
        stats["reward"].append(float(reward.float().mean()))
        stats["falls"] += int((nxt["terminated"].reshape(shape) & ~unstable).sum())
        stats["unstable"] += int(unstable.sum())
        if "torso_linvel" in nxt.keys():
            speed = nxt["torso_linvel"][..., :2].norm(dim=-1)
            stats["speed_err"].append(float((speed - nxt["target_speed"][..., 0]).abs().mean()))
            if "target_xy" in nxt.keys():
                stats["target_err"].append(float((nxt["torso_pos"][..., :2] - nxt["target_xy"]).norm(dim=-1).mean()))
        if "reward_terms" in nxt.keys():
            for k, v in nxt["reward_terms"].items():
                stats["terms"].setdefault(k, []).append(float(v.mean()))
        finished = done & ~unstable
        for r, n in zip(self.ep_return[finished].tolist(), self.ep_length[finished].tolist()):
            self.episodes.append((r, n))
        self.ep_return = torch.where(done, torch.zeros_like(self.ep_return), self.ep_return)
        self.ep_length = torch.where(done, torch.zeros_like(self.ep_length), self.ep_length)

    def state(self) -> dict:
        return {"ep_return": self.ep_return.clone(), "ep_length": self.ep_length.clone(),
                "episodes": list(self.episodes)}

    def load(self, st: dict, episodes_in_flight: bool = True) -> None:
        """``state``'s keys (a checkpoint's); without ``episodes_in_flight`` (their env restarts)
        the returns so far are zeroed."""
        self.episodes = deque(st["episodes"], maxlen=EPISODE_WINDOW)
        if episodes_in_flight and "ep_return" in st:
            self.ep_return, self.ep_length = st["ep_return"], st["ep_length"]
        else:
            self.ep_return, self.ep_length = torch.zeros_like(self.ep_return), torch.zeros_like(self.ep_length)


def wandb_key(column: str) -> str:
    """progress.csv column -> wandb key: ``losses/``, ``reward/<term>`` or ``charts/``."""
    if column in LOSS_COLUMNS:
        return f"losses/{column}"
    if column.startswith("reward_"):
        return f"reward/{column.removeprefix('reward_')}"
    return f"charts/{column}"


def iteration_row(trainer, losses: dict, collect_s: float, update_s: float, **extra) -> dict:
    """One progress.csv row (``CSV_COLUMNS``, then ``extra``, then the reward terms) after an
    iteration of ``trainer`` (its ``log``: ``RunLog``)."""
    stats = trainer.log.stats
    eps = list(trainer.log.episodes)
    mean = lambda xs: float(np.mean(xs)) if xs else math.nan  # noqa: E731
    return {
        "iteration": trainer.iteration, "env_steps": trainer.env_steps, "wall_s": round(trainer.wall_s, 3),
        "mean_step_reward": mean(stats["reward"]), "mean_episode_reward": mean([r for r, _ in eps]),
        "mean_episode_length": mean([n for _, n in eps]), "episodes": len(eps), "falls": stats["falls"],
        "unstable": stats["unstable"], "mean_speed_error_mps": mean(stats["speed_err"]),
        "mean_target_error_m": mean(stats.get("target_err", [])), "policy_loss": losses.get("loss_objective", math.nan),
        "value_loss": losses.get("loss_critic", math.nan), "approx_kl": losses.get("kl_approx", math.nan),
        "clip_fraction": losses.get("clip_fraction", math.nan), "entropy": losses.get("entropy", math.nan),
        "ratio_dev_first_minibatch": losses.get("ratio_dev_first_minibatch", math.nan),
        "collect_s": round(collect_s, 4), "update_s": round(update_s, 4), **extra,
        **{f"reward_{k}": mean(v) for k, v in stats["terms"].items()},
    }


def run_iterations(trainer, until: int) -> dict:
    """Train ``trainer`` to ``until`` iterations: iterate, save, a CSV row and a wandb log each;
    with an ``evaluator``, an eval.csv row before the first iteration and every ``eval_every``."""
    csv_path = trainer.run_dir / "progress.csv"
    _truncate_csv(csv_path, trainer.iteration)
    _truncate_csv(trainer.run_dir / "eval.csv", trainer.iteration, ())
    if trainer.iteration == 0:
        _atomic_save(trainer.policy(), trainer.run_dir / "policy.pt")
        _evaluate(trainer)
    bar = tqdm(total=until, initial=trainer.iteration, desc=f"train {trainer.cfg.task}", disable=not trainer.progress,
               mininterval=2.0)
    while trainer.iteration < until:
        row = trainer.iterate()
        trainer.save()
        _append_csv(csv_path, row)
        if trainer.wandb is not None:
            trainer.wandb.log({wandb_key(k): v for k, v in row.items() if isinstance(v, (int, float))
                               and k != "iteration"}, step=row["iteration"])
        if trainer.cfg.eval_every and trainer.iteration % trainer.cfg.eval_every == 0:
            _evaluate(trainer)
        bar.update(1)
        bar.set_postfix(reward=f"{row['mean_step_reward']:.3f}", **({"phase": row["phase"]} if "phase" in row else {}),
                        steps_per_s=f"{row['env_steps'] / max(row['wall_s'], 1e-9):.0f}")
    bar.close()
    return trainer.summary()


def _evaluate(trainer) -> None:
    """An eval.csv row (iteration, env_steps, the evaluator's measurements) of the policy.pt
    just saved, and its wandb log; nothing without an evaluator or with ``eval_every`` 0."""
    evaluate = getattr(trainer, "evaluator", None)
    if evaluate is None or not trainer.cfg.eval_every or trainer.cfg.gym:
        return
    row = {"iteration": trainer.iteration, "env_steps": trainer.env_steps,
           **evaluate(trainer.run_dir / "policy.pt")}
    _append_csv(trainer.run_dir / "eval.csv", row, ())
    if trainer.wandb is not None:
        trainer.wandb.log({f"eval/{k}": v for k, v in row.items() if k != "iteration"}, step=row["iteration"])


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


def _append_csv(path: Path, row: dict, columns=CSV_COLUMNS) -> None:
    new = not path.exists()
    with path.open("a", newline="") as f:
        w = csv.DictWriter(f, fieldnames=[*columns, *(k for k in row if k not in columns)])
        if new:
            w.writeheader()
        w.writerow(row)


def _truncate_csv(path: Path, iteration: int, columns=CSV_COLUMNS) -> None:
    """Drop rows past ``iteration`` (a run killed between its CSV row and its checkpoint)."""
    rows = [r for r in read_progress(path) if r["iteration"] <= iteration]
    if path.exists():
        path.unlink()
    for r in rows:
        _append_csv(path, r, columns)


def _git_info() -> str:
    root = Path(__file__).resolve().parents[2]
    try:
        sha = subprocess.run(["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True).stdout.strip()
        diff = subprocess.run(["git", "diff", "HEAD"], cwd=root, capture_output=True, text=True).stdout
    except OSError:
        return "git unavailable\n"
    return f"sha {sha or 'unknown'}\n\n{diff}"


def _wandb_run(cfg: TrainConfig, run_dir: Path, mode: str):
    """The run's offline wandb run under ``run_dir/wandb`` (None when disabled). Never the
    network. One wandb run per training run: its id is kept in ``run_dir/wandb_id.txt`` and a
    resumed training run resumes it (``resume="allow"``); ``wandb sync run_dir/wandb/offline-run-*``
    uploads its parts as one run. The process's environment is left as it was."""
    if mode == "disabled":
        return None
    import wandb

    id_path = run_dir / "wandb_id.txt"
    run_id = id_path.read_text().strip() if id_path.exists() else secrets.token_hex(4)
    id_path.write_text(run_id + "\n")
    saved = dict(os.environ)
    try:
        run = wandb.init(project="exo-biped", name=f"{cfg.task}__{cfg.preset}__{cfg.seed}", id=run_id,
                         resume="allow", dir=str(run_dir), mode="offline", config=cfg.to_dict(),
                         reinit="create_new", settings=wandb.Settings(silent=True))
    finally:
        for key in set(os.environ) - set(saved):
            del os.environ[key]
        os.environ.update(saved)
    (run_dir / "wandb").mkdir(exist_ok=True)
    run.config.update({"git": _git_info()[:20000]}, allow_val_change=True)
    return run
