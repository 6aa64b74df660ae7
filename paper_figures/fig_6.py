"""Fig. 6 of the paper: the average reward per training iteration, local and global methods.

Reads ``paper_figures/data/fig_6_training.csv`` (one row per method, seed and iteration:
``method,seed,iteration,env_steps,mean_step_reward,mean_speed_error_mps,falls``), written from
training runs' ``progress.csv`` by ``paper_figures/fig_6.py --collect RUN_DIR[,RUN_DIR...]``.

The reward is the mean per-step reward of each iteration's collected batch (Eq. 28 with the
speed term of the ``eq28_tracking`` preset): with 32,000-step episodes an iteration of 20 steps
per env rarely ends one, so a per-episode average would be an average over falls. Lines are
the mean over training seeds, shaded between the lowest and highest seed, as in the paper;
the first panel compares the local and global methods trained at 1.8 m (both collect 5,120
env steps per iteration, so the iteration axis is also an env-step axis), the second the
global method's other arms (mixed statures; the extended action space), the third the mean
speed error. The local method's nets do not maximise this reward (``algos.local``): its
curve is the same env reward, measured while they train.

The fourth panel is the committed default's training, its four stages end to end
(``CHAIN_STAGES``: nine statures, then steering, then random pushes, then the actor's std
reset to 0.3; the reward changes with them), from ``data/fig_6_default_chain.csv``, written by
``fig_6.py --collect-chain A0,B0,C0,D0[;A1,B1,C1,D1...]`` (one chain of run dirs per training
seed, in stage order) or ``--collect-runs``, which adds the stages' core-only runs (dashed: the
core alone on the stage's collection, where the experiment has one).

**Beside every curve, what learning adds** (issue 30): runs trained with the named experiments
(``research/algos/experiments.py``, ``reproduce.py --retrain``) also write ``eval.csv`` (the
deterministic policy on fixed trials, ``analysis.training.evaluate``), and the experiments
marked ``baseline`` have a core-only run (zero residual, no update, the same seeds and
collection). ``fig_6.py --collect-runs RUNS`` writes every CSV from such a runs folder: the
training rewards with the core-only runs as ``<method>_core_only``, ``fig_6_eval.csv`` (the
evaluations), and the chain's two files. Where the evaluation files exist, a second row of
panels draws the evaluation's speed error and falls against iterations, the core's own
result on the same trials as a dashed line: a curve that does not leave that line learned
nothing the core does not already do. ``fig_6.py --milestones`` prints, per method and
training seed, the iteration at which its evaluation had made 90% of its final gain on the
core's (``analysis.training.eval_milestone``; the evaluation runs every 50 iterations).
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np
import style

from research.algos.config import migrate

DATA = Path(__file__).resolve().parent / "data" / "fig_6_training.csv"
CHAIN_DATA = DATA.with_name("fig_6_default_chain.csv")
CHAIN_STAGES = ("statures", "steered", "pushes", "explore")
"""The stages of the committed default's chain (``reproduce.py``'s ``RETRAIN``: ``global_sym_*``)."""
EVAL_DATA = DATA.with_name("fig_6_eval.csv")
CHAIN_EVAL_DATA = DATA.with_name("fig_6_default_chain_eval.csv")
FIRST_PANEL = ("local", "global")
COLUMNS = ("method", "seed", "iteration", "env_steps", "mean_step_reward", "mean_speed_error_mps", "falls")
RUN_CHAIN = ("global_sym_statures", "global_sym_steered", "global_sym_pushes", "global_sym_explore")
"""The experiments of the committed default's chain (``CHAIN_STAGES``), in order."""
ABLATION_ARMS = {"local": "local", "global": "global_1.8m_ablation"}
"""Fig. 6's first panel: the local-vs-global ablation's experiments (1.8 m, 1.0 m/s)."""


