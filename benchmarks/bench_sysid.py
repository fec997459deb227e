"""Timing of `diagnose` on a 60 s, 6-joint, 400 Hz recording (target: <= 3 min on 2 CPU cores).

Runs on CUDA when a GPU is present (Warp's default device), else on CPU:
    python benchmarks/bench_sysid.py [--duration 60] [--effect coulomb_friction]
Prints the device, wall time per stage and the verdict.
"""

import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import warp as wp

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # runnable from a checkout, installed or not

from legged_badminton.sysid import conceal, diagnose, recording, report  # noqa: E402
from legged_badminton.sysid.sim import nominal_model, robot_spec  # noqa: E402
from legged_badminton.utils.cli import Parser, add_flag  # noqa: E402


def main():
    ap = Parser()
    add_flag(ap, "--duration", type=float, default=60.0)
    add_flag(ap, "--effect", default="coulomb_friction")
    a = ap.parse_args()
    wp.init()
    spec = robot_spec("dynaarm")
    t0 = time.time()
    rec_d, ans = conceal.make_case(spec, [a.effect] if a.effect != "none" else [], 7, a.duration)
    t_truth = time.time() - t0
    with tempfile.TemporaryDirectory() as tmp:
        p = Path(tmp) / "real.npz"
        np.savez(p, **rec_d)
        rec = recording.load(p, spec.joint_names)
        # warm-up: kernel compile / model build are one-off costs, reported separately
        t0 = time.time()
        diagnose.prepare(rec, spec, nominal_model(spec, "ideal")).replay(1)
        t_warm = time.time() - t0
        t0 = time.time()
        c0 = time.process_time()
        load0 = os.getloadavg()
        diag = diagnose.diagnose(rec, spec, nominal_model(spec, "ideal"),
                                 log=lambda m: print(f"  {time.time() - t0:6.1f}s {m}", flush=True))
        rep = report.write(diag, Path(tmp) / "report", str(p), "ideal")
        t_diag = time.time() - t0
        c_diag = time.process_time() - c0
    print(f"load average (1/5/15 min) at start {load0[0]:.1f}/{load0[1]:.1f}/{load0[2]:.1f}, at end "
          f"{os.getloadavg()[0]:.1f}/{os.getloadavg()[1]:.1f}/{os.getloadavg()[2]:.1f} on {os.cpu_count()} cores")
    print(f"device={wp.get_device()} samples={len(rec.t)} joints={len(rec.joint_names)} rate={1 / rec.dt:.0f}Hz")
    print(f"truth simulation {t_truth:.1f}s, warm-up {t_warm:.1f}s, diagnose+report {t_diag:.1f}s wall, "
          f"{c_diag:.1f}s CPU of this process (target <= 180s)")
    print(f"hidden: {[e['effect'] for e in ans['effects']]} -> {rep['verdict']}; held-out RMSE "
          f"{rep['rmse']['nominal']['heldout']['overall']:.5f} -> {rep['rmse']['fitted']['heldout']['overall']:.5f}")


if __name__ == "__main__":
    main()
