"""Fig. 2 of the paper: the torso angle P during single-limb support, core-clipped controller.

Reads ``paper_figures/data/fig_2_walk_log.csv``, written by

    .venv/bin/research walk --controller core-clipped --height 1.8 --speed 1.0 --seconds 20 \
        --seeds 1 --log paper_figures/data/fig_2_walk_log.csv

and draws P over time with the single-support phases shaded, plus P against the time since
each single support began (all steps overlaid), as the paper's figure does for one step.
"""

from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path

import numpy as np

DATA = Path(__file__).resolve().parent / "data" / "fig_2_walk_log.csv"
FALL_HEIGHT_M = 0.6


def load(path: Path = DATA) -> dict[str, np.ndarray]:
    if not path.exists():
        raise FileNotFoundError(f"{path} is missing; write it with `research walk ... --log {path}`")
    with path.open() as f:
        rows = list(csv.DictReader(f))
    cols = ("seed", "t", "torso_angle", "single_support", "torso_z")
    data = {c: np.array([float(r[c]) for r in rows]) for c in cols}
    first = data["seed"] == data["seed"].min()
    data = {c: v[first] for c, v in data.items()}
    # Up to a fall (torso centre below 0.6 m, the env's criterion at 1.8 m), if there is one.
    fallen = np.flatnonzero(data["torso_z"] < FALL_HEIGHT_M)
    end = fallen[0] if fallen.size else len(data["t"])
    data = {c: v[:end] for c, v in data.items()}
    data["fell_at_s"] = float(data["t"][-1]) if fallen.size else None
    return data


def draw(out: Path, path: Path = DATA) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    d = load(path)
    t, P, single = d["t"], d["torso_angle"], d["single_support"] > 0.5
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 3.6), gridspec_kw={"width_ratios": [2.2, 1]})
    ax1.plot(t, P, color="tab:red", lw=1.2, label="torso angle P")
    edges = np.flatnonzero(np.diff(np.r_[0, single.astype(int), 0]))
    for a, b in zip(edges[::2], edges[1::2]):
        ax1.axvspan(t[a], t[min(b, len(t) - 1)], color="0.85", lw=0)
    fell = "" if d["fell_at_s"] is None else f" (fell at {d['fell_at_s']:.1f} s)"
    ax1.set(xlabel="time (s)", ylabel="P (rad)", title=f"torso angle, core-clipped, 1.8 m, 1.0 m/s{fell}; grey: single support")
    starts, ends = edges[::2], edges[1::2]
    peaks = []
    for a, b in zip(starts, ends):
        seg = P[a:b]
        if seg.size > 2:
            ax2.plot(t[a:b] - t[a], seg, color="tab:red", alpha=0.25, lw=1)
            peaks.append(seg.max())
    ax2.set(xlabel="time since single support began (s)", ylabel="P (rad)",
            title=f"{len(peaks)} single supports; max P {max(peaks) if peaks else float('nan'):.3f} rad")
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path(__file__).resolve().parent / "figures" / "fig_2.png")
    parser.add_argument("--data", type=Path, default=DATA)
    args = parser.parse_args(argv)
    try:
        print(f"wrote {draw(args.out, args.data)}")
    except FileNotFoundError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
