"""Training runs: a tiny end-to-end run, resume equals the uninterrupted run, the checkpoint
round trip, wandb offline files, and bad inputs."""

import json
import os
import re

import pytest
import torch
from tensordict import TensorDict

from research.algos.policy import CHECKPOINT_DIR, GlobalPolicy
from research.algos.residual import POLICY_INPUT_SIZE
from research.algos.train import (CSV_COLUMNS, RunError, TrainConfig, exo_env_config, read_progress, resolve, resume,
                                  train)
from research.configs import ConfigError
from research.envs.exo_env import EnvConfig, ExoBipedEnv

TINY = dict(num_envs=4, steps_per_env=6, minibatches_per_iteration=3, minibatch_size=8, threads=1)


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    """One iteration of the global method at the TINY sizes: the source run of the tests that
    read a run's checkpoint.pt or policy.pt (none of them writes into it)."""
    run_dir = tmp_path_factory.mktemp("tiny") / "run"
    train(resolve("global", iterations=1, **TINY), run_dir, progress=False)
    return run_dir


def test_core_params_trains_on_the_given_core_and_the_policy_file_carries_it(cli, small_ppo_updates, tmp_path):
    """``--core-params FILE``: the run's core is FILE's (here the committed file with one value
    changed), the policy file carries it, and the policy built from the file runs on it."""
    from research.algos.policy import core_params
    from research.control.core import PARAMS_DIR

    params = json.loads((PARAMS_DIR / "core_1.8m.json").read_text())
    params["max_forward_placement_m"] = 0.06
    (tmp_path / "core.json").write_text(json.dumps(params))
    run_dir = tmp_path / "run"
    r = cli("train", "--method", "global", "--height", "1.8", "--num-envs", "2", "--iterations", "1", "--threads",
            "1", "--core-params", str(tmp_path / "core.json"), "--run-dir", str(run_dir), "--wandb", "disabled",
            "--no-progress", "--json", "--eval-every", "0")
    assert r.returncode == 0, r.stderr
    data = torch.load(run_dir / "policy.pt", weights_only=False)
    assert data["core_params"]["max_forward_placement_m"] == 0.06
    assert core_params(data, "core-clipped").max_forward_placement_m == 0.06
    assert GlobalPolicy([1.8], run_dir / "policy.pt").layer.params.max_forward_placement_m == 0.06


def test_core_params_is_checked():
    with pytest.raises(ConfigError, match="--core-params: no such file"):
        resolve("global", core_params="/nonexistent/core.json")
    with pytest.raises(ConfigError, match="--core-params sets the core under the global"):
        resolve("local", core_params="research/control/params/core_1.8m.json")


def test_tiny_train_end_to_end_through_the_cli(cli, small_ppo_updates, tmp_path, monkeypatch):
    from research.analysis import training

    monkeypatch.setattr(training, "EVAL_SECONDS", 1.0)  # the evaluation's trials, shortened
    monkeypatch.setattr(training, "EVAL_SETTLE_S", 0.5)
    run_dir = tmp_path / "run"
    r = cli("train", "--method", "global", "--height", "1.8", "--num-envs", "4", "--iterations", "2",
            "--seed", "3", "--threads", "1", "--target-speeds", "1.1:1.3", "--run-dir", str(run_dir), "--wandb",
            "disabled", "--no-progress", "--json", "--eval-every", "2")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out["iterations"] == 2 and out["env_steps"] == 2 * 4 * 20
    assert {"wall_s", "final_mean_return", "checkpoint", "run_dir"} <= set(out)
    rows = read_progress(run_dir / "progress.csv")
    assert [r["iteration"] for r in rows] == [1, 2]
    assert list(rows[0])[:len(CSV_COLUMNS)] == list(CSV_COLUMNS)
    # every reward term the env reports, whichever preset trains (Eq. 28's own and the others)
    assert {"reward_height", "reward_target_fixed", "reward_speed_tracking", "reward_target"} <= set(rows[0])
    assert rows[0]["reward_height"] > 0.5
    # before an iteration's first step the policy is the one that sampled: the stored inputs are its inputs
    assert all(row["ratio_dev_first_minibatch"] < 1e-4 for row in rows), [r["ratio_dev_first_minibatch"] for r in rows]
    for name in ("config.json", "git.txt", "checkpoint.pt", "policy.pt"):
        assert (run_dir / name).is_file(), name
    config = json.loads((run_dir / "config.json").read_text())
    assert config["seed"] == 3 and config["env"]["target_speed_range_mps"] == [1.1, 1.3]
    assert (run_dir / "git.txt").read_text().startswith("sha ")
    evals = read_progress(run_dir / "eval.csv")
    assert [e["iteration"] for e in evals] == [0, 2] and list(evals[0])[:2] == ["iteration", "env_steps"]
    assert set(training.EVAL_COLUMNS) <= set(evals[0])
    assert all(0 <= e["eval_push_falls"] <= 4 * training.EVAL_SEEDS for e in evals)


