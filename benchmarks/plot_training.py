"""Plot training curves from a run's TensorBoard events (reward, reach error at swing time, success rate).

    python benchmarks/plot_training.py EVENTS_OR_RUN_DIR [MORE ...] --out docs/anymal_reach_training.png [--json OUT.json]

Several sources (a run and the runs resumed from it) are joined into one curve by iteration; where two overlap, the
later source wins.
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

PANELS = [("Train/mean_reward", "mean episode reward"), ("Task/reach_error", "reach error at swing time [m]"),
          ("Task/success_rate", "success rate (error < 0.1 m)"), ("Episode_Termination/terminated", "fall rate")]


def main():
    p = Parser()
    p.add_argument("events", nargs="+")
    add_flag(p, "--out", required=True)
    add_flag(p, "--json")
    a = p.parse_args()
    series: dict[str, dict[int, float]] = {}
    for src in a.events:
        path = Path(src)
        if path.is_dir():
            path = sorted(path.glob("events.out.tfevents.*"))[-1]
        acc = EventAccumulator(str(path), size_guidance={"scalars": 0})
        acc.Reload()
        for tag in acc.Tags()["scalars"]:
            series.setdefault(tag, {}).update({e.step: e.value for e in acc.Scalars(tag)})
    fig, axes = plt.subplots(1, len(PANELS), figsize=(4.2 * len(PANELS), 3.2))
    summary = {}
    for ax, (tag, label) in zip(axes, PANELS):
        if tag not in series:
            ax.set_title(f"{label}\n(not logged)")
            continue
        steps = sorted(series[tag])
        vals = [series[tag][k] for k in steps]
        ax.plot(steps, vals, lw=1)
        ax.set_xlabel("iteration")
        ax.set_title(label, fontsize=9)
        ax.grid(alpha=0.3)
        summary[tag] = {"last_step": steps[-1], "last": vals[-1], "last20_mean": sum(vals[-20:]) / len(vals[-20:])}
    fig.tight_layout()
    fig.savefig(a.out, dpi=110)
    print(json.dumps(summary, indent=2))
    if a.json:
        Path(a.json).write_text(json.dumps(summary, indent=2))


if __name__ == "__main__":
    main()
