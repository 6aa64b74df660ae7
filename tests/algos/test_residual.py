"""The residual layer: a zero residual is the core bitwise; residuals are bounded; the policy's input."""

from dataclasses import replace

import pytest
import torch
from tensordict import TensorDict

from research.algos.residual import (FRAME_SIZE, HISTORY_FRAMES, POLICY_INPUT_SIZE, ResidualBounds, ResidualLayer,
                                     outward_only, to_residual)
from research.algos.residual_env import ResidualEnv
from research.control.core import CoreController, load_params
from research.envs.exo_env import EnvConfig, ExoBipedEnv

CFG = EnvConfig(num_envs=4, init_forward_speed_mps=(0.2, 0.2))


@pytest.mark.parametrize("bounds", [ResidualBounds(), ResidualBounds.extended()], ids=["paper", "extended"])
def test_zero_residual_gives_the_core_actions_bitwise(bounds):
    env_a, env_b = ExoBipedEnv(CFG, seed=5), ExoBipedEnv(CFG, seed=5)
    core = CoreController(env_a.heights, load_params())
    layer = ResidualLayer(env_b.heights, bounds=bounds)
    obs_a, obs_b = env_a.reset(), env_b.reset()
    st_a, st_b = core.initial_state(obs_a), layer.initial_state(obs_b)
    for _ in range(60):  # through the launch, liftoffs and touchdowns
        act_a, st_a, _ = core(obs_a, st_a)
        _, st_b = layer.observe(obs_b, st_b)
        act_b, st_b, _ = layer.act(obs_b, st_b, torch.zeros(4, bounds.action_size))
        for k in act_a.keys():
            assert torch.equal(act_a[k], act_b[k]), k
        obs_a = env_a.step(obs_a.update(act_a))["next"]
        obs_b = env_b.step(obs_b.update(act_b))["next"]
    assert int(st_a.gait.steps.sum()) > 0


def test_a_residual_changes_the_core_where_it_enters():
    env = ExoBipedEnv(CFG, seed=1)
    layer = ResidualLayer(env.heights)
    obs = env.reset()
    st = layer.initial_state(obs)
    base, _, raw0 = layer.act(obs, st, torch.zeros(4, 6))
    action = torch.zeros(4, 6)
    action[:, 3:] = 1.0  # stance joint velocities only
    moved, _, raw1 = layer.act(obs, st, action)
    bounds = ResidualBounds()
    assert not torch.equal(moved["qd_target"], base["qd_target"])
    assert torch.equal(raw0["foot_target"], raw1["foot_target"])
    changed = (moved["qd_target"] - base["qd_target"]).abs().amax(0)
    assert changed.max() == pytest.approx(max(bounds.stance_qd_rad_s))
    assert int((changed > 0).sum()) == 3  # hip-y, hip-x, knee of the stance leg
    foot = torch.zeros(4, 6)
    foot[:, 0] = 1.0
    _, _, raw2 = layer.act(obs, st, foot)
    heading_x = raw2["foot_target"][:, 0] - raw0["foot_target"][:, 0]  # heading 0: world x
    assert torch.allclose(heading_x, torch.full((4,), bounds.foot_m[0]), atol=1e-6)


def test_the_extended_residual_moves_the_swing_duration_and_the_stance_ankle():
    env = ExoBipedEnv(CFG, seed=1)
    bounds = ResidualBounds.extended()
    layer = ResidualLayer(env.heights, bounds=bounds)
    obs = env.reset()
    st = layer.initial_state(obs)
    base, _, raw0 = layer.act(obs, st, torch.zeros(4, 8))
    action = torch.zeros(4, 8)
    action[:, 6], action[:, 7] = 1.0, -1.0
    moved, _, raw1 = layer.act(obs, st, action)
    assert torch.allclose(raw1["swing_s"] - raw0["swing_s"], torch.full((4,), bounds.swing_s))
    dtau = (moved["tau_ff"] - base["tau_ff"]).abs()
    assert torch.allclose(dtau.amax(1), torch.full((4,), bounds.stance_ankle_nm))
    assert int((dtau > 0).sum(1).max()) == 1  # the stance ankle-y alone


