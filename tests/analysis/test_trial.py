"""A trial as a record, the protocol configs and their rules."""

import ast
import dataclasses
import inspect
import math
import typing

import numpy as np
import pytest

from research.analysis import configs, walking
from research.analysis.configs import (Escalation, ImpactScanConfig, PersistentForce, PersistentForceConfig, PushConfig,
                                       SpeedRangeConfig, StatureScanConfig, WalkConfig, WaypointsConfig)
from research.analysis.walking import Trial

CONFIGS = (WalkConfig, PushConfig, Escalation, ImpactScanConfig, StatureScanConfig, PersistentForce,
           PersistentForceConfig, WaypointsConfig, SpeedRangeConfig)


def test_every_config_field_has_a_docstring_and_the_defaults_pass():
    for cls in CONFIGS:
        body = ast.parse(inspect.getsource(cls)).body[0].body
        documented = {a.target.id for a, b in zip(body, body[1:]) if isinstance(a, ast.AnnAssign)
                      and isinstance(b, ast.Expr) and isinstance(b.value, ast.Constant) and isinstance(b.value.value, str)}
        assert documented == {f.name for f in dataclasses.fields(cls)}, cls.__name__
        cls().validate()


def _flags(cls) -> list[str]:
    """Every flag of a config, its nested configs' flattened."""
    hints = typing.get_type_hints(cls)
    return [flag for f in dataclasses.fields(cls) for flag in
            (_flags(hints[f.name]) if dataclasses.is_dataclass(hints[f.name])
             else [f.metadata.get("flag", "--" + f.name.replace("_", "-"))])]


SHARED = {"--controller", "--height", "--seed", "--checkpoint"}
TODAYS_FLAGS = {  # research/cli.py's build_parser before the configs (less --json and --no-progress)
    WalkConfig: SHARED | {"--speed", "--seeds", "--path", "--seconds", "--log", "--video"},
    PushConfig: SHARED | {"--speed", "--seeds", "--path", "--force", "--direction", "--duration", "--after", "--video"},
    ImpactScanConfig: SHARED | {"--speed", "--out", "--repeats", "--first", "--step", "--max-force", "--directions"},
    StatureScanConfig: SHARED | {"--speed", "--out", "--repeats", "--first", "--step", "--max-force"},
    PersistentForceConfig: SHARED | {"--speed", "--out", "--forces", "--directions", "--repeats"},
    WaypointsConfig: SHARED | {"--speed", "--out", "--path", "--seeds", "--lookahead", "--video", "--steer"},
    SpeedRangeConfig: SHARED | {"--out", "--speeds", "--seeds", "--seconds"},  # its --speed was never read
}


def test_the_configs_keep_the_command_lines_flags():
    for cls, flags in TODAYS_FLAGS.items():
        mine = _flags(cls)
        assert len(mine) == len(set(mine)), cls.__name__  # one namespace per command
        assert flags <= set(mine), (cls.__name__, flags - set(mine))


@pytest.mark.parametrize("config, message", [
    (PushConfig(force_n=100000.0), r"--force must be a finite number in \[0, 2000\] N, got 100000.0"),
    (PushConfig(force_n=math.inf), "--force must be a finite number"),
    (PushConfig(direction_rad=math.nan), "--direction must be a finite number"),
    (WalkConfig(speed_mps=(1.0, 2.5)), r"--speed must be a finite number in \(0, 2\] m/s, got 2.5"),
    (WalkConfig(speed_mps=(0.0,)), r"--speed must be a finite number in \(0, 2\]"),
    (WalkConfig(height_m=(2.5,)), r"--height: height 2.5 m is outside the supported range"),
    (WalkConfig(height_m=(1.7, 1.8), speed_mps=(0.7, 1.0, 1.3)), "--height and --speed lists must have the same"),
    (WalkConfig(seeds=0), "--seeds must be an integer >= 1, got 0"),
    (WalkConfig(seed0=-1), "--seed must be an integer >= 0"),
    (WalkConfig(controller="pid"), "--controller: unknown controller 'pid'"),
    (WalkConfig(checkpoint="x.pt"), "--checkpoint is for a learned controller"),
    (WalkConfig(controller="global", params="research/control/params/core_1.8m.json"),
     r"--params is for a core controller \(core-clipped, raw-core\), not global"),
    (WalkConfig(params="/nonexistent/core.json"), "--params: no such file '/nonexistent/core.json'"),
    (PushConfig(params="/nonexistent/core.json"), "--params: no such file '/nonexistent/core.json'"),
    (PushConfig(controller="global", params="research/control/params/core_1.8m.json"), "--params is for a core"),
    (ImpactScanConfig(params="/nonexistent/core.json"), "--params: no such file '/nonexistent/core.json'"),
    (StatureScanConfig(controller="global", params="research/control/params/core_1.8m.json"), "--params is for a core"),
    (PersistentForceConfig(params="/nonexistent/core.json"), "--params: no such file '/nonexistent/core.json'"),
    (WalkConfig(payload_kg=-1.0), r"^--payload-kg must be a finite number in \[0, 50\] kg, got -1.0$"),
    (WalkConfig(payload_kg=math.nan), r"^--payload-kg must be a finite number in \[0, 50\] kg, got nan$"),
    (PushConfig(payload_kg=50.5), r"^--payload-kg must be a finite number in \[0, 50\] kg, got 50.5$"),
    (ImpactScanConfig(payload_kg=-0.1), r"^--payload-kg must be a finite number in \[0, 50\] kg"),
    (SpeedRangeConfig(payload_kg=math.inf), r"^--payload-kg must be a finite number in \[0, 50\] kg"),
    (ImpactScanConfig(escalation=Escalation(max_n=3000.0)), r"--max-force must be a finite number in \[50, 2000\]"),
    (ImpactScanConfig(escalation=Escalation(first_n=0.0)), "--first must be a finite number in \\(0, 2000\\]"),
    (ImpactScanConfig(directions_rad=()), "--directions must be a non-empty list"),
    (StatureScanConfig(heights_m=(1.8, 1.0)), "--height: height 1 m is outside"),
    (PersistentForceConfig(forces_n=(10.0, 250.0)), r"--forces must be a finite number in \[0, 200\] N, got 250.0"),
    (PersistentForceConfig(directions=("up",)), r"--directions: unknown \['up'\]"),
    (PersistentForceConfig(protocol=PersistentForce(settle_s=3.0)), "--settle-s must be a finite number >= 4"),
    (WaypointsConfig(paths=("spiral",)), r"--path: unknown paths \['spiral'\]"),
    (SpeedRangeConfig(speeds_mps=(0.7, math.nan)), "--speeds must be a finite number"),
    (SpeedRangeConfig(seconds=6.0), r"--seconds must be a finite number > --settle-s \+ 1"),
])
def test_a_bad_config_names_its_flag_and_range(config, message):
    with pytest.raises(ValueError, match=message):
        config.validate()


