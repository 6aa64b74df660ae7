"""Training the local method (Sec. 5.1): the foot-placement and stance nets, trained alternately.

    research train --method local --iterations 150 --seed 0 --run-dir runs/local0

Schedule (``TrainConfig.schedule_block``, preset 25): iterations 1-25 train the
foot-placement net with the stance net frozen and acting deterministically (its mean), 26-50
the reverse, and so on; the frozen net's parameters and normaliser do not change. Every
iteration collects ``num_envs x steps_per_env`` ticks of the one batched env, as the global
method does, so that the two methods' curves compare per env step.

* **Stance phase**: one transition per env and tick, GAE over [N, T] as the global method's.
* **Foot-placement phase**: one decision per env and footstep, a semi-MDP. A decision made
  at a lift-off ends at the next lift-off (or at the episode's end); its reward is the
  discounted sum of the ticks' forward travel, ``sum_j gamma^j r_j``, and its
  ``steps_to_next_obs`` (the number of ticks) makes GAE discount the next decision's value by
  ``gamma^ticks``: long, slow steps earn no more per decision than short ones. An unfinished
  decision is carried over to the next batch (its log-probability is then one update old).
  A batch's decisions are laid out [N, K] (K: the most decisions of one env), each env's
  last one a truncation (bootstrapped from the value of the state where the next decision
  is pending), the padding masked out of the loss. ~230 decisions come per iteration, so
  this net's PPO uses minibatches of 64, 40 per iteration (about 10 epochs; ``step_ppo``).

The run directory is the global method's (``train``): config.json, git.txt, progress.csv
(with ``phase``, ``decisions``, ``step_reward`` and ``stance_reward`` columns),
checkpoint.pt, policy.pt, policies/, wandb/. ``mean_step_reward`` is Eq. 28's per-tick
reward of the env (not what either net maximises), so that Fig. 6 compares both methods on
one scale. A resumed run continues its networks, optimisers, normalisers, counters and the
episodes in flight: it equals the uninterrupted run (tested).
"""

from __future__ import annotations

import copy
import math
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np
import torch
from tensordict import TensorDict

from research.algos import ppo
from research.algos.local import (STANCE_ACTION_SIZE, STANCE_INPUT_SIZE, STEP_ACTION_SIZE, STEP_INPUT_SIZE,
                                  LocalLayer, forward_travel, stance_input, stance_reward, step_input)
from research.algos.networks import ObsNorm, make_actor, make_critic
from research.algos.run import RunBase, RunLog, _atomic_save, _wandb_run, iteration_row, make_exo_env

PHASES = ("step", "stance")
LOCAL_COLUMNS = ("phase", "decisions", "step_reward", "stance_reward")


def step_ppo(cfg: ppo.PPOConfig) -> ppo.PPOConfig:
    """The foot-placement net's PPO settings: the run's, with minibatches sized to ~230 decisions."""
    return replace(cfg, minibatch_size=64, minibatches_per_iteration=40)


