"""The double pendulum and stance controller of Sec. 4.1 (``pendulum.py``, ``pendulum_terms.py``,
``stance.py``) against an independent MuJoCo model of the same double pendulum.

The reference MJCF puts both ankle hinges (x, then y) in the leg body and both hip hinges in
the upper body: MuJoCo composes a body's joints in order, each about its axis after the
previous rotation, which is R_x R_y exactly, so no light intermediate bodies (and no mass
fudge) are needed and the match is to rounding error.
"""

import time
from dataclasses import astuple, fields

import mujoco
import numpy as np
import pytest
import torch

from research.control.pendulum import (
    PendulumParams,
    dynamics,
    pendulum_params,
    pendulum_state,
    tilt_vector,
    tilt_x,
    tilt_y,
    torso_angle,
)
from research.control.pendulum_terms import THREADED_MIN_BATCH, single_threaded
from research.control.stance import (
    MAX_DECAY_ITERS,
    StanceGains,
    StanceOutput,
    ground_reaction_force,
    stance_accelerations,
    stance_torques,
    zero_torque_accelerations,
)
from research.envs.body import body_spec
from research.envs.mjcf import GRAVITY_M_S2, LIGHT_LINK_MASS_KG, build_mjcf

HEIGHTS = (1.3, 1.8, 2.3)
TOL = 1e-9


def _select(params: PendulumParams, index) -> PendulumParams:
    return PendulumParams(*(t[index] for t in astuple(params)))


def _pendulum_mjcf(params: PendulumParams, i: int, timestep: float = 0.002) -> str:
    p = {f.name: getattr(params, f.name)[i].tolist() for f in fields(PendulumParams)}
    return f"""<mujoco>
  <compiler angle="radian"/>
  <option gravity="0 0 {-GRAVITY_M_S2!r}" timestep="{timestep!r}" integrator="RK4"/>
  <default><joint type="hinge" armature="0" damping="0"/></default>
  <worldbody>
    <body name="leg">
      <joint name="ankle_x" axis="1 0 0"/>
      <joint name="ankle_y" axis="0 1 0"/>
      <inertial pos="0 0 {p['leg_com']!r}" mass="{p['leg_mass']!r}"
                diaginertia="{p['leg_inertia']!r} {p['leg_inertia']!r} {p['leg_inertia_axial']!r}"/>
      <body name="upper" pos="0 0 {p['leg_length']!r}">
        <joint name="hip_x" axis="1 0 0"/>
        <joint name="hip_y" axis="0 1 0"/>
        <inertial pos="0 0 {p['upper_com']!r}" mass="{p['upper_mass']!r}"
                  diaginertia="{' '.join(repr(v) for v in p['upper_inertia'])}"/>
      </body>
    </body>
  </worldbody>
</mujoco>"""


def _random_states(rng, n, angle=0.8, rate=2.0):
    return torch.tensor(rng.uniform(-angle, angle, (n, 4))), torch.tensor(rng.normal(scale=rate, size=(n, 4)))


def _mujoco_forward(model, data, q, qd, qfrc=None):
    data.qpos[:], data.qvel[:] = q, qd
    data.qfrc_applied[:] = 0.0 if qfrc is None else qfrc
    mujoco.mj_forward(model, data)


@pytest.mark.parametrize("height", HEIGHTS)
def test_dynamics_match_mujoco(height):
    n = 10
    params = pendulum_params([height] * n)
    model = mujoco.MjModel.from_xml_string(_pendulum_mjcf(params, 0))
    data = mujoco.MjData(model)
    q, qd = _random_states(np.random.default_rng(int(height * 10)), n)
    D, C, G = dynamics(q, qd, params)
    bias = (C @ qd.unsqueeze(-1)).squeeze(-1) + G
    err = {"D": 0.0, "C qd + G": 0.0, "G": 0.0, "k'": 0.0}
    for i in range(n):
        _mujoco_forward(model, data, q[i].numpy(), qd[i].numpy())
        full = np.zeros((4, 4))
        mujoco.mj_fullM(model, data, full)
        err["D"] = max(err["D"], np.abs(full - D[i].numpy()).max())
        err["C qd + G"] = max(err["C qd + G"], np.abs(data.qfrc_bias - bias[i].numpy()).max())
        torso_z = data.xmat[model.body("upper").id].reshape(3, 3)[:, 2]
        err["k'"] = max(err["k'"], np.abs(torso_z - tilt_vector(q)[i].numpy()).max())
        _mujoco_forward(model, data, q[i].numpy(), np.zeros(4))
        err["G"] = max(err["G"], np.abs(data.qfrc_bias - G[i].numpy()).max())
    print(f"h={height}: max abs errors vs MuJoCo {err}")
    assert max(err.values()) < TOL
    # D is symmetric positive definite and D_dot - 2C is skew (the Christoffel form).
    assert torch.allclose(D, D.transpose(1, 2), atol=1e-12)
    assert bool((torch.linalg.eigvalsh(D) > 0).all())
    D_dot = torch.func.jvp(lambda x: dynamics(x, qd, params)[0], (q,), (qd,))[1]
    skew = D_dot - 2 * C
    assert torch.allclose(skew, -skew.transpose(1, 2), atol=1e-10)


