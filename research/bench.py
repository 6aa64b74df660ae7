"""Benchmarks (not tests): wall-clock costs of the project's hot paths on this machine."""

from __future__ import annotations

import math
import time

import numpy as np
import torch

from research.algos.train import peak_rss_mb


def bench_kinematics(num_envs: int = 64, seconds: float = 2.0, dtype=torch.float32) -> dict:
    """Time one batched kinematics call (both feet's positions and Jacobians, COM and its Jacobian).

    Returns milliseconds per call (median over repeats) for ``num_envs`` models of mixed stature.
    """
    from research.envs.kinematics import Kinematics

    heights = np.linspace(1.4, 2.2, num_envs)
    kin = Kinematics(heights, dtype=dtype)
    q = torch.empty(num_envs, 12, dtype=dtype).uniform_(-0.3, 0.3, generator=torch.Generator().manual_seed(0))
    kin(q)  # warm-up
    times = []
    deadline = time.perf_counter() + seconds
    while time.perf_counter() < deadline or len(times) < 5:
        t = time.perf_counter()
        kin(q)
        times.append(time.perf_counter() - t)
    return {
        "num_envs": num_envs,
        "dtype": str(dtype).replace("torch.", ""),
        "kinematics_ms_per_call": round(1e3 * float(np.median(times)), 3),
        "calls": len(times),
        "torch_threads": torch.get_num_threads(),
    }


def bench_env(num_envs: int = 64, seconds: float = 20.0, threads: int = 2, heights_m=(1.8,),
              compile_controller: bool = False) -> dict:
    """Raw MuJoCo stepping and the env's control steps, on the same models, batch and threads.

    physics_steps_per_s: ``mujoco.rollout`` advancing the batch's standing states with the
        env's controls for the held pose, 100 physics steps per call (call overhead amortized
        away): the ceiling.
    env_steps_per_s: ``ExoBipedEnv.step`` control steps summed over the batch, with the
        joints held at zero (the same standing physics), observation, rewards and
        bookkeeping included.
    env_vs_physics: env_steps_per_s * substeps / physics_steps_per_s (1.0 = no overhead).
    compile_controller: time the core controller built with ``compile=True`` (its compile,
        in the warm-up, is not timed).
    """
    import mujoco

    from research.envs.exo_env import EnvConfig, ExoBipedEnv, fall_height
    from research.envs.physics import CONTROL_SPEC

    # Joints start exactly at zero so that the held pose stands for the whole measurement.
    config = EnvConfig(num_envs=num_envs, heights_m=tuple(heights_m), threads=threads, init_joint_noise_rad=0.0)
    env = ExoBipedEnv(config, seed=0)
    td = env.reset()
    td.update(env.zero_action())
    ph = env.physics

    # Raw physics: same models, same standing initial states, same thread count. The two
    # measurements alternate in short blocks so that machine noise hits both alike.
    nstep = 100
    control = np.zeros((num_envs, nstep, ph.ncontrol))
    control[:, :, : ph.nu] = env.control_from_action(td)[:, None, :]  # the env's held pose, not zero torques
    state_out = np.zeros((num_envs, nstep, ph.nstate))
    sensor_out = np.zeros((num_envs, nstep, ph.sensordata.shape[1]))
    datas = [mujoco.MjData(ph.models[0]) for _ in range(ph.threads)]
    raw_state = ph.state.copy()
    raw_steps = env_steps = 0
    raw_time = env_time = 0.0
    for _ in range(3):
        env.step(td)  # warm-up
    block = min(0.25, seconds / 8)
    r = ph._rollout  # the env's own thread pool: same threads, and no second pool competing
    if True:
        while raw_time + env_time < seconds:
            t0 = time.perf_counter()
            while time.perf_counter() - t0 < block:
                r.rollout(ph.models, datas, raw_state, control, control_spec=CONTROL_SPEC, skip_checks=True,
                          nstep=nstep, state=state_out, sensordata=sensor_out)
                raw_state = state_out[:, -1].copy()
                raw_steps += num_envs * nstep
            raw_time += time.perf_counter() - t0
            t0 = time.perf_counter()
            while time.perf_counter() - t0 < block:
                env.step(td)
                env_steps += num_envs
            env_time += time.perf_counter() - t0
    physics_steps_per_s = raw_steps / raw_time
    env_steps_per_s = env_steps / env_time
    fall_h = fall_height(env.heights)
    fell = int((ph.qpos[:, 2] < fall_h).sum())
    raw_fell = int((raw_state[:, ph._qpos0 + 2] < fall_h).sum())
    controller = _bench_controller(env, td, seconds=min(5.0, seconds / 4), compile=compile_controller)
    env.close()
    return {
        "num_envs": num_envs,
        "threads": ph.threads,
        "substeps": ph.substeps,
        "physics_steps_per_s": round(physics_steps_per_s, 1),
        "env_steps_per_s": round(env_steps_per_s, 1),
        "env_vs_physics": round(env_steps_per_s * ph.substeps / physics_steps_per_s, 4),
        "realtime_factor": round(env_steps_per_s / 50.0, 1),
        "fallen_during_bench": fell,
        "raw_fallen_during_bench": raw_fell,
        "controller_ms_per_step": controller["ms_per_step"],
        "controller_compiled": compile_controller,
        "env_plus_controller_vs_physics": round(
            num_envs * ph.substeps / physics_steps_per_s * 1e3
            / (1e3 * num_envs / env_steps_per_s + controller["ms_per_step"]), 4),
        "peak_rss_mb": round(peak_rss_mb(), 1),
    }


