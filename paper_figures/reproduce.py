"""Reproduce the paper's figures from committed data and checkpoints.

    .venv/bin/python paper_figures/reproduce.py [--out paper_figures/figures] [--quick]
    .venv/bin/python paper_figures/reproduce.py --recompute [--only PROTOCOL,...] [--controllers C,...]
    .venv/bin/python paper_figures/reproduce.py --retrain --recompute

By default this builds the nominal 1.8 m model, prints its summary, writes its MJCF, and
draws every figure from the CSVs committed in ``paper_figures/data/``: Fig. 1 (the model
at 1.4, 1.8 and 2.2 m), Fig. 2 (torso angle in single support), Fig. 6 (training reward),
Fig. 7 (impact scan), Fig. 8 (stature scan), Fig. 9 (persistent force), Fig. 10 (waypoints)
and the speed-range figure, and renders the tables of ``ablations.md`` from their CSVs.

``--recompute`` first reruns every protocol of ``PROTOCOLS`` from the committed checkpoints
and rewrites its CSV (and its summary JSON in ``data/summaries/``); ``--only`` and
``--controllers`` pick a subset, whose rows replace those of the same controllers in the
CSV. ``--retrain`` first retrains the committed policies, the named experiments of
``research/algos/experiments.py`` (hours on a 2-core CPU), into ``--runs`` (resuming what is
there) and copies them over the committed checkpoints; after the whole chain it writes Fig. 6's
CSVs from those runs (``fig_6.py --collect-runs``: the training and core-only curves, the
evaluations, the chain). ``retrain_state.py`` carries an unfinished chain to another machine.
"""

from __future__ import annotations

import argparse
import csv
import json
import shutil
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent
DATA = ROOT / "data"
sys.path.insert(0, str(ROOT))  # the fig_<n>.py scripts beside this one

STATURES = (1.4, 1.5, 1.6, 1.7, 1.8, 1.9, 2.0, 2.1, 2.2)
PROTOCOLS = {
    # name: (CSV, controllers, what the protocol runs)
    "impact": ("fig_7_impact_scan.csv", ("core-clipped", "raw-core", "global", "local"),
               "32 directions x 6 repeats, 1.8 m"),
    "stature": ("fig_8_stature_scan.csv", ("core-clipped", "global"), "9 statures x 3 directions x 6 repeats"),
    "persistent": ("fig_9_persistent_force.csv", ("core-clipped", "global"), "3 directions x 4 forces x 3 repeats"),
    "waypoints": ("fig_10_waypoints.csv", ("core-clipped", "global"), "4 paths x 3 seeds, heading steered"),
    "speed": ("speed_range.csv", ("core-clipped", "raw-core", "global", "local"), "7 speeds x 6 seeds x 30 s"),
}
"""Every protocol that ``--recompute`` reruns, with its CSV and its controllers."""
def run_protocol(name: str, controller: str, out: Path) -> dict:
    """One protocol for one controller with its committed settings; rows to ``out``."""
    from research.analysis import impact, persistent, speed_range, waypoints

    if name == "impact":
        return impact.impact_scan(controller, 1.8, out=out)
    if name == "stature":
        return impact.stature_scan(controller, STATURES, out=out)
    if name == "persistent":
        return persistent.persistent_force(controller, out=out)
    if name == "waypoints":
        return waypoints.waypoints(controller, out=out, steer=True)
    if name == "speed":
        return speed_range.speed_range(controller, out=out)
    raise ValueError(f"unknown protocol {name!r}; choose from {', '.join(PROTOCOLS)}")


def _merge(csv_path: Path, parts: list[Path], controllers: set[str]) -> None:
    """Rows of ``parts`` replace the rows of their controllers in ``csv_path`` (atomically)."""
    from research.analysis.walking import write_csv

    header, rows = None, []
    if csv_path.exists():
        with csv_path.open() as f:
            reader = csv.reader(f)
            header = next(reader)
            rows = [r for r in reader if r[header.index("controller")] not in controllers]
    for part in parts:
        with part.open() as f:
            reader = csv.reader(f)
            part_header = next(reader)
            if header is not None and part_header != header:
                rows = []  # the columns changed: the old rows cannot be kept
            header = part_header
            rows += list(reader)
    write_csv(csv_path, header, rows)


