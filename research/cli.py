"""The one command-line front end: ``research <command> ...``.

Every command validates its input before doing any work, and a bad value exits with code 2
and a one-line message (argparse's convention), writing nothing.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
from pathlib import Path

from research.envs.body import HeightOutOfRangeError, check_height


def _height(text: str) -> float:
    try:
        return check_height(float(text))
    except ValueError as e:  # HeightOutOfRangeError included
        raise argparse.ArgumentTypeError(str(e) if isinstance(e, HeightOutOfRangeError) else f"not a number: {text!r}")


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


def _int_at_least(text: str, low: int) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}")
    if value < low:
        raise argparse.ArgumentTypeError(f"must be >= {low}, got {value}")
    return value


def _positive_int(text: str) -> int:
    return _int_at_least(text, 1)


def _nonnegative_int(text: str) -> int:
    return _int_at_least(text, 0)


def _number(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}")


def _positive_float(text: str) -> float:
    value = _number(text)
    if not value > 0:
        raise argparse.ArgumentTypeError(f"must be > 0, got {text}")
    return value


def _controller(text: str) -> str:
    from research.analysis.walking import CONTROLLERS
    from research.control.custom import CustomControllerError, is_custom, load_factory

    if is_custom(text):  # a user's MODULE:FACTORY: importable now, or exit 2
        try:
            load_factory(text)
        except CustomControllerError as e:
            raise argparse.ArgumentTypeError(str(e)) from None
        return text
    if text not in CONTROLLERS:
        raise argparse.ArgumentTypeError(f"unknown controller {text!r}; choose one of {', '.join(CONTROLLERS)} "
                                         "or MODULE:FACTORY (research/control/custom.py)")
    return text


def _nonnegative_float(text: str) -> float:
    value = _number(text)
    if not value >= 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {text}")
    return value


def _finite_float(text: str) -> float:
    import math

    value = _number(text)
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be finite, got {text}")
    return value


def _check_output(parser, path) -> None:
    """Refuse an output path whose folder cannot be created, before any simulation runs."""
    if path is None:
        return
    parent = Path(path).resolve().parent
    try:
        parent.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        parser.error(f"cannot write {path}: {e.strerror}")


def _check_checkpoint(args: argparse.Namespace) -> None:
    """A learned controller's policy file must exist and load; a core controller takes none."""
    learned = ("global", "local")
    if args.checkpoint is None:
        if args.controller not in learned:
            return
    elif args.controller not in learned:
        args.parser.error(f"--checkpoint is for a learned controller (global, local), not {args.controller}")
    from research.algos.policy import CheckpointError, load_policy

    try:
        load_policy([1.8], args.checkpoint, args.controller)
    except CheckpointError as e:
        args.parser.error(str(e))


def _check_groups(args: argparse.Namespace) -> None:
    lengths = {len(v) for v in (args.height, args.speed) if isinstance(v, list)}
    if len(lengths) > 1:
        args.parser.error("--height and --speed lists must have the same length")


def cmd_walk(args: argparse.Namespace) -> int:
    from research.analysis.walking import run_walk

    _check_groups(args)
    _check_checkpoint(args)
    _check_output(args.parser, args.log)
    _check_output(args.parser, args.video)
    result = run_walk(args.controller, args.height, args.speed, args.seconds, args.seeds, log_path=args.log,
                      video_path=args.video, seed0=args.seed, checkpoint=args.checkpoint, path=args.path)
    print(json.dumps(result, indent=2) if args.json else result)
    return 0


def cmd_push(args: argparse.Namespace) -> int:
    from research.analysis.walking import Push, run_walk

    _check_groups(args)
    _check_checkpoint(args)
    _check_output(args.parser, args.video)
    push = Push(force_n=args.force, direction_rad=args.direction, duration_s=args.duration)
    result = run_walk(args.controller, args.height, args.speed, push.start_s + 0.07 * args.seeds + args.after,
                      args.seeds, push=push, seed0=args.seed, checkpoint=args.checkpoint, video_path=args.video,
                      path=args.path)
    keys = ("controller", "height_m", "speed_cmd_mps", "force_n", "direction_rad", "duration_s", "seeds",
            "survived", "falls", "fell_at_s")
    out = [{k: r[k] for k in keys} for r in result] if isinstance(result, list) else {k: result[k] for k in keys}
    print(json.dumps(out, indent=2) if args.json else out)
    return 0