def collect(run_dirs: list[Path], out: Path = DATA, eval_out: Path | None = None) -> Path:
    """Write the tidy CSV from training runs (their config.json and progress.csv), and with
    ``eval_out`` their eval.csv rows there."""
    rows, evals = [], []
    for d in run_dirs:
        cfg = migrate(json.loads((d / "config.json").read_text()))  # runs of either layout
        method = cfg["method"] or f"gym:{cfg['gym']}"
        if cfg["preset"] != "paper":
            method = f"{method}_{cfg['preset']}"
        if cfg.get("bounds", {}).get("swing_s", 0) > 0:
            method = f"{method}_extended"
        if len(cfg["env"]["heights_m"]) > 1:
            method = f"{method}_mixed_statures"
        if cfg.get("core_only"):
            method = f"{method}_core_only"
        with (d / "progress.csv").open() as f:
            for r in csv.DictReader(f):
                rows.append([method, cfg["seed"], *(r[c] for c in COLUMNS[2:])])
        if eval_out is not None and (d / "eval.csv").exists():
            with (d / "eval.csv").open() as f:
                evals.extend({"method": method, "seed": cfg["seed"], **r} for r in csv.DictReader(f))
    out.parent.mkdir(parents=True, exist_ok=True)
    with out.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(COLUMNS)
        w.writerows(rows)
    if eval_out is not None and evals:
        _write_dicts(eval_out, evals)
    return out


def _write_dicts(path: Path, rows: list[dict]) -> Path:
    with path.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    return path


def collect_runs(runs: Path) -> list[Path]:
    """Every Fig. 6 CSV from a folder of ``reproduce.py --retrain`` runs (``experiments.run_dir``
    names): the ablation's arms with their core-only runs, and the default chain, one chain per
    seed of its final stage (the earlier stages' first seed)."""
    from research.algos import experiments

    dirs = [experiments.run_dir(runs, name, seed, core)
            for name in ABLATION_ARMS.values() for seed in experiments.EXPERIMENTS[name].seeds
            for core in (False, True)]
    dirs = [d for d in dirs if (d / "progress.csv").exists()]
    if not dirs:
        raise FileNotFoundError(f"no ablation runs under {runs} (reproduce.py --retrain writes them)")
    written = [collect(dirs, DATA, EVAL_DATA)]
    first = [experiments.run_dir(runs, n, experiments.EXPERIMENTS[n].seeds[0]) for n in RUN_CHAIN[:-1]]
    final = RUN_CHAIN[-1]
    chains = [[*first, experiments.run_dir(runs, final, s)] for s in experiments.EXPERIMENTS[final].seeds]
    chains = [c for c in chains if all((d / "progress.csv").exists() for d in c)]
    baselines = {stage: [d for s in experiments.EXPERIMENTS[name].seeds
                         if ((d := experiments.run_dir(runs, name, s, True)) / "progress.csv").exists()]
                 for stage, name in zip(CHAIN_STAGES, RUN_CHAIN) if experiments.EXPERIMENTS[name].baseline}
    if chains:
        written.append(collect_chain(chains, baselines={k: v for k, v in baselines.items() if v}))
    return written


def collect_chain(chains: list[list[Path]], out: Path = CHAIN_DATA,
                  baselines: dict[str, list[Path]] | None = None) -> Path:
    """Write the default chain's CSV: per chain, its stages' rows end to end, the iteration and
    env-step counts running on across the stages, the chain named by its final stage's seed
    (the earlier stages may be shared); their eval.csv rows likewise to ``<out>_eval.csv``.
    ``baselines``: per stage, core-only run dirs (zero residual, the stage's collection), written
    as stage ``<stage>_core_only`` at the first chain's iterations of that stage."""
    rows, evals = [], []
    offsets = {}

    def add(stage: str, seed, d: Path, it0: int, steps0: int) -> list[dict]:
        with (d / "progress.csv").open() as f:
            progress = list(csv.DictReader(f))
        for r in progress:
            rows.append([stage, seed, it0 + int(r["iteration"]), steps0 + int(r["env_steps"]),
                         *(r[c] for c in COLUMNS[4:])])
        if (d / "eval.csv").exists():
            with (d / "eval.csv").open() as f:
                evals.extend({**r, "stage": stage, "seed": seed, "iteration": it0 + int(r["iteration"]),
                              "env_steps": steps0 + int(r["env_steps"])} for r in csv.DictReader(f))
        return progress

    for dirs in chains:
        if len(dirs) != len(CHAIN_STAGES):
            raise ValueError(f"a chain is {len(CHAIN_STAGES)} run dirs ({', '.join(CHAIN_STAGES)}), got {len(dirs)}")
        seed = json.loads((dirs[-1] / "config.json").read_text())["seed"]  # the final stage's seed names the chain
        it0 = steps0 = 0
        for stage, d in zip(CHAIN_STAGES, dirs):
            offsets.setdefault(stage, (it0, steps0))
            progress = add(stage, seed, d, it0, steps0)
            it0 += int(progress[-1]["iteration"])
            steps0 += int(progress[-1]["env_steps"])
    for stage, dirs in (baselines or {}).items():
        if stage not in offsets:
            raise ValueError(f"a baseline for stage {stage!r}, which the chain lacks ({', '.join(CHAIN_STAGES)})")
        for d in dirs:
            add(f"{stage}_core_only", json.loads((d / "config.json").read_text())["seed"], d, *offsets[stage])
    with out.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(("stage", *COLUMNS[1:]))
        w.writerows(rows)
    if evals:
        _write_dicts(out.with_name(out.stem + "_eval.csv"), evals)
    return out