def test_the_global_batch_holds_the_inputs_its_actor_sampled_with(tmp_path):
    from research.algos.train import Trainer

    trainer = Trainer(resolve("global", iterations=1, **TINY), tmp_path, progress=False)
    with torch.no_grad():  # a mean that reads its input (a new actor's last layer is zero)
        [m for m in trainer.actor.modules() if isinstance(m, torch.nn.Linear)][-1].weight.normal_(0.0, 0.3)
    assert trainer.iterate()["ratio_dev_first_minibatch"] < 1e-4
    trainer.close()


def test_the_core_only_baseline_walks_the_core_and_learns_nothing(tmp_path):
    from research.algos.train import Trainer

    cfg = resolve("global", iterations=2, core_only=True, **TINY)
    trainer = Trainer(cfg, tmp_path / "base", progress=False)
    start = {k: v.clone() for k, v in trainer.actor.state_dict().items()}
    batch = trainer.collect()
    assert torch.equal(batch["action"], torch.zeros_like(batch["action"]))
    trainer.close()
    train(cfg, tmp_path / "run", progress=False)
    after = torch.load(tmp_path / "run" / "checkpoint.pt", weights_only=False)["actor"]
    assert all(torch.equal(start[k], after[k]) for k in start)
    rows = read_progress(tmp_path / "run" / "progress.csv")
    assert len(rows) == 2 and all(r["policy_loss"] != r["policy_loss"] for r in rows)  # NaN: no update
    with pytest.raises(ConfigError, match="--core-only"):
        resolve("global", core_only=True, init_from="x.pt", **TINY)


def test_resumed_run_equals_the_uninterrupted_one(tmp_path):
    train(resolve("global", iterations=3, **TINY), tmp_path / "a", progress=False)
    train(resolve("global", iterations=2, **TINY), tmp_path / "b", progress=False)
    resume(tmp_path / "b", 3, progress=False)
    a = torch.load(tmp_path / "a" / "checkpoint.pt", weights_only=False)
    b = torch.load(tmp_path / "b" / "checkpoint.pt", weights_only=False)
    # Stated tolerance: bitwise on this machine; 1e-6 allows another BLAS's summation order.
    for part in ("actor", "critic", "norm"):
        for k in a[part]:
            assert torch.allclose(a[part][k].double(), b[part][k].double(), atol=1e-6), (part, k)
    assert torch.allclose(a["td"]["observation"], b["td"]["observation"], atol=1e-6)
    ra, rb = read_progress(tmp_path / "a" / "progress.csv"), read_progress(tmp_path / "b" / "progress.csv")
    assert [r["mean_step_reward"] for r in ra] == pytest.approx([r["mean_step_reward"] for r in rb], abs=1e-6)


