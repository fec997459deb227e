"""Perception CLI.

    python -m legged_badminton.perception make-calibration --out FILE.npz [--seed 0] [--duration 120]
    python -m legged_badminton.perception fit-noise --records FILE.npz --out COEFFS.json [--plot FIG.png]
    python -m legged_badminton.perception plots --out-dir docs

Errors are reported as one line on stderr with exit code 2; outputs are written atomically.
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import asdict
from pathlib import Path

from legged_badminton.errors import LeggedBadmintonError
from legged_badminton.perception.errors import PerceptionInputError
from legged_badminton.perception.noise_model import (SYNTHETIC_TRUTH, fit_noise_model, generate_synthetic_calibration,
                                                     load_calibration_records, plot_noise_fit,
                                                     save_calibration_records)


def _out_path(path: str, suffix: str) -> Path:
    p = Path(path)
    if p.suffix != suffix:
        raise PerceptionInputError(f"--out {path}: expected a '{suffix}' file name")
    if not p.parent.exists():
        raise PerceptionInputError(f"--out {path}: directory {p.parent} does not exist")
    return p


def _make_calibration(args) -> int:
    out = _out_path(args.out, ".npz")
    if args.duration <= 1:
        raise PerceptionInputError(f"--duration: expected > 1 s, got {args.duration}")
    rec = generate_synthetic_calibration(seed=args.seed, duration=args.duration)
    meta = {"generator": "legged_badminton.perception.noise_model.generate_synthetic_calibration",
            "seed": args.seed, "duration_s": args.duration, "rate_hz": 60.0, "truth": asdict(SYNTHETIC_TRUTH),
            "frames": "map frame z up; cam_quat xyzw of the camera-optical frame in the map frame"}
    save_calibration_records(rec, out, meta)
    print(f"wrote {out}: {len(rec['t'])} records, {int(rec['detected'].sum())} detections")
    return 0


def _fit_noise(args) -> int:
    out = _out_path(args.out, ".json")
    plot = _out_path(args.plot, ".png") if args.plot else None
    rec = load_calibration_records(args.records)
    res = fit_noise_model(rec)
    res.coefficients.to_json(out, {"source": str(args.records), "n_in_fov": res.n_in_fov,
                                   "n_detected": res.n_detected, "det_r2": round(res.det_r2, 4),
                                   "std_r2": round(res.std_r2, 4)})
    if plot is not None:
        truth = None
        if "meta" in rec:
            truth_d = json.loads(str(rec["meta"])).get("truth")
            if truth_d:
                truth = type(SYNTHETIC_TRUTH)(**truth_d)
        plot_noise_fit(res, plot, truth)
    c = res.coefficients
    print(f"wrote {out}: P(det) = {c.det_const:.4f} {c.det_dist:+.4f} d {c.det_angvel:+.4f} w; "
          f"std = {c.std_const:.4f} {c.std_dist:+.4f} d {c.std_angvel:+.4f} w  "
          f"({res.n_in_fov} in-FOV records, {res.n_detected} detections)")
    return 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m legged_badminton.perception")
    sub = ap.add_subparsers(dest="cmd", required=True)
    mk = sub.add_parser("make-calibration", help="write the synthetic calibration record set")
    mk.add_argument("--out", required=True)
    mk.add_argument("--seed", type=int, default=0)
    mk.add_argument("--duration", type=float, default=120.0)
    fit = sub.add_parser("fit-noise", help="fit the noise-model coefficients from calibration records")
    fit.add_argument("--records", required=True)
    fit.add_argument("--out", required=True)
    fit.add_argument("--plot", default=None)
    pl = sub.add_parser("plots", help="write the docs figures (durations, linearisation, pipeline error)")
    pl.add_argument("--out-dir", required=True)
    args = ap.parse_args(argv)
    try:
        if args.cmd == "plots":
            if not Path(args.out_dir).is_dir():
                raise PerceptionInputError(f"--out-dir {args.out_dir}: not a directory")
            from legged_badminton.perception.plots import make_all
            make_all(Path(args.out_dir))
            return 0
        return _make_calibration(args) if args.cmd == "make-calibration" else _fit_noise(args)
    except LeggedBadmintonError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
