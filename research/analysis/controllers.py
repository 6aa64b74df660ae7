"""The trials' controllers by name: the core ones, the learned ones, and a user's ``MODULE:FACTORY``.

``check_controller`` answers for a name without importing torch (a ``MODULE:FACTORY`` imports
the user's module, as building it would); ``make_controller`` builds one, importing the
controller's modules only then. Every controller is called ``action, state, raw = c(obs, state)``.
"""

from __future__ import annotations

CORE = ("core-clipped", "raw-core")
"""The paper's core controller, with Eq. 14's friction-cone clip and without (``control.core``,
whose ``CONTROLLERS`` names the same two)."""
LEARNED = ("global", "local")
"""The residual policies on the core (``algos.policy``): one network, or foot-placement and stance networks."""
CONTROLLERS = (*CORE, *LEARNED)
"""Every named controller of the trials."""


def is_custom(name: str) -> bool:
    """Whether ``name`` is a user's factory, ``MODULE:FACTORY`` (``control.custom``)."""
    return ":" in name


def check_controller(name: str) -> str:
    """``name`` if it names a controller; else ValueError saying which names there are. A
    ``MODULE:FACTORY`` must be importable now."""
    if is_custom(name):
        from research.control.custom import CustomControllerError, load_factory

        try:
            load_factory(name)
        except CustomControllerError as e:
            raise ValueError(str(e)) from None
        return name
    if name not in CONTROLLERS:
        raise ValueError(f"unknown controller {name!r}; choose one of {', '.join(CONTROLLERS)} "
                         "or MODULE:FACTORY (research/control/custom.py)")
    return name


def make_controller(name: str, heights, params_path=None, params=None, checkpoint=None):
    """The named controller for a batch of envs (``heights``: one stature each, m): a core one
    with the committed parameters (or ``params``: one CoreParams for every env, or a list of
    one per env), a learned one from ``checkpoint`` (default: the committed policy), or a
    user's ``MODULE:FACTORY`` (``control.custom``)."""
    if is_custom(name):
        if params is not None or params_path is not None or checkpoint is not None:
            raise ValueError(f"controller {name!r} takes no core parameters or checkpoint")
        from research.control.custom import make_custom

        return make_custom(name, heights)
    check_controller(name)
    if name in LEARNED:
        from research.algos.policy import load_policy

        return load_policy(heights, checkpoint, name)
    from dataclasses import replace

    from research.control.core import CoreController, load_params

    if params is not None:
        clip = name == "core-clipped"
        if isinstance(params, (list, tuple)):
            return CoreController(heights, [replace(p, clip=clip) for p in params])
        return CoreController(heights, replace(params, clip=clip))
    return CoreController(heights, load_params(name, params_path))