def test_a_resumed_run_continues_the_push_curriculum(tmp_path):
    pushes = dict(random_pushes_per_s=5.0, random_push_range_n=(100.0, 400.0), push_curriculum=True, **TINY)
    train(resolve("global", iterations=3, **pushes), tmp_path / "a", progress=False)
    train(resolve("global", iterations=2, **pushes), tmp_path / "b", progress=False)
    resume(tmp_path / "b", 3, progress=False)
    a = torch.load(tmp_path / "a" / "checkpoint.pt", weights_only=False)["env"]["push_curriculum"]
    b = torch.load(tmp_path / "b" / "checkpoint.pt", weights_only=False)["env"]["push_curriculum"]
    assert (a["pending_bin"] >= 0).any()  # pushes were drawn and are under judgement
    for k in a:
        assert (a[k] == b[k]).all(), k
    row = read_progress(tmp_path / "a" / "progress.csv")[-1]
    assert row["push_level_min_n"] == 100.0 and row["push_level_mean_n"] >= 100.0


def test_the_saved_policy_acts_as_the_training_actor_did(tmp_path):
    from research.algos.train import Trainer

    trainer = Trainer(resolve("global", iterations=1, **TINY), tmp_path, progress=False)
    with torch.no_grad():  # a mean that reads its input, and normaliser statistics that are not the identity
        [m for m in trainer.actor.modules() if isinstance(m, torch.nn.Linear)][-1].weight.normal_(0.0, 0.1)
    trainer.iterate()
    trainer.save()
    x = torch.randn(4, POLICY_INPUT_SIZE) * 3.0
    with torch.no_grad():
        live = trainer.actor(TensorDict({"obs_norm": trainer.norm(x)}, [4]))["loc"]
    trainer.close()
    loaded = GlobalPolicy((1.8,) * 4, tmp_path / "policy.pt")
    with torch.no_grad():
        again = loaded.mean(TensorDict({"obs_norm": loaded.norm(x)}, [4]))["loc"]
    assert live.abs().max() > 1e-3 and torch.equal(live, again)
    assert not torch.equal(trainer.norm(x), x)  # the normaliser moved, and it came along


def test_wandb_keeps_one_offline_run_per_training_run_and_leaves_the_environment(tmp_path, monkeypatch):
    # The offline mode is wandb's promise not to upload (its Go service is not Python's socket,
    # so no patch here could catch a connection); the base URL points at a closed local port
    # in case it ever tried.
    monkeypatch.setenv("WANDB_BASE_URL", "http://127.0.0.1:9")
    monkeypatch.delenv("WANDB_MODE", raising=False)
    before = dict(os.environ)
    run_dir = tmp_path / "w"
    train(resolve("global", iterations=1, **TINY), run_dir, wandb_mode="offline", progress=False)
    assert dict(os.environ) == before
    run_id = (run_dir / "wandb_id.txt").read_text().strip()
    resume(run_dir, 2, wandb_mode="offline", progress=False)
    assert (run_dir / "wandb_id.txt").read_text().strip() == run_id
    # wandb names a run's directory offline-run-TIME-ID, with "-N" added when a resume starts
    # within the same second as the run before it; the log file inside is run-ID.wandb.
    runs = sorted((run_dir / "wandb").glob("offline-run-*"))
    assert runs and all(re.fullmatch(rf"offline-run-\d{{8}}_\d{{6}}-{run_id}(-\d+)?", r.name) for r in runs), runs
    assert all((r / f"run-{run_id}.wandb").exists() for r in runs), runs


