"""Test set-up shared by every tier."""

import subprocess
import sys
from pathlib import Path

import pytest
import torch

import research  # noqa: F401  (selects the offscreen GL backend before anything imports mujoco)

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(autouse=True)
def one_torch_thread():
    """Every test starts with torch on one thread (a trainer sets its config's ``threads`` for
    its run). The tests' tensors are small, a few envs: on 2 cores that other processes share,
    a second intra-op thread makes a 400-wide layer on a batch of 2 take 3-40 times as long
    (waiting for a core), and one thread as long as two on idle cores."""
    torch.set_num_threads(1)


class CliResult(subprocess.CompletedProcess):
    """What ``research ARGS`` ended with: ``returncode``, ``stdout`` and ``stderr``, as a subprocess's."""


def run_in_process(args, capsys) -> CliResult:
    """``research ARGS`` in this process through ``research.cli.main``: the exit code it returned, or the
    one it exited with (argparse's ``parser.error`` exits 2); stdout and stderr as printed. An exception
    other than ``SystemExit`` is not caught: it fails the test with its traceback."""
    import research.cli

    args = [str(a) for a in args]
    capsys.readouterr()  # only what this command prints
    try:
        code = research.cli.main(args)
    except SystemExit as e:
        code = e.code
    out = capsys.readouterr()
    if code is None:
        code = 0
    elif not isinstance(code, int):  # sys.exit("message"): the message on stderr, exit 1
        out = out._replace(err=out.err + str(code))
        code = 1
    return CliResult(["research", *args], code, out.out, out.err)


@pytest.fixture
def cli(capsys, monkeypatch):
    """``cli(*args)``: ``research ARGS`` run in this process (torch, TorchRL and MuJoCo already
    imported: no start-up), a ``CliResult``; wandb offline and the working directory the
    repository root, as for the subprocesses these tests ran before."""
    monkeypatch.setenv("WANDB_MODE", "offline")
    monkeypatch.chdir(ROOT)  # relative paths as from the repository root, where the subprocesses ran
    return lambda *args: run_in_process(args, capsys)


def research_command() -> list[str]:
    """The installed ``research`` command (the console script beside this interpreter), or the module."""
    script = Path(sys.executable).with_name("research")
    return [str(script)] if script.is_file() else [sys.executable, "-m", "research.cli"]


@pytest.fixture
def small_ppo_updates(monkeypatch):
    """The ``paper`` PPO preset with 3 minibatches of 8 per iteration, not 100 of 512 (its
    collection, networks and the rest as they are): the command line's tiny training runs then
    spend their seconds on what they test (the run's files, resume, evaluation), not on 100
    optimiser steps of a 3 x 400 network."""
    from dataclasses import replace

    from research.algos import ppo

    small = replace(ppo.PRESETS["paper"], minibatch_size=8, minibatches_per_iteration=3)
    monkeypatch.setitem(ppo.PRESETS, "paper", small)
    return small