def _protocol_start(args: argparse.Namespace) -> None:
    _check_checkpoint(args)
    _check_output(args.parser, args.out)


def _print(args, result) -> int:
    print(json.dumps(result, indent=2) if args.json else result)
    return 0


def _escalation(args: argparse.Namespace):
    from research.analysis.impact import Escalation

    try:
        return Escalation(first_n=args.first, step_n=args.step, max_n=args.max_force)
    except ValueError as e:
        args.parser.error(str(e))


def cmd_impact_scan(args: argparse.Namespace) -> int:
    from research.analysis.impact import impact_scan

    esc = _escalation(args)
    _protocol_start(args)
    return _print(args, impact_scan(args.controller, args.height, args.directions, args.repeats, esc, args.speed,
                                    args.seed, args.checkpoint, args.out, not args.no_progress))


def cmd_stature_scan(args: argparse.Namespace) -> int:
    from research.analysis.impact import stature_scan

    esc = _escalation(args)
    _protocol_start(args)
    return _print(args, stature_scan(args.controller, args.height, args.repeats, esc, args.speed, args.seed,
                                     args.checkpoint, args.out, not args.no_progress))


def cmd_persistent_force(args: argparse.Namespace) -> int:
    from research.analysis.persistent import persistent_force

    _protocol_start(args)
    return _print(args, persistent_force(args.controller, args.forces, args.directions, args.repeats, args.height,
                                         speed_mps=args.speed, seed0=args.seed, checkpoint=args.checkpoint,
                                         out=args.out, progress=not args.no_progress))


def cmd_waypoints(args: argparse.Namespace) -> int:
    from research.analysis.waypoints import waypoints

    _protocol_start(args)
    _check_output(args.parser, args.video)
    return _print(args, waypoints(args.controller, args.path, args.seeds, args.height, args.speed, args.lookahead,
                                  seed0=args.seed, checkpoint=args.checkpoint, out=args.out,
                                  progress=not args.no_progress, video_path=args.video, steer=args.steer))


def cmd_speed_range(args: argparse.Namespace) -> int:
    from research.analysis.speed_range import speed_range

    _protocol_start(args)
    return _print(args, speed_range(args.controller, args.speeds, args.seeds, args.seconds, height_m=args.height,
                                    seed0=args.seed, checkpoint=args.checkpoint, out=args.out,
                                    progress=not args.no_progress))


def cmd_report(args: argparse.Namespace) -> int:
    from research.analysis.report import ReportError, run_report

    _check_checkpoint(args)
    try:  # run_report refuses a folder in use, or one it cannot write beside, before any work
        result = run_report(args.controller, args.out_dir, args.preset, args.height, args.seed, args.checkpoint,
                            progress=not args.no_progress)
    except ReportError as e:
        args.parser.error(str(e))
    return _print(args, result)


def cmd_compare(args: argparse.Namespace) -> int:
    from research.analysis.report import ReportError, compare

    try:  # compare reads every report.json before it writes anything
        return _print(args, compare(args.reports, args.out, baselines=not args.no_committed))
    except ReportError as e:
        args.parser.error(str(e))


def cmd_ablate(args: argparse.Namespace) -> int:
    from research.analysis.ablations import AblationError, run_ablation, summarize, write_rows

    _check_output(args.parser, args.out)
    try:
        rows = run_ablation(args.ablation, dict(args.arm), args.iteration, progress=not args.no_progress)
    except AblationError as e:
        args.parser.error(str(e))
    if args.out:
        write_rows(args.out, rows)
    summary = summarize(rows)
    print(json.dumps(summary, indent=2) if args.json else summary)
    return 0


def _arm(text: str) -> tuple[str, list[str]]:
    name, sep, dirs = text.partition("=")
    if not sep or not name or not dirs:
        raise argparse.ArgumentTypeError(f"expected NAME=RUN_DIR[,RUN_DIR...], got {text!r}")
    return name, [d for d in dirs.split(",") if d]


def _direction_range(text: str):
    from research.analysis.impact import direction_range

    try:
        start, stop, step = (float(v) for v in text.split(":"))
        return direction_range(start, stop, step)
    except ValueError as e:
        raise argparse.ArgumentTypeError(f"expected START:STOP:STEP in rad with a non-empty range, got {text!r}"
                                         f" ({e})") from None


