import math

from research.algos.train import CSV_COLUMNS, _append_csv
from research.analysis.training import eval_milestone, reward_milestone


def test_reward_milestone_finds_the_first_iteration_at_90_percent(tmp_path):
    path = tmp_path / "progress.csv"
    rewards = [-1.0, 0.0, 0.5, 0.85, 0.95, 1.0, 1.0, 1.0, 1.0, 1.0]
    for i, r in enumerate(rewards, 1):
        _append_csv(path, {**{c: 0 for c in CSV_COLUMNS}, "iteration": i, "env_steps": 100 * i, "wall_s": i,
                           "mean_step_reward": r})
    m = reward_milestone(path)
    assert m["final"] == 1.0 and m["level"] == -1.0 + 0.9 * 2.0
    assert m["iteration"] == 4 and m["env_steps"] == 400  # 0.85 >= 0.8, 0.5 is not


def test_the_evaluation_milestone_is_measured_from_the_core_not_from_the_first_iteration():
    core = [{"iteration": i, "env_steps": 0, "eval_speed_error_mps": 0.2} for i in (0, 50, 100)]
    errors = [0.2, 0.25, 0.18, 0.12, 0.10, 0.10, 0.10]  # iteration 0 is the core itself
    run = [{"iteration": 50 * i, "env_steps": 5000 * i, "eval_speed_error_mps": e} for i, e in enumerate(errors)]
    m = eval_milestone(run, core)
    assert m["core"] == 0.2 and m["final"] == 0.1 and m["level"] == 0.2 - 0.9 * 0.1
    assert m["iteration"] == 200 and m["env_steps"] == 20000  # 0.12 > 0.11; 0.10 <= 0.11
    worse = [{**r, "eval_speed_error_mps": 0.3} for r in run]
    assert eval_milestone(worse, core)["iteration"] is None  # no improvement on the core: no milestone


def test_a_run_evaluated_afterwards_gets_the_rows_the_run_loop_writes(tmp_path, monkeypatch, cli):
    import shutil

    import pytest

    from research.algos.train import RunError, read_progress, resolve, train
    from research.analysis import training

    monkeypatch.setattr(training, "EVAL_SECONDS", 2.5)  # the evaluation's trials, shortened
    monkeypatch.setattr(training, "EVAL_SETTLE_S", 0.5)
    cfg = resolve("global", iterations=2, eval_every=2, save_every=2, num_envs=4, steps_per_env=6,
                  minibatches_per_iteration=3, minibatch_size=8, threads=1, target_speed_range_mps=(1.1, 1.3))
    run = tmp_path / "run"
    train(cfg, run, progress=False, evaluator=training.evaluate_policy_file)
    later = tmp_path / "later"
    shutil.copytree(run, later)
    (later / "eval.csv").unlink()
    with pytest.raises(RunError, match="multiple"):
        training.evaluate_run(later, every=3, progress=False)
    assert training.evaluate_run(later, every=2, progress=False) == later / "eval.csv"
    rows = read_progress(run / "eval.csv")
    assert [r["iteration"] for r in rows] == [0, 2] and not math.isnan(rows[1]["eval_speed_error_1.0_mps"])
    assert repr(read_progress(later / "eval.csv")) == repr(rows)  # the same rows (NaN where every seed fell)
    with pytest.raises(RunError, match="exists"):
        training.evaluate_run(later, every=2, progress=False)
    r = cli("evaluate-run", str(tmp_path / "nothing"))
    assert r.returncode == 2 and "no run" in r.stderr
