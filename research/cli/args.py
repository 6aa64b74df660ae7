"""Value parsers and checks shared by the commands: stdlib only, so that a bad argument is
refused before torch, TorchRL or MuJoCo is imported."""

from __future__ import annotations

import argparse
import math
from pathlib import Path

from research.envs.body import HeightOutOfRangeError, check_height, check_payload


def height(text: str) -> float:
    """A stature in m within the supported range (``envs.body.check_height``)."""
    try:
        return check_height(float(text))
    except ValueError as e:  # HeightOutOfRangeError included
        raise argparse.ArgumentTypeError(str(e) if isinstance(e, HeightOutOfRangeError) else f"not a number: {text!r}")


def number(text: str) -> float:
    """A finite number."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be finite, got {text}")
    return value


def positive_float(text: str) -> float:
    value = number(text)
    if not value > 0:
        raise argparse.ArgumentTypeError(f"must be > 0, got {text}")
    return value


def nonnegative_float(text: str) -> float:
    value = number(text)
    if not value >= 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {text}")
    return value


def int_at_least(low: int):
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
        if value < low:
            raise argparse.ArgumentTypeError(f"must be >= {low}, got {value}")
        return value

    return parse


positive_int = int_at_least(1)
nonnegative_int = int_at_least(0)


def speed_list(text: str) -> tuple[float, ...]:
    """Comma-separated speeds in (0, 3) m/s."""
    try:
        speeds = tuple(float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated speeds in m/s, got {text!r}") from None
    if not speeds or not all(0 < v < 3 for v in speeds):
        raise argparse.ArgumentTypeError(f"speeds must be in (0, 3) m/s, got {text!r}")
    return speeds


def push_list(text: str) -> tuple[tuple[float, float], ...]:
    """``FORCE@DIRECTION[,...]`` (N @ rad)."""
    try:
        pushes = tuple((float(f), float(d)) for f, d in (item.split("@") for item in text.split(",")))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected FORCE@DIRECTION[,...] (N @ rad), got {text!r}") from None
    if not all(math.isfinite(f) and math.isfinite(d) and f >= 0 for f, d in pushes):
        raise argparse.ArgumentTypeError(f"push forces must be finite and >= 0 N, got {text!r}")
    return pushes


def payload_list(text: str) -> tuple[float, ...]:
    """``KG[,...]``: payloads on the backpack, each in (0, ``body.MAX_PAYLOAD_KG``] kg."""
    try:
        masses = tuple(float(m) for m in text.split(","))
        for m in masses:
            check_payload(m)
    except ValueError as e:
        raise argparse.ArgumentTypeError(f"expected KG[,...] within the supported payloads, got {text!r} ({e})") from None
    if not all(m > 0 for m in masses):
        raise argparse.ArgumentTypeError(f"payloads must be > 0 kg (0 is the walking trial), got {text!r}")
    return masses


def arm(text: str) -> tuple[str, list[str]]:
    """``NAME=RUN_DIR[,RUN_DIR...]``: an ablation arm and its training runs."""
    name, sep, dirs = text.partition("=")
    if not sep or not name or not dirs:
        raise argparse.ArgumentTypeError(f"expected NAME=RUN_DIR[,RUN_DIR...], got {text!r}")
    return name, [d for d in dirs.split(",") if d]


def check_output(parser: argparse.ArgumentParser, path) -> None:
    """Refuse an output path whose folder cannot be created, before any simulation runs."""
    if path is None:
        return
    parent = Path(path).resolve().parent
    try:
        parent.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        parser.error(f"cannot write {path}: {e.strerror}")


def check_checkpoint(parser: argparse.ArgumentParser, controller: str, checkpoint) -> None:
    """A learned controller's policy file must exist (checked at once) and load (checked with
    torch, still before any work); a core controller takes none."""
    learned = ("global", "local")
    if checkpoint is None:
        return
    if controller not in learned:
        parser.error(f"--checkpoint is for a learned controller (global, local), not {controller}")
    if not Path(checkpoint).is_file():
        parser.error(f"no policy checkpoint at {checkpoint}")
    from research.algos.policy import CheckpointError, load_policy

    try:
        load_policy([1.8], checkpoint, controller)
    except CheckpointError as e:
        parser.error(str(e))


def print_result(args: argparse.Namespace, result) -> int:
    """The command's result, as JSON with ``--json``."""
    import json

    print(json.dumps(result, indent=2) if args.json else result)
    return 0