def _per_seed(rows: list[dict]) -> tuple[list[int], int, Callable[[str], np.ndarray]]:
    """The rows' training seeds, their common length k, and ``grab(col)``: a (seeds, k) array."""
    seeds = sorted({int(r["seed"]) for r in rows})
    k = min(sum(1 for r in rows if int(r["seed"]) == s) for s in seeds)
    return seeds, k, lambda col: np.array([[float(r[col]) for r in rows if int(r["seed"]) == s][:k] for s in seeds])


def _band(ax, it, v: np.ndarray, color: str, label: str, marker: str | None = None) -> None:
    """The mean over seeds as a line, shaded between the lowest and highest seed; ``marker``
    marks every point too (an evaluation between undefined ones, NaN, is otherwise not drawn)."""
    ax.plot(it, v.mean(0), color=color, label=label, marker=marker, ms=3)
    ax.fill_between(it, v.min(0), v.max(0), color=color, alpha=0.25, lw=0)


def _seeds_label(name: str, seeds) -> str:
    return f"{name} ({len(seeds)} seed{'s' * (len(seeds) > 1)})"


def _draw_chain(ax, path: Path) -> None:
    everything = style.read_rows(path, "fig_6.py --collect-chain ...")
    rows = [r for r in everything if not r["stage"].endswith("_core_only")]
    seeds, k, grab = _per_seed(rows)
    it = grab("iteration")[0]
    _band(ax, it, grab("mean_step_reward"), style.color("global"), _seeds_label("global_sym_*", seeds))
    labelled = False
    for name in CHAIN_STAGES:  # the no-learning baselines: the stage's collection, zero residual
        core = [r for r in everything if r["stage"] == f"{name}_core_only"]
        if core:
            _, _, grab_core = _per_seed(core)
            ax.plot(grab_core("iteration")[0], grab_core("mean_step_reward").mean(0), color=style.color("global"),
                    ls="--", lw=1.0, label=None if labelled else "the core alone (its stage's collection)")
            labelled = True
    stage = [r["stage"] for r in rows if int(r["seed"]) == seeds[0]][:k]
    for name in CHAIN_STAGES:
        idx = [i for i, s in enumerate(stage) if s == name]
        if idx:
            if idx[0] > 0:
                ax.axvline(it[idx[0]] - 0.5, color="0.5", lw=0.8, ls="--")
            ax.text(it[idx[0]], 1.0, f" {name}", transform=ax.get_xaxis_transform(), va="top", fontsize=7)
    ax.set(xlabel="iteration (x 5,120 env steps)", ylabel="average reward per step",
           title="The committed global policy's training")


def load(path: Path = DATA) -> dict[str, dict[str, np.ndarray]]:
    """Per method: iteration (K,), and (seeds, K) arrays of the reward and speed error."""
    if not path.exists():
        raise FileNotFoundError(f"{path} is missing; write it with `fig_6.py --collect RUN_DIR`")
    with path.open() as f:
        rows = list(csv.DictReader(f))
    out = {}
    for method in sorted({r["method"] for r in rows}):
        seeds, _, grab = _per_seed([r for r in rows if r["method"] == method])
        out[method] = {"iteration": grab("iteration")[0], "env_steps": grab("env_steps")[0],
                       "reward": grab("mean_step_reward"), "speed_error": grab("mean_speed_error_mps"),
                       "seeds": np.array(seeds)}
    return out


