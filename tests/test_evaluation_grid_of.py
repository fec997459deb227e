"""What a grid cell of the paper suite is (``SuiteProtocol.grid_of``): the nominal flight's landing location (the
paper: "the initial positions were shifted such that the landing locations were distributed as in the figure") or
its interception point. The offset between the two comes from the nominal flight itself; the old behaviour is kept
exactly under "interception"; a bad value is one ConfigError naming the field."""

import dataclasses

import numpy as np
import pytest
import torch

from legged_badminton.envs import get_task
from legged_badminton.errors import ConfigError
from legged_badminton.evaluation.protocol import (SuiteProtocol, flight_crossing_xy, interception_xy,
                                                  landing_offset_xy, nominal_flight_pool)

BASE_H = 0.62  # anymal_badminton's nominal base height (robot.init_height)


@pytest.fixture(scope="module")
def pool():
    cfg = get_task("anymal_badminton").env_cfg()
    sw = cfg.commands["swing"]
    assert (cfg.robot.init_height if sw.base_height is None else sw.base_height) == pytest.approx(BASE_H)
    return nominal_flight_pool(cfg)


def _first_descent_xy(pos: np.ndarray, h: float) -> np.ndarray:
    """Independent check: linear interpolation between the stored samples bracketing the first descent through h."""
    z = pos[:, 2]
    k = next(i for i in range(len(z) - 1) if z[i] >= h > z[i + 1] and z[i + 1] < z[i])
    s = (z[k] - h) / (z[k] - z[k + 1])
    return pos[k, :2] + s * (pos[k + 1, :2] - pos[k, :2])


def test_the_offset_comes_from_the_nominal_flight_and_points_toward_the_net(pool):
    heights = torch.tensor([BASE_H + 1.0, BASE_H + 1.25, BASE_H + 1.5])
    off = landing_offset_xy(pool, 0, heights).double().numpy()
    pos = pool.pos[0].double().numpy()
    for h, o in zip(heights.tolist(), off):
        ref = _first_descent_xy(pos, h) - _first_descent_xy(pos, 0.0)
        np.testing.assert_allclose(o, ref, atol=2e-3)  # linear vs Hermite between 1 cm samples
    # the flight still moves toward -x (the robot's back line) as it descends: it crosses the swing height ahead of
    # (net-ward of) its landing point; nominal v0_y = 0: no lateral offset
    assert (off[:, 0] > 0).all() and np.abs(off[:, 1]).max() < 1e-6
    assert off[1, 0] == pytest.approx(0.758, abs=2e-3)  # the default swing height: 1.25 m above the base
    assert off[0, 0] < off[1, 0] < off[2, 0]  # a higher crossing is earlier, further from the landing point


def test_a_landing_cell_maps_to_its_interception_point(pool):
    cells = torch.tensor([[0.0, 0.0], [-1.5, 1.0], [3.0, -2.5]])
    h = torch.full((3,), BASE_H + 1.25)
    point = interception_xy(pool, 0, cells, h, "landing")
    torch.testing.assert_close(point, cells + landing_offset_xy(pool, 0, h), atol=1e-6, rtol=0)
    assert point[2, 0] > 3.35  # beyond the net: kept (a miss if the robot cannot reach), see suite.grid_trials
    # the flight shifted onto the point (the rollout's shift) lands on the cell
    shift = point - flight_crossing_xy(pool, 0, h)
    landing = flight_crossing_xy(pool, 0, torch.zeros(1)) + shift
    torch.testing.assert_close(landing, cells, atol=1e-5, rtol=0)


def test_interception_keeps_the_old_points_exactly(pool):
    from legged_badminton.evaluation.protocol import nominal_swing_params
    from legged_badminton.evaluation.suite import grid_trials

    cells = torch.tensor([[0.0, 0.0], [-1.5, 1.0]])
    assert interception_xy(pool, 0, cells, torch.full((2,), 1.87), "interception") is cells
    rules = get_task("anymal_badminton").env_cfg().commands["swing"].rules
    protocol = SuiteProtocol(num_envs=8, trials_per_cell=1, grid_x=(0.0, 0.5), grid_y=(0.0, 0.0))
    for kind in ("landing", "interception"):  # the trial set holds the cells either way; the rollout maps them
        t = grid_trials(dataclasses.replace(protocol, grid_of=kind), nominal_swing_params(rules))
        assert t.grid_of == kind and np.array_equal(t.point, np.repeat(protocol.cells(), 4, axis=0))


