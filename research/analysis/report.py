"""One controller through the stress tests of Sec. 6, beside the paper's controllers.

``research report --controller C --out-dir DIR`` runs, for any controller (a core one, a
learned one, or your own ``MODULE:FACTORY``), the impact scan (Fig. 7), the speed range, the
persistent force (Fig. 9), the waypoint paths (Fig. 10) and the stature scan (Fig. 8), with
the protocols' own code, and writes into DIR:

    impact.csv, speed_range.csv, persistent_force.csv, waypoints.csv, stature_scan.csv
                   the protocols' tidy CSVs
    report.json    every protocol's summary, the headline numbers, the settings, the wall-clock
    report.md      the headline numbers beside the committed core-clipped and global policy
    report.png     six panels: impacts by direction, walked against commanded speed, the
                   persistent forces survived, the waypoint errors, impacts by stature, the
                   statures walked; the committed two dashed or coloured

The committed numbers come from ``paper_figures/data/summaries`` (the full protocols, from
``reproduce.py --recompute``). ``quick`` runs smaller versions of the protocols (11
directions × 2 repeats, 3 speeds × 2 seeds × 15 s, 2 forces × 1 repeat, 1 seed per path, 3
statures × 3 directions × 1 repeat): a first look in a few minutes of a 2-core CPU, not a
number to compare closely with the committed ones. ``full`` has the committed figures' sizes.

The waypoints are walked with the heading steered towards the target (``--steer``) where
the controller's state is the core's; a controller with a state of its own walks them
unsteered, as it is.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch

from research.analysis import impact, persistent, speed_range, waypoints
from research.analysis.configs import (ImpactScanConfig, PersistentForceConfig, SpeedRangeConfig, StatureScanConfig,
                                       WaypointsConfig, direction_range)
from research.control.custom import NotSteerableError
from research.envs.commands import PATHS

SUMMARIES = Path(__file__).resolve().parents[2] / "paper_figures" / "data" / "summaries"
BASELINES = ("core-clipped", "global")
"""The committed controllers a report is drawn beside."""
PRESETS = {
    "full": dict(directions_rad=direction_range(-np.pi / 2, np.pi / 2, 0.1), impact_repeats=6,
                 speeds=(0.7, 0.8, 0.9, 1.0, 1.1, 1.2, 1.3), speed_seeds=6, speed_seconds=30.0,
                 forces_n=(10.0, 20.0, 30.0, 40.0), force_repeats=3, paths=PATHS, path_seeds=3,
                 statures_m=(1.4, 1.5, 1.6, 1.7, 1.8, 1.9, 2.0, 2.1, 2.2), stature_repeats=6),
    "quick": dict(directions_rad=direction_range(-np.pi / 2, np.pi / 2, 0.3), impact_repeats=2,
                  speeds=(0.7, 1.0, 1.3), speed_seeds=2, speed_seconds=15.0, forces_n=(20.0, 40.0), force_repeats=1,
                  paths=PATHS, path_seeds=1, statures_m=(1.4, 1.8, 2.2), stature_repeats=1),
}
"""Protocol sizes: ``full`` as the committed figures, ``quick`` for a first look (a preset
without ``statures_m`` runs no stature scan)."""
GOAL_N = 300.0
BASELINE_COLORS = {"core-clipped": "#1f77b4", "global": "#d62728"}
COMPARE_COLORS = ("k", "#9467bd", "#ff7f0e", "#2ca02c", "#8c564b", "#e377c2")


class ReportError(Exception):
    """Bad report settings (an unknown preset, an output folder already in use)."""


def headline(summaries: dict) -> dict:
    """The numbers a reader compares first, from the protocol summaries."""
    out = {}
    if "impact" in summaries:
        dirs = summaries["impact"]["directions"]
        means = [d["mean_n"] for d in dirs]
        weakest = dirs[int(np.argmin(means))]
        out.update(impact_mean_n=round(float(np.mean(means)), 1), impact_weakest_n=weakest["mean_n"],
                   impact_weakest_direction_rad=weakest["direction_rad"],
                   impact_directions_at_goal=f"{sum(m >= GOAL_N for m in means)} of {len(means)}")
    if "speed" in summaries:
        out["speed_walked_mps"] = {f"{s['speed_cmd_mps']:g}": None if s.get("mean_speed_mps") is None
                                   else round(s["mean_speed_mps"], 3) for s in summaries["speed"]["speeds"]}
        out["speed_falls"] = int(sum(s["falls"] for s in summaries["speed"]["speeds"]))
    if "persistent" in summaries:
        survived = {}
        for r in summaries["persistent"]["results"]:
            if r["survived"] == r["trials"]:
                survived[r["direction"]] = max(survived.get(r["direction"], 0.0), r["force_n"])
            else:
                survived.setdefault(r["direction"], 0.0)
        out["persistent_survived_n"] = survived
    if "stature" in summaries:
        st = summaries["stature"]["statures"]
        out["stature_walked_unpushed"] = {f"{e['height_m']:g}": f"{e['walked_unpushed']} of {e['trials']}" for e in st}
        out["stature_range_n"] = {d: [min(e[d]["mean_n"] for e in st), max(e[d]["mean_n"] for e in st)]
                                  for d in ("forward", "rearward", "lateral")}
    if "waypoints" in summaries:
        out["waypoint_static_error_m"] = {p["path"]: p["static_error_m"] for p in summaries["waypoints"]["paths"]}
        out["waypoint_falls"] = int(sum(p["falls"] for p in summaries["waypoints"]["paths"]))
    return out


def committed_summaries(controller: str) -> dict:
    """The committed protocol summaries of a baseline controller (those that exist)."""
    out = {}
    for key in ("impact", "speed", "persistent", "waypoints", "stature"):
        path = SUMMARIES / f"{key}_{controller}.json"
        if path.exists():
            out[key] = json.loads(path.read_text())
    return out


def protocol_configs(controller: str, preset: dict, out_dir: Path, height_m: float = 1.8, seed0: int = 0,
                     checkpoint=None) -> list[tuple]:
    """(name, protocol function, its config) of every protocol of a ``PRESETS`` entry, their
    CSVs into ``out_dir``; the waypoints steered (``run_report`` walks them unsteered where
    the controller cannot be steered)."""
    common = dict(controller=controller, seed0=seed0, checkpoint=None if checkpoint is None else str(checkpoint))
    out = [
        ("impact", impact.impact_scan,
         ImpactScanConfig(height_m=height_m, directions_rad=tuple(preset["directions_rad"]),
                          repeats=preset["impact_repeats"], out=str(out_dir / "impact.csv"), **common)),
        ("speed", speed_range.speed_range,
         SpeedRangeConfig(height_m=height_m, speeds_mps=tuple(preset["speeds"]), seeds=preset["speed_seeds"],
                          seconds=preset["speed_seconds"], out=str(out_dir / "speed_range.csv"), **common)),
        ("persistent", persistent.persistent_force,
         PersistentForceConfig(height_m=height_m, forces_n=tuple(preset["forces_n"]), repeats=preset["force_repeats"],
                               out=str(out_dir / "persistent_force.csv"), **common)),
        ("waypoints", waypoints.waypoints,
         WaypointsConfig(height_m=height_m, paths=tuple(preset["paths"]), seeds=preset["path_seeds"], steer=True,
                         out=str(out_dir / "waypoints.csv"), **common)),
    ]
    if preset.get("statures_m"):
        out.append(("stature", impact.stature_scan,
                    StatureScanConfig(heights_m=tuple(preset["statures_m"]), repeats=preset["stature_repeats"],
                                      out=str(out_dir / "stature_scan.csv"), **common)))
    return out


def run_report(controller: str, out_dir, preset: str = "quick", height_m: float = 1.8, seed0: int = 0,
               checkpoint=None, progress: bool = True) -> dict:
    """Every protocol of the preset for ``controller``; the outputs appear in ``out_dir`` only
    once all of them ran (written to a temporary folder beside it, then moved)."""
    if preset not in PRESETS:
        raise ReportError(f"unknown report preset {preset!r}; choose one of {', '.join(PRESETS)}")
    out_dir = Path(out_dir)
    if out_dir.exists() and (not out_dir.is_dir() or any(out_dir.iterdir())):
        raise ReportError(f"{out_dir} already exists and is not an empty folder; name a new one")
    cfg = PRESETS[preset]
    try:
        out_dir.parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=f".{out_dir.name}.", dir=out_dir.parent))
    except OSError as e:
        raise ReportError(f"cannot write beside {out_dir}: {e.strerror}") from None
    try:
        summaries, wall = {}, {}

        def timed(name, protocol, config):
            t0 = time.perf_counter()
            summaries[name] = protocol(config, progress=progress)
            wall[name] = time.perf_counter() - t0

        for name, protocol, config in protocol_configs(controller, cfg, tmp, height_m, seed0, checkpoint):
            try:
                timed(name, protocol, config)
            except NotSteerableError:  # the steered waypoints, and a state of its own: walked as it is, unsteered
                timed(name, protocol, replace(config, steer=False))
        for summary in summaries.values():  # where the CSVs will be
            if summary.get("out"):
                summary["out"] = str(out_dir / Path(summary["out"]).name)
        baselines = {b: committed_summaries(b) for b in BASELINES}
        report = {"controller": controller, "checkpoint": None if checkpoint is None else str(checkpoint),
                  "preset": preset, "settings": {k: list(v) if isinstance(v, tuple) else v for k, v in cfg.items()},
                  "height_m": height_m, "seed0": seed0, "torch_threads": torch.get_num_threads(),
                  "headline": headline(summaries),
                  "baselines": {b: headline(s) for b, s in baselines.items()},
                  "wall_s": {k: round(v, 1) for k, v in wall.items()}, "summaries": summaries}
        (tmp / "report.json").write_text(json.dumps(report, indent=2) + "\n")
        (tmp / "report.md").write_text(markdown(report))
        draw(summaries, baselines, controller, tmp / "report.png")
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    _move_into_place(tmp, out_dir)
    return {k: v for k, v in report.items() if k != "summaries"} | {"out_dir": str(out_dir)}


def _move_into_place(tmp: Path, out_dir: Path) -> None:
    """The finished report from ``tmp`` to ``out_dir`` (new, or an empty folder), with the
    permissions of a folder made now; on failure the finished report stays in ``tmp``."""
    umask = os.umask(0)
    os.umask(umask)
    try:
        tmp.chmod(0o777 & ~umask)
        if out_dir.is_dir():  # empty (checked before the run): fill it, keep the folder itself
            for f in tmp.iterdir():
                f.replace(out_dir / f.name)
            tmp.rmdir()
        else:
            tmp.rename(out_dir)
    except OSError as e:
        raise ReportError(f"the report is complete in {tmp} but could not be moved to {out_dir}: {e}") from None


def _fmt(v, keyed: bool = False) -> str:
    if v is None:
        return "fell"
    if isinstance(v, dict):
        return (", " if keyed else " / ").join(f"{k}: {_fmt(x)}" if keyed else _fmt(x) for k, x in v.items())
    if isinstance(v, list):
        return "-".join(_fmt(x) for x in v)
    return f"{v:g}" if isinstance(v, (int, float)) else str(v)


ROWS = (("impact: mean over directions (N)", "impact_mean_n"), ("impact: weakest direction (N)", "impact_weakest_n"),
        ("impact: weakest at (rad)", "impact_weakest_direction_rad"),
        (f"impact: directions >= {GOAL_N:g} N", "impact_directions_at_goal"),
        ("speed walked (command: m/s)", "speed_walked_mps"), ("speed-range falls", "speed_falls"),
        ("persistent force survived by all repeats, forward / rearward / lateral (N)", "persistent_survived_n"),
        ("waypoint static error, step / low / medium / high (m)", "waypoint_static_error_m"),
        ("waypoint falls", "waypoint_falls"),
        ("stature scan: mean force, lowest-highest over the statures, forward / rearward / lateral (N)",
         "stature_range_n"), ("stature scan: walked to the first impact (stature: trials)", "stature_walked_unpushed"))
"""The headline table's rows: (title, ``headline`` key)."""


