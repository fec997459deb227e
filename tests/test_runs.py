"""Run directories: never shared, configs written as plain data, no empty git/ directory."""

from __future__ import annotations

import yaml

from legged_badminton.utils.runs import discard_if_unused, new_run_dir
from legged_badminton.utils.serialize import to_plain, to_yaml


def test_two_runs_in_the_same_second_get_their_own_directories(tmp_path, monkeypatch):
    import legged_badminton.utils.runs as runs

    class FixedClock:
        @staticmethod
        def now():
            import datetime

            return datetime.datetime(2026, 1, 2, 3, 4, 5)

    monkeypatch.setattr(runs, "datetime", FixedClock)
    a, b, c = (new_run_dir(tmp_path, "exp", "same") for _ in range(3))
    assert [d.name for d in (a, b, c)] == ["2026-01-02_03-04-05_same", "2026-01-02_03-04-05_same-2",
                                           "2026-01-02_03-04-05_same-3"]
    assert all(d.is_dir() for d in (a, b, c))


def test_unused_run_directory_is_removed_but_one_with_results_is_kept(tmp_path):
    empty, used = new_run_dir(tmp_path, "exp", "a"), new_run_dir(tmp_path, "exp", "b")
    (empty / "params").mkdir()
    (used / "events.out.tfevents.1.host").write_bytes(b"x")
    assert discard_if_unused(empty) and not empty.exists()
    assert not discard_if_unused(used) and used.exists()


def test_configs_serialize_functions_by_name():
    from legged_badminton.envs import get_task

    spec = get_task("anymal_badminton")
    env = yaml.safe_load(to_yaml(spec.env_cfg()))
    assert env["observations"]["policy"]["terms"]["joint_pos"]["func"] == "legged_badminton.envs.base.mdp:joint_pos_rel"
    assert env["constraints"]["arm_current"]["func"].startswith("legged_badminton.")
    assert to_plain((1, float("nan"), {"k": len})) == [1, "nan", {"k": "builtins:len"}]
    train = yaml.safe_load(to_yaml(spec.train_cfg()))
    assert train["algorithm"]["class_name"] == "legged_badminton.algorithms.n_p3o:NP3O"


def test_logger_keeps_no_empty_git_directory_outside_a_checkout(tmp_path, monkeypatch):
    from legged_badminton.rl import logger as run_logger

    monkeypatch.setattr(run_logger, "in_git_repo", lambda path: False)  # as when installed from a wheel
    log = run_logger.RunLogger(log_dir=str(tmp_path), cfg={"algorithm": {}, "num_steps_per_env": 1}, env_cfg=None,
                               num_envs=2, is_distributed=False, gpu_world_size=1, gpu_global_rank=0, device="cpu")
    log.git_status_repos.append("/not/a/repo")  # what add_git_repo_to_log does, filtered again at writing time
    assert log._store_code_state() == [] and not (tmp_path / "git").exists()