def test_pendulum_params_match_the_biped_mjcf():
    """Masses, COM heights and pivot inertias against the compiled biped (light links excluded)."""
    params = pendulum_params(HEIGHTS)
    for i, h in enumerate(HEIGHTS):
        model = mujoco.MjModel.from_xml_string(build_mjcf(h, free_joint=False))
        data = mujoco.MjData(model)
        mujoco.mj_forward(model, data)
        names = [model.body(b).name for b in range(1, model.nbody)]
        heavy = [n for n in names if model.body(n).mass[0] > LIGHT_LINK_MASS_KG]
        leg = [n for n in heavy if n in ("left_thigh", "left_exo_thigh", "left_shank", "left_exo_shank")]
        upper = [n for n in heavy if not n.startswith("left_")]
        ankle, hip = data.body("left_ankle_y_link").xpos, data.body("left_thigh").xpos

        def lump(bodies, origin):
            mass = sum(model.body(b).mass[0] for b in bodies)
            com_z = sum(model.body(b).mass[0] * (data.body(b).xipos[2] - origin[2]) for b in bodies) / mass
            ref = origin + np.array([0.0, 0.0, com_z])
            inertia = np.zeros((3, 3))
            for b in bodies:
                R, m, d = data.body(b).ximat.reshape(3, 3), model.body(b).mass[0], data.body(b).xipos - ref
                inertia += R @ np.diag(model.body(b).inertia) @ R.T + m * (d @ d * np.eye(3) - np.outer(d, d))
            return mass, com_z, np.diag(inertia)

        leg_mass, leg_com, leg_inertia = lump(leg, ankle)
        upper_mass, upper_com, upper_inertia = lump(upper, hip)
        np.testing.assert_allclose(
            [params.leg_mass[i], params.leg_length[i], params.leg_com[i], params.leg_inertia[i],
             params.leg_inertia_axial[i], params.upper_mass[i], params.upper_com[i]],
            [leg_mass, hip[2] - ankle[2], leg_com, leg_inertia[:2].mean(), leg_inertia[2], upper_mass, upper_com],
            rtol=1e-12)
        np.testing.assert_allclose(params.upper_inertia[i].numpy(), upper_inertia, rtol=1e-12)
        spec = body_spec(h)
        total = float(params.leg_mass[i] + params.upper_mass[i])
        assert total == pytest.approx(spec.total_mass_kg - spec.segments["foot"].mass_kg, rel=1e-12)


def test_tilt_vector_and_torso_angle_hand_cases():
    a, b = 0.3, -0.5
    q = torch.tensor([[0.0, a, 0.0, b], [a, 0.0, b, 0.0], [0.0, a, 0.0, -a], [0.2, 0.0, 0.0, 0.0],
                      [0.0, 0.0, 0.0, 0.0]], dtype=torch.float64)
    expected_p = torch.tensor([abs(a + b), abs(a + b), 0.0, 0.2, 0.0], dtype=torch.float64)
    assert torch.allclose(torso_angle(q), expected_p, atol=1e-7)
    # A rotation about +y tips +z toward +x; about +x tips +z toward -y.
    k = tilt_vector(q)
    assert torch.allclose(k[0], torch.tensor([np.sin(a + b), 0.0, np.cos(a + b)], dtype=torch.float64), atol=1e-15)
    assert torch.allclose(k[3], torch.tensor([0.0, -np.sin(0.2), np.cos(0.2)], dtype=torch.float64), atol=1e-15)
    assert torch.equal(tilt_x(q), k[:, 0]) and torch.equal(tilt_y(q), k[:, 1])
    # Mixed axes do not commute: R_x(c) R_y(d) e_z = (sin d, -sin c cos d, cos c cos d).
    c, d = 0.4, 0.7
    k_mixed = tilt_vector(torch.tensor([[c, d, 0.0, 0.0]], dtype=torch.float64))[0]
    assert torch.allclose(k_mixed, torch.tensor([np.sin(d), -np.sin(c) * np.cos(d), np.cos(c) * np.cos(d)],
                                                dtype=torch.float64), atol=1e-15)


