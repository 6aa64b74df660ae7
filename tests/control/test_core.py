"""The composed core controller: one batched call, valid commands, both variants, resets."""

import os

import numpy as np
import pytest
import torch

from research.control.core import CONTROLLERS, CoreController, CoreParams, load_params
from research.control.gait import DOUBLE
from research.envs.exo_env import EnvConfig, ExoBipedEnv
from research.envs.mjcf import JOINTS


@pytest.fixture(scope="module")
def rollout():
    env = ExoBipedEnv(EnvConfig(num_envs=3, heights_m=(1.6, 1.8, 2.0), init_forward_speed_mps=(1.0, 1.0)), seed=1)
    ctrl = CoreController([1.6, 1.8, 2.0], load_params("core-clipped"))
    obs = env.reset()
    state = ctrl.initial_state(obs)
    out = []
    for _ in range(15):
        action, state, raw = ctrl(obs, state)
        out.append((action, raw))
        obs = env.step(obs.update(action))["next"]
    return out, state


def test_commands_are_finite_and_within_the_action_spec(rollout):
    steps, _ = rollout
    env = ExoBipedEnv(EnvConfig(num_envs=3))
    for action, _ in steps:
        for key in ("q_target", "qd_target", "tau_ff", "kp", "kd"):
            assert action[key].shape == (3, 12) and torch.isfinite(action[key]).all(), key
        assert env.action_spec.is_in(action.select("q_target", "qd_target", "tau_ff", "kp", "kd"))


def test_the_gait_leaves_double_support_and_the_swing_leg_gets_eq_26_targets(rollout):
    steps, state = rollout
    phases = torch.stack([raw["phase"] for _, raw in steps])
    assert (phases[0] == DOUBLE).all() and (phases != DOUBLE).any(dim=0).all()
    targets = torch.stack([raw["foot_target"] for _, raw in steps])
    assert torch.isfinite(targets).all() and targets[..., 0].abs().max() > 0.05  # Eq. 26: the test below


def test_the_swing_legs_targets_integrate_eq_26_and_bring_its_foot_to_the_target():
    env = ExoBipedEnv(EnvConfig(num_envs=2, init_forward_speed_mps=(0.2, 0.2)), seed=3)
    ctrl = CoreController(env.heights, load_params("core-clipped"))
    obs = env.reset()
    state = ctrl.initial_state(obs)
    prev, checked, swings = None, 0, []
    for _ in range(60):
        action, state, raw = ctrl(obs, state)
        single = state.gait.phase == 0
        side = state.gait.swing
        swing_q = torch.stack([action["q_target"][i, 6 * int(side[i]):6 * int(side[i]) + 6] for i in range(2)])
        swing_qd = torch.stack([action["qd_target"][i, 6 * int(side[i]):6 * int(side[i]) + 6] for i in range(2)])
        gap = (raw["swing_foot_model"] - raw["foot_target"]).norm(dim=-1)
        if prev is not None:
            same = single & prev["single"] & (side == prev["side"]) & ~raw["liftoff"]
            for i in torch.nonzero(same).flatten().tolist():  # Eq. 26's velocities, integrated over the tick
                expected = prev["q"][i] + swing_qd[i] * ctrl.dt
                inside = (expected > ctrl.q_low[:6] + 1e-3) & (expected < ctrl.q_high[:6] - 1e-3)
                assert torch.allclose(swing_q[i][inside], expected[inside], atol=1e-5)
                checked += 1
        for i in range(2):
            if bool(raw["liftoff"][i]):
                swings.append({"env": i, "start": float(gap[i]), "end": None})
            if bool(raw["touchdown"][i]):
                for sw in swings:
                    if sw["env"] == i and sw["end"] is None:
                        sw["end"] = float(prev["gap"][i])  # the landing foot, one tick before touchdown
        prev = {"single": single, "side": side.clone(), "q": swing_q, "gap": gap}
        obs = env.step(obs.update(action))["next"]
    done = [sw for sw in swings if sw["end"] is not None]
    assert checked > 20 and len(done) >= 2
    for sw in done:  # the commanded foot closes on Eq. 17's target over the swing (touchdown may come early)
        assert sw["end"] < sw["start"], sw
        assert sw["start"] < 0.1 or sw["end"] < 0.5 * sw["start"], sw
    assert any(sw["start"] > 0.1 for sw in done)


