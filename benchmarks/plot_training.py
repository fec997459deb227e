"""Plot training curves from a run's TensorBoard events: reward, swing error and success (Level I from the true
target, Level II with the perception error), the racket's velocity error, speed and face angle at T, falls, for constrained runs the arm-current violations and kappa,
the action std and the KL-adaptive learning rate.

    python benchmarks/plot_training.py EVENTS_OR_RUN_DIR [MORE ...] --out docs/anymal_badminton_training.png \
        [--x iteration|minutes] [--json OUT.json]

Several sources (a run and the runs resumed from it) are joined into one curve by iteration; where two overlap, the
later source wins. ``--x minutes`` plots against wall-clock minutes of training (the events' own times, with the
gaps between resumed runs removed). Panels whose tag the run did not log are left out.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # runnable from a checkout, installed or not

from legged_badminton.utils.cli import Parser, add_flag  # noqa: E402

PANELS = [("Train/mean_reward", "mean episode reward"),
          ("Swing/position_error", "sweet-spot error at T [m]"),
          ("Swing/success_rate", "success, Level I (< 0.1 m)"),
          ("Swing/success_rate_perceived", "success, Level II (+ perception error)"),
          ("Swing/velocity_error", "racket velocity error at T [m/s]"),
          ("Swing/racket_speed", "racket speed at T [m/s]"),
          ("Swing/normal_angle_deg", "racket-face angle error at T [deg]"),
          ("Episode_Termination/terminated", "falls (share of ended episodes)"),
          ("Constraint/arm_current/violation_rate", "arm current > 8 A (share of steps)"),
          ("Loss/arm_current/kappa", "kappa (arm current)"),
          ("Policy/mean_std", "action std"),
          ("Loss/learning_rate", "learning rate (KL-adaptive)")]
LOG_Y = {"Loss/learning_rate"}  # spans decades (rsl-rl's floor is 1e-5)


def read_events(sources: list[str]) -> tuple[dict[str, dict[int, float]], dict[int, float]]:
    """({tag: {iteration: value}}, {iteration: wall-clock seconds of training}) joined over ``sources``."""
    series: dict[str, dict[int, float]] = {}
    clock: dict[int, float] = {}
    offset = 0.0
    for src in sources:
        path = Path(src)
        if path.is_dir():
            found = sorted(path.glob("events.out.tfevents.*"))
            if not found:
                raise SystemExit(f"plot_training: no events.out.tfevents.* in {path}")
            path = found[-1]
        acc = EventAccumulator(str(path), size_guidance={"scalars": 0})
        acc.Reload()
        times: dict[int, float] = {}
        for tag in acc.Tags()["scalars"]:
            if tag.endswith("/time"):
                continue  # rsl-rl's copies indexed by training seconds, not iterations: they would mis-set the clock
            events = acc.Scalars(tag)
            series.setdefault(tag, {}).update({e.step: e.value for e in events})
            for e in events:
                times.setdefault(e.step, e.wall_time)
        if times:
            start = min(times.values())
            clock.update({k: offset + t - start for k, t in times.items()})
            offset = max(clock.values())
    return series, clock


def main():
    p = Parser()
    p.add_argument("events", nargs="+")
    add_flag(p, "--out", required=True)
    add_flag(p, "--x", choices=("iteration", "minutes"), default="iteration")
    add_flag(p, "--json")
    a = p.parse_args()
    series, clock = read_events(a.events)
    panels = [(t, label) for t, label in PANELS if t in series]
    if not panels:
        raise SystemExit(f"plot_training: none of {[t for t, _ in PANELS]} was logged in {a.events}")
    cols = min(4, len(panels))
    rows = -(-len(panels) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.2 * rows), squeeze=False)
    summary = {}
    for ax, (tag, label) in zip(axes.flat, panels):
        steps = sorted(series[tag])
        vals = [series[tag][k] for k in steps]
        xs = steps if a.x == "iteration" else [clock.get(k, float("nan")) / 60.0 for k in steps]
        ax.plot(xs, vals, lw=1)
        ax.set_xlabel("iteration" if a.x == "iteration" else "training wall-clock [min]")
        ax.set_title(label, fontsize=9)
        if tag in LOG_Y and min(vals) > 0:
            ax.set_yscale("log")
        ax.grid(alpha=0.3)
        summary[tag] = {"last_step": steps[-1], "last": vals[-1], "last20_mean": sum(vals[-20:]) / len(vals[-20:])}
    for ax in list(axes.flat)[len(panels):]:
        ax.axis("off")
    fig.tight_layout()
    fig.savefig(a.out, dpi=110)
    if clock:
        summary["wall_clock_min"] = max(clock.values()) / 60.0
    print(json.dumps(summary, indent=2))
    if a.json:
        Path(a.json).write_text(json.dumps(summary, indent=2))


if __name__ == "__main__":
    main()
