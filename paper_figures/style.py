"""The one plotting style of the paper figures: matplotlib settings, a colour per controller,
CSV reading with a clear error, and saving as PNG and PDF."""

from __future__ import annotations

import csv
from pathlib import Path

DATA_DIR = Path(__file__).resolve().parent / "data"
COLORS = {"core-clipped": "#1f77b4", "raw-core": "#7f7f7f", "global": "#d62728", "local": "#2ca02c"}
"""Controller colours, shared by every figure."""
LABELS = {"core-clipped": "core-clipped", "raw-core": "raw core", "global": "global RL", "local": "local RL"}


def pyplot():
    """matplotlib.pyplot on the file backend, with the shared settings."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    plt.rcParams.update({"font.size": 9, "axes.grid": True, "grid.alpha": 0.3, "axes.spines.top": False,
                         "axes.spines.right": False, "legend.fontsize": 8, "legend.frameon": False})
    return plt


def read_rows(path: Path, command: str) -> list[dict]:
    """The CSV's rows as dicts; a missing file names the command that writes it."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"{path} is missing; write it with `{command}` (or reproduce.py --recompute)")
    with path.open() as f:
        return list(csv.DictReader(f))


def color(controller: str) -> str:
    return COLORS.get(controller, "#9467bd")


def label(controller: str) -> str:
    return LABELS.get(controller, controller)


def save(fig, out: Path) -> Path:
    """Write ``out`` (PNG) and the same figure as PDF beside it, without a creation date, so
    that redrawing from the same data rewrites the same bytes."""
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(out, dpi=130)
    fig.savefig(out.with_suffix(".pdf"), metadata={"CreationDate": None})
    fig.clf()
    return out
