"""Fig. 10 of the paper: waypoint following, the torso path against the waypoints.

Reads ``paper_figures/data/fig_10_waypoints.csv`` (``research waypoints --controller C
--steer --out ...``): rows of kind ``waypoint`` (blue circles) and of kind ``torso`` (10 Hz
samples of each seed's torso path until it passed the last waypoint or fell, one colour per
controller: the global policy red, as in the paper; a cross marks a fall).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from style import DATA_DIR, color, label, pyplot, read_rows, save

DATA = DATA_DIR / "fig_10_waypoints.csv"
PATHS = ("step", "low_frequency", "medium_frequency", "high_frequency")


def load(path: Path = DATA) -> dict:
    """Per path: (K, 2) waypoints, and per (controller, steer) and seed the (T, 2) torso path."""
    rows = read_rows(path, "research waypoints --controller C --steer --out CSV")
    out = {}
    for p in PATHS:
        mine = [r for r in rows if r["path"] == p]
        if not mine:
            continue
        wp = {(float(r["waypoint_x"]), float(r["waypoint_y"])) for r in mine if r["kind"] == "waypoint"}
        torso = {}
        for r in mine:
            if r["kind"] == "torso":
                key = (r["controller"], r["steer"] == "1")
                torso.setdefault(key, {}).setdefault(r["seed"], []).append((float(r["torso_x"]), float(r["torso_y"])))
        out[p] = {"waypoints": np.array(sorted(wp)),
                  "torso": {k: {s: np.array(v) for s, v in seeds.items()} for k, seeds in torso.items()}}
    return out


def draw(out: Path, path: Path = DATA) -> Path:
    plt = pyplot()
    data = load(path)
    fig, axes = plt.subplots(4, 1, figsize=(8, 9.5), sharex=True)
    for ax, (letter, p) in zip(axes, zip("ABCD", PATHS)):
        if p not in data:
            ax.set_title(f"({letter}) {p}: no data")
            continue
        d = data[p]
        ax.plot(d["waypoints"][:, 0], d["waypoints"][:, 1], "o", mfc="none", color="tab:blue", ms=5, label="waypoints")
        for (c, steer), seeds in d["torso"].items():
            col = "tab:red" if c == "global" else color(c)
            for k, xy in enumerate(seeds.values()):
                ax.plot(xy[:, 0], xy[:, 1], color=col, lw=1.2 if k == 0 else 0.7, alpha=1.0 if k == 0 else 0.6,
                        label=f"{label(c)}{' + steering' if steer else ''} ({len(seeds)} seeds)" if k == 0 else None)
                if xy[-1, 0] < d["waypoints"][-1, 0] - 0.5:  # the trace ends short of the path: a fall
                    ax.plot(xy[-1, 0], xy[-1, 1], "x", color=col, ms=8, mew=2)
        ax.set(title=f"({letter}) {p.replace('_', '-')} path", ylabel="y (m)")
        ax.set_aspect("equal", adjustable="datalim")
    axes[0].legend(loc="lower right", ncol=3)
    axes[-1].set_xlabel("x (m)")
    fig.suptitle("Waypoint following (Fig. 10)")
    return save(fig, out)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path(__file__).resolve().parent / "figures" / "fig_10.png")
    print(f"wrote {draw(parser.parse_args(argv).out)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