def table(columns, headlines) -> list[str]:
    """Markdown lines of the headline table, one column per (name, headline)."""
    lines = ["| | " + " | ".join(columns) + " |", "| --- |" + " --- |" * len(columns)]
    for title, key in ROWS:
        keyed = key in ("speed_walked_mps", "stature_walked_unpushed")
        lines.append(f"| {title} | " + " | ".join(_fmt(h[key], keyed=keyed) if key in h else "—" for h in headlines)
                     + " |")
    return lines


def markdown(report: dict) -> str:
    """The headline table: this controller beside the committed ones."""
    cols = [f"{report['controller']} (this run)", *(f"{b} (committed)" for b in report["baselines"])]
    heads = [report["headline"], *report["baselines"].values()]
    speeds = "/".join(f"{s:g}" for s in report["settings"]["speeds"])
    lines = [f"# Stress tests: {report['controller']}", "",
             f"Preset `{report['preset']}`, {report['height_m']} m, first seed {report['seed0']}, "
             f"{report.get('torch_threads', '?')} torch threads (single trials differ between thread counts); the committed "
             f"controllers from `paper_figures/data/summaries` (full protocols). This run's commands: {speeds} m/s. "
             "A speed of 'fell' means every seed fell."
             + ("" if report.get("summaries", {}).get("waypoints", {}).get("steer", True) else
                " The waypoints were walked unsteered (the controller's state is its own); the committed "
                "controllers' were steered."), "", *table(cols, heads)]
    lines += ["", "Wall-clock (s): " + ", ".join(f"{k} {v}" for k, v in report["wall_s"].items()), ""]
    return "\n".join(lines)