def _bench_controller(env, td, seconds: float, compile: bool = False) -> dict:
    """Milliseconds per control tick of the core controller for the env's whole batch."""
    from research.control.core import CoreController

    ctrl = CoreController(env.heights, compile=compile)
    obs = env.reset()
    state = ctrl.initial_state(obs)
    ctrl(obs, ctrl(obs, state)[1])  # warm-up (and compilation)
    ticks, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds or ticks < 3:
        _, state, _ = ctrl(obs, state)
        ticks += 1
    return {"ms_per_step": round(1e3 * (time.perf_counter() - t0) / ticks, 3)}


def bench_train(num_envs: int = 256, iterations: int = 4, compile_controller: bool = False,
                collector: bool = True, bf16_update: bool | None = None) -> dict:
    """Training throughput (collect + learn, the ``paper`` preset) against env + core stepping
    alone, in the same process, on the same batch, measured back to back; ``bf16_update``
    None: the trainer's default (``config.resolve``).

    train_steps_per_s: env steps per second of whole PPO iterations (collection with the
        policy, GAE, 100 minibatch updates), after one warm-up iteration.
    env_core_steps_per_s: the residual env stepped with zero residuals, no policy, no learning.
    train_vs_env: their ratio (the goal: >= 0.7).
    loop_collect_steps_per_s / collector_collect_steps_per_s: collection alone, by the
        trainer's plain batched loop and by TorchRL's ``Collector`` (``collector=True``).
    update_gflops: the update's achieved rate, its matrix-product FLOPs (``update_flops``) over
        its time; matmul_peak_gflops: a float32 (or, with ``bf16_update``, bfloat16) matrix
        product of the networks' layer shape on the same threads (``matmul_peak_gflops``);
        update_vs_matmul_peak: their ratio.
    """
    import tempfile

    from research.algos.train import Trainer, resolve

    cfg = resolve("global", num_envs=num_envs, iterations=iterations + 1, compile=compile_controller,
                  bf16_update=bf16_update)
    with tempfile.TemporaryDirectory() as tmp:
        trainer = Trainer(cfg, tmp, progress=False)
        trainer.iterate()  # warm-up (and compilation)
        rows = [trainer.iterate() for _ in range(iterations)]
        env, td = trainer.env, trainer.td
        zero = torch.zeros(num_envs, 6)
        steps, t0 = 0, time.perf_counter()
        while steps < iterations * cfg.ppo.frames_per_iteration:
            _, td = env.step_and_maybe_reset(td.set("action", zero))
            steps += num_envs
        env_s = time.perf_counter() - t0
        collector_rate = _bench_collector(trainer, iterations) if collector else None
        trainer.close()
    train_s = sum(r["collect_s"] + r["update_s"] for r in rows)
    update_s = sum(r["update_s"] for r in rows) / iterations
    update_gflops = update_flops(cfg.ppo) / update_s / 1e9
    peak = matmul_peak_gflops(cfg.ppo, torch.bfloat16 if cfg.ppo.bf16_update else torch.float32)
    train_rate = iterations * cfg.ppo.frames_per_iteration / train_s
    env_rate = steps / env_s
    return {
        "num_envs": num_envs, "preset": cfg.preset, "frames_per_iteration": cfg.ppo.frames_per_iteration,
        "iterations_timed": iterations, "controller_compiled": compile_controller, "bf16_update": cfg.ppo.bf16_update,
        "collect_s_per_iteration": round(sum(r["collect_s"] for r in rows) / iterations, 3),
        "update_s_per_iteration": round(sum(r["update_s"] for r in rows) / iterations, 3),
        "train_steps_per_s": round(train_rate, 1), "env_core_steps_per_s": round(env_rate, 1),
        "train_vs_env": round(train_rate / env_rate, 4), "peak_rss_mb": round(peak_rss_mb(), 1),
        "loop_collect_steps_per_s": round(cfg.ppo.frames_per_iteration * iterations
                                          / sum(r["collect_s"] for r in rows), 1),
        "collector_collect_steps_per_s": collector_rate,
        "update_gflops": round(update_gflops, 1), "matmul_peak_gflops": round(peak, 1),
        "update_vs_matmul_peak": round(update_gflops / peak, 3),
    }