def test_the_env_places_a_landing_trial_on_its_interception_point_and_an_interception_trial_as_before():
    from legged_badminton.evaluation.protocol import nominal_swing_params, trial_env_cfg
    from legged_badminton.evaluation.rollout import (TrialSet, _start_round, add_nominal_trajectory,
                                                     nominal_crossing_xy)

    protocol = SuiteProtocol(num_envs=2, swing_time=0.2, tail=0.0, pre=0.1, pool_trajectories=16)
    spec = get_task("anymal_badminton")
    env = spec.env_class(trial_env_cfg(spec.env_cfg(), protocol, "ground_truth"), device="cpu")
    try:
        idx = add_nominal_trajectory(env)
        swing, shuttle = env.command("swing"), env.command("shuttle")
        cells = np.array([[0.0, 0.0], [-1.5, 1.0]])
        params = np.array([nominal_swing_params(env.cfg.commands["swing"].rules)] * 2)
        height = np.array([1.25, 1.25])
        h_abs = torch.full((2,), swing.base_height + 1.25)
        flat = torch.tensor([1.0, 1.0, 0.0])
        for kind in ("interception", "landing"):
            start = _start_round(env, TrialSet(cells, height, params, grid_of=kind), np.arange(2), 20, idx)
            target = (swing.cur.pos - env.env_origins * flat)[:, :2]
            cell = torch.as_tensor(cells, dtype=torch.float32)
            if kind == "interception":  # the old placement: the nominal crossing shifted onto the cell itself
                assert torch.equal(start["point"], cell)
                torch.testing.assert_close(target, cell, atol=1e-4, rtol=0)
                continue
            expect = cell + landing_offset_xy(shuttle.pool, idx, h_abs)
            torch.testing.assert_close(start["point"], expect, atol=1e-6, rtol=0)
            torch.testing.assert_close(target, expect, atol=1e-4, rtol=0)
            # the shuttle of the trial reaches the floor on the cell
            track = shuttle.cur
            t_floor, found = shuttle.pool.crossing_time(track.idx, torch.zeros(2))
            assert bool(found.all())
            p = shuttle.pool.lookup(track, track.t_launch + t_floor)[0] - env.env_origins * flat
            torch.testing.assert_close(p[:, :2], cell, atol=2e-3, rtol=0)
            torch.testing.assert_close(p[:, 2], torch.zeros(2), atol=2e-3, rtol=0)
            assert torch.allclose(start["point"] - nominal_crossing_xy(env, idx, h_abs),
                                  cell - flight_crossing_xy(shuttle.pool, idx, torch.zeros(2)), atol=1e-5)
    finally:
        env.close()


def test_a_flight_stored_short_of_the_floor_is_a_clear_error(pool):
    from legged_badminton.perception import TrajectoryPool

    short = TrajectoryPool.generate(dataclasses.replace(pool.config, max_duration=1.3))  # lands at ~1.51 s
    h = torch.tensor([BASE_H + 1.25])
    assert landing_offset_xy(pool, 0, h).shape == (1, 2)
    with pytest.raises(ConfigError, match="before it reaches the floor.*max_duration"):
        landing_offset_xy(short, 0, h)
    assert interception_xy(short, 0, torch.zeros(1, 2), h, "interception").shape == (1, 2)  # needs no landing


def test_bad_grid_of_is_a_config_error_naming_the_field(tmp_path, capsys):
    from legged_badminton.evaluation import cli
    from legged_badminton.evaluation.rollout import TrialSet
    from legged_badminton.utils.cli import run_cli

    with pytest.raises(ConfigError) as e:
        SuiteProtocol(grid_of="floor").validate()
    assert str(e.value) == "--grid_of: expected 'landing' or 'interception', got 'floor'"
    SuiteProtocol(grid_of="interception").validate()
    with pytest.raises(ConfigError, match="grid_of: expected 'landing' or 'interception', got 'cells'"):
        TrialSet(np.zeros((1, 2)), np.ones(1), np.zeros((1, 4)), grid_of="cells")
    argv = ["--task", "anymal_badminton", "--suite", "paper", "--device", "cpu", "--untrained", "--grid_of", "floor",
            "--out", str(tmp_path / "out"), "--logs_root", str(tmp_path / "logs")]
    assert run_cli(cli.main, argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "--grid_of: expected 'landing' or 'interception', got 'floor'" in err


def test_fig3a_groups_by_cell_and_selects_the_service_area_by_cell():
    from legged_badminton.evaluation import figures_swing as fs
    from legged_badminton.evaluation.rollout import RunData

    cells = np.array([[1.0, 0.0], [1.5, 0.0]])  # the short service line is at x = 1.37
    cell = np.repeat(cells, 3, axis=0)
    point = cell + [0.758, 0.0]  # both interception points lie beyond the service line
    trials = {"cell": cell, "point": point, "position_error": np.array([0.0, 0.0, 1.0, 1.0, 1.0, 0.0]),
              "perception_error": np.zeros(6), "fell": np.zeros(6, dtype=bool)}
    run = RunData(trials=trials, series={}, per_step={}, meta={"grid_of": "landing"})
    m, _ = fs.fig3a(run, run, cells, 0.1, "test")
    assert m["grid_of"] == "landing"
    rows = m["level_I"]["cells"]
    assert [(r["x"], r["n"]) for r in rows] == [(1.0, 3), (1.5, 3)]
    assert rows[0]["rate"] == pytest.approx(2 / 3) and rows[1]["rate"] == pytest.approx(1 / 3)
    assert m["level_I"]["service_area"]["n"] == 3 and m["level_I"]["service_area"]["rate"] == pytest.approx(2 / 3)
    other = RunData(trials=trials, series={}, per_step={}, meta={"grid_of": "interception"})
    with pytest.raises(ValueError, match="disagree"):
        fs.fig3a(run, other, cells, 0.1, "test")


def test_the_cli_flag_sets_the_protocol_and_the_plan(tmp_path):
    from legged_badminton.evaluation import cli

    base = ["--task", "anymal_badminton", "--suite", "paper", "--device", "cpu", "--untrained", "--grid_x", "0:0.5",
            "--grid_y", "0:0", "--scenarios", "fig3a", "--logs_root", str(tmp_path / "logs")]
    for extra, kind, dx in (([], "landing", 0.758), (["--grid_of", "interception"], "interception", 0.0)):
        args = cli.make_parser().parse_args(base + extra + ["--out", str(tmp_path / kind)])
        plan, _, _ = cli.build(args)
        assert plan.protocol.grid_of == kind and plan.grid.grid_of == kind
        np.testing.assert_allclose(plan.grid_interceptions(), plan.protocol.cells() + [dx, 0.0], atol=2e-3)
        assert plan.grid_record()["grid_of"] == kind
