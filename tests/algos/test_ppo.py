"""PPO pieces: GAE against a hand computation, the two learning rates, unstable transitions masked out."""

import pytest
import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictModule
from torch import nn
from torchrl.objectives.value import GAE

from research.algos import ppo
from research.algos.networks import ObsNorm, make_actor, make_critic

GAMMA, LMBDA = 0.9, 0.8


def _batch(values, next_values, rewards, terminated, truncated):
    f = lambda v: torch.tensor(v, dtype=torch.float32).reshape(1, -1, 1)  # noqa: E731
    b = lambda v: torch.tensor(v, dtype=torch.bool).reshape(1, -1, 1)  # noqa: E731
    done = [a or c for a, c in zip(terminated, truncated)]
    return TensorDict({
        "obs_norm": f(values),
        "next": {"obs_norm": f(next_values), "reward": f(rewards), "terminated": b(terminated),
                 "truncated": b(truncated), "done": b(done)},
    }, batch_size=[1, len(values)])


def test_gae_matches_a_hand_computation_with_truncation_and_termination():
    # The critic reads V(s) off the observation, so every value is known by hand.
    critic = TensorDictModule(nn.Identity(), in_keys=["obs_norm"], out_keys=["state_value"])
    _, gae = ppo.make_loss(make_actor(1, 1, (4,)), critic, ppo.preset("paper", gamma=GAMMA, lmbda=LMBDA))
    v = [1.0, 2.0, 3.0, 4.0, 5.0]
    v_next = [2.0, 7.0, 4.0, 5.0, 9.0]  # after step 1 the env was truncated: its true next state is 7.0
    r = [0.5, 1.0, -1.0, 2.0, 0.3]
    terminated = [False, False, False, True, False]
    truncated = [False, True, False, False, False]
    out = gae(_batch(v, v_next, r, terminated, truncated))
    # Hand: delta_t = r_t + g V(next_t) (1 - term_t) - V_t; A_t = delta_t + g l (1 - done_t) A_{t+1}
    delta = [r[t] + GAMMA * v_next[t] * (not terminated[t]) - v[t] for t in range(5)]
    adv = [0.0] * 5
    running = 0.0
    for t in reversed(range(5)):
        done = terminated[t] or truncated[t]
        running = delta[t] + GAMMA * LMBDA * (0.0 if done else running)
        adv[t] = running
    assert out["advantage"].reshape(-1).tolist() == pytest.approx(adv, abs=1e-5)
    assert out["value_target"].reshape(-1).tolist() == pytest.approx([a + b for a, b in zip(adv, v)], abs=1e-5)
    # the truncation bootstraps (its V(next) enters), the termination does not (its V(next) does not)
    moved = lambda t: gae(_batch(v, [x + 10.0 * (i == t) for i, x in enumerate(v_next)], r, terminated,  # noqa: E731
                                 truncated))["advantage"].reshape(-1)
    assert float(moved(1)[1] - out["advantage"].reshape(-1)[1]) == pytest.approx(GAMMA * 10.0, abs=1e-4)
    assert torch.equal(moved(3), out["advantage"].reshape(-1))


def test_two_learning_rates_land_on_their_networks():
    cfg = ppo.preset("paper")
    actor, critic = make_actor(8, 2, (16,)), make_critic(8, (16,))
    opt = ppo.make_optimizer(actor, critic, cfg)
    rates = {id(p): g["lr"] for g in opt.param_groups for p in g["params"]}
    assert {rates[id(p)] for p in actor.parameters()} == {1e-5}
    assert {rates[id(p)] for p in critic.parameters()} == {1e-4}
    assert len(rates) == len(list(actor.parameters())) + len(list(critic.parameters()))


def test_one_update_step_moves_each_network_at_its_own_rate():
    # Adam's first step moves every parameter with a gradient by about its group's rate: 1e-5
    # for the actor, 1e-4 for the critic (Table 2). One optimiser over both, or the rates
    # swapped, moves both alike.
    cfg = ppo.preset("paper", minibatch_size=16, minibatches_per_iteration=1)
    actor, critic = make_actor(8, 2, (16,)), make_critic(8, (16,))
    with torch.no_grad():
        [m for m in actor.modules() if isinstance(m, nn.Linear)][-1].weight.normal_(0.0, 0.5)
    loss, _ = ppo.make_loss(actor, critic, cfg)
    td = TensorDict({"obs_norm": torch.randn(16, 8)}, [16])
    with torch.no_grad():
        actor(td)
    td["action"] = td["action"] + 0.05 * torch.randn_like(td["action"])  # so the surrogate has a gradient
    td["advantage"], td["value_target"] = torch.randn(16, 1), torch.randn(16, 1)
    before = {name: [p.detach().clone() for p in m.parameters()] for name, m in (("actor", actor), ("critic", critic))}
    ppo.update(loss, ppo.make_optimizer(actor, critic, cfg), td, cfg)
    step = {name: max(float((p - b).abs().max()) for p, b in zip(m.parameters(), before[name]))
            for name, m in (("actor", actor), ("critic", critic))}
    assert step["actor"] == pytest.approx(1e-5, rel=0.05) and step["critic"] == pytest.approx(1e-4, rel=0.05)


