"""Your own controller in every trial and protocol: ``--controller package.module:factory``.

Every command that takes ``--controller`` (``research walk``, ``push``, ``impact-scan``,
``stature-scan``, ``persistent-force``, ``waypoints``, ``speed-range``) also takes an import
path ``MODULE:FACTORY``. The module must be importable (installed, or on ``PYTHONPATH``).
The trial batch then calls ``FACTORY(heights_m)`` once, with one stature per env (a list of
floats, m), and runs what it returns on the same env, perturbations and metrics as the
paper's controllers. ``MODULE:FACTORY(name=value, ...)`` passes literal keyword arguments
too (``FACTORY(heights_m, name=value, ...)``), for sweeps from the command line.

The contract (the one ``CoreController`` and the learned policies keep)::

    ctrl = FACTORY(heights_m)                     # one object for the whole batch of N envs
    state = ctrl.initial_state(obs)               # any object: the controller's memory
    action, state, raw = ctrl(obs, state)         # once per 50 Hz control tick

* ``obs``: the env's observation TensorDict, batch [N] (``envs/exo_env.py`` lists its keys:
  torso pose and velocities, COM relative to the torso, ``joint_pos`` / ``joint_vel`` (N, 12)
  ordered as ``envs.mjcf.JOINT_NAMES``, contacts, sole positions, target, target speed).
* ``action``: the joints' PD command of this tick, a TensorDict or dict of five (N, 12)
  float tensors: ``q_target``, ``qd_target``, ``tau_ff``, ``kp``, ``kd``. The env applies
  ``tau = kp (q_target - q) + kd (qd_target - qd) + tau_ff`` at every 2 ms physics step,
  clamped to each joint's torque limit (hip and knee 200 N m, ankle 150 N m); kp = kd = 0 is
  pure torque control.
* ``raw``: a dict of tensors for the metrics, possibly empty. A ``foot_target`` entry
  ((N, 3), the commanded swing-foot target relative to the COM, world axes) adds the landing
  metrics of ``research walk``; ``left_cone`` ((N,) bool) adds Eq. 14's engagement to the
  impact scan.

Gait metrics (steps, cadence, clearance) come from the controller's own gait phase when its
state has one (``state.gait``, as the core's), else from the feet's contacts
(``analysis.walking.ContactGait``). The torso's yaw is measured against ``state.heading``
where the state has one, else against the world's +x (the protocols walk along it).

``research.examples.hip_assist:make`` is a worked example: the committed core controller with
a swing-phase hip-flexion assist added to its torques.
"""

from __future__ import annotations

import ast
import functools
import importlib

import torch

COMMAND_KEYS = ("q_target", "qd_target", "tau_ff", "kp", "kd")
"""The env's joint command: what a controller's ``action`` must hold, each (N, 12)."""


class CustomControllerError(Exception):
    """A ``MODULE:FACTORY`` controller that cannot be imported, built or run."""


def is_custom(name: str) -> bool:
    """Whether a ``--controller`` value names a user's factory (``MODULE:FACTORY``)."""
    return ":" in name


def parse_spec(spec: str) -> tuple[str, str, dict]:
    """``MODULE:FACTORY`` or ``MODULE:FACTORY(name=value, ...)`` (literal values: numbers,
    strings, booleans, None, tuples, lists) as (module, factory, keyword arguments)."""
    module_name, _, call = spec.partition(":")
    call = call.strip()
    name, kwargs = call, {}
    if "(" in call:
        try:
            node = ast.parse(call, mode="eval").body
            if not isinstance(node, ast.Call) or not isinstance(node.func, ast.Name) or node.args:
                raise ValueError("only keyword arguments")
            for k in node.keywords:
                if k.arg is None:
                    raise ValueError("no **kwargs")
                try:
                    kwargs[k.arg] = ast.literal_eval(k.value)
                except ValueError:
                    raise ValueError(f"{k.arg}: not a literal (a number, string, True, False, None, tuple "
                                     "or list)") from None
            name = node.func.id
        except (SyntaxError, ValueError) as e:
            raise CustomControllerError(f"controller {spec!r}: cannot read {call!r} as FACTORY(name=value, ...): "
                                        f"{e}") from None
    if not module_name or not name.isidentifier():
        raise CustomControllerError(f"controller {spec!r}: expected MODULE:FACTORY, e.g. "
                                    "research.examples.hip_assist:make or research.examples.hip_assist:make(assist_nm=20)")
    return module_name, name, kwargs


def load_factory(spec: str):
    """The callable that ``spec`` names, with its keyword arguments bound (``parse_spec``); a
    CustomControllerError says why not."""
    module_name, attr, kwargs = parse_spec(spec)
    try:
        module = importlib.import_module(module_name)
    except Exception as e:  # ImportError, or the module's own error while importing
        raise CustomControllerError(f"controller {spec!r}: cannot import {module_name}: "
                                    f"{type(e).__name__}: {e}") from None
    factory = getattr(module, attr, None)
    if factory is None or not callable(factory):
        raise CustomControllerError(f"controller {spec!r}: {module_name} has no callable {attr!r}")
    return functools.partial(factory, **kwargs) if kwargs else factory


