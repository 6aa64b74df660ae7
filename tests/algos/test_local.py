"""The local method: the semi-MDP discounting against a hand computation, a step decision
held from lift-off to touchdown, zero residuals as the core bitwise, the frozen net
unchanged in the other's phase, and a tiny end-to-end run."""

import json
from dataclasses import replace

import pytest
import torch
from tensordict.nn import TensorDictModule
from torchrl.objectives.value import GAE

from research.algos.local import LocalBounds, LocalLayer
from research.algos.local_train import LocalTrainer, decisions_to_batch, phase_of
from research.algos.train import read_progress, resolve
from research.control.core import CoreController, load_params
from research.envs.exo_env import EnvConfig, ExoBipedEnv

CFG = EnvConfig(num_envs=3, init_forward_speed_mps=(0.2, 0.2))
GAMMA, LMBDA = 0.9, 0.8


def _slot(emit, x, reward, ticks, next_x, terminated=False):
    b = lambda v: torch.tensor([v])  # noqa: E731
    return {"emit": b(emit), "x": torch.tensor([[x]]), "action": torch.zeros(1, 3), "logp": torch.zeros(1),
            "reward": b(float(reward)), "ticks": b(ticks), "next_x": torch.tensor([[next_x]]),
            "terminated": b(terminated), "truncated": b(False)}


def test_semi_mdp_discounting_matches_a_hand_computation():
    # One env: decision A (x=1) lasts 3 ticks with rewards 1, 2, 4; decision B (x=2) lasts 2
    # ticks (rewards 1, 1) and ends with the episode (terminated); a non-emitting slot between.
    rA = 1 + GAMMA * 2 + GAMMA**2 * 4
    rB = 1 + GAMMA * 1
    slots = [_slot(True, 1.0, rA, 3, 2.0), _slot(False, 9.0, 0, 0, 9.0), _slot(True, 2.0, rB, 2, 3.0, True)]
    batch = decisions_to_batch(slots)
    assert batch.shape == (1, 2)
    critic = TensorDictModule(lambda x: 10.0 * x, in_keys=["obs_norm"], out_keys=["state_value"])  # V(x) = 10 x
    gae = GAE(gamma=GAMMA, lmbda=LMBDA, value_network=critic, average_gae=False)
    out = gae(batch)
    V = lambda x: 10.0 * x  # noqa: E731
    adv_B = rB - V(2.0)  # terminated: no bootstrap
    adv_A = rA + GAMMA**3 * V(2.0) - V(1.0) + GAMMA**3 * LMBDA * adv_B
    assert out["advantage"][0, :, 0].tolist() == pytest.approx([adv_A, adv_B], abs=1e-5)  # float32


def test_the_last_decision_of_a_batch_bootstraps_and_padding_is_masked():
    slots = [{**_slot(True, 1.0, 1.0, 2, 2.0), **{k: v.repeat(2, *([1] * (v.dim() - 1)))
                                                  for k, v in _slot(True, 1.0, 1.0, 2, 2.0).items()}}]
    slots[0]["emit"] = torch.tensor([True, False])
    slots.append({k: v.clone() for k, v in slots[0].items()})
    batch = decisions_to_batch(slots)
    assert batch.shape == (2, 2)
    assert batch["mask"].tolist() == [[True, True], [False, False]]
    assert batch["next", "done"][0, :, 0].tolist() == [False, True]  # the last one: a truncation
    assert batch["next", "terminated"][0, :, 0].tolist() == [False, False]
    critic = TensorDictModule(lambda x: 10.0 * x, in_keys=["obs_norm"], out_keys=["state_value"])
    out = GAE(gamma=GAMMA, lmbda=LMBDA, value_network=critic, average_gae=False)(batch)
    assert float(out["advantage"][0, 1, 0]) == pytest.approx(1.0 + GAMMA**2 * 20.0 - 10.0)


def test_zero_residuals_give_the_core_actions_bitwise():
    env_a, env_b = ExoBipedEnv(CFG, seed=4), ExoBipedEnv(CFG, seed=4)
    core, layer = CoreController(env_a.heights, load_params()), LocalLayer(env_b.heights)
    obs_a, obs_b = env_a.reset(), env_b.reset()
    st_a, st_b = core.initial_state(obs_a), layer.initial_state(obs_b)
    for _ in range(60):
        act_a, st_a, _ = core(obs_a, st_a)
        act_b, st_b, _ = layer.act(obs_b, st_b, torch.zeros(3, 3), torch.zeros(3, 2))
        for k in act_a.keys():
            assert torch.equal(act_a[k], act_b[k]), k
        obs_a, obs_b = env_a.step(obs_a.update(act_a))["next"], env_b.step(obs_b.update(act_b))["next"]
    assert int(st_a.gait.steps.min()) > 0


