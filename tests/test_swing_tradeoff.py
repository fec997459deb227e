"""benchmarks/swing_tradeoff.py's reward landscape on hand-made error samples (pure numpy, no env): with exact timing
the fastest swing that matches the command is optimal, with a large timing error parking is; exact values of a
one-sample case; the control-grid and unknown-phase timings; the scans."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import load_benchmark

bench = load_benchmark("swing_tradeoff")
W = {"w_p": 6400.0, "sigma_p": 0.1, "w_v": 1200.0, "sigma_v": 100.0, "w_q": 1200.0}


def _samples(k, dT, dp=None, cmd=19.0):
    u = np.tile([1.0, 0.0, 0.0], (k, 1))
    return {"dp": np.zeros((k, 3)) if dp is None else np.asarray(dp, float), "dT": np.asarray(dT, float),
            "u": u, "v_cmd": cmd * u}


def test_exact_timing_makes_the_commanded_speed_optimal():
    land = bench.reward_landscape(**_samples(5, np.zeros(5)), **W)
    s, r = bench.best_speed(land)
    assert s == 19.0 and r == pytest.approx(6400 + 1200 + 1200)
    assert np.allclose(land["position"], 6400.0)  # a perfectly timed pass hits at any speed
    assert np.all(np.diff(land["total"]) > 0)  # faster is better all the way to the command
    # commands of 4 m/s: the optimum is the command, not the fastest speed
    assert bench.best_speed(bench.reward_landscape(**_samples(3, np.zeros(3), cmd=4.0), **W))[0] == 4.0


def test_a_large_timing_error_makes_parking_optimal():
    dT = np.array([-0.05, -0.02, 0.02, 0.05])
    land = bench.reward_landscape(**_samples(4, dT), **W)
    s, r = bench.best_speed(land)
    assert s == 0.0
    assert r == pytest.approx(6400 + 1200 + 1200 / (1 + 19.0 ** 2 / 100))
    assert land["position"][19] < 0.25 * 6400  # misses by 0.4-0.95 m at 19 m/s
    # a wide position sigma pays the fast swing again
    assert bench.best_speed(bench.reward_landscape(**_samples(4, dT), **{**W, "sigma_p": 5.0}))[0] >= 10.0


def test_a_time_window_on_the_path_makes_the_fast_swing_optimal_again():
    """anymal_badminton_swing_window's position reward: the timing errors of the parking test fall within +-0.05 s,
    so a pass along the swing direction scores the perpendicular miss only (zero here) at any speed."""
    dT = np.array([-0.05, -0.02, 0.02, 0.05])
    land = bench.reward_landscape(**_samples(4, dT), **W, time_window_s=0.05)
    assert np.allclose(land["position"], 6400.0)
    assert bench.best_speed(land)[0] == 19.0 and np.all(np.diff(land["total"]) > 0)
    # a window shorter than the errors forgives only its part: |dT| - window along the path at speed s
    short = bench.reward_landscape(**_samples(4, dT), speeds=[10.0], **W, time_window_s=0.02)
    miss = 10.0 * np.clip(np.abs(dT) - 0.02, 0.0, None)
    assert short["position"][0] == pytest.approx(np.mean(6400.0 / (1.0 + miss / 0.1)))


def test_exact_values_of_one_sample():
    # perceived point 0.1 m ahead along the swing, perceived time 10 ms late: a 10 m/s pass cancels the point error
    smp = {"dp": [[0.1, 0.0, 0.0]], "dT": [0.01], "u": [[2.0, 0.0, 0.0]], "v_cmd": [[10.0, 0.0, 0.0]]}
    land = bench.reward_landscape(**smp, speeds=[0.0, 10.0, 20.0], **W)
    assert land["position"] == pytest.approx([3200.0, 6400.0, 3200.0])  # misses 0.1, 0, 0.1 m
    assert land["velocity"] == pytest.approx([600.0, 1200.0, 600.0])  # speed errors 10, 0, 10 m/s
    assert land["orientation"] == pytest.approx([1200.0] * 3)
    assert land["total"] == pytest.approx([5000.0, 8800.0, 5000.0])
    assert land["position_error_median"] == pytest.approx([0.1, 0.0, 0.1])
    # relative speeds: fractions of the command
    rel = bench.reward_landscape(**smp, speeds=[0.0, 1.0], relative=True, **W)
    assert rel["speed"] == pytest.approx([0.0, 10.0]) and rel["total"] == pytest.approx([5000.0, 8800.0])


def test_grid_and_phase_timing():
    smp = _samples(2, [0.004, -0.004], cmd=10.0)
    # on the grid a timing error below half a step rounds to the true step: the command's speed is optimal
    grid = bench.reward_landscape(**smp, speeds=[0.0, 10.0], timing="grid", dt=0.01, **W)
    assert grid["position"] == pytest.approx([6400.0, 6400.0])
    cont = bench.reward_landscape(**smp, speeds=[0.0, 10.0], timing="continuous", dt=0.01, **W)
    assert cont["position"][1] == pytest.approx(6400 / (1 + 0.04 / 0.1))
    # unknown phase: offsets of +-dt/4 with two phases, no timing error -> 10 m/s misses by 2.5 cm
    ph = bench.reward_landscape(**_samples(1, [0.0], cmd=10.0), speeds=[10.0], timing="phase", dt=0.01, phases=2,
                                **W)
    assert ph["position"] == pytest.approx([6400 / 1.25])
    with pytest.raises(ValueError, match="timing"):
        bench.reward_landscape(**smp, timing="late", **W)
    with pytest.raises(ValueError, match="shape"):
        bench.reward_landscape(dp=np.zeros((2, 2)), dT=np.zeros(2), u=np.zeros((2, 3)), v_cmd=np.zeros((2, 3)), **W)


def test_scans_find_where_a_fast_swing_pays():
    smp = _samples(4, np.array([-0.02, -0.01, 0.01, 0.02]), cmd=15.0)
    rows = bench.timing_scan(smp, W, "continuous", 0.01)
    assert rows[0]["scale"] == 1.0 and rows[0]["best_speed"] < 10.0
    assert rows[-1]["scale"] == 0.0 and rows[-1]["best_speed"] == 15.0
    sig = {(r["sigma_p"], r["sigma_v"]): r["best_speed"] for r in bench.sigma_scan(smp, W, "continuous", 0.01)}
    assert sig[(0.1, 100.0)] < 10.0 and sig[(5.0, 100.0)] >= 10.0


def test_fraction_summary():
    exact = bench.fraction_summary(_samples(3, np.zeros(3), cmd=12.0), W, "continuous", 0.01)
    assert exact["best_fraction"] == 1.0 and exact["best_fraction_speed"] == pytest.approx(12.0)
    assert exact["rises_from_parked"] and exact["gain_over_parked_pct"] == pytest.approx(
        100 * (8800 - (6400 + 1200 + 1200 / (1 + 1.44))) / (6400 + 1200 + 1200 / (1 + 1.44)))
    late = bench.fraction_summary(_samples(2, [0.05, -0.05], cmd=12.0), W, "continuous", 0.01)
    assert late["best_fraction"] == 0.0 and not late["rises_from_parked"] and late["full_command_vs_parked_pct"] < 0