def _read_optional(path: Path) -> list[dict]:
    if not path.exists():
        return []
    with path.open() as f:
        return list(csv.DictReader(f))


def _eval_panels(ax_speed, ax_falls, rows: list[dict], group: str, title: str,
                 speed_key: str = "eval_speed_error_mps") -> None:
    """The evaluation's speed error (``speed_key``) and falls per ``group`` value (method or
    stage), mean over seeds shaded min-max; a ``*_core_only`` group as the dashed core level."""
    names = sorted({r[group] for r in rows})
    bases = sorted({n.removesuffix("_core_only") for n in names})
    for name in names:
        sub = [r for r in rows if r[group] == name]
        seeds, k, grab = _per_seed(sub)
        if k == 0:
            continue
        it = grab("iteration")[0]
        falls = grab("eval_walk_falls") + grab("eval_push_falls")
        core = name.endswith("_core_only")
        base = name.removesuffix("_core_only")
        color = style.color(base) if base in FIRST_PANEL else f"C{bases.index(base)}"  # a stage and its core alike
        for ax, v in ((ax_speed, grab(speed_key)), (ax_falls, falls)):
            if core and it.min() < it.max():  # its mean level over the iterations it covers
                ax.hlines(float(v.mean()), it.min(), it.max(), color=color, ls="--", lw=1.2,
                          label=f"{base}: the core alone")
            elif core:
                ax.axhline(float(v.mean()), color=color, ls="--", lw=1.2, label=f"{base}: the core alone")
            else:
                _band(ax, it, v, color, _seeds_label(name, seeds), marker="o")
    at = speed_key.removeprefix("eval_speed_error").removesuffix("_mps").strip("_")
    ax_speed.set(xlabel="iteration", ylabel="|speed - command| (m/s)",
                 title=f"{title}: evaluation speed error{f' at {at} m/s' if at else ''}")
    ax_falls.set(xlabel="iteration", ylabel="seeds fallen (of 14)", title=f"{title}: evaluation falls (walk + 300 N)")


def draw(out: Path, path: Path = DATA, chain_path: Path = CHAIN_DATA, eval_path: Path = EVAL_DATA,
         chain_eval_path: Path = CHAIN_EVAL_DATA) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    data = load(path)
    evals, chain_evals = _read_optional(eval_path), _read_optional(chain_eval_path)
    rows = 4 if evals or chain_evals else 2
    fig, axes = plt.subplots(rows, 2, figsize=(12, 3.8 * rows), squeeze=False)
    (ax1, ax2), (ax3, ax4) = axes[0], axes[1]
    colors = iter(["#9467bd", "#ff7f0e", "#8c564b", "#17becf", "#7f7f7f", "#bcbd22"])
    drawn = {}
    for method, d in data.items():
        it = d["iteration"]
        base = method.removesuffix("_core_only")
        color = drawn.get(base) or (style.color(base) if base in FIRST_PANEL else next(colors))
        drawn[base] = color
        first = ax1 if base in FIRST_PANEL else ax2
        for ax, key in ((first, "reward"), (ax3, "speed_error")):
            if method.endswith("_core_only"):  # the no-learning baseline: the same collection, zero residual
                ax.plot(it, d[key].mean(0), color=color, ls="--", lw=1.0, label=f"{base}: core alone")
            else:
                _band(ax, it, d[key], color, _seeds_label(method, d["seeds"]))
    local = data.get("local")
    if local is not None:  # the local method's foot-placement blocks (schedule_block 25: 1-25, 51-75, ...)
        block = 25
        for start in range(0, int(local["iteration"][-1]), 2 * block):
            ax1.axvspan(start, start + block, color="0.9", lw=0, zorder=0,
                        label="local: foot-placement net training" if start == 0 else None)
    ax1.set(xlabel="iteration (x 5,120 env steps)", ylabel="average reward per step",
            title="Local vs global, trained at 1.8 m (Fig. 6)")
    ax2.set(xlabel="iteration", ylabel="average reward per step", title="Global: other arms")
    ax3.set(xlabel="iteration", ylabel="|speed - target| (m/s)", title="Speed error during training")
    _draw_chain(ax4, chain_path)
    if rows == 4:
        # the ablation trains at 1.0 m/s: its error there (at 0.7 and 1.3 m/s its policies may fall)
        _eval_panels(axes[2][0], axes[3][0], evals, "method", "Local vs global", "eval_speed_error_1.0_mps")
        _eval_panels(axes[2][1], axes[3][1], chain_evals, "stage", "The committed chain")
    for ax in axes.flat:
        ax.grid(alpha=0.3)
        if ax.lines:
            ax.legend(loc="upper right" if ax is ax3 else "best", fontsize=7)
        else:
            ax.text(0.5, 0.5, "no runs collected yet\n(reproduce.py --retrain, then fig_6.py --collect-runs)",
                    transform=ax.transAxes, ha="center", va="center", fontsize=8, color="0.4")
    fig.tight_layout()
    out = style.save(fig, out)
    plt.close(fig)
    return out


