"""What each trial command runs: one frozen config per command (``research walk``, ``push``,
``impact-scan``, ``stature-scan``, ``persistent-force``, ``waypoints``, ``speed-range``).

The command line is built from these dataclasses: a field is a flag, ``--field-name`` unless
its ``metadata={"flag": ...}`` spells it otherwise; the string literal under a field is the
flag's help; a tuple field takes a comma-separated list; a nested dataclass (``Escalation``,
``PersistentForce``) contributes its fields as flags of their own. ``validate()`` holds every
rule of a config and raises ``ValueError`` with one line naming the flag and the supported
range; the protocols call it before any work.

Supported ranges (``validate``): statures as ``envs.body.check_height``; commanded speeds in
(0, 2] m/s (the controllers walk; 2 m/s is about where people start to run, and it stays
clear of the survival criterion's speed bound, ``survival.MAX_SPEED_MPS``); a push 0-2000 N
(the impact scan's ceiling); persistent forces 0-200 N; every number finite.

Stdlib only (and ``envs.body``, itself stdlib only): the command line imports this module,
and with it no numpy, torch or MuJoCo.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field

from research.analysis.controllers import CORE, LEARNED, check_controller
from research.configs import field_flag
from research.envs.body import MAX_PAYLOAD_KG, check_height

PATH_LOOKAHEAD_M = 3.0
"""On a path, the target is the first waypoint this far ahead (m; training drew targets 3-6 m)."""
STATURE_DIRECTIONS = {"forward": math.pi / 2, "rearward": -math.pi / 2, "lateral": 0.0}
"""Fig. 8's three directions (rad, Fig. 7 convention; lateral: towards the left)."""
PUSH_DIRECTIONS = {"forward": math.pi / 2, "rearward": -math.pi / 2, "left": 0.0, "right": math.pi}
"""The four directions of the 300 N push trials (rad, Fig. 7 convention): the ablations' and
the training evaluation's."""
MAX_SPEED_CMD_MPS = 2.0
"""The fastest speed a trial may command (m/s)."""
MAX_PUSH_N = 2000.0
"""The largest push a trial may apply (N): the impact scan's default ceiling."""
MAX_PERSISTENT_N = 200.0
"""The largest persistent force (N); Fig. 9 goes to 40 N."""


def direction_range(start: float, stop: float, step: float) -> tuple[float, ...]:
    """Directions from ``start`` to ``stop`` inclusive (within 1e-9) every ``step`` rad, the
    values of ``numpy.arange(start, stop + 1e-9, step)`` bit for bit; Fig. 7: -pi/2 to pi/2
    every 0.1 (32 directions)."""
    if not (math.isfinite(start) and math.isfinite(stop) and math.isfinite(step)) or step <= 0:
        raise ValueError(f"directions need finite START:STOP:STEP with STEP > 0, got {start}:{stop}:{step}")
    count = math.ceil((stop + 1e-9 - start) / step)
    if count <= 0:
        raise ValueError(f"empty direction range {start}:{stop}:{step}")
    delta = (start + step) - start  # numpy steps by the first difference
    return tuple(start + k * delta for k in range(count))


def parse_directions(text: str) -> tuple[float, ...]:
    """``--directions``: ``START:STOP:STEP`` in rad (``direction_range``) or a comma list."""
    import argparse

    try:
        if ":" in text:
            start, stop, step = (float(v) for v in text.split(":"))
            return direction_range(start, stop, step)
        return tuple(float(v) for v in text.split(","))
    except ValueError as e:
        raise argparse.ArgumentTypeError(f"expected START:STOP:STEP in rad with a non-empty range, or a comma list, "
                                         f"got {text!r} ({e})") from None


