from research.algos.train import CSV_COLUMNS, _append_csv
from research.analysis.training import reward_milestone


def test_reward_milestone_finds_the_first_iteration_at_90_percent(tmp_path):
    path = tmp_path / "progress.csv"
    rewards = [-1.0, 0.0, 0.5, 0.85, 0.95, 1.0, 1.0, 1.0, 1.0, 1.0]
    for i, r in enumerate(rewards, 1):
        _append_csv(path, {**{c: 0 for c in CSV_COLUMNS}, "iteration": i, "env_steps": 100 * i, "wall_s": i,
                           "mean_step_reward": r})
    m = reward_milestone(path)
    assert m["final"] == 1.0 and m["level"] == -1.0 + 0.9 * 2.0
    assert m["iteration"] == 4 and m["env_steps"] == 400  # 0.85 >= 0.8, 0.5 is not
