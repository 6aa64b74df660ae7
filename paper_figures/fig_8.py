"""Fig. 8 of the paper: impact robustness against stature (1.4-2.2 m), forward, rearward, lateral.

Reads ``paper_figures/data/fig_8_stature_scan.csv`` (one row per trial; ``research
stature-scan --controller C --out ...``). Lines: mean over repeats, shaded min to max;
a cross at 0 N marks a stature where a controller fell before its first push
(``walked_unpushed`` false for every repeat).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from style import DATA_DIR, color, label, pyplot, read_rows, save

DATA = DATA_DIR / "fig_8_stature_scan.csv"
DIRECTIONS = ("forward", "rearward", "lateral")


def load(path: Path = DATA) -> dict:
    """Per controller and direction: statures (H,), (H, repeats) forces, (H,) fraction walked unpushed."""
    rows = read_rows(path, "research stature-scan --controller C --out CSV")
    out = {}
    for c in dict.fromkeys(r["controller"] for r in rows):
        for d in DIRECTIONS:
            mine = [r for r in rows if r["controller"] == c and r["direction"] == d]
            hs = sorted({float(r["height_m"]) for r in mine})
            forces = [[float(r["max_force_survived_n"]) for r in mine if float(r["height_m"]) == h] for h in hs]
            walked = [np.mean([r["walked_unpushed"] == "True" for r in mine if float(r["height_m"]) == h]) for h in hs]
            k = min(len(f) for f in forces)
            out[(c, d)] = {"height": np.array(hs), "force": np.array([f[:k] for f in forces]),
                           "walked": np.array(walked)}
    return out


def draw(out: Path, path: Path = DATA) -> Path:
    plt = pyplot()
    data = load(path)
    fig, axes = plt.subplots(1, 3, figsize=(11, 3.5), sharey=True)
    for ax, d in zip(axes, DIRECTIONS):
        for (c, dd), v in data.items():
            if dd != d:
                continue
            f = v["force"]
            ax.plot(v["height"], f.mean(1), "o-", ms=3, color=color(c), label=label(c))
            ax.fill_between(v["height"], f.min(1), f.max(1), color=color(c), alpha=0.2, lw=0)
            fell = v["walked"] == 0
            ax.plot(v["height"][fell], np.zeros(fell.sum()), "x", ms=8, color=color(c))
        ax.set(xlabel="stature (m)", title=f"{d} impacts")
    axes[0].set_ylabel("largest impact survived (N, 0.1 s)")
    axes[0].legend(title="x: fell unpushed", loc="upper left")
    fig.suptitle("Impact robustness against stature, nothing retuned (Fig. 8)", y=1.0)
    return save(fig, out)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path(__file__).resolve().parent / "figures" / "fig_8.png")
    print(f"wrote {draw(parser.parse_args(argv).out)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