def compare(report_dirs, out_prefix, baselines: bool = True) -> dict:
    """Several reports side by side: ``out_prefix``.md (the headline table) and .png (the
    panels, one colour per report, the committed controllers dashed). Returns the paths."""
    reports = []
    for d in report_dirs:
        path = Path(d) / "report.json"
        if not path.is_file():
            raise ReportError(f"no report.json in {d}; write one with `research report`")
        reports.append((Path(d), json.loads(path.read_text())))
    names = [f"{r['controller']} ({d.name}, {r['preset']})" for d, r in reports]
    runs = [(n, r["summaries"], COMPARE_COLORS[i % len(COMPARE_COLORS)], True) for i, (n, (_, r)) in
            enumerate(zip(names, reports))]
    committed = {b: committed_summaries(b) for b in BASELINES} if baselines else {}
    runs += [(f"{b} (committed)", s, BASELINE_COLORS.get(b, "#9467bd"), False) for b, s in committed.items()]
    out_prefix = Path(out_prefix)
    try:
        out_prefix.parent.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise ReportError(f"cannot write {out_prefix}: {e.strerror}") from None
    md = ["# Stress tests side by side", "", *table([n for n, *_ in runs],
                                                     [headline(s) for _, s, *_ in runs]), ""]
    md_path, png_path = Path(f"{out_prefix}.md"), Path(f"{out_prefix}.png")  # a dotted prefix stays whole
    md_path.write_text("\n".join(md))
    draw_runs(runs, "the stress tests of Sec. 6, side by side", png_path)
    return {"markdown": str(md_path), "figure": str(png_path), "reports": [str(d) for d, _ in reports]}