def _choice_list(choices):
    def parse(text: str) -> list[str]:
        names = [v for v in text.split(",") if v]
        unknown = [v for v in names if v not in choices]
        if unknown or not names:
            raise argparse.ArgumentTypeError(f"unknown {unknown or text!r}; choose from {', '.join(choices)}")
        return names

    return parse


def _force_list(text: str) -> list[float]:
    forces = [_nonnegative_float(v) for v in text.split(",")]
    if not forces:
        raise argparse.ArgumentTypeError("give at least one force")
    return forces


def _speed_range_arg(text: str):
    import numpy as np

    try:
        if ":" in text:
            start, stop, step = (float(v) for v in text.split(":"))
            if not step > 0:
                raise ValueError
            speeds = np.round(np.arange(start, stop + 1e-9, step), 4)
        else:
            speeds = np.array(_speed_list(text))
    except (ValueError, argparse.ArgumentTypeError):
        raise argparse.ArgumentTypeError(f"expected START:STOP:STEP or a comma list of speeds, m/s, got {text!r}") from None
    if speeds.size == 0 or not ((speeds > 0) & (speeds < 3)).all():
        raise argparse.ArgumentTypeError(f"speeds must be in (0, 3) m/s and the range non-empty, got {text!r}")
    return speeds


def cmd_tune_core(args: argparse.Namespace) -> int:
    from research.analysis.tune import tune

    out_dir = Path(args.out_dir) if args.out_dir else None
    kwargs = {"out_dir": out_dir} if out_dir else {}
    result = tune(args.generations, args.popsize, args.seconds, args.seeds, budget_s=args.budget_s,
                  speeds=args.speeds, sigma=args.sigma, pushes=args.pushes, search=args.search,
                  placement_weight=args.placement_weight, fall_weight=args.fall_weight,
                  torso_weight=args.torso_weight, confirm_seeds=args.confirm_seeds,
                  landing_weight=args.landing_weight, **kwargs)
    print(json.dumps(result, indent=2))
    return 0