def test_gains_from_poles():
    gains = StanceGains.from_poles(1.5, 1.2)
    w = 2 * np.pi * 1.5
    assert (gains.kp_x, gains.kv_x, gains.kp_y, gains.kv_y) == pytest.approx((w * w, 2.4 * w, w * w, 2.4 * w))
    default = StanceGains()
    assert default.kv_x**2 >= 4 * default.kp_x and default.kv_y**2 >= 4 * default.kp_y  # zeta >= 1


def test_eq_10_zero_ankle_torque_and_tilt_dynamics():
    params = pendulum_params([1.8] * 6)
    q, qd = _random_states(np.random.default_rng(1), 6, angle=0.4, rate=1.0)
    gains = StanceGains.from_poles(2.0, 1.1)
    qdd = stance_accelerations(q, qd, params, gains)
    D, C, G = dynamics(q, qd, params)
    torque = (D @ qdd.unsqueeze(-1) + C @ qd.unsqueeze(-1)).squeeze(-1) + G
    assert torque[:, :2].abs().max() < 1e-10 * torque[:, 2:].abs().max()
    # Xddot by central differences along q(t) = q + qd t + qdd t^2 / 2 (no autograd Hessian).
    h = 1e-4
    xy = lambda x: tilt_vector(x)[:, :2]  # noqa: E731
    q_plus, q_minus = q + qd * h + 0.5 * qdd * h * h, q - qd * h + 0.5 * qdd * h * h
    accel = (xy(q_plus) - 2 * xy(q) + xy(q_minus)) / h**2
    rate = (xy(q_plus) - xy(q_minus)) / (2 * h)
    kp = torch.tensor([gains.kp_x, gains.kp_y], dtype=torch.float64)
    kv = torch.tensor([gains.kv_x, gains.kv_y], dtype=torch.float64)
    residual = accel + kp * xy(q) + kv * rate
    print(f"Eq. 9 residual by finite differences: {residual.abs().max():.2e} (|Xddot| up to {accel.abs().max():.1f})")
    assert residual.abs().max() < 1e-5 * accel.abs().max()


def test_a_singular_pendulum_gets_a_least_squares_solution_not_an_error():
    """A degenerate stance pendulum (here: the tilt rows of Eq. 10 zeroed in one env, as a torso
    lying flat after a fall can make them) must not stop the batch: that env gets the least
    squares solution, which still meets Eq. 2's zero-ankle-torque rows; the others are unchanged."""
    import dataclasses

    from research.control.pendulum_terms import _stance_terms
    from research.control.stance import _constrained_accelerations

    params = pendulum_params([1.8] * 3)
    q, qd = _random_states(np.random.default_rng(2), 3, angle=0.4, rate=1.0)
    gains = StanceGains.from_poles(2.0, 1.1)
    terms = _stance_terms(q, qd, params)
    jac = terms.tilt_jacobian.clone()
    jac[1] = 0.0
    degenerate = dataclasses.replace(terms, tilt_jacobian=jac)
    qdd = _constrained_accelerations(qd, degenerate, gains)
    assert torch.isfinite(qdd).all()
    plain = _constrained_accelerations(qd, terms, gains)
    assert torch.equal(qdd[[0, 2]], plain[[0, 2]])
    ankle_rows = (terms.D[1, :2] @ qdd[1]) + terms.bias_force[1, :2]
    assert ankle_rows.abs().max() < 1e-8 * terms.bias_force[1, :2].abs().max()


def test_torques_reproduce_qdd_and_grf_in_mujoco():
    """Q applied to the MuJoCo pendulum gives qacc = qdd; the ankle reaction is the GRF."""
    n = 5
    params = pendulum_params([1.8] * n)
    model = mujoco.MjModel.from_xml_string(_pendulum_mjcf(params, 0))
    data = mujoco.MjData(model)
    q, qd = _random_states(np.random.default_rng(2), n, angle=0.3, rate=0.5)
    out = stance_torques(q, qd, params, StanceGains(), clip=False)
    qdd0 = zero_torque_accelerations(q, qd, params)
    err = {"qacc": 0.0, "grf": 0.0, "qacc0": 0.0}
    for i in range(n):
        _mujoco_forward(model, data, q[i].numpy(), qd[i].numpy(), out.torque[i].numpy())
        err["qacc"] = max(err["qacc"], np.abs(data.qacc - out.qdd[i].numpy()).max())
        mujoco.mj_rnePostConstraint(model, data)
        # cfrc_int[leg] = [torque, force] that the world exerts on the leg's subtree (gravity included).
        err["grf"] = max(err["grf"], np.abs(data.cfrc_int[model.body("leg").id, 3:] - out.grf[i].numpy()).max())
        _mujoco_forward(model, data, q[i].numpy(), qd[i].numpy())
        err["qacc0"] = max(err["qacc0"], np.abs(data.qacc - qdd0[i].numpy()).max())
    print(f"max abs errors vs MuJoCo: {err}")
    assert max(err.values()) < TOL
    assert torch.allclose(ground_reaction_force(q, qd, out.qdd, params), out.grf, atol=1e-12)


