"""The paper's training runs as named experiments: what each committed policy was trained with.

    research train --experiment global_sym_statures --seed 0 --run-dir runs/global_sym_statures_seed0
    research train --experiment global_sym_statures --core-only --run-dir runs/global_sym_statures_core_seed0

An ``Experiment`` is the settings of ``research train`` (``resolve``'s arguments), the
experiment it fine-tunes (``parent``: its run's networks, ``init_from``), its training
seeds and the committed policy file it produces. ``paper_figures/reproduce.py --retrain``
runs them in order (``CHAIN``), each seed into ``run_dir(runs, name, seed)``; a fine-tune of
seed s starts from its parent's seed s, or from the parent's first seed where the parent has
one seed only (the final stage's three seeds all start from one chain). ``baseline`` marks
the experiments whose core-only run (``--core-only``: the same seeds and collection, no
learning) is part of the record: the no-learning curve beside each from-scratch curve.

Every stage trains on the committed core (``control/params/core_1.8m.json``) with the
Markov target term (``eq28_markov``) and random episode ages (``algos.config.training_env``),
target speeds 0.7-1.3 m/s drawn again with every target, except in the half of the envs that
hold one speed per episode (``HELD_SPEEDS``; the stages at one stature and speed do not).
The global chain's stages act through the swing foot's forward residual alone, in 30 s
episodes (``SPEED_CHAIN``, issue 29).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from research.algos.config import TrainConfig, resolve
from research.configs import ConfigError

STATURES = (1.4, 1.5, 1.6, 1.7, 1.8, 1.9, 2.0, 2.1, 2.2)
"""The training statures of the global method (m)."""
PUSHES = dict(random_pushes_per_s=0.5, random_push_range_n=(100.0, 400.0))
"""Random 0.1 s pushes of 100-400 N at 0.5 per second (the push stages)."""
HELD_SPEEDS = dict(held_speed_fraction=0.5)
"""Half the envs hold one target speed per episode (the rest draw one with every target): the
first retrain without it fell at a held 1.3 m/s command (paper_figures/results.md,
"held-fast-command")."""
WAYPOINTS = dict(reward="eq28_markov", steer=0.25)
"""The steered stages: the core turns towards the target at most 0.25 rad/s."""
SPEED_CHAIN = dict(action_space="step-length", max_episode_steps=1500)
"""Issue 29's chain on the speed-regulated core: the swing foot's forward residual alone (no
lateral or vertical one) and 30 s episodes. Stage 1 so trained walked 0.7 / 1.0 /
1.15 / 1.3 m/s with 0 falls in 40 trials of 60 s; with the paper's action space the policies
narrowed their steps into leg collisions and fell at 1.15-1.3 m/s (paper_figures/results.md,
"held-fast-command")."""
PENDING = ("bounds", "max_episode_steps")
"""What the committed file of the global chain's ablation arm ``global_sym_mass_pushes`` was not
yet trained with: ``SPEED_CHAIN`` (it keeps the paper's action space and 32,000-step episodes,
on the core before the speed regulation); the chain's four stages were retrained with it on
2026-12-25."""


@dataclass(frozen=True)
class Experiment:
    """One named training run (module docstring)."""

    settings: dict
    """``resolve`` arguments: method, preset and field overrides."""
    parent: str | None = None
    """The experiment whose run this one fine-tunes (its ``parent_file``), or None (from scratch)."""
    parent_file: str = "checkpoint.pt"
    """checkpoint.pt (actor, critic, normaliser) or policy.pt (the critic fresh)."""
    seeds: tuple[int, ...] = (0,)
    """Training seeds."""
    checkpoint: str | None = None
    """The committed policy file (``algos/checkpoints``) that seed ``seeds[0]``'s run becomes."""
    baseline: bool = False
    """Its core-only run belongs to the record (Fig. 6's no-learning curve)."""
    pending: tuple[str, ...] = ()
    """Settings (TrainConfig or EnvConfig field names) in which the committed file still
    differs from ``settings``: the recipe changed and the file's retrain is not done."""
    doc: str = field(default="", compare=False)


