"""paper_figures/diagnostics/policy_actions.py: a trained policy's deterministic actions by command."""

import json
import math
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "paper_figures" / "diagnostics"))
import policy_actions  # noqa: E402

CHECKPOINT = ROOT / "research" / "algos" / "checkpoints" / "global_sym_explore.pt"


def test_a_missing_policy_file_exits_2_and_writes_nothing(tmp_path, capsys):
    out = tmp_path / "a.json"
    assert policy_actions.main(["--checkpoint", str(tmp_path / "none.pt"), "--out", str(out)]) == 2
    assert "no policy file" in capsys.readouterr().err and not out.exists()


@pytest.mark.parametrize("speed", ["fast", "0", "1.0,nan", "3"])
def test_a_bad_speed_exits_2(speed, tmp_path, capsys):
    with pytest.raises(SystemExit) as e:
        policy_actions.main(["--checkpoint", str(CHECKPOINT), "--speed", speed, "--out", str(tmp_path / "a.json")])
    assert e.value.code == 2 and "--speed" in capsys.readouterr().err and not (tmp_path / "a.json").exists()


def test_each_command_gets_each_components_statistics(tmp_path):
    out = tmp_path / "a.json"
    assert policy_actions.main(["--checkpoint", str(CHECKPOINT), "--speed", "0.7,1.0", "--seconds", "1.5",
                                "--from-s", "0.5", "--seeds", "2", "--out", str(out)]) == 0
    rows = json.loads(out.read_text())["speeds"]
    assert [r["speed_cmd"] for r in rows] == [0.7, 1.0]
    for r in rows:
        assert r["fell"] == 0
        comps = [c for c in policy_actions.COMPONENTS if c in r]
        assert comps == list(policy_actions.COMPONENTS[:6])  # the paper's action space: six components
        for c in comps:
            s = r[c]
            assert -1 <= s["p10"] <= s["mean"] <= s["p90"] <= 1 or math.isclose(s["p10"], s["p90"])
        assert r["foot_forward_m"]["mean_unit"] == pytest.approx(0.15 * r["foot_forward_m"]["mean"], abs=1e-4)