def test_torso_torque_world_conditions():
    params = pendulum_params([1.8] * 8)
    q, qd = _random_states(np.random.default_rng(3), 8)
    out = stance_torques(q, qd, params, StanceGains())
    R_x = lambda a: torch.tensor([[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]])  # noqa: E731
    R_y = lambda a: torch.tensor([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])  # noqa: E731
    for i, (a0, a1, a2, _) in enumerate(q.tolist()):
        leg = R_x(a0) @ R_y(a1)
        a_hx, a_hy = leg[:, 0], (leg @ R_x(a2))[:, 1]
        tau = out.torso_torque_world[i]
        assert a_hx @ tau == pytest.approx(out.torque[i, 2].item(), abs=1e-10)
        assert a_hy @ tau == pytest.approx(out.torque[i, 3].item(), abs=1e-10)
        assert tilt_vector(q[i : i + 1])[0] @ tau == pytest.approx(0.0, abs=1e-10)
    assert out.torso_torque_world.abs().max() > 1.0  # the test is not vacuous


def _cone_violation(force, mu):
    return torch.maximum(force[:, :2].square().sum(-1) - mu**2 * force[:, 2] ** 2, -force[:, 2])


def test_decay_loop_enters_the_friction_cone():
    """Env 0: inside the cone already; env 1: raw-core leaves it and the zero-torque solution
    is inside; env 2: even the zero-torque solution is outside, so the loop stops at max_iters."""
    mu, decay, max_iters = 0.8, 0.5, 20
    q = torch.tensor([[0.02, -0.03, 0.05, 0.04], [0.0, 0.05, 0.0, 0.6], [0.63, 0.83, 0.21, 0.46]], dtype=torch.float64)
    qd = torch.tensor([[0.1, 0.0, -0.1, 0.1], [0.0, 0.0, 0.0, 3.0], [-0.5, -1.1, -0.2, -1.8]], dtype=torch.float64)
    params = pendulum_params([1.8] * 3)
    gains = StanceGains()
    raw = stance_torques(q, qd, params, gains, mu=mu, clip=False)
    clipped = stance_torques(q, qd, params, gains, mu=mu, decay=decay, max_iters=max_iters)
    qdd_raw = stance_accelerations(q, qd, params, gains)
    qdd0 = zero_torque_accelerations(q, qd, params)
    grf0 = ground_reaction_force(q, qd, qdd0, params)

    # raw-core is Eq. 10's solution as is: zero ankle torque and Q = D qdd + C qd + G by the
    # full-matrix reference (``dynamics``, itself checked against MuJoCo).
    D, C, G = dynamics(q, qd, params)
    q_full = (D @ raw.qdd.unsqueeze(-1) + C @ qd.unsqueeze(-1)).squeeze(-1) + G
    assert q_full[:, :2].abs().max() < 1e-9 and torch.allclose(raw.torque, q_full, atol=1e-9)
    assert torch.allclose(raw.qdd, qdd_raw, atol=1e-12)
    assert torch.equal(raw.iterations, torch.zeros(3, dtype=torch.int64))
    violation_raw, violation0 = _cone_violation(raw.grf, mu), _cone_violation(grf0, mu)
    assert violation_raw[0] < 0 and violation_raw[1] > 0 and violation0[1] < 0 and violation0[2] > 0
    n = clipped.iterations
    assert n[0] == 0 and 0 < n[1] < max_iters and n[2] == max_iters
    # qdd = qdd0 + (1 - lambda)^n (qdd_raw - qdd0): decay toward the zero-torque solution.
    expected = qdd0 + (1 - decay) ** n.unsqueeze(-1).double() * (qdd_raw - qdd0)
    assert torch.allclose(clipped.qdd, expected, atol=1e-9)
    assert _cone_violation(clipped.grf, mu)[:2].max() < 0
    assert _cone_violation(clipped.grf, mu)[2] < violation_raw[2]
    # Eq. 14 as the paper writes it, a loop that recomputes the force after every step
    # (stance_torques evaluates it in closed form): the same step counts and accelerations.
    for i in range(3):
        qdd_i, steps = qdd_raw[i : i + 1].clone(), 0
        one = _select(params, [i])
        while steps < max_iters and _cone_violation(ground_reaction_force(q[i : i + 1], qd[i : i + 1], qdd_i, one),
                                                    mu)[0] >= 0:
            qdd_i, steps = qdd_i - decay * (qdd_i - qdd0[i : i + 1]), steps + 1
        assert steps == int(n[i]) and torch.allclose(qdd_i[0], clipped.qdd[i], atol=1e-9), i
    # n[1] is the first step inside the cone: one step fewer is still outside.
    fewer = stance_torques(q[1:2], qd[1:2], _select(params, [1]), gains, mu=mu, decay=decay, max_iters=int(n[1]) - 1)
    assert _cone_violation(fewer.grf, mu)[0] > 0
    # The ankle stays unactuated and |Q| shrinks.
    assert clipped.torque[:, :2].abs().max() < 1e-9
    assert clipped.torque[1, 2:].norm() < raw.torque[1, 2:].norm()


