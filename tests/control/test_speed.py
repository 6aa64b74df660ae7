"""Speed regulation (control/speed.py): off it is the core of today bitwise; the virtual force is
J^T F; the cadence shortens the swing as specified; the reference ramps to the command."""

import os
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch

from research.control import speed as sp
from research.control.core import ANKLE_X, ANKLE_Y, KNEE, CoreController, load_params
from research.control.gait import SINGLE
from research.envs.exo_env import CONTROL_DT, EnvConfig, ExoBipedEnv

KEYS = ("q_target", "qd_target", "tau_ff", "kp", "kd")
REFERENCE = Path(__file__).with_name("data") / "core_actions_46ee243.npz"
"""The actions of the core before speed regulation existed (commit 46ee243, ``record()``)."""
PARAMS_46EE243 = load_params("core-clipped", Path(__file__).with_name("data") / "core_1.8m_46ee243.json")
"""That core's parameter file (the committed one of commit 46ee243, without a ``speed`` block)."""
OFF = replace(load_params("core-clipped"), speed=sp.SpeedParams())
"""The committed parameters with every speed-regulation term off."""
PROBE_BEST = sp.SpeedParams(ramp_mps2=0.3, force_gain_n_s_per_m=1000.0, force_max_n=250.0,
                            swing_shortening_s_per_mps=0.30, fast_hip_y_kd_scale=0.0, fast_torso_lean_rad=0.078)
"""The settings of ``shared/probes/speed_ceiling``'s best (probe_ctrl_v2), with a ramp instead of its time gate."""


def record(ctrl=None, ticks: int = 40) -> dict[str, np.ndarray]:
    """(ticks, 3, 12) actions of ``ctrl`` (default: the committed core-clipped) walking 3 statures
    at 0.7 / 1.0 / 1.3 m/s from a 0.2 m/s launch, seed 7."""
    env = ExoBipedEnv(EnvConfig(num_envs=3, heights_m=(1.6, 1.8, 2.0), target_speeds_mps=(0.7, 1.0, 1.3),
                                init_forward_speed_mps=(0.2, 0.2)), seed=7)
    ctrl = ctrl or CoreController([1.6, 1.8, 2.0], PARAMS_46EE243)
    obs = env.reset()
    state = ctrl.initial_state(obs)
    out = {k: [] for k in KEYS}
    for _ in range(ticks):
        action, state, _ = ctrl(obs, state)
        for k in KEYS:
            out[k].append(action[k].numpy().copy())
        obs = env.step(obs.update(action))["next"]
    env.close()
    return {k: np.stack(v) for k, v in out.items()}


def test_regulation_off_is_the_core_of_today_bitwise(monkeypatch):
    """The parameters of the core before it (every term off) never call the module and give the
    recorded actions of that core: to the bit on a CPU that rounds float32 as the recording's
    did (this project's machines), within 1e-4 on one that does not (another BLAS or vector
    width changes the last bits, and 40 closed-loop ticks carry them on)."""
    assert not any(PARAMS_46EE243.speed.terms().values())

    def forbidden(*args, **kwargs):
        raise AssertionError("speed regulation called while off")

    for name in ("reference", "stance_force_torques", "swing_shortening", "stance_hip_y_kd", "torso_lean",
                 "filtered_speed"):
        monkeypatch.setattr(sp, name, forbidden)
    got, want = record(), np.load(REFERENCE)
    if not all(np.array_equal(got[k], want[k]) for k in KEYS):
        for k in KEYS:
            np.testing.assert_allclose(got[k], want[k], rtol=1e-4, atol=1e-4, err_msg=k)


def test_terms_at_zero_strength_leave_the_actions_bitwise():
    """Every term computed (switched on) at a strength that adds nothing: the same actions, so
    where the terms enter the tick leaves the core's arithmetic alone."""
    idle = sp.SpeedParams(ramp_mps2=0.5, lead_mps=1e9, integral_gain_per_s=1.0, integral_max_mps=0.0,
                          force_gain_n_s_per_m=1000.0, force_max_n=0.0, lag_gain_n_s_per_m=1000.0,
                          swing_shortening_s_per_mps=1e-9, max_swing_shortening_s=0.0,
                          fast_hip_y_kd_scale=1.0 - 1e-9, fast_full_mps=1e9, fast_torso_lean_rad=1e-30)
    params = replace(PARAMS_46EE243, speed=idle)
    assert all(params.speed.terms().values())
    got, want = record(CoreController([1.6, 1.8, 2.0], params), ticks=25), record(ticks=25)
    for k in KEYS:
        assert np.array_equal(got[k], want[k]), k