def parse_speeds(text: str) -> tuple[float, ...]:
    """``--speeds``: ``START:STOP:STEP`` in m/s (inclusive, rounded to 4 decimals) or a comma list."""
    import argparse

    try:
        if ":" not in text:
            return tuple(float(v) for v in text.split(","))
        start, stop, step = (float(v) for v in text.split(":"))
        if not step > 0:
            raise ValueError("STEP must be > 0")
        speeds = tuple(round(start + k * step, 4) for k in range(int(math.floor((stop + 1e-9 - start) / step)) + 1))
        if not speeds:
            raise ValueError("empty range")
        return speeds
    except (ValueError, OverflowError) as e:
        raise argparse.ArgumentTypeError(f"expected START:STOP:STEP with a non-empty range, or a comma list of "
                                         f"speeds in m/s, got {text!r} ({e})") from None


def _number(config, name: str, low: float, high: float = math.inf, unit: str = "", low_open: bool = False,
            value=...) -> None:
    """``config.name`` (or ``value``, an item of it) a finite number within the range."""
    v = getattr(config, name) if value is ... else value
    ok = isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
    if ok and (v > low if low_open else v >= low) and v <= high:
        return
    if low == -math.inf and high == math.inf:
        span = ""
    elif high == math.inf:
        span = f" > {low:g}" if low_open else f" >= {low:g}"
    else:
        span = f" in {'(' if low_open else '['}{low:g}, {high:g}]"
    raise ValueError(f"{field_flag(config, name)} must be a finite number{span}{' ' + unit if unit else ''}, got {v!r}")


def _count(config, name: str, low: int) -> None:
    v = getattr(config, name)
    if isinstance(v, bool) or not isinstance(v, int) or v < low:
        raise ValueError(f"{field_flag(config, name)} must be an integer >= {low}, got {v!r}")


def _items(config, name: str) -> tuple:
    v = getattr(config, name)
    if isinstance(v, (str, bytes)) or not hasattr(v, "__len__") or len(v) == 0:
        raise ValueError(f"{field_flag(config, name)} must be a non-empty list, got {v!r}")
    return tuple(v)


def _controller(config) -> None:
    try:
        check_controller(config.controller)
    except ValueError as e:
        raise ValueError(f"--controller: {e}") from None


def _statures(config, name: str) -> None:
    for h in _items(config, name) if isinstance(getattr(config, name), (tuple, list)) else (getattr(config, name),):
        try:
            check_height(h)
        except (TypeError, ValueError) as e:
            raise ValueError(f"{field_flag(config, name)}: {e}") from None


def _speeds(config, name: str) -> None:
    v = getattr(config, name)
    for s in _items(config, name) if isinstance(v, (tuple, list)) else (v,):
        _number(config, name, 0.0, MAX_SPEED_CMD_MPS, "m/s", low_open=True, value=s)


def _common(config) -> None:
    """The rules of the fields every trial config has."""
    _controller(config)
    _count(config, "seed0", 0)
    if config.checkpoint is not None and config.controller not in LEARNED:
        raise ValueError(f"--checkpoint is for a learned controller ({', '.join(LEARNED)}), not {config.controller}")


def _core_params(config) -> None:
    """``config.params``: a core controller's parameter file that exists, or None."""
    if config.params is None:
        return
    if config.controller not in CORE:
        raise ValueError(f"--params is for a core controller ({', '.join(CORE)}), not {config.controller}")
    if not os.path.isfile(config.params):
        raise ValueError(f"--params: no such file {config.params!r}")


def _payload(config) -> None:
    _number(config, "payload_kg", 0.0, MAX_PAYLOAD_KG, "kg")


def from_arguments(cls, order: tuple[str, ...], args: tuple, kwargs: dict, renames: dict | None = None,
                   progress: bool = True):
    """``(config, progress)`` from a protocol's arguments as its signature took them before its
    config (``order``: the old parameter names; ``renames``: old name -> field name), the form
    ``paper_figures/reproduce.py`` calls. None keeps the config's default; lists and arrays
    become tuples."""
    if len(args) > len(order):
        raise TypeError(f"{cls.__name__}: at most {len(order)} positional arguments, got {len(args)}")
    values = dict(zip(order, args))
    twice = sorted(set(values) & set(kwargs))
    if twice:
        raise TypeError(f"{cls.__name__}: {', '.join(twice)} given twice")
    values.update(kwargs)
    progress = values.pop("progress", progress)
    renames = renames or {}
    changes = {}
    for name, value in values.items():
        if value is None:
            continue
        if hasattr(value, "tolist"):  # a numpy array
            value = value.tolist()
        changes[renames.get(name, name)] = tuple(value) if isinstance(value, list) else value
    return cls(**changes), progress