def test_the_sagittal_action_space_leaves_the_step_width_to_the_core():
    r = to_residual(torch.ones(2, 6), ResidualBounds.sagittal())
    assert torch.equal(r.foot[:, 1], torch.zeros(2)) and torch.allclose(r.foot[:, 0], torch.full((2,), 0.15))


@pytest.mark.parametrize("space, lateral", [("planar", -0.10), ("step-length", 0.0)])
def test_the_planar_action_spaces_leave_the_touchdown_height_to_the_core(space, lateral):
    from research.algos.config import bounds_for

    r = to_residual(-torch.ones(2, 6), bounds_for(space))
    assert torch.equal(r.foot[:, 2], torch.zeros(2)) and torch.allclose(r.foot[:, 1], torch.full((2,), lateral))
    assert torch.allclose(r.foot[:, 0], torch.full((2,), -0.15)) and torch.allclose(r.stance_qd[:, 0], -torch.ones(2))


def test_outward_only_cuts_the_lateral_residual_towards_the_stance_leg():
    a = torch.tensor([[0.1, 0.5, 0.3, 0.2, 0.0, 0.0], [0.1, -0.5, 0.3, 0.2, 0.0, 0.0],
                      [0.0, 0.5, 0.0, 0.0, 0.0, 0.0], [0.0, -2.0, 0.0, 0.0, 0.0, 0.0]])
    right_stance = torch.tensor([False, False, True, True])  # left foot swings where the right leg stands
    out = outward_only(a, right_stance)
    assert out[:, 1].tolist() == [0.0, -0.5, 0.5, 0.0]
    assert torch.equal(out[:, [0, 2, 3, 4, 5]], a[:, [0, 2, 3, 4, 5]])


def test_ahead_capped_caps_the_forward_residual_at_the_fast_commands_only():
    from research.algos.residual import ahead_capped

    bounds = ResidualBounds(foot_m=(0.15, 0.0, 0.0), fast_ahead_m=0.015)  # a cap of 0.1 of the bound
    a = torch.tensor([[0.5, 0.2, 0, 0, 0, 0], [-0.8, 0.2, 0, 0, 0, 0], [0.5, 0.2, 0, 0, 0, 0], [1.7, 0, 0, 0, 0, 0]])
    out = ahead_capped(a, torch.tensor([1.3, 1.3, 1.0, 1.2]), bounds)
    assert out[:, 0].tolist() == pytest.approx([0.1, -0.8, 0.5, 0.1])  # 1.2 m/s is fast; the rearward side stays
    assert torch.equal(out[:, 1:], a[:, 1:])


def test_the_capped_space_moves_the_foot_no_further_ahead_at_speed():
    from research.algos.config import bounds_for

    env = ExoBipedEnv(replace(CFG, target_speeds_mps=(1.0, 1.3, 1.0, 1.3)), seed=1)
    layer = ResidualLayer(env.heights, bounds=bounds_for("step-length-capped"), symmetric=True)
    obs = env.reset()
    st = layer.initial_state(obs)
    foot_x = lambda fwd: layer.act(obs, st, torch.tensor([[fwd, 0, 0, 0, 0, 0]] * 4))[2]["foot_target"][:, 0]  # noqa: E731
    base = foot_x(0.0)
    ahead, behind = foot_x(1.0) - base, foot_x(-1.0) - base
    assert torch.allclose(ahead, torch.tensor([0.15, 0.01, 0.15, 0.01]), atol=1e-5)
    assert torch.allclose(behind, torch.full((4,), -0.15), atol=1e-5)


