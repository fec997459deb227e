"""benchmarks/swing_feasibility.py on a 3-env CPU anymal_badminton: an open-loop elbow bang-bang step and a
current-regulated shoulder turn swing the racket faster than holding the default pose, and the metrics are
well-formed and within the actuator model."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import load_benchmark

WINDUP, HOLD, STRIKE = 30, 10, 12  # the robot settles after its reset drop (0.3 s), then a short strike


@pytest.fixture(scope="module")
def bench_env():
    bench = load_benchmark("swing_feasibility")
    env = bench.make_env(num_envs=3, device="cpu", pool=16)
    yield bench, env
    env.close()


def test_an_elbow_bang_step_swings_faster_than_holding_and_the_metrics_are_plausible(bench_env):
    bench, env = bench_env
    arm = bench.ArmInfo.of(env)
    assert arm.effort.tolist() == [40.0] * 6 and arm.velocity.tolist() == [17.0] * 6  # the DynaArm's figures
    hold = bench.Profile("hold", arm.default, arm.default, np.zeros(6, dtype=int))
    elbow = bench.bang(arm, {"EL_FLE": -1}, windup=False)
    # a feedback swing of the shoulder rotation from the default pose, full torque under the current regulator
    turn = bench.Profile("turn", arm.default, arm.default, np.zeros(6, dtype=int), torque=[1, 0, 0, 0, 0, 0])
    rows = bench.run_profiles(env, [hold, elbow, turn], arm, windup=WINDUP, hold=HOLD, strike=STRIKE)
    assert [r["name"] for r in rows] == ["hold", elbow.name, "turn"]
    for r in rows:
        assert r["valid"] and not r["terminated"]
        for key in ("peak_speed", "peak_speed_rel_base", "speed_8A", "peak_current", "windup_peak_current",
                    "time_over_limit", "longest_over_limit", "peak_base_ang_vel"):
            assert math.isfinite(r[key]) and r[key] >= 0.0, key
        for tag in ("8A", "vlim", "limits"):
            assert r[f"speed_{tag}"] <= r["peak_speed"] + 1e-6 and r[f"forward_{tag}"] <= r["peak_forward"] + 1e-6
        assert r["speed_limits"] <= min(r["speed_8A"], r["speed_vlim"]) + 1e-6
        assert r["forward_task"] <= max(r["forward_limits"], 0.0) + 1e-6  # 0: no step qualifies
        assert r["forward_face"] <= max(r["forward_task"], 0.0) + 1e-6
        assert 0 < r["t_peak"] <= STRIKE * env.dt + 1e-9
        assert r["longest_over_limit"] <= r["time_over_limit"] <= STRIKE * env.dt + 1e-9
        # the motor torques stay within the effort limit (the torque-speed clip); the serial shoulder torque may
        # carry the elbow motor's reaction too (belt), up to twice
        assert max(r["motor_torque_max"]) <= 40.0 + 1e-3
        assert max(r["joint_torque_max"]) <= 80.0 + 1e-3
        assert max(r["joint_speed_max"]) < 40.0
        assert all(0.0 <= s <= 1.0 for s in r["share_on_speed_law"] + r["share_on_effort_limit"])
        assert len(r["q_at_peak"]) == len(r["qd_at_peak"]) == 6
    held, swung, turned = rows
    assert held["peak_speed"] < 0.5
    assert swung["peak_speed"] > held["peak_speed"] + 2.0
    assert swung["peak_current"] > held["peak_current"]
    assert max(swung["share_on_effort_limit"]) > 0  # a bang step saturates its motor
    # the regulator holds the current near its 7 A setpoint (it sees the current a step late) while the arm turns
    assert turned["peak_current"] < 8.5 and turned["speed_8A"] > held["peak_speed"] + 2.0
    assert turned["joint_speed_max"][0] > 3.0 and max(turned["joint_speed_max"][1:]) < 3.0


def test_the_search_box_round_trips_and_the_lever_arms_are_arm_lengths(bench_env):
    bench, env = bench_env
    arm = bench.ArmInfo.of(env)
    box = bench.SwingBox(arm)
    p = bench.bang(arm, {"SH_FLE": 1, "WRIST_1": -1}, windup=True)
    q = box.profile(box.encode(p), "again", "")
    assert np.allclose(q.start, p.start) and np.allclose(q.target, p.target) and (q.delay == p.delay).all()
    levers = np.linalg.norm(bench.jacobian(env, arm, arm.default), axis=1)
    # sweet spot about 0.4-1.5 m from the pitch axes; the roll joints move it by its offset from their axes
    assert len(levers) == 6 and all(0.1 < x < 1.6 for x in levers)