@pytest.mark.parametrize("args, message", [
    (["--method", "walk"], "invalid choice 'walk'"),
    (["--method", "global", "--action-space", "wide"], "invalid choice: 'wide'"),
    (["--method", "local", "--steer", "0.25"], "the local method takes no --steer"),
    (["--method", "local", "--symmetric"], "the local method takes no --symmetric"),
    (["--method", "local", "--critic-warmup", "1"], "the local method takes no --critic-warmup"),
    (["--gym", "Hopper-v5", "--symmetric"], "a gym task has none"),
    (["--gym", "Nope-v0"], "cannot make gym:Nope-v0"),
    (["--env", "gym:Hopper-v5"], "--env is now --gym NAME"),
    (["--method", "global", "--gym", "Hopper-v5"], "give one of --method global|local or --gym NAME"),
    (["--method", "global", "--preset", "fast"], "invalid choice 'fast'"),
    (["--method", "global"], "give --iterations K or --steps S"),
    (["--method", "global", "--push-curriculum"], "--push-curriculum needs random pushes"),
    (["--method", "global", "--height", "1.8,2.5"], "--height: height 2.5 m is outside the supported range"),
    (["--method", "global", "--actor-lr", "nan"], "must be finite"),
    (["--method", "global", "--held-speed-fraction", "1.5"], "--held-speed-fraction must be in [0, 1]"),
    (["--method", "global", "--speed-tracking-weight", "-1"], "--speed-tracking-weight must be a finite number"),
    (["--method", "global", "--target-speeds", "1.4:1.2"], "need 0 < LOW <= HIGH < 3 m/s"),
    (["--experiment", "global_spiral"], "unknown experiment 'global_spiral'"),
    (["--experiment", "local", "--method", "local"], "--experiment sets the method"),
    (["--experiment", "global_sym_steered"], "--init-from: no checkpoint at"),
])
def test_bad_train_requests_exit_2_and_write_nothing(cli, tmp_path, args, message):
    run_dir = tmp_path / "run"
    r = cli("train", *args, "--run-dir", str(run_dir), *([] if "--iterations" in args or message.startswith(
        "give") else ["--iterations", "1"]))
    assert r.returncode == 2, r.stderr
    assert message in r.stderr and "Traceback" not in r.stderr
    assert not run_dir.exists()


def test_a_missing_run_or_an_occupied_run_dir_exits_2(cli, tmp_path):
    r = cli("train", "--resume", str(tmp_path / "nothing"), "--iterations", "2")
    assert r.returncode == 2 and "no run to resume" in r.stderr and "Traceback" not in r.stderr
    (tmp_path / "busy").mkdir()
    (tmp_path / "busy" / "config.json").write_text("{}")
    r = cli("train", "--method", "global", "--iterations", "1", "--run-dir", str(tmp_path / "busy"))
    assert r.returncode == 2 and "already holds a run" in r.stderr
    assert sorted(p.name for p in (tmp_path / "busy").iterdir()) == ["config.json"]
    with pytest.raises(ConfigError, match="unknown method 'walk'"):
        resolve("walk")


def test_walk_with_a_missing_checkpoint_exits_2(cli, tmp_path):
    r = cli("walk", "--controller", "global", "--checkpoint", str(tmp_path / "none.pt"), "--seconds", "1")
    assert r.returncode == 2 and "no policy checkpoint" in r.stderr and "Traceback" not in r.stderr
    r = cli("push", "--controller", "raw-core", "--checkpoint", str(tmp_path / "none.pt"), "--force", "1")
    assert r.returncode == 2 and "--checkpoint is for a learned controller" in r.stderr


def test_the_committed_policies_load_and_name_their_training():
    from research.algos.policy import DEFAULT_CHECKPOINTS, load_policy_file

    assert DEFAULT_CHECKPOINTS["global"].is_file()
    for path in CHECKPOINT_DIR.glob("*.pt"):
        data = load_policy_file(path)
        assert data["config"]["method"] in ("global", "local") and TrainConfig.from_dict(data["config"]).env.heights_m
        assert data["iteration"] > 0 and path.stat().st_size < 5e6
    policy = GlobalPolicy([1.8, 1.8])
    assert len(policy.config.env.heights_m) == 9  # the committed default trained on 1.4-2.2 m
    assert policy.config.steer == 0.25 and policy.layer.steer == 0.25  # ... on the steered core


