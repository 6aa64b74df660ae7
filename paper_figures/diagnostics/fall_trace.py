"""How a policy falls at a held command, footstep by footstep, beside the core on the same seeds
(results.md, "held-fast-command").

    .venv/bin/python paper_figures/diagnostics/fall_trace.py POLICY.pt [--speed 1.3] [--seconds 30]
        [--seeds 6] [--seed 100] [--out DIR]

Walks the deterministic policy and its own core (``core-clipped`` with the policy file's core
parameters) at 1.8 m along the straight line, the same seeds and launch. Every touchdown gives
one row of ``DIR/footsteps.csv``: the step's length and width (m), its time since the last touchdown (s), the
forward COM speed, the torso's pitch and roll (rad), the COM's lateral offset from the new
stance foot (m), the control ticks of the step at whose end a geom of one leg touched one of
the other (``leg_contact_ticks``) and the policy's mean residual action over the step (six components in
[-1, 1], the foot's forward / left / up target and the stance hip-y / hip-x / knee rates).
``DIR/summary.json`` compares, for each fallen seed, its last 3 steps before the fall with its
steps 10-5 s before it, and the core's steps at the same times; ``DIR/fall_trace.png`` draws
the first fallen seed's series beside the core's.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from pathlib import Path

import mujoco
import numpy as np

from research.analysis.configs import PATH_LOOKAHEAD_M
from research.analysis.survival import Survival
from research.analysis.walking import start_trials, trial_loop
from research.envs.physics import STATE_SPEC

ACTION_NAMES = ("foot_fwd", "foot_left", "foot_up", "hip_y_rate", "hip_x_rate", "knee_rate")
COLUMNS = ("controller", "seed", "t", "step_length_m", "step_width_m", "step_time_s", "speed_mps", "pitch_rad",
           "roll_rad", "com_over_stance_m", "leg_contact_ticks", *ACTION_NAMES)


def _legs_touch(physics) -> np.ndarray:
    """(N,) True where a left-leg geom touches a right-leg geom (``mjcf._LEG_BITS``: the legs'
    geoms have contype 2 and 4) at the end of the control period: one mj_forward per env. Not
    ``physics.leg_touch`` (any substep, which also counts the brief touches of the core's gait):
    results.md's per-step touch counts are of this end-of-period check."""
    out = np.zeros(physics.num_envs, bool)
    for i, m in enumerate(physics.models):
        d = physics._scratch[id(m)]
        mujoco.mj_setState(m, d, physics.state[i], STATE_SPEC)
        mujoco.mj_forward(m, d)
        types = {(int(m.geom_contype[c.geom1]), int(m.geom_contype[c.geom2])) for c in d.contact[:d.ncon]}
        out[i] = (2, 4) in types or (4, 2) in types
    return out


def _pitch_roll(quat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    w, x, y, z = quat.T
    pitch = np.arcsin(np.clip(2 * (w * y - z * x), -1, 1))
    roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    return pitch, roll


def trace(controller: str, checkpoint: str | None, params, speed: float, seconds: float, seeds: int, seed0: int):
    """Footstep rows (dicts) and the fall times (n,) of one controller."""
    heights = [1.8] * seeds
    env, ctrl, obs = start_trials(controller, heights, [speed] * seeds, seed0, checkpoint, None, params,
                                  path="straight", lookahead_m=PATH_LOOKAHEAD_M)
    rec = ctrl if controller == "global" else None  # a GlobalPolicy: its last_action
    survival = Survival(heights)
    n = seeds
    acc, ticks, touch = np.zeros((n, len(ACTION_NAMES))), np.zeros(n), np.zeros(n, int)
    last_td = np.full(n, np.nan)
    last_sole = np.full((n, 2), np.nan)
    rows = []

    def on_step(k, obs, state, raw):
        t = (k + 1) * 0.02
        survival(t, obs)
        alive = survival.alive()
        if rec is not None:
            acc[:] += rec.last_action.clamp(-1, 1).numpy()
            ticks[:] += 1
        touch[:] += _legs_touch(env.physics)
        td = raw["touchdown"].numpy()
        stance = raw["stance"].numpy()
        soles = obs["sole_pos"].numpy().reshape(n, 2, 3)
        com = (obs["torso_pos"] + obs["com_pos"]).numpy()
        v = (obs["torso_linvel"] + obs["com_vel"]).numpy()
        pitch, roll = _pitch_roll(obs["torso_quat"].numpy())
        for i in np.nonzero(td & alive)[0]:
            sole = soles[i, stance[i], :2]
            row = {"controller": controller, "seed": seed0 + i, "t": round(t, 3),
                   "step_length_m": sole[0] - last_sole[i, 0], "step_width_m": abs(sole[1] - last_sole[i, 1]),
                   "step_time_s": t - last_td[i], "speed_mps": v[i, 0], "pitch_rad": pitch[i], "roll_rad": roll[i],
                   "com_over_stance_m": com[i, 1] - sole[1], "leg_contact_ticks": int(touch[i])}
            mean = acc[i] / max(ticks[i], 1)
            row.update({a: (mean[j] if rec is not None else 0.0) for j, a in enumerate(ACTION_NAMES)})
            rows.append(row)
            last_td[i], last_sole[i] = t, sole
            acc[i], ticks[i], touch[i] = 0.0, 0, 0

    trial_loop(env, ctrl, obs, int(round(seconds / 0.02)), on_step, f"trace {controller}", progress=True,
               stop=lambda: not survival.alive().any())
    env.close()
    return rows, survival.fell_at


def _window(rows, seed, lo, hi, keys):
    sel = [r for r in rows if r["seed"] == seed and lo <= r["t"] < hi and np.isfinite(r["step_time_s"])]
    return {k: round(float(np.mean([r[k] for r in sel])), 4) if sel else None for k in keys} | {"steps": len(sel)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("policy")
    ap.add_argument("--speed", type=float, default=1.3)
    ap.add_argument("--seconds", type=float, default=30.0)
    ap.add_argument("--seeds", type=int, default=6)
    ap.add_argument("--seed", type=int, default=100)
    ap.add_argument("--out", type=Path, default=Path("runs/fall_trace"))
    a = ap.parse_args(argv)
    if not Path(a.policy).is_file():
        print(f"error: no policy file {a.policy}", file=sys.stderr)
        return 2
    from research.algos.policy import core_params, load_policy_file
    from research.algos.config import TrainConfig

    data = load_policy_file(a.policy)
    params = core_params(data, TrainConfig.from_dict(data["config"]).controller)
    pol_rows, pol_fell = trace("global", a.policy, None, a.speed, a.seconds, a.seeds, a.seed)
    core_rows, core_fell = trace("core-clipped", None, params, a.speed, a.seconds, a.seeds, a.seed)
    a.out.mkdir(parents=True, exist_ok=True)
    with open(a.out / "footsteps.csv", "w", newline="") as f:
        w = csv.DictWriter(f, COLUMNS)
        w.writeheader()
        w.writerows({k: (round(v, 5) if isinstance(v, float) else v) for k, v in r.items()}
                    for r in pol_rows + core_rows)
    keys = COLUMNS[3:]
    summary = {"policy": a.policy, "speed_cmd": a.speed, "seconds": a.seconds, "seed0": a.seed,
               "policy_fell_at_s": [None if np.isnan(x) else round(float(x), 2) for x in pol_fell],
               "core_fell_at_s": [None if np.isnan(x) else round(float(x), 2) for x in core_fell], "seeds": []}
    for i, t_fall in enumerate(pol_fell):
        if np.isnan(t_fall):
            continue
        seed = a.seed + i
        last = [r for r in pol_rows if r["seed"] == seed][-3:]
        t0 = last[0]["t"] if last else t_fall
        summary["seeds"].append({
            "seed": seed, "fell_at_s": round(float(t_fall), 2),
            "policy_last_3_steps": _window(pol_rows, seed, t0, t_fall + 1, keys),
            "policy_10_to_5_s_before": _window(pol_rows, seed, t_fall - 10, t_fall - 5, keys),
            "core_same_last_window": _window(core_rows, seed, t0, t_fall + 1, keys),
            "core_10_to_5_s_before": _window(core_rows, seed, t_fall - 10, t_fall - 5, keys)})
    (a.out / "summary.json").write_text(json.dumps(summary, indent=1))
    print(json.dumps(summary, indent=1))
    _plot(pol_rows, core_rows, summary, a.out / "fall_trace.png")
    return 0


def _plot(pol_rows, core_rows, summary, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if not summary["seeds"]:
        return
    seed = summary["seeds"][0]["seed"]
    panels = ("speed_mps", "step_length_m", "step_time_s", "pitch_rad", "roll_rad", "com_over_stance_m",
              "step_width_m", *ACTION_NAMES)
    fig, axes = plt.subplots(len(panels), 1, figsize=(8, 1.4 * len(panels)), sharex=True)
    for ax, key in zip(axes, panels):
        for rows, label in ((pol_rows, "policy"), (core_rows, "core")):
            sel = [r for r in rows if r["seed"] == seed]
            ax.plot([r["t"] for r in sel], [r[key] for r in sel], ".-", ms=3, lw=0.8, label=label)
        ax.set_ylabel(key, fontsize=7)
        ax.axvline(summary["seeds"][0]["fell_at_s"], color="k", lw=0.6, ls="--")
    axes[0].legend(fontsize=7)
    axes[0].set_title(f"seed {seed} at {summary['speed_cmd']} m/s: per touchdown", fontsize=8)
    axes[-1].set_xlabel("t (s)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)


if __name__ == "__main__":
    sys.exit(main())
