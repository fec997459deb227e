"""Plot training curves from a run's TensorBoard events (reward, reach error at swing time, success rate).

    python benchmarks/plot_training.py EVENTS_FILE_OR_RUN_DIR --out docs/anymal_reach_training.png [--json OUT.json]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator  # noqa: E402

PANELS = [("Train/mean_reward", "mean episode reward"), ("Task/reach_error", "reach error at swing time [m]"),
          ("Task/success_rate", "success rate (error < 0.1 m)"), ("Episode_Termination/terminated", "fall rate")]


def main():
    p = argparse.ArgumentParser()
    p.add_argument("events")
    p.add_argument("--out", required=True)
    p.add_argument("--json")
    a = p.parse_args()
    path = Path(a.events)
    if path.is_dir():
        path = sorted(path.glob("events.out.tfevents.*"))[-1]
    acc = EventAccumulator(str(path), size_guidance={"scalars": 0})
    acc.Reload()
    tags = acc.Tags()["scalars"]
    fig, axes = plt.subplots(1, len(PANELS), figsize=(4.2 * len(PANELS), 3.2))
    summary = {}
    for ax, (tag, label) in zip(axes, PANELS):
        if tag not in tags:
            ax.set_title(f"{label}\n(not logged)")
            continue
        ev = acc.Scalars(tag)
        ax.plot([e.step for e in ev], [e.value for e in ev], lw=1)
        ax.set_xlabel("iteration")
        ax.set_title(label, fontsize=9)
        ax.grid(alpha=0.3)
        summary[tag] = {"last_step": ev[-1].step, "last": ev[-1].value,
                        "last20_mean": sum(e.value for e in ev[-20:]) / len(ev[-20:])}
    fig.tight_layout()
    fig.savefig(a.out, dpi=110)
    print(json.dumps(summary, indent=2))
    if a.json:
        Path(a.json).write_text(json.dumps(summary, indent=2))


if __name__ == "__main__":
    main()
