"""Speed range (Sec. 6): commanded against walked speed, 0.7-1.3 m/s, per controller.

Reads ``paper_figures/data/speed_range.csv`` (one row per trial; ``research speed-range
--controller C --out ...``). Points: the mean over seeds that did not fall, bars: their
standard deviation; the number of falls is written beside a point that had any.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from style import DATA_DIR, color, label, pyplot, read_rows, save

DATA = DATA_DIR / "speed_range.csv"


def load(path: Path = DATA) -> dict:
    rows = read_rows(path, "research speed-range --controller C --out CSV")
    out = {}
    for c in dict.fromkeys(r["controller"] for r in rows):
        mine = [r for r in rows if r["controller"] == c]
        cmds = sorted({float(r["speed_cmd_mps"]) for r in mine})
        walked = [[float(r["speed_mps"]) for r in mine if float(r["speed_cmd_mps"]) == v and r["fell"] == "0"]
                  for v in cmds]
        falls = [sum(r["fell"] == "1" for r in mine if float(r["speed_cmd_mps"]) == v) for v in cmds]
        out[c] = {"cmd": np.array(cmds), "walked": walked, "falls": np.array(falls)}
    return out


def draw(out: Path, path: Path = DATA) -> Path:
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(4.8, 4.2))
    data = load(path)
    stacked: dict[float, int] = {}  # commands where every seed of some controller fell: labels one above the other
    for k, (c, d) in enumerate(data.items()):
        mean = np.array([np.mean(w) if w else np.nan for w in d["walked"]])
        std = np.array([np.std(w) if w else np.nan for w in d["walked"]])
        x = d["cmd"] + (k - (len(data) - 1) / 2) * 0.008  # side by side
        ax.errorbar(x, mean, yerr=std, fmt="o-", ms=4, capsize=2, color=color(c), label=label(c))
        for v, xi, m, f in zip(d["cmd"], x, mean, d["falls"]):
            if f and np.isfinite(m):
                ax.annotate(f"{f} fell", (xi, m), fontsize=7, color=color(c), xytext=(3, -10),
                            textcoords="offset points")
            elif f:  # no speed: at the diagonal
                row = stacked[v] = stacked.get(v, -1) + 1
                ax.annotate(f"{f} fell", (v, v), fontsize=7, color=color(c), xytext=(3, -10 - 8 * row),
                            textcoords="offset points")
    lo, hi = 0.6, 1.4
    ax.plot([lo, hi], [lo, hi], "k:", lw=0.8, label="walked = commanded")
    ax.fill_between([lo, hi], [lo - 0.1, hi - 0.1], [lo + 0.1, hi + 0.1], color="0.92", lw=0, zorder=0,
                    label="within 0.1 m/s (issue 29's criterion)")
    ax.set(xlabel="commanded speed (m/s)", ylabel="walked speed (m/s)", xlim=(lo, hi), ylim=(lo, hi),
           title="Speed range, 1.8 m")
    ax.legend(loc="upper left")
    return save(fig, out)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path(__file__).resolve().parent / "figures" / "fig_speed_range.png")
    print(f"wrote {draw(parser.parse_args(argv).out)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
