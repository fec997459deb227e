"""g1_badminton: a new robot as one small config file over the badminton task."""

import dataclasses
import inspect

import torch

from legged_badminton.envs import get_task
from legged_badminton.envs.badminton.config import with_trajectory_pool


def _flat(obj, prefix=""):
    """Leaves of a config tree by dotted path (dataclasses and dicts walked; functions by name)."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        items = {f.name: getattr(obj, f.name) for f in dataclasses.fields(obj)}
    elif isinstance(obj, dict):
        items = obj
    else:
        return {prefix: getattr(obj, "__qualname__", obj)}
    out = {}
    for k, v in items.items():
        out.update(_flat(v, f"{prefix}.{k}" if prefix else str(k)))
    return out


def test_the_task_file_is_small_and_only_overrides():
    import legged_badminton.tasks.g1_badminton as task

    src = inspect.getsource(task)
    assert len(src.splitlines()) < 50
    public = [n for n, v in vars(task).items() if inspect.isfunction(v) and v.__module__ == task.__name__]
    assert sorted(public) == ["make_env_cfg", "make_train_cfg"]
    g1, anymal = _flat(get_task("g1_badminton").env_cfg()), _flat(get_task("anymal_badminton").env_cfg())
    differs = {k for k in set(g1) | set(anymal) if g1.get(k) != anymal.get(k)}
    allowed = ("robot.", "constraints.", "domain_rand.actuators.", "rewards.impact.params", "domain_rand.added_base_mass",
               "commands.swing.rules.height_above_base", "min_base_height")
    assert differs and all(k.startswith(allowed) for k in differs), sorted(k for k in differs if not k.startswith(allowed))
    assert not get_task("g1_badminton").env_cfg().constraints  # the current limit removed
    assert get_task("g1_badminton").train_cfg().algorithm.class_name.endswith("ppo:PPO")  # plain PPO


def test_g1_badminton_trains_two_iterations_on_the_cpu(tmp_path):
    from rsl_rl.runners import OnPolicyRunner

    spec = get_task("g1_badminton")
    cfg = spec.env_cfg()
    cfg.num_envs = 2
    with_trajectory_pool(cfg, 256)
    env = spec.env_class(cfg, device="cpu")
    assert env.num_actions == 23 and env.get_observations()["policy"].shape == (2, 97)
    train = spec.train_cfg()
    train.num_steps_per_env = 8
    runner = OnPolicyRunner(env, train.to_rsl_rl(), str(tmp_path), device="cpu")
    before = [p.clone() for p in runner.alg.actor.parameters()]
    runner.learn(2)
    assert any(not torch.equal(a, b) for a, b in zip(before, runner.alg.actor.parameters()))
    assert torch.isfinite(env.get_observations()["critic"]).all()
