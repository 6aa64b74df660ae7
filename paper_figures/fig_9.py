"""Fig. 9 of the paper: walking under a persistent force (20 s at the torso centre).

Reads ``paper_figures/data/fig_9_persistent_force.csv`` (10 Hz samples per trial; ``research
persistent-force --controller C --out ...``). One row of panels per controller, one column
per direction; lines: the forward speed (lateral direction: also the lateral speed, dashed),
mean over the repeats that survived, per force; grey: the force is on. A force that no
repeat survived is listed in the legend as fallen.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from style import DATA_DIR, pyplot, read_rows, save

DATA = DATA_DIR / "fig_9_persistent_force.csv"
DIRECTIONS = ("forward", "rearward", "lateral")


def load(path: Path = DATA) -> dict:
    """Per (controller, direction, force): t (T,), (repeats, T) speeds, survived flags, force-on mask."""
    rows = read_rows(path, "research persistent-force --controller C --out CSV")
    out = {}
    for key in dict.fromkeys((r["controller"], r["direction"], float(r["force_n"])) for r in rows):
        mine = [r for r in rows if (r["controller"], r["direction"], float(r["force_n"])) == key]
        reps = sorted({int(r["repeat"]) for r in mine})
        per = [[r for r in mine if int(r["repeat"]) == k] for k in reps]
        n = min(len(p) for p in per)
        grab = lambda col: np.array([[float(r[col]) for r in p[:n]] for p in per])  # noqa: E731
        out[key] = {"t": grab("t")[0], "speed": grab("speed_mps"), "lateral": grab("lateral_speed_mps"),
                    "survived": grab("survived")[:, 0] > 0, "on": grab("force_on")[0] > 0}
    return out


def draw(out: Path, path: Path = DATA) -> Path:
    plt = pyplot()
    data = load(path)
    controllers = list(dict.fromkeys(k[0] for k in data))
    fig, axes = plt.subplots(len(controllers), 3, figsize=(11, 3.0 * len(controllers)), squeeze=False, sharey=True)
    cmap = plt.get_cmap("viridis")
    for i, c in enumerate(controllers):
        for j, d in enumerate(DIRECTIONS):
            ax = axes[i, j]
            keys = sorted(k for k in data if k[0] == c and k[1] == d)
            for m, key in enumerate(keys):
                v = data[key]
                col = cmap(m / max(len(keys) - 1, 1) * 0.85)
                if m == 0:
                    on = v["t"][v["on"]]
                    if on.size:
                        ax.axvspan(on.min(), on.max(), color="0.85", lw=0)
                ok = v["survived"]
                if not ok.any():
                    ax.plot([], [], color=col, label=f"{key[2]:g} N: fell ({len(ok)} of {len(ok)})")
                    continue
                ax.plot(v["t"], v["speed"][ok].mean(0), color=col,
                        label=f"{key[2]:g} N ({ok.sum()} of {len(ok)} survived)")
                if d == "lateral":
                    ax.plot(v["t"], v["lateral"][ok].mean(0), color=col, ls="--", lw=0.8)
            ax.set(title=f"{c}: {d} force", xlabel="time (s)")
            ax.legend(loc="best")
        axes[i, 0].set_ylabel("speed (m/s, 1 s windows)")
    fig.suptitle("Persistent force for 20 s (grey); lateral panels: lateral speed dashed (Fig. 9)", y=1.0)
    return save(fig, out)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path(__file__).resolve().parent / "figures" / "fig_9.png")
    print(f"wrote {draw(parser.parse_args(argv).out)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
