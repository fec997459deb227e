"""python -m legged_badminton.sysid {diagnose,excite,conceal,benchmark} ...

Every input and output path is checked before any computation; every problem is one line on stderr
(``error: ...``) and exit code 2.
"""

from __future__ import annotations

import json
import sys

from legged_badminton.errors import ConfigError, LeggedBadmintonError
from legged_badminton.utils.cli import SEED, Parser, add_flag
from legged_badminton.utils.progress import configure_warp_output


def _parser() -> Parser:
    ap = Parser(prog="python -m legged_badminton.sysid",
                description="Sim-to-real diagnosis: locate the mismatch, name the missing effect, fit it.")
    sub = ap.add_subparsers(dest="cmd", required=True)
    d = sub.add_parser("diagnose", help="diagnose a real recording against the nominal model")
    add_flag(d, "--real", required=True, help="recording .npz (format: docs/sysid.md)")
    add_flag(d, "--robot", default="dynaarm")
    add_flag(d, "--nominal", default="ideal", choices=["ideal", "project"],
             help="ideal: rigid body + ideal PD; project: the training env's actuator model")
    add_flag(d, "--out", required=True, help="report directory (new, empty, or an earlier report of this tool)")
    add_flag(d, "--generations", type=int, default=8, help="CMA-ES generations per fit (default 8)")
    add_flag(d, "--popsize", type=int, default=8, help="CMA-ES population (parallel worlds per window)")
    add_flag(d, "--top_k", type=int, default=3, help="screened effects confirmed by output-error fits")
    add_flag(d, "--polish_iters", type=int, default=2, help="Levenberg-Marquardt iterations after CMA-ES")
    add_flag(d, "--screen", default=None, choices=["cv", "split"],
             help="screen: cv (cross-validated over the recording, output-error visibility; default) or split "
                  "(the former training/held-out torque-share screen)")
    add_flag(d, "--export_config", default=None, metavar="PATH",
             help="write the identified effects as an actuator config override (.json) for the training env "
                  "(RobotCfg.actuator_override); diagnose with --nominal project to feed training")
    e = sub.add_parser("excite", help="write an excitation command recording")
    add_flag(e, "--out", required=True, help="command file (.npz)")
    add_flag(e, "--robot", default="dynaarm")
    add_flag(e, "--duration", type=float, default=60.0)
    add_flag(e, "--seed", type=SEED, default=0, help="random seed, in [0, 2^32)")
    add_flag(e, "--separate", default=None, metavar="A,B",
             help="write the experiment that separates two confounded effects (names as in the report)")
    add_flag(e, "--joints", default=None, help="with --separate: comma-separated joints to excite (default all)")
    c = sub.add_parser("conceal", help="write concealed 'real' recordings + separate answer files")
    add_flag(c, "--cases", type=int, required=True)
    add_flag(c, "--out", required=True, help="case directory (new, empty, or an earlier case set)")
    add_flag(c, "--duration", type=float, default=20.0)
    add_flag(c, "--seed", type=SEED, default=0, help="random seed, in [0, 2^32)")
    add_flag(c, "--base", default="ideal", choices=["ideal", "project"],
             help="nominal the truth is built on (project: the training env's arm; diagnose with the same --nominal)")
    add_flag(c, "--engine", default="mujoco-rk4", choices=["mujoco-rk4", "independent"],
             help="truth simulator (docs/sysid.md): mujoco-rk4 (C MuJoCo RK4, effects in MuJoCo's joint fields, "
                  "excite's commands) or independent (own integrator, hard friction, own effects and motions)")
    add_flag(c, "--null_share", type=float, default=0.2, help="probability of a case with no hidden effect")
    add_flag(c, "--pair_share", type=float, default=0.2, help="probability of a case with two hidden effects")
    b = sub.add_parser("benchmark", help="run diagnose on every concealed case in DIR and score it")
    b.add_argument("dir", nargs="+", help="case directory (with --merge: one or more)")
    add_flag(b, "--nominal", default="ideal", choices=["ideal", "project"])
    add_flag(b, "--shard", default=None, metavar="K/N", help="only every N-th case from the K-th (parallel runs)")
    add_flag(b, "--merge", action="store_true", help="summarise the shard files of the directories, run nothing")
    add_flag(b, "--screen", default=None, choices=["cv", "split"], help="as for diagnose")
    bl = sub.add_parser("baseline", help="mujoco.sysid with the true structure, and a fixed-structure fit, on DIR")
    bl.add_argument("dir")
    add_flag(bl, "--method", default="both", choices=["both", "mujoco-sysid", "fixed-structure"])
    add_flag(bl, "--nominal", default="ideal", choices=["ideal", "project"])
    add_flag(bl, "--limit", type=int, default=None, help="only the first N cases")
    for sp in (d, e, c, b, bl):
        add_flag(sp, "--verbose", action="store_true", help="also print Warp's per-module load lines")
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
    if a.export_config is not None:
        outputs.check_file(a.export_config, what="--export-config")
    diag = diagnose.diagnose(rec, spec, nom, generations=a.generations, popsize=a.popsize, top_k=a.top_k,
                             polish_iters=a.polish_iters, log=lambda m: print(m, file=sys.stderr),
                             screen_mode=a.screen or diagnose.SCREEN_MODE)
    rep = report.write(diag, a.out, a.real, a.nominal)
    print(f"{rep['verdict']}; report in {a.out}")
    if a.export_config is not None:
        from legged_badminton.sysid.export import actuator_override

        ov = actuator_override(rep["selected"] + rep["retuned"], diag.data, rep)
        outputs.write_file(a.export_config, ov.to_json())
        n = sum(len(v) for v in ov.values.values()) + (ov.belt is not None)
        skipped = f"; not expressible: {[x['effect'] for x in ov.not_applied]}" if ov.not_applied else ""
        print(f"actuator override with {n} values in {a.export_config}{skipped}")