def recompute(only: list[str], controllers: list[str] | None) -> dict:
    """Rerun the protocols; returns the wall-clock per job and in all (s)."""
    import tempfile

    scratch = Path(tempfile.mkdtemp(prefix="recompute_"))  # parts, until merged into DATA
    (DATA / "summaries").mkdir(exist_ok=True)
    timings, t_all = {}, time.perf_counter()
    for name in only:
        csv_name, ctrls, what = PROTOCOLS[name]
        chosen = [c for c in ctrls if controllers is None or c in controllers]
        parts = []
        for c in chosen:
            print(f"[recompute] {name} ({what}) with {c}", flush=True)
            t0 = time.perf_counter()
            part = scratch / f"{name}_{c}.csv"
            summary = run_protocol(name, c, part)
            summary["out"] = f"paper_figures/data/{csv_name}"
            (DATA / "summaries" / f"{name}_{c}.json").write_text(json.dumps(summary, indent=2) + "\n")
            timings[f"{name}/{c}"] = round(time.perf_counter() - t0, 1)
            parts.append(part)
        if parts:
            _merge(DATA / csv_name, parts, set(chosen))
    shutil.rmtree(scratch, ignore_errors=True)
    timings["this_run"] = round(time.perf_counter() - t_all, 1)
    # Jobs rerun in parts keep their own timings; "total" is the sum over every job.
    clock = DATA / "summaries" / "recompute_wall_clock.json"
    jobs = json.loads(clock.read_text())["jobs_s"] if clock.exists() else {}
    jobs.update({k: v for k, v in timings.items() if k != "this_run"})
    clock.write_text(json.dumps({"jobs_s": jobs, "total_s": round(sum(jobs.values()), 1),
                                 "machine": "2-core CPU; torch on 1 thread (OMP_NUM_THREADS=1), physics on 2"}, indent=2) + "\n")
    return timings


RECIPE_FREE = ("iterations", "init_from", "eval_every", "save_every", "threads", "workers", "ray", "compile",
               "env.threads")
"""TrainConfig fields a run there may differ in from its experiment and still be resumed: a
chain lengthened, a runs folder moved (a resumed run loads its own checkpoint), and how often
it is measured and saved or where it runs (the physics' threads step each env alike:
tests/envs/test_exo_env.py, a batch of n equals n batches of one)."""
CORE_ONLY_FREE = ("bounds",)
"""What a core-only run may differ in besides: its action space (its actions are zero,
``algos.collect``, and a zero residual is the same in every space: tests/test_cli.py)."""


def _check_same_recipe(run_dir: Path, cfg) -> None:
    """Refuse a run folder trained with other settings than ``cfg`` (an older recipe left in
    ``runs``, or restored from ``retrain_state.py``): resuming or skipping it would mix recipes."""
    from research.algos.train import RunError, TrainConfig

    if not (run_dir / "config.json").exists():
        return

    def flat(d: dict, prefix: str = "") -> dict:  # {"env": {"reward": r}} -> {"env.reward": r}
        out = {}
        for k, v in d.items():
            out.update(flat(v, f"{prefix}{k}.") if isinstance(v, dict) else {f"{prefix}{k}": v})
        return out

    there = flat(TrainConfig.from_dict(json.loads((run_dir / "config.json").read_text())).to_dict())
    wanted = flat(cfg.to_dict())
    free = RECIPE_FREE + (CORE_ONLY_FREE if cfg.core_only else ())
    differ = sorted(k for k in wanted.keys() | there.keys()
                    if k not in free and k.split(".")[0] not in free and there.get(k) != wanted.get(k))
    if differ:
        raise RunError(f"{run_dir} was trained with other settings than its experiment ({', '.join(differ)}): "
                       f"move it aside to train it anew")


def retrain(runs: Path, names: list[str] | None = None, wandb_mode: str = "offline") -> None:
    """Train the experiments of ``experiments.CHAIN`` (or ``names``, in chain order) into
    ``runs``: every seed, and each ``baseline`` experiment's core-only runs, with the
    evaluation written every ``eval_every`` iterations; a run already there is resumed to its
    length (a finished one is left). Each committed policy file becomes its first seed's
    ``policy.pt``, the other seeds' beside it as ``NAME_seedS.pt``."""
    from research.algos import experiments
    from research.algos.policy import CHECKPOINT_DIR
    from research.algos.train import read_progress, resume, train
    from research.analysis.training import evaluate_policy_file

    for name in experiments.CHAIN if names is None else [n for n in experiments.CHAIN if n in names]:
        exp = experiments.EXPERIMENTS[name]
        for seed in exp.seeds:
            for core_only in (False, True) if exp.baseline else (False,):
                run_dir = experiments.run_dir(runs, name, seed, core_only)
                cfg = experiments.config(name, seed, runs, core_only=core_only)
                _check_same_recipe(run_dir, cfg)
                done = [r["iteration"] for r in read_progress(run_dir / "progress.csv")]
                print(f"[retrain] {name} seed {seed}{' core-only' if core_only else ''} into {run_dir}", flush=True)
                if done and done[-1] >= cfg.iterations:
                    continue  # finished (a restored one may lack its checkpoint.pt: retrain_state.py)
                if (run_dir / "checkpoint.pt").exists():
                    resume(run_dir, cfg.iterations, wandb_mode=wandb_mode, evaluator=evaluate_policy_file)
                else:
                    if run_dir.exists() and any(run_dir.iterdir()):  # cut before its first checkpoint: nothing to resume
                        aside = run_dir.with_name(f"{run_dir.name}.unsaved-{time.strftime('%Y%m%d-%H%M%S')}")
                        run_dir.rename(aside)
                        print(f"[retrain] {run_dir} stopped before its first checkpoint: moved to {aside}, "
                              "training it anew", flush=True)
                    train(cfg, run_dir, wandb_mode=wandb_mode, evaluator=evaluate_policy_file)
        if exp.checkpoint is not None:
            for seed in exp.seeds:
                target = exp.checkpoint if seed == exp.seeds[0] else exp.checkpoint.replace(".pt", f"_seed{seed}.pt")
                shutil.copy(experiments.run_dir(runs, name, seed) / "policy.pt", CHECKPOINT_DIR / target)