def _bent_leg(stance: int) -> tuple[torch.Tensor, torch.Tensor]:
    """A stance leg with every joint off zero (float64) and a torso pitched and rolled."""
    q = torch.zeros(1, 12, dtype=torch.float64)
    q[0, 6 * stance:6 * stance + 6] = torch.tensor([0.05, -0.3, 0.08, 0.5, 0.15, -0.06], dtype=torch.float64)
    a, b = 0.2, -0.1
    pitch = torch.tensor([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]], dtype=torch.float64)
    roll = torch.tensor([[1, 0, 0], [0, np.cos(b), -np.sin(b)], [0, np.sin(b), np.cos(b)]], dtype=torch.float64)
    return q, (pitch @ roll)[None]


@pytest.mark.parametrize("stance", [0, 1])
def test_virtual_force_torques_are_j_transpose_f_of_the_hip_with_the_foot_fixed(stance):
    """tau_j = F . d x_hip / d q_j, the derivative by central differences of the hip's world
    position with the stance foot held fixed in the world (``Kinematics``: the hip relative to
    the sole in the foot's frame, turned to the world by the foot's orientation at q), on the
    knee and ankle only."""
    ctrl = CoreController([1.8], load_params(), dtype=torch.float64)
    q, R = _bent_leg(stance)
    force = torch.tensor([[180.0, -40.0, 25.0]], dtype=torch.float64)
    tau = sp.virtual_force_torques(ctrl.kin(q), R, torch.tensor([stance]), force)[0]

    def hip_from_foot(qq):  # the hip in the stance foot's frame, m
        k = ctrl.kin(qq)
        return k.foot_rot[0, stance].T @ (k.joint_pos[0, 6 * stance] - k.sole_pos[0, stance])

    foot_to_world = R[0] @ ctrl.kin(q).foot_rot[0, stance]
    h = 1e-6
    for j in range(6):
        dq = torch.zeros_like(q)
        dq[0, 6 * stance + j] = h
        column = foot_to_world @ (hip_from_foot(q + dq) - hip_from_foot(q - dq)) / (2 * h)  # world, m/rad
        expected = float(force[0] @ column) if j in (KNEE, ANKLE_Y, ANKLE_X) else 0.0
        assert float(tau[j]) == pytest.approx(expected, abs=1e-6), j
    assert abs(float(tau[KNEE])) > 10 and abs(float(tau[ANKLE_Y])) > 10  # the check has something to check


def test_forward_force_is_clipped_and_scheduled_with_the_reference():
    p = sp.SpeedParams(force_gain_n_s_per_m=1000.0, force_max_n=250.0)
    v_ref = torch.tensor([0.5, 0.85, 1.3, 1.3, 1.3])
    v_fwd = torch.tensor([0.4, 0.8, 1.25, 0.9, 1.6])
    f = sp.forward_force(v_ref, v_fwd, p)
    # gains: 1000 x 0.3 (floor, below 0.7), x 0.5 (midway 0.7-1.0), x 1 (from 1.0)
    assert f.tolist() == pytest.approx([30.0, 25.0, 50.0, 250.0, -250.0], abs=1e-4)


def test_the_lag_force_pushes_only_beyond_the_deadband_and_never_brakes():
    """k_lag max(v_ref - max(v_fwd, v_avg) - d, 0) on top of the scheduled force: zero within d of the
    reference and when the body is ahead of it, linear beyond, clipped with the rest."""
    p = sp.SpeedParams(force_gain_n_s_per_m=0.0, lag_gain_n_s_per_m=2000.0, lag_deadband_mps=0.1, force_max_n=250.0)
    v_ref = torch.full((5,), 1.0, dtype=torch.float64)
    v_avg = torch.tensor([1.0, 0.95, 0.85, 0.5, 1.4], dtype=torch.float64)
    f = sp.forward_force(v_ref, v_avg, p, v_avg)
    assert f.tolist() == pytest.approx([0.0, 0.0, 100.0, 250.0, 0.0])
    assert torch.equal(sp.forward_force(v_ref, v_avg, p), torch.zeros(5, dtype=torch.float64))  # no v_avg: off
    # the smaller lag counts: ahead now (a launch) or ahead over the filter (a step's trough)
    now, filtered = torch.tensor([0.5, 1.2], dtype=torch.float64), torch.tensor([1.2, 0.5], dtype=torch.float64)
    assert sp.forward_force(v_ref[:2], now, p, filtered).tolist() == [0.0, 0.0]
    assert sp.forward_force(v_ref[:2], now, p, torch.full_like(now, 0.5)).tolist() == [250.0, 0.0]
    assert sp.SpeedParams(lag_gain_n_s_per_m=1.0).terms()["lag"] and not sp.SpeedParams().terms()["lag"]