@dataclass(frozen=True)
class Push:
    """A push for every seed: magnitude (N), direction (rad, Fig. 7 convention), duration (s), and
    start time of seed k: ``start_s + k * phase_step_s`` (a different gait phase per seed)."""

    force_n: float
    direction_rad: float
    duration_s: float = 0.1
    start_s: float = 6.0
    phase_step_s: float = 0.07


@dataclass(frozen=True)
class WalkConfig:
    """Walk a controller on a batch of seeds and measure the gait (``research walk``)."""

    controller: str = "core-clipped"
    """core-clipped, raw-core, global (the learned residual policy), local, or your own MODULE:FACTORY
    (research/control/custom.py)"""
    height_m: tuple[float, ...] = field(default=(1.8,), metadata={"flag": "--height"})
    """stature(s), m; several: one group of seeds each, in one batch"""
    speed_mps: tuple[float, ...] = field(default=(1.0,), metadata={"flag": "--speed"})
    """commanded speed(s), m/s, in (0, 2]; several: one group each, as the statures (one broadcasts)"""
    seconds: float = 60.0
    """trial length, s"""
    seeds: int = 10
    """envs per group, one seed each"""
    seed0: int = field(default=0, metadata={"flag": "--seed"})
    """first seed"""
    checkpoint: str | None = None
    """policy file of a learned controller (default: the committed one)"""
    params: str | None = None
    """parameter file of a core controller, CoreParams JSON (default: the committed
    research/control/params/core_1.8m.json)"""
    payload_kg: float = 0.0
    """mass added to the backpack, kg, 0-50: the same body for every controller, which does not
    model it"""
    path: str | None = field(default=None, metadata={"choices": ("straight",)})
    """straight: walk along the line y = 0 (the protocols' path), not towards random targets"""
    log: str | None = None
    """CSV with one row per control step and env"""
    video: str | None = None
    """MP4 of seed 0"""

    def validate(self) -> None:
        _common(self)
        _statures(self, "height_m")
        _speeds(self, "speed_mps")
        lengths = {len(v) for v in (self.height_m, self.speed_mps) if len(v) > 1}
        if len(lengths) > 1:
            raise ValueError("--height and --speed lists must have the same length")
        _number(self, "seconds", 0.0, unit="s", low_open=True)
        _count(self, "seeds", 1)
        if self.path not in (None, "straight"):
            raise ValueError(f"--path must be straight (or absent), got {self.path!r}")
        _core_params(self)
        _payload(self)


