"""benchmarks/plot_training.py on synthetic TensorBoard events: a run and its resumed continuation join by iteration,
panels follow the logged tags, and a run with none of them is a one-line error."""

import json
import subprocess
import sys
from pathlib import Path

from torch.utils.tensorboard import SummaryWriter

from conftest import load_benchmark

SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "plot_training.py"


def _run(path: Path, steps, tags=("Train/mean_reward", "Swing/success_rate")):
    w = SummaryWriter(str(path))
    for k in steps:
        for t in tags:
            w.add_scalar(t, float(k), k)
    w.close()
    return path


def test_resumed_runs_join_and_only_logged_panels_are_drawn(tmp_path):
    first = _run(tmp_path / "a", range(0, 6))
    resumed = _run(tmp_path / "b", range(5, 10))
    out = tmp_path / "curves.png"
    res = subprocess.run([sys.executable, str(SCRIPT), str(first), str(resumed), "--out", str(out), "--x", "minutes",
                          "--json", str(tmp_path / "s.json")], capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    summary = json.loads((tmp_path / "s.json").read_text())
    assert set(summary) == {"Train/mean_reward", "Swing/success_rate", "wall_clock_min"}
    assert summary["Swing/success_rate"]["last_step"] == 9 and summary["Swing/success_rate"]["last"] == 9.0
    assert summary["wall_clock_min"] >= 0.0 and out.stat().st_size > 0


def test_the_wall_clock_follows_iterations_across_resumed_runs(tmp_path):
    """rsl-rl also logs ``<tag>/time`` indexed by training seconds; those steps collide with iterations and must not
    set the clock (they made joined curves zigzag)."""
    plot = load_benchmark("plot_training")
    for name, iterations, t0 in (("a", range(0, 6), 1000.0), ("b", range(6, 10), 9000.0)):
        w = SummaryWriter(str(tmp_path / name))
        for i, k in enumerate(iterations):  # one iteration a minute
            w.add_scalar("Train/mean_reward", float(k), k, walltime=t0 + 60.0 * i)
            w.add_scalar("Train/mean_reward/time", float(k), 60 * i, walltime=t0 + 60.0 * i)  # step = seconds
        w.close()
    series, clock = plot.read_events([str(tmp_path / "a"), str(tmp_path / "b")])
    assert "Train/mean_reward/time" not in series and sorted(clock) == list(range(10))
    assert [clock[k] for k in range(10)] == [60.0 * k for k in range(6)] + [300.0 + 60.0 * k for k in range(4)]


def test_no_known_tag_is_an_error(tmp_path):
    run = _run(tmp_path / "a", range(3), tags=("Other/thing",))
    res = subprocess.run([sys.executable, str(SCRIPT), str(run), "--out", str(tmp_path / "x.png")],
                         capture_output=True, text=True, timeout=300)
    assert res.returncode != 0 and "none of" in res.stderr and not (tmp_path / "x.png").exists()