def test_stance_hips_are_torque_controlled(rollout):
    steps, _ = rollout
    action, raw = steps[-1]
    stance = raw["stance"]
    for i in range(3):
        hips = slice(6 * int(stance[i]) + 1, 6 * int(stance[i]) + 3)  # hip_y, hip_x
        assert (action["kp"][i, hips] == 0).all()
    limits = torch.tensor([j.torque_limit_nm for j in JOINTS] * 2)
    assert (action["tau_ff"].abs() <= limits + 1e-4).all()


def test_retired_experiments_load_only_at_their_neutral_values():
    from dataclasses import asdict

    from research.control.core import CoreParams

    d = asdict(load_params())
    d.update(push_off_nm_per_mps=0.0, push_off_start=0.85, ankle_spring_nm_per_rad=0.0, forward_target_per_mps=0.0)
    d["gait"] = {**d["gait"], "swing_per_speed_s": 0.0}
    assert CoreParams.from_dict(d) == load_params()
    with pytest.raises(ValueError, match="retired core parameters set"):
        CoreParams.from_dict({**d, "push_off_nm_per_mps": 110.0})
    with pytest.raises(ValueError, match="retired core parameters set"):
        CoreParams.from_dict({**d, "gait": {**d["gait"], "swing_per_speed_s": -0.1}})
    with pytest.raises(ValueError, match="unknown core parameters"):
        CoreParams.from_dict({**d, "push_harder": 1.0})


def test_offset_gravity_compensation_is_a_switch_of_the_stance_hip_torque():
    from dataclasses import replace

    env = ExoBipedEnv(EnvConfig(num_envs=2, init_forward_speed_mps=(0.2, 0.2)), seed=2)
    on = CoreController(env.heights, load_params())
    off = CoreController(env.heights, replace(load_params(), offset_gravity_compensation=False))
    obs = env.reset()
    state = on.initial_state(obs)
    for _ in range(30):
        action, state_next, raw_on = on(obs, state)
        _, _, raw_off = off(obs, state)
        obs, state = env.step(obs.update(action))["next"], state_next
    diff = (raw_on["stance_hip_torque"] - raw_off["stance_hip_torque"]).abs().max()
    assert 1.0 < float(diff) < 200.0  # N m: the upper body's off-axis weight, about 0.1 m x 600 N at most


def test_unknown_controller_is_a_clear_error():
    with pytest.raises(ValueError, match="unknown controller 'pid'; choose one of core-clipped, raw-core"):
        load_params("pid")
    assert CONTROLLERS == ("core-clipped", "raw-core")
    assert load_params("core-clipped").clip and not load_params("raw-core").clip


def test_reset_where_restores_only_the_masked_envs(rollout):
    _, state = rollout
    env = ExoBipedEnv(EnvConfig(num_envs=3))
    ctrl = CoreController([1.8] * 3)
    obs = env.reset()
    fresh = ctrl.reset_where(state, torch.tensor([True, False, False]), obs)
    assert fresh.gait.phase[0] == DOUBLE and fresh.gait.steps[0] == 0
    assert fresh.gait.steps[1] == state.gait.steps[1]
    np.testing.assert_array_equal(fresh.q_des[0].numpy(), obs["joint_pos"][0].double().numpy())


def _single_support_obs(yaw_rad: float):
    """An env stepped into single support by the controller, then its torso turned by yaw_rad."""
    from dataclasses import replace

    env = ExoBipedEnv(EnvConfig(num_envs=1, init_forward_speed_mps=(1.0, 1.0), init_yaw_noise_rad=0.0), seed=3)
    params = replace(load_params(), heading_hold=True)
    ctrl = CoreController([1.8], params)
    obs = env.reset()
    state = ctrl.initial_state(obs)
    while not bool(state.gait.swinging()[0]):
        action, state, _ = ctrl(obs, state)
        obs = env.step(obs.update(action))["next"]
    obs = obs.clone()
    half = torch.tensor(yaw_rad / 2, dtype=torch.float64)
    turn = torch.stack([half.cos(), 0 * half, 0 * half, half.sin()]).float()
    w, v = turn[0], turn[1:]
    q = obs["torso_quat"][0]
    obs["torso_quat"][0] = torch.cat([w * q[:1] - (v * q[1:]).sum(-1, keepdim=True),
                                      w * q[1:] + q[0] * v + torch.linalg.cross(v, q[1:])])
    return ctrl, obs, state