@pytest.mark.parametrize("symmetric", [False, True])
def test_the_planar_outward_space_widens_the_step_only(symmetric):
    from research.algos.config import bounds_for

    env = ExoBipedEnv(CFG, seed=1)
    layer = ResidualLayer(env.heights, bounds=bounds_for("planar-outward"), symmetric=symmetric)
    obs = env.reset()
    st = layer.initial_state(obs)  # no stance on record: the left leg's (the right foot swings, outward -y)
    foot_y = lambda lateral: layer.act(obs, st, torch.tensor([[0.0, lateral, 1.0, 0, 0, 0]] * 4))[2]["foot_target"][:, 1]  # noqa: E731
    base = layer.act(obs, st, torch.zeros(4, 6))[2]["foot_target"][:, 1]
    assert torch.equal(foot_y(1.0), base)  # inward: cut, and the vertical one has no bound
    assert torch.allclose(foot_y(-1.0) - base, torch.full((4,), -0.10), atol=1e-6)


def test_the_held_foot_residual_is_the_lift_offs_to_touchdown():
    from research.algos.config import bounds_for

    env = ExoBipedEnv(CFG, seed=1)
    layer = ResidualLayer(env.heights, bounds=bounds_for("planar-outward-held"), symmetric=True)
    obs = env.reset()
    st = layer.initial_state(obs)
    first = torch.tensor([[0.5, -0.5, 0.0, 0.2, 0.0, 0.0]] * 4)
    lifted = torch.zeros(4, dtype=torch.bool)
    for _ in range(60):  # to a swing under way in every env
        _, st = layer.observe(obs, st)
        before = st.holding.clone()
        act, new, raw = layer.act(obs, st, first)
        lifted |= raw["liftoff"]
        assert torch.equal(new.holding, (before | raw["liftoff"]) & ~raw["touchdown"])
        obs, st = env.step(obs.update(act))["next"], new
        if bool((st.holding & lifted).all()):
            break
    assert bool(st.holding.all())
    other = first.clone()
    other[:, :2] = torch.tensor([-0.5, 0.5])  # another foot action: ignored while the step is held
    a, _, _ = layer.act(obs, st, first)
    b, _, _ = layer.act(obs, st, other)
    assert all(torch.equal(a[k], b[k]) for k in a.keys())
    stance = other.clone()
    stance[:, 3] = -0.2  # a stance rate still acts at every tick
    c, _, _ = layer.act(obs, st, stance)
    assert not torch.equal(a["qd_target"], c["qd_target"])
    free = replace(st, holding=torch.zeros(4, dtype=torch.bool))
    d, _, _ = layer.act(obs, free, other)
    assert not torch.equal(a["qd_target"], d["qd_target"])  # not held: the foot action moves the swing


def test_the_step_length_push_off_space_adds_the_ankle_torque_and_no_swing_time():
    from research.algos.config import bounds_for

    r = to_residual(torch.ones(2, 8), bounds_for("step-length-push-off"))
    assert torch.equal(r.foot[:, 1:], torch.zeros(2, 2)) and torch.equal(r.swing_s, torch.zeros(2))
    assert torch.allclose(r.stance_ankle, torch.full((2,), 120.0))


def test_the_step_length_cadence_space_adds_the_swing_time_and_no_ankle_torque():
    from research.algos.config import bounds_for

    r = to_residual(torch.ones(2, 8), bounds_for("step-length-cadence"))
    assert torch.allclose(r.foot, torch.tensor([[0.15, 0.0, 0.0]] * 2))
    assert torch.allclose(r.swing_s, torch.full((2,), 0.03)) and torch.equal(r.stance_ankle, torch.zeros(2))


def test_residuals_are_clamped_to_their_bounds():
    bounds = ResidualBounds()
    r = to_residual(torch.tensor([[5.0, -5.0, 0.5, 3.0, -3.0, 0.0]]), bounds)
    assert torch.allclose(r.foot, torch.tensor([[0.15, -0.10, 0.025]]))
    assert torch.allclose(r.stance_qd, torch.tensor([[1.0, -1.0, 0.0]]))