def test_the_filtered_speed_is_first_order_and_zero_time_constant_follows_at_once():
    v = torch.tensor([1.0], dtype=torch.float64)
    prev = torch.tensor([0.0], dtype=torch.float64)
    slow = sp.filtered_speed(prev, v, sp.SpeedParams(lag_filter_s=0.2), dt=0.02)
    assert float(slow) == pytest.approx(0.1)
    assert float(sp.filtered_speed(prev, v, sp.SpeedParams(lag_filter_s=0.0), dt=0.02)) == 1.0
    assert sp.filtered_speed(None, v, sp.SpeedParams(), dt=0.02) is v


def test_the_controller_carries_the_filtered_speed_from_the_launch():
    """The state's speed_avg starts at the measured forward COM speed and, with the lag term on,
    follows the body's forward speed with the time constant; off, it is carried unchanged."""
    committed = load_params("core-clipped")
    on = replace(committed, speed=replace(committed.speed, lag_gain_n_s_per_m=1000.0, lag_filter_s=0.1))
    for params, moves in ((on, True), (OFF, False)):
        env = ExoBipedEnv(EnvConfig(num_envs=1, target_speeds_mps=(1.0,), init_forward_speed_mps=(0.2, 0.2)), seed=3)
        obs = env.reset()
        ctrl = CoreController([1.8], params)
        state = ctrl.initial_state(obs)
        forward = lambda o: float((o["com_vel"] + o["torso_linvel"])[0, 0])  # noqa: E731  (heading: world +x)
        expected = start = forward(obs)
        assert float(state.speed_avg[0]) == pytest.approx(expected)
        for _ in range(15):
            action, state, _ = ctrl(obs, state)
            if moves:
                expected += min(CONTROL_DT / 0.1, 1.0) * (forward(obs) - expected)
            assert float(state.speed_avg[0]) == pytest.approx(expected, abs=1e-6)
            obs = env.step(obs.update(action))["next"]
        assert moves == (abs(expected - start) > 1e-3)  # the body's speed changed, and the filter with it
        env.close()


def _single_support(speed_mps: float, params):
    """A controller with ``params``, an observation in single support at ``speed_mps`` and its state."""
    env = ExoBipedEnv(EnvConfig(num_envs=1, target_speeds_mps=(speed_mps,), init_forward_speed_mps=(0.8, 0.8)), seed=4)
    ctrl = CoreController([1.8], params)
    obs = env.reset()
    state = ctrl.initial_state(obs)
    for _ in range(40):
        action, state, _ = ctrl(obs, state)
        obs = env.step(obs.update(action))["next"]
        if int(state.gait.phase[0]) == SINGLE and float(state.gait.t_phase[0]) > 0.1:
            break
    env.close()
    assert int(state.gait.phase[0]) == SINGLE
    obs["contact"][0, int(state.gait.swing[0])] = 0.0  # no touchdown at the next tick
    return ctrl, obs, state


@pytest.mark.parametrize("speed_mps, shorter_s", [(0.7, 0.0), (1.0, 0.0), (1.2, 0.06), (1.3, 0.09), (1.8, 0.1)])
def test_the_cadence_schedule_shortens_the_swing_above_the_fast_speed(speed_mps, shorter_s):
    """0.3 s per m/s of command above 1.0 m/s, at most 0.1 s: the tick's swing duration and its
    trajectory are those of a core whose nominal swing is that much shorter."""
    base = OFF
    cadence = replace(base, speed=sp.SpeedParams(swing_shortening_s_per_mps=0.3, max_swing_shortening_s=0.1))
    ctrl, obs, state = _single_support(speed_mps, cadence)
    obs["target_speed"][:] = speed_mps
    state = replace(state, speed_ref=torch.tensor([speed_mps]))
    _, _, raw = ctrl(obs, state)
    nominal = base.gait.swing_s
    assert float(raw["swing_s"][0]) == pytest.approx(nominal - shorter_s, abs=1e-6)
    shorter = replace(base, gait=replace(base.gait, swing_s=nominal - shorter_s))
    _, _, ref = CoreController([1.8], shorter)(obs, state)
    assert torch.allclose(raw["swing_foot_traj"], ref["swing_foot_traj"], atol=1e-6)