def test_a_paper_space_actor_grows_into_the_extended_spaces(tiny_run, tmp_path):
    """--init-from a six-action policy into the push-off space: the shared outputs act as the
    source's, the two added start at zero mean and the preset's initial std."""
    from research.algos.networks import make_actor
    from research.algos.train import grow_actions

    source = make_actor(20, 6, hidden=(8,))
    with torch.no_grad():
        for p in source.parameters():
            p.uniform_(-0.5, 0.5)
    target = make_actor(20, 8, hidden=(8,))
    target.load_state_dict(grow_actions(source.state_dict(), target.state_dict(), init_std=0.1))
    obs = torch.randn(5, 20)
    a = source(TensorDict({"obs_norm": obs}, [5]))
    b = target(TensorDict({"obs_norm": obs}, [5]))
    # the same up to float rounding (the last layer's product has another width)
    assert torch.allclose(b["loc"][:, :6], a["loc"], atol=1e-6) and torch.equal(b["loc"][:, 6:], torch.zeros(5, 2))
    assert torch.equal(b["scale"][:, :6], a["scale"]) and torch.allclose(b["scale"][:, 6:], torch.full((5, 2), 0.1))
    with pytest.raises(RuntimeError):  # fewer outputs than the source: not a growth
        make_actor(20, 5, hidden=(8,)).load_state_dict(grow_actions(source.state_dict(),
                                                                    make_actor(20, 5, hidden=(8,)).state_dict(), 0.1))

    out = train(resolve("global", iterations=1, action_space="push-off", init_from=str(tiny_run / "checkpoint.pt"),
                        **TINY), tmp_path / "grown", progress=False)
    config = json.loads((tmp_path / "grown" / "config.json").read_text())
    assert config["bounds"]["stance_ankle_nm"] == 120.0 and out["iterations"] == 1


def test_a_symmetric_run_saves_and_evaluates_symmetric(tmp_path):
    train(resolve("global", iterations=1, symmetric=True, **TINY), tmp_path / "s", progress=False)
    assert json.loads((tmp_path / "s" / "config.json").read_text())["symmetric"] is True
    assert GlobalPolicy([1.8], tmp_path / "s" / "policy.pt").layer.symmetric
    assert GlobalPolicy([1.8]).layer.symmetric  # the committed default is the symmetric chain
    assert not GlobalPolicy([1.8], CHECKPOINT_DIR / "global_pushes.pt").layer.symmetric  # the default before


def test_restart_std_sets_the_fine_tuned_actors_exploration(cli, tiny_run, tmp_path):
    """--init-from with --restart-std: the source's mean, the asked std; without it, the source's std."""
    from research.algos.train import Trainer

    src = str(tiny_run / "checkpoint.pt")
    obs = TensorDict({"obs_norm": torch.randn(3, POLICY_INPUT_SIZE)}, [3])
    kept = Trainer(resolve("global", init_from=src, **TINY), tmp_path / "a", progress=False).actor(obs.clone())
    reset = Trainer(resolve("global", init_from=src, restart_std=0.4, **TINY), tmp_path / "b", progress=False).actor(obs.clone())
    assert torch.equal(reset["loc"], kept["loc"])
    assert torch.allclose(reset["scale"], torch.full_like(reset["scale"], 0.4))
    assert not torch.allclose(kept["scale"], reset["scale"])
    assert cli("train", "--method", "global", "--iterations", "1", "--restart-std", "0.3",
               "--run-dir", str(tmp_path / "c")).returncode == 2 and not (tmp_path / "c").exists()


def test_a_push_sector_survives_the_config_round_trip_of_a_resume():
    cfg = resolve("global", random_pushes_per_s=0.5, random_push_range_n=(100.0, 400.0),
                  random_push_sector=(0.6, 2.54), random_push_sector_share=0.5, **TINY)
    back = TrainConfig.from_dict(json.loads(json.dumps(cfg.to_dict())))
    assert back == cfg
    env_cfg = exo_env_config(back)
    assert env_cfg.random_push_sector == (0.6, 2.54) and env_cfg.random_push_sector_share == 0.5


