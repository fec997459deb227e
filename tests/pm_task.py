"""A task-free training task for the CLI tests: the point-mass benchmark env (algorithms/benchmark_task.py) under the
task registry, so that train.py runs its real code path in a second or two instead of building a Newton env.

Run as a script it registers the tasks and runs ``train.py``'s CLI with the given arguments:

    PM_SIGNALS="33:SIGINT,35:SIGINT" python tests/pm_task.py --task pm_np3o --device cpu ...

``PM_SIGNALS`` lists ``<optimizer step>:<signal>``: after that many optimizer steps (of all optimizers, counted
from the start) the process sends itself the signal. With 5 epochs x 4 mini-batches, step 33 is the 13th of 20
mini-batches of iteration 1's update: a signal in the middle of an update, at a reproducible point.
"""

from __future__ import annotations

import os
import signal
import sys
from dataclasses import dataclass
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

from legged_badminton.algorithms.benchmark_task import PointMassSpeedCfg, PointMassSpeedEnv  # noqa: E402
from legged_badminton.algorithms.constraints import ConstraintTermCfg  # noqa: E402
from legged_badminton.algorithms.benchmark_task import point_mass_speed  # noqa: E402
from legged_badminton.rl.config import AlgorithmCfg, TrainCfg  # noqa: E402

MINI_BATCHES = 4
EPOCHS = 5


@dataclass
class PMCfg(PointMassSpeedCfg):
    seed: int = 0


class PMEnv(PointMassSpeedEnv):
    def __init__(self, cfg: PMCfg, device: str = "cpu", headless: bool = True):
        super().__init__(cfg, device=device, seed=cfg.seed)

    def close(self) -> None:
        pass


def pm_env_cfg() -> PMCfg:
    # a hinge cost with a low limit: most steps cost something, so the adaptive kappa moves every iteration
    terms = {"speed": ConstraintTermCfg(func=point_mass_speed, limit=0.02, kappa_init=0.5, kappa_max=2.0, budget=1.0)}
    return PMCfg(num_envs=8, max_episode_length=40, target_period=20, constraints=terms)


def _train_cfg(class_name: str, extra: dict) -> TrainCfg:
    return TrainCfg(experiment_name="pm", max_iterations=4, save_interval=100, actor_hidden_dims=(16,),
                    obs_groups={"actor": ["policy"], "critic": ["policy"]},
                    critic_hidden_dims=(16,), algorithm=AlgorithmCfg(class_name=class_name, num_learning_epochs=EPOCHS,
                                                                    num_mini_batches=MINI_BATCHES, extra=extra))


def pm_np3o_train_cfg() -> TrainCfg:
    return _train_cfg("legged_badminton.algorithms.n_p3o:NP3O", {"kappa_schedule": "adaptive", "kappa_lr": 0.1})


def pm_ppo_train_cfg() -> TrainCfg:
    return _train_cfg("legged_badminton.rl.ppo:PPO", {})


def register_tasks() -> None:
    from legged_badminton.envs import register, registered_tasks

    for name, train_cfg in (("pm_np3o", pm_np3o_train_cfg), ("pm_ppo", pm_ppo_train_cfg)):
        if name not in registered_tasks():
            register(name, PMEnv, pm_env_cfg, train_cfg)


def install_signal_plan(plan: str):
    """``"33:SIGINT,35:SIGINT"``: send those signals to this process after those optimizer steps; returns the hook's
    handle (``.remove()``)."""
    import torch

    todo = {}
    for item in filter(None, plan.split(",")):
        step, name = item.split(":")
        todo[int(step)] = getattr(signal, name)
    count = [0]

    def hook(optimizer, args, kwargs):
        count[0] += 1
        if count[0] in todo:
            os.kill(os.getpid(), todo[count[0]])

    from torch.optim.optimizer import register_optimizer_step_post_hook

    return register_optimizer_step_post_hook(hook)


def algorithm_state(alg) -> dict:
    """Everything a resumed or parallel run must agree on (compared by the tests)."""
    import torch

    state = {"actor": alg._raw_actor.state_dict(), "critic": alg._raw_critic.state_dict(),
             "optimizer": alg.optimizer.state_dict(), "learning_rate": alg.learning_rate,
             "entropy_coef": alg.entropy_coef}
    if hasattr(alg, "kappa"):
        state.update(cost_critic=alg._raw_cost_critic.state_dict(), kappa=alg.kappa.clone(),
                     num_updates=alg.num_updates, cost_violation=alg.cost_violation.clone(),
                     cost_adv_std=alg.cost_adv_std.clone(), rollout_mean_cost=alg.rollout_mean_cost.clone())
    return {k: (v.clone() if isinstance(v, torch.Tensor) else v) for k, v in state.items()}


def _main_and_dump(argv):
    """train.py's main; with PM_DUMP=<dir> each rank also saves its final algorithm state, env seed and position,
    run directory and next iteration to <dir>/rank<R>.pt."""
    import torch

    from legged_badminton.train import main

    result = main(argv)
    out = os.environ.get("PM_DUMP")
    if out:
        env = result.runner.env
        torch.save({"state": algorithm_state(result.runner.alg), "log_dir": result.log_dir, "seed": env.cfg.seed,
                    "pos": env.pos.clone(), "next_iteration": result.runner.next_iteration},
                   Path(out) / f"rank{os.environ.get('RANK', '0')}.pt")
    return result


if __name__ == "__main__":
    register_tasks()
    install_signal_plan(os.environ.get("PM_SIGNALS", ""))
    from legged_badminton.utils.cli import run_cli

    sys.exit(run_cli(_main_and_dump, sys.argv[1:]))
