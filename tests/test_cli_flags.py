"""The command line answers at once: a bad argument exits 2 with one line and ``--help`` prints,
each in under 2.5 s, because building the parser and checking arguments import no torch."""

import subprocess
import sys
import time
from pathlib import Path

import pytest

RESEARCH = Path(sys.executable).with_name("research")
BUDGET_S = 2.5


def timed(*args) -> tuple[subprocess.CompletedProcess, float]:
    """The installed ``research`` command, best wall time of two tries (the first pays the
    disk cache)."""
    runs = []
    for _ in range(2):
        t0 = time.perf_counter()
        r = subprocess.run([str(RESEARCH), *args], capture_output=True, text=True, timeout=60)
        runs.append((r, time.perf_counter() - t0))
    return min(runs, key=lambda run: run[1])


@pytest.mark.parametrize("args, message", [
    (["walk", "--controller", "pid"], "unknown controller 'pid'"),
    (["push", "--height", "2.5"], "outside the supported range [1.3, 2.3] m"),
    (["train", "--method", "global", "--iterations", "1", "--run-dir", "/nonexistent/x", "--pushes", "0.5:100:400"],
     "--pushes RATE:LOW:HIGH is now --pushes RATE --push-range LOW:HIGH"),
])
def test_a_bad_argument_exits_2_with_one_line_at_once(args, message):
    r, seconds = timed(*args)
    assert r.returncode == 2
    assert r.stderr.count("\n") == 1 and message in r.stderr and r.stdout == ""
    assert seconds < BUDGET_S, f"{seconds:.2f} s"


@pytest.mark.parametrize("command", ["train", "impact-scan"])
def test_help_prints_at_once(command):
    r, seconds = timed(command, "--help")
    assert r.returncode == 0 and "usage: research" in r.stdout
    assert seconds < BUDGET_S, f"{seconds:.2f} s"


@pytest.mark.parametrize("args, message", [
    (["walk", "--speed", "inf"], "must be finite"),
    (["walk", "--speed", "5"], "--speed must be a finite number in (0, 2] m/s"),
    (["push", "--force", "100000", "--seeds", "2"], "--force must be a finite number in [0, 2000] N"),
    (["persistent-force", "--forces", "10,500"], "--forces must be a finite number in [0, 200] N"),
    (["speed-range", "--speeds", "0.7,2.5"], "--speeds must be a finite number in (0, 2] m/s"),
    (["impact-scan", "--directions", "1:0:0.1"], "empty direction range"),
])
def test_out_of_range_forces_and_speeds_exit_2_naming_the_range(capsys, args, message):
    from research.cli import main

    with pytest.raises(SystemExit) as exit_:
        main(args)
    assert exit_.value.code == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1, err


def test_every_flag_of_a_protocol_is_a_field_of_its_config():
    """The parser is generated: each protocol's flags are exactly its config's fields (nested
    ones flattened) plus --no-progress, --json and --help."""
    import dataclasses

    from research.cli import build_parser
    from research.cli.trials import PROTOCOLS

    def leaf_fields(cls):
        for f in dataclasses.fields(cls):
            if dataclasses.is_dataclass(f.type if not isinstance(f.type, str) else getattr(cls(), f.name)):
                yield from leaf_fields(type(getattr(cls(), f.name)))
            else:
                yield f.name

    sub = next(a for a in build_parser()._actions if a.dest == "command").choices
    for name, (config, _, _) in PROTOCOLS.items():
        dests = {a.dest for a in sub[name]._actions} - {"help", "no_progress", "json", "func", "parser", "command"}
        assert dests == set(leaf_fields(config)), name
