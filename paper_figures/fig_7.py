"""Fig. 7 of the paper: impact scan, the largest 0.1 s push survived against its direction (1.8 m).

Reads ``paper_figures/data/fig_7_impact_scan.csv`` (one row per trial; written by
``research impact-scan --controller C --out ...`` per controller, or by ``reproduce.py
--recompute``). Lines are the mean over the repeats, shaded between the smallest and the
largest, as in the paper. Below them (from CSVs with the ``eq14_engaged_fraction`` column):
the share of each trial's ticks on which Eq. 10's stance force left Eq. 11's friction cone,
where core-clipped's decay loop (Eq. 14) engages and raw-core's would have.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from style import DATA_DIR, color, label, pyplot, read_rows, save

DATA = DATA_DIR / "fig_7_impact_scan.csv"


def load(path: Path = DATA) -> dict[str, dict[str, np.ndarray]]:
    """Per controller: directions (D,), and the (D, repeats) forces survived."""
    rows = read_rows(path, "research impact-scan --controller C --out CSV")
    out = {}
    for c in dict.fromkeys(r["controller"] for r in rows):
        mine = [r for r in rows if r["controller"] == c]
        dirs = sorted({float(r["direction_rad"]) for r in mine})
        forces = [[float(r["max_force_survived_n"]) for r in mine if float(r["direction_rad"]) == d] for d in dirs]
        k = min(len(f) for f in forces)
        out[c] = {"direction": np.array(dirs), "force": np.array([f[:k] for f in forces])}
        if mine[0].get("eq14_engaged_fraction") not in (None, ""):  # CSVs written since the column exists
            engaged = [[float(r["eq14_engaged_fraction"]) for r in mine if float(r["direction_rad"]) == d]
                       for d in dirs]
            out[c]["engaged"] = np.array([e[:k] for e in engaged])
    return out


def draw(out: Path, path: Path = DATA) -> Path:
    """The forces survived; below them, where the CSV has it, the share of each trial's ticks on
    which Eq. 10's stance force left Eq. 11's friction cone (core-clipped's Eq. 14 engaged)."""
    plt = pyplot()
    data = load(path)
    cone = {c: d for c, d in data.items() if "engaged" in d}
    if cone:
        fig, (ax, bx) = plt.subplots(2, 1, figsize=(6.4, 5.4), sharex=True, gridspec_kw={"height_ratios": (3, 1.2)})
    else:
        fig, ax = plt.subplots(figsize=(6.4, 3.8))
    for c, d in data.items():
        f = d["force"]
        ax.plot(d["direction"], f.mean(1), color=color(c), label=f"{label(c)} ({f.shape[1]} repeats)")
        ax.fill_between(d["direction"], f.min(1), f.max(1), color=color(c), alpha=0.2, lw=0)
    ax.axhline(300, color="k", lw=0.8, ls=":", label="300 N")
    xlabel = "impact direction (rad): -pi/2 rearward, 0 lateral, pi/2 forward"
    ax.set(ylabel="largest impact survived (N, 0.1 s)", title="Impact scan, 1.8 m (Fig. 7)", xlim=(-1.6, 1.6))
    ax.legend(loc="upper center", ncol=2)
    if cone:
        for c, d in cone.items():
            bx.plot(d["direction"], 100 * d["engaged"].mean(1), color=color(c), label=label(c))
        bx.set(xlabel=xlabel, ylabel="force outside\nthe cone (% ticks)")
    else:
        ax.set(xlabel=xlabel)
    return save(fig, out)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path(__file__).resolve().parent / "figures" / "fig_7.png")
    print(f"wrote {draw(parser.parse_args(argv).out)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
