"""rsl-rl's torch.distributed path with NP3O: gloo backend on CPU, two ranks via torch.multiprocessing."""

from __future__ import annotations

import os

import torch
import torch.distributed as dist
import torch.multiprocessing as mp

WORLD_SIZE = 2


def _worker(rank: int, init_file: str, out_dir: str) -> None:
    from legged_badminton.algorithms.benchmark_task import PointMassSpeedCfg, PointMassSpeedEnv, point_mass_speed
    from legged_badminton.algorithms.constraints import ConstraintTermCfg
    from legged_badminton.algorithms.n_p3o import NP3O

    torch.set_num_threads(1)
    dist.init_process_group("gloo", init_method=f"file://{init_file}", rank=rank, world_size=WORLD_SIZE)
    try:
        torch.manual_seed(100 + rank)  # different initial weights and data on each rank
        # A hinge cost with a low limit: most steps cost something and the ranks' costs differ; with the budget
        # above the cost the relative excess stays inside (-1, 0), so kappa depends on the pooled value.
        terms = {"speed": ConstraintTermCfg(func=point_mass_speed, limit=0.02, kappa_init=0.5, kappa_max=2.0,
                                            budget=1.0)}
        env = PointMassSpeedEnv(PointMassSpeedCfg(num_envs=8, constraints=terms), seed=rank)
        cfg = {
            "num_steps_per_env": 4,
            "obs_groups": {"actor": ["policy"], "critic": ["policy"]},
            "algorithm": {"class_name": "legged_badminton.algorithms.n_p3o:NP3O", "num_learning_epochs": 1,
                          "num_mini_batches": 2, "kappa_schedule": "adaptive", "kappa_lr": 0.1},
            "actor": {"class_name": "MLPModel", "hidden_dims": [8],
                      "distribution_cfg": {"class_name": "HeteroscedasticGaussianDistribution", "init_std": 0.5}},
            "critic": {"class_name": "MLPModel", "hidden_dims": [8]},
            "multi_gpu": {"global_rank": rank, "local_rank": rank, "world_size": WORLD_SIZE},
        }
        obs = env.get_observations()
        alg = NP3O.construct_algorithm(obs, env, cfg, "cpu")
        before = {k: v.clone() for k, v in alg.cost_critic.state_dict().items()}
        alg.broadcast_parameters()
        synced = {k: v.clone() for k, v in alg.cost_critic.state_dict().items()}
        local_cost = torch.zeros(())
        with torch.inference_mode():
            for _ in range(4):
                obs, rew, dones, extras = env.step(alg.act(obs))
                local_cost += extras["costs"].sum()
                alg.process_env_step(obs, rew, dones, extras)
            alg.compute_returns(obs)
        alg.update()
        torch.save(
            {
                "before": before,
                "synced": synced,
                "after_cost_critic": alg.cost_critic.state_dict(),
                "after_actor": alg.actor.state_dict(),
                "kappa": alg.kappa.clone(),
                "local_mean_cost": local_cost / (4 * 8),
                "pooled_mean_cost": alg.rollout_mean_cost.clone(),
            },
            os.path.join(out_dir, f"rank{rank}.pt"),
        )
    finally:
        dist.destroy_process_group()


def test_gloo_two_ranks_broadcast_and_reduce_cost_critic(tmp_path):
    mp.spawn(_worker, args=(str(tmp_path / "pg_init"), str(tmp_path)), nprocs=WORLD_SIZE, join=True)
    r0, r1 = (torch.load(tmp_path / f"rank{r}.pt") for r in range(WORLD_SIZE))
    # Different seeds -> different initial cost critics; broadcast makes rank 1 equal to rank 0.
    assert any(not torch.equal(r0["before"][k], r1["before"][k]) for k in r0["before"])
    for k in r0["synced"]:
        torch.testing.assert_close(r1["synced"][k], r0["before"][k])
    # Different data on each rank, but averaged gradients: the models stay identical after the update ...
    for part in ("after_cost_critic", "after_actor"):
        for k in r0[part]:
            torch.testing.assert_close(r0[part][k], r1[part][k])
    # The adaptive kappa follows the cost pooled over both ranks, so it stays identical although the data differ.
    assert not torch.equal(r0["local_mean_cost"], r1["local_mean_cost"])
    pooled = (r0["local_mean_cost"] + r1["local_mean_cost"]) / 2
    for r in (r0, r1):
        torch.testing.assert_close(r["pooled_mean_cost"], pooled.view(1))
    torch.testing.assert_close(r0["kappa"], r1["kappa"])
    torch.testing.assert_close(r0["kappa"], 0.5 + 0.1 * (pooled.view(1) - 1.0))
    # ... and the update did change the cost critic.
    assert any(not torch.equal(r0["after_cost_critic"][k], r0["synced"][k]) for k in r0["synced"])
