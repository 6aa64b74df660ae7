"""Collection in worker processes (``--workers K``, ``algos.collect``): the batch is on-policy,
each worker explores with its own noise and steps its own share of the statures, and a run
trains and resumes; the requests it cannot serve exit 2."""

import copy

import pytest
import torch

from research.algos.train import Trainer, read_progress, resolve, resume, train
from research.configs import ConfigError

TINY = dict(num_envs=4, steps_per_env=6, minibatches_per_iteration=3, minibatch_size=8, threads=1)


def test_two_workers_collect_an_on_policy_batch_of_their_own_noise_and_statures(tmp_path):
    cfg = resolve("global", iterations=2, workers=2, **TINY)
    trainer = Trainer(cfg, tmp_path, progress=False)
    try:
        assert trainer.env is None  # the envs live in the workers
        first = trainer.collect()
        assert first.shape == (4, 6)
        assert trainer.norm.count.item() == 4 * 6  # the batch's observations, folded in after it
        # The stored inputs are those the workers normalised with: the ratio is 1 before a step.
        row = trainer.iterate()
        assert row["ratio_dev_first_minibatch"] < 1e-4 and row["env_steps"] == 24
        # ... and they normalised that batch with the trainer's statistics, not a stale copy.
        frozen = copy.deepcopy(trainer.norm)  # the statistics the workers get for the next batch
        second = trainer.collect()
        assert torch.allclose(second["obs_norm"], frozen(second["observation"]), atol=1e-6)
        assert not torch.allclose(frozen(second["observation"]), frozen.__class__(frozen.mean.numel())(second["observation"]))
        # Each worker draws its own exploration noise (one torch seed per worker).
        noise = first["action"] - first["loc"]
        assert not torch.allclose(noise[:2], noise[2:])
        # Worker k steps the k-th share of the run's statures, in order: the torso starts higher on a taller body.
        heights = torch.tensor(trainer.cfg.env.heights_m[:4] if len(trainer.cfg.env.heights_m) >= 4 else
                               [trainer.cfg.env.heights_m[i % len(trainer.cfg.env.heights_m)] for i in range(4)])
        z = first["torso_pos"][:, 0, 2]
        assert torch.equal(torch.argsort(z), torch.argsort(heights)) or len(set(heights.tolist())) == 1
    finally:
        trainer.close()
    assert trainer.workers is not None


@pytest.mark.slow
def test_a_run_with_two_workers_trains_and_resumes(tmp_path):
    train(resolve("global", iterations=2, workers=2, **TINY), tmp_path / "run", progress=False)
    out = resume(tmp_path / "run", 3, progress=False)
    rows = read_progress(tmp_path / "run" / "progress.csv")
    assert out["iterations"] == 3 and [r["iteration"] for r in rows] == [1, 2, 3]
    assert all(r["ratio_dev_first_minibatch"] < 1e-4 for r in rows)
    ckpt = torch.load(tmp_path / "run" / "checkpoint.pt", weights_only=False)
    assert ckpt["env"] is None and ckpt["norm"]["count"].item() == 3 * 4 * 6
    policy = torch.load(tmp_path / "run" / "policy.pt", weights_only=True)
    assert "core_params" in policy and policy["config"]["workers"] == 2


@pytest.mark.slow
def test_a_run_on_a_local_ray_cluster_collects_what_two_local_workers_do(tmp_path):
    pytest.importorskip("ray")
    # Two remote collectors (TorchRL's RayCollector) with the workers' seeds: the batches, and
    # so the curve, of --workers 2 on this machine; then a resume.
    train(resolve("global", iterations=2, workers=2, ray="local", **TINY), tmp_path / "ray", progress=False)
    resume(tmp_path / "ray", 3, progress=False)
    train(resolve("global", iterations=2, workers=2, **TINY), tmp_path / "mp", progress=False)
    ray_rows, mp_rows = (read_progress(tmp_path / d / "progress.csv") for d in ("ray", "mp"))
    assert [r["iteration"] for r in ray_rows] == [1, 2, 3]
    assert [r["mean_step_reward"] for r in ray_rows[:2]] == pytest.approx([r["mean_step_reward"] for r in mp_rows],
                                                                         abs=1e-6)
    assert all(r["ratio_dev_first_minibatch"] < 1e-4 for r in ray_rows)


def test_the_ray_collector_waits_longer_for_its_weight_sync_at_both_ends(monkeypatch):
    """``--ray`` raises TorchRL's 60 s Gloo rendezvous timeout in the driver and hands the same
    setting to every Ray worker as its setup hook (TorchRL's module constant, read at each
    rendezvous)."""
    from datetime import timedelta

    import torchrl.collectors.distributed as distributed
    import torchrl.weight_update._ray as ray_sync

    from research.algos import collect

    seen = {}
    monkeypatch.setattr(collect, "check_ray", lambda: None)
    monkeypatch.setattr(distributed, "RayCollector", lambda *a, **k: seen.update(k), raising=False)
    monkeypatch.setattr(ray_sync, "_DIST_TIMEOUT", timedelta(seconds=60))
    collect.ray_collector(resolve("global", workers=2, ray="local", **TINY), [None, None], None, 48)
    assert ray_sync._DIST_TIMEOUT == timedelta(seconds=collect.RAY_WEIGHT_SYNC_TIMEOUT_S) > timedelta(seconds=60)
    hook = seen["ray_init_config"]["runtime_env"]["worker_process_setup_hook"]
    module, name = hook.rsplit(".", 1)
    assert module == "research.algos.collect" and getattr(collect, name) is collect.longer_weight_sync_timeout


def test_ray_without_its_extra_exits_2_and_writes_nothing(cli, tmp_path, monkeypatch):
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "ray" else real(name, *a))
    r = cli("train", "--method", "global", "--ray", "local", "--iterations", "1", "--run-dir", str(tmp_path / "run"))
    assert r.returncode == 2 and "pip install -e" in r.stderr and "Traceback" not in r.stderr
    assert not (tmp_path / "run").exists()


@pytest.mark.parametrize("overrides, message", [
    (dict(method="local", workers=2), "the local method alternates"),
    (dict(workers=3), "must be a multiple of --workers 3"),
    (dict(workers=0), "--workers must be >= 1"),
    (dict(method="local", ray="local"), "--ray collects for the global method"),
])
def test_requests_workers_cannot_serve_are_refused(overrides, message):
    method = overrides.pop("method", "global")
    with pytest.raises(ConfigError, match=message):
        resolve(method, iterations=1, **{**TINY, **overrides})
    with pytest.raises(ConfigError, match="a gym task trains in one process"):
        resolve(None, "Hopper-v5", iterations=1, workers=2)