def draw_all(out: Path, quick: bool) -> None:
    from research.cli import model_summary
    from research.envs.mjcf import build_mjcf
    from research.envs.render import save_statures_figure

    out.mkdir(parents=True, exist_ok=True)
    summary = model_summary(1.8)
    print(json.dumps({k: summary[k] for k in ("height_m", "total_mass_kg", "human_mass_kg", "device_mass_kg",
                                              "leg_length_m", "timestep_s", "segments")}, indent=2))
    (out / "exo_biped_1.8m.xml").write_text(build_mjcf(1.8))
    heights = (1.8,) if quick else (1.4, 1.8, 2.2)
    fig = save_statures_figure(out / "fig_1_statures.png", heights_m=heights)
    print(f"wrote {out / 'exo_biped_1.8m.xml'} and {fig}")

    import fig_2
    import fig_6
    import fig_7
    import fig_8
    import fig_9
    import fig_10
    import fig_speed_range

    for name, module in (("fig_2", fig_2), ("fig_6", fig_6), ("fig_7", fig_7), ("fig_8", fig_8), ("fig_9", fig_9),
                         ("fig_10", fig_10), ("fig_speed_range", fig_speed_range)):
        print(f"wrote {module.draw(out / f'{name}.png')}")
    import ablation_table

    print(f"wrote {ablation_table.render()} (the ablation tables)")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=ROOT / "figures", help="output folder")
    parser.add_argument("--quick", action="store_true", help="smallest settings (smoke test)")
    parser.add_argument("--recompute", action="store_true", help="rerun the protocols first (32 min on a 2-core CPU)")
    parser.add_argument("--only", default=",".join(PROTOCOLS), help=f"protocols to rerun, from {', '.join(PROTOCOLS)}")
    parser.add_argument("--controllers", default=None, help="controllers to rerun (default: each protocol's own)")
    parser.add_argument("--retrain", action="store_true", help="retrain the committed policies first (hours)")
    parser.add_argument("--runs", type=Path, default=Path("runs"), help="run dirs of --retrain (default runs/)")
    parser.add_argument("--experiments", default=None, help="with --retrain: these experiments only (comma-separated)")
    args = parser.parse_args(argv)
    only = [p for p in args.only.split(",") if p]
    unknown = [p for p in only if p not in PROTOCOLS]
    if unknown or not only:
        parser.error(f"unknown protocols {unknown}; choose from {', '.join(PROTOCOLS)}")
    if args.experiments is not None:
        from research.algos.experiments import EXPERIMENTS

        bad = [n for n in args.experiments.split(",") if n not in EXPERIMENTS]
        if bad or not args.retrain:
            parser.error(f"--experiments goes with --retrain and names of {', '.join(EXPERIMENTS)}; "
                         f"got {bad or args.experiments}")
    controllers = None if args.controllers is None else [c for c in args.controllers.split(",") if c]
    if controllers is not None:
        from research.analysis.walking import CONTROLLERS

        bad = [c for c in controllers if c not in CONTROLLERS]
        if bad or not controllers:
            parser.error(f"unknown controllers {bad}; choose from {', '.join(CONTROLLERS)}")
    from research.algos.train import RunError

    try:
        if args.retrain:
            retrain(args.runs, None if args.experiments is None else args.experiments.split(","))
            if args.experiments is None:  # the whole chain: Fig. 6's CSVs from its runs
                import fig_6

                print("wrote " + ", ".join(str(p) for p in fig_6.collect_runs(args.runs)), flush=True)
        if args.recompute:
            print(json.dumps(recompute(only, controllers), indent=2))
        draw_all(args.out, args.quick)
    except (FileNotFoundError, RunError) as e:
        print(f"reproduce.py: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
