"""Orbital-energy foot placement (Eqs. 15-17): hand-computed values, clip, signs, LIPM property."""

import math

import pytest
import torch

from research.control.foot_placement import (
    desired_energies,
    foot_placement,
    orbital_energy,
    placement_deficit,
    placement_from_energy,
)

G = 9.81
F64 = torch.float64


def _t(*values, dtype=F64):
    return torch.tensor(values, dtype=dtype)


def _place(vel, energy, z=1.0, P=0.0, d=0.0, left=True, **kw):
    """One env's Eq. 17 target [forward, lateral] (m) for velocities and energies given as pairs."""
    out = foot_placement(
        _t(*vel)[None], _t(z), _t(P), _t(*energy)[None], _t(d), torch.tensor([left]), **kw
    )
    return out[0]


def test_orbital_energy_by_hand():
    # Eq. 15: 1.0^2 / 2 - 9.81 / (2 * 1.0) * 0.3^2 = 0.5 - 4.905 * 0.09 = 0.5 - 0.44145 = 0.05855
    E = orbital_energy(_t(0.3), _t(1.0), _t(1.0), G)
    assert E.item() == pytest.approx(0.05855, abs=1e-14)


def test_eq17_forward_and_lateral_by_hand():
    # forward: clip(1.0) * sqrt((1.0^2 / 2 - 0.2) * 2 * 1.0 / 9.81) * (1 + 0.1 * 0.1)
    #        = 1.0 * sqrt(0.6 / 9.81) * 1.01 = 0.247309...* 1.01 = 0.2497827802
    # lateral (left): +0.1 + clip(0.2) * sqrt((0.2^2 / 2 + 0.05) * 2 / 9.81) * 1.01
    #        = 0.1 + 0.2 * sqrt(0.14 / 9.81) * 1.01 = 0.1 + 0.2 * 0.119461... * 1.01 = 0.1241313092
    left = _place((1.0, 0.2), (0.2, -0.05), z=1.0, P=0.1, d=0.1, left=True)
    right = _place((1.0, 0.2), (0.2, -0.05), z=1.0, P=-0.1, d=0.1, left=False)
    torch.testing.assert_close(left, _t(0.2497827802, 0.1241313092), rtol=0, atol=1e-10)
    # right swing foot: -0.1 + 0.0241313092 (the |P| makes P = -0.1 act as 0.1)
    torch.testing.assert_close(right, _t(0.2497827802, -0.0758686908), rtol=0, atol=1e-10)


def test_clip_saturates_the_velocity_factor():
    energy, z = (0.3, -0.05), 0.95
    for v in (1.0, 1.7, 3.0, -1.2, -2.5):
        magnitude = placement_from_energy(_t(v), _t(energy[0]), _t(z), G)
        forward = _place((v, 0.0), energy, z=z)[0]
        assert forward.item() == pytest.approx(math.copysign(magnitude.item(), v), rel=1e-14)
    # below the limit the factor is v itself
    v = 0.5
    magnitude = placement_from_energy(_t(v), _t(-0.1), _t(z), G).item()
    assert _place((v, 0.0), (-0.1, -0.05), z=z)[0].item() == pytest.approx(0.5 * magnitude, rel=1e-14)
    # a smaller clip limit saturates earlier
    clipped = _place((0.5, 0.0), (-0.1, -0.05), z=z, clip_limit=0.25)[0].item()
    assert clipped == pytest.approx(0.25 * magnitude, rel=1e-14)


def test_lateral_sign_follows_the_swing_side():
    d = 0.12
    still_left = _place((0.0, 0.0), (0.1, -0.05), d=d, left=True)
    still_right = _place((0.0, 0.0), (0.1, -0.05), d=d, left=False)
    assert still_left[1].item() == pytest.approx(d) and still_right[1].item() == pytest.approx(-d)
    # moving left (+lateral) pushes both feet further left by the same amount
    moving_left = _place((0.0, 0.3), (0.1, -0.05), d=d, left=True)[1] - d
    moving_right = _place((0.0, 0.3), (0.1, -0.05), d=d, left=False)[1] + d
    assert moving_left.item() > 0.0
    assert moving_left.item() == pytest.approx(moving_right.item(), rel=1e-14)


def test_negative_radicand_gives_zero_with_a_finite_gradient():
    vel = _t(0.2, -0.3, 0.5).requires_grad_()
    out = placement_from_energy(vel, _t(0.5, 0.5, 0.1), _t(1.0), G)  # 0.02, 0.045 < 0.5; 0.125 > 0.1
    assert out[:2].tolist() == [0.0, 0.0] and out[2].item() > 0.0
    out.sum().backward()
    assert torch.isfinite(vel.grad).all() and vel.grad[:2].tolist() == [0.0, 0.0]