def test_a_step_decision_is_held_from_liftoff_to_touchdown():
    env = ExoBipedEnv(CFG, seed=2)
    layer = LocalLayer(env.heights)
    obs = env.reset()
    st = layer.initial_state(obs)
    gen = torch.Generator().manual_seed(0)
    liftoffs, singles = 0, 0
    for _ in range(80):
        before = st.step.clone()
        a = torch.rand(3, 3, generator=gen) * 2 - 1  # a new output every tick
        _, _, raw_core = layer.core(obs, st)  # the core alone, from the same state
        cmd, st, raw = layer.act(obs, st, a, torch.zeros(3, 2))
        lift = raw["liftoff"]
        liftoffs += int(lift.sum())
        expected = torch.where(lift[:, None], a * LocalBounds().step_scale(), before)
        assert torch.allclose(st.step, expected), "latched at lift-off only"
        # in single support the swing lasts the core's duration plus the held decision's
        single = st.gait.phase == 0
        singles += int(single.sum())
        assert torch.allclose((raw["swing_s"] - raw_core["swing_s"])[single], st.step[single, 1], atol=1e-6)
        obs = env.step(obs.update(cmd))["next"]
    assert liftoffs >= 3 and singles > 30


def test_the_frozen_net_does_not_change_in_the_others_phase(tmp_path):
    cfg = resolve("local", iterations=2, schedule_block=1, num_envs=4, steps_per_env=30, minibatch_size=8,
                  minibatches_per_iteration=3, threads=1)
    trainer = LocalTrainer(cfg, tmp_path, progress=False)
    snap = lambda name: {k: v.clone() for k, v in trainer.nets[name].actor.state_dict().items()}  # noqa: E731
    norm = lambda name: trainer.nets[name].norm.count.clone()  # noqa: E731
    assert [phase_of(i, 1) for i in range(3)] == ["step", "stance", "step"]
    step0, stance0, stance_n0 = snap("step"), snap("stance"), norm("stance")
    row = trainer.iterate()
    assert row["phase"] == "step" and row["decisions"] > 0
    assert all(torch.equal(stance0[k], v) for k, v in snap("stance").items())
    assert torch.equal(norm("stance"), stance_n0)
    assert any(not torch.equal(step0[k], v) for k, v in snap("step").items())
    step1, step_n1 = snap("step"), norm("step")
    row = trainer.iterate()
    assert row["phase"] == "stance"
    assert all(torch.equal(step1[k], v) for k, v in snap("step").items())
    assert torch.equal(norm("step"), step_n1)
    assert any(not torch.equal(stance0[k], v) for k, v in snap("stance").items())
    trainer.close()


@pytest.mark.parametrize("phase_iteration, ticks", [(0, 60), (1, 12)])  # foot placement (a few footsteps), stance
def test_each_nets_batch_holds_the_inputs_its_actor_sampled_with(tmp_path, phase_iteration, ticks):
    cfg = resolve("local", iterations=2, num_envs=4, steps_per_env=ticks, minibatches_per_iteration=1,
                  minibatch_size=32, schedule_block=1, threads=1)
    trainer = LocalTrainer(cfg, tmp_path, progress=False)
    with torch.no_grad():  # a mean that reads its input (a new actor's last layer is zero: any input gives r = 1)
        for net in trainer.nets.values():
            [m for m in net.actor.modules() if isinstance(m, torch.nn.Linear)][-1].weight.normal_(0.0, 0.3)
    trainer.iteration = phase_iteration
    row = trainer.iterate()
    assert row["decisions"] > 0 or phase_iteration == 1
    assert row["ratio_dev_first_minibatch"] < 1e-4  # normalised at the batch's end instead: 1.2 and 38 here


def test_the_collection_sums_each_footsteps_travel_discounted_from_its_liftoff(tmp_path, monkeypatch):
    # The hand computations above give decisions_to_batch sums already made; this one records
    # each tick's travel and lift-offs in a real collection and rebuilds every decision's sum.
    from research.algos import local_train

    cfg = resolve("local", iterations=1, num_envs=3, steps_per_env=90, threads=1)
    trainer = LocalTrainer(cfg, tmp_path, progress=False)
    travels, lifts = [], []
    real_travel, real_act = local_train.forward_travel, trainer.layer.act
    monkeypatch.setattr(local_train, "forward_travel", lambda *a: travels.append(real_travel(*a)) or travels[-1])

    def act(*args):
        out = real_act(*args)
        lifts.append(out[2]["liftoff"].clone())
        return out

    trainer.layer.act = act
    batch, _ = trainer.collect("step")
    assert trainer.log.stats["falls"] == 0
    travel, lift = torch.stack(travels, 1), torch.stack(lifts, 1)  # [N, T]
    gamma = trainer.nets["step"].cfg.gamma
    checked = 0
    for i in range(3):
        starts = torch.nonzero(lift[i]).flatten().tolist()
        k_count = int(batch["mask"][i].sum())
        assert k_count == len(starts) - 1 >= 2  # a decision completes at the next lift-off
        for k in range(k_count):
            a, b = starts[k], starts[k + 1]
            expected = sum(gamma**j * float(travel[i, a + j]) for j in range(b - a))
            assert float(batch["steps_to_next_obs"][i, k, 0]) == b - a
            assert float(batch["next", "reward"][i, k, 0]) == pytest.approx(expected, rel=1e-5, abs=1e-7)
            checked += 1
    assert checked >= 6