def test_the_reference_ramps_from_the_launch_to_the_command_and_follows_a_change():
    p = sp.SpeedParams(ramp_mps2=0.5)
    command = torch.tensor([1.3, 0.7, 0.1])
    v = sp.launch_reference(torch.tensor([0.2, 0.25, 0.2]), command)
    assert v.tolist() == pytest.approx([0.2, 0.25, 0.1])  # the launch, or the command if lower
    seen = []
    for _ in range(int(round(3.0 / CONTROL_DT))):
        v = sp.reference(v, command, p, CONTROL_DT)
        seen.append(v)
    seen = torch.stack(seen)
    t = CONTROL_DT * torch.arange(1, len(seen) + 1, dtype=seen.dtype)
    assert torch.allclose(seen[:, 0], torch.clamp(0.2 + 0.5 * t, max=1.3), atol=1e-5)  # 1.3 after 2.2 s
    assert torch.allclose(seen[:, 1], torch.clamp(0.25 + 0.5 * t, max=0.7), atol=1e-5)
    assert (seen[:, 2] == 0.1).all()
    down = sp.reference(torch.tensor([1.3]), torch.tensor([1.0]), p, CONTROL_DT)
    assert float(down[0]) == pytest.approx(1.3 - 0.5 * CONTROL_DT)
    no_ramp = sp.reference(torch.tensor([0.2]), torch.tensor([1.3]), sp.SpeedParams(), CONTROL_DT)
    assert torch.equal(no_ramp, torch.tensor([1.3]))  # ramp 0: the command


def test_the_controller_carries_the_ramp_and_the_terms_follow_it():
    """In the tick: the state's reference starts at the launch speed and reaches the command at
    the ramp's rate; the hip-y damping and the lean follow it in, the hip-x damping stays."""
    params = replace(OFF, speed=replace(PROBE_BEST, ramp_mps2=1.0))
    env = ExoBipedEnv(EnvConfig(num_envs=1, target_speeds_mps=(1.3,), init_forward_speed_mps=(0.2, 0.2)), seed=5)
    ctrl = CoreController([1.8], params)
    obs = env.reset()
    state = ctrl.initial_state(obs)
    start = float(state.speed_ref[0])
    com_x_speed = float(obs["com_vel"][0, 0] + obs["torso_linvel"][0, 0])
    assert start == pytest.approx(com_x_speed) and 0.1 < start < 0.2  # the COM's launch (the torso: 0.2 m/s)
    hip_y_kd = []
    for k in range(70):
        action, state, raw = ctrl(obs, state)
        want = min(1.3, start + 1.0 * CONTROL_DT * (k + 1))
        assert float(state.speed_ref[0]) == pytest.approx(want, abs=1e-5)
        st = 6 * int(state.gait.stance[0])
        hip_y_kd.append(float(action["kd"][0, st + 1]))
        assert float(action["kd"][0, st + 2]) == pytest.approx(params.stance_hip_kd, rel=1e-6)  # hip-x
        obs = env.step(obs.update(action))["next"]
    env.close()
    assert hip_y_kd[0] == pytest.approx(params.stance_hip_kd, rel=1e-6) and hip_y_kd[-1] == 0.0


def test_the_lean_grows_as_the_blend_to_its_power_and_power_one_is_the_linear_lean():
    v = torch.tensor([0.7, 1.0, 1.075, 1.15, 1.225, 1.3, 1.5])
    b = sp.fast_blend(v, PROBE_BEST)
    assert torch.allclose(b, torch.tensor([0.0, 0.0, 0.25, 0.5, 0.75, 1.0, 1.0]))
    assert torch.equal(sp.torso_lean(v, PROBE_BEST), b * 0.078)  # the default power 1, bitwise
    squared = sp.torso_lean(v, replace(PROBE_BEST, fast_torso_lean_power=2.0))
    assert torch.allclose(squared, torch.tensor([0.0, 0.0, 0.0625, 0.25, 0.5625, 1.0, 1.0]) * 0.078)
    assert squared[:2].eq(0.0).all()  # at and below fast_from_mps, no lean either way