def test_heading_hold_turns_the_torso_back_within_the_torsional_friction_cone():
    """Stance hip-z torque acts on the torso as -tau * axis: it must oppose the yaw error, and
    stay inside |tau| <= yaw_torque_per_newton * sole normal force."""
    for yaw in (0.2, -0.2):
        ctrl, obs, state = _single_support_obs(yaw)
        action, _, raw = ctrl(obs, state)
        stance = int(raw["stance"][0])
        kin = ctrl.kin(obs["joint_pos"].double())
        a_z = float(kin.joint_axis[0, 6 * stance, 2])
        tau = float(action["tau_ff"][0, 6 * stance])
        assert -tau * a_z * yaw < 0, (yaw, tau, a_z)
        limit = ctrl.params.yaw_torque_per_newton * float(obs["contact_force"][0, stance])
        assert abs(tau) <= limit + 1e-4 and float(action["kp"][0, 6 * stance]) == 0.0


def test_knee_support_is_the_jacobian_transpose_of_the_weight():
    """Virtual work: tau_knee * dq = -W * dz_sole for a small knee rotation (torso upright)."""
    ctrl = CoreController([1.8], load_params(), dtype=torch.float64)  # float64 for the finite difference
    q = torch.zeros(1, 12, dtype=torch.float64)
    q[0, 3], q[0, 4] = 0.4, -0.2  # left knee bent, ankle
    kin = ctrl.kin(q)
    R = torch.eye(3, dtype=torch.float64)[None]
    tau = ctrl._knee_support_torque(kin, R, torch.tensor([0]), torch.tensor([True]))
    dq = 1e-6
    q2 = q.clone()
    q2[0, 3] += dq
    dz = float(ctrl.kin(q2).sole_pos[0, 0, 2] - kin.sole_pos[0, 0, 2])
    weight = 9.81 * float(ctrl.kin.total_mass[0])
    assert float(tau[0]) == pytest.approx(-weight * dz / dq, rel=1e-5)
    assert dz > 0 and float(tau[0]) < 0  # bending lifts the sole toward the torso; the torque extends


def test_per_env_parameters_equal_separate_controllers():
    """A batch with one parameter set per env computes what one controller per env would.

    In float64, where it holds to round-off: in float32 the batch of two and the batch of one
    round differently on some CPUs (an AMD EPYC: up to 0.13 N m of tau_ff in one tick from the
    same state), which says nothing about the per-env parameters."""
    from dataclasses import replace

    base = load_params()
    other = replace(base, swing_kp=base.swing_kp * 1.5, clearance_m=0.05, gait=replace(base.gait, swing_s=0.4))
    env = ExoBipedEnv(EnvConfig(num_envs=2, init_forward_speed_mps=(1.0, 1.0)), seed=2)
    obs = env.reset()
    both = CoreController([1.8, 1.8], [base, other], dtype=torch.float64)
    singles = [CoreController([1.8], p, dtype=torch.float64) for p in (base, other)]
    state = both.initial_state(obs)
    states = [c.initial_state(obs[i : i + 1]) for i, c in enumerate(singles)]
    for _ in range(30):
        action, state, _ = both(obs, state)
        for i, c in enumerate(singles):
            a_i, states[i], _ = c(obs[i : i + 1], states[i])
            for key in ("q_target", "qd_target", "tau_ff", "kp", "kd"):
                assert torch.allclose(action[key][i], a_i[key][0], rtol=0, atol=1e-9), key
        obs = env.step(obs.update(action))["next"]
    with pytest.raises(ValueError, match="'heading_hold' must be the same for every env"):
        CoreController([1.8, 1.8], [base, replace(base, heading_hold=not base.heading_hold)])
    with pytest.raises(ValueError, match="3 parameter sets for 2 envs"):
        CoreController([1.8, 1.8], [base] * 3)


