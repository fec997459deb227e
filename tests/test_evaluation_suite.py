"""The paper suite end to end on the CPU (2 envs, untrained policies, a 2-cell grid, short trials): every figure
produces well-formed metrics and a PNG; the commands' evaluation API places the nominal flight where asked; bad
input is one line and exit code 2, before anything is computed."""

import json
import math

import numpy as np
import pytest
import torch

from legged_badminton.evaluation import cli
from legged_badminton.evaluation.suite import FIGURES
from legged_badminton.utils.cli import run_cli

TINY = ["--task", "anymal_badminton", "--suite", "paper", "--device", "cpu", "--num_envs", "2",
        "--grid_x", "0:0.5", "--grid_y", "0:0", "--trials_per_cell", "1", "--speeds", "4,12", "--sweep_trials", "1",
        "--swing_time", "0.1", "--tail", "0.01", "--pre", "0.05", "--value_envs", "2", "--value_steps", "6",
        "--pool_trajectories", "64", "--no_progress"]


def _strict(path):
    def no_constant(c):
        raise ValueError(f"non-standard JSON constant {c}")

    return json.loads(path.read_text(), parse_constant=no_constant)


@pytest.fixture(scope="module")
def suite(tmp_path_factory):
    out = tmp_path_factory.mktemp("suite")
    # fov_reward's env differs from ours only by a reward: gt_perception and ppo_penalty cover the baselines' paths
    cli.main(TINY + ["--untrained", "--policies", "main,gt_perception,ppo_penalty", "--out", str(out)])
    return out, _strict(out / "paper_suite.json")


def test_every_figure_has_metrics_and_a_png_labelled_untrained(suite):
    out, res = suite
    assert set(res["figures"]) == set(FIGURES)
    for name, fig in res["figures"].items():
        png = out / fig["png"]
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", name
    assert sorted(res["untrained"]) == ["gt_perception", "main", "ppo_penalty"]
    assert all("[UNTRAINED]" in p["label"] and p["checkpoint"] is None for p in res["policies"].values())
    assert not any(p.name.startswith(".") for p in out.iterdir())  # no temporary file left behind


def test_counts_and_costs_are_reported(suite):
    _, res = suite
    pr = res["protocol"]
    assert pr["cells"] == 2 and pr["grid_trials_per_cell"] == 1 and pr["sweep_trials_per_speed"] == 1
    assert pr["swing_step"] == 10 and pr["steps_per_trial"] == 11
    assert pr["nominal_launch"] == {"p0": [6.5, 0.0, 1.0], "v0": [-16.0, 0.0, 12.0], "L": pytest.approx(4.1)}
    runs = res["runs"]
    assert set(runs) == {"main/grid/ground_truth", "main/grid/native", "main/sweep/ground_truth", "main/value/native",
                         "gt_perception/grid/native", "ppo_penalty/grid/native"}
    assert runs["main/grid/native"] == {**runs["main/grid/native"], "trials": 2, "env_steps": 22, "rounds": 1}
    assert res["totals"]["env_steps"] == sum(r["env_steps"] for r in runs.values())


def test_the_landing_grid_is_recorded(suite):
    _, res = suite
    pr = res["protocol"]
    assert pr["grid_of"] == "landing" and pr["grid"]["cell_is"] == "landing location"
    assert pr["grid"]["interception_minus_cell_xy_m"] == pytest.approx([0.758, 0.0], abs=2e-3)
    assert pr["grid"]["cells_intercepted_beyond_net"] == 0 and pr["grid"]["cells_skipped"] == 0
    (off,) = res["runs"]["main/grid/native"]["offsets"]
    assert res["runs"]["main/grid/native"]["grid_of"] == "landing"
    assert off["interception_minus_point_xy_m"] == pytest.approx(pr["grid"]["interception_minus_cell_xy_m"], abs=1e-4)
    assert res["runs"]["main/sweep/ground_truth"]["grid_of"] == "interception"  # Fig. 3C: targets at the centre
    f = res["figures"]
    assert f["fig3a"]["grid_of"] == f["fig4ab"]["grid_of"] == f["fig3b"]["grid_of"] == "landing"
    for run in f["fig3b"]["runs"].values():  # by landing distance; the interception points lie 0.76 m ahead
        assert [r["interception_distance_m"] for r in run["longitudinal"]] == pytest.approx([0.758, 1.258], abs=2e-3)


