"""What a trained global policy does with its actions: the deterministic action's mean and spread
per component, at each command (results.md, "held-fast-command": the fine-tuning stages spread
the swing foot's forward residual at 1.3 m/s).

    .venv/bin/python paper_figures/diagnostics/policy_actions.py --checkpoint FILE [--speed 1.0,1.3]
        [--seconds 8] [--from-s 2] [--seeds 10] [--seed 100] [--out FILE.json]

The policy walks ``--seeds`` trials per command at 1.8 m along the straight line from the
standard launch (``analysis.walking.start_trials``, all commands in one batch), on the core its
file names. Every control tick from ``--from-s`` on, the deterministic action (the actor's mean,
clipped to [-1, 1], in units of each component's bound) of the envs still standing is recorded.
Prints, and writes to ``--out``, per command and component: the mean, the 10th and 90th
percentiles, and the mean in the component's own unit (the bound times the mean: m for the foot,
rad/s for the stance rates).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

COMPONENTS = ("foot_forward_m", "foot_left_m", "foot_up_m", "stance_hip_y_rad_s", "stance_hip_x_rad_s",
              "stance_knee_rad_s", "swing_s", "stance_ankle_nm")
"""The residual's components in ``ResidualBounds.scale()`` order (the last two in the extended spaces)."""


def actions(checkpoint: Path, speeds, seconds: float, from_s: float, seeds: int, seed0: int) -> list[dict]:
    """One dict per command: ``speed_cmd``, ``fell`` (of ``seeds``) and, per component,
    ``mean`` / ``p10`` / ``p90`` (in bound units) and ``mean_unit`` (bound x mean)."""
    from research.algos.policy import GlobalPolicy
    from research.analysis.survival import Survival
    from research.analysis.walking import start_trials, trial_loop
    from research.envs.exo_env import CONTROL_DT

    n = len(speeds) * seeds
    heights = [1.8] * n
    env, _, obs = start_trials("core-clipped", heights, [s for s in speeds for _ in range(seeds)], seed0,
                               path="straight")
    policy = GlobalPolicy(env.heights, checkpoint)
    survival = Survival(heights)
    recorded, alive = [], []

    def on_step(k, obs, state, raw):
        survival((k + 1) * CONTROL_DT, obs)
        recorded.append(policy.last_action.clamp(-1, 1).numpy().copy())
        alive.append(survival.alive().copy())

    trial_loop(env, policy, obs, int(round(seconds / CONTROL_DT)), on_step, "policy actions", progress=True)
    env.close()
    first = int(round(from_s / CONTROL_DT))
    acts, standing = np.stack(recorded)[first:], np.stack(alive)[first:]  # (T, n, A), (T, n)
    scale = policy.layer.bounds.scale().numpy()
    rows = []
    for i, speed in enumerate(speeds):
        sl = slice(i * seeds, (i + 1) * seeds)
        a, keep = acts[:, sl], standing[:, sl]
        row = {"speed_cmd": speed, "fell": int(np.isfinite(np.asarray(survival.fell_at[sl], float)).sum())}
        for c in range(a.shape[-1]):
            v = a[..., c][keep]
            if v.size:
                row[COMPONENTS[c]] = {"mean": round(float(v.mean()), 4), "p10": round(float(np.percentile(v, 10)), 4),
                                      "p90": round(float(np.percentile(v, 90)), 4),
                                      "mean_unit": round(float(scale[c] * v.mean()), 5)}
        rows.append(row)
    return rows


def _speeds(text: str) -> list[float]:
    try:
        out = [float(v) for v in text.split(",")]
    except ValueError:
        out = []
    if not out or not all(math.isfinite(v) and 0 < v <= 2 for v in out):
        raise argparse.ArgumentTypeError(f"--speed is a comma-separated list of speeds in (0, 2] m/s, got {text!r}")
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--checkpoint", type=Path, required=True, help="a global policy file (policy.pt)")
    ap.add_argument("--speed", type=_speeds, default=[1.0, 1.3])
    ap.add_argument("--seconds", type=float, default=8.0)
    ap.add_argument("--from-s", type=float, default=2.0, help="record from this time on (s)")
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--seed", type=int, default=100)
    ap.add_argument("--out", type=Path, default=None, help="write the rows as JSON here")
    a = ap.parse_args(argv)
    if not (a.seeds >= 1 and 0 <= a.from_s < a.seconds):
        ap.error("need --seeds >= 1 and 0 <= --from-s < --seconds")
    if not a.checkpoint.is_file():
        print(f"error: no policy file {a.checkpoint}", file=sys.stderr)
        return 2
    rows = actions(a.checkpoint, a.speed, a.seconds, a.from_s, a.seeds, a.seed)
    text = json.dumps({"checkpoint": str(a.checkpoint), "seconds": a.seconds, "from_s": a.from_s, "seed0": a.seed,
                       "seeds": a.seeds, "speeds": rows}, indent=1)
    if a.out is not None:
        a.out.parent.mkdir(parents=True, exist_ok=True)
        a.out.write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