MILESTONE_KEYS = ("eval_speed_error_1.0_mps", "eval_push_falls")
"""The evaluation metrics of the milestone table: the speed error at 1.0 m/s (the ablation
trains at 1.0 m/s; the 1.3 m/s error is undefined where both evaluation seeds fell) and the
falls of the 8 pushed seeds."""


def milestone_table(eval_path: Path = EVAL_DATA, keys: tuple[str, ...] = MILESTONE_KEYS) -> str:
    """A markdown table of ``training.eval_milestone`` per method of ``eval_path`` (against its
    ``*_core_only`` rows) and metric: the iteration of each training seed, and the final value
    beside the core's."""
    from research.analysis.training import eval_milestone

    rows = _read_optional(eval_path)
    if not rows:
        raise FileNotFoundError(f"no evaluations in {eval_path} (fig_6.py --collect-runs RUNS writes them)")
    for r in rows:
        r.update({k: (int(r[k]) if k in ("iteration", "env_steps") else float(r[k])) for k in ("iteration", "env_steps",
                                                                                            *keys)})
    methods = sorted({r["method"] for r in rows if not r["method"].endswith("_core_only")})
    lines = ["| method | metric | the core | final, per seed | milestone iteration, per seed |",
             "| --- | --- | --- | --- | --- |"]
    for method in methods:
        core = [r for r in rows if r["method"] == f"{method}_core_only"]
        if not core:
            continue
        for key in keys:
            got = {seed: eval_milestone([r for r in rows if r["method"] == method and int(r["seed"]) == seed], core, key)
                   for seed in sorted({int(r["seed"]) for r in rows if r["method"] == method})}
            finals = " / ".join(f"{m['final']:g}" for m in got.values())
            its = " / ".join("never" if m["iteration"] is None else str(m["iteration"]) for m in got.values())
            lines.append(f"| {method} (seeds {', '.join(map(str, got))}) | {key} | {next(iter(got.values()))['core']:g} "
                         f"| {finals} | {its} |")
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--collect", help="comma-separated training run dirs to write the CSV from")
    parser.add_argument("--collect-runs", type=Path, metavar="RUNS",
                        help="a reproduce.py --retrain runs folder: write every CSV (rewards, evaluations, chain)")
    parser.add_argument("--collect-chain",
                        help="the default chain's run dirs: A,B,C,D per training seed, seeds ';'-separated")
    parser.add_argument("--out", type=Path, default=Path(__file__).resolve().parent / "figures" / "fig_6.png")
    parser.add_argument("--milestones", action="store_true",
                        help="print the evaluation milestones of the collected runs as a markdown table, and stop")
    args = parser.parse_args(argv)
    if args.milestones:
        try:
            print(milestone_table())
        except FileNotFoundError as e:
            parser.error(str(e))
        return 0
    if args.collect:
        print(f"wrote {collect([Path(p) for p in args.collect.split(',')])}")
    if args.collect_runs:
        try:
            print("wrote " + ", ".join(str(p) for p in collect_runs(args.collect_runs)))
        except FileNotFoundError as e:
            parser.error(str(e))
    if args.collect_chain:
        chains = [[Path(p) for p in chain.split(",")] for chain in args.collect_chain.split(";") if chain]
        try:
            print(f"wrote {collect_chain(chains)}")
        except (ValueError, FileNotFoundError) as e:  # a wrong chain, or a run dir without its files
            parser.error(str(e))
    print(f"wrote {draw(args.out)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
