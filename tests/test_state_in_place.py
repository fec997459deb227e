"""The env's torch stages update persistent state in place (envs/base/compile.py): under CUDA graphs a tensor that a
stage rebinds would live in the graph's output memory and be overwritten by the next replay. On the CPU, identity is
a Python property: every tensor reachable from the env keeps its object through steps, resets (timeouts,
terminations, the public reset), pushes and swings. That the rule did not change the numbers was checked when it was
enforced: `python tests/test_state_in_place.py` prints a digest of each rollout, and the digests of c0bc6d0 matched
those of the code before it (6957b4e) on the dev CPU. The digests are not asserted here: bits differ between CPUs
(vectorized reductions, FMA), and CI runs on another machine."""

import dataclasses
import hashlib

import pytest
import torch

from legged_badminton.envs import get_task
from legged_badminton.envs.badminton.config import with_trajectory_pool
from legged_badminton.envs.base.compile import persistent_tensor_paths

TASKS = ("anymal_badminton", "anymal_locomotion", "anymal_reach", "g1_badminton")
# what the step hands out (copies, fresh every step: the runner keeps them), not the stages' state
OUTPUTS = ("extras.",)
STEPS = 40
# m below the initial height at which the base terminates: the robots sag under the rollout's actions
SAG = {"anymal_badminton": 0.06, "anymal_reach": 0.06, "g1_badminton": 0.011, "anymal_locomotion": 0.06}
NUM_ENVS = 2


def tiny_cfg(task: str, compile_mode: str = "never"):
    """Few envs and a short episode (timeouts within the rollout), pushes every 5 steps, swings from the first
    tenths of a second on."""
    cfg = get_task(task).env_cfg()
    cfg.num_envs, cfg.seed, cfg.torch_compile = NUM_ENVS, 5, compile_mode
    cfg.log_interval = 1
    cfg.episode_length_s = 25 * cfg.sim.control_dt
    cfg.min_base_height = cfg.robot.init_height - SAG[task]  # terminations before the timeouts
    cfg.domain_rand.push_interval_s = 5 * cfg.sim.control_dt
    if "shuttle" in cfg.commands:
        with_trajectory_pool(cfg, 256)
    if "swing" in cfg.commands:
        cfg.commands["swing"] = dataclasses.replace(cfg.commands["swing"], first_swing_s=(0.1, 0.2),
                                                    swing_interval_s=(0.1, 0.15), targets_per_episode=2,
                                                    standing_ratio=0.0)
    if "velocity" in cfg.commands:  # new commands within the rollout
        cfg.commands["velocity"] = dataclasses.replace(cfg.commands["velocity"], resample_s=(0.05, 0.1))
    return cfg


def rollout(task: str, compile_mode: str = "never"):
    """A seeded rollout; yields (env, step index) before each step and returns the stacked outputs and events."""
    env = get_task(task).env_class(tiny_cfg(task, compile_mode), device="cpu")
    g = torch.Generator().manual_seed(11)
    rows, events = [], {"done": 0, "terminated": 0, "swing": 0}
    swing = env.command("swing") if "swing" in env.command_manager else None
    for i in range(STEPS):
        yield env, i
        scale = 3.0 if 20 <= i < 26 else 0.3  # strong actions: falls and terminations, not only timeouts
        obs, rew, done, _ = env.step(torch.randn(NUM_ENVS, env.num_actions, generator=g) * scale)
        if i == 30:  # the public reset by mask, between steps
            obs = env.reset(torch.tensor([True, False]))
        events["done"] += int(done.sum())
        events["terminated"] += int((done & env.terminated).sum())
        events["swing"] += int(swing.swing_event.sum()) if swing is not None else 0
        rows.append(torch.cat([obs["policy"].flatten(), obs["critic"].flatten(), rew, done.float()]))
    env.close()
    return torch.stack(rows), events


def digest(x: torch.Tensor) -> str:
    return hashlib.sha256(x.contiguous().numpy().tobytes()).hexdigest()[:16]


def run(task: str, compile_mode: str = "never", check_from: int = 3):
    """The rollout, with the tensors by path recorded before step ``check_from`` (lazy buffers exist by then) and
    compared after every later step. Returns outputs, events and the offending paths."""
    recorded, offending = None, {}
    gen = rollout(task, compile_mode)
    try:
        while True:
            env, i = next(gen)
            if i == check_from:
                recorded = [(p, t) for p, t in persistent_tensor_paths(env, "cpu") if not p.startswith(OUTPUTS)]
            elif recorded is not None:
                now = dict(persistent_tensor_paths(env, "cpu"))
                for path, t in recorded:
                    if now.get(path) is not t:
                        offending.setdefault(path, i)
    except StopIteration as stop:
        rows, events = stop.value
    assert recorded and len(recorded) > 50
    return rows, events, offending


@pytest.mark.parametrize("task", TASKS)
def test_stages_keep_every_persistent_tensor(task):
    rows, events, offending = run(task)
    assert events["done"] >= 3 and events["terminated"] >= 1, events  # resets were exercised, and swings
    assert events["swing"] >= 1 or task == "anymal_locomotion", events
    assert not offending, (f"{task}: persistent tensors rebound (path: first step seen), update them in place: "
                           + ", ".join(f"{p}: {i}" for p, i in sorted(offending.items())))
    assert torch.isfinite(rows).all()


@pytest.mark.slow  # about 3 minutes on two cores (the three stages compiled, with and without the push)
def test_compiled_stages_keep_every_persistent_tensor():
    """The same under torch.compile (on the CPU, Inductor's C++): Dynamo stores an attribute's ``+=`` result back,
    so only method calls (``add_``, ``copy_``, ``masked_fill_``) keep a tensor; the steps before the strong actions
    match the eager rollout (after them, float differences grow through the falls)."""
    rows, events, offending = run("anymal_badminton", "always")
    assert not offending, ("compiled: persistent tensors rebound (path: first step seen): "
                           + ", ".join(f"{p}: {i}" for p, i in sorted(offending.items())))
    eager, _, _ = run("anymal_badminton")
    torch.testing.assert_close(rows[:20], eager[:20], atol=1e-4, rtol=1e-4)


if __name__ == "__main__":  # digests of the rollouts: run on two commits to see whether a change moved the numbers
    for name in TASKS:
        out, ev, bad = run(name)
        print(name, digest(out), ev, len(bad), "rebound")
