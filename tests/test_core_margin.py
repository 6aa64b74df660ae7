"""paper_figures/diagnostics/core_margin.py: the core walked under constant residuals."""

import json
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "paper_figures" / "diagnostics"))
import core_margin  # noqa: E402


@pytest.mark.parametrize("text", ["core", "core:0,0,0", "x:0,0,0,0,0,nan", ":0,0,0,0,0,0", "x:a,0,0,0,0,0"])
def test_a_bad_condition_exits_2_and_writes_nothing(text, tmp_path, capsys):
    with pytest.raises(SystemExit) as e:
        core_margin.main(["--condition", text, "--out", str(tmp_path / "m.json")])
    assert e.value.code == 2 and "NAME:A0" in capsys.readouterr().err and not (tmp_path / "m.json").exists()


def test_a_missing_parameter_file_exits_2(tmp_path, capsys):
    assert core_margin.main(["--params", str(tmp_path / "none.json"), "--out", str(tmp_path / "m.json")]) == 2
    assert "no parameter file" in capsys.readouterr().err and not (tmp_path / "m.json").exists()


def test_each_condition_walks_its_own_seeds_and_a_residual_moves_the_gait(tmp_path):
    out = tmp_path / "m.json"
    assert core_margin.main(["--speed", "1.0", "--seconds", "6", "--seeds", "1", "--condition", "core:0,0,0,0,0,0",
                             "--condition", "longer:1,0,0,0,0,0", "--out", str(out)]) == 0
    rows = json.loads(out.read_text())["conditions"]
    assert [r["name"] for r in rows] == ["core", "longer"] and rows[1]["action"] == [1, 0, 0, 0, 0, 0]
    core, longer = rows
    assert core["fell"] == 0 and 0.8 < core["speed_mps"] < 1.1  # the core walks 0.96 m/s at 1.0 m/s
    assert longer["fell"] == 1 or longer["speed_mps"] != core["speed_mps"]


def test_a_dithered_condition_moves_its_forward_residual_from_tick_to_tick(tmp_path):
    assert core_margin.parse_condition("d:0,0,0,0,0,0~0.1") == ("d", [0.0] * 6, 0.1)
    with pytest.raises(Exception, match="dither"):
        core_margin.parse_condition("d:0,0,0,0,0,0~-1")
    import torch

    class Layer:  # records the actions it is given
        def observe(self, obs, state):
            return None, state

        def act(self, obs, state, action):
            self.seen = action
            return action

    layer = Layer()
    c = core_margin.ConstantResidual(layer, torch.zeros(3, 6), torch.tensor([0.0, 0.1, 0.2]), seed=1)
    first = c(None, None).clone()
    second = c(None, None)
    assert first[0].abs().sum() == 0 and (first[1:, 1:] == 0).all()
    assert 0 < first[1, 0].abs() <= 0.1 and 0 < first[2, 0].abs() <= 0.2 and first[2, 0] != second[2, 0]
