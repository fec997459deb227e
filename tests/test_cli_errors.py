"""The one-line-and-exit-2 contract of train, play, evaluate and the perception CLI, config validation naming the
field, and the snake_case / kebab-case flag spellings. Every bad input here fails before an env is built."""

from __future__ import annotations

import contextlib
import io
import math
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch

from pm_task import pm_env_cfg, pm_ppo_train_cfg, register_tasks, PMEnv

from legged_badminton.errors import ConfigError
from legged_badminton.rl.config import AlgorithmCfg, TrainCfg


@pytest.fixture
def no_env(monkeypatch):
    """Any env construction fails the test: bad input must be reported before that work starts."""
    from legged_badminton.envs import LeggedEnv

    def refuse(self, *a, **k):
        raise AssertionError("an env was built for a bad input")

    monkeypatch.setattr(LeggedEnv, "__init__", refuse)
    monkeypatch.setattr(PMEnv, "__init__", refuse)


def _run(cli, argv):
    """(exit code, stderr lines) of a CLI entry point; argparse's errors exit through SystemExit as a script would."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = cli(argv)
        except SystemExit as e:
            code = e.code
    return code, err.getvalue().strip().splitlines()


def _train_cli():
    from legged_badminton.train import cli

    return cli


TRAIN_CASES = [
    (["--task", "nope"], "unknown task 'nope'; registered tasks: "),
    (["--seed", "-1"], "argument --seed: expected an integer seed in [0, 4294967296), got -1"),
    (["--seed", str(2**32)], "argument --seed: expected an integer seed in [0, 4294967296), got 4294967296"),
    (["--num_envs", "0"], "argument --num_envs: expected an integer >= 1, got 0"),
    (["--num-envs", "abc"], "argument --num_envs: expected an integer, got 'abc'"),
    (["--max_iterations", "-1"], "argument --max_iterations: expected an integer >= 0, got -1"),
    (["--device", "tpu"], "--device: expected 'cpu', 'cuda' or 'cuda:N', got 'tpu'"),
    (["--load_run", "some_run"], "--load_run/--checkpoint choose the checkpoint to resume from, but --resume is not set"),
    (["--checkpoint", "3"], "--load_run/--checkpoint choose the checkpoint to resume from, but --resume is not set"),
    (["--resume"], "--resume: no runs of experiment 'anymal_reach' under"),
    (["--distributed"], "--distributed: WORLD_SIZE, RANK and LOCAL_RANK are not set; launch with torchrun"),
    (["--bogus"], "unrecognized arguments: --bogus"),
]


@pytest.mark.parametrize("args, message", TRAIN_CASES, ids=[" ".join(a) for a, _ in TRAIN_CASES])
def test_train_bad_input_is_one_line_exit_2_and_leaves_nothing(tmp_path, no_env, args, message):
    logs = tmp_path / "logs"
    argv = ["--task", "anymal_reach", "--device", "cpu", "--logs_root", str(logs), *args]
    code, err = _run(_train_cli(), argv)
    assert code == 2 and len(err) == 1 and message in err[0], err
    assert not logs.exists()


def test_train_without_cuda_names_the_device(tmp_path, no_env):
    if torch.cuda.is_available():
        pytest.skip("CUDA is available here")
    code, err = _run(_train_cli(), ["--task", "anymal_reach", "--device", "cuda", "--logs_root", str(tmp_path)])
    assert code == 2 and err == ["error: --device: 'cuda' requested but CUDA is not available on this machine"]


def test_train_logs_root_that_cannot_hold_runs_fails_first(tmp_path, no_env):
    blocker = tmp_path / "file"
    blocker.write_text("")
    code, err = _run(_train_cli(), ["--task", "anymal_reach", "--device", "cpu", "--logs_root", str(blocker / "x")])
    assert code == 2 and len(err) == 1 and "--logs_root" in err[0] and "is not a directory" in err[0]


def test_play_and_evaluate_without_runs_name_the_experiment(tmp_path, no_env):
    from legged_badminton.evaluate import cli as evaluate_cli
    from legged_badminton.play import cli as play_cli

    for cli in (play_cli, evaluate_cli):
        code, err = _run(cli, ["--task", "anymal_reach", "--device", "cpu", "--logs_root", str(tmp_path)])
        assert code == 2 and len(err) == 1
        assert "no runs of experiment 'anymal_reach'" in err[0] and "train one first" in err[0]
        assert "--load_run" not in err[0]
    (tmp_path / "anymal_reach" / "r1").mkdir(parents=True)
    code, err = _run(play_cli, ["--task", "anymal_reach", "--device", "cpu", "--logs_root", str(tmp_path),
                                "--load_run", "nope"])
    assert code == 2 and "--load_run: run 'nope' not found" in err[0] and "(runs there: r1)" in err[0]
    code, err = _run(play_cli, ["--task", "anymal_reach", "--resume"])  # a training flag: not accepted silently
    assert code == 2 and err == ["play.py: error: unrecognized arguments: --resume (see --help)"]


def test_evaluate_checks_out_before_evaluating(tmp_path, no_env):
    from legged_badminton.evaluate import cli as evaluate_cli

    code, err = _run(evaluate_cli, ["--task", "anymal_reach", "--device", "cpu", "--logs_root", str(tmp_path),
                                    "--out", str(tmp_path / "missing" / "m.json")])
    assert code == 2 and len(err) == 1 and "--out" in err[0] and "does not exist" in err[0]
    code, err = _run(evaluate_cli, ["--task", "anymal_reach", "--steps", "0"])
    assert code == 2 and "argument --steps: expected an integer >= 1, got 0" in err[0]


def test_bad_train_config_names_the_field_before_the_env(tmp_path, no_env):
    from legged_badminton.envs import register, registered_tasks

    def bad():
        cfg = pm_ppo_train_cfg()
        cfg.save_interval = 0  # bypasses __post_init__, as an edited task file would at runtime
        return cfg

    if "pm_bad_save" not in registered_tasks():
        register("pm_bad_save", PMEnv, pm_env_cfg, bad)
    code, err = _run(_train_cli(), ["--task", "pm_bad_save", "--device", "cpu", "--logs_root", str(tmp_path)])
    assert code == 2 and err == ["error: train.save_interval: expected an integer >= 1, got 0"]


def _bad(**changes):
    def edit(cfg: TrainCfg):
        for key, value in changes.items():
            target = cfg.algorithm if key.startswith("alg_") else cfg
            setattr(target, key.removeprefix("alg_"), value)

    return edit


CONFIG_CASES = [
    (_bad(save_interval=0), "train.save_interval: expected an integer >= 1, got 0"),
    (_bad(seed=-1), "train.seed: expected an integer in [0, 4294967296), got -1"),
    (_bad(alg_learning_rate=-1e-3), "train.algorithm.learning_rate: expected a finite number in (0.0, inf), got -0.001"),
    (_bad(alg_learning_rate=math.nan), "train.algorithm.learning_rate: expected a finite number"),
    (_bad(alg_class_name="legged_badminton.rl.ppo:PPOO"), "train.algorithm.class_name: cannot resolve"),
    (_bad(alg_class_name="legged_badminton.rl.nope:PPO"), "train.algorithm.class_name: cannot resolve"),
    (_bad(logger="tensorbord"), "train.logger: expected one of ['tensorboard', 'wandb', 'neptune']"),
    (_bad(activation="relU2"), "train.activation: expected one of"),
    (_bad(alg_optimizer="adamm"), "train.algorithm.optimizer: expected one of"),
    (_bad(alg_schedule="cosine"), "train.algorithm.schedule: expected one of ['adaptive', 'fixed']"),
    (_bad(alg_gamma=1.5), "train.algorithm.gamma"),
    (_bad(alg_num_mini_batches=0), "train.algorithm.num_mini_batches: expected an integer >= 1"),
    (_bad(alg_extra={"kappa_shedule": "adaptive"}), "train.algorithm.extra['kappa_shedule']: not an option of"),
    (_bad(alg_class_name="PPO"), "train.entropy_coef_decay: PPO has no entropy decay"),
    (_bad(experiment_name="a/b"), "train.experiment_name: expected a directory name"),
    (_bad(actor_hidden_dims=(64, 0)), "train.actor_hidden_dims: expected a non-empty list of positive integers"),
]


@pytest.mark.parametrize("edit, message", CONFIG_CASES, ids=[m.split(":")[0] + str(i) for i, (_, m) in
                                                             enumerate(CONFIG_CASES)])
def test_train_config_validation_names_the_field(edit, message):
    cfg = TrainCfg()
    edit(cfg)
    with pytest.raises(ConfigError) as e:
        cfg.validate()
    assert message in str(e.value) and "\n" not in str(e.value)


def test_np3o_options_are_accepted_and_rollout_size_is_checked():
    alg = AlgorithmCfg(class_name="legged_badminton.algorithms.n_p3o:NP3O", extra={"kappa_schedule": "adaptive",
                                                                                 "constraints": ["arm_current"]})
    TrainCfg(algorithm=alg).validate()
    cfg = TrainCfg(num_steps_per_env=2, algorithm=AlgorithmCfg(num_mini_batches=8))
    with pytest.raises(ConfigError, match=r"num_mini_batches: expected <= num_envs x num_steps_per_env = 6, got 8"):
        cfg.check_rollout(3)


def test_every_flag_has_a_kebab_spelling_and_help_shows_snake_case():
    from legged_badminton.utils.cli import build_cfgs, make_parser

    p = make_parser("t")
    snake = p.parse_args(["--task", "anymal_reach", "--num_envs", "3", "--max_iterations", "2", "--load_run", "r",
                          "--experiment_name", "e", "--run_name", "n", "--logs_root", "/x"])
    kebab = p.parse_args(["--task", "anymal_reach", "--num-envs", "3", "--max-iterations", "2", "--load-run", "r",
                          "--experiment-name", "e", "--run-name", "n", "--logs-root", "/x"])
    assert vars(snake) == vars(kebab)
    text = p.format_help()
    assert "--num_envs" in text and "--num-envs" not in text and "--headless" not in text
    _, env_cfg, train_cfg, _ = build_cfgs(p.parse_args(["--task", "anymal_reach", "--device", "cpu", "--num-envs", "3"]))
    assert env_cfg.num_envs == 3


def test_headless_is_accepted_with_a_note(tmp_path):
    register_tasks()
    code, err = _run(_train_cli(), ["--task", "pm_ppo", "--device", "cpu", "--max_iterations", "0", "--headless",
                                    "--logs_root", str(tmp_path)])
    assert code == 0 and any("--headless is ignored" in line for line in err)


# ------------------------------------------------------------------------------------------------ perception CLI
@pytest.fixture(scope="module")
def calibration(tmp_path_factory):
    from legged_badminton.perception.__main__ import main

    d = tmp_path_factory.mktemp("calib")
    assert main(["make-calibration", "--out", str(d / "r.npz"), "--duration", "10"]) == 0
    return d / "r.npz"


def test_perception_fit_noise_rejects_malformed_files_in_one_line(tmp_path, calibration):
    from legged_badminton.perception.__main__ import main

    rec = dict(np.load(calibration))
    (tmp_path / "zero.npz").write_bytes(b"")
    data = calibration.read_bytes()
    (tmp_path / "trunc.npz").write_bytes(data[: len(data) // 2])
    np.save(tmp_path / "arr.npy", rec["t"])
    shutil.copy(tmp_path / "arr.npy", tmp_path / "renamed.npz")
    np.savez(tmp_path / "str.npz", **{**rec, "t": rec["t"].astype(str)})
    np.savez(tmp_path / "inf.npz", **{**rec, "cam_pos": np.full_like(rec["cam_pos"], np.inf)})
    cases = {"zero": "empty file", "trunc": "not an .npz archive", "renamed": "not an .npz archive",
             "str": "field 't' expected numbers, got dtype <U", "inf": "field 'cam_pos' has non-finite values",
             "missing": "file not found"}
    for name, message in cases.items():
        code, err = _run(main, ["fit-noise", "--records", str(tmp_path / f"{name}.npz"), "--out",
                                str(tmp_path / "c.json")])
        assert code == 2 and len(err) == 1 and message in err[0], (name, err)
    assert not (tmp_path / "c.json").exists()


def test_perception_bad_values_and_outputs_fail_first(tmp_path, calibration):
    from legged_badminton.perception.__main__ import main

    for args, message in [
        (["make-calibration", "--out", str(tmp_path / "x.npz"), "--duration", "nan"], "expected a finite number"),
        (["make-calibration", "--out", str(tmp_path / "x.npz"), "--duration", "1"], "expected a number > 1.0"),
        (["make_calibration", "--out", str(tmp_path / "x.npz"), "--seed", "-1"], "expected an integer seed"),
        (["make-calibration", "--out", str(tmp_path / "x.json")], "expected a '.npz' file name"),
        (["plots", "--out-dir", str(tmp_path / "nodir")], "--out_dir"),
        (["fit-noise", "--records", str(calibration), "--out", str(tmp_path / "c.json"), "--plot",
          str(tmp_path / "nodir" / "p.png")], "--plot"),
    ]:
        code, err = _run(main, args)
        assert code == 2 and len(err) == 1 and message in err[0], (args, err)
    assert sorted(p.name for p in tmp_path.iterdir()) == []  # nothing written, not even the fit's .json


def test_perception_fit_with_plot_writes_both_atomically(tmp_path, calibration):
    from legged_badminton.perception.__main__ import main

    code, _ = _run(main, ["fit_noise", "--records", str(calibration), "--out", str(tmp_path / "c.json"),
                          "--plot", str(tmp_path / "c.png")])
    assert code == 0 and sorted(p.name for p in tmp_path.iterdir()) == ["c.json", "c.png"]
    assert Path(tmp_path / "c.png").read_bytes()[:4] == b"\x89PNG"


def test_console_scripts_resolve_to_cli_functions():
    import ast
    import importlib

    tree = ast.parse((Path(__file__).resolve().parents[1] / "setup.py").read_text())
    scripts = next(ast.literal_eval(node.value) for node in ast.walk(tree) if isinstance(node, ast.Assign)
                   and getattr(node.targets[0], "id", "") == "CONSOLE_SCRIPTS")
    names = {}
    for line in scripts:
        name, target = (part.strip() for part in line.split("="))
        module, func = target.split(":")
        names[name] = getattr(importlib.import_module(module), func)
    assert {"lb-train", "lb-play", "lb-evaluate", "lb-perception"} <= names.keys()
    code, err = _run(names["lb-train"], ["--task", "nope"])
    assert code == 2 and "unknown task 'nope'" in err[0]
