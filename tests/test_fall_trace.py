"""paper_figures/diagnostics/fall_trace.py: a policy's footsteps beside its core's."""

import csv
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "paper_figures" / "diagnostics"))
import fall_trace  # noqa: E402

POLICY = ROOT / "research" / "algos" / "checkpoints" / "global_sym_explore.pt"


def test_a_missing_policy_exits_2_and_writes_nothing(tmp_path, capsys):
    assert fall_trace.main([str(tmp_path / "none.pt"), "--out", str(tmp_path / "out")]) == 2
    assert "no policy file" in capsys.readouterr().err and not (tmp_path / "out").exists()


def test_a_short_trace_writes_one_row_per_touchdown_for_both_controllers(tmp_path):
    out = tmp_path / "out"
    assert fall_trace.main([str(POLICY), "--speed", "1.0", "--seconds", "3", "--seeds", "1", "--out", str(out)]) == 0
    rows = list(csv.DictReader(open(out / "footsteps.csv")))
    assert set(rows[0]) == set(fall_trace.COLUMNS)
    for controller in ("global", "core-clipped"):
        steps = [r for r in rows if r["controller"] == controller]
        assert 5 <= len(steps) <= 12  # about 2.5 steps per second
        assert all(float(r["t"]) <= 3.0 for r in steps)
    assert all(float(r["foot_fwd"]) == 0.0 for r in rows if r["controller"] == "core-clipped")
    assert any(float(r["foot_fwd"]) != 0.0 for r in rows if r["controller"] == "global")
    summary = json.loads((out / "summary.json").read_text())
    assert summary["policy_fell_at_s"] == [None] and summary["seeds"] == []