def _push_sideways(obs, state, toward_swing_mps: float):
    """``obs`` with the torso's velocity turned sideways, ``toward_swing_mps`` towards the swing leg."""
    obs = obs.clone()
    left_swing = int(state.gait.swing[0]) == 0
    obs["torso_linvel"][0, 1] += toward_swing_mps if left_swing else -toward_swing_mps
    return obs


def test_no_crossing_keeps_the_swing_target_beside_the_stance_foot():
    """A fast sideways COM towards the stance leg makes Eq. 17 aim the swing foot across the
    stance foot; with ``no_crossing`` it stays min_foot_separation_m away, on its own side."""
    from dataclasses import replace

    ctrl, obs, state = _single_support_obs(0.0)
    obs = _push_sideways(obs, state, -1.5)
    swing, stance = int(state.gait.swing[0]), int(state.gait.stance[0])
    side = 1.0 if swing == 0 else -1.0  # +y is left
    com_y = float(obs["torso_pos"][0, 1] + obs["com_pos"][0, 1])
    stance_y = float(obs["sole_pos"][0, 3 * stance + 1]) - com_y
    _, _, raw = CoreController([1.8], replace(ctrl.params, no_crossing=False))(obs, state)
    assert side * float(raw["foot_target"][0, 1]) < side * stance_y  # Eq. 17 alone crosses over
    separated = CoreController([1.8], replace(ctrl.params, no_crossing=True, min_foot_separation_m=0.1))
    _, _, raw = separated(obs, state)
    assert side * (float(raw["foot_target"][0, 1]) - stance_y) == pytest.approx(0.1, abs=0.01)


def test_lateral_swing_speedup_is_a_shorter_swing():
    """With the COM moving towards the swing leg at v, the swing follows the trajectory of a
    swing shorter by k (v - v0)."""
    from dataclasses import replace

    ctrl, obs, state = _single_support_obs(0.0)
    ctrl = CoreController([1.8], replace(ctrl.params, lateral_swing_speedup_s_per_mps=0.0))  # the plain swing
    obs["contact"][0, int(state.gait.swing[0])] = 0.0  # no touchdown at this tick
    k, v0, push = 0.2, 0.25, 0.6
    pushed = _push_sideways(obs, state, push)
    quick = CoreController([1.8], replace(ctrl.params, lateral_swing_speedup_s_per_mps=k, lateral_swing_speed_mps=v0))
    _, _, raw = quick(pushed, state)
    speed = pushed["torso_linvel"][0, :2] + pushed["com_vel"][0, :2]
    toward = float(speed[1]) if int(state.gait.swing[0]) == 0 else -float(speed[1])
    shorter = replace(ctrl.params, gait=replace(ctrl.params.gait, swing_s=ctrl.params.gait.swing_s - k * (toward - v0)))
    _, _, ref = CoreController([1.8], shorter)(pushed, state)
    assert toward > v0
    assert torch.allclose(raw["swing_foot_traj"], ref["swing_foot_traj"], atol=1e-6)
    _, _, plain = ctrl(pushed, state)
    assert not torch.allclose(raw["swing_foot_traj"], plain["swing_foot_traj"], atol=1e-4)


def _twice(x):
    """A tensor, or a dataclass of them (ControllerState), repeated along the batch."""
    from dataclasses import fields

    if torch.is_tensor(x):
        return torch.cat([x, x])
    return type(x)(**{f.name: _twice(getattr(x, f.name)) for f in fields(x)})


def test_lateral_swing_speedup_acts_per_env_in_a_mixed_batch():
    """A batch whose first env has the speedup off still speeds up the others (tuner batches)."""
    from dataclasses import replace

    ctrl, obs, state = _single_support_obs(0.0)
    obs["contact"][0, int(state.gait.swing[0])] = 0.0
    pushed = _push_sideways(obs, state, 0.6)
    off, quick = (replace(ctrl.params, lateral_swing_speedup_s_per_mps=k) for k in (0.0, 0.2))
    both = CoreController([1.8, 1.8], [off, quick])
    _, _, raw = both(torch.cat([pushed, pushed]), _twice(state))
    _, _, alone = CoreController([1.8], quick)(pushed, state)
    assert torch.allclose(raw["swing_foot_traj"][1], alone["swing_foot_traj"][0], atol=1e-6)


