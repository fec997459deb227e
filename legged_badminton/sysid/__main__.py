"""python -m legged_badminton.sysid {diagnose,excite,conceal,benchmark} ...

Every input and output path is checked before any computation; every problem is one line on stderr
(``error: ...``) and exit code 2.
"""

from __future__ import annotations

import argparse
import json
import sys

from legged_badminton.errors import ConfigError, LeggedBadmintonError


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="python -m legged_badminton.sysid",
                                 description="Sim-to-real diagnosis: locate the mismatch, name the missing effect, fit it.")
    sub = ap.add_subparsers(dest="cmd", required=True)
    d = sub.add_parser("diagnose", help="diagnose a real recording against the nominal model")
    d.add_argument("--real", required=True, help="recording .npz (format: docs/sysid.md)")
    d.add_argument("--robot", default="dynaarm")
    d.add_argument("--nominal", default="ideal", choices=["ideal", "project"],
                   help="ideal: rigid body + ideal PD; project: the training env's actuator model")
    d.add_argument("--out", required=True, help="report directory (new, empty, or an earlier report of this tool)")
    d.add_argument("--generations", type=int, default=8, help="CMA-ES generations per fit (default 8)")
    d.add_argument("--popsize", type=int, default=8, help="CMA-ES population (parallel worlds per window)")
    d.add_argument("--top-k", type=int, default=3, help="screened effects confirmed by output-error fits")
    d.add_argument("--polish-iters", type=int, default=2, help="Levenberg-Marquardt iterations after CMA-ES")
    e = sub.add_parser("excite", help="write an excitation command recording")
    e.add_argument("--out", required=True, help="command file (.npz)")
    e.add_argument("--robot", default="dynaarm")
    e.add_argument("--duration", type=float, default=60.0)
    e.add_argument("--seed", type=int, default=0)
    c = sub.add_parser("conceal", help="write concealed 'real' recordings + separate answer files")
    c.add_argument("--cases", type=int, required=True)
    c.add_argument("--out", required=True, help="case directory (new, empty, or an earlier case set)")
    c.add_argument("--duration", type=float, default=20.0)
    c.add_argument("--seed", type=int, default=0)
    c.add_argument("--base", default="ideal", choices=["ideal", "project"],
                   help="nominal the truth is built on (project: the training env's arm; diagnose with the same --nominal)")
    c.add_argument("--null-share", type=float, default=0.2, help="probability of a case with no hidden effect")
    c.add_argument("--pair-share", type=float, default=0.2, help="probability of a case with two hidden effects")
    b = sub.add_parser("benchmark", help="run diagnose on every concealed case in DIR and score it")
    b.add_argument("dir")
    b.add_argument("--nominal", default="ideal", choices=["ideal", "project"])
    return ap


def _diagnose(a) -> None:
    from legged_badminton.sysid import diagnose, outputs, recording, report
    from legged_badminton.sysid.sim import nominal_model, robot_spec

    for name, v, lo in (("generations", a.generations, 1), ("popsize", a.popsize, 4), ("top-k", a.top_k, 1),
                        ("polish-iters", a.polish_iters, 0)):
        if v < lo:
            raise ConfigError(f"--{name}: expected >= {lo}, got {v}")
    spec = robot_spec(a.robot)
    nom = nominal_model(spec, a.nominal)
    rec = recording.load(a.real, spec.joint_names, robot=a.robot)
    outputs.check_dir(a.out, "report")
    diag = diagnose.diagnose(rec, spec, nom, generations=a.generations, popsize=a.popsize, top_k=a.top_k,
                             polish_iters=a.polish_iters, log=lambda m: print(m, file=sys.stderr))
    rep = report.write(diag, a.out, a.real, a.nominal)
    print(f"{rep['verdict']}; held-out RMSE {rep['rmse']['nominal']['heldout']['overall']:.5f} -> "
          f"{rep['rmse']['fitted']['heldout']['overall']:.5f} rad; report in {a.out}")


def _excite(a) -> None:
    from legged_badminton.sysid import excite, outputs
    from legged_badminton.sysid.sim import robot_spec

    spec = robot_spec(a.robot)
    outputs.check_file(a.out)
    cmds = excite.generate(spec, duration=a.duration, seed=a.seed, what="excite --duration")
    excite.write(a.out, cmds)
    print(f"wrote {len(cmds['t'])} samples ({a.duration:g} s) to {a.out}")


def _conceal(a) -> None:
    from legged_badminton.sysid import conceal, outputs

    conceal.check_args(a.cases, a.duration, a.null_share, a.pair_share)
    outputs.check_dir(a.out, "cases")
    ids = conceal.generate_cases(a.out, a.cases, duration=a.duration, seed=a.seed, null_share=a.null_share,
                                 pair_share=a.pair_share, base=a.base)
    print(f"wrote {len(ids)} cases to {a.out}/cases (answers in {a.out}/answers)")


def _benchmark(a) -> None:
    from legged_badminton.sysid import benchmark

    benchmark.check_case_set(a.dir)
    res = benchmark.run(a.dir, a.nominal)
    print(json.dumps(res["summary"], indent=1))


def main(argv=None) -> int:
    a = _parser().parse_args(argv)
    try:
        {"diagnose": _diagnose, "excite": _excite, "conceal": _conceal, "benchmark": _benchmark}[a.cmd](a)
    except LeggedBadmintonError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # e.g. the disk filled up while writing: still one line, nothing half-written
        print(f"error: {exc.filename or ''}: {exc.strerror or exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
