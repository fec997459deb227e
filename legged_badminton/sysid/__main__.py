"""python -m legged_badminton.sysid {diagnose,excite,conceal,benchmark} ..."""

from __future__ import annotations

import argparse
import json
import sys

from legged_badminton.errors import ConfigError, LeggedBadmintonError


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m legged_badminton.sysid",
                                 description="Sim-to-real diagnosis: locate the mismatch, name the missing effect, fit it.")
    sub = ap.add_subparsers(dest="cmd", required=True)
    d = sub.add_parser("diagnose", help="diagnose a real recording against the nominal model")
    d.add_argument("--real", required=True, help="recording .npz (format: docs/sysid.md)")
    d.add_argument("--robot", default="dynaarm")
    d.add_argument("--nominal", default="ideal", choices=["ideal", "project"],
                   help="ideal: rigid body + ideal PD; project: the training env's actuator model")
    d.add_argument("--out", required=True, help="report directory (report.json, report.md, PNGs)")
    d.add_argument("--generations", type=int, default=8, help="CMA-ES generations per fit (default 8)")
    d.add_argument("--popsize", type=int, default=8, help="CMA-ES population (parallel worlds per window)")
    d.add_argument("--top-k", type=int, default=3, help="screened effects confirmed by output-error fits")
    d.add_argument("--polish-iters", type=int, default=2, help="Levenberg-Marquardt iterations after CMA-ES")
    e = sub.add_parser("excite", help="write an excitation command recording")
    e.add_argument("--out", required=True)
    e.add_argument("--robot", default="dynaarm")
    e.add_argument("--duration", type=float, default=60.0)
    e.add_argument("--seed", type=int, default=0)
    c = sub.add_parser("conceal", help="write concealed 'real' recordings + separate answer files")
    c.add_argument("--cases", type=int, required=True)
    c.add_argument("--out", required=True)
    c.add_argument("--duration", type=float, default=20.0)
    c.add_argument("--seed", type=int, default=0)
    c.add_argument("--base", default="ideal", choices=["ideal", "project"],
                   help="nominal the truth is built on (project: the training env's arm; diagnose with the same --nominal)")
    c.add_argument("--null-share", type=float, default=0.2, help="probability of a case with no hidden effect")
    c.add_argument("--pair-share", type=float, default=0.2, help="probability of a case with two hidden effects")
    b = sub.add_parser("benchmark", help="run diagnose on every concealed case in DIR and score it")
    b.add_argument("dir")
    b.add_argument("--nominal", default="ideal", choices=["ideal", "project"])
    a = ap.parse_args(argv)
    try:
        if a.cmd == "diagnose":
            from legged_badminton.sysid import diagnose, recording, report
            from legged_badminton.sysid.sim import nominal_model, robot_spec

            for name, v, lo in (("generations", a.generations, 1), ("popsize", a.popsize, 4), ("top-k", a.top_k, 1),
                                 ("polish-iters", a.polish_iters, 0)):
                if v < lo:
                    raise ConfigError(f"--{name}: expected >= {lo}, got {v}")
            spec = robot_spec(a.robot)
            nom = nominal_model(spec, a.nominal)
            rec = recording.load(a.real, spec.joint_names, robot=a.robot)
            diag = diagnose.diagnose(rec, spec, nom, generations=a.generations, popsize=a.popsize, top_k=a.top_k,
                                     polish_iters=a.polish_iters,
                                     log=lambda m: print(m, file=sys.stderr))
            rep = report.write(diag, a.out, a.real, a.nominal)
            print(f"{rep['verdict']}; held-out RMSE {rep['rmse']['nominal']['heldout']['overall']:.5f} -> "
                  f"{rep['rmse']['fitted']['heldout']['overall']:.5f} rad; report in {a.out}")
        elif a.cmd == "excite":
            from legged_badminton.sysid import excite
            from legged_badminton.sysid.sim import robot_spec

            cmds = excite.generate(robot_spec(a.robot), duration=a.duration, seed=a.seed)
            excite.write(a.out, cmds)
            print(f"wrote {len(cmds['t'])} samples ({a.duration:g} s) to {a.out}")
        elif a.cmd == "conceal":
            from legged_badminton.sysid import conceal

            ids = conceal.generate_cases(a.out, a.cases, duration=a.duration, seed=a.seed, null_share=a.null_share,
                                         pair_share=a.pair_share, base=a.base)
            print(f"wrote {len(ids)} cases to {a.out}/cases (answers in {a.out}/answers)")
        elif a.cmd == "benchmark":
            from legged_badminton.sysid import benchmark

            res = benchmark.run(a.dir, a.nominal)
            print(json.dumps(res["summary"], indent=1))
    except LeggedBadmintonError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