def test_a_critic_warmup_holds_the_actor_and_fits_the_critic(tiny_run, tmp_path):
    """--critic-warmup K: the first K iterations of a fine-tune step the critic alone (the actor's
    weights bitwise unchanged, the critic's moved); iteration K + 1 moves the actor too."""
    from research.algos.train import Trainer

    src = str(tiny_run / "policy.pt")  # a policy file: its critic starts fresh
    trainer = Trainer(resolve("global", init_from=src, critic_warmup_iterations=2, iterations=3, **TINY),
                      tmp_path / "ft", progress=False)
    snapshot = lambda net: [p.detach().clone() for p in net.parameters()]  # noqa: E731
    actor0, critic0 = snapshot(trainer.actor), snapshot(trainer.critic)
    rows = []
    for _ in range(2):
        rows.append(trainer.iterate())
    assert all(torch.equal(a, b) for a, b in zip(actor0, snapshot(trainer.actor)))
    assert not all(torch.equal(a, b) for a, b in zip(critic0, snapshot(trainer.critic)))
    rows.append(trainer.iterate())
    assert not all(torch.equal(a, b) for a, b in zip(actor0, snapshot(trainer.actor)))
    assert [r["critic_only"] for r in rows] == [1, 1, 0]
    back = TrainConfig.from_dict(json.loads(json.dumps(trainer.cfg.to_dict())))
    assert back.critic_warmup_iterations == 2


@pytest.mark.parametrize("args, message", [
    (["--critic-warmup", "5"], "--critic-warmup fits the critic of an --init-from policy"),
    (["--critic-warmup", "-1"], "--critic-warmup must be >= 0, got -1"),
    (["--critic-warmup", "1", "--init-from", "research/algos/checkpoints/global_sym_explore.pt"],
     "--critic-warmup 1 leaves the actor no iteration of the 1"),
])
def test_a_bad_critic_warmup_exits_2_and_writes_nothing(cli, tmp_path, args, message):
    run_dir = tmp_path / "run"
    r = cli("train", "--method", "global", "--iterations", "1", *args, "--run-dir", str(run_dir))
    assert r.returncode == 2 and message in r.stderr and "Traceback" not in r.stderr, r.stderr
    assert not run_dir.exists()


def test_wandb_keys_group_losses_reward_terms_and_rollout_charts():
    from research.algos.run import wandb_key

    assert wandb_key("policy_loss") == "losses/policy_loss"
    assert wandb_key("ratio_dev_first_minibatch") == "losses/ratio_dev_first_minibatch"
    assert wandb_key("reward_target_fixed") == "reward/target_fixed"
    assert wandb_key("falls") == "charts/falls" and wandb_key("mean_step_reward") == "charts/mean_step_reward"


def test_a_policy_runs_on_the_core_it_trained_on(tiny_run):
    from dataclasses import asdict

    from research.algos.policy import LEGACY_CORE_PARAMS, core_params
    from research.control.core import load_params

    data = torch.load(tiny_run / "policy.pt", weights_only=True)
    assert data["core_params"] == asdict(load_params("core-clipped"))  # the committed core of its training
    assert GlobalPolicy([1.8], tiny_run / "policy.pt").layer.params == load_params("core-clipped")
    older = torch.load(CHECKPOINT_DIR / "global_symmetric.pt", weights_only=True)  # from before they were kept
    assert "core_params" not in older
    assert core_params(older, "core-clipped") == load_params("core-clipped", LEGACY_CORE_PARAMS)
    assert not any(core_params(older, "core-clipped").speed.terms().values())


@pytest.mark.parametrize("name, words", [("action_penalty", "weighs the global"),
                                         ("action_rate_penalty", "weighs the global"),
                                         ("fall_penalty", "prices the global")])
def test_the_rewards_added_weights_are_checked(name, words):
    flag = "--" + name.replace("_", "-")
    assert getattr(resolve("global", **{name: 0.2}), name) == 0.2
    for bad in (-0.1, float("nan"), float("inf")):
        with pytest.raises(ConfigError, match=f"{flag} is a weight"):
            resolve("global", **{name: bad})
    with pytest.raises(ConfigError, match=f"{flag} {words}"):
        resolve("local", **{name: 0.2})