def test_closed_loop_drives_the_torso_upright_in_mujoco():
    """Hip torques from stance_torques at 50 Hz, ankles free, 300 MuJoCo steps of 2 ms."""
    q0 = torch.tensor([[0.02, -0.03, 0.25, -0.1], [-0.03, 0.02, -0.1, 0.3]], dtype=torch.float64)
    qd0 = torch.tensor([[0.0, 0.0, 0.5, 0.0], [0.0, 0.1, 0.0, -0.5]], dtype=torch.float64)
    params = pendulum_params([1.8, 1.8])
    model = mujoco.MjModel.from_xml_string(_pendulum_mjcf(params, 0, timestep=0.002))
    datas = [mujoco.MjData(model) for _ in range(2)]
    for d, q, qd in zip(datas, q0, qd0):
        d.qpos[:], d.qvel[:] = q.numpy(), qd.numpy()
    gains = StanceGains()
    angles = [torso_angle(q0)]
    for _ in range(30):
        q = torch.tensor(np.array([d.qpos for d in datas]))
        qd = torch.tensor(np.array([d.qvel for d in datas]))
        hip = stance_torques(q, qd, params, gains).torque[:, 2:]
        for d, tau in zip(datas, hip.numpy()):
            d.qfrc_applied[:] = (0.0, 0.0, *tau)
            mujoco.mj_step(model, d, nstep=10)
        angles.append(torso_angle(torch.tensor(np.array([d.qpos for d in datas]))))
    angles = torch.stack(angles)
    print(f"torso angle P (rad) at t = 0, 0.2, 0.4, 0.6 s: {angles[::10].T.tolist()}")
    assert bool((angles[-1] < 0.05 * angles[0]).all())
    assert bool((angles[10] < 0.5 * angles[0]).all())


def test_pendulum_state_round_trip():
    rng = np.random.default_rng(4)
    q = torch.tensor(rng.uniform(-1.4, 1.4, (16, 4)))
    qd = torch.tensor(rng.normal(size=(16, 4)))

    def directions(x):
        k = tilt_vector(torch.stack([x[:, 0], x[:, 1], torch.zeros_like(x[:, 0]), torch.zeros_like(x[:, 0])], -1))
        return k, tilt_vector(x)

    (leg_dir, torso_z), (leg_rate, torso_rate) = torch.func.jvp(directions, (q,), (qd,))
    q_est, qd_est = pendulum_state(leg_dir, leg_rate, torso_z, torso_rate)
    print(f"round trip: |q| err {(q_est - q).abs().max():.1e}, |qd| err {(qd_est - qd).abs().max():.1e}")
    assert torch.allclose(q_est, q, atol=1e-12) and torch.allclose(qd_est, qd, atol=1e-10)


def test_forward_jacobian_matches_autodiff():
    from research.control.pendulum import _forward_directions, forward_jacobian

    q = torch.tensor(np.random.default_rng(12).uniform(-1.4, 1.4, (16, 4)))
    reference = torch.func.vmap(torch.func.jacfwd(_forward_directions))(q)
    assert torch.allclose(forward_jacobian(q), reference, atol=1e-13)