@dataclass(frozen=True)
class PushConfig:
    """Push the walking biped once per seed and count the seeds that walk on (``research push``)."""

    controller: str = "core-clipped"
    """core-clipped, raw-core, global (the learned residual policy), local, or your own MODULE:FACTORY
    (research/control/custom.py)"""
    height_m: tuple[float, ...] = field(default=(1.8,), metadata={"flag": "--height"})
    """stature(s), m; several: one group of seeds each, in one batch"""
    speed_mps: tuple[float, ...] = field(default=(1.0,), metadata={"flag": "--speed"})
    """commanded speed(s), m/s, in (0, 2]; several: one group each, as the statures (one broadcasts)"""
    seeds: int = 10
    """envs per group, one seed each; seed k is pushed at 6 + 0.07 k s (a different gait phase each)"""
    seed0: int = field(default=0, metadata={"flag": "--seed"})
    """first seed"""
    checkpoint: str | None = None
    """policy file of a learned controller (default: the committed one)"""
    params: str | None = None
    """parameter file of a core controller, CoreParams JSON (default: the committed
    research/control/params/core_1.8m.json)"""
    path: str | None = field(default=None, metadata={"choices": ("straight",)})
    """straight: walk along the line y = 0 (the protocols' path), not towards random targets"""
    force_n: float = field(default=300.0, metadata={"flag": "--force"})
    """push magnitude, N, 0-2000 (300 N: the paper's goal)"""
    direction_rad: float = field(default=0.0, metadata={"flag": "--direction"})
    """rad: -pi/2 rearward, 0 lateral (to the left), +pi/2 forward (Fig. 7)"""
    duration_s: float = field(default=0.1, metadata={"flag": "--duration"})
    """push duration, s"""
    after_s: float = field(default=5.0, metadata={"flag": "--after"})
    """walking time after the last push, s"""
    payload_kg: float = 0.0
    """mass added to the backpack, kg, 0-50: the same body for every controller, which does not
    model it"""
    video: str | None = None
    """MP4 of seed 0"""

    def push(self) -> Push:
        return Push(force_n=self.force_n, direction_rad=self.direction_rad, duration_s=self.duration_s)

    def seconds(self) -> float:
        """The trial's length: to the last seed's push, and ``after_s`` more."""
        p = self.push()
        return p.start_s + p.phase_step_s * self.seeds + self.after_s

    def validate(self) -> None:
        _common(self)
        _statures(self, "height_m")
        _speeds(self, "speed_mps")
        lengths = {len(v) for v in (self.height_m, self.speed_mps) if len(v) > 1}
        if len(lengths) > 1:
            raise ValueError("--height and --speed lists must have the same length")
        _count(self, "seeds", 1)
        if self.path not in (None, "straight"):
            raise ValueError(f"--path must be straight (or absent), got {self.path!r}")
        _number(self, "force_n", 0.0, MAX_PUSH_N, "N")
        _number(self, "direction_rad", -math.inf, unit="rad")
        _number(self, "duration_s", 0.0, 1.0, "s", low_open=True)
        _number(self, "after_s", 0.0, unit="s", low_open=True)
        _core_params(self)
        _payload(self)