EXPERIMENTS: dict[str, Experiment] = {
    "global_sym_statures": Experiment(
        dict(method="global", preset="paper", heights_m=STATURES, symmetric=True, iterations=350, **HELD_SPEEDS,
             **SPEED_CHAIN),
        checkpoint="global_sym_statures.pt", baseline=True,
        doc="The global method from scratch on nine statures, straight to random targets, symmetric."),
    "global_sym_steered": Experiment(
        dict(method="global", preset="paper", heights_m=STATURES, symmetric=True, iterations=150, **HELD_SPEEDS,
             **WAYPOINTS, **SPEED_CHAIN),
        parent="global_sym_statures", checkpoint="global_sym_steered.pt",
        doc="Fine-tuned with the core steering towards the target."),
    "global_sym_pushes": Experiment(
        dict(method="global", preset="paper", heights_m=STATURES, symmetric=True, iterations=300, **HELD_SPEEDS,
             **WAYPOINTS, **PUSHES, **SPEED_CHAIN),
        parent="global_sym_steered", checkpoint="global_sym_pushes.pt",
        doc="Fine-tuned with random pushes."),
    "global_sym_explore": Experiment(
        dict(method="global", preset="paper", heights_m=STATURES, symmetric=True, iterations=150, restart_std=0.3,
             **HELD_SPEEDS, **WAYPOINTS, **PUSHES, **SPEED_CHAIN),
        parent="global_sym_pushes", seeds=(0, 1, 2), checkpoint="global_sym_explore.pt", baseline=True,
        doc="The committed default (``policy.DEFAULT_CHECKPOINTS``): fine-tuned with the actor's exploration "
            "reset to 0.3; three training seeds."),
    "local": Experiment(
        dict(method="local", preset="paper", iterations=150), seeds=(0, 1, 2), checkpoint="local.pt", baseline=True,
        doc="The local method (one stature, one speed), for the local-vs-global ablation."),
    "global_1.8m_ablation": Experiment(
        dict(method="global", preset="paper", heights_m=(1.8,), target_speed_range_mps=(1.0, 1.0), iterations=150),
        seeds=(0, 1, 2), baseline=True,
        doc="The global method in the local method's env (1.8 m, 1.0 m/s), for the local-vs-global ablation."),
    "global_sym_mass_pushes": Experiment(
        dict(method="global", preset="paper", heights_m=STATURES, symmetric=True, iterations=150,
             random_push_mass_scaled=True, **HELD_SPEEDS, **WAYPOINTS, **PUSHES, **SPEED_CHAIN),
        parent="global_sym_explore", parent_file="policy.pt", checkpoint="global_sym_mass_pushes.pt",
        pending=PENDING,
        doc="An ablation: the pushes scaled with the stature's mass, the critic fresh."),
    "global_sym_payload": Experiment(
        dict(method="global", preset="paper", heights_m=STATURES, symmetric=True, iterations=150,
             random_payload_kg=(0.0, 20.0), **HELD_SPEEDS, **WAYPOINTS, **PUSHES, **SPEED_CHAIN),
        parent="global_sym_explore", seeds=(0, 1, 2), checkpoint="global_sym_payload.pt",
        doc="An arm beyond the paper's training: the committed default fine-tuned with a backpack load of 0-20 kg "
            "drawn per env (dynamics randomisation), for the payload claim; three training seeds."),
}
"""The committed policies' experiments and the ablation arms, in training order."""
CHAIN = ("global_sym_statures", "global_sym_steered", "global_sym_pushes", "global_sym_explore", "global_sym_payload",
         "global_sym_mass_pushes", "local", "global_1.8m_ablation")
"""``reproduce.py --retrain``'s order: every parent before its children, the committed policy's
chain and its payload arm before the ablation arms."""


def run_dir(runs: str | Path, name: str, seed: int, core_only: bool = False) -> Path:
    """Where ``reproduce.py --retrain`` puts an experiment's run: ``runs/NAME[_core]_seedS``."""
    return Path(runs) / f"{name}{'_core' if core_only else ''}_seed{seed}"


def experiment(name: str) -> Experiment:
    if name not in EXPERIMENTS:
        raise ConfigError(f"unknown experiment {name!r}; choose one of {', '.join(EXPERIMENTS)}")
    return EXPERIMENTS[name]


def config(name: str, seed: int | None = None, runs: str | Path | None = None, core_only: bool = False,
           **overrides) -> TrainConfig:
    """The TrainConfig of experiment ``name`` for ``seed`` (default: its first), its parent's
    run looked up under ``runs`` (``run_dir``; needed for a fine-tune), ``overrides`` on top.
    A core-only run has no parent: it is the core under the same collection."""
    exp = experiment(name)
    seed = exp.seeds[0] if seed is None else seed
    settings = dict(exp.settings)
    method, preset = settings.pop("method"), settings.pop("preset")
    if core_only:
        settings.pop("restart_std", None)
    elif exp.parent is not None:
        if runs is None and "init_from" not in overrides:
            raise ConfigError(f"experiment {name} fine-tunes {exp.parent}: give the runs folder (or --init-from)")
        if runs is not None:
            parent = experiment(exp.parent)
            parent_seed = seed if seed in parent.seeds else parent.seeds[0]
            settings["init_from"] = str(run_dir(runs, exp.parent, parent_seed) / exp.parent_file)
    return resolve(method, None, preset, **{**settings, "seed": seed, "core_only": core_only, **overrides})