def test_batched_equals_one_at_a_time_and_float32():
    params = pendulum_params([1.4, 1.8, 2.2])
    q, qd = _random_states(np.random.default_rng(5), 3, angle=0.5)
    batched = stance_torques(q, qd, params, StanceGains())
    for i in range(3):
        single = stance_torques(q[i : i + 1], qd[i : i + 1], _select(params, [i]), StanceGains())
        for f in fields(batched):
            one, many = getattr(single, f.name)[0], getattr(batched, f.name)[i]
            assert torch.allclose(one, many, rtol=1e-12, atol=1e-12), f.name
    params32 = pendulum_params([1.4, 1.8, 2.2], dtype=torch.float32)
    out32 = stance_torques(q.float(), qd.float(), params32, StanceGains())
    assert out32.torque.dtype == torch.float32 and out32.grf.dtype == torch.float32
    assert torch.equal(out32.iterations, batched.iterations)
    assert torch.allclose(out32.torque.double(), batched.torque, rtol=1e-3, atol=1e-2)
    q32, qd32 = pendulum_state(tilt_vector(q.float()), torch.zeros(3, 3), tilt_vector(q.float()), torch.zeros(3, 3))
    assert q32.dtype == torch.float32 and qd32.dtype == torch.float32


def test_differentiable():
    params = pendulum_params([1.8])
    q = torch.tensor([[0.05, -0.1, 0.2, 0.15]], dtype=torch.float64, requires_grad=True)
    qd = torch.tensor([[0.3, -0.2, 0.5, 0.1]], dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(lambda a, b: stance_accelerations(a, b, params, StanceGains()), (q, qd))


def _reference_com(q, params):
    """(B, 3) pendulum COM from tilt_vector alone: leg axis R_x(q0) R_y(q1) e_z, upper axis k'."""
    zero = torch.zeros_like(q[:, 0])
    leg_axis = tilt_vector(torch.stack([q[:, 0], q[:, 1], zero, zero], dim=-1))
    m1, m2 = params.leg_mass.unsqueeze(-1), params.upper_mass.unsqueeze(-1)
    leg_com = params.leg_com.unsqueeze(-1) * leg_axis
    upper_com = params.leg_length.unsqueeze(-1) * leg_axis + params.upper_com.unsqueeze(-1) * tilt_vector(q)
    return (m1 * leg_com + m2 * upper_com) / (m1 + m2)


def _com_one(q, p):
    """(3,) _reference_com of one env, q (4,), p its PendulumParams fields."""
    return _reference_com(q.unsqueeze(0), PendulumParams(*(t.unsqueeze(0) for t in p)))[0]


def test_hot_path_matches_the_full_matrix_reference():
    """stance_accelerations, zero_torque_accelerations, ground_reaction_force and stance_torques
    (batched reverse-mode autograd) against Eqs. 2, 8, 10 built from ``dynamics`` (full D, C, G
    by torch.func) and torch.func Jacobians and Hessians of X, Y and the COM."""
    rng = np.random.default_rng(6)
    params = pendulum_params([1.3, 1.6, 1.8, 2.0, 2.3, 1.7, 1.9])
    q, qd = _random_states(rng, 7)
    q[0], qd[0] = 0.02, 0.0  # nearly upright and still: inside the friction cone
    gains = StanceGains.from_poles(1.5, 1.2)
    D, C, G = dynamics(q, qd, params)
    bias = (C @ qd.unsqueeze(-1)).squeeze(-1) + G
    xy = lambda x: tilt_vector(x)[:2]  # noqa: E731
    J, H = torch.func.vmap(torch.func.jacfwd(xy))(q), torch.func.vmap(torch.func.hessian(xy))(q)
    kp = torch.tensor([gains.kp_x, gains.kp_y], dtype=torch.float64)
    kv = torch.tensor([gains.kv_x, gains.kv_y], dtype=torch.float64)
    rhs = torch.cat([-bias[:, :2], -kp * tilt_vector(q)[:, :2] - kv * (J @ qd.unsqueeze(-1)).squeeze(-1)
                     - torch.einsum("bi,bnij,bj->bn", qd, H, qd)], dim=1)
    qdd = torch.linalg.solve(torch.cat([D[:, :2], J], dim=1), rhs)

    def com_bias(x, rate, p):  # d^2/dt^2 com(x + rate t) at t = 0
        return torch.func.jvp(lambda y: torch.func.jvp(lambda z: _com_one(z, p), (y,), (rate,))[1], (x,), (rate,))[1]

    J_com = torch.func.vmap(torch.func.jacfwd(_com_one))(q, astuple(params))
    total_mass = (params.leg_mass + params.upper_mass).unsqueeze(-1)
    gravity = torch.tensor([0.0, 0.0, GRAVITY_M_S2], dtype=torch.float64)
    grf = total_mass * ((J_com @ qdd.unsqueeze(-1)).squeeze(-1) + torch.func.vmap(com_bias)(q, qd, astuple(params))
                        + gravity)

    def close(fast, reference):
        torch.testing.assert_close(fast, reference, rtol=1e-10, atol=1e-10 * reference.abs().max().item())

    close(zero_torque_accelerations(q, qd, params), torch.linalg.solve(D, -bias))
    close(stance_accelerations(q, qd, params, gains), qdd)
    close(ground_reaction_force(q, qd, qdd, params), grf)
    out = stance_torques(q, qd, params, gains)
    assert bool((out.iterations > 0).any()) and bool((out.iterations == 0).any())  # both branches
    close(out.torque, (D @ out.qdd.unsqueeze(-1)).squeeze(-1) + bias)
    close(stance_torques(q, qd, params, gains, clip=False).torque, (D @ qdd.unsqueeze(-1)).squeeze(-1) + bias)


def test_traced_form_equals_the_autograd_hot_path():
    """The form the controller's ``compile=True`` traces (terms by torch.func.grad, the decay
    loop always run) gives what ``stance_torques`` does, both branches of the loop included."""
    from research.control.stance import _stance_torques

    rng = np.random.default_rng(6)
    params = pendulum_params([1.3, 1.6, 1.8, 2.0, 2.3, 1.7, 1.9])
    q, qd = _random_states(rng, 7)
    q[0], qd[0] = 0.02, 0.0  # inside the friction cone
    gains = StanceGains.from_poles(1.5, 1.2)
    for clip in (True, False):
        reference = stance_torques(q, qd, params, gains, clip=clip)
        traced = _stance_torques(q, qd, params, gains, 0.8, clip, 0.5, 20, traced=True)
        for f in fields(StanceOutput):
            torch.testing.assert_close(getattr(traced, f.name), getattr(reference, f.name), rtol=1e-12, atol=1e-9)
    inside = stance_torques(q[:1], qd[:1], _select(params, [0]), gains)
    assert int(inside.iterations[0]) == 0
    traced = _stance_torques(q[:1], qd[:1], _select(params, [0]), gains, 0.8, True, 0.5, 20, traced=True)
    assert torch.equal(traced.qdd, inside.qdd)  # n = 0 keeps qdd exactly


def test_stance_torques_needs_no_grad_and_returns_no_graph():
    params = pendulum_params([1.8] * 4)
    q, qd = _random_states(np.random.default_rng(7), 4)
    gains = StanceGains()
    reference = stance_torques(q, qd, params, gains)
    with torch.no_grad():
        quiet = stance_torques(q, qd, params, gains)
        qdd = stance_accelerations(q, qd, params, gains)
    tracked = stance_torques(q.clone().requires_grad_(), qd.clone().requires_grad_(), params, gains)
    for f in fields(StanceOutput):
        for out in (quiet, tracked):
            value = getattr(out, f.name)
            assert not value.requires_grad and value.grad_fn is None, f.name
            assert torch.equal(value, getattr(reference, f.name)), f.name
    assert not qdd.requires_grad and torch.equal(qdd, stance_accelerations(q, qd, params, gains))
    threads = torch.get_num_threads()
    stance_torques(q, qd, params, gains)
    assert torch.get_num_threads() == threads  # the single-threaded hot path restores the setting
    # Per-call time of the 50 Hz tick at B = 64 (printed, not asserted).
    params, (q, qd) = pendulum_params([1.8] * 64), _random_states(np.random.default_rng(8), 64)
    stance_torques(q, qd, params, gains)
    start = time.perf_counter()
    for _ in range(20):
        stance_torques(q, qd, params, gains)
    print(f"stance_torques, B = 64: {(time.perf_counter() - start) / 20 * 1e3:.2f} ms per call")


def test_single_threaded_only_below_the_threaded_batch():
    """Small batches run on one intra-op thread; large ones keep the caller's threads."""
    seen = []

    @single_threaded
    def probe(x):
        seen.append(torch.get_num_threads())
        return x

    before = torch.get_num_threads()
    torch.set_num_threads(2)
    try:
        probe(torch.zeros(THREADED_MIN_BATCH - 1, 4))
        probe(torch.zeros(THREADED_MIN_BATCH, 4))
        assert seen == [1, 2]
        assert torch.get_num_threads() == 2
    finally:
        torch.set_num_threads(before)


def test_the_cone_on_a_measured_force_adds_the_models_change_to_the_measurement():
    """``measured_grf``: NaN gives the model's loop exactly; a measured force outside the cone
    (a push the model does not see) engages the loop where the model's force is inside, and
    it stops at the first step whose measured force, shifted by the model's change, is inside."""
    mu, decay = 0.8, 0.5
    q = torch.tensor([[0.02, -0.03, 0.05, 0.04], [0.0, 0.05, 0.0, 0.6]], dtype=torch.float64)
    qd = torch.tensor([[0.1, 0.0, -0.1, 0.1], [0.0, 0.0, 0.0, 3.0]], dtype=torch.float64)
    params, gains = pendulum_params([1.8] * 2), StanceGains()
    model = stance_torques(q, qd, params, gains, mu=mu, decay=decay)
    unmeasured = stance_torques(q, qd, params, gains, mu=mu, decay=decay,
                                measured_grf=torch.full((2, 3), float("nan"), dtype=torch.float64))
    for f in fields(StanceOutput):
        assert torch.equal(getattr(unmeasured, f.name), getattr(model, f.name)), f.name
    assert int(model.iterations[0]) == 0 and not bool(model.left_cone[0])  # the model's force: inside
    # A shove the pendulum does not model, along the decay's own path: the measured force is the
    # zero-torque force plus k times the model's departure from it, outside the cone for this k.
    grf0 = ground_reaction_force(q, qd, zero_torque_accelerations(q, qd, params), params)
    k = next(k for k in np.arange(1.0, 50.0, 0.25) if _cone_violation(grf0 + k * (model.grf - grf0), mu)[0] > 0)
    pushed = stance_torques(q, qd, params, gains, mu=mu, clip=False).grf  # env 1 measured as Eq. 10 models it
    pushed[0] = grf0[0] + k * (model.grf[0] - grf0[0])
    out = stance_torques(q, qd, params, gains, mu=mu, decay=decay, measured_grf=pushed)
    n = int(out.iterations[0])
    assert bool(out.left_cone[0]) and 0 < n < MAX_DECAY_ITERS
    tested = lambda grf: _cone_violation(pushed[:1] + grf[:1] - model.grf[:1], mu)[0]  # noqa: E731
    assert tested(out.grf) < 0  # inside after n steps
    fewer = stance_torques(q, qd, params, gains, mu=mu, decay=decay, max_iters=n - 1, measured_grf=pushed)
    assert tested(fewer.grf) > 0  # and not after n - 1
    assert torch.allclose(out.torque[1], model.torque[1], atol=1e-9)  # measured as modelled: the model's loop
    assert int(out.iterations[1]) == int(model.iterations[1]) > 0


def test_closed_loop_holds_the_torso_at_a_leaned_reference_in_mujoco():
    """Eq. 9 with ``tilt_ref``: the torso axis's X, Y settle at the reference (a forward and a
    sideways lean), ankles free, the same 50 Hz loop as the upright test."""
    ref = torch.tensor([[0.10, 0.0], [0.03, -0.05]], dtype=torch.float64)
    q0 = torch.tensor([[0.02, -0.03, 0.0, 0.0], [-0.03, 0.02, 0.1, 0.1]], dtype=torch.float64)
    params = pendulum_params([1.8, 1.8])
    model = mujoco.MjModel.from_xml_string(_pendulum_mjcf(params, 0, timestep=0.002))
    datas = [mujoco.MjData(model) for _ in range(2)]
    for d, q in zip(datas, q0):
        d.qpos[:] = q.numpy()
    for _ in range(30):
        q = torch.tensor(np.array([d.qpos for d in datas]))
        qd = torch.tensor(np.array([d.qvel for d in datas]))
        hip = stance_torques(q, qd, params, StanceGains(), tilt_ref=ref).torque[:, 2:]
        for d, tau in zip(datas, hip.numpy()):
            d.qfrc_applied[:] = (0.0, 0.0, *tau)
            mujoco.mj_step(model, d, nstep=10)
    xy = tilt_vector(torch.tensor(np.array([d.qpos for d in datas])))[:, :2]
    print(f"torso X, Y after 0.6 s: {xy.tolist()} (reference {ref.tolist()})")
    assert torch.allclose(xy, ref, atol=0.005)
    upright = stance_torques(q, qd, params, StanceGains()).torque
    assert not torch.allclose(upright, stance_torques(q, qd, params, StanceGains(), tilt_ref=ref).torque)
