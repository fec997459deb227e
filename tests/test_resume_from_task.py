"""train.py --resume --resume_from_task OTHER: a task (e.g. a reward variant) continues from another task's checkpoint
with the same networks; on the task-free point-mass tasks (tests/pm_task.py)."""

import dataclasses

import pytest
import torch
from pm_task import PMEnv, pm_env_cfg, pm_np3o_train_cfg, register_tasks

VARIANT = "pm_np3o_variant"


def _variant_train_cfg():
    return dataclasses.replace(pm_np3o_train_cfg(), experiment_name="pm_variant")


@pytest.fixture(scope="module", autouse=True)
def tasks():
    from legged_badminton.envs import register, registered_tasks

    register_tasks()
    if VARIANT not in registered_tasks():
        register(VARIANT, PMEnv, pm_env_cfg, _variant_train_cfg)


def _train(logs, *args):
    from legged_badminton.train import main as train_main

    return train_main(["--device", "cpu", "--max_iterations", "1", "--logs_root", str(logs), *args])


def test_a_variant_continues_from_the_other_tasks_checkpoint(tmp_path):
    logs = tmp_path / "logs"
    _train(logs, "--task", "pm_np3o")
    (source,) = (logs / "pm").glob("*/model_0.pt")
    _train(logs, "--task", VARIANT, "--resume", "--resume_from_task", "pm_np3o")
    (ckpt_path,) = (logs / "pm_variant").glob("*/model_1.pt")  # iteration 1: continued, not restarted at 0
    ckpt, first = (torch.load(p, weights_only=False) for p in (ckpt_path, source))
    assert ckpt["infos"]["task"] == VARIANT and first["infos"]["task"] == "pm_np3o"
    assert f"resumed_from: {source}" in (ckpt_path.parent / "run.yaml").read_text()  # the run records its source


CASES = [
    (["--task", VARIANT, "--resume_from_task", "pm_np3o"],
     "--resume_from_task pm_np3o: chooses the task to resume from, but --resume is not set"),
    (["--task", VARIANT, "--resume", "--resume_from_task", "nope"], "unknown task 'nope'; registered tasks: "),
    (["--task", VARIANT, "--resume", "--resume_from_task", "pm_np3o"], "--resume_from_task: no runs of experiment 'pm'"),
]


@pytest.mark.parametrize("args, message", CASES, ids=["no --resume", "unknown task", "no runs"])
def test_bad_resume_from_task_is_one_line_exit_2(tmp_path, capsys, args, message):
    from legged_badminton.train import main as train_main
    from legged_badminton.utils.cli import run_cli

    logs = tmp_path / "logs"
    code = run_cli(train_main, ["--device", "cpu", "--max_iterations", "1", "--logs_root", str(logs), *args])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and message in err[-1], err
    assert not (logs / "pm_variant").exists() or not any((logs / "pm_variant").iterdir())