def test_policy_input_history_shifts_and_resets():
    env = ResidualEnv(CFG, seed=2)
    td = env.reset()
    x0 = td["observation"]
    assert x0.shape == (4, POLICY_INPUT_SIZE)
    frames = x0[:, :HISTORY_FRAMES * FRAME_SIZE].reshape(4, HISTORY_FRAMES, FRAME_SIZE)
    assert torch.equal(frames[:, 0], frames[:, -1])  # a fresh env repeats its first frame
    td = env.step(td.update({"action": torch.zeros(4, 6)}))["next"]
    f1 = td["observation"][:, :HISTORY_FRAMES * FRAME_SIZE].reshape(4, HISTORY_FRAMES, FRAME_SIZE)
    assert torch.equal(f1[:, -2], frames[:, -1]) and not torch.equal(f1[:, -1], frames[:, -1])
    td = env.step(td.update({"action": torch.zeros(4, 6)}))["next"]
    mask = torch.tensor([True, False, False, False])
    td = env.reset(td.set("_reset", mask[:, None]))
    f2 = td["observation"][:, :HISTORY_FRAMES * FRAME_SIZE].reshape(4, HISTORY_FRAMES, FRAME_SIZE)
    assert torch.equal(f2[0, 0], f2[0, -1]) and not torch.equal(f2[1, 0], f2[1, -1])
    assert float(env._state.core.gait.steps[0]) == 0


def test_a_partial_reset_leaves_the_other_envs_history_alone():
    """Resetting env 0 must not push a frame into envs 1-3's history: their next input is the
    one an uninterrupted env gets (the same physics, the same actions)."""
    envs = [ResidualEnv(CFG, seed=2) for _ in range(2)]
    tds = [e.reset() for e in envs]
    for _ in range(3):
        tds = [e.step(td.update({"action": torch.zeros(4, 6)}))["next"] for e, td in zip(envs, tds)]
    tds[1] = envs[1].reset(tds[1].set("_reset", torch.tensor([True, False, False, False])[:, None]))
    tds = [e.step(td.update({"action": torch.zeros(4, 6)}))["next"] for e, td in zip(envs, tds)]
    assert torch.equal(tds[0]["observation"][1:], tds[1]["observation"][1:])
    assert not torch.equal(tds[0]["observation"][0], tds[1]["observation"][0])


def test_residual_env_specs():
    from torchrl.envs.utils import check_env_specs

    check_env_specs(ResidualEnv(EnvConfig(num_envs=2), seed=0))


def test_action_penalty_costs_the_mean_squared_action_and_nothing_else():
    plain, penalised = ResidualEnv(CFG, seed=2), ResidualEnv(CFG, seed=2, action_penalty=0.5)
    a = torch.tensor([[0.0] * 6, [1.0] * 6, [-0.5, 0.5, 0.0, 0.0, 0.0, 0.0], [3.0, 0, 0, 0, 0, 0]])
    tds = [e.step(e.reset().update({"action": a}))["next"] for e in (plain, penalised)]
    expected = -0.5 * torch.tensor([0.0, 1.0, 0.5 / 6, 1.0 / 6])  # the action clamped to [-1, 1]
    assert torch.allclose(tds[1]["reward"][:, 0] - tds[0]["reward"][:, 0], expected.to(tds[0]["reward"].dtype))
    assert torch.allclose(tds[1]["reward_terms", "action_penalty"][:, 0], expected)
    assert torch.equal(tds[0]["observation"], tds[1]["observation"])
    assert "action_penalty" not in tds[0]["reward_terms"].keys()