def test_the_virtual_force_enters_only_the_stance_knee_and_ankle_in_single_support():
    """The tick with the force on against the same tick with it off: the feedforward torques
    differ by J^T F (``stance_force_torques`` at the tick's kinematics) on the stance knee and
    ankle alone, and not at all in double support (a force small enough that no torque reaches
    its limit)."""
    from research.control.core import quat_to_mat

    base = OFF
    forced = replace(base, speed=sp.SpeedParams(force_gain_n_s_per_m=1000.0, force_max_n=60.0))
    ctrl, obs, state = _single_support(1.3, forced)
    obs["target_speed"][:] = 1.3
    on, _, _ = ctrl(obs, state)
    off, _, _ = CoreController([1.8], base)(obs, state)
    stance = int(state.gait.stance[0])
    diff = (on["tau_ff"] - off["tau_ff"])[0]
    legs = {6 * stance + j for j in (KNEE, ANKLE_Y, ANKLE_X)}
    assert all(float(diff[i]) == 0.0 for i in range(12) if i not in legs)
    kin = ctrl.kin(obs["joint_pos"].to(torch.float32))
    com_vel = obs["com_vel"] + obs["torso_linvel"]
    c, s = torch.cos(state.heading), torch.sin(state.heading)
    want, force = sp.stance_force_torques(kin, quat_to_mat(obs["torso_quat"]), state.gait.stance, torch.tensor([True]),
                                          torch.tensor([1.3]), com_vel, c, s, forced.speed)
    assert float(force[0]) == pytest.approx(60.0)  # slower than 1.3 m/s: a forward push, clipped
    for j in (KNEE, ANKLE_Y, ANKLE_X):
        assert float(diff[6 * stance + j]) == pytest.approx(float(want[0, j]), abs=1e-3)
    assert max(abs(float(diff[i])) for i in legs) > 10.0
    double = replace(state, gait=replace(state.gait, phase=torch.ones_like(state.gait.phase), t_phase=torch.zeros(1)))
    on, _, _ = ctrl(obs, double)
    off, _, _ = CoreController([1.8], base)(obs, double)
    assert torch.equal(on["tau_ff"], off["tau_ff"])


@pytest.mark.skipif(not os.environ.get("RESEARCH_TEST_COMPILE"),
                    reason="torch.compile takes about a minute; set RESEARCH_TEST_COMPILE=1")
def test_the_compiled_tick_with_regulation_equals_the_eager_one():
    """compile=True with every term on (the ramp reaching 1.3 m/s within the walk): the eager
    tick's commands and reference, to float32 round-off (the tolerances of test_core's)."""
    params = replace(OFF, speed=replace(PROBE_BEST, ramp_mps2=2.0))
    env = ExoBipedEnv(EnvConfig(num_envs=2, target_speeds_mps=(1.0, 1.3), init_forward_speed_mps=(0.2, 0.2)), seed=3)
    eager, compiled = CoreController(env.heights, params), CoreController(env.heights, params, compile=True)
    obs = env.reset()
    state = eager.initial_state(obs)
    for _ in range(40):
        action, next_state, _ = eager(obs, state)
        a_c, s_c, _ = compiled(obs, state)
        for key, atol in (("q_target", 1e-3), ("kp", 1e-3), ("kd", 1e-3), ("qd_target", 0.03), ("tau_ff", 0.5)):
            torch.testing.assert_close(a_c[key], action[key], rtol=0, atol=atol)
        torch.testing.assert_close(s_c.speed_ref, next_state.speed_ref, rtol=0, atol=1e-6)
        state = next_state
        obs = env.step(obs.update(action))["next"]
    env.close()
    assert float(state.speed_ref[1]) == pytest.approx(1.3)


def test_the_lead_holds_the_reference_near_the_body_speed():
    v_ref, v_avg = torch.tensor([1.3, 0.5, 1.0, 1.3]), torch.tensor([1.0, 0.4, 0.9, -0.5])
    led = sp.led_reference(v_ref, v_avg, sp.SpeedParams(lead_mps=0.2))
    assert torch.allclose(led, torch.tensor([1.2, 0.5, 1.0, 0.0]))  # at most 0.2 above, never below 0
    assert torch.equal(sp.led_reference(v_ref, v_avg, sp.SpeedParams()), v_ref)  # off
    assert sp.SpeedParams(lead_mps=0.2).terms()["lead"] and not sp.SpeedParams().terms()["lead"]


