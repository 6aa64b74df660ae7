"""How much residual the core's gait takes at a command before it falls: the core walked with a
constant residual action, condition by condition (results.md, "held-fast-command").

    .venv/bin/python paper_figures/diagnostics/core_margin.py [--speed 1.3] [--seconds 60]
        [--seeds 10] [--seed 100] [--params FILE] [--condition NAME:A0,A1,A2,A3,A4,A5[~D] ...]
        [--foot-filter-s T] [--out FILE.json]

A condition may end in ``~D`` (``NAME:A0,...,A5~D``): the forward component then also dithers,
a fresh uniform draw in [-D, D] on every control tick and env (a generator seeded from
``--seed``), as a policy's forward residual moves from tick to tick. ``--foot-filter-s T``
low-passes the foot residual before it moves the target (``ResidualBounds.foot_filter_s``).

Each condition is one constant action of the paper's action space (``ResidualBounds()``: the
swing foot's forward / left / up target residual and the stance hip-y / hip-x / knee rates, each
in [-1, 1] of its bound), applied on every control tick through the symmetric residual layer
(``ResidualLayer(symmetric=True)``): the action is the one of the mirrored world whenever the right
leg stands, so a positive lateral component moves either swing foot inwards (towards the stance
leg), as the trained policies' did. The default conditions are the residuals those policies
applied on average (the core alone; the landing raised by 5 and 10 mm; the step narrowed by
2 and 3 cm). All conditions and seeds walk in one batch, 1.8 m, along the straight line from the
standard launch. Prints, and writes to ``--out``, per condition: the falls and their times, and
the forward speed of the survivors after 5 s.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import torch

DEFAULT_CONDITIONS = ("core:0,0,0,0,0,0", "raised_5mm:0,0,0.1,0,0,0", "raised_10mm:0,0,0.2,0,0,0",
                      "narrower_2cm:0,0.2,0,0,0,0", "narrower_3cm:0,0.3,0,0,0,0")
"""NAME:action; the bounds are 0.15 / 0.10 / 0.05 m and 1.0 / 1.0 / 0.5 rad/s."""
SPEED_FROM_S = 5.0


class ConstantResidual:
    """A controller ``(obs, state) -> (action, state, raw)``: the core under a fixed residual
    action (B, 6) through the symmetric ``ResidualLayer``."""

    def __init__(self, layer, action: torch.Tensor, dither: torch.Tensor | None = None, seed: int = 0):
        self.layer, self.action, self.dither = layer, action, dither
        self.rng = torch.Generator().manual_seed(seed)

    def initial_state(self, obs):
        return self.layer.initial_state(obs)

    def __call__(self, obs, state):
        _, state = self.layer.observe(obs, state)
        action = self.action
        if self.dither is not None:  # the forward component moved from tick to tick
            from research.analysis.walking import uniform_draws

            noise = uniform_draws(self.rng, action.shape[0])
            action = torch.cat([action[:, :1] + (self.dither * noise)[:, None], action[:, 1:]], -1)
        return self.layer.act(obs, state, action)


def parse_condition(text: str) -> tuple[str, list[float]] | tuple[str, list[float], float]:
    """``NAME:A0,...,A5`` -> (name, action); ``NAME:A0,...,A5~D`` -> (name, action, dither)."""
    name, sep, values = text.partition(":")
    values, tilde, dither_text = values.partition("~")
    try:
        action = [float(v) for v in values.split(",")]
        dither = float(dither_text) if tilde else 0.0
    except ValueError:
        action, dither = [], 0.0
    if (not sep or not name or len(action) != 6 or not all(np.isfinite(action)) or not np.isfinite(dither)
            or dither < 0):
        raise argparse.ArgumentTypeError(f"a condition is NAME:A0,A1,A2,A3,A4,A5 (six finite numbers), "
                                         f"optionally ~D (a dither >= 0), got {text!r}")
    return (name, action, dither) if tilde else (name, action)


def margin(conditions, speed: float, seconds: float, seeds: int, seed0: int, params=None,
           foot_filter_s: float = 0.0) -> list[dict]:
    """One dict per condition: ``name``, ``action``, ``fell`` (of ``seeds``), ``fell_at_s`` and the
    survivors' mean forward speed after ``SPEED_FROM_S`` s (m/s)."""
    from research.algos.residual import ResidualBounds, ResidualLayer
    from research.analysis.survival import Survival
    from research.analysis.walking import start_trials, trial_loop
    from research.envs.exo_env import CONTROL_DT

    n = len(conditions) * seeds
    heights = [1.8] * n
    env, _, obs = start_trials("core-clipped", heights, [speed] * n, seed0, path="straight")
    layer = ResidualLayer(env.heights, "core-clipped", ResidualBounds(foot_filter_s=foot_filter_s), symmetric=True,
                          params=params)
    action = torch.tensor([c[1] for c in conditions for _ in range(seeds)], dtype=torch.float32)
    dithers = [c[2] if len(c) > 2 else 0.0 for c in conditions]
    dither = (torch.tensor([d for d in dithers for _ in range(seeds)], dtype=torch.float32)
              if any(dithers) else None)
    survival = Survival(heights)
    ticks = int(round(seconds / CONTROL_DT))
    k_from = int(round(SPEED_FROM_S / CONTROL_DT))
    x_from, x_last = np.zeros(n), np.zeros(n)
    touches, first_touch = np.zeros(n, int), np.full(n, np.nan)

    def on_step(k, obs, state, raw):
        survival((k + 1) * CONTROL_DT, obs)
        touch = (obs[("reward_terms", "leg_contact")][:, 0].numpy() < 0) & survival.alive()
        touches[:] += touch
        first_touch[:] = np.where(np.isnan(first_touch) & touch, (k + 1) * CONTROL_DT, first_touch)
        x = (obs["torso_pos"] + obs["com_pos"]).numpy()[:, 0]
        if k + 1 == k_from:
            x_from[:] = x
        x_last[:] = x

    trial_loop(env, ConstantResidual(layer, action, dither, seed0), obs, ticks, on_step, "core margin", progress=True)
    env.close()
    return _rows(conditions, seeds, survival.fell_at, x_last, x_from, seconds, touches, first_touch)


