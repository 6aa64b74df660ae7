"""The trial commands: ``walk``, ``push`` and the stress-test protocols of Figs. 7-10, whose
flags are the fields of their configs (``research.analysis.configs``), and ``report``,
``compare`` and ``ablate``, which run those protocols for one controller or many runs.

A command checks its config (``validate``), its checkpoint and its output folders before it
imports the simulation; a bad value exits 2 with one line."""

from __future__ import annotations

import argparse
import dataclasses
import importlib

from research.analysis import configs
from research.analysis.controllers import check_controller
from research.cli.args import arm, check_checkpoint, check_output, height, positive_int, print_result
from research.configs import add_flags, from_flags

PROTOCOLS = {
    "walk": (configs.WalkConfig, "research.analysis.walking:walk", "walk a controller; print gait metrics"),
    "push": (configs.PushConfig, "research.analysis.walking:push",
             "push the walking biped once per seed; print how many walked on"),
    "impact-scan": (configs.ImpactScanConfig, "research.analysis.impact:impact_scan",
                    "Fig. 7: escalate 0.1 s impacts in every direction until the biped falls"),
    "stature-scan": (configs.StatureScanConfig, "research.analysis.impact:stature_scan",
                     "Fig. 8: forward, rearward and lateral impact scans at every stature"),
    "persistent-force": (configs.PersistentForceConfig, "research.analysis.persistent:persistent_force",
                         "Fig. 9: a constant force for 20 s; survival, speed change, recovery"),
    "waypoints": (configs.WaypointsConfig, "research.analysis.waypoints:waypoints",
                  "Fig. 10: follow a waypoint path; static error, mean error and lag"),
    "speed-range": (configs.SpeedRangeConfig, "research.analysis.speed_range:speed_range",
                    "commanded vs walked speed, 0.7-1.3 m/s"),
}
"""Command -> (its config, the function that runs it, its one-line help)."""
OUTPUT_FIELDS = ("out", "log", "video")
"""Config fields that name files the command writes: their folders are checked first."""


def add_parsers(sub) -> None:
    for name, (config, _, helptext) in PROTOCOLS.items():
        p = sub.add_parser(name, help=helptext, description=config.__doc__.split("\n\n")[0].strip())
        add_flags(p, config)
        p.add_argument("--no-progress", action="store_true", help="no progress bar")
        p.add_argument("--json", action="store_true", help="print the result as JSON")
        p.set_defaults(func=cmd_protocol, parser=p, command=name)
    add_report_parsers(sub)


def cmd_protocol(args: argparse.Namespace) -> int:
    config, target, _ = PROTOCOLS[args.command]
    cfg = from_flags(config, args)
    try:
        cfg.validate()
    except ValueError as e:
        args.parser.error(str(e))
    check_checkpoint(args.parser, cfg.controller, cfg.checkpoint)
    for name in OUTPUT_FIELDS:
        if any(f.name == name for f in dataclasses.fields(cfg)):
            check_output(args.parser, getattr(cfg, name))
    module, function = target.split(":")
    run = getattr(importlib.import_module(module), function)
    return print_result(args, run(cfg, progress=not args.no_progress))


def controller(text: str) -> str:
    try:
        return check_controller(text)
    except ValueError as e:
        raise argparse.ArgumentTypeError(str(e)) from None


def add_report_parsers(sub) -> None:
    p = sub.add_parser("report", help="one controller through the impact scan, speed range, persistent force and "
                                      "waypoints, beside the committed ones (report.md, report.png, CSVs)")
    p.add_argument("--controller", type=controller, required=True,
                   help="core-clipped, raw-core, global, local, or your own MODULE:FACTORY (research/control/custom.py)")
    p.add_argument("--checkpoint", help="policy file of a learned controller (default: the committed one)")
    p.add_argument("--out-dir", required=True, help="a new (or empty) folder for the report")
    p.add_argument("--preset", choices=("quick", "full"), default="quick",
                   help="quick: small protocols, 3-5 min on 2 cores; full: the committed figures' sizes (default quick)")
    p.add_argument("--height", type=height, default=1.8, help="stature in m (default 1.8)")
    p.add_argument("--seed", type=int, default=0, help="first seed (default 0)")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.set_defaults(func=cmd_report, parser=p)

    p = sub.add_parser("compare", help="several `research report` folders side by side (PREFIX.md and PREFIX.png)")
    p.add_argument("reports", nargs="+", help="report folders (each with a report.json)")
    p.add_argument("--out", required=True, help="output prefix: writes PREFIX.md and PREFIX.png")
    p.add_argument("--no-committed", action="store_true", help="leave out the committed core-clipped and global")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.set_defaults(func=cmd_compare, parser=p)

    p = sub.add_parser("ablate", help="train-run arms measured alike (local vs global, action space, statures, "
                                      "push training)")
    p.add_argument("ablation", choices=("local-vs-global", "action-space", "statures", "push-training"))
    p.add_argument("--arm", type=arm, action="append", default=[], metavar="NAME=RUN_DIR[,RUN_DIR...]",
                   help="an arm: its training runs (one per seed); repeat for each arm")
    p.add_argument("--iteration", type=positive_int, default=None,
                   help="take every run's policy at this iteration (policies/iter_K.pt; default: the final one)")
    p.add_argument("--out", help="tidy CSV, one row per run and metric")
    p.add_argument("--json", action="store_true", help="print the per-arm summary as JSON")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_ablate, parser=p)


def cmd_report(args: argparse.Namespace) -> int:
    check_checkpoint(args.parser, args.controller, args.checkpoint)
    from research.analysis.report import ReportError, run_report

    try:  # run_report refuses a folder in use, or one it cannot write beside, before any work
        result = run_report(args.controller, args.out_dir, args.preset, args.height, args.seed, args.checkpoint,
                            progress=not args.no_progress)
    except ReportError as e:
        args.parser.error(str(e))
    return print_result(args, result)


def cmd_compare(args: argparse.Namespace) -> int:
    from research.analysis.report import ReportError, compare

    try:  # compare reads every report.json before it writes anything
        return print_result(args, compare(args.reports, args.out, baselines=not args.no_committed))
    except ReportError as e:
        args.parser.error(str(e))


def cmd_ablate(args: argparse.Namespace) -> int:
    check_output(args.parser, args.out)
    from research.analysis.ablations import AblationError, run_ablation, summarize, write_rows

    try:
        rows = run_ablation(args.ablation, dict(args.arm), args.iteration, progress=not args.no_progress)
    except AblationError as e:
        args.parser.error(str(e))
    if args.out:
        write_rows(args.out, rows)
    return print_result(args, summarize(rows))