def draw(summaries: dict, baselines: dict, controller: str, path: Path) -> None:
    """The six panels of ``report.png``: this run in black, the committed controllers coloured."""
    runs = [(f"{controller} (this run)", summaries, "k", True)]
    runs += [(f"{b} (committed)", s, BASELINE_COLORS.get(b, "#9467bd"), False) for b, s in baselines.items()]
    draw_runs(runs, f"{controller}: the stress tests of Sec. 6 beside the committed controllers", path)


def draw_runs(runs, title: str, path: Path) -> None:
    """Six panels, one entry per run: (label, protocol summaries, colour, solid or dashed)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    width = 0.8 / len(runs)
    fig, axes = plt.subplots(2, 3, figsize=(15, 7))
    ax = axes[0, 0]
    for name, s, c, mine in runs:
        if "impact" in s:
            d = s["impact"]["directions"]
            x = [e["direction_rad"] for e in d]
            ax.plot(x, [e["mean_n"] for e in d], "-o" if mine else "--", ms=3, color=c, label=name)
            if mine:
                ax.fill_between(x, [e["min_n"] for e in d], [e["max_n"] for e in d], color=c, alpha=0.15, lw=0)
    ax.axhline(GOAL_N, color="0.5", lw=0.8, ls=":")
    ax.set(xlabel="direction (rad): -pi/2 rearward, 0 lateral, +pi/2 forward",
           ylabel="largest 0.1 s impact survived (N)", title="impact scan (Fig. 7), mean and min-max")
    ax.legend()
    ax = axes[0, 1]
    for name, s, c, mine in runs:
        if "speed" in s:
            sp = s["speed"]["speeds"]
            ax.plot([e["speed_cmd_mps"] for e in sp], [e.get("mean_speed_mps") or np.nan for e in sp],
                    "-o" if mine else "--", ms=3, color=c, label=name)
    ax.plot([0.7, 1.3], [0.7, 1.3], color="0.5", lw=0.8, ls=":")
    ax.set(xlabel="commanded speed (m/s)", ylabel="walked speed (m/s)", title="speed range, the command dotted")
    for ax, key, groups, ticks, panel_title, ylabel in (
            (axes[1, 0], "persistent", ("forward", "rearward", "lateral"), ("forward", "rearward", "lateral"),
             "persistent force (Fig. 9)", "force survived 20 s by every repeat (N)"),
            (axes[1, 1], "waypoints", ("step", "low_frequency", "medium_frequency", "high_frequency"),
             ("step", "low", "medium", "high"), "waypoints (Fig. 10), the paper's goal dotted", "static error (m)")):
        for k, (name, s, c, _) in enumerate(runs):
            if key not in s:
                continue
            h = headline({key: s[key]})
            values = h["persistent_survived_n"] if key == "persistent" else h["waypoint_static_error_m"]
            ax.bar(np.arange(len(groups)) + k * width, [values.get(g) if values.get(g) is not None else np.nan
                                                         for g in groups], width, color=c, label=name)
        ax.set_xticks(np.arange(len(groups)) + width * (len(runs) - 1) / 2, ticks)
        ax.set(title=panel_title, ylabel=ylabel)
    axes[1, 1].axhline(0.3, color="0.5", lw=0.8, ls=":")
    ax = axes[0, 2]
    labelled = False
    for name, s, c, mine in runs:
        if "stature" in s:
            st = s["stature"]["statures"]
            for d, marker in (("forward", "o"), ("rearward", "s"), ("lateral", "^")):
                ax.plot([e["height_m"] for e in st], [e[d]["mean_n"] for e in st], "-" if mine else "--",
                        marker=marker, ms=4 if mine else 3, color=c, lw=1.5 if mine else 0.8,
                        label=d if mine and not labelled else None)
            labelled = labelled or mine
    ax.set(xlabel="stature (m)", ylabel="largest impact survived, mean (N)",
           title="stature scan (Fig. 8): forward o, rearward s, lateral ^")
    if ax.get_legend_handles_labels()[0]:
        ax.legend()
    if not any("stature" in r[1] for r in runs):
        ax.text(0.5, 0.5, "not run (--preset without statures)", ha="center", transform=ax.transAxes, color="0.4")
    ax = axes[1, 2]
    for k, (name, s, c, _) in enumerate(runs):
        if "stature" in s:
            st = s["stature"]["statures"]
            ax.bar(np.array([e["height_m"] for e in st]) + (k - 1) * 0.1 * width, [e["walked_unpushed"] / e["trials"]
                                                                                  for e in st], 0.1 * width, color=c)
    ax.set(xlabel="stature (m)", ylabel="share of trials", ylim=(0, 1.05),
           title="stature scan: walked unpushed to the first impact")
    for a in axes.flat:
        a.grid(alpha=0.3)
        a.spines[["top", "right"]].set_visible(False)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
