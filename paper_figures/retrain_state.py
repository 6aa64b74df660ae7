"""Carry a ``reproduce.py --retrain`` chain from one machine to the next through git.

    .venv/bin/python paper_figures/retrain_state.py save [--runs runs] [--to paper_figures/data/retrain_state]
    .venv/bin/python paper_figures/retrain_state.py restore [--from paper_figures/data/retrain_state] [--runs runs]

The chain takes longer than a working session on a 2-core CPU, and a run folder does not
outlive its machine. ``save`` copies what the chain needs to go on into a folder that can be
committed: every run's config, CSVs, id files and ``policy.pt`` (not a core-only run's: it is
the untrained actor), and a ``checkpoint.pt`` (11 MB: actor, critic, Adam, env state) only
where the chain still needs it, that is for a run not yet finished and for a finished parent
whose child (fine-tuned from its ``checkpoint.pt``) has not started. wandb's offline folders stay behind (a resumed run opens a new one under the same id).
``restore`` copies the folder back into the runs folder; ``reproduce.py --retrain`` then
resumes the unfinished run and leaves the finished ones.
"""

from __future__ import annotations

import argparse
import shutil
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent
STATE = ROOT / "data" / "retrain_state"
KEPT = ("config.json", "progress.csv", "eval.csv", "git.txt", "wandb_id.txt", "policy.pt")
"""The files of a run that are always carried (checkpoint.pt only where needed)."""


def _finished(run_dir: Path, iterations: int) -> bool:
    from research.algos.train import read_progress

    done = [r["iteration"] for r in read_progress(run_dir / "progress.csv")]
    return bool(done) and done[-1] >= iterations


def needed_checkpoints(runs: Path) -> set[Path]:
    """The run folders under ``runs`` whose checkpoint.pt the chain still needs."""
    from research.algos import experiments

    needed = set()
    for name in experiments.CHAIN:
        exp = experiments.EXPERIMENTS[name]
        for seed in exp.seeds:
            for core_only in (False, True) if exp.baseline else (False,):
                run_dir = experiments.run_dir(runs, name, seed, core_only)
                if (run_dir / "checkpoint.pt").exists() and not _finished(
                        run_dir, experiments.config(name, seed, runs, core_only=core_only).iterations):
                    needed.add(run_dir)
        if exp.parent is not None and exp.parent_file == "checkpoint.pt":
            parent = experiments.EXPERIMENTS[exp.parent]
            for seed in exp.seeds:
                if not (experiments.run_dir(runs, name, seed) / "progress.csv").exists():
                    needed.add(experiments.run_dir(runs, exp.parent, seed if seed in parent.seeds else parent.seeds[0]))
    return needed


def save(runs: Path, to: Path) -> list[Path]:
    """Replace ``to`` with the chain's state under ``runs``; returns the files written."""
    runs, to = Path(runs), Path(to)
    if not runs.is_dir():
        raise FileNotFoundError(f"no runs folder at {runs}")
    from research.algos import experiments

    keep_ckpt = needed_checkpoints(runs)
    core_only = {experiments.run_dir(runs, name, seed, True).name for name, exp in experiments.EXPERIMENTS.items()
                 if exp.baseline for seed in exp.seeds}
    staging = to.with_name(to.name + ".partial")
    shutil.rmtree(staging, ignore_errors=True)
    written = []
    for run_dir in sorted(p for p in runs.iterdir() if (p / "config.json").exists()):
        # checkpoint.pt first: a run still training writes its CSVs after its checkpoint, so the
        # copied CSVs reach at least the copied checkpoint's iteration (a resume cuts what is past it)
        names = (("checkpoint.pt",) if run_dir in keep_ckpt else ()) + KEPT
        if run_dir.name in core_only:  # its policy.pt is the untrained actor the baseline never used
            names = tuple(n for n in names if n != "policy.pt")
        for name in names:
            if (run_dir / name).exists():
                (staging / run_dir.name).mkdir(parents=True, exist_ok=True)
                shutil.copy2(run_dir / name, staging / run_dir.name / name)
                written.append(to / run_dir.name / name)
    staging.mkdir(parents=True, exist_ok=True)
    shutil.rmtree(to, ignore_errors=True)
    staging.rename(to)  # all or nothing: a cut save leaves the previous state whole
    return written


def restore(frm: Path, runs: Path) -> list[Path]:
    """Copy the saved state into ``runs``; a run already there with more iterations is kept."""
    from research.algos.train import read_progress

    frm, runs = Path(frm), Path(runs)
    if not frm.is_dir():
        raise FileNotFoundError(f"no saved retrain state at {frm}")
    written = []
    for saved in sorted(p for p in frm.iterdir() if p.is_dir()):
        here = runs / saved.name
        ours = [r["iteration"] for r in read_progress(here / "progress.csv")]
        theirs = [r["iteration"] for r in read_progress(saved / "progress.csv")]
        if ours and (not theirs or ours[-1] >= theirs[-1]):
            continue
        shutil.rmtree(here, ignore_errors=True)
        shutil.copytree(saved, here)
        written.append(here)
    return written


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    s = sub.add_parser("save", help="copy the chain's state out of the runs folder")
    s.add_argument("--runs", type=Path, default=Path("runs"))
    s.add_argument("--to", type=Path, default=STATE)
    r = sub.add_parser("restore", help="copy a saved state into the runs folder")
    r.add_argument("--from", dest="frm", type=Path, default=STATE)
    r.add_argument("--runs", type=Path, default=Path("runs"))
    args = parser.parse_args(argv)
    try:
        if args.command == "save":
            files = save(args.runs, args.to)
            size = sum(f.stat().st_size for f in files) / 1e6
            print(f"saved {len(files)} files ({size:.1f} MB) of {args.runs} to {args.to}")
        else:
            dirs = restore(args.frm, args.runs)
            print(f"restored {len(dirs)} runs into {args.runs}: {', '.join(d.name for d in dirs) or 'none newer'}")
    except FileNotFoundError as e:
        print(f"retrain_state.py: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
