"""Short version of benchmarks/np3o_benchmark.py: N-P3O vs unconstrained PPO on the point-mass speed-limit task.

45 iterations on 128 envs: enough for PPO to learn to speed and for N-P3O to hold the limit while learning the task.
N-P3O runs the benchmark's adaptive kappa schedule (kappa from 0.1, up while the rollout is over budget), with a
10x faster kappa_lr (0.1 per iteration) because the run is 13x shorter than the benchmark's 600 iterations.
The full comparison (600 iterations, 3 seeds, PPO + soft penalty) is benchmarks/np3o_benchmark.py, in docs/n_p3o.md.
"""

import torch

from legged_badminton.algorithms.benchmark_task import run_one


def test_np3o_violates_far_less_than_ppo_and_std_depends_on_state():
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # small nets: one thread is faster and does not thrash a shared machine
    try:
        ppo = run_one("ppo", seed=0, iterations=45, num_envs=128)
        np3o = run_one("np3o", seed=0, iterations=45, num_envs=128, np3o_options={"kappa_lr": 0.1})
    finally:
        torch.set_num_threads(threads)

    def tail_violation(run):
        return sum(run["curves"]["violation_rate"][-10:]) / 10

    # Unconstrained PPO learns to speed between targets; N-P3O holds the speed under the limit.
    assert tail_violation(ppo) > 0.02
    assert tail_violation(np3o) < 0.3 * tail_violation(ppo)
    # (the short evaluation is noisier than the training tail: 0.33x on one 2-core dev CPU, ~0.1x on others)
    assert np3o["eval"]["violation_rate"] < 0.5 * ppo["eval"]["violation_rate"]
    # ... and still learns the task (an untrained policy scores ~5, this PPO ~120).
    assert np3o["eval"]["episode_return"] > 0.5 * ppo["eval"]["episode_return"]
    # State-dependent std (HeteroscedasticGaussianDistribution): the per-env std spreads out during training.
    assert np3o["curves"]["std_spread"][-1] > 1e-2
    # The adaptive kappa responded to the violations of the early policy: it rose from 0.1, by <= 0.1 per update.
    kappa = np3o["curves"]["kappa"]
    assert max(kappa) > 0.5
    assert all(abs(b - a) <= 0.1 + 1e-6 for a, b in zip([0.1, *kappa], kappa))
    assert 0.0 <= np3o["last_update"]["speed/kappa"] <= 3.0
