"""The steps train.py, play.py and evaluate.py share: choose and check a checkpoint (before any env exists), build
the env with a progress line, and build the project's runner around it."""

from __future__ import annotations

import copy
from collections.abc import Callable
from pathlib import Path

from legged_badminton.errors import ConfigError, LeggedBadmintonError
from legged_badminton.rl import distributed
from legged_badminton.rl.distributed import World
from legged_badminton.utils.checkpoint import CheckpointSpec, read_checkpoint, resolve_run, select_checkpoint
from legged_badminton.utils.progress import Stage


def checkpoint_spec(task: str, train_cfg) -> CheckpointSpec:
    """What a checkpoint must match to load into ``train_cfg``'s models (TrainCfg already validated)."""
    from rsl_rl.utils import resolve_callable

    from legged_badminton.algorithms.n_p3o import NP3O

    cls = resolve_callable(train_cfg.algorithm.class_name)
    return CheckpointSpec(task=task, algorithm=train_cfg.algorithm.class_name,
                          actor_hidden_dims=tuple(train_cfg.actor_hidden_dims),
                          critic_hidden_dims=tuple(train_cfg.critic_hidden_dims),
                          needs_cost_critic=isinstance(cls, type) and issubclass(cls, NP3O))


def resume_source(task: str, train_cfg, from_task: str | None):
    """(task, train config) whose checkpoints a resume searches: ``task``'s own, or with ``from_task`` that task's
    (its experiment's runs, else its committed policy). The networks must still match ``train_cfg``'s."""
    if from_task is None or from_task == task:
        return task, train_cfg
    from legged_badminton.envs import get_task

    source = copy.copy(train_cfg)
    source.experiment_name = get_task(from_task).train_cfg().experiment_name
    return from_task, source


def choose_checkpoint(logs_root: str | Path, task: str, train_cfg, note: Callable[[str], None],
                      world: World = World(), flag: str = "") -> tuple[Path, dict]:
    """The checkpoint to load and its contents, checked against the task and config; the run is ``load_run`` or the
    one with the newest checkpoint, the file ``checkpoint`` or the newest loadable one (skips are noted).

    Distributed: rank 0 chooses, every rank reads the same file (a failure on rank 0 fails every rank).
    """
    spec = checkpoint_spec(task, train_cfg)
    path, ckpt, error = None, None, None
    if world.is_main:
        try:
            run = resolve_run(logs_root, train_cfg.experiment_name, train_cfg.load_run, task, note=note)
            path, ckpt = select_checkpoint(run, train_cfg.checkpoint, spec, note=note)
        except LeggedBadmintonError as e:
            error = f"{flag}: {e}" if flag else str(e)
    path, error = distributed.broadcast_object((path, error), world)
    if error is not None:
        raise ConfigError(error)
    if ckpt is None:
        ckpt = read_checkpoint(path, spec)
    return path, ckpt


def build_env(spec, env_cfg, device: str, prefix: str, enabled: bool = True):
    """Construct the task's env (model build, solver, graph capture, warm-up step) behind a timed status line."""
    label = f"{prefix} building env {spec.name} ({env_cfg.num_envs} envs on {device}: model, solver, graph capture)"
    with Stage(label, enabled=enabled):
        return spec.env_class(env_cfg, device=device, headless=True)


def build_runner(env, task: str, train_cfg, device: str, note=None):
    from legged_badminton.rl.runner import Runner

    infos = {"task": task, "algorithm": train_cfg.algorithm.class_name, "experiment": train_cfg.experiment_name}
    return Runner(env, train_cfg.to_rsl_rl(), None, device=device, infos=infos, note=note)
