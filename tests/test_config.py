"""Config dataclasses as the source of flags: field docstrings, flags for every field, the
nested round trip, old run configs migrated, and every rule of ``validate``."""

import argparse
import dataclasses
import json

import pytest
import torch

from research.algos.config import (ENV_FLAGS_EXCLUDED, PPOConfig, TrainConfig, migrate, resolve, training_env,
                                   validate)
from research.algos.policy import CHECKPOINT_DIR
from research.configs import ConfigError, add_flags, field_docs, from_dict, from_flags
from research.envs.config import EnvConfig


def parser_for(cls, exclude=()):
    p = argparse.ArgumentParser(exit_on_error=False)
    add_flags(p, cls, exclude=exclude)
    return p


def test_every_field_has_a_docstring_and_a_flag():
    for cls in (TrainConfig, EnvConfig, PPOConfig):
        docs = field_docs(cls)
        missing = [f.name for f in dataclasses.fields(cls) if f.name not in docs]
        assert missing == [], (cls.__name__, missing)
    assert field_docs(PPOConfig)["critic_loss"] == "``l1``, ``l2`` or ``smooth_l1``."
    p = parser_for(TrainConfig, exclude=[f"env.{n}" for n in ENV_FLAGS_EXCLUDED])
    flags = {s for a in p._actions for s in a.option_strings}
    assert {"--height", "--pushes", "--push-range", "--critic-warmup", "--actor-lr", "--hidden", "--symmetric",
            "--no-symmetric", "--gym", "--method"} <= flags
    assert "--threads" in flags and "--num-envs" in flags  # TrainConfig's and PPOConfig's, not EnvConfig's
    assert "--bounds" not in flags and "--local-bounds" not in flags and "--path" not in flags


def test_an_absent_flag_keeps_the_default_and_a_given_one_replaces_it():
    p = parser_for(TrainConfig, exclude=[f"env.{n}" for n in ENV_FLAGS_EXCLUDED])
    base = resolve("global")
    assert from_flags(TrainConfig, p.parse_args([]), base) == base
    cfg = from_flags(TrainConfig, p.parse_args(["--height", "1.4,2.2", "--push-range", "100:400", "--pushes", "0.5",
                                                "--hidden", "64,64", "--no-compile", "--actor-lr", "3e-4"]), base)
    assert cfg.env.heights_m == (1.4, 2.2) and cfg.env.random_push_range_n == (100.0, 400.0)
    assert cfg.env.random_pushes_per_s == 0.5 and cfg.ppo.hidden == (64, 64) and cfg.ppo.actor_lr == 3e-4
    assert cfg.env.reward == base.env.reward and cfg.ppo.critic_lr == base.ppo.critic_lr
    for bad in (["--actor-lr", "inf"], ["--push-range", "100"], ["--seed", "1.5"], ["--method", "walk"]):
        with pytest.raises(argparse.ArgumentError):
            p.parse_args(bad)


def test_a_config_with_every_field_changed_survives_the_json_round_trip():
    def changed(obj):
        out = {}
        for f in dataclasses.fields(obj):
            v = getattr(obj, f.name)
            if dataclasses.is_dataclass(v):
                out[f.name] = changed(v)
            elif isinstance(v, bool):
                out[f.name] = not v
            elif isinstance(v, (int, float)):
                out[f.name] = v + 1
            elif isinstance(v, tuple):
                out[f.name] = tuple(x + 1 if isinstance(x, (int, float)) else x for x in v) or (1.0,)
            elif isinstance(v, str) or v is None:
                out[f.name] = f"x{v}"
        return dataclasses.replace(obj, **out)

    cfg = changed(TrainConfig())
    assert cfg.env.heights_m != TrainConfig().env.heights_m and cfg.ppo.hidden != TrainConfig().ppo.hidden
    back = TrainConfig.from_dict(json.loads(json.dumps(cfg.to_dict())))
    assert back == cfg and isinstance(back.env, EnvConfig) and isinstance(back.env.heights_m, tuple)
    with pytest.raises(ConfigError, match="no field bogus"):
        from_dict(EnvConfig, {"bogus": 1})