def test_fig3_metrics(suite):
    _, res = suite
    f = res["figures"]
    for level in ("level_I", "level_II"):
        cells = f["fig3a"][level]["cells"]
        assert [(c["x"], c["y"], c["n"]) for c in cells] == [(0.0, 0.0, 1), (0.5, 0.0, 1)]
        assert all(0.0 <= c["rate"] <= 1.0 and c["ci95"][0] <= c["rate"] <= c["ci95"][1] for c in cells)
        assert all(c["error_mean_m"] is None or c["error_mean_m"] >= 0.0 for c in cells)
        assert level == "level_II" or all(c["error_mean_m"] is not None for c in cells)  # Level I: always measured
    for run in f["fig3b"]["runs"].values():
        assert [r["distance_m"] for r in run["longitudinal"]] == [0.0, 0.5] and run["lateral"][0]["distance_m"] == 0
    speeds = f["fig3c"]["per_speed"]
    assert [s["commanded_mps"] for s in speeds] == [4.0, 12.0]
    assert all(s["executed_mps"]["mean"] >= 0 or s["falls"] for s in speeds)
    assert f["fig3c"]["height_above_base_m"] == pytest.approx(1.3)
    for s in f["fig3d"]["per_speed"]:
        t = s["closest_time_rel_T_s"]["mean"]
        assert t is None or -0.05 - 1e-6 <= t <= 0.01 + 1e-6
    d = f["deflection"]["runs"]
    assert len(d) == 2 and all(v["n"] + v["n_missing"] >= 1 for v in d.values())


def test_fig4_metrics(suite):
    _, res = suite
    f = res["figures"]
    assert len(f["fig4ab"]["policies"]) == 2  # ours and gt_perception (fov_reward not given)
    assert sum(f["fig4ab"]["regions"]["cells"].values()) == 2
    for m in f["fig4ab"]["policies"].values():
        assert set(m["regions"]) == {"a", "b", "c"} and len(m["cells"]) == 2
        assert 0.0 <= m["overall"]["no_estimate_rate"] <= 1.0
    for m in f["fig4c"]["policies"].values():
        # the landing grid (the default): the centre cell's shuttle is intercepted ~0.76 m ahead of the robot's
        # start, so no target is at zero distance (an interception grid excludes the centre cell, as the paper does)
        assert m["excluded_zero_distance"] == 0
        phi = m["phi_per_target_distance_W_per_m"]
        assert phi["n"] + phi["n_missing"] == 2 and phi["n"] <= 2
        assert m["phi_per_racket_travel_W_per_m"]["n"] + m["phi_per_racket_travel_W_per_m"]["n_missing"] == 2


def test_fig7_metrics(suite):
    _, res = suite
    f = res["figures"]
    (m7c,) = f["fig7c"]["policies"].values()
    assert m7c["steps"] == 6 and m7c["envs"] == 2 and m7c["gamma"] == 0.995
    assert m7c["first_episode"]["n"] >= 2
    assert len(f["fig7d"]["policies"]) == 2
    for m in f["fig7d"]["policies"].values():
        assert m["limit_A"] == 8.0 and m["per_step_A"]["n"] > 0 and 0.0 <= m["step_violation_rate"]["rate"] <= 1.0
    for m in f["fig7ef"]["policies"].values():
        assert len(m["arm_joint_velocity"]) == 6 and len(m["leg_joint_torque"]) == 12
    assert f["fig7ab"]["available"] is False  # untrained: no training logs


# ------------------------------------------------------------------------------------------------ scenario API
@pytest.fixture(scope="module")
def trial_env():
    from legged_badminton.envs import get_task
    from legged_badminton.evaluation.protocol import SuiteProtocol, trial_env_cfg

    protocol = SuiteProtocol(num_envs=2, swing_time=0.2, tail=0.0, pre=0.1, pool_trajectories=64)
    spec = get_task("anymal_badminton")
    env = spec.env_class(trial_env_cfg(spec.env_cfg(), protocol, "ground_truth"), device="cpu")
    yield env, protocol
    env.close()