@pytest.mark.skipif(not os.environ.get("RESEARCH_TEST_COMPILE"),
                    reason="torch.compile takes about a minute; set RESEARCH_TEST_COMPILE=1")
def test_compiled_tick_equals_the_eager_one():
    """compile=True gives the eager tick's commands and state to float32 round-off while walking."""
    env = ExoBipedEnv(EnvConfig(num_envs=4, heights_m=(1.6, 1.8, 2.0, 1.8), init_forward_speed_mps=(0.2, 0.2)),
                      seed=3)
    eager, compiled = CoreController(env.heights), CoreController(env.heights, compile=True)
    obs = env.reset()
    state = eager.initial_state(obs)
    for _ in range(60):
        action, next_state, raw = eager(obs, state)
        a_c, s_c, r_c = compiled(obs, state)
        for key in ("q_target", "kp", "kd"):
            torch.testing.assert_close(a_c[key], action[key], rtol=0, atol=1e-3)
        # The damped-least-squares IK amplifies round-off: the eager float32 tick itself differs
        # from a float64 one by up to 0.007 rad/s and 0.23 N m on a 64-env walk.
        torch.testing.assert_close(a_c["qd_target"], action["qd_target"], rtol=0, atol=0.03)
        torch.testing.assert_close(a_c["tau_ff"], action["tau_ff"], rtol=0, atol=0.5)
        assert torch.equal(s_c.gait.stance, next_state.gait.stance) and torch.equal(s_c.gait.phase,
                                                                                    next_state.gait.phase)
        assert torch.equal(r_c["clip_iterations"], raw["clip_iterations"])
        state = next_state
        obs = env.step(obs.update(action))["next"]


def test_double_support_lasts_linear_in_the_torso_speed_or_the_coms():
    """``ds_torso_speed``: the double support ends after ds_base + ds_per_speed x the torso's
    horizontal speed (the paper), else the COM's. A torso moving at 1.5 m/s over a COM at rest
    ends it at the COM's duration but not at the torso's."""
    from dataclasses import replace

    env = ExoBipedEnv(EnvConfig(num_envs=1, init_forward_speed_mps=(0.0, 0.0)), seed=2)
    obs = env.reset().clone()
    obs["torso_linvel"][0] = torch.tensor([1.5, 0.0, 0.0])
    obs["com_vel"][0] = torch.tensor([-1.5, 0.0, 0.0])  # relative to the torso: the COM at rest
    base = load_params()
    g = base.gait
    for torso, ends in ((False, True), (True, False)):
        ctrl = CoreController([1.8], replace(base, ds_torso_speed=torso))
        state = ctrl.initial_state(obs)
        t = g.ds_base_s + 0.5 * g.ds_per_speed_s * 1.5 - ctrl.dt  # between the two durations after one tick
        state = replace(state, gait=replace(state.gait, t_phase=torch.tensor([t])))
        _, new, _ = ctrl(obs, state)
        assert bool(new.gait.liftoff[0]) is ends, torso


def test_the_reflex_turns_the_knees_target_controller_off():
    """After a premature contact the swing knee gets the reflex torque with kp 0, and with
    ``reflex_knee_free`` (the paper) kd 0 too; without the reflex both gains act."""
    from dataclasses import replace

    from research.control.core import KNEE

    ctrl, obs, state = _single_support_obs(0.0)
    knee = int(state.gait.swing[0]) * 6 + KNEE
    reflexing = replace(state, gait=replace(state.gait, reflex_t=torch.tensor([0.1])))
    p = ctrl.params
    for free in (False, True):
        c = CoreController([1.8], replace(p, reflex_knee_free=free))
        action, _, _ = c(obs, reflexing)
        assert float(action["kp"][0, knee]) == 0.0
        assert float(action["kd"][0, knee]) == (0.0 if free else pytest.approx(p.swing_kd))
        plain, _, _ = c(obs, state)
        assert float(plain["kp"][0, knee]) == pytest.approx(p.swing_kp)
        assert float(plain["kd"][0, knee]) == pytest.approx(p.swing_kd)
        assert float(action["tau_ff"][0, knee]) == pytest.approx(float(plain["tau_ff"][0, knee]) + p.reflex_knee_nm,
                                                                 abs=1e-3)