def test_direction_range_is_numpys_arange():
    for start, stop, step in ((-math.pi / 2, math.pi / 2, 0.1), (-math.pi / 2, math.pi / 2, 0.3), (0.0, 1.0, 0.25)):
        assert configs.direction_range(start, stop, step) == tuple(np.arange(start, stop + 1e-9, step).tolist())
    assert len(ImpactScanConfig().directions_rad) == 32
    with pytest.raises(ValueError, match="empty"):
        configs.direction_range(1.0, 0.0, 0.1)


def test_a_push_trial_lasts_to_the_last_push_and_after():
    cfg = PushConfig(seeds=6, after_s=5.0)
    assert cfg.seconds() == pytest.approx(6.0 + 0.07 * 6 + 5.0)
    assert cfg.push() == configs.Push(300.0, 0.0, 0.1)


def test_the_arguments_from_before_the_configs_fill_them():
    cfg, progress = configs.from_arguments(ImpactScanConfig, ("controller", "height_m", "directions", "progress"),
                                           ("raw-core", 1.9), {"directions": np.array([0.0, 1.0]), "progress": False,
                                                               "esc": Escalation(first_n=100.0)},
                                           {"directions": "directions_rad", "esc": "escalation"})
    assert cfg == ImpactScanConfig(controller="raw-core", height_m=1.9, directions_rad=(0.0, 1.0),
                                   escalation=Escalation(first_n=100.0))
    assert progress is False
    with pytest.raises(TypeError, match="given twice"):
        configs.from_arguments(ImpactScanConfig, ("controller",), ("raw-core",), {"controller": "global"})


def test_trial_groups():
    assert Trial().groups() is None and Trial().per_group("height_m") == [1.8]
    t = Trial(height_m=[1.7, 1.9], speed_mps=0.7)
    assert t.groups() == 2 and t.per_group("speed_mps") == [0.7, 0.7]
    with pytest.raises(ValueError, match="must have one length"):
        Trial(height_m=[1.7, 1.9], speed_mps=[0.7, 1.0, 1.3]).groups()


def test_a_trial_record_and_its_fields_walk_alike():
    record = walking.run_walk(Trial("core-clipped", 1.8, 1.0, seconds=1.2, seeds=1, settle_s=0.1), progress=False)
    fields = walking.run_walk("core-clipped", 1.8, 1.0, 1.2, 1, settle_s=0.1, progress=False)
    assert record == fields and record["falls"] == 0 and record["mean_speed_mps"] > 0
    with pytest.raises(TypeError, match="not both"):
        walking.run_walk(Trial(), seconds=1.0)


@pytest.mark.parametrize("protocol", ["impact", "stature", "persistent"])
def test_the_force_protocols_start_their_trials_on_the_core_of_their_params_file(monkeypatch, protocol):
    """``impact-scan``, ``stature-scan`` and ``persistent-force --params F`` build their trials'
    core from F (the file ``walk`` and ``push`` take)."""
    from research.analysis import impact, persistent

    seen = {}

    class Stop(Exception):
        pass

    def fake_start_trials(controller, heights, speeds, seed0=0, checkpoint=None, params_path=None, *a, **k):
        seen["params_path"] = params_path
        raise Stop

    path = "research/control/params/core_1.8m.json"
    monkeypatch.setattr(impact, "start_trials", fake_start_trials)
    monkeypatch.setattr(persistent, "start_trials", fake_start_trials)
    run = {"impact": lambda: impact.impact_scan(ImpactScanConfig(params=path, directions_rad=(0.0,), repeats=1),
                                                 progress=False),
           "stature": lambda: impact.stature_scan(StatureScanConfig(params=path, heights_m=(1.8,), repeats=1),
                                                  progress=False),
           "persistent": lambda: persistent.persistent_force(PersistentForceConfig(params=path, forces_n=(10.0,),
                                                                                   repeats=1), progress=False)}
    with pytest.raises(Stop):
        run[protocol]()
    assert seen["params_path"] == path


def test_push_walks_the_core_of_its_params_file(monkeypatch):
    """``research push --params F`` hands F to the trial (the same core file ``walk`` takes)."""
    from research.analysis import walking

    seen = {}

    def fake_run_walk(trial, progress=True, video_path=None):
        seen["params_path"] = trial.params_path
        return {k: 0 for k in walking.PUSH_KEYS}

    monkeypatch.setattr(walking, "run_walk", fake_run_walk)
    walking.push(PushConfig(params="research/control/params/core_1.8m.json", seeds=1), progress=False)
    assert seen["params_path"] == "research/control/params/core_1.8m.json"