def test_set_scenario_places_the_nominal_flight_on_the_cell_at_T(trial_env):
    from legged_badminton.evaluation.protocol import nominal_swing_params
    from legged_badminton.evaluation.rollout import add_nominal_trajectory, nominal_crossing_xy

    env, protocol = trial_env
    swing, shuttle = env.command("swing"), env.command("shuttle")
    idx = add_nominal_trajectory(env)
    assert idx == len(shuttle.pool) - 1
    cells = torch.tensor([[0.0, 0.0], [-1.5, 1.0]])
    height = torch.tensor([1.25, 1.3])
    params = torch.tensor([nominal_swing_params(env.cfg.commands["swing"].rules)] * 2)
    params[1, 0] = 19.0
    env.reset_idx(torch.arange(2))
    shift = cells - nominal_crossing_xy(env, idx, swing.base_height + height)
    t_step = 20
    swing.set_scenario(torch.ones(2, dtype=torch.bool), torch.full((2,), t_step), height, params,
                       torch.full((2,), idx), shift)
    env._compute_observations()
    # heights are absolute (the task's convention: the swing height is above the nominal base, not the local floor)
    target = swing.cur.pos - env.env_origins * torch.tensor([1.0, 1.0, 0.0])
    torch.testing.assert_close(target[:, :2], cells, atol=1e-4, rtol=0)
    torch.testing.assert_close(target[:, 2], swing.base_height + height, atol=1e-4, rtol=0)
    torch.testing.assert_close(torch.linalg.vector_norm(swing.cur.vel, dim=-1), params[:, 0])
    assert bool(shuttle.cur.t_launch.lt(0).all())  # T (0.2 s) is shorter than the flight: launched before the reset
    assert bool(swing.obs_valid.all())  # ground truth: the command is visible once launched
    track = shuttle.cur.clone()  # the swing step promotes the next shuttle into this track (in place)
    for k in range(t_step):
        env.step(torch.zeros(2, env.num_actions))
        assert bool(swing.swing_event.all()) == (k + 1 == t_step)
    p = shuttle.pool.lookup(track, swing.time)[0]  # the true shuttle at T is at the target
    torch.testing.assert_close(p - env.env_origins * torch.tensor([1.0, 1.0, 0.0]), target, atol=2e-3, rtol=0)
    assert swing.swing_results()["target_pos"].shape == (2, 3)


def test_filter_error_swing_command_records_the_filters_error_under_ground_truth(trial_env):
    env, _ = trial_env
    swing, shuttle = env.command("swing"), env.command("shuttle")
    est = shuttle.perception.estimate
    assert shuttle.estimate() is None  # the command is the ground truth ...
    est.valid = torch.tensor([True, False])
    est.point_at_T = swing.cur.pos + torch.tensor([[0.3, 0.4, 0.0], [0.0, 0.0, 0.0]])
    err = swing._perception_error()  # ... yet the suite records the filter's error
    assert err[0].item() == pytest.approx(0.5) and math.isinf(err[1].item())


def test_add_trajectories_rejects_another_sampling(trial_env):
    from legged_badminton.errors import ConfigError
    from legged_badminton.perception import TrajectoryPool, TrajectoryPoolConfig

    env, _ = trial_env
    other = TrajectoryPool.generate(TrajectoryPoolConfig(num_trajectories=1, dt=0.02))
    with pytest.raises(ConfigError, match="add_trajectories"):
        env.command("shuttle").add_trajectories(other)