def _mean_forward_tilt(params, ticks=200, after=75):
    """Mean forward component (along the walking heading) of the torso's z axis while walking."""
    env = ExoBipedEnv(EnvConfig(num_envs=2, heights_m=(1.8, 1.8), init_forward_speed_mps=(0.2, 0.2)), seed=3)
    ctrl = CoreController([1.8, 1.8], params)
    obs = env.reset()
    state = ctrl.initial_state(obs)
    forward = []
    for t in range(ticks):
        action, state, _ = ctrl(obs, state)
        obs = env.step(obs.update(action))["next"]
        if t >= after:
            w, x, y, z = obs["torso_quat"].unbind(-1)
            axis = torch.stack([2 * (x * z + w * y), 2 * (y * z - w * x)], -1)
            forward.append(axis[:, 0] * torch.cos(state.heading) + axis[:, 1] * torch.sin(state.heading))
    return torch.stack(forward).mean(0)


@pytest.mark.slow  # two 1.8 m walks of several seconds (21 s); the lean's entry is also in test_speed.py
def test_torso_lean_tilts_the_walking_torso_forward_by_about_the_lean():
    """``torso_lean_rad`` is Eq. 9's reference along the heading: forward, about its size."""
    from dataclasses import replace

    upright = _mean_forward_tilt(load_params())
    leaned = _mean_forward_tilt(replace(load_params(), torso_lean_rad=0.08))
    print(f"mean forward tilt upright {upright.tolist()}, leaned 0.08 rad {leaned.tolist()}")
    assert bool(((leaned - upright) > 0.04).all()) and bool(((leaned - upright) < 0.12).all())


def test_max_forward_placement_bounds_eq17s_forward_target_only():
    """A body far faster than the command gets Eq. 17's foot well ahead of the COM; with
    ``max_forward_placement_m`` the forward target stops at the bound, its lateral one and the
    rest of the command stay; 0 (the default) is the plain controller's command to the bit."""
    from dataclasses import replace

    ctrl, obs, state = _single_support_obs(0.0)
    obs["contact"][0, int(state.gait.swing[0])] = 0.0  # no touchdown at this tick
    obs["torso_linvel"][0, 0] += 1.5  # about 2.5 m/s against the 1.0 m/s command
    plain = CoreController([1.8], replace(ctrl.params, max_forward_placement_m=0.0))
    capped = CoreController([1.8], replace(ctrl.params, max_forward_placement_m=0.05))
    a_ref, s_ref, ref = plain(obs, state)
    a_cap, _, raw = capped(obs, state)
    a_def, _, _ = CoreController([1.8], ctrl.params)(obs, state)
    assert all(torch.equal(a_def[k], a_ref[k]) for k in a_ref.keys())
    c, s_ = torch.cos(s_ref.heading[0]), torch.sin(s_ref.heading[0])
    ahead = lambda xy: float(c * xy[0] + s_ * xy[1])  # noqa: E731
    side = lambda xy: float(-s_ * xy[0] + c * xy[1])  # noqa: E731
    assert ahead(ref["foot_target"][0, :2]) > 0.1
    assert abs(ahead(raw["foot_target"][0, :2]) - 0.05) < 1e-5
    assert abs(side(raw["foot_target"][0, :2]) - side(ref["foot_target"][0, :2])) < 1e-5
    assert float(raw["foot_target"][0, 2]) == float(ref["foot_target"][0, 2])