def _excite(a) -> None:
    from legged_badminton.sysid import excite, outputs
    from legged_badminton.sysid.sim import robot_spec

    spec = robot_spec(a.robot)
    outputs.check_file(a.out)
    if a.separate is not None:
        from legged_badminton.sysid import separate

        pair = [x.strip() for x in a.separate.split(",")]
        if len(pair) != 2:
            raise ConfigError(f"excite --separate: expected two effects A,B, got {a.separate!r}")
        joints = [x.strip() for x in a.joints.split(",")] if a.joints else None
        cmds = separate.command_file(spec, pair[0], pair[1], joints, seed=a.seed)
        excite.write(a.out, cmds)
        print(f"wrote {len(cmds['t'])} samples ({cmds['t'][-1]:.1f} s) separating {pair[0]} from {pair[1]}: "
              f"{separate.advice(*pair)}; to {a.out}")
        return
    if a.joints is not None:
        raise ConfigError("excite --joints: only with --separate")
    cmds = excite.generate(spec, duration=a.duration, seed=a.seed, what="excite --duration")
    excite.write(a.out, cmds)
    print(f"wrote {len(cmds['t'])} samples ({a.duration:g} s) to {a.out}")


def _conceal(a) -> None:
    from legged_badminton.sysid import conceal, outputs

    conceal.check_args(a.cases, a.duration, a.null_share, a.pair_share, a.engine)
    outputs.check_dir(a.out, "cases")
    ids = conceal.generate_cases(a.out, a.cases, duration=a.duration, seed=a.seed, null_share=a.null_share,
                                 pair_share=a.pair_share, base=a.base, engine=a.engine)
    print(f"wrote {len(ids)} cases to {a.out}/cases (answers in {a.out}/answers)")


def _benchmark(a) -> None:
    from legged_badminton.sysid import benchmark

    if a.merge:
        res = benchmark.merge(a.dir)
    else:
        if len(a.dir) != 1:
            raise ConfigError(f"benchmark: expected one case directory (several only with --merge), got {a.dir}")
        shard = benchmark.parse_shard(a.shard)
        benchmark.check_case_set(a.dir[0])
        res = benchmark.run(a.dir[0], a.nominal, shard=shard, screen_mode=a.screen)
    print(json.dumps(res["summary"], indent=1))


def _baseline(a) -> None:
    from legged_badminton.sysid import baseline, benchmark

    benchmark.check_case_set(a.dir)
    methods = ("mujoco-sysid", "fixed-structure") if a.method == "both" else (a.method,)
    baseline.run(a.dir, methods, a.nominal, a.limit)


def main(argv=None) -> int:
    a = _parser().parse_args(argv)
    configure_warp_output(a.verbose)
    try:
        {"diagnose": _diagnose, "excite": _excite, "conceal": _conceal, "benchmark": _benchmark,
         "baseline": _baseline}[a.cmd](a)
    except LeggedBadmintonError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # e.g. the disk filled up while writing: still one line, nothing half-written
        print(f"error: {exc.filename or ''}: {exc.strerror or exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