def update_flops(p) -> float:
    """Matrix-product FLOPs of one PPO update (``PPOConfig`` p) of the residual policy: per
    minibatch, each network's forward (2 FLOPs per weight and sample) and backward (twice
    that), actor and critic, on ``minibatch_size`` samples, ``minibatches_per_iteration`` times.
    GAE's critic pass over the batch and the elementwise work are left out (a lower bound)."""
    from research.algos.residual import POLICY_INPUT_SIZE

    def weights(out_size: int) -> int:
        sizes = (POLICY_INPUT_SIZE, *p.hidden, out_size)
        return sum(a * b for a, b in zip(sizes[:-1], sizes[1:]))

    per_sample = 6 * (weights(6) + weights(1))
    return float(per_sample * p.minibatch_size * p.minibatches_per_iteration)


def matmul_peak_gflops(p, dtype=torch.float32, repeats: int = 50) -> float:
    """GFLOP/s of a (minibatch x hidden) @ (hidden x hidden) product in ``dtype`` on torch's
    threads: the rate the update's layers could reach on this machine, best of 3."""
    a = torch.randn(p.minibatch_size, p.hidden[0]).to(dtype)
    b = torch.randn(p.hidden[0], p.hidden[0]).to(dtype)
    for _ in range(5):
        a @ b
    best = math.inf
    for _ in range(3):
        t0 = time.perf_counter()
        for _ in range(repeats):
            a @ b
        best = min(best, time.perf_counter() - t0)
    return 2.0 * p.minibatch_size * p.hidden[0] ** 2 * repeats / best / 1e9


def _bench_collector(trainer, batches: int) -> float:
    """Env steps per second of TorchRL's ``Collector`` on the same env and policy (normaliser
    and actor as one module), for comparison with the trainer's plain batched loop."""
    from tensordict.nn import TensorDictModule, TensorDictSequential
    from torchrl.collectors import Collector

    policy = TensorDictSequential(TensorDictModule(trainer.norm, in_keys=["observation"], out_keys=["obs_norm"]),
                                  trainer.actor)
    frames = trainer.cfg.ppo.frames_per_iteration
    collector = Collector(trainer.env, policy, frames_per_batch=frames, total_frames=frames * (batches + 1),
                          auto_register_policy_transforms=False)
    it = iter(collector)
    next(it)  # warm-up
    t0 = time.perf_counter()
    for _ in range(batches):
        next(it)
    rate = frames * batches / (time.perf_counter() - t0)
    collector.shutdown()
    return round(rate, 1)