def test_unstable_transitions_are_left_out():
    batch = TensorDict({"x": torch.arange(6.0).reshape(2, 3),
                        "next": {"unstable": torch.tensor([[False, True, False], [False, False, True]])[..., None]}},
                       batch_size=[2, 3])
    assert ppo.trainable(batch)["x"].tolist() == [0.0, 2.0, 3.0, 4.0]


def test_the_step_before_an_unstable_one_is_cut_from_the_restart():
    # env 0: t=2 blew up (its next state is the restart); env 1: nothing. V(x) = x.
    unstable = torch.tensor([[False, False, True, False], [False] * 4])[..., None]
    no = torch.zeros(2, 4, 1, dtype=torch.bool)
    batch = TensorDict({"obs_norm": torch.ones(2, 4, 1),
                        "next": {"obs_norm": torch.tensor([[[2.0], [3.0], [100.0], [5.0]]]).expand(2, 4, 1).clone(),
                                 "reward": torch.ones(2, 4, 1), "done": unstable.clone(), "terminated": no.clone(),
                                 "truncated": unstable.clone(), "unstable": unstable}}, [2, 4])
    critic = TensorDictModule(lambda x: x, in_keys=["obs_norm"], out_keys=["state_value"])
    gae = GAE(gamma=0.9, lmbda=0.8, value_network=critic, average_gae=False)
    out = ppo.advantages(gae, batch)
    assert out["next", "done"][:, :, 0].tolist() == [[False, True, True, False], [False] * 4]
    assert out["next", "truncated"][0, 1, 0] and not out["next", "terminated"][0, 1, 0]
    # t=1 bootstraps its own next state (3.0), not the restart's value (100) through A_2
    assert float(out["advantage"][0, 1, 0]) == pytest.approx(1.0 + 0.9 * 3.0 - 1.0)
    assert float(out["advantage"][1, 1, 0]) != pytest.approx(float(out["advantage"][0, 1, 0]))


def test_the_ratio_before_the_first_step_is_one_for_the_inputs_sampled_with():
    actor = make_actor(8, 3, (16,))
    with torch.no_grad():
        [m for m in actor.modules() if isinstance(m, torch.nn.Linear)][-1].weight.normal_(0.0, 1.0)
        td = actor(TensorDict({"obs_norm": torch.randn(64, 8)}, [64]))
    assert ppo.ratio_deviation(actor, td) < 1e-6
    moved = td.clone()
    moved["obs_norm"] = td["obs_norm"] * 1.1  # what re-normalising with later statistics does
    assert ppo.ratio_deviation(actor, moved) > 1e-2


def test_actor_starts_at_a_zero_mean_with_the_stated_std():
    actor = make_actor(8, 3, init_std=0.1)
    td = actor(TensorDict({"obs_norm": torch.randn(5, 8) * 10}, [5]))
    assert torch.equal(td["loc"], torch.zeros(5, 3))
    assert torch.allclose(td["scale"], torch.full((5, 3), 0.1))
    # collection explores: actions are samples around the mean, not the mean
    samples = actor(TensorDict({"obs_norm": torch.zeros(4000, 8)}, [4000]))["action"]
    assert samples.std(0).tolist() == pytest.approx([0.1] * 3, rel=0.1)


def test_obs_norm_matches_batch_statistics():
    norm = ObsNorm(3)
    x = torch.randn(1000, 3) * torch.tensor([1.0, 5.0, 0.1]) + torch.tensor([2.0, -1.0, 0.0])
    for chunk in x.split(137):
        norm.update(chunk)
    assert torch.allclose(norm.mean.float(), x.mean(0), atol=1e-5)
    assert torch.allclose(norm.var.float(), x.var(0, unbiased=False), rtol=1e-4)
    z = norm(x)
    assert torch.allclose(z.mean(0), torch.zeros(3), atol=1e-4)