def test_placement_bound_fades_out_with_the_command():
    """With a fade from 1.0 to 1.2 m/s the bound acts fully at a 1.0 m/s command, not at all at
    1.2 m/s (Eq. 17's own target), and halfway at 1.1 m/s; a fade whose end is not above its
    start is refused."""
    from dataclasses import replace

    ctrl, obs, state = _single_support_obs(0.0)
    obs["contact"][0, int(state.gait.swing[0])] = 0.0  # no touchdown at this tick
    obs["torso_linvel"][0, 0] += 1.5
    faded = replace(ctrl.params, max_forward_placement_m=0.05, placement_bound_fade_from_mps=1.0,
                    placement_bound_fade_to_mps=1.2)

    def ahead(params, speed):
        o = obs.clone()
        o["target_speed"][:] = speed
        _, s_, info = CoreController([1.8], params)(o, state)
        c, s = torch.cos(s_.heading[0]), torch.sin(s_.heading[0])
        return float(c * info["foot_target"][0, 0] + s * info["foot_target"][0, 1])

    plain = replace(ctrl.params, max_forward_placement_m=0.0)
    capped = replace(ctrl.params, max_forward_placement_m=0.05)
    assert abs(ahead(faded, 1.0) - ahead(capped, 1.0)) < 1e-6
    assert abs(ahead(faded, 1.2) - ahead(plain, 1.2)) < 1e-6
    mid = ahead(faded, 1.1)
    assert abs(mid - 0.5 * (ahead(plain, 1.1) + ahead(capped, 1.1))) < 1e-5
    assert ahead(plain, 1.1) > ahead(capped, 1.1) + 0.02
    with pytest.raises(ValueError, match="must exceed"):
        CoreParams.from_dict({"placement_bound_fade_from_mps": 1.0, "placement_bound_fade_to_mps": 1.0})


def test_rear_placement_continues_eq16_behind_the_com_up_to_its_bound():
    """With ``max_rear_placement_m`` a body slower than Eq. 17's target energy gets its foot
    behind the COM (Eq. 16's distance continued, at most the bound), its lateral target the
    same; a body faster than the target is placed as without it; 0 is the plain controller."""
    from dataclasses import replace

    ctrl, obs, state = _single_support_obs(0.0)
    obs["contact"][0, int(state.gait.swing[0])] = 0.0  # no touchdown at this tick

    def target(params, dv):
        o = obs.clone()
        o["torso_linvel"][0, 0] += dv
        _, s_, info = CoreController([1.8], params)(o, state)
        c, s = torch.cos(s_.heading[0]), torch.sin(s_.heading[0])
        xy = info["foot_target"][0, :2]
        return float(c * xy[0] + s * xy[1]), float(-s * xy[0] + c * xy[1])

    plain, rear = replace(ctrl.params, max_rear_placement_m=0.0), replace(ctrl.params, max_rear_placement_m=0.03)
    slow_plain, slow_rear = target(plain, -0.5), target(rear, -0.5)
    assert abs(slow_rear[0] - (slow_plain[0] - 0.03)) < 1e-5 and abs(slow_rear[1] - slow_plain[1]) < 1e-5
    fast_plain, fast_rear = target(plain, 1.5), target(rear, 1.5)
    assert fast_plain == fast_rear and fast_plain[0] > 0.1


def test_swing_retraction_adds_the_end_velocitys_hermite_term():
    """With ``swing_retraction`` rho the swing trajectory (relative to the COM) is the plain one
    plus -rho v T h(s), h the quintic Hermite basis of the end velocity, and its rate ends at
    -rho v: the foot's world velocity at the nominal touchdown is (1 - rho) times the COM's."""
    from dataclasses import replace

    ctrl, obs, state = _single_support_obs(0.0)
    obs["contact"][0, int(state.gait.swing[0])] = 0.0  # no touchdown at this tick
    state = replace(state, gait=replace(state.gait, t_phase=torch.full_like(state.gait.t_phase, 0.15)))  # mid-swing
    plain = CoreController([1.8], replace(ctrl.params, swing_retraction=0.0))
    rho = 0.6
    retracting = CoreController([1.8], replace(ctrl.params, swing_retraction=rho))
    _, _, ref = plain(obs, state)
    _, _, raw = retracting(obs, state)
    com_vel = (obs["torso_linvel"][0] + obs["com_vel"][0])[:2]
    swing_s = float(ref["swing_s"][0])
    s = min(float(state.gait.t_phase[0]) + ctrl.dt, swing_s) / swing_s  # the phase after this tick's advance
    h = s**3 * (-3 * s**2 + 7 * s - 4)
    shift = raw["swing_foot_traj"][0, :2] - ref["swing_foot_traj"][0, :2]
    assert 0 < s < 1 and shift.abs().max() > 1e-3
    torch.testing.assert_close(shift, -rho * com_vel * swing_s * h, atol=2e-5, rtol=1e-3)
    assert torch.equal(raw["swing_foot_traj"][0, 2], ref["swing_foot_traj"][0, 2])  # the height alone untouched
    # The basis: h = h' = h'' = 0 at the lift-off, h = h'' = 0 and h' = 1 at the end.
    t = torch.tensor([0.0, 1.0], dtype=torch.float64, requires_grad=True)
    hh = t**3 * (-3 * t**2 + 7 * t - 4)
    (d1,) = torch.autograd.grad(hh.sum(), t, create_graph=True)
    (d2,) = torch.autograd.grad(d1.sum(), t)
    assert hh.detach().abs().max() < 1e-12 and d1.detach().tolist() == [0.0, 1.0] and d2.abs().max() < 1e-12