def test_action_rate_penalty_costs_the_foot_actions_change_from_the_last_step_only():
    plain, rated = ResidualEnv(CFG, seed=2), ResidualEnv(CFG, seed=2, action_rate_penalty=0.5)
    a0 = torch.tensor([[0.0] * 6, [1.0] * 6, [-0.5, 0.5, 0.0, 0.0, 0.0, 0.0], [3.0, 0, 0, 0, 0, 0]])
    a1 = torch.tensor([[0.3, 0, 0, 1.0, 0, 0], [1.0] * 6, [0.5, 0.5, -1.0, 0.0, 0.0, 0.0], [0.0, 0, 0, 0, 0, 0]])
    tds = []
    for e in (plain, rated):
        td = e.reset()
        first = e.step(td.update({"action": a0}))
        tds.append((first["next"], e.step(first["next"].clone().update({"action": a1}))["next"]))
    (p0, p1), (r0, r1) = tds
    assert torch.equal(r0["reward"], p0["reward"])  # the first step after a reset costs nothing
    assert torch.equal(r0["reward_terms", "action_rate"], torch.zeros(4, 1))
    # the foot's three components, clamped: (0.3^2) / 3, 0, (1 + 1) / 3, (1^2) / 3; the stance rates are free
    expected = -0.5 * torch.tensor([0.09 / 3, 0.0, 2.0 / 3, 1.0 / 3])
    assert torch.allclose(r1["reward"][:, 0] - p1["reward"][:, 0], expected.to(p1["reward"].dtype))
    assert torch.allclose(r1["reward_terms", "action_rate"][:, 0], expected)
    assert torch.equal(r1["observation"], p1["observation"])
    rated.reset(TensorDict({"_reset": torch.tensor([[True], [False], [False], [False]])}, batch_size=[4]))
    assert rated._fresh.tolist() == [True, False, False, False]  # a reset env starts without a last action


def test_fall_penalty_costs_the_step_that_ends_in_a_fall_only():
    """Envs 0 and 2 "fall" at their first step (the fall height raised above the torso), 1 and 3
    walk on: only the fallen pay -w, in the reward and as the term ``fall``; nothing else changes."""
    import numpy as np

    plain, priced = ResidualEnv(CFG, seed=2), ResidualEnv(CFG, seed=2, fall_penalty=200.0)
    tds = []
    for e in (plain, priced):
        td = e.reset()
        e.inner._fall_height = np.array([10.0, 0.0, 10.0, 0.0])
        tds.append(e.step(td.update({"action": torch.zeros(4, 6)}))["next"])
    p, q = tds
    assert p["terminated"][:, 0].tolist() == [True, False, True, False]
    expected = torch.tensor([-200.0, 0.0, -200.0, 0.0])
    assert torch.allclose(q["reward"][:, 0] - p["reward"][:, 0], expected.to(p["reward"].dtype))
    assert torch.equal(q["reward_terms", "fall"][:, 0], expected)
    assert torch.equal(q["observation"], p["observation"])
    assert "fall" not in p["reward_terms"].keys()
    # the forward stop ends an episode without a fall: no cost
    stop = ResidualEnv(replace(CFG, max_forward_m=-10.0), seed=2, fall_penalty=200.0)
    nxt = stop.step(stop.reset().update({"action": torch.zeros(4, 6)}))["next"]
    assert nxt["terminated"].all() and torch.equal(nxt["reward_terms", "fall"], torch.zeros(4, 1))


def test_residual_env_specs_with_the_action_penalty():
    from torchrl.envs.utils import check_env_specs

    check_env_specs(ResidualEnv(EnvConfig(num_envs=2), seed=0, action_penalty=0.1))
    check_env_specs(ResidualEnv(EnvConfig(num_envs=2), seed=0, action_rate_penalty=0.1))
    check_env_specs(ResidualEnv(EnvConfig(num_envs=2), seed=0, fall_penalty=200.0))


def test_the_tapered_space_closes_the_forward_residual_between_its_commands():
    from research.algos.config import bounds_for
    from research.algos.residual import ahead_capped

    bounds = bounds_for("step-length-tapered")  # +-0.15 m to 1.15 m/s, +0.01 / -0.02 m from 1.3 m/s
    a = torch.tensor([[1.0, 0, 0, 0, 0, 0], [-1.0, 0, 0, 0, 0, 0]]).repeat(4, 1)
    command = torch.tensor([1.0, 1.0, 1.225, 1.225, 1.3, 1.3, 1.4, 1.4])
    out = ahead_capped(a, command, bounds)[:, 0] * 0.15
    half_ahead, half_rear = (0.15 + 0.01) / 2, -(0.15 + 0.02) / 2
    assert out.tolist() == pytest.approx([0.15, -0.15, half_ahead, half_rear, 0.01, -0.02, 0.01, -0.02], abs=1e-6)
    inside = torch.tensor([[0.03, 0.7, 0, 0, 0, 0]])  # within the caps: the action as it was
    assert torch.equal(ahead_capped(inside, torch.tensor([1.3]), bounds), inside)