def test_the_committed_policies_configs_migrate_to_the_nested_layout():
    data = torch.load(CHECKPOINT_DIR / "global_symmetric.pt", weights_only=False)  # written before the nesting
    old = data["config"]
    assert "heights_m" in old and not isinstance(old.get("env"), dict)  # written before the nesting
    cfg = TrainConfig.from_dict(old)
    assert cfg.env.heights_m == tuple(old["heights_m"]) and cfg.env.reward == old["reward"]
    assert cfg.env.target_speed_range_mps == tuple(old["speed_range_mps"])
    assert cfg.env.random_pushes_per_s == old["random_pushes_per_s"] and cfg.steer == old["steer"]
    assert cfg.env.init_forward_speed_mps == training_env().init_forward_speed_mps
    assert migrate({"env": "gym:Hopper-v5", "method": None})["gym"] == "Hopper-v5"
    assert migrate({"steer": True})["steer"] == 0.5


@pytest.mark.parametrize("change, message", [
    (dict(method="walk"), "unknown method 'walk'"),
    (dict(gym="Hopper-v5"), "give one of --method"),
    (dict(method="local", steer=0.25), "the local method takes no --steer"),
    (dict(method="local", symmetric=True), "the local method takes no --symmetric"),
    (dict(restart_std=0.3), "--restart-std resets the std of an --init-from policy"),
    (dict(critic_warmup_iterations=2), "--critic-warmup fits the critic of an --init-from policy"),
    (dict(init_from="x.pt", critic_warmup_iterations=100), "--critic-warmup 100 leaves the actor no iteration"),
    (dict(env=dataclasses.replace(training_env(), heights_m=(2.5,))), "--height: height 2.5 m is outside"),
    (dict(env=dataclasses.replace(training_env(), random_push_curriculum=True)), "--push-curriculum needs random"),
    (dict(env=dataclasses.replace(training_env(), target_speed_range_mps=(1.4, 1.2))), "need 0 < LOW <= HIGH < 3"),
    (dict(env=dataclasses.replace(training_env(), reward="fast")), "unknown reward preset 'fast'"),
    (dict(env=dataclasses.replace(training_env(), held_speed_fraction=0.5, held_speed_range_mps=(1.3, 1.2))),
     "--held-speeds: need 0 < LOW <= HIGH < 3"),
    (dict(env=dataclasses.replace(training_env(), held_speed_fraction=0.0, held_speed_range_mps=(1.2, 1.3))),
     "give --held-speed-fraction > 0"),
    (dict(ppo=PPOConfig(num_envs=0)), "--num-envs must be >= 1"),
    (dict(ppo=PPOConfig(gamma=1.5)), "0 < --gamma <= 1"),
])
def test_validate_names_the_flag_of_every_broken_rule(change, message):
    with pytest.raises(ConfigError, match=message.replace("(", r"\(")):
        validate(dataclasses.replace(TrainConfig(), **change))


@pytest.mark.parametrize("hardware", [True, False])
def test_the_bf16_update_defaults_to_the_cpus_hardware_and_a_given_value_wins(monkeypatch, hardware):
    from research.algos import config

    monkeypatch.setattr(config, "bf16_matmul_supported", lambda: hardware)
    assert resolve("global").ppo.bf16_update is hardware and resolve("local").ppo.bf16_update is hardware
    assert resolve("global", bf16_update=not hardware).ppo.bf16_update is (not hardware)
    assert config.preset("paper").bf16_update is False  # the presets themselves stay float32


def test_resolve_routes_overrides_to_the_nested_configs():
    cfg = resolve("global", num_envs=8, heights_m=(1.4, 1.8), speed_range_mps=(1.1, 1.3), push_curriculum=None,
                  random_pushes_per_s=0.5, random_push_range_n=(100.0, 400.0), steer=0.25)
    assert cfg.ppo.num_envs == 8 and cfg.env.heights_m == (1.4, 1.8) and cfg.env.target_speed_range_mps == (1.1, 1.3)
    assert cfg.env.random_push_range_n == (100.0, 400.0) and cfg.steer == 0.25
    local = resolve("local")
    assert local.env.heights_m == (1.8,) and local.env.target_speed_range_mps == (1.0, 1.0)
    gym = resolve(None, "gym:Hopper-v5")
    assert gym.gym == "Hopper-v5" and gym.method is None and gym.preset == "gym_mujoco" and gym.task == "gym:Hopper-v5"
    with pytest.raises(ConfigError, match="no field bogus"):
        resolve("global", bogus=1)