def make_custom(spec: str, heights_m):
    """``FACTORY(heights_m)`` of ``spec``, checked against the contract on its first tick."""
    heights = [float(h) for h in heights_m]
    try:
        ctrl = load_factory(spec)(heights)
    except CustomControllerError:
        raise
    except Exception as e:
        raise CustomControllerError(f"controller {spec!r}: the factory failed: {type(e).__name__}: {e}") from None
    missing = [m for m in ("initial_state", "__call__") if not callable(getattr(ctrl, m, None))]
    if isinstance(ctrl, type):
        raise CustomControllerError(f"controller {spec!r}: the factory returned the class {ctrl.__name__}, "
                                    "not an instance of it")
    if missing:
        raise CustomControllerError(f"controller {spec!r}: the factory's {type(ctrl).__name__} has no "
                                    f"{' or '.join(missing)} (see research/control/custom.py)")
    return CheckedController(ctrl, spec, len(heights))


class NotSteerableError(CustomControllerError):
    """Steering asked of a controller whose state is not the core's."""


class CheckedController:
    """A user's controller, its first tick checked against the contract and every error it
    raises turned into a one-line CustomControllerError (with the tick), rather than a
    traceback from deep in a trial; the checks cost nothing after the first tick."""

    def __init__(self, ctrl, spec: str, batch: int):
        self.ctrl, self.spec, self.batch = ctrl, spec, batch
        self.checked, self.ticks = False, 0

    def __getattr__(self, name):  # everything else (steers, ...) is the user's object's
        if name.startswith("__") or name == "ctrl":  # copy, pickle and a half-built object
            raise AttributeError(name)
        return getattr(self.ctrl, name)

    def _failed(self, what: str, e: Exception) -> CustomControllerError:
        return CustomControllerError(f"controller {self.spec!r}: {what} failed: {type(e).__name__}: {e}")

    def initial_state(self, obs):
        try:
            return self.ctrl.initial_state(obs)
        except Exception as e:
            raise self._failed("initial_state", e) from None

    def __call__(self, obs, state):
        try:
            out = self.ctrl(obs, state)
        except Exception as e:
            raise self._failed(f"tick {self.ticks}", e) from None
        self.ticks += 1
        if not self.checked:
            self._check(out)
            self.checked = True
        return out

    def _check(self, out) -> None:
        where = f"controller {self.spec!r}"
        if not isinstance(out, tuple) or len(out) != 3:
            raise CustomControllerError(f"{where}: a tick must return (action, state, raw), got {type(out).__name__}")
        action, _, raw = out
        keys = set(action.keys()) if hasattr(action, "keys") else set()
        missing = [k for k in COMMAND_KEYS if k not in keys]
        if missing:
            raise CustomControllerError(f"{where}: the action lacks {', '.join(missing)} "
                                        f"(it needs {', '.join(COMMAND_KEYS)}, each ({self.batch}, 12))")
        for k in COMMAND_KEYS:
            v = action[k]
            if not isinstance(v, torch.Tensor) or tuple(v.shape) != (self.batch, 12):
                shape = tuple(v.shape) if isinstance(v, torch.Tensor) else type(v).__name__
                raise CustomControllerError(f"{where}: action[{k!r}] must be a ({self.batch}, 12) tensor, got {shape}")
            if not torch.isfinite(v).all():
                raise CustomControllerError(f"{where}: action[{k!r}] is not finite on the first tick")
        if not isinstance(raw, dict):
            raise CustomControllerError(f"{where}: raw must be a dict (possibly empty), got {type(raw).__name__}")


class GymPolicy:
    """A policy of the gymnasium env ``ExoBiped-v0`` (``envs/gym_env.py``) as a trial
    controller, for policies trained with another RL library: ``policy`` maps a batch of
    that env's observations, (N, 64) float32, to a batch of its actions, (N, 36); the joint
    gains are the model's defaults, as in that env. A factory returns it, e.g. with
    Stable-Baselines3::

        def make(heights_m):
            model = PPO.load("exo_ppo.zip")
            return GymPolicy(lambda obs: model.predict(obs, deterministic=True)[0])

    The metrics' steps then come from the contacts (the policy keeps no gait phase).
    """

    def __init__(self, policy):
        if not callable(policy):
            raise CustomControllerError(f"GymPolicy needs a callable policy, got {type(policy).__name__}")
        self.policy = policy

    def initial_state(self, obs):
        return None

    def __call__(self, obs, state):
        from research.envs.gym_env import ACTION_SIZE, joint_command, observation_vector

        x = observation_vector(obs)
        a = self.policy(x)
        if isinstance(a, torch.Tensor):  # a torch policy's output, on any device
            a = a.detach().cpu().numpy()
        try:
            action = joint_command(a)
        except ValueError as e:
            raise CustomControllerError(f"GymPolicy: the policy's action for a ({x.shape[0]}, {x.shape[1]}) batch: "
                                        f"{e} (the gym env's {ACTION_SIZE})") from None
        return action, state, {}