def test_the_bf16_update_computes_the_losses_in_float32_and_moves_like_the_float32_one():
    """``bf16_update``: the networks' products in bfloat16 under autocast, their outputs, the
    losses, the weights and Adam in float32; one update lands near the float32 one."""
    torch.manual_seed(0)
    obs = torch.randn(64, 8)

    def one_update(bf16):
        torch.manual_seed(1)
        actor, critic = make_actor(8, 2, (32, 32)), make_critic(8, (32, 32))
        cfg = ppo.preset("paper", minibatch_size=64, minibatches_per_iteration=1, bf16_update=bf16,
                         actor_lr=1e-3, critic_lr=1e-3)
        loss, _ = ppo.make_loss(actor, critic, cfg)
        td = TensorDict({"obs_norm": obs}, [64])
        with torch.no_grad():
            actor(td)
        td["advantage"] = torch.linspace(-1, 1, 64)[:, None]
        td["value_target"] = torch.linspace(0, 2, 64)[:, None]
        with torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16):
            out = critic(actor(td.clone()))
        assert out["loc"].dtype == torch.float32 and out["state_value"].dtype == torch.float32
        weights = lambda: torch.cat([p.detach().reshape(-1).clone()  # noqa: E731
                                     for p in [*actor.parameters(), *critic.parameters()]])
        before = weights()
        logs = ppo.update(loss, ppo.make_optimizer(actor, critic, cfg), td, cfg, torch.Generator().manual_seed(0))
        assert all(p.dtype == torch.float32 for p in [*actor.parameters(), *critic.parameters()])
        return logs, weights() - before

    (logs32, step32), (logs16, step16) = one_update(False), one_update(True)
    assert logs16["loss_critic"] == pytest.approx(logs32["loss_critic"], rel=0.02)
    assert abs(logs16["loss_objective"] - logs32["loss_objective"]) < 0.02
    # Adam's first step is lr x sign(gradient) per weight: the two agree where the gradient is not ~0
    moved = step32.abs() > 0.5e-3
    assert moved.float().mean() > 0.5
    assert (torch.sign(step16[moved]) == torch.sign(step32[moved])).float().mean() > 0.95


def test_the_update_gathers_only_the_loss_inputs_and_moves_as_on_the_whole_batch(monkeypatch):
    """``update`` selects ``loss_inputs`` (networks' inputs, action, its log-probability,
    advantage, value target) before its gathers; with the rest of the batch carried through
    every gather instead, the same minibatches give the same step, to the bit."""
    cfg = ppo.preset("paper", minibatch_size=16, minibatches_per_iteration=5, actor_lr=1e-3, critic_lr=1e-3)
    torch.manual_seed(0)
    td = TensorDict({"obs_norm": torch.randn(40, 8), "observation": torch.randn(40, 8),
                     "next": {"obs_norm": torch.randn(40, 8), "reward": torch.randn(40, 1)}}, [40])
    with torch.no_grad():
        make_actor(8, 2, (16,))(td)
    td["action"] = td["action"] + 0.05 * torch.randn_like(td["action"])
    td["advantage"], td["value_target"] = torch.randn(40, 1), torch.randn(40, 1)

    def step(keys):
        torch.manual_seed(1)
        actor, critic = make_actor(8, 2, (16,)), make_critic(8, (16,))
        loss, _ = ppo.make_loss(actor, critic, cfg)
        if keys is not None:
            monkeypatch.setattr(ppo, "loss_inputs", lambda _: keys)
        logs = ppo.update(loss, ppo.make_optimizer(actor, critic, cfg), td, cfg, torch.Generator().manual_seed(2))
        monkeypatch.undo()
        return logs, [p.detach() for p in loss.parameters()]

    loss, _ = ppo.make_loss(make_actor(8, 2, (16,)), make_critic(8, (16,)), cfg)
    assert ppo.loss_inputs(loss) == ["obs_norm", "action", "action_log_prob", "advantage", "value_target"]
    (logs, params), (logs_all, params_all) = step(None), step(list(td.keys(include_nested=True, leaves_only=True)))
    assert logs == logs_all and logs["kl_approx"] > 0
    assert all(torch.equal(a, b) for a, b in zip(params, params_all))


def test_the_bf16_update_warns_on_a_cpu_without_bfloat16_hardware(monkeypatch, capsys):
    actor, critic = make_actor(8, 2, (16,)), make_critic(8, (16,))
    monkeypatch.setattr(ppo, "bf16_matmul_supported", lambda: False)
    ppo.make_loss(actor, critic, ppo.preset("paper", bf16_update=True))
    assert "without bfloat16 matrix instructions" in capsys.readouterr().err
    ppo.make_loss(actor, critic, ppo.preset("paper"))
    monkeypatch.setattr(ppo, "bf16_matmul_supported", lambda: True)
    ppo.make_loss(actor, critic, ppo.preset("paper", bf16_update=True))
    assert capsys.readouterr().err == ""
