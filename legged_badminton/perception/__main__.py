"""Perception CLI (also ``lb-perception``).

    python -m legged_badminton.perception make-calibration --out FILE.npz [--seed 0] [--duration 120]
    python -m legged_badminton.perception fit-noise --records FILE.npz --out COEFFS.json [--plot FIG.png]
    python -m legged_badminton.perception plots --out_dir docs

Flags are snake_case; the kebab-case spellings (``--out-dir``) and snake_case command names (``fit_noise``) work too.
Errors are reported as one line on stderr with exit code 2; every output location is checked before the work
starts, and outputs are written to a temporary file and renamed into place.
"""

from __future__ import annotations

import json
import shutil
import sys
import tempfile
import zipfile
from dataclasses import asdict
from pathlib import Path

import numpy as np

from legged_badminton.errors import LeggedBadmintonError
from legged_badminton.perception.errors import PerceptionInputError
from legged_badminton.perception.noise_model import (REQUIRED_FIELDS, SYNTHETIC_TRUTH, fit_noise_model,
                                                     generate_synthetic_calibration, load_calibration_records,
                                                     plot_noise_fit, save_calibration_records)
from legged_badminton.utils.atomic import TMP_PREFIX, atomic_path, check_output_dir, check_output_file
from legged_badminton.utils.cli import SEED, Parser, add_flag, finite_float


def _make_calibration(args) -> int:
    out = check_output_file(args.out, "--out", ".npz")
    rec = generate_synthetic_calibration(seed=args.seed, duration=args.duration)
    meta = {"generator": "legged_badminton.perception.noise_model.generate_synthetic_calibration",
            "seed": args.seed, "duration_s": args.duration, "rate_hz": 60.0, "truth": asdict(SYNTHETIC_TRUTH),
            "frames": "map frame z up; cam_quat xyzw of the camera-optical frame in the map frame"}
    save_calibration_records(rec, out, meta)
    print(f"wrote {out}: {len(rec['t'])} records, {int(rec['detected'].sum())} detections")
    return 0


def load_records(path: str) -> dict[str, np.ndarray]:
    """The calibration records of ``path``, or a one-line PerceptionInputError for any malformed file: missing,
    empty, not a zip archive (a renamed .npy, a truncated download), or fields that are not numeric arrays."""
    p = Path(path)
    if not p.is_file():
        raise PerceptionInputError(f"--records {path}: file not found")
    if p.stat().st_size == 0:
        raise PerceptionInputError(f"--records {path}: empty file")
    if not zipfile.is_zipfile(p):
        raise PerceptionInputError(f"--records {path}: not an .npz archive (truncated, or a renamed .npy?)")
    try:
        with np.load(p, allow_pickle=False) as f:  # dtypes first: the loader's own checks assume numbers
            dtypes = {name: f[name].dtype for name in f.files}
        for name in REQUIRED_FIELDS + ("cam_ang_vel",):
            if name in dtypes and not (np.issubdtype(dtypes[name], np.number) or dtypes[name] == np.bool_):
                raise PerceptionInputError(f"--records {path}: field '{name}' expected numbers, got dtype "
                                           f"{dtypes[name]}")
        rec = load_calibration_records(p)
    except PerceptionInputError:
        raise
    except (zipfile.BadZipFile, EOFError, OSError, ValueError, KeyError, TypeError, AttributeError) as e:
        raise PerceptionInputError(f"--records {path}: unreadable .npz ({type(e).__name__}: {e})") from None
    for name in REQUIRED_FIELDS + ("cam_ang_vel",):
        # undetected records carry NaN measurements by design; everything else must be finite
        if name in rec and name != "measured" and rec[name].dtype != np.bool_ and not np.all(np.isfinite(rec[name])):
            raise PerceptionInputError(f"--records {path}: field '{name}' has non-finite values")
    return rec


def _fit_noise(args) -> int:
    out = check_output_file(args.out, "--out", ".json")
    plot = check_output_file(args.plot, "--plot", ".png") if args.plot else None
    rec = load_records(args.records)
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
        with atomic_path(plot) as tmp:
            plot_noise_fit(res, tmp, truth)
    c = res.coefficients
    print(f"wrote {out}: P(det) = {c.det_const:.4f} {c.det_dist:+.4f} d {c.det_angvel:+.4f} w; "
          f"std = {c.std_const:.4f} {c.std_dist:+.4f} d {c.std_angvel:+.4f} w  "
          f"({res.n_in_fov} in-FOV records, {res.n_detected} detections)")
    return 0


def _plots(args) -> int:
    out_dir = check_output_dir(args.out_dir, "--out_dir")
    from legged_badminton.perception.plots import make_all

    # render into a temporary directory inside out_dir, then rename each figure into place
    staging = Path(tempfile.mkdtemp(prefix=TMP_PREFIX + "plots.", dir=out_dir))
    try:
        make_all(staging)
        for f in sorted(staging.iterdir()):
            with atomic_path(out_dir / f.name) as tmp:
                shutil.copyfile(f, tmp)
    finally:
        shutil.rmtree(staging, ignore_errors=True)  # made by this call
    return 0


def build_parser() -> Parser:
    ap = Parser(prog="python -m legged_badminton.perception")
    sub = ap.add_subparsers(dest="cmd", required=True)
    mk = sub.add_parser("make-calibration", aliases=["make_calibration"],
                        help="write the synthetic calibration record set")
    add_flag(mk, "--out", required=True, help="output .npz")
    add_flag(mk, "--seed", type=SEED, default=0, help="random seed, in [0, 2^32)")
    add_flag(mk, "--duration", type=finite_float(1.0), default=120.0, help="recording length [s], > 1")
    fit = sub.add_parser("fit-noise", aliases=["fit_noise"],
                         help="fit the noise-model coefficients from calibration records")
    add_flag(fit, "--records", required=True, help="calibration records .npz (docs/perception.md)")
    add_flag(fit, "--out", required=True, help="output coefficients .json")
    add_flag(fit, "--plot", default=None, help="also write the fit figure (.png)")
    pl = sub.add_parser("plots", help="write the docs figures (durations, linearisation, pipeline error)")
    add_flag(pl, "--out_dir", required=True, help="existing directory for the figures")
    return ap


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    run = {"plots": _plots, "make-calibration": _make_calibration, "make_calibration": _make_calibration,
           "fit-noise": _fit_noise, "fit_noise": _fit_noise}[args.cmd]
    try:
        return run(args)
    except LeggedBadmintonError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