def _rows(conditions, seeds, fell_at, last_x, x_from, seconds, touches=None, first_touch=None) -> list[dict]:
    out = []
    for c, (name, action, *dither) in enumerate(conditions):
        sl = slice(c * seeds, (c + 1) * seeds)
        f = np.asarray(fell_at[sl], float)
        alive = np.isnan(f)
        v = (np.asarray(last_x[sl])[alive] - x_from[sl][alive]) / (seconds - SPEED_FROM_S)
        out.append({"name": name, "action": action, "fell": int((~alive).sum()),
                    "fell_at_s": [round(float(t), 2) for t in f[~alive]],
                    "speed_mps": round(float(v.mean()), 4) if v.size else None})
        if dither:
            out[-1]["dither"] = dither[0]
        if touches is not None:  # control steps with a leg touching the other, before any fall
            t0 = np.asarray(first_touch[sl], float)
            out[-1].update(touch_steps=[int(t) for t in touches[sl]],
                           first_touch_s=[None if np.isnan(t) else round(float(t), 2) for t in t0])
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--speed", type=float, default=1.3)
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--seed", type=int, default=100)
    ap.add_argument("--params", type=Path, default=None, help="a core parameter file (default: the committed one)")
    ap.add_argument("--condition", type=parse_condition, action="append", default=None,
                    help="NAME:A0,...,A5[~D], repeatable (default: " + " ".join(DEFAULT_CONDITIONS) + ")")
    ap.add_argument("--foot-filter-s", type=float, default=0.0,
                    help="low-pass the foot residual with this time constant (s; ResidualBounds.foot_filter_s)")
    ap.add_argument("--out", type=Path, default=None, help="write the rows as JSON here")
    a = ap.parse_args(argv)
    if not (a.seconds > SPEED_FROM_S and a.seeds >= 1 and np.isfinite(a.speed) and a.speed > 0
            and np.isfinite(a.foot_filter_s) and a.foot_filter_s >= 0):
        ap.error(f"need --seconds > {SPEED_FROM_S}, --seeds >= 1, a positive --speed and --foot-filter-s >= 0")
    params = None
    if a.params is not None:
        if not a.params.is_file():
            print(f"error: no parameter file {a.params}", file=sys.stderr)
            return 2
        from research.control.core import load_params

        params = load_params("core-clipped", a.params)
    conditions = a.condition or [parse_condition(c) for c in DEFAULT_CONDITIONS]
    rows = margin(conditions, a.speed, a.seconds, a.seeds, a.seed, params, a.foot_filter_s)
    text = json.dumps({"speed_cmd": a.speed, "seconds": a.seconds, "seed0": a.seed, "seeds": a.seeds,
                       "foot_filter_s": a.foot_filter_s,
                       "conditions": rows}, indent=1)
    if a.out is not None:
        a.out.parent.mkdir(parents=True, exist_ok=True)
        a.out.write_text(text)
    for r in rows:
        print(f"{r['name']:>16}  fell {r['fell']} of {a.seeds} {r['fell_at_s']}  speed {r['speed_mps']}"
              f"  touch steps {r['touch_steps']}  first {r['first_touch_s']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
