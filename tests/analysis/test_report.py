"""``research report``: one controller through the protocols, beside the committed ones."""

import dataclasses
import json
from pathlib import Path

import pytest

from research.analysis import report
from research.analysis.configs import Escalation, PersistentForce
from research.analysis.report import ReportError, compare, headline, run_report

ROOT = Path(__file__).resolve().parents[2]
TINY = dict(directions_rad=(1.5708,), impact_repeats=1, speeds=(1.0,), speed_seeds=1, speed_seconds=2.5,
            forces_n=(20.0,), force_repeats=1, paths=("step",), path_seeds=1, statures_m=())
"""One forward direction (the core falls at about 100 N), one speed, one force, one path, no
stature scan."""
SHORT = {
    "impact": dict(escalation=Escalation(first_n=300.0, step_n=300.0, max_n=300.0, settle_s=2.0, timeout_s=2.0)),
    "speed": dict(settle_s=1.0),
    "persistent": dict(protocol=PersistentForce(settle_s=4.0, force_s=1.0, after_s=0.5)),
    "waypoints": dict(max_seconds=4.0),
}
"""The protocols' trials shortened (a report preset sets their counts, not their lengths): one
forward impact of 300 N after 2 s of walking, the speed measured over 1.5 s after 1 s, the
constant force for 1 s, the step path walked for 4 s."""


@pytest.fixture
def tiny(monkeypatch):
    monkeypatch.setitem(report.PRESETS, "tiny", TINY)
    configs = report.protocol_configs

    def short_configs(*args, **kwargs):
        return [(name, protocol, dataclasses.replace(config, **SHORT.get(name, {})))
                for name, protocol, config in configs(*args, **kwargs)]

    monkeypatch.setattr(report, "protocol_configs", short_configs)
    return "tiny"


@pytest.mark.slow  # four protocols end to end (45 s); a failing protocol, the headline and the folder rules stay in the default tier
def test_a_report_writes_every_output_beside_the_committed_numbers(tiny, tmp_path):
    out = tmp_path / "rep"
    r = run_report("core-clipped", out, tiny, progress=False)
    assert sorted(p.name for p in out.iterdir()) == ["impact.csv", "persistent_force.csv", "report.json", "report.md",
                                                     "report.png", "speed_range.csv", "waypoints.csv"]
    assert [p.name for p in tmp_path.iterdir()] == ["rep"]  # no temporary folder left behind
    saved = json.loads((out / "report.json").read_text())
    assert saved["headline"] == r["headline"] and set(saved["baselines"]) == {"core-clipped", "global"}
    h = r["headline"]
    assert h["impact_directions_at_goal"] == "0 of 1" and h["impact_weakest_n"] < 300  # the core, pushed forward
    assert set(h["speed_walked_mps"]) == {"1"} and set(h["waypoint_static_error_m"]) == {"step"}
    assert saved["summaries"]["impact"]["out"] == str(out / "impact.csv")
    md = (out / "report.md").read_text()
    committed = json.loads((ROOT / "paper_figures/data/summaries/impact_global.json").read_text())["directions"]
    at_goal = sum(d["mean_n"] >= 300 for d in committed)  # the committed global policy's, beside this run
    assert "core-clipped (this run)" in md and "global (committed)" in md and f"{at_goal} of 32" in md
    # a second report into the same folder is refused, the first left as it was
    with pytest.raises(ReportError, match="already exists"):
        run_report("core-clipped", out, tiny, progress=False)
    assert json.loads((out / "report.json").read_text()) == saved
    # reports side by side: the same report twice, beside the committed two
    c = compare([out, out], tmp_path / "cmp" / "both")
    assert Path(c["figure"]).is_file() and Path(c["markdown"]).is_file()
    header = Path(c["markdown"]).read_text().splitlines()[2]
    assert header.count("core-clipped (rep, tiny)") == 2 and "global (committed)" in header
    with pytest.raises(ReportError, match="no report.json"):
        compare([tmp_path / "cmp"], tmp_path / "x")
    alone = compare([out], tmp_path / "cmp" / "assist_2.5", baselines=False)  # a dotted prefix stays whole
    assert alone["markdown"].endswith("assist_2.5.md") and "committed" not in Path(alone["markdown"]).read_text()