def test_the_controller_holds_its_reference_within_the_lead_of_the_filtered_speed():
    """In the tick, with a time ramp faster than the launch can follow: the carried reference is
    the ramp's where the body keeps up and the filtered speed plus the lead where it does not."""
    params = replace(OFF, speed=replace(PROBE_BEST, ramp_mps2=2.0, lead_mps=0.2))
    env = ExoBipedEnv(EnvConfig(num_envs=1, target_speeds_mps=(1.3,), init_forward_speed_mps=(0.2, 0.2)), seed=5)
    ctrl = CoreController([1.8], params)
    obs = env.reset()
    state = ctrl.initial_state(obs)
    held = 0
    for k in range(60):
        previous = float(state.speed_ref[0])
        action, state, _ = ctrl(obs, state)
        ref, avg = float(state.speed_ref[0]), float(state.speed_avg[0])
        assert ref <= avg + 0.2 + 1e-6 and ref <= min(1.3, previous + 2.0 * CONTROL_DT) + 1e-6
        held += ref == pytest.approx(avg + 0.2, abs=1e-6)
        obs = env.step(obs.update(action))["next"]
    assert held > 10  # the lead, not the ramp, set the reference for a while


def test_the_integral_grows_with_the_error_once_the_command_is_reached_and_is_bounded():
    p = sp.SpeedParams(integral_gain_per_s=0.5, integral_max_mps=0.1)
    v_ref, cmd = torch.tensor([1.3, 1.2, 0.9, 1.3, 1.3]), torch.tensor([1.3, 1.3, 0.9, 1.3, 1.3])
    v_avg, prev = torch.tensor([1.2, 1.1, 0.8, 1.4, 1.2]), torch.tensor([0.02, 0.05, 0.05, 0.0005, 0.0999])
    got = sp.integral(prev, v_ref, cmd, v_avg, p, 0.02)
    # grows by 0.5 * 0.1 * 0.02; 0 in the launch (the ramp short of the command) and at and below
    # fast_from_mps; never below 0 nor above the bound
    want = torch.tensor([0.02 + 0.001, 0.0, 0.0, 0.0, 0.1])
    assert torch.allclose(got, want, atol=1e-7)
    assert torch.equal(sp.integral(None, v_ref, cmd, v_avg, p, 0.02)[1:3], torch.zeros(2))
    assert p.terms()["integral"] and not sp.SpeedParams().terms()["integral"]
    force = sp.forward_force(v_ref[:1], torch.tensor([1.2]), sp.SpeedParams(force_gain_n_s_per_m=1000.0,
                             force_gain_floor=1.0), offset=torch.tensor([0.05]))
    assert float(force) == pytest.approx(1000.0 * (1.3 + 0.05 - 1.2))


def test_the_schedules_read_the_reference_plus_the_integral_times_its_fraction():
    p = sp.SpeedParams(integral_gain_per_s=0.5, integral_schedule_fraction=0.5)
    v_ref, offset = torch.tensor([1.15, 1.3]), torch.tensor([0.1, 0.04])
    assert torch.allclose(sp.schedule_reference(v_ref, offset, p), torch.tensor([1.2, 1.32]))
    assert torch.equal(sp.schedule_reference(v_ref, None, p), v_ref)  # no integral: the reference
    off = replace(p, integral_schedule_fraction=0.0)
    assert torch.equal(sp.schedule_reference(v_ref, offset, off), v_ref)  # 0: the reference, bitwise


def test_the_controller_shortens_the_swing_for_the_reference_plus_the_integral():
    """In the tick: with the integral's offset I in the state and fraction 1, the swing is that
    of a reference I faster (the cadence schedule, 0.3 s per m/s)."""
    speed = sp.SpeedParams(swing_shortening_s_per_mps=0.3, max_swing_shortening_s=0.1, integral_gain_per_s=1e-9,
                           integral_max_mps=0.2, integral_schedule_fraction=1.0)
    ctrl, obs, state = _single_support(1.15, replace(OFF, speed=speed))
    obs["target_speed"][:] = 1.15
    state = replace(state, speed_ref=torch.tensor([1.15]), speed_int=torch.tensor([0.1]))
    _, new_state, raw = ctrl(obs, state)
    assert float(new_state.speed_int[0]) == pytest.approx(0.1, abs=1e-6)
    assert float(raw["swing_s"][0]) == pytest.approx(OFF.gait.swing_s - 0.3 * (1.25 - 1.0), abs=1e-6)