def test_the_local_core_only_baseline_walks_the_core_and_learns_nothing(tmp_path):
    cfg = resolve("local", iterations=2, num_envs=2, steps_per_env=20, minibatches_per_iteration=1,
                  minibatch_size=16, schedule_block=1, threads=1, core_only=True)
    trainer = LocalTrainer(cfg, tmp_path, progress=False)
    start = {k: {n: v.clone() for n, v in net.actor.state_dict().items()} for k, net in trainer.nets.items()}
    commands = []
    real_act = trainer.layer.act
    trainer.layer.act = lambda obs, state, a_step, a_st: commands.append((a_step.abs().max(), a_st.abs().max())) \
        or real_act(obs, state, a_step, a_st)
    rows = [trainer.iterate(), trainer.iterate()]
    assert all(float(a) == 0.0 and float(b) == 0.0 for a, b in commands)  # the core alone
    for k, net in trainer.nets.items():
        assert all(torch.equal(start[k][n], v) for n, v in net.actor.state_dict().items()), k
    assert [r["phase"] for r in rows] == ["step", "stance"] and all(r["decisions"] == 0 for r in rows)


def test_a_resumed_local_run_equals_the_uninterrupted_one(tmp_path):
    from research.algos.train import resume, train

    cfg = resolve("local", iterations=3, num_envs=4, steps_per_env=16, minibatches_per_iteration=2,
                  minibatch_size=16, schedule_block=1, threads=1)  # foot placement, stance, foot placement
    train(cfg, tmp_path / "a", progress=False)
    train(replace(cfg, iterations=2), tmp_path / "b", progress=False)
    resume(tmp_path / "b", 3, progress=False)
    a, b = (torch.load(tmp_path / d / "checkpoint.pt", weights_only=False) for d in "ab")
    for net in ("step", "stance"):
        for part in ("actor", "critic", "norm"):
            for k, v in a["nets"][net][part].items():  # bitwise here; 1e-6 for another BLAS
                assert torch.allclose(v.double(), b["nets"][net][part][k].double(), atol=1e-6), (net, part, k)
    assert torch.allclose(a["obs"]["torso_pos"], b["obs"]["torso_pos"], atol=1e-6)
    ra, rb = (read_progress(tmp_path / d / "progress.csv") for d in "ab")
    for key in ("mean_step_reward", "decisions", "stance_reward"):
        assert [r[key] for r in ra] == pytest.approx([r[key] for r in rb], abs=1e-6), key


def test_tiny_local_run_end_to_end_through_the_cli(cli, small_ppo_updates, tmp_path):
    run_dir = tmp_path / "local"
    r = cli("train", "--method", "local", "--num-envs", "4", "--iterations", "2", "--schedule-block", "1",
            "--seed", "1", "--threads", "1", "--run-dir", str(run_dir), "--wandb", "disabled", "--no-progress",
            "--json", "--eval-every", "0")
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["iterations"] == 2
    rows = read_progress(run_dir / "progress.csv")
    assert [row["phase"] for row in rows] == ["step", "stance"]
    # the stance net's normaliser moves every tick: the batch holds the inputs as sampled, so r = 1
    stance = rows[1]["ratio_dev_first_minibatch"]
    assert stance < 1e-4, stance
    assert all(r["ratio_dev_first_minibatch"] < 1e-4 for r in rows if r["ratio_dev_first_minibatch"] == r[
        "ratio_dev_first_minibatch"])  # a step phase without a finished decision has no minibatch (NaN)
    r = cli("train", "--resume", str(run_dir), "--iterations", "3", "--no-progress", "--json")
    assert r.returncode == 0, r.stderr
    assert [row["phase"] for row in read_progress(run_dir / "progress.csv")] == ["step", "stance", "step"]
    r = cli("walk", "--controller", "local", "--checkpoint", str(run_dir / "policy.pt"), "--seconds", "1",
            "--seeds", "2", "--json")
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["controller"] == "local"
    r = cli("walk", "--controller", "global", "--checkpoint", str(run_dir / "policy.pt"), "--seconds", "1")
    assert r.returncode == 2 and "holds a local policy" in r.stderr and "Traceback" not in r.stderr
