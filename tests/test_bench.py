"""The benchmark compares like with like: raw physics and the env step the same standing bodies."""

from research.bench import bench_env


def test_raw_physics_and_env_both_stand_through_the_bench():
    res = bench_env(num_envs=2, seconds=1.0)
    assert res["fallen_during_bench"] == 0
    assert res["raw_fallen_during_bench"] == 0  # zero controls would collapse the raw bodies
    assert res["physics_steps_per_s"] > 0 and res["env_steps_per_s"] > 0
    assert 0.0 < res["env_plus_controller_vs_physics"] < res["env_vs_physics"]
