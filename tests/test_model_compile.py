"""TrainCfg.model_compile: the actor and critics wrapped by torch.compile (rsl-rl's torch_compile_mode), off by
default; the CUDA-graph modes rsl-rl rejects are a config error naming the field. The compiled forward itself is not
run here (Inductor's code generation costs minutes on a CPU); benchmarks/bench_train.py --model_compile times it."""

import contextlib
import dataclasses
import io

import pytest
import torch
from pm_task import PMEnv, pm_env_cfg, pm_np3o_train_cfg, pm_ppo_train_cfg

from legged_badminton.errors import ConfigError


def _alg(train_cfg):
    from legged_badminton.rl.loading import build_runner

    with contextlib.redirect_stdout(io.StringIO()):
        return build_runner(PMEnv(pm_env_cfg()), "pm", train_cfg, "cpu").alg


def _compiled(module) -> bool:
    return isinstance(module, torch._dynamo.eval_frame.OptimizedModule)


@pytest.mark.parametrize("make", [pm_np3o_train_cfg, pm_ppo_train_cfg], ids=["np3o", "ppo"])
def test_models_are_compiled_only_when_asked(make):
    plain = _alg(make())
    assert make().to_rsl_rl()["torch_compile_mode"] is None
    assert not _compiled(plain.actor) and not _compiled(plain.critic)
    alg = _alg(dataclasses.replace(make(), model_compile="default"))
    models = [alg.actor, alg.critic] + ([alg.cost_critic] if hasattr(alg, "cost_critic") else [])
    assert all(_compiled(m) for m in models)
    assert not _compiled(alg._raw_actor)  # checkpoints save the raw modules


def test_a_cuda_graph_mode_is_a_config_error():
    with pytest.raises(ConfigError, match=r"train.model_compile: expected one of \[None, 'default', "
                                          r"'max-autotune-no-cudagraphs'\], got 'reduce-overhead'"):
        dataclasses.replace(pm_ppo_train_cfg(), model_compile="reduce-overhead")


def test_the_train_flag_sets_it():
    from legged_badminton.utils.cli import build_cfgs, make_parser

    args = make_parser("t").parse_args(["--task", "anymal_reach", "--device", "cpu", "--model_compile", "default"])
    assert build_cfgs(args)[2].model_compile == "default"
    args = make_parser("t").parse_args(["--task", "anymal_reach", "--device", "cpu"])
    assert build_cfgs(args)[2].model_compile is None