# ------------------------------------------------------------------------------------------------ bad input
@pytest.mark.parametrize("extra, message", [
    (["--scenarios", "fig3a,fig9"], "--scenarios: unknown ['fig9']"),
    (["--policies", "main,best_policy"], "--policies: unknown policy 'best_policy'"),
    (["--policies", "fov_reward"], "'fov_reward' has no run"),
    (["--load_run", "no_such_run"], "--load_run"),
    (["--suite", "figures"], "--suite: unknown suite 'figures'"),
    (["--task", "anymal_reach", "--untrained"], "needs a badminton task"),
    (["--trials_per_cell", "0", "--untrained"], "--trials_per_cell"),
    (["--swing_height", "5.0", "--untrained"], "--swing_height: the nominal flight"),
    (["--grid_x", "3:-3", "--untrained"], "--grid_x"),
])
def test_bad_input_is_one_line_and_exit_2(tmp_path, capsys, extra, message):
    out = tmp_path / "out"
    # argparse keeps the last value of a repeated option: ``extra`` overrides TINY
    argv = TINY + ["--out", str(out), "--logs_root", str(tmp_path / "logs")] + extra
    assert run_cli(cli.main, argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and message in err, err
    assert not out.exists() or not any(out.iterdir())  # nothing computed, nothing written


def test_bad_out_is_refused_before_anything_runs(tmp_path, capsys):
    f = tmp_path / "a_file"
    f.write_text("x")
    assert run_cli(cli.main, TINY + ["--untrained", "--out", str(f)]) == 2
    assert "--out" in capsys.readouterr().err and f.read_text() == "x"


def test_evaluate_dispatches_the_suite(tmp_path, capsys):
    from legged_badminton import evaluate

    argv = TINY + ["--untrained", "--out", str(tmp_path), "--scenarios", "nope"]
    assert run_cli(evaluate.main, argv) == 2
    assert "--scenarios" in capsys.readouterr().err


def test_tiny_plan_counts_match_the_protocol():
    """The step counting that the docs' GPU estimate rests on: defaults at 4096 envs."""
    from legged_badminton.evaluation.policies import PolicySpec
    from legged_badminton.evaluation.protocol import SuiteProtocol
    from legged_badminton.evaluation.suite import Plan

    specs = {n: PolicySpec(n, t, None) for n, t in (("main", "anymal_badminton"),
                                                    ("fov_reward", "anymal_badminton_fov_reward"),
                                                    ("gt_perception", "anymal_badminton_gt_perception"),
                                                    ("ppo_penalty", "anymal_badminton_ppo_penalty"))}
    plan = Plan(specs, FIGURES, SuiteProtocol())
    assert len(plan.grid) == 143 * 114 and len(plan.sweep) == 18 * 227
    calls = {k.label: plan.calls(k) for k in plan.runs}
    assert calls["main/grid/native"] == 4 * 225 and calls["main/sweep/ground_truth"] == 225
    assert calls["main/value/native"] == 1500
    assert sum(calls.values()) == 5 * 900 + 225 + 1500
    assert sum(plan.env_steps(k) for k in plan.runs) == (5 * 900 + 225) * 4096 + 1500 * 512
    assert np.isclose(plan.params[0], 11.5)


# ------------------------------------------------------------------------------------------------ checkpoints
@pytest.fixture(scope="module")
def trained_run(tmp_path_factory):
    """One N-P3O iteration of anymal_badminton saved as logs/anymal_badminton/run1/model_0.pt."""
    import dataclasses

    from rsl_rl.runners import OnPolicyRunner

    from legged_badminton.envs import get_task

    root = tmp_path_factory.mktemp("logs")
    spec = get_task("anymal_badminton")
    cfg = spec.env_cfg()
    cfg.num_envs = 2
    sh = cfg.commands["shuttle"]
    cfg.commands["shuttle"] = dataclasses.replace(sh, pool=dataclasses.replace(sh.pool, num_trajectories=64))
    train = spec.train_cfg()
    train.num_steps_per_env = 2
    env = spec.env_class(cfg, device="cpu")
    OnPolicyRunner(env, train.to_rsl_rl(), str(root / "anymal_badminton" / "run1"), device="cpu").learn(1)
    return root


def test_suite_loads_a_checkpoint_by_run_name(trained_run, tmp_path):
    out = tmp_path / "out"
    res = cli.main(TINY + ["--logs_root", str(trained_run), "--load_run", "run1", "--scenarios", "fig3c,fig7ab",
                           "--out", str(out)])
    main = res["policies"]["main"]
    assert main["checkpoint"].endswith("anymal_badminton/run1/model_0.pt") and not main["untrained"]
    assert "[UNTRAINED]" not in main["label"] and res["untrained"] == []
    assert set(res["figures"]) == {"fig3c", "fig7ab"} and set(res["runs"]) == {"main/sweep/ground_truth"}
    run_dir = str(trained_run / "anymal_badminton" / "run1")
    assert res["figures"]["fig7ab"]["policies"][main["label"]]["runs"] == [run_dir]


def test_a_checkpoint_of_another_task_is_one_line(trained_run, tmp_path, capsys):
    run = trained_run / "anymal_badminton" / "run1" / "model_0.pt"
    argv = TINY + ["--untrained", "--policies", f"critic_no_enhanced={run}", "--scenarios", "fig7c",
                   "--out", str(tmp_path)]
    assert run_cli(cli.main, argv) == 2
    err = capsys.readouterr().err.strip()
    assert "critic_no_enhanced" in err and "does not fit task" in err and len(err.splitlines()) == 1