def test_float32_agrees_with_float64_and_gradcheck():
    gen = torch.Generator().manual_seed(0)
    B = 5
    args64 = (
        0.8 * torch.rand(B, 2, generator=gen, dtype=F64) - 0.4 + _t(0.5, 0.0),  # |v| < 1: smooth
        0.9 + 0.2 * torch.rand(B, generator=gen, dtype=F64),
        0.3 * torch.rand(B, generator=gen, dtype=F64) + 0.05,
        torch.stack([torch.full((B,), 0.01, dtype=F64), torch.full((B,), -0.05, dtype=F64)], -1),
        torch.full((B,), 0.1, dtype=F64),
        torch.arange(B) % 2 == 0,
    )
    out64 = foot_placement(*args64)
    out32 = foot_placement(*(a.float() if a.is_floating_point() else a for a in args64))
    assert out32.dtype == torch.float32
    torch.testing.assert_close(out32.double(), out64, rtol=1e-5, atol=1e-6)
    float_args = [a.clone().requires_grad_() for a in args64[:5]]
    assert torch.autograd.gradcheck(lambda *a: foot_placement(*a, args64[5]), float_args)


def test_desired_energies_design():
    v_cmd = _t(0.5, 1.0, 1.5)
    E = desired_energies(v_cmd, 0.8, -0.04)
    # (0.8 * v)^2 / 2: 0.08, 0.32, 0.72
    torch.testing.assert_close(E, _t(0.08, 0.32, 0.72, -0.04, -0.04, -0.04).reshape(2, 3).T)


def _rk4_lipm(pos, vel, z, duration_s, dt):
    """Integrate the LIPM xdd = g / z x (elementwise) with RK4; returns (steps + 1, ...) pos, vel."""
    w2 = G / z
    traj_p, traj_v = [pos], [vel]
    for _ in range(round(duration_s / dt)):
        k1p, k1v = vel, w2 * pos
        k2p, k2v = vel + 0.5 * dt * k1v, w2 * (pos + 0.5 * dt * k1p)
        k3p, k3v = vel + 0.5 * dt * k2v, w2 * (pos + 0.5 * dt * k2p)
        k4p, k4v = vel + dt * k3v, w2 * (pos + dt * k3p)
        pos = pos + dt / 6 * (k1p + 2 * k2p + 2 * k3p + k4p)
        vel = vel + dt / 6 * (k1v + 2 * k2v + 2 * k3v + k4v)
        traj_p.append(pos)
        traj_v.append(vel)
    return torch.stack(traj_p), torch.stack(traj_v)


def test_a_lipm_started_from_the_placement_has_the_desired_energy():
    """|v| >= 1 (clip factor ±1), P = 0, d = 0: Eq. 17 is Eq. 16, so the pendulum over the new
    foot has the desired orbital energy; forward it passes the foot at the mid-stance speed,
    laterally it turns back at sqrt(-2 E_l z / g) from the foot."""
    com_vel = _t(1.0, 1.1, 1.3, 1.6, 1.0, -1.2, 1.4, -1.0).reshape(4, 2)  # v^2 / 2 > E_f
    z = _t(0.9, 1.0, 1.05, 1.2)
    ratio, E_lat = 0.8, -0.06
    v_cmd = _t(1.0, 1.2, 1.1, 1.5)
    E = desired_energies(v_cmd, ratio, E_lat)
    foot = foot_placement(com_vel, z, torch.zeros(4, dtype=F64), E, torch.zeros(4, dtype=F64), torch.ones(4, dtype=bool))
    pos, vel = _rk4_lipm(-foot, com_vel, z[:, None], duration_s=1.0, dt=2e-4)  # COM relative to the foot
    energy_after = orbital_energy(pos[-1], vel[-1], z[:, None], G)
    print("max |E_after - E_des|:", (energy_after - E).abs().max().item())
    torch.testing.assert_close(energy_after, E, rtol=0, atol=1e-10)
    # forward: the COM crosses the foot (sign change) at its slowest, ratio * v_cmd
    assert (pos[0, :, 0] * pos[-1, :, 0] < 0).all()
    torch.testing.assert_close(vel[:, :, 0].abs().min(0).values, ratio * v_cmd, rtol=0, atol=1e-6)
    # lateral: it never crosses the foot and comes closest at the turning point
    assert (pos[:, :, 1] * pos[0, :, 1] > 0).all()
    turn = torch.sqrt(-2 * E_lat * z / G)
    torch.testing.assert_close(pos[:, :, 1].abs().min(0).values, turn, rtol=0, atol=1e-6)


def test_the_deficit_mirrors_eq16_where_the_pendulum_is_too_slow():
    """placement_deficit(v, E) = sqrt((E - v^2/2) 2z/g) where v^2/2 < E (Eq. 16 with the radicand's
    sign turned), 0 where Eq. 16 itself has a solution."""
    z, g = 1.0, 9.81
    vel, energy = torch.tensor([0.5, 1.0, 1.5]), torch.tensor(0.5)
    got = placement_deficit(vel, energy, z, g)
    assert float(got[0]) == pytest.approx(math.sqrt((0.5 - 0.125) * 2 * z / g))
    assert float(got[1]) == 0.0 and float(got[2]) == 0.0
    assert float(placement_from_energy(vel, energy, z, g)[0]) == 0.0