@dataclass(frozen=True)
class Escalation:
    """The impact scans' escalation (``impact`` module docstring): N, s, rad, m/s."""

    first_n: float = field(default=50.0, metadata={"flag": "--first"})
    """first impact, N"""
    step_n: float = field(default=25.0, metadata={"flag": "--step"})
    """impact increment, N"""
    max_n: float = field(default=MAX_PUSH_N, metadata={"flag": "--max-force"})
    """last impact, N, at most 2000"""
    duration_s: float = 0.1
    """length of every impact, s"""
    settle_s: float = 5.0
    """unpushed walking before the first impact, s (its last 2 s give the trial's own speed)"""
    phase_step_s: float = 0.15
    """the first impact of repeat k comes k times this later, s (different gait phases)"""
    jitter_s: float = 0.9
    """every later impact comes a random 0 to this after the recovery, s"""
    min_gap_s: float = 2.0
    """a recovery counts this long after the impact ended at the earliest, s"""
    hold_s: float = 1.0
    """recovered: normal walking for this long without a break, s"""
    timeout_s: float = 10.0
    """no recovery within this after an impact ends the trial, s"""
    max_angle_rad: float = 0.2
    """normal walking: the torso angle P below this, rad"""
    speed_band_mps: float = 0.25
    """normal walking: the 1 s path speed within this of the trial's own unpushed speed, m/s"""

    def validate(self) -> None:
        for name in ("first_n", "step_n"):
            _number(self, name, 0.0, MAX_PUSH_N, "N", low_open=True)
        _number(self, "max_n", self.first_n, MAX_PUSH_N, "N (from --first)")
        for name in ("duration_s", "hold_s", "timeout_s"):
            _number(self, name, 0.0, unit="s", low_open=True)
        _number(self, "settle_s", 2.0, unit="s (the unpushed speed is its last 2 s)")
        for name in ("phase_step_s", "jitter_s", "min_gap_s"):
            _number(self, name, 0.0, unit="s")
        _number(self, "max_angle_rad", 0.0, math.pi, "rad", low_open=True)
        _number(self, "speed_band_mps", 0.0, unit="m/s", low_open=True)

    def max_seconds(self, repeats: int) -> float:
        """An upper bound on a trial's length (s)."""
        impacts = 1 + int((self.max_n - self.first_n) // self.step_n)
        return self.settle_s + repeats * self.phase_step_s + impacts * (self.timeout_s + self.jitter_s + 0.1)


@dataclass(frozen=True)
class ImpactScanConfig:
    """Escalate 0.1 s impacts in every direction until the biped falls (Fig. 7, ``research impact-scan``)."""

    controller: str = "core-clipped"
    """core-clipped, raw-core, global (the learned residual policy), local, or your own MODULE:FACTORY
    (research/control/custom.py)"""
    height_m: float = field(default=1.8, metadata={"flag": "--height"})
    """stature, m"""
    speed_mps: float = field(default=1.0, metadata={"flag": "--speed"})
    """commanded speed, m/s, in (0, 2]"""
    seed0: int = field(default=0, metadata={"flag": "--seed"})
    """first seed"""
    checkpoint: str | None = None
    """policy file of a learned controller (default: the committed one)"""
    params: str | None = None
    """parameter file of a core controller, CoreParams JSON (default: the committed
    research/control/params/core_1.8m.json)"""
    out: str | None = None
    """write the tidy CSV here"""
    directions_rad: tuple[float, ...] = field(default=direction_range(-math.pi / 2, math.pi / 2, 0.1),
                                              metadata={"flag": "--directions", "parse": parse_directions,
                                                        "metavar": "START:STOP:STEP",
                                                        "show": "-1.5708:1.5708:0.1"})
    """push directions, rad (Fig. 7's angle): -pi/2 to pi/2 every 0.1, 32 directions"""
    repeats: int = 6
    """trials per direction"""
    escalation: Escalation = Escalation()
    """the escalation protocol"""

    payload_kg: float = 0.0
    """mass added to the backpack, kg, 0-50: the same body for every controller, which does not
    model it"""
    workers: int = 1
    """processes that share the trials (one thread each; every trial draws from its own stream,
    so the rows are those of one process): as many as the machine has cores"""

    def validate(self) -> None:
        _common(self)
        _payload(self)
        _statures(self, "height_m")
        _speeds(self, "speed_mps")
        for d in _items(self, "directions_rad"):
            _number(self, "directions_rad", -math.inf, unit="rad", value=d)
        _count(self, "repeats", 1)
        _count(self, "workers", 1)
        _core_params(self)
        self.escalation.validate()


@dataclass(frozen=True)
class StatureScanConfig:
    """Forward, rearward and lateral impact scans at every stature (Fig. 8, ``research stature-scan``)."""

    controller: str = "core-clipped"
    """core-clipped, raw-core, global (the learned residual policy), local, or your own MODULE:FACTORY
    (research/control/custom.py)"""
    heights_m: tuple[float, ...] = field(default=(1.4, 1.5, 1.6, 1.7, 1.8, 1.9, 2.0, 2.1, 2.2),
                                         metadata={"flag": "--height"})
    """statures, m"""
    speed_mps: float = field(default=1.0, metadata={"flag": "--speed"})
    """commanded speed, m/s, in (0, 2]"""
    seed0: int = field(default=0, metadata={"flag": "--seed"})
    """first seed"""
    checkpoint: str | None = None
    """policy file of a learned controller (default: the committed one)"""
    params: str | None = None
    """parameter file of a core controller, CoreParams JSON (default: the committed
    research/control/params/core_1.8m.json)"""
    out: str | None = None
    """write the tidy CSV here"""
    repeats: int = 6
    """trials per stature and direction"""
    escalation: Escalation = Escalation()
    """the escalation protocol"""

    payload_kg: float = 0.0
    """mass added to the backpack, kg, 0-50: the same body for every controller, which does not
    model it"""
    workers: int = 1
    """processes that share the trials (one thread each; every trial draws from its own stream,
    so the rows are those of one process): as many as the machine has cores"""

    def validate(self) -> None:
        _common(self)
        _payload(self)
        _statures(self, "heights_m")
        _speeds(self, "speed_mps")
        _count(self, "repeats", 1)
        _count(self, "workers", 1)
        _core_params(self)
        self.escalation.validate()


@dataclass(frozen=True)
class PersistentForce:
    """Timing of the persistent-force protocol (s) and its recovery criterion (m/s, s)."""

    settle_s: float = 8.0
    """unpushed walking before the force, s (at least 4: 1 s speeds and a 3 s reference)"""
    force_s: float = 20.0
    """how long the force pushes, s"""
    after_s: float = 15.0
    """walking after the release, s"""
    phase_step_s: float = 0.15
    """the force on repeat k starts k times this later, s"""
    recovery_band_mps: float = 0.1
    """recovered: the forward speed back within this of its speed before the force, m/s"""
    recovery_hold_s: float = 2.0
    """... and staying there this long, s"""

    def validate(self) -> None:
        _number(self, "settle_s", 4.0, unit="s (1 s speeds and a 3 s reference)")
        for name, unit in (("force_s", "s"), ("after_s", "s"), ("recovery_band_mps", "m/s"), ("recovery_hold_s", "s")):
            _number(self, name, 0.0, unit=unit, low_open=True)
        _number(self, "phase_step_s", 0.0, unit="s")


@dataclass(frozen=True)
class PersistentForceConfig:
    """A constant force for 20 s: survival, speed change, recovery (Fig. 9, ``research persistent-force``)."""

    controller: str = "core-clipped"
    """core-clipped, raw-core, global (the learned residual policy), local, or your own MODULE:FACTORY
    (research/control/custom.py)"""
    height_m: float = field(default=1.8, metadata={"flag": "--height"})
    """stature, m"""
    speed_mps: float = field(default=1.0, metadata={"flag": "--speed"})
    """commanded speed, m/s, in (0, 2]"""
    seed0: int = field(default=0, metadata={"flag": "--seed"})
    """first seed"""
    checkpoint: str | None = None
    """policy file of a learned controller (default: the committed one)"""
    params: str | None = None
    """parameter file of a core controller, CoreParams JSON (default: the committed
    research/control/params/core_1.8m.json)"""
    out: str | None = None
    """write the tidy CSV here"""
    forces_n: tuple[float, ...] = field(default=(10.0, 20.0, 30.0, 40.0), metadata={"flag": "--forces"})
    """force magnitudes, N, 0-200 each"""
    directions: tuple[str, ...] = tuple(STATURE_DIRECTIONS)
    """from forward, rearward, lateral (the torso's heading frame)"""
    repeats: int = 3
    """trials per direction and force"""
    protocol: PersistentForce = PersistentForce()
    """the protocol's timing and recovery criterion"""

    payload_kg: float = 0.0
    """mass added to the backpack, kg, 0-50: the same body for every controller, which does not
    model it"""

    def validate(self) -> None:
        _common(self)
        _payload(self)
        _statures(self, "height_m")
        _speeds(self, "speed_mps")
        for f in _items(self, "forces_n"):
            _number(self, "forces_n", 0.0, MAX_PERSISTENT_N, "N", value=f)
        unknown = [d for d in _items(self, "directions") if d not in STATURE_DIRECTIONS]
        if unknown:
            raise ValueError(f"--directions: unknown {unknown}; choose from {', '.join(STATURE_DIRECTIONS)}")
        _count(self, "repeats", 1)
        _core_params(self)
        self.protocol.validate()


@dataclass(frozen=True)
class WaypointsConfig:
    """Follow waypoint paths: static error, mean error and lag (Fig. 10, ``research waypoints``)."""

    controller: str = "global"
    """core-clipped, raw-core, global (the learned residual policy), local, or your own MODULE:FACTORY
    (research/control/custom.py)"""
    height_m: float = field(default=1.8, metadata={"flag": "--height"})
    """stature, m"""
    speed_mps: float = field(default=1.0, metadata={"flag": "--speed"})
    """commanded speed, m/s, in (0, 2]"""
    seed0: int = field(default=0, metadata={"flag": "--seed"})
    """first seed"""
    checkpoint: str | None = None
    """policy file of a learned controller (default: the committed one)"""
    out: str | None = None
    """write the tidy CSV here"""
    paths: tuple[str, ...] | None = field(default=None, metadata={"flag": "--path"})
    """paths of envs.commands.PATHS (step, low_frequency, medium_frequency, high_frequency); none: all four"""
    seeds: int = 3
    """trials per path"""
    lookahead_m: float = field(default=PATH_LOOKAHEAD_M, metadata={"flag": "--lookahead"})
    """target: the first waypoint this far ahead, m (0: the next one)"""
    max_seconds: float = 60.0
    """a trial ends here at the latest, s (else when the torso passes the last waypoint)"""
    video: str | None = None
    """MP4 of seed 0 on the first path"""
    steer: bool = False
    """turn the core's walking heading towards the target (control.steering)"""

    payload_kg: float = 0.0
    """mass added to the backpack, kg, 0-50: the same body for every controller, which does not
    model it"""

    def validate(self) -> None:
        _common(self)
        _payload(self)
        _statures(self, "height_m")
        _speeds(self, "speed_mps")
        if self.paths is not None:
            from research.envs.commands import PATHS  # numpy: only once a config is checked

            unknown = [p for p in _items(self, "paths") if p not in PATHS]
            if unknown:
                raise ValueError(f"--path: unknown paths {unknown}; choose from {', '.join(PATHS)}")
        _count(self, "seeds", 1)
        _number(self, "lookahead_m", 0.0, 30.0, "m")
        _number(self, "max_seconds", 0.0, unit="s", low_open=True)


@dataclass(frozen=True)
class SpeedRangeConfig:
    """Commanded against walked speed, Sec. 6's "steady pace" (``research speed-range``)."""

    controller: str = "core-clipped"
    """core-clipped, raw-core, global (the learned residual policy), local, or your own MODULE:FACTORY
    (research/control/custom.py)"""
    height_m: float = field(default=1.8, metadata={"flag": "--height"})
    """stature, m"""
    seed0: int = field(default=0, metadata={"flag": "--seed"})
    """first seed"""
    checkpoint: str | None = None
    """policy file of a learned controller (default: the committed one)"""
    out: str | None = None
    """write the tidy CSV here"""
    speeds_mps: tuple[float, ...] = field(default=(0.7, 0.8, 0.9, 1.0, 1.1, 1.2, 1.3),
                                          metadata={"flag": "--speeds", "parse": parse_speeds,
                                                    "metavar": "START:STOP:STEP", "show": "0.7:1.3:0.1"})
    """commanded speeds, m/s, each in (0, 2]"""
    seeds: int = 6
    """trials per speed"""
    seconds: float = 30.0
    """trial length, s"""
    settle_s: float = 5.0
    """the walked speed is measured after this, s"""

    payload_kg: float = 0.0
    """mass added to the backpack, kg, 0-50: the same body for every controller, which does not
    model it"""

    def validate(self) -> None:
        _common(self)
        _payload(self)
        _statures(self, "height_m")
        _speeds(self, "speeds_mps")
        _count(self, "seeds", 1)
        _number(self, "settle_s", 0.0, unit="s")
        if not (isinstance(self.seconds, (int, float)) and math.isfinite(self.seconds)
                and self.seconds > self.settle_s + 1.0):
            raise ValueError(f"--seconds must be a finite number > --settle-s + 1 ({self.settle_s + 1.0:g}) s, "
                             f"got {self.seconds!r}")
