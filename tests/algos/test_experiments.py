"""The named experiments: they resolve, chain in order, and name what the committed files hold."""

import pytest
import torch

from research.algos import experiments
from research.algos.policy import CHECKPOINT_DIR, DEFAULT_CHECKPOINTS
from research.configs import ConfigError

CHANGED_SINCE_THE_COMMITTED_FILES = {"reward", "random_start_age", "held_speed_fraction"}
"""Training-env fields the experiments changed (issue 30: the Markov target term, random
episode ages; issue 29: speeds held per episode) before the committed files were retrained
with them (issue 29)."""


def test_every_parent_comes_before_its_children_and_the_defaults_are_experiments():
    chain = list(experiments.CHAIN)
    assert sorted(chain) == sorted(experiments.EXPERIMENTS)  # each experiment once
    for k, name in enumerate(chain):
        parent = experiments.EXPERIMENTS[name].parent
        assert parent is None or parent in chain[:k], name
    files = {e.checkpoint for e in experiments.EXPERIMENTS.values()}
    assert {p.name for p in DEFAULT_CHECKPOINTS.values()} <= files


def test_a_fine_tune_starts_from_its_parents_run_of_the_same_seed_or_its_first(tmp_path):
    cfg = experiments.config("global_sym_steered", 0, tmp_path)
    assert cfg.init_from == str(tmp_path / "global_sym_statures_seed0" / "checkpoint.pt")
    assert cfg.steer == 0.25 and cfg.env.reward == "eq28_markov" and cfg.symmetric
    final = experiments.config("global_sym_explore", 2, tmp_path)
    assert final.seed == 2 and final.init_from == str(tmp_path / "global_sym_pushes_seed0" / "checkpoint.pt")
    base = experiments.config("global_sym_explore", 1, tmp_path, core_only=True)
    assert base.core_only and base.init_from is None and base.restart_std is None
    assert experiments.run_dir(tmp_path, "local", 1, core_only=True) == tmp_path / "local_core_seed1"
    with pytest.raises(ConfigError, match="give the runs folder"):
        experiments.config("global_sym_steered")
    with pytest.raises(ConfigError, match="unknown experiment"):
        experiments.config("global_spiral")


@pytest.mark.parametrize("name", [n for n, e in experiments.EXPERIMENTS.items() if e.checkpoint])
def test_the_committed_file_of_an_experiment_was_trained_with_its_settings(name, tmp_path):
    exp = experiments.EXPERIMENTS[name]
    cfg = experiments.config(name, runs=tmp_path)
    data = torch.load(CHECKPOINT_DIR / exp.checkpoint, weights_only=False)
    from research.algos.config import TrainConfig

    committed = TrainConfig.from_dict(data["config"])
    assert data["iteration"] == cfg.iterations
    # a pending setting (a recipe changed, its retrain not done) must differ, every other one agree
    train_keys = {"method", "seed", "preset", "steer", "symmetric", "restart_std", "bounds"}
    for key in sorted(train_keys):
        assert (getattr(committed, key) != getattr(cfg, key)) == (key in exp.pending), key
    env_keys = set(cfg.env.__dataclass_fields__) - CHANGED_SINCE_THE_COMMITTED_FILES - {"num_envs", "threads"}
    for key in sorted(env_keys):
        assert (getattr(committed.env, key) != getattr(cfg.env, key)) == (key in exp.pending), key
    assert set(exp.pending) <= train_keys | env_keys


def test_an_experiment_trains_from_the_command_line_with_its_settings(cli, small_ppo_updates, tmp_path):
    run_dir = tmp_path / "runs" / "local_core_seed2"
    r = cli("train", "--experiment", "local", "--seed", "2", "--core-only", "--iterations", "1", "--num-envs", "2",
            "--steps-per-env", "4", "--threads", "1", "--eval-every", "0", "--run-dir", str(run_dir), "--wandb",
            "disabled", "--no-progress", "--json")
    assert r.returncode == 0, r.stderr
    import json

    config = json.loads((run_dir / "config.json").read_text())
    assert config["method"] == "local" and config["seed"] == 2 and config["core_only"]
    assert config["iterations"] == 1 and config["ppo"]["num_envs"] == 2  # the given flags over the experiment's
    assert config["env"]["target_speed_range_mps"] == [1.0, 1.0]  # the local method's own env
