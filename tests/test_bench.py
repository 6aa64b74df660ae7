"""The benchmark compares like with like: raw physics and the env step the same standing bodies."""

from research.bench import bench_env


def test_raw_physics_and_env_both_stand_through_the_bench():
    res = bench_env(num_envs=2, seconds=1.0)
    assert res["fallen_during_bench"] == 0
    assert res["raw_fallen_during_bench"] == 0  # zero controls would collapse the raw bodies
    assert res["physics_steps_per_s"] > 0 and res["env_steps_per_s"] > 0
    assert 0.0 < res["env_plus_controller_vs_physics"] < res["env_vs_physics"]


def test_the_update_flops_count_every_weight_of_both_networks_forward_and_backward():
    from research.algos.config import PRESETS
    from research.algos.residual import POLICY_INPUT_SIZE
    from research.bench import matmul_peak_gflops, update_flops

    p = PRESETS["paper"]  # 3 x 400, minibatches of 512, 100 per iteration
    actor = POLICY_INPUT_SIZE * 400 + 2 * 400 * 400 + 400 * 6
    critic = POLICY_INPUT_SIZE * 400 + 2 * 400 * 400 + 400 * 1
    assert update_flops(p) == 6 * (actor + critic) * 512 * 100  # about 250 GFLOP
    assert 1.0 < matmul_peak_gflops(p, repeats=5) < 1e5
