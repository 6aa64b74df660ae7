"""paper_figures/diagnostics/policy_rows.py: the must-show rows over a policy's training seeds."""

import json
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "paper_figures" / "diagnostics"))
import policy_rows  # noqa: E402


def _fake_walk(results):
    """run_walk that answers from ``results[(controller, checkpoint name)]``, a function of the trial."""

    def run_walk(trial, progress=False):
        key = trial.controller if trial.checkpoint is None else Path(trial.checkpoint).name
        return results[key](trial)

    return run_walk


def test_rows_compare_each_seed_file_with_the_core_and_the_criterion(tmp_path, monkeypatch, capsys):
    files = [tmp_path / "a.pt", tmp_path / "b.pt"]
    for f in files:
        f.write_bytes(b"")
    slow = {0.7: 0.65, 1.0: 0.97, 1.15: 1.10, 1.3: 1.15}  # b misses 1.3 by 0.15

    def speeds(shift):
        return lambda t: [{"mean_speed_mps": (slow[v] if shift else v), "falls": 0, "max_torso_angle_rad": 0.1}
                          for v in t.speed_mps]

    def pushes(falls):
        return lambda t: [{"falls": n} for n in falls]

    monkeypatch.setattr(policy_rows, "run_walk", _fake_walk({"core-clipped": speeds(True), "a.pt": speeds(False),
                                                             "b.pt": speeds(True)}))
    out = tmp_path / "rows.json"
    assert policy_rows.main(["--policies", ",".join(map(str, files)), "--rows", "speeds", "--json-out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "| speeds | 0.7 m/s | 0.700 (0 fell) | 0.650 (0 fell) | 0.675 (0.650-0.700) | 0.650 (0 fell) | yes |" in text
    assert "| speeds | 1.3 m/s | 1.300 (0 fell) | 1.150 (0 fell) | 1.225 (1.150-1.300) | 1.150 (0 fell) | no |" in text
    saved = json.loads(out.read_text())
    assert saved["policies"] == [str(f) for f in files] and len(saved["rows"]["speeds"]["core"]) == 4
    # pushes: met where every file survives at least the core's count, direction by direction
    monkeypatch.setattr(policy_rows, "run_walk", _fake_walk({"core-clipped": pushes([4, 0, 1, 3]),
                                                             "a.pt": pushes([1, 0, 0, 0]), "b.pt": pushes([2, 0, 6, 6])}))
    assert policy_rows.main(["--policies", ",".join(map(str, files)), "--rows", "pushes"]) == 0
    text = capsys.readouterr().out
    assert "| pushes | forward | 5 | 4 | 4.500 (4.000-5.000) | 2 | yes |" in text
    assert "| pushes | left | 6 | 0 | 3.000 (0.000-6.000) | 5 | no |" in text


def test_a_group_where_every_seed_fell_has_no_speed_and_is_not_met(tmp_path, monkeypatch, capsys):
    f = tmp_path / "a.pt"
    f.write_bytes(b"")
    fell = lambda t: [{"falls": 10, "mean_speed_mps": None}]  # noqa: E731
    monkeypatch.setattr(policy_rows, "run_walk", _fake_walk({"core-clipped": fell, "a.pt": fell}))
    assert policy_rows.main(["--policies", str(f), "--rows", "payload"]) == 0
    assert "| payload | 20 kg | nan (10 fell) | nan (nan-nan) | nan (10 fell) | no |" in capsys.readouterr().out


@pytest.mark.parametrize("args, message", [
    (["--policies", "missing.pt"], "no policy file at missing.pt"),
    (["--policies", "POLICY", "--rows", "speeds,jumps"], "--rows takes"),
    (["--policies", "POLICY", "--seconds", "5"], "--seconds > 6"),
])
def test_bad_input_exits_2_and_writes_nothing(tmp_path, capsys, args, message):
    f = tmp_path / "a.pt"
    f.write_bytes(b"")
    out = tmp_path / "rows.json"
    with pytest.raises(SystemExit) as e:
        policy_rows.main([str(f) if a == "POLICY" else a for a in args] + ["--json-out", str(out)])
    assert e.value.code == 2 and message in capsys.readouterr().err and not out.exists()


def test_files_measured_apart_print_one_table_and_other_trials_are_refused(tmp_path, monkeypatch, capsys):
    files = [tmp_path / "a.pt", tmp_path / "b.pt"]
    for f in files:
        f.write_bytes(b"")
    walk = lambda v: lambda t: [{"mean_speed_mps": v, "falls": 0} for _ in t.speed_mps]  # noqa: E731
    monkeypatch.setattr(policy_rows, "run_walk", _fake_walk({"core-clipped": walk(0.9), "a.pt": walk(1.0),
                                                             "b.pt": walk(1.05)}))
    for f in files:
        assert policy_rows.main(["--policies", str(f), "--rows", "speeds", "--json-out", str(f) + ".json"]) == 0
    capsys.readouterr()
    both = f"{files[0]}.json,{files[1]}.json"
    assert policy_rows.main(["--from-json", both]) == 0
    assert "| speeds | 1.0 m/s | 1.000 (0 fell) | 1.050 (0 fell) | 1.025 (1.000-1.050) | 0.900 (0 fell) | yes |" \
        in capsys.readouterr().out
    other = json.loads(Path(f"{files[1]}.json").read_text())
    other["seconds"] = 30.0
    Path(f"{files[1]}.json").write_text(json.dumps(other))
    with pytest.raises(SystemExit) as e:
        policy_rows.main(["--from-json", both])
    assert e.value.code == 2 and "trials differ" in capsys.readouterr().err