def phase_of(iteration: int, block: int) -> str:
    """The net trained at (0-based) ``iteration``: blocks of ``block`` iterations, foot placement first."""
    return PHASES[(iteration // block) % 2]


@dataclass
class Net:
    """One of the two policies with its critic, normaliser, loss, GAE and optimiser."""

    norm: ObsNorm
    actor: torch.nn.Module
    critic: torch.nn.Module
    loss: torch.nn.Module
    gae: torch.nn.Module
    optimizer: torch.optim.Optimizer
    cfg: ppo.PPOConfig

    @staticmethod
    def build(obs_size: int, act_size: int, cfg: ppo.PPOConfig) -> "Net":
        norm = ObsNorm(obs_size)
        actor = make_actor(obs_size, act_size, cfg.hidden, cfg.activation, cfg.init_std)
        critic = make_critic(obs_size, cfg.hidden, cfg.activation)
        loss, gae = ppo.make_loss(actor, critic, cfg)
        return Net(norm, actor, critic, loss, gae, ppo.make_optimizer(actor, critic, cfg), cfg)

    @torch.no_grad()
    def act(self, z: torch.Tensor, sample: bool) -> tuple[torch.Tensor, torch.Tensor]:
        """Action (B, A) and its log-probability (B,) for the normalised input ``z`` (B, D):
        sampled, or the mean (log-probability 0)."""
        td = self.actor(TensorDict({"obs_norm": z}, batch_size=[z.shape[0]]))
        if sample:
            return td["action"], td["action_log_prob"]
        return td["loc"], torch.zeros(z.shape[0])

    def state_dict(self) -> dict:
        return {"actor": self.actor.state_dict(), "critic": self.critic.state_dict(), "norm": self.norm.state_dict(),
                "optimizer": self.optimizer.state_dict()}

    def load_state_dict(self, d: dict) -> None:
        self.actor.load_state_dict(d["actor"])
        self.critic.load_state_dict(d["critic"])
        self.norm.load_state_dict(d["norm"])
        self.optimizer.load_state_dict(d["optimizer"])


def decisions_to_batch(slots: list[dict]) -> TensorDict | None:
    """The completed decisions of one batch, [N, K] (time order per env), for GAE.

    ``slots``: one dict per record point, each field (N, ...), with ``emit`` (N,) bool marking
    the envs that completed a decision there: ``x`` (the input as normalised when the decision
    was sampled), ``action``, ``logp``, ``reward`` (the discounted sum), ``ticks``, ``next_x``
    (normalised likewise), ``terminated``, ``truncated``. Each env's last
    decision in the batch is made a truncation (``done``, bootstrapped), and ``mask`` marks the
    real entries (the padding is left out of the loss). None when no decision completed."""
    cat = {k: torch.stack([s[k] for s in slots], 1) for k in slots[0]}  # [N, S, ...]
    emit = cat["emit"]
    n, S = emit.shape
    count = emit.sum(1)
    K = int(count.max())
    if K == 0:
        return None
    order = torch.argsort((~emit).long() * S + torch.arange(S), dim=1)[:, :K]  # emitted first, in time order
    pick = {k: torch.gather(v, 1, order.reshape(n, K, *([1] * (v.dim() - 2))).expand(n, K, *v.shape[2:]))
            for k, v in cat.items()}
    mask = torch.arange(K)[None] < count[:, None]
    last = torch.arange(K)[None] == (count - 1)[:, None]
    terminated = pick["terminated"] & mask | ~mask
    done = terminated | pick["truncated"] | last | ~mask
    col = lambda v: v[..., None]  # noqa: E731  [N, K] -> [N, K, 1]
    return TensorDict({
        "obs_norm": pick["x"], "action": pick["action"], "action_log_prob": pick["logp"],
        "steps_to_next_obs": col(pick["ticks"].float()), "mask": mask,
        "next": {"obs_norm": pick["next_x"], "reward": col(torch.where(mask, pick["reward"], 0.0)),
                 "done": col(done), "terminated": col(terminated)},
    }, batch_size=[n, K])


class LocalTrainer(RunBase):
    """The local method's run; the same interface as ``train.Trainer`` (``run``, ``save``, ``load``)."""

    def __init__(self, cfg, run_dir: Path, wandb_mode: str = "disabled", progress: bool = True, fresh: bool = True):
        self.cfg, self.run_dir, self.progress = cfg, Path(run_dir), progress
        torch.manual_seed(cfg.seed)
        np.random.seed(cfg.seed)
        torch.set_num_threads(cfg.threads)
        self.env = make_exo_env(cfg, cfg.seed)
        self.layer = LocalLayer(self.env.heights, cfg.controller, cfg.local_bounds)
        self.nets = {"step": Net.build(STEP_INPUT_SIZE, STEP_ACTION_SIZE, step_ppo(cfg.ppo)),
                     "stance": Net.build(STANCE_INPUT_SIZE, STANCE_ACTION_SIZE, cfg.ppo)}
        self.sampler = torch.Generator().manual_seed(cfg.seed + 1)
        self.iteration, self.env_steps, self.wall_s = 0, 0, 0.0
        self._restart()
        self.wandb = _wandb_run(cfg, self.run_dir, wandb_mode)

    def _restart(self) -> None:
        """Fresh episodes and no pending decision (at the start and on resume)."""
        self.obs = self.env._reset()
        self.state = self.layer.initial_state(self.obs)
        n = self.layer.batch
        self.log = RunLog(n)
        self.pending = {"on": torch.zeros(n, dtype=torch.bool), "x": torch.zeros(n, STEP_INPUT_SIZE),
                        "action": torch.zeros(n, STEP_ACTION_SIZE), "logp": torch.zeros(n),
                        "reward": torch.zeros(n), "ticks": torch.zeros(n, dtype=torch.long)}

    # ---- checkpoints ----------------------------------------------------------------------------
    def state_dict(self) -> dict:
        """Everything to resume: the nets, random states, counters, and the episodes in flight
        (the env, the core's state, the pending foot-placement decisions, the returns so far)."""
        return {"iteration": self.iteration, "env_steps": self.env_steps, "wall_s": self.wall_s,
                "nets": {k: v.state_dict() for k, v in self.nets.items()}, "torch_rng": torch.get_rng_state(),
                "sampler_rng": self.sampler.get_state(), **self.log.state(),
                "env": self.env.snapshot(), "obs": self.obs.clone(), "state": copy.deepcopy(self.state),
                "pending": {k: v.clone() for k, v in self.pending.items()}}

    def load(self, st: dict) -> None:
        self.iteration, self.env_steps, self.wall_s = st["iteration"], st["env_steps"], st["wall_s"]
        for k, v in st["nets"].items():
            self.nets[k].load_state_dict(v)
        torch.set_rng_state(st["torch_rng"])
        self.sampler.set_state(st["sampler_rng"])
        self.log.load(st, episodes_in_flight="env" in st)
        if "env" in st:  # checkpoints from before 2026-12-21 restart their episodes
            self.env.restore(st["env"])
            self.obs, self.state, self.pending = st["obs"], st["state"], st["pending"]

    def policy(self) -> dict:
        """What evaluation needs (``policy.LocalPolicy``): both actors, their normalisers, the config."""
        return {"method": "local", "config": self.cfg.to_dict(), "iteration": self.iteration,
                "env_steps": self.env_steps, "core_params": asdict(self.layer.params),
                **{f"{k}_{part}": getattr(net, part).state_dict() for k, net in self.nets.items()
                   for part in ("actor", "norm")}}

    def save(self) -> None:
        _atomic_save(self.state_dict(), self.run_dir / "checkpoint.pt")
        _atomic_save(self.policy(), self.run_dir / "policy.pt")
        if self.iteration % self.cfg.save_every == 0:
            (self.run_dir / "policies").mkdir(exist_ok=True)
            _atomic_save(self.policy(), self.run_dir / "policies" / f"iter_{self.iteration:04d}.pt")

    # ---- one iteration --------------------------------------------------------------------------
    @torch.no_grad()
    def collect(self, phase: str):
        """``steps_per_env`` ticks; the trained net's batch ([N, T] or [N, K]) and the stance
        reward's mean per tick (the ticks' other statistics in ``self.log``)."""
        step_net, stance_net = self.nets["step"], self.nets["stance"]
        gamma = step_net.cfg.gamma
        pend, slots, frames = self.pending, [], []
        self.log.start()
        stance_rewards = []
        obs, state = self.obs, self.state
        for _ in range(self.cfg.ppo.steps_per_env):
            xs, xt = self.layer.inputs(obs, state)
            (step_net if phase == "step" else stance_net).norm.update(xs if phase == "step" else xt)
            # The inputs stored are the ones the actors saw (normalised now, not at the batch's end).
            xs, xt = step_net.norm(xs), stance_net.norm(xt)
            a_step, logp_step = step_net.act(xs, sample=phase == "step")
            a_st, logp_st = stance_net.act(xt, sample=phase == "stance")
            if self.cfg.core_only:  # the baseline: the core alone, the samples drawn all the same
                a_step, a_st = torch.zeros_like(a_step), torch.zeros_like(a_st)
            command, new_state, raw = self.layer.act(obs, state, a_step, a_st)
            nxt = self.env._step(command)
            done, unstable = nxt["done"][:, 0], nxt["unstable"][:, 0]
            terminated, truncated = nxt["terminated"][:, 0], nxt["truncated"][:, 0] & ~unstable
            r_stance = stance_reward(nxt)
            self.log.observe(nxt)
            stance_rewards.append(float(r_stance.mean()))
            if phase == "step":
                lift, on = raw["liftoff"], pend["on"]
                xs_next = step_net.norm(step_input(nxt, new_state)) if done.any() else xs  # only where one ended
                slots.append({"emit": lift & on, "x": pend["x"], "action": pend["action"], "logp": pend["logp"],
                              "reward": pend["reward"], "ticks": pend["ticks"], "next_x": xs,
                              "terminated": torch.zeros_like(lift), "truncated": torch.zeros_like(lift)})
                w = lift[:, None]
                pend = {"on": on | lift, "x": torch.where(w, xs, pend["x"]),
                        "action": torch.where(w, a_step, pend["action"]),
                        "logp": torch.where(lift, logp_step, pend["logp"]),
                        "reward": torch.where(lift, 0.0, pend["reward"]),
                        "ticks": torch.where(lift, 0, pend["ticks"])}
                travel = forward_travel(obs, nxt, state.heading)
                pend["reward"] = pend["reward"] + torch.where(pend["on"], gamma ** pend["ticks"].float() * travel, 0.0)
                pend["ticks"] = pend["ticks"] + pend["on"].long()
                slots.append({"emit": pend["on"] & done & ~unstable, "x": pend["x"], "action": pend["action"],
                              "logp": pend["logp"], "reward": pend["reward"], "ticks": pend["ticks"],
                              "next_x": xs_next, "terminated": terminated, "truncated": truncated})
                pend["on"] = pend["on"] & ~done
            else:
                frames.append({"x": xt, "action": a_st, "logp": logp_st, "reward": r_stance,
                               "next_x": stance_net.norm(stance_input(nxt, new_state)), "done": done,
                               "terminated": terminated,
                               "unstable": unstable})
            if done.any():
                obs = self.env._reset(TensorDict({"_reset": done[:, None]}, batch_size=self.env.batch_size))
                state = self.layer.reset_where(new_state, done, obs)
            else:
                obs, state = nxt, new_state
        self.obs, self.state, self.pending = obs, state, pend
        if phase == "step":
            return decisions_to_batch(slots), stance_rewards
        return self._stance_batch(frames), stance_rewards

    @staticmethod
    def _stance_batch(frames: list[dict]) -> TensorDict:
        """The stance net's [N, T] batch; ``x`` and ``next_x`` are already normalised. The
        unstable transitions are masked out, and the one before each is cut (``ppo.advantages``)."""
        f = {k: torch.stack([fr[k] for fr in frames], 1) for k in frames[0]}  # [N, T, ...]
        col = lambda v: v[..., None]  # noqa: E731
        return TensorDict({
            "obs_norm": f["x"], "action": f["action"], "action_log_prob": f["logp"],
            "mask": ~f["unstable"],
            "next": {"obs_norm": f["next_x"], "reward": col(f["reward"]), "done": col(f["done"]),
                     "terminated": col(f["terminated"] | f["unstable"]), "unstable": col(f["unstable"])},
        }, batch_size=f["x"].shape[:2])

    def iterate(self) -> dict:
        phase = phase_of(self.iteration, self.cfg.schedule_block)
        if phase == "step" and phase_of(self.iteration - 1, self.cfg.schedule_block) != "step":
            self.pending["on"] = torch.zeros_like(self.pending["on"])  # decisions of the frozen net: not its samples
        t0 = time.perf_counter()
        batch, stance_rewards = self.collect(phase)
        t1 = time.perf_counter()
        net = self.nets[phase]
        losses, decisions = {}, 0
        if batch is not None and not self.cfg.core_only:
            batch = ppo.advantages(net.gae, batch)
            flat = batch.reshape(-1)
            flat = flat[flat["mask"]]
            decisions = flat.shape[0] if phase == "step" else 0
            losses = ppo.update(net.loss, net.optimizer, flat, net.cfg, self.sampler)
        t2 = time.perf_counter()
        self.iteration += 1
        self.env_steps += self.cfg.ppo.frames_per_iteration
        self.wall_s += t2 - t0
        step_reward = math.nan
        if phase == "step" and batch is not None:
            step_reward = float(batch["next", "reward"][batch["mask"]].mean())
        stance_reward = float(np.mean(stance_rewards))
        return iteration_row(self, losses, t1 - t0, t2 - t1, phase=phase, decisions=decisions,
                             step_reward=step_reward, stance_reward=stance_reward)

