"""The left-right mirror of the policy's input and action (``--symmetric``), checked against
the physics: the observation of a mirrored MuJoCo state is the mirrored observation."""

import numpy as np
import torch

from research.algos.residual import (FRAME_SIZE, MIRROR_INDEX, MIRROR_SIGN, POLICY_INPUT_SIZE, STANCE_INPUT,
                                     ResidualLayer, frame, mirror_action, mirror_input)
from research.envs.exo_env import EnvConfig, ExoBipedEnv


def mirrored_state(qpos: np.ndarray, qvel: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The MuJoCo state reflected through the model's x-z plane (y -> -y), legs swapped."""
    qp, qv = qpos.copy(), qvel.copy()
    qp[1] = -qpos[1]
    w, x, y, z = qpos[3:7]
    qp[3:7] = (w, -x, y, -z)  # R -> M R M
    qp[7:13], qp[13:19] = qpos[13:19], qpos[7:13]
    qv[1] = -qvel[1]
    qv[3], qv[5] = -qvel[3], -qvel[5]  # angular velocity: an axial vector
    qv[6:12], qv[12:18] = qvel[12:18], qvel[6:12]
    return qp, qv


def test_the_mirrored_state_observes_the_mirrored_frame():
    env = ExoBipedEnv(EnvConfig(num_envs=2, init_forward_speed_mps=(0.2, 0.2)), seed=3)
    layer = ResidualLayer(env.heights)
    obs = env.reset()
    state = layer.initial_state(obs)
    for _ in range(40):  # into walking: a stepping, yawing, rolling, asymmetric state
        _, state = layer.observe(obs, state)
        act, state, _ = layer.act(obs, state, None)
        obs = env.step(obs.update(act))["next"]
    ph = env.physics
    qp, qv = mirrored_state(ph.qpos[0], ph.qvel[0])
    # both set alike, so that both envs' sensors come from the same forward pass
    ph.set_state(np.array([0, 1]), np.stack([ph.qpos[0].copy(), qp]), np.stack([ph.qvel[0].copy(), qv]))
    assert abs(ph.qpos[0, 1]) > 1e-3 and np.abs(ph.qvel[0, 3:6]).min() > 1e-3  # a state the mirror moves
    obs = env._observe(np.zeros(2, bool), env._reward_terms(ph.qpos[:, 0].copy()))
    f = frame(obs)
    expected = f[0, MIRROR_INDEX[:FRAME_SIZE]] * MIRROR_SIGN[:FRAME_SIZE]
    assert not torch.allclose(f[0], expected, atol=1e-3)
    assert torch.allclose(f[1], expected, atol=1e-5), (f[1] - expected).abs().argmax()


def test_mirrors_are_involutions_and_flip_the_stance_leg():
    x = torch.randn(7, POLICY_INPUT_SIZE)
    x[:, STANCE_INPUT] = torch.randint(0, 2, (7,)).float()
    m = mirror_input(x)
    assert torch.equal(m[:, STANCE_INPUT], 1 - x[:, STANCE_INPUT]) and torch.equal(mirror_input(m), x)
    a = torch.randn(7, 8)
    assert torch.equal(mirror_action(mirror_action(a)), a)
    assert torch.equal(mirror_action(a)[:, 1], -a[:, 1]) and torch.equal(mirror_action(a)[:, 2:], a[:, 2:])


def test_the_symmetric_layer_mirrors_only_while_the_right_leg_stands():
    env = ExoBipedEnv(EnvConfig(num_envs=4, init_forward_speed_mps=(0.2, 0.2)), seed=1)
    plain, sym = ResidualLayer(env.heights), ResidualLayer(env.heights, symmetric=True)
    obs = env.reset()
    st_p, st_s = plain.initial_state(obs), sym.initial_state(obs)
    seen = set()
    for _ in range(40):
        x_p, st_p = plain.observe(obs, st_p)
        x_s, st_s = sym.observe(obs, st_s)
        right = x_p[:, STANCE_INPUT] > 0.5
        seen.update(right.tolist())
        assert torch.equal(x_s[~right], x_p[~right]) and torch.equal(x_s[right], mirror_input(x_p)[right])
        action = torch.full((4, 6), 0.5)
        cmd_p, st_p, _ = plain.act(obs, st_p, torch.where(right[:, None], mirror_action(action), action))
        cmd_s, st_s, _ = sym.act(obs, st_s, action)
        for k in cmd_p.keys():
            assert torch.equal(cmd_p[k], cmd_s[k]), k
        obs = env.step(obs.update(cmd_s))["next"]
    assert seen == {True, False}  # both legs stood


def test_the_core_walks_mirrored_from_a_mirrored_start():
    """Two envs started as mirror images (state, target, first stance leg): for 2 s of walking
    the second's policy input is the first's mirrored (core outputs included), so the closed
    loop is mirror-equivariant and a symmetric policy sees one gait for both legs."""
    from dataclasses import replace

    from research.control import gait

    env = ExoBipedEnv(EnvConfig(num_envs=2, init_forward_speed_mps=(0.2, 0.2)), seed=3)
    layer = ResidualLayer(env.heights)
    env.reset()
    ph = env.physics
    qp, qv = mirrored_state(ph.qpos[0], ph.qvel[0])
    ph.set_state(np.array([0, 1]), np.stack([ph.qpos[0].copy(), qp]), np.stack([ph.qvel[0].copy(), qv]))
    env.target_xy[1], env.target_speed[1] = env.target_xy[0] * np.array([1.0, -1.0]), env.target_speed[0]
    obs = env._observe(np.zeros(2, bool), env._reward_terms(ph.qpos[:, 0].copy()))
    state = layer.initial_state(obs)
    state = replace(state, core=replace(state.core, gait=gait.GaitState.initial(2, stance=torch.tensor([1, 0]))))
    worst, apart = 0.0, 0.0
    for t in range(100):
        x, state = layer.observe(obs, state)
        if t > 0:  # a fresh env's core outputs are zeros, stance bit included
            worst = max(worst, float((x[1] - mirror_input(x[:1])[0]).abs().max()))
        apart = max(apart, float((x[1] - x[0]).abs().max()))
        act, state, _ = layer.act(obs, state, None)
        obs = env.step(obs.update(act))["next"]
    assert int(state.gait.steps.min()) >= 4 and apart > 1.0
    assert worst < 1e-3, worst
