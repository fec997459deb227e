"""Benchmark: deployment pipeline per 640x360 stereo pair on one CPU core (target <= 5 ms).

    python benchmarks/bench_perception_pipeline.py [--frames 300]

Frames are rendered beforehand (synthetic cluttered scene, orange shuttle along a nominal flight, 10 % misses);
the timed part is ShuttlePerceptionPipeline.process: input checks, HSV filter + blobs on both images, stereo
triangulation, map transform, EKF step, latency-compensating prediction, crossing rollout (3 heights, 10 ms
grid, up to 3 s), qualification and hold logic. torch and OpenCV are limited to one thread.
"""

from __future__ import annotations

import platform
import statistics
import sys
import time
from pathlib import Path

import cv2
import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # runnable from a checkout, installed or not

from legged_badminton.perception import CameraModel, ShuttleFlightModel, ShuttlePerceptionPipeline, StereoRig  # noqa: E402
from legged_badminton.perception.synthetic_stereo import cluttered_background, render_stereo_pair  # noqa: E402
from legged_badminton.utils.cli import Parser, add_flag  # noqa: E402


def main():
    ap = Parser()
    add_flag(ap, "--frames", type=int, default=300)
    args = ap.parse_args()
    torch.set_num_threads(1)
    cv2.setNumThreads(1)
    rig, rng = StereoRig(), np.random.default_rng(0)
    cam = CameraModel()
    cp, cq = cam.pose(torch.tensor([0.0, 0, 0.55], dtype=torch.float64), torch.tensor([0.0, 0, 0, 1],
                                                                                      dtype=torch.float64))
    f = ShuttleFlightModel()
    flights = 5
    per = args.frames // flights
    P, _ = f.rollout(torch.tensor([[6.5, 0.3, 1.0]], dtype=torch.float64),
                     torch.tensor([[-16.0, 0.5, 12.0]], dtype=torch.float64), 1 / 60, per)
    bl = cluttered_background(rig, rng)
    br = np.roll(bl, -6, axis=1)
    frames = []
    for k in range(per):
        pc = cam.to_camera(P[0, k], cp, cq).numpy()
        frames.append(render_stereo_pair(rig, None if rng.random() < 0.1 else pc, bl, br, rng))
    pos, quat = cp.numpy(), cq.numpy()
    times, det_times, reasons, by_reason = [], [], {}, {}
    pipe = ShuttlePerceptionPipeline(rig)
    t_clock = 0.0
    for rep in range(flights + 1):  # first pass is warm-up
        pipe.reset()
        for k, (left, right) in enumerate(frames):
            t_clock += 1 / 60
            t0 = time.perf_counter()
            res = pipe.process(left, right, t_clock, pos, quat, t_clock + 0.1)
            t1 = time.perf_counter()
            pipe.detector.detect(left, right)
            t2 = time.perf_counter()
            if rep > 0:
                times.append((t1 - t0) * 1e3)
                det_times.append((t2 - t1) * 1e3)
                key = res.reason.split(":")[0]
                reasons[key] = reasons.get(key, 0) + 1
                by_reason.setdefault(key, []).append((t1 - t0) * 1e3)
        t_clock += 1.0
    q = np.percentile(times, [50, 95, 99])
    print(f"machine: {platform.processor() or platform.machine()}, 1 thread (torch {torch.get_num_threads()}, "
          f"cv2 {cv2.getNumThreads()}), {rig.width}x{rig.height} stereo pairs, {len(times)} frames")
    print(f"pipeline.process: mean {statistics.mean(times):.2f} ms, median {q[0]:.2f}, p95 {q[1]:.2f}, "
          f"p99 {q[2]:.2f}, max {max(times):.2f} ms  (target <= 5 ms)")
    print(f"  of which stereo detection: mean {statistics.mean(det_times):.2f} ms")
    for key, ts in by_reason.items():
        print(f"  '{key}' frames ({len(ts)}): mean {statistics.mean(ts):.2f} ms, p95 {np.percentile(ts, 95):.2f} ms, "
              f"max {max(ts):.2f} ms")


if __name__ == "__main__":
    main()