def test_a_failing_protocol_leaves_nothing_behind(tiny, tmp_path, monkeypatch):
    written = []

    def broken(*args, **kwargs):
        written.extend(p.name for p in tmp_path.glob(".rep.*/*"))
        raise RuntimeError("simulated failure")

    # the second protocol fails, the first one's CSV in the temporary folder by then
    monkeypatch.setattr(report.speed_range, "speed_range", broken)
    with pytest.raises(RuntimeError, match="simulated failure"):
        run_report("core-clipped", tmp_path / "rep", tiny, progress=False)
    assert written == ["impact.csv"] and list(tmp_path.iterdir()) == []


def test_headline_from_summaries_by_hand():
    s = {"impact": {"directions": [{"direction_rad": 0.0, "mean_n": 350.0}, {"direction_rad": 1.0, "mean_n": 250.0}]},
         "persistent": {"results": [{"direction": "forward", "force_n": 10.0, "survived": 3, "trials": 3},
                                    {"direction": "forward", "force_n": 20.0, "survived": 2, "trials": 3},
                                    {"direction": "lateral", "force_n": 10.0, "survived": 1, "trials": 3}]}}
    s["stature"] = {"statures": [
        {"height_m": 1.4, "forward": {"mean_n": 100.0}, "rearward": {"mean_n": 400.0}, "lateral": {"mean_n": 50.0},
         "walked_unpushed": 2, "trials": 3},
        {"height_m": 2.2, "forward": {"mean_n": 200.0}, "rearward": {"mean_n": 300.0}, "lateral": {"mean_n": 0.0},
         "walked_unpushed": 0, "trials": 3}]}
    h = headline(s)
    assert h["stature_walked_unpushed"] == {"1.4": "2 of 3", "2.2": "0 of 3"}
    assert h["stature_range_n"] == {"forward": [100.0, 200.0], "rearward": [300.0, 400.0], "lateral": [0.0, 50.0]}
    assert h["impact_mean_n"] == 300.0 and h["impact_weakest_n"] == 250.0 and h["impact_weakest_direction_rad"] == 1.0
    assert h["impact_directions_at_goal"] == "1 of 2"
    assert h["persistent_survived_n"] == {"forward": 10.0, "lateral": 0.0}


def test_the_cli_refuses_bad_input_and_writes_nothing(cli, tmp_path):
    used = tmp_path / "used"
    used.mkdir()
    (used / "x.txt").write_text("keep")
    for args, message in ((["--controller", "core-clipped", "--out-dir", str(used)], "already exists"),
                          (["--controller", "walker-9000", "--out-dir", str(tmp_path / "a")], "unknown controller"),
                          (["--controller", "core-clipped", "--out-dir", str(tmp_path / "b"), "--preset", "huge"],
                           "invalid choice"),
                          (["--controller", "global", "--checkpoint", str(tmp_path / "none.pt"), "--out-dir",
                            str(tmp_path / "c")], "no policy checkpoint")):
        r = cli("report", *args)
        assert r.returncode == 2 and message in r.stderr and "Traceback" not in r.stderr, r.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["used"] and (used / "x.txt").read_text() == "keep"


def test_the_cli_creates_no_folder_before_the_report_is_done(tmp_path, monkeypatch):
    from research import cli

    seen = {}

    def fake_run_report(controller, out, *args, **kwargs):
        seen["exists_during_run"] = Path(out).exists()
        raise report.ReportError("stopped for the test")

    monkeypatch.setattr(report, "run_report", fake_run_report)
    with pytest.raises(SystemExit) as e:
        cli.main(["report", "--controller", "core-clipped", "--out-dir", str(tmp_path / "deep" / "rep")])
    assert e.value.code == 2 and seen == {"exists_during_run": False}
    assert not (tmp_path / "deep" / "rep").exists()


def test_a_finished_report_moves_into_a_new_or_an_empty_folder(tmp_path):
    for target, exists in (("new", False), ("empty", True)):
        tmp = tmp_path / f".{target}.tmp"
        tmp.mkdir(mode=0o700)
        (tmp / "report.json").write_text("{}")
        out = tmp_path / target
        if exists:
            out.mkdir()
        report._move_into_place(tmp, out)
        assert (out / "report.json").read_text() == "{}" and not tmp.exists()
        assert out.stat().st_mode & 0o055  # readable beyond the owner, as any folder made now
