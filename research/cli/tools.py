"""``research model``, ``bench`` and ``tune-core``: the body model, throughput, and CMA-ES of the
core's free parameters. Each command imports its heavy modules only once its arguments passed."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from research.cli.args import (height, nonnegative_float, nonnegative_int, payload_list, positive_float, positive_int,
                               push_list, speed_list)


def model_summary(height_m: float) -> dict:
    """JSON-ready summary of the compiled MuJoCo model at a stature, read back from MjModel."""
    import mujoco

    from research.envs.body import body_spec
    from research.envs.mjcf import JOINT_NAMES, JOINTS, load_model

    spec = body_spec(height_m)
    model = load_model(height_m)
    segments = {}
    for name in ("torso", "thigh", "shank", "foot", "backpack", "exo_thigh", "exo_shank"):
        body = name if name in ("torso", "backpack") else f"left_{name}"
        bid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, body)
        gid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, body)
        segments[name] = {
            "mass_kg": round(float(model.body_mass[bid]), 6),
            "size_m": [round(2 * float(v), 6) for v in model.geom_size[gid]],
        }
    return {
        "height_m": spec.height_m,
        "total_mass_kg": round(float(mujoco.mj_getTotalmass(model)), 6),
        "human_mass_kg": round(spec.human_mass_kg, 6),
        "device_mass_kg": round(spec.device_mass_kg, 6),
        "leg_length_m": round(spec.leg_length_m, 6),
        "standing_torso_height_m": round(spec.standing_torso_height_m, 6),
        "timestep_s": float(model.opt.timestep),
        "integrator": "implicitfast",
        "frame": "x forward, y left, z up (the paper's y forward, x right)",
        "joints": {
            f"{j.name}": {
                "range_rad": [round(v, 6) for v in j.range_rad],
                "torque_limit_nm": j.torque_limit_nm,
                "kp": j.kp,
                "kd": j.kd,
            }
            for j in JOINTS
        },
        "num_joints": len(JOINT_NAMES),
        "segments": segments,
    }


def cmd_model(args: argparse.Namespace) -> int:
    from research.envs.mjcf import build_mjcf

    summary = model_summary(args.height)
    if args.mjcf:
        Path(args.mjcf).parent.mkdir(parents=True, exist_ok=True)
        Path(args.mjcf).write_text(build_mjcf(args.height))
    if args.png:
        from research.envs.render import save_statures_figure

        save_statures_figure(args.png, heights_m=(args.height,))
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        print(
            f"exo-biped {summary['height_m']:.2f} m: {summary['total_mass_kg']:.2f} kg "
            f"(human {summary['human_mass_kg']:.2f} + device {summary['device_mass_kg']:.2f}), "
            f"leg {summary['leg_length_m']:.3f} m, {summary['num_joints']} joints, dt {summary['timestep_s']} s"
        )
        for name, seg in summary["segments"].items():
            print(f"  {name:10s} {seg['mass_kg']:8.4f} kg  {' x '.join(f'{v:.4f}' for v in seg['size_m'])} m")
    return 0


def cmd_bench(args: argparse.Namespace) -> int:
    import torch

    from research.bench import bench_env, bench_kinematics

    if args.train:
        from research.bench import bench_train

        result = bench_train(args.num_envs, args.iterations, compile_controller=args.compile_controller,
                             bf16_update=args.bf16_update)
        print(json.dumps(result, indent=2) if args.json else result)
        return 0
    result = {} if args.kinematics_only else bench_env(args.num_envs, args.seconds, threads=args.threads,
                                                       compile_controller=args.compile_controller)
    kin = bench_kinematics(args.num_envs, min(args.seconds, 2.0), dtype=getattr(torch, args.dtype))
    result["kinematics_ms_per_call"] = kin["kinematics_ms_per_call"]
    result.setdefault("num_envs", args.num_envs)
    print(json.dumps(result, indent=2) if args.json else result)
    return 0


def cmd_tune_core(args: argparse.Namespace) -> int:
    from research.analysis.tune import TuningLogError, tune

    out_dir = Path(args.out_dir) if args.out_dir else None
    kwargs = {"out_dir": out_dir} if out_dir else {}
    try:
        result = tune(args.generations, args.popsize, args.seconds, args.seeds, budget_s=args.budget_s,
                      speeds=args.speeds, sigma=args.sigma, pushes=args.pushes, search=args.search,
                      placement_weight=args.placement_weight, fall_weight=args.fall_weight,
                      torso_weight=args.torso_weight, confirm_seeds=args.confirm_seeds,
                      landing_weight=args.landing_weight, speed_weight=args.speed_weight,
                      max_cadence=args.max_cadence, payloads=args.payloads, foot_dither_m=args.foot_dither_m,
                      **kwargs)
    except TuningLogError as e:  # found before any trial
        print(f"research: error: {e}", file=sys.stderr)
        return 2
    print(json.dumps(result, indent=2))
    return 0


def search_list(text: str) -> tuple[str, ...]:
    """Comma-separated names of the tuner's search space."""
    from research.analysis.tune import SEARCH_SPACE

    names = tuple(n for n in text.split(",") if n)
    unknown = [n for n in names if n not in SEARCH_SPACE]
    if not names or unknown:
        raise argparse.ArgumentTypeError(f"unknown parameters {unknown}; choose from {', '.join(SEARCH_SPACE)}")
    return names


