"""The tables of ``paper_figures/ablations.md`` from the committed ablation CSVs.

Each ``data/ablation_<name>.csv`` (written by ``research ablate <name> --out``) becomes the
table between the markers ``<!-- table:<name> -->`` and ``<!-- end -->`` in ablations.md:
one row per metric, one column per arm, each cell the mean over the arm's training seeds
with the lowest and highest seed in brackets. The prose around the markers is kept.

    .venv/bin/python paper_figures/ablation_table.py
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent
DATA = ROOT / "data"
DOC = ROOT / "ablations.md"
sys.path.insert(0, str(ROOT.parent))

LABELS = {
    "iterations": "iterations", "env_steps": "env steps", "wall_s": "training wall-clock (s, one thread)",
    "milestone_iteration": "reward milestone: iteration", "milestone_env_steps": "reward milestone: env steps",
    "final_mean_step_reward": "final mean step reward (Eq. 28)", "footstep_decisions": "footstep decisions trained on",
    "milestone_footstep_decisions": "reward milestone: footstep decisions",
    "walk_falls": "falls, 10 × 60 s at 1.8 m", "walk_speed_mps": "speed (m/s)", "walk_step_length_m": "step length (m)",
    "push_survived": "300 N pushes survived (of 24)", "push_forward_survived": "… forward (of 6)",
    "push_rearward_survived": "… rearward (of 6)", "push_left_survived": "… left (of 6)",
    "push_right_survived": "… right (of 6)", "stature_falls": "falls at 1.4-2.2 m (of 45, 5 × 30 s each)",
}


def _fmt(v: float, counts: bool) -> str:
    """Counts (integer per seed) with one decimal in the mean; measurements with 3 decimals
    below 10, whole numbers above."""
    if v == int(v):
        return f"{int(v)}"
    if counts:
        return f"{v:.1f}" if abs(v) < 100 else f"{v:.0f}"
    return f"{v:.3f}" if abs(v) < 10 else f"{v:.0f}"


def _cell(s: dict) -> str:
    counts = s["min"] == int(s["min"]) and s["max"] == int(s["max"])
    if s["min"] == s["max"]:
        return _fmt(s["mean"], counts)
    return f"{_fmt(s['mean'], counts)} [{_fmt(s['min'], counts)}–{_fmt(s['max'], counts)}]"


def _order(metric: str) -> float:
    """The table's row order: as ``LABELS``; the per-stature falls before their total."""
    keys = list(LABELS)
    if metric.startswith("falls_at_"):
        return keys.index("stature_falls") - 0.5
    return keys.index(metric) if metric in keys else len(keys)


def _label(metric: str) -> str:
    if metric.startswith("falls_at_"):
        return f"falls at {metric[len('falls_at_'):-1]} m (of 5)"
    return LABELS.get(metric, metric.replace("_", " "))


def table(csv_path: Path) -> str:
    from research.analysis.ablations import read_rows, summarize

    summary = summarize(read_rows(csv_path))
    arms = list(summary)
    metrics = sorted(dict.fromkeys(m for arm in arms for m in summary[arm] if m != "seeds"), key=_order)
    head = "| metric | " + " | ".join(f"{a} (seeds {', '.join(map(str, summary[a]['seeds']))})" for a in arms) + " |"
    lines = [head, "| --- |" + " --- |" * len(arms)]
    for m in metrics:
        cells = [_cell(summary[a][m]) if m in summary[a] else "—" for a in arms]
        lines.append(f"| {_label(m)} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def render(doc: Path = DOC, data: Path = DATA) -> Path:
    text = doc.read_text()
    for csv_path in sorted(data.glob("ablation_*.csv")):
        name = csv_path.stem[len("ablation_"):]
        pattern = re.compile(rf"(<!-- table:{re.escape(name)} -->\n).*?(<!-- end -->)", re.S)
        if not pattern.search(text):
            raise ValueError(f"{doc} has no <!-- table:{name} --> ... <!-- end --> markers for {csv_path.name}")
        text = pattern.sub(lambda m: m.group(1) + table(csv_path) + "\n" + m.group(2), text)
    doc.write_text(text)
    return doc


if __name__ == "__main__":
    print(f"wrote {render()}")
