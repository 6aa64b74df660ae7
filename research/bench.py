"""Benchmarks (not tests): wall-clock costs of the project's hot paths on this machine."""

from __future__ import annotations

import time

import numpy as np
import torch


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