def test_step_feedback_holds_its_forward_offset_through_the_swing():
    """With ``step_feedback_s`` the swing's forward target moves by the offset held since lift-off
    (the lateral target and the height stay); 0 (the default) is the plain controller to the bit."""
    from dataclasses import replace

    ctrl, obs, state = _single_support_obs(0.0)
    obs["contact"][0, int(state.gait.swing[0])] = 0.0  # no touchdown at this tick
    held = replace(state, step_offset=torch.full((1,), 0.04, dtype=state.step_offset.dtype))
    a_plain, _, plain = CoreController([1.8], ctrl.params)(obs, held)
    a_ref, _, _ = CoreController([1.8], ctrl.params)(obs, state)
    assert all(torch.equal(a_plain[k], a_ref[k]) for k in a_ref.keys())  # off: the held offset is inert
    fb = CoreController([1.8], replace(ctrl.params, step_feedback_s=0.1))
    _, s_fb, raw = fb(obs, held)
    assert float(s_fb.step_offset[0]) == pytest.approx(0.04)  # no lift-off at this tick: held
    c, s = torch.cos(s_fb.heading[0]), torch.sin(s_fb.heading[0])
    d = raw["foot_target"][0] - plain["foot_target"][0]
    assert float(c * d[0] + s * d[1]) == pytest.approx(0.04, abs=1e-5)
    assert abs(float(-s * d[0] + c * d[1])) < 1e-5 and abs(float(d[2])) < 1e-6


def test_step_feedback_sets_its_offset_at_lift_off_from_the_fast_speed_error():
    from dataclasses import replace
    from types import SimpleNamespace

    ctrl = CoreController([1.8, 1.8, 1.8], replace(load_params(), step_feedback_s=0.2, step_feedback_filter_s=1.0))
    one = torch.ones(3, dtype=ctrl.dtype)
    f = SimpleNamespace(speed_ref=1.2 * one, speed_cmd=1.3 * one, cy=one, sy=0 * one,
                        com_vel=torch.tensor([[1.3, 0, 0], [1.0, 0, 0], [3.0, 0, 0]], dtype=ctrl.dtype))
    g = SimpleNamespace(liftoff=torch.tensor([True, False, True]))
    slow, offset = ctrl._step_feedback_update(f, g, torch.full((3,), 0.05, dtype=ctrl.dtype), 0.01 * one)
    err = torch.tensor([0.1, -0.2, 1.8], dtype=ctrl.dtype)  # speed minus the regulation's reference
    assert offset.tolist() == pytest.approx([0.2 * (0.1 - 0.05), 0.01, 0.1], abs=1e-6)  # at lift-off, held, bounded
    k = ctrl.dt / (1.0 + ctrl.dt)
    for bad in ({"step_feedback_s": -0.1}, {"step_feedback_filter_s": 0.0}):
        with pytest.raises(ValueError, match="step_feedback"):
            CoreParams.from_dict(bad)
    assert slow.tolist() == pytest.approx((0.05 + k * (err - 0.05)).tolist(), abs=1e-6)