def add_parsers(sub) -> None:
    p = sub.add_parser("model", help="build the exo-biped at a stature; print its summary")
    p.add_argument("--height", type=height, default=1.8, help="stature in m (default 1.8)")
    p.add_argument("--mjcf", help="write the simulation MJCF here")
    p.add_argument("--png", help="write a rendered picture here")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.set_defaults(func=cmd_model)

    p = sub.add_parser("bench", help="throughput: raw physics vs the env, and the kinematics cost")
    p.add_argument("--num-envs", type=positive_int, default=64, help="batch size (default 64)")
    p.add_argument("--seconds", type=positive_float, default=20.0, help="total measuring time (default 20)")
    p.add_argument("--threads", type=positive_int, default=2, help="physics threads (default 2)")
    p.add_argument("--kinematics-only", action="store_true", help="time only the kinematics call")
    p.add_argument("--compile-controller", action="store_true",
                   help="time the core controller with torch.compile (compiles first, about a minute)")
    p.add_argument("--dtype", choices=("float32", "float64"), default="float32")
    p.add_argument("--train", action="store_true",
                   help="time PPO training (collect + learn, paper preset) against env + core stepping alone")
    p.add_argument("--iterations", type=positive_int, default=4, help="timed training iterations (--train)")
    p.add_argument("--bf16-update", action=argparse.BooleanOptionalAction, default=None,
                   help="with --train: the PPO update's matrix products in bfloat16, or not (PPOConfig.bf16_update; "
                        "default: the trainer's, on where the CPU has bfloat16 hardware)")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=cmd_bench)
    add_tune_parser(sub)


def add_tune_parser(sub) -> None:
    p = sub.add_parser("tune-core", help="CMA-ES on the core controller's free parameters (1.8 m model)")
    p.add_argument("--generations", type=positive_int, default=40)
    p.add_argument("--popsize", type=positive_int, default=12)
    p.add_argument("--seconds", type=positive_float, default=6.0, help="trial length per candidate")
    p.add_argument("--seeds", type=positive_int, default=4, help="trials per candidate")
    p.add_argument("--budget-s", type=positive_float, default=None, help="stop after this much wall time")
    p.add_argument("--sigma", type=positive_float, default=0.2, help="initial CMA-ES step, unit cube (default 0.2)")
    p.add_argument("--speeds", type=speed_list, default=(1.0,),
                   help="commanded speeds, m/s, comma-separated; the cost is their mean (default 1.0)")
    p.add_argument("--pushes", type=push_list, default=(),
                   help="push trials FORCE@DIRECTION (N @ rad), comma-separated, e.g. 300@1.5708,300@0; "
                        "each adds the fraction of seeds that fall to the cost")
    p.add_argument("--payloads", type=payload_list, default=(),
                   help="payload trials, kg on the backpack at 1 m/s, comma-separated, e.g. 10,20; "
                        "each adds the fraction of seeds that fall to the cost")
    p.add_argument("--placement-weight", type=nonnegative_float, default=0.0,
                   help="cost per unit fraction of touchdowns with Eq. 17's forward target clamped (default 0)")
    p.add_argument("--fall-weight", type=nonnegative_float, default=0.0,
                   help="cost per unit fraction of seeds that fell (default 0)")
    p.add_argument("--torso-weight", type=nonnegative_float, default=0.0,
                   help="cost per rad of single-support torso angle above 0.15 rad (default 0)")
    p.add_argument("--landing-weight", type=nonnegative_float, default=0.0,
                   help="cost per m of median touchdown distance from the commanded foot target (default 0)")
    p.add_argument("--speed-weight", type=nonnegative_float, default=0.5,
                   help="cost per m/s of mean speed error at each command (default 0.5)")
    p.add_argument("--max-cadence", type=positive_float, default=140.0,
                   help="cadences above this many steps/min cost 1 per 100 steps/min (default 140)")
    p.add_argument("--foot-dither-m", type=nonnegative_float, default=0.0,
                   help="walk the speeds' trials with the swing foot's forward target moved by a fresh uniform "
                        "draw within +-this (m) every tick, for the margin a residual policy needs (default 0)")
    p.add_argument("--search", type=search_list, default=None,
                   help="comma-separated parameters to vary (default: the whole search space)")
    p.add_argument("--confirm-seeds", type=nonnegative_int, default=0,
                   help="re-walk each generation's lowest-cost candidate on this many other seeds; only "
                        "confirmed costs compete for the written best (default 0: off)")
    p.add_argument("--out-dir", help="start from and write core_1.8m.json and tuning_log.csv here "
                                      "(default: the committed research/control/params)")
    p.set_defaults(func=cmd_tune_core)
