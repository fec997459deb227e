"""benchmarks/swing_costs.py on a 2-env CPU anymal_badminton: a parked and an 8 m/s swing through the same target,
scored by the env's own reward terms; the per-term sums add up to the env's reward and the fast swing earns more
velocity reward."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from conftest import load_benchmark


def test_the_bump_passes_the_pose_at_T_at_unit_rate():
    bench = load_benchmark("swing_costs")
    dt, half, t = 0.01, 15, 150
    s, ds = bench.bump(200, t, half, dt)
    k = t - 1  # loop index i ends at clock step i + 1
    assert s[k] == pytest.approx(0.0, abs=1e-12) and ds[k] == pytest.approx(1.0)
    assert s[0] == pytest.approx(-half * dt / 2) and s[-1] == pytest.approx(half * dt / 2)
    assert ds[: k - half + 1].max() == 0.0 and ds[k + half:].max() == 0.0
    # S is the integral of S' (trapezoid on the control grid)
    assert np.sum((ds[1:] + ds[:-1]) / 2) * dt == pytest.approx(s[-1] - s[0], rel=1e-3)


def test_a_parked_and_a_fast_swing_scored_by_the_env(tmp_path):
    bench = load_benchmark("swing_costs")
    path = tmp_path / "costs.json"
    out = bench.main(["--speeds", "0,8", "--iterations", "1", "--json", str(path)])
    assert json.loads(path.read_text())["rows"] == json.loads(json.dumps(out["rows"]))
    parked, fast = out["rows"]
    for r in (parked, fast):
        assert r["swing_fired_at_T"] and not r["done_in_run"]
        # the per-term sums are the env's own total over the window
        assert r["sum_of_terms"] == pytest.approx(r["env_reward"], rel=1e-5, abs=1e-5)
        assert set(r["terms"]) == set(out["weights"])
        assert 0.0 < r["terms"]["ee_pos_tracking"] <= 6400 * 0.01 + 1e-6
        assert 0.0 < r["terms"]["ee_swing_velocity"] <= 1200 * 0.01 + 1e-6
        assert r["regularizers"] < 0.0  # the torque term never vanishes (the legs carry the robot)
        assert r["cost"] == r["steps_over_limit"] and r["peak_current"] >= 0.0
        assert all(math.isfinite(v) for v in r["terms"].values())
    assert parked["speed_at_T"] < 1.0 and 6.0 < fast["speed_at_T"] < 10.0
    assert parked["terms"]["ee_swing_velocity"] < fast["terms"]["ee_swing_velocity"]
    assert parked["velocity_gain"] == 0.0 and fast["velocity_gain"] > 1.0
    # the faster swing costs more joint acceleration, and the comparison is made against the parked swing
    assert fast["terms"]["joint_acc"] < parked["terms"]["joint_acc"]
    assert fast["delta_regularizers"] == pytest.approx(fast["regularizers"] - parked["regularizers"], abs=1e-6)
    assert "| term | weight |" in bench.table(out["rows"], out["weights"])