def test_the_scheduled_space_scales_the_whole_residual_with_the_command():
    from research.algos.config import bounds_for
    from research.algos.residual import fast_scaled

    bounds = bounds_for("step-length-scheduled")  # 1 to 1.0 m/s, 0.1 from 1.3 m/s
    a = torch.tensor([[0.5, 0.0, 0.0, -0.4, 0.2, 1.0]]).repeat(4, 1)
    out = fast_scaled(a, torch.tensor([0.9, 1.15, 1.3, 1.5]), bounds)
    assert torch.equal(out[0], a[0])
    assert out[1].tolist() == pytest.approx((a[1] * 0.55).tolist(), abs=1e-6)
    assert out[2].tolist() == pytest.approx((a[2] * 0.1).tolist(), abs=1e-6)
    assert out[3].tolist() == pytest.approx(out[2].tolist(), abs=1e-6)
    env = ExoBipedEnv(replace(CFG, target_speeds_mps=(1.0, 1.3, 1.0, 1.3)), seed=1)
    layer = ResidualLayer(env.heights, bounds=bounds, symmetric=True)
    obs = env.reset()
    st = layer.initial_state(obs)
    foot_x = lambda fwd: layer.act(obs, st, torch.tensor([[fwd, 0, 0, 0, 0, 0]] * 4))[2]["foot_target"][:, 0]  # noqa: E731
    assert torch.allclose(foot_x(1.0) - foot_x(0.0), torch.tensor([0.15, 0.015, 0.15, 0.015]), atol=1e-5)


def test_the_foot_filter_low_passes_the_foot_residual_and_resets_with_the_env():
    bounds = ResidualBounds(foot_m=(0.15, 0.0, 0.0), foot_filter_s=0.1)
    env = ExoBipedEnv(CFG, seed=1)
    layer = ResidualLayer(env.heights, bounds=bounds, symmetric=True)
    plain = ResidualLayer(env.heights, bounds=replace(bounds, foot_filter_s=0.0), symmetric=True)
    obs = env.reset()
    st = layer.initial_state(obs)
    assert torch.equal(st.foot_filtered, torch.zeros(4, 3))
    base = plain.act(obs, plain.initial_state(obs), torch.zeros(4, 6))[2]["foot_target"][:, 0]
    step = torch.tensor([[1.0, 0, 0, 0.5, 0, 0]] * 4)
    k = 0.02 / (0.1 + 0.02)
    _, st1, raw = layer.act(obs, st, step)
    assert torch.allclose(st1.foot_filtered[:, 0], torch.full((4,), k))
    assert torch.allclose(raw["foot_target"][:, 0] - base, torch.full((4,), 0.15 * k), atol=1e-5)
    _, st2, _ = layer.act(obs, st1, step)
    assert torch.allclose(st2.foot_filtered[:, 0], torch.full((4,), k + k * (1 - k)))
    _, same, _ = layer.act(obs, st2, None)  # the core alone: the filter holds
    assert torch.equal(same.foot_filtered, st2.foot_filtered)
    mask = torch.tensor([True, False, True, False])
    reset = layer.reset_where(st2, mask, obs)
    assert (reset.foot_filtered[mask] == 0).all() and torch.equal(reset.foot_filtered[~mask], st2.foot_filtered[~mask])
    from research.algos.residual import state_fields, state_from_fields

    assert torch.equal(state_from_fields(state_fields(st2)).foot_filtered, st2.foot_filtered)