def cmd_train(args: argparse.Namespace) -> int:
    from research.algos.train import RunError, resolve, resume, train

    parser = args.parser
    try:
        if args.resume:
            if args.run_dir or args.method or args.env:
                parser.error("--resume DIR continues a run with its own config; give only --iterations or --steps")
            result = resume(args.resume, _iterations_for(args, Path(args.resume)), wandb_mode=args.wandb,
                            progress=not args.no_progress)
        else:
            if not args.run_dir:
                parser.error("give --run-dir DIR for a new run (or --resume DIR)")
            if bool(args.method) == bool(args.env):
                parser.error("give one of --method global|local or --env gym:NAME")
            if args.iterations is None and args.steps is None:
                parser.error("give --iterations K or --steps S")
            cfg = resolve(args.method, args.env, args.preset, num_envs=args.num_envs, seed=args.seed,
                          heights_m=args.height, reward=args.reward, compile=args.compile or None, threads=args.threads,
                          init_from=args.init_from, steer=args.steer, iterations=1, action_space=args.action_space,
                          schedule_block=args.schedule_block, bf16_update=args.bf16_update or None,
                          random_pushes_per_s=args.pushes[0] if args.pushes else None,
                          random_push_range_n=args.pushes[1:] if args.pushes else None,
                          push_curriculum=args.push_curriculum or None, speed_range_mps=args.target_speeds,
                          random_push_sector=args.push_sector[:2] if args.push_sector else None,
                          random_push_sector_share=args.push_sector[2] if args.push_sector else None,
                          random_push_mass_scaled=args.push_mass_scaled or None,
                          symmetric=args.symmetric or None, restart_std=args.restart_std,
                          critic_warmup_iterations=args.critic_warmup or None)
            if args.restart_std is not None and not args.init_from:
                parser.error("--restart-std resets the std of an --init-from policy; a new run takes the preset's")
            if args.critic_warmup and not args.init_from:
                parser.error("--critic-warmup fits the critic of an --init-from policy before its actor moves; "
                             "a new run has no policy to hold")
            if args.push_curriculum and not args.pushes:
                parser.error("--push-curriculum needs --pushes RATE:LOW:HIGH")
            if args.push_mass_scaled and not args.pushes:
                parser.error("--push-mass-scaled needs --pushes RATE:LOW:HIGH")
            if args.push_sector and (not args.pushes or args.push_curriculum):
                parser.error("--push-sector needs --pushes RATE:LOW:HIGH and no --push-curriculum")
            iterations = args.iterations or -(-args.steps // cfg.ppo.frames_per_iteration)
            if args.critic_warmup and args.critic_warmup >= iterations:
                parser.error(f"--critic-warmup {args.critic_warmup} leaves the actor no iteration of the {iterations}")
            result = train(dataclasses.replace(cfg, iterations=iterations), args.run_dir, wandb_mode=args.wandb,
                           progress=not args.no_progress)
    except RunError as e:
        parser.error(str(e))
    print(json.dumps(result, indent=2) if args.json else result)
    return 0


def _iterations_for(args, run_dir: Path) -> int | None:
    """--iterations, or --steps converted with the run's own collection size."""
    if args.steps is None:
        return args.iterations
    conf = run_dir / "config.json"
    if not conf.exists():
        return None  # resume() reports the missing run
    p = json.loads(conf.read_text())["ppo"]
    return -(-args.steps // (p["num_envs"] * p["steps_per_env"]))


def _one_or_list(parse):
    """A value, or a comma-separated list of them (then a list)."""

    def parse_text(text: str):
        values = [parse(v) for v in text.split(",")]
        return values if len(values) > 1 else values[0]

    return parse_text


def _push_spec(text: str) -> tuple[float, float, float]:
    try:
        rate, lo, hi = (float(v) for v in text.split(":"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected RATE:LOW:HIGH (per s, N, N), got {text!r}") from None
    if not (rate > 0 and 0 <= lo <= hi):
        raise argparse.ArgumentTypeError(f"need RATE > 0 and 0 <= LOW <= HIGH, got {text!r}")
    return rate, lo, hi


def _push_sector(text: str) -> tuple[float, float, float]:
    try:
        lo, hi, share = (float(v) for v in text.split(":"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected LOW:HIGH:SHARE (rad, rad, 0-1), got {text!r}") from None
    if not (-2 * math.pi <= lo < hi <= 2 * math.pi and 0 < share <= 1):
        raise argparse.ArgumentTypeError(f"need -2 pi <= LOW < HIGH <= 2 pi rad and 0 < SHARE <= 1, got {text!r}")
    return lo, hi, share


def _speed_interval(text: str) -> tuple[float, float]:
    try:
        lo, hi = (float(v) for v in text.split(":"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected LOW:HIGH (m/s), got {text!r}") from None
    if not 0 < lo <= hi < 3:
        raise argparse.ArgumentTypeError(f"need 0 < LOW <= HIGH < 3 m/s, got {text!r}")
    return lo, hi


def _height_list(text: str) -> tuple[float, ...]:
    return tuple(_height(v) for v in text.split(","))


def _reward(text: str) -> str:
    from research.envs.rewards import REWARD_PRESETS

    if text not in REWARD_PRESETS:
        raise argparse.ArgumentTypeError(f"unknown reward preset {text!r}; choose one of {', '.join(REWARD_PRESETS)}")
    return text


def _speed_list(text: str) -> tuple[float, ...]:
    try:
        speeds = tuple(float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated speeds in m/s, got {text!r}") from None
    if not speeds or not all(0 < v < 3 for v in speeds):
        raise argparse.ArgumentTypeError(f"speeds must be in (0, 3) m/s, got {text!r}")
    return speeds


def _search_list(text: str) -> tuple[str, ...]:
    from research.analysis.tune import SEARCH_SPACE

    names = tuple(n for n in text.split(",") if n)
    unknown = [n for n in names if n not in SEARCH_SPACE]
    if not names or unknown:
        raise argparse.ArgumentTypeError(f"unknown parameters {unknown}; choose from {', '.join(SEARCH_SPACE)}")
    return names


def _push_list(text: str) -> tuple[tuple[float, float], ...]:
    try:
        pushes = tuple((float(f), float(d)) for f, d in (item.split("@") for item in text.split(",")))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected FORCE@DIRECTION[,...] (N @ rad), got {text!r}") from None
    if not all(f >= 0 for f, _ in pushes):
        raise argparse.ArgumentTypeError(f"push forces must be >= 0 N, got {text!r}")
    return pushes


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="research", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("model", help="build the exo-biped at a stature; print its summary")
    p.add_argument("--height", type=_height, default=1.8, help="stature in m (default 1.8)")
    p.add_argument("--mjcf", help="write the simulation MJCF here")
    p.add_argument("--png", help="write a rendered picture here")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.set_defaults(func=cmd_model)

    p = sub.add_parser("bench", help="throughput: raw physics vs the env, and the kinematics cost")
    p.add_argument("--num-envs", type=_positive_int, default=64, help="batch size (default 64)")
    p.add_argument("--seconds", type=_positive_float, default=20.0, help="total measuring time (default 20)")
    p.add_argument("--threads", type=_positive_int, default=2, help="physics threads (default 2)")
    p.add_argument("--kinematics-only", action="store_true", help="time only the kinematics call")
    p.add_argument("--compile-controller", action="store_true",
                   help="time the core controller with torch.compile (compiles first, about a minute)")
    p.add_argument("--dtype", choices=("float32", "float64"), default="float32")
    p.add_argument("--train", action="store_true",
                   help="time PPO training (collect + learn, paper preset) against env + core stepping alone")
    p.add_argument("--iterations", type=_positive_int, default=4, help="timed training iterations (--train)")
    p.add_argument("--bf16-update", action="store_true",
                   help="with --train: the PPO update's matrix products in bfloat16 (PPOConfig.bf16_update)")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=cmd_bench)

    def walking_args(p):
        p.add_argument("--controller", type=_controller, default="core-clipped",
                       help="core-clipped, raw-core, global (the learned residual policy), local, or your own "
                            "MODULE:FACTORY (research/control/custom.py)")
        p.add_argument("--height", type=_one_or_list(_height), default=1.8,
                       help="stature in m (default 1.8); comma-separated: one group of seeds each, one batch")
        p.add_argument("--speed", type=_one_or_list(_positive_float), default=1.0,
                       help="commanded speed, m/s (default 1.0); comma-separated as --height")
        p.add_argument("--seeds", type=_positive_int, default=10, help="envs, one seed each (default 10)")
        p.add_argument("--seed", type=int, default=0, help="first seed (default 0)")
        p.add_argument("--checkpoint", help="policy file of a learned controller (default: the committed one)")
        p.add_argument("--path", choices=("straight",), default=None,
                       help="walk along the straight line y = 0 (the protocols' path), not towards random targets")
        p.add_argument("--json", action="store_true", help="print JSON")
        p.set_defaults(parser=p)

    p = sub.add_parser("walk", help="walk a controller; print gait metrics")
    walking_args(p)
    p.add_argument("--seconds", type=_positive_float, default=60.0, help="trial length (default 60)")
    p.add_argument("--log", help="CSV with one row per control step and env")
    p.add_argument("--video", help="MP4 of seed 0")
    p.set_defaults(func=cmd_walk)

    p = sub.add_parser("push", help="push the walking biped once per seed; print how many survived")
    walking_args(p)
    p.add_argument("--force", type=_nonnegative_float, required=True, help="push magnitude, N")
    p.add_argument("--direction", type=_finite_float, default=0.0,
                   help="rad: -pi/2 rearward, 0 lateral (to the left), +pi/2 forward (Fig. 7)")
    p.add_argument("--duration", type=_positive_float, default=0.1, help="push duration, s (default 0.1)")
    p.add_argument("--after", type=_positive_float, default=5.0, help="walking time after the last push, s")
    p.add_argument("--video", help="MP4 of seed 0")
    p.set_defaults(func=cmd_push)

    def protocol_args(p, height=True):
        p.add_argument("--controller", type=_controller, default="core-clipped",
                       help="core-clipped, raw-core, global (the learned residual policy), local, or your own "
                            "MODULE:FACTORY (research/control/custom.py)")
        if height:
            p.add_argument("--height", type=_height, default=1.8, help="stature in m (default 1.8)")
        p.add_argument("--speed", type=_positive_float, default=1.0, help="commanded speed, m/s (default 1.0)")
        p.add_argument("--seed", type=int, default=0, help="first seed (default 0)")
        p.add_argument("--checkpoint", help="policy file of a learned controller (default: the committed one)")
        p.add_argument("--out", help="write the tidy CSV here")
        p.add_argument("--no-progress", action="store_true", help="no progress bar")
        p.add_argument("--json", action="store_true", help="print the summary as JSON")
        p.set_defaults(parser=p)

    def escalation_args(p):
        p.add_argument("--repeats", type=_positive_int, default=6, help="trials per direction (default 6)")
        p.add_argument("--first", type=_positive_float, default=50.0, help="first impact, N (default 50)")
        p.add_argument("--step", type=_positive_float, default=25.0, help="impact increment, N (default 25)")
        p.add_argument("--max-force", type=_positive_float, default=2000.0, help="last impact, N (default 2000)")

    p = sub.add_parser("impact-scan", help="Fig. 7: escalate 0.1 s impacts in every direction until the biped falls")
    protocol_args(p)
    escalation_args(p)
    p.add_argument("--directions", type=_direction_range, default=None,
                   help="START:STOP:STEP in rad (default -1.5708:1.5708:0.1, 32 directions)")
    p.set_defaults(func=cmd_impact_scan)

    p = sub.add_parser("stature-scan", help="Fig. 8: forward, rearward and lateral impact scans at every stature")
    protocol_args(p, height=False)
    escalation_args(p)
    p.add_argument("--height", type=_height_list, default=None, help="statures, comma-separated (default 1.4-2.2 by 0.1)")
    p.set_defaults(func=cmd_stature_scan)

    p = sub.add_parser("persistent-force", help="Fig. 9: a constant force for 20 s; survival, speed change, recovery")
    protocol_args(p)
    p.add_argument("--forces", type=_force_list, default=[10.0, 20.0, 30.0, 40.0],
                   help="N, comma-separated (default 10,20,30,40)")
    p.add_argument("--directions", type=_choice_list(("forward", "rearward", "lateral")), default=None,
                   help="comma-separated from forward, rearward, lateral (default all)")
    p.add_argument("--repeats", type=_positive_int, default=3, help="trials per direction and force (default 3)")
    p.set_defaults(func=cmd_persistent_force)

    from research.envs.commands import PATHS

    p = sub.add_parser("waypoints", help="Fig. 10: follow a waypoint path; static error, mean error and lag")
    protocol_args(p)
    p.set_defaults(controller="global")
    p.add_argument("--path", type=_choice_list(PATHS), default=list(PATHS),
                   help=f"comma-separated from {', '.join(PATHS)} (default all)")
    p.add_argument("--seeds", type=_positive_int, default=3, help="trials per path (default 3)")
    p.add_argument("--lookahead", type=_nonnegative_float, default=3.0,
                   help="target: the first waypoint this far ahead, m (default 3; 0: the next one)")
    p.add_argument("--video", help="MP4 of seed 0 on the first path")
    p.add_argument("--steer", action="store_true",
                   help="turn the core's walking heading towards the target (control.steering)")
    p.set_defaults(func=cmd_waypoints)

    p = sub.add_parser("report", help="one controller through the impact scan, speed range, persistent force and "
                                      "waypoints, beside the committed ones (report.md, report.png, CSVs)")
    p.add_argument("--controller", type=_controller, required=True,
                   help="core-clipped, raw-core, global, local, or your own MODULE:FACTORY (research/control/custom.py)")
    p.add_argument("--checkpoint", help="policy file of a learned controller (default: the committed one)")
    p.add_argument("--out-dir", required=True, help="a new (or empty) folder for the report")
    p.add_argument("--preset", choices=("quick", "full"), default="quick",
                   help="quick: small protocols, 3-5 min on 2 cores; full: the committed figures' sizes (default quick)")
    p.add_argument("--height", type=_height, default=1.8, help="stature in m (default 1.8)")
    p.add_argument("--seed", type=int, default=0, help="first seed (default 0)")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.set_defaults(func=cmd_report, parser=p)

    p = sub.add_parser("compare", help="several `research report` folders side by side (PREFIX.md and PREFIX.png)")
    p.add_argument("reports", nargs="+", help="report folders (each with a report.json)")
    p.add_argument("--out", required=True, help="output prefix: writes PREFIX.md and PREFIX.png")
    p.add_argument("--no-committed", action="store_true", help="leave out the committed core-clipped and global")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.set_defaults(func=cmd_compare, parser=p)

    p = sub.add_parser("ablate", help="train-run arms measured alike (local vs global, action space, statures, "
                                      "push training)")
    p.add_argument("ablation", choices=("local-vs-global", "action-space", "statures", "push-training"))
    p.add_argument("--arm", type=_arm, action="append", default=[], metavar="NAME=RUN_DIR[,RUN_DIR...]",
                   help="an arm: its training runs (one per seed); repeat for each arm")
    p.add_argument("--iteration", type=_positive_int, default=None,
                   help="take every run's policy at this iteration (policies/iter_K.pt; default: the final one)")
    p.add_argument("--out", help="tidy CSV, one row per run and metric")
    p.add_argument("--json", action="store_true", help="print the per-arm summary as JSON")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_ablate, parser=p)

    p = sub.add_parser("speed-range", help="commanded vs walked speed, 0.7-1.3 m/s")
    protocol_args(p)
    p.add_argument("--speeds", type=_speed_range_arg, default=None, help="START:STOP:STEP or a list (default 0.7:1.3:0.1)")
    p.add_argument("--seeds", type=_positive_int, default=6, help="trials per speed (default 6)")
    p.add_argument("--seconds", type=_positive_float, default=30.0, help="trial length, s (default 30)")
    p.set_defaults(func=cmd_speed_range)

    p = sub.add_parser("train", help="train a residual PPO policy (or PPO on a gymnasium task)")
    p.add_argument("--method", choices=("global", "local"),
                   help="residual method on the core controller: global (one net) or local (foot-placement and "
                        "stance nets, trained alternately; default 1.8 m, 1.0 m/s)")
    p.add_argument("--schedule-block", type=_positive_int, default=None,
                   help="local method: iterations per phase of the alternation (default 25)")
    p.add_argument("--env", help="gym:NAME, e.g. gym:Hopper-v5 (PPO alone, no residual layer)")
    p.add_argument("--preset", help="PPO preset: paper (default with --method) or gym_mujoco (default with --env)")
    p.add_argument("--height", type=_height_list, default=None,
                   help="training stature(s) in m, comma-separated to mix them (default 1.8)")
    p.add_argument("--num-envs", type=_positive_int, default=None, help="envs collected in parallel (preset's)")
    p.add_argument("--iterations", type=_positive_int, help="train to this many iterations")
    p.add_argument("--steps", type=_positive_int, help="train to at least this many env steps")
    p.add_argument("--seed", type=int, default=None, help="training seed (default 0)")
    p.add_argument("--reward", type=_reward, default=None, help="exo env reward preset (default eq28_tracking)")
    p.add_argument("--compile", action="store_true", help="compile the core controller's tick (about a minute)")
    p.add_argument("--bf16-update", action="store_true",
                   help="the PPO update's forward and backward passes in bfloat16 autocast, weights and Adam in "
                        "float32 (PPOConfig.bf16_update; off in every preset)")
    p.add_argument("--threads", type=_positive_int, default=None, help="CPU threads of physics and torch (default 2)")
    # const: steering.MAX_TURN_RATE_RAD_S, written out so that building the parser imports no torch
    p.add_argument("--steer", type=_positive_float, nargs="?", const=0.5, default=None, metavar="RATE",
                   help="turn the core's walking heading towards the target, at most RATE rad/s "
                        "(default 0.5; control.steering)")
    p.add_argument("--pushes", type=_push_spec, default=None, metavar="RATE:LOW:HIGH",
                   help="random 0.1 s pushes in training: RATE per env and second, LOW-HIGH N, any direction")
    p.add_argument("--push-curriculum", action="store_true",
                   help="draw the --pushes per direction from a staircase within LOW-HIGH: each direction trains "
                        "at the force it survives 70%% of the time (envs.push_curriculum)")
    p.add_argument("--push-sector", type=_push_sector, default=None, metavar="LOW:HIGH:SHARE",
                   help="draw a SHARE of the --pushes in the direction sector LOW-HIGH rad (Fig. 7's angle: "
                        "pi/2 forward, 0 left), the rest uniform; e.g. 0.6:2.54:0.5 for forward-left and -right")
    p.add_argument("--push-mass-scaled", action="store_true",
                   help="scale the --pushes by each stature's total mass over the 1.8 m biped's (0.66 at 1.4 m, "
                        "1.42 at 2.2 m): the same COM velocity change at every stature")
    p.add_argument("--target-speeds", type=_speed_interval, default=None, metavar="LOW:HIGH",
                   help="commanded speeds in training, drawn uniformly at reset and with every new target "
                        "(m/s; default 0.7:1.3)")
    # choices: train.ACTION_SPACES, written out so that building the parser imports no torch
    p.add_argument("--action-space", choices=("paper", "extended", "push-off", "sagittal"), default=None,
                   help="the residual's action space: paper (default: foot placement and stance joint velocities), "
                        "extended (also the swing duration and the stance ankle torque, +-40 N m), push-off "
                        "(extended with the ankle torque up to +-120 N m) or sagittal (paper without the lateral "
                        "foot placement); --init-from a paper-space policy grows it into extended or push-off")
    p.add_argument("--symmetric", action="store_true",
                   help="a left-right symmetric policy: its input mirrored while the right leg stands, its action "
                        "mirrored back (algos.residual.mirror_input)")
    p.add_argument("--init-from", metavar="CHECKPOINT",
                   help="start from these networks (a run's checkpoint.pt or policy.pt): fine-tuning")
    p.add_argument("--restart-std", type=_positive_float, default=None, metavar="STD",
                   help="with --init-from: set the actor's exploration std to STD (action units) instead of "
                        "keeping the source's (about 0.1 for the committed policies)")
    p.add_argument("--critic-warmup", type=_positive_int, default=None, metavar="K",
                   help="with --init-from: the first K iterations update the critic alone, the actor frozen (a "
                        "policy.pt brings no critic); they count in --iterations")
    p.add_argument("--run-dir", help="new run directory (must not hold a run)")
    p.add_argument("--resume", metavar="DIR", help="continue the run in DIR to --iterations / --steps")
    p.add_argument("--wandb", choices=("offline", "disabled"), default="offline",
                   help="wandb run under the run dir, offline (default), or none")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.set_defaults(func=cmd_train, parser=p)

    p = sub.add_parser("tune-core", help="CMA-ES on the core controller's free parameters (1.8 m model)")
    p.add_argument("--generations", type=_positive_int, default=40)
    p.add_argument("--popsize", type=_positive_int, default=12)
    p.add_argument("--seconds", type=_positive_float, default=6.0, help="trial length per candidate")
    p.add_argument("--seeds", type=_positive_int, default=4, help="trials per candidate")
    p.add_argument("--budget-s", type=_positive_float, default=None, help="stop after this much wall time")
    p.add_argument("--sigma", type=_positive_float, default=0.2, help="initial CMA-ES step, unit cube (default 0.2)")
    p.add_argument("--speeds", type=_speed_list, default=(1.0,),
                   help="commanded speeds, m/s, comma-separated; the cost is their mean (default 1.0)")
    p.add_argument("--pushes", type=_push_list, default=(),
                   help="push trials FORCE@DIRECTION (N @ rad), comma-separated, e.g. 300@1.5708,300@0; "
                        "each adds the fraction of seeds that fall to the cost")
    p.add_argument("--placement-weight", type=_nonnegative_float, default=0.0,
                   help="cost per unit fraction of touchdowns with Eq. 17's forward target clamped (default 0)")
    p.add_argument("--fall-weight", type=_nonnegative_float, default=0.0,
                   help="cost per unit fraction of seeds that fell (default 0)")
    p.add_argument("--torso-weight", type=_nonnegative_float, default=0.0,
                   help="cost per rad of single-support torso angle above 0.15 rad (default 0)")
    p.add_argument("--landing-weight", type=_nonnegative_float, default=0.0,
                   help="cost per m of median touchdown distance from the commanded foot target (default 0)")
    p.add_argument("--search", type=_search_list, default=None,
                   help="comma-separated parameters to vary (default: the whole search space)")
    p.add_argument("--confirm-seeds", type=_nonnegative_int, default=0,
                   help="re-walk each generation's lowest-cost candidate on this many other seeds; only "
                        "confirmed costs compete for the written best (default 0: off)")
    p.add_argument("--out-dir", help="start from and write core_1.8m.json and tuning_log.csv here "
                                      "(default: the committed research/control/params)")
    p.set_defaults(func=cmd_tune_core)
    return parser


def main(argv: list[str] | None = None) -> int:
    from research.control.custom import CustomControllerError

    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except CustomControllerError as e:  # a user's controller that does not keep the contract
        print(f"research: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
