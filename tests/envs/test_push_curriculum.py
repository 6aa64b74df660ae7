"""The push curriculum: the staircase of each direction bin, its pushes in the env, checkpoints."""

import numpy as np
import pytest

from research.envs.exo_env import EnvConfig, ExoBipedEnv
from research.envs.push_curriculum import PushCurriculum, PushCurriculumConfig


def test_the_staircase_rises_on_survival_falls_on_a_fall_and_stays_in_range():
    c = PushCurriculum(3, (100.0, 400.0), PushCurriculumConfig(bins=4, up_n=10.0, target=0.75, judge_s=2.0))
    assert c.down_n == pytest.approx(30.0) and (c.level == 100.0).all()
    rng = np.random.default_rng(0)
    c.level[:] = 200.0
    magnitude, direction = c.draw(rng, np.array([0, 1, 2]), np.zeros(3))
    assert (np.abs(magnitude - 200.0) <= c.config.spread_n).all()
    bins = c.pending_bin.copy()
    assert np.allclose(np.floor((direction + np.pi) / (np.pi / 2)), bins)  # each direction lies in its bin
    assert not c.idle().any()
    c.judge(np.full(3, 1.0), np.array([False, False, False]))  # too early: nothing settled
    assert not c.idle().any() and (c.level == 200.0).all()
    c.judge(np.full(3, 1.5), np.array([True, False, False]))  # env 0 fell
    expect = np.full(4, 200.0)
    expect[bins[0]] -= 30.0
    assert np.allclose(c.level, expect) and c.idle().tolist() == [True, False, False]
    c.judge(np.full(3, 2.0), np.array([False, False, False]))  # envs 1 and 2 survived 2 s
    np.add.at(expect, bins[1:], 10.0)
    assert np.allclose(c.level, expect) and c.idle().all()
    assert c.fell.sum() == 1 and c.survived.sum() == 2
    c.level[:] = 105.0
    c.draw(rng, np.array([0]), np.zeros(1))
    c.judge(np.full(3, 0.1), np.array([True, False, False]))
    assert c.level.min() == 100.0  # clipped at the range's low end
    with pytest.raises(ValueError, match="target"):
        PushCurriculum(1, (0.0, 1.0), PushCurriculumConfig(target=1.0))


def test_the_env_draws_curriculum_pushes_one_judgement_at_a_time_and_lowers_a_bin_after_a_fall():
    """Limp bipeds fall within a second or two: every push judged is a fall, and each lowers
    its bin; no env is pushed again while its push is under judgement."""
    cfg = EnvConfig(num_envs=6, random_pushes_per_s=20.0, random_push_range_n=(100.0, 400.0),
                    random_push_curriculum=True)
    env = ExoBipedEnv(cfg, seed=2)
    cur = env.push_curriculum
    cur.level[:] = 300.0
    td = env.reset()
    limp = env.zero_action()
    limp["kp"].zero_(), limp["kd"].zero_()
    starts = np.zeros(6, dtype=int)
    for _ in range(100):
        before = cur.pending_bin.copy()
        td = env.step(td.update(limp))["next"]
        starts += (before < 0) & (cur.pending_bin >= 0)
        assert ((before < 0) | (cur.pending_bin == before) | (cur.pending_bin < 0)).all()
        done = td["done"].reshape(-1).numpy()
        if done.any():
            td = env.reset(td.set("_reset", td["done"]))
    assert cur.fell.sum() > 0 and cur.survived.sum() == 0
    assert (cur.level <= 300.0).all() and (cur.level < 300.0).sum() >= 1
    assert starts.sum() >= cur.fell.sum()
    with pytest.raises(ValueError, match="random_push_curriculum"):
        ExoBipedEnv(EnvConfig(num_envs=1, random_push_curriculum=True))
