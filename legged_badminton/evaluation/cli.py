"""``python -m legged_badminton.evaluation --task anymal_badminton --suite paper [--load_run R] --out DIR``

Writes ``DIR/paper_suite.json`` (every figure's metrics with intervals, the protocol, the policies, env-steps and
times) and one PNG per figure. Every input is checked before any env is built: a bad one is one line on stderr and
exit code 2. Counts are options (``--trials_per_cell``, ``--speeds``, ...); see docs/results.md for the defaults'
cost on one H100.
"""

from __future__ import annotations

import sys

from legged_badminton.errors import ConfigError


def _range(text: str) -> tuple[float, float]:
    try:
        lo, hi = (float(v) for v in text.split(":"))
    except ValueError:
        raise ConfigError(f"expected LOW:HIGH in metres, got {text!r}") from None
    return lo, hi


def _speeds(text: str) -> tuple[float, ...]:
    """``"2:19:1"`` (start:stop:step, stop included) or ``"4,8,12,19"``."""
    try:
        if ":" in text:
            a, b, c = (float(v) for v in text.split(":"))
            if not c > 0:
                raise ValueError
            n = int((b - a) / c + 1e-9) + 1
            return tuple(round(a + i * c, 6) for i in range(n))
        return tuple(float(v) for v in text.split(","))
    except ValueError:
        raise ConfigError(f"--speeds: expected START:STOP:STEP or a comma list of m/s, got {text!r}") from None


def make_parser():
    from legged_badminton.evaluation.suite import FIGURES
    from legged_badminton.utils.cli import add_flag, make_parser as base_parser

    p = base_parser("The paper's evaluation suite: Fig. 3, 4, 7 and the deflection error, measured in simulation.",
                    "evaluate", prog="python -m legged_badminton.evaluate")
    add_flag(p, "--suite", required=True, help="which suite: 'paper'")
    add_flag(p, "--out", required=True, help="output directory (created; paper_suite.json and the PNGs)")
    add_flag(p, "--policies", help="name=RUN[+RUN...],... with names main, fov_reward, gt_perception, "
                                      "ppo_penalty, critic_no_preemptive, critic_no_enhanced, critic_symmetric")
    add_flag(p, "--untrained", action="store_true",
                   help="policies without a run get untrained networks (smoke tests; labelled UNTRAINED)")
    add_flag(p, "--scenarios", default=",".join(FIGURES), help=f"comma list of figures (default all: {FIGURES})")
    add_flag(p, "--trials_per_cell", type=int, help="grid trials per cell, at least (default 100; paper 1650)")
    add_flag(p, "--grid_of", help="what a grid cell is: 'landing' (default; the paper: the shifted nominal flight "
                                  "lands on the cell and is intercepted ahead of it) or 'interception' (it descends "
                                  "through the swing height above the cell)")
    add_flag(p, "--cell", type=float, help="grid spacing [m] (default 0.5)")
    add_flag(p, "--grid_x", help="LOW:HIGH cell centres along x [m] (default -3:3; write --grid_x=-3:3)")
    add_flag(p, "--grid_y", help="LOW:HIGH cell centres along y [m] (default -2.5:2.5; write --grid_y=-2.5:2.5)")
    add_flag(p, "--swing_height", type=float, help="grid swing height above the nominal base [m] (default 1.25)")
    add_flag(p, "--sweep_height", type=float, help="Fig. 3C target height above the base [m] (default 1.3)")
    add_flag(p, "--speeds", help="Fig. 3C commanded speeds, START:STOP:STEP or a list (default 2:19:1)")
    add_flag(p, "--sweep_trials", type=int, help="trials per commanded speed (default: one round shared)")
    add_flag(p, "--swing_time", type=float, help="T after the reset [s] (default 2.0)")
    add_flag(p, "--tail", type=float, help="recorded after T [s] (default 0.25)")
    add_flag(p, "--pre", type=float, help="Fig. 3D window before T [s] (default 0.5)")
    add_flag(p, "--value_envs", type=int, help="envs of the Fig. 7C rollouts (default 512)")
    add_flag(p, "--value_steps", type=int, help="steps of the Fig. 7C rollouts (default: one episode)")
    add_flag(p, "--value_samples", type=int, help="trajectories drawn in Fig. 7C (default 6)")
    add_flag(p, "--torch_compile", choices=("never", "auto"), help="env stages (default never: no compile "
                                                                      "per env build)")
    add_flag(p, "--pool_trajectories", type=int, help="size of the envs' own trajectory pools (tests)")
    add_flag(p, "--no_progress", action="store_true", help="no progress bar")
    return p


def build(args) -> tuple:
    """(plan, device, out dir) from the parsed arguments; every check happens here, nothing is computed yet."""
    from legged_badminton.evaluation.output import check_out_dir
    from legged_badminton.evaluation.policies import resolve_policies
    from legged_badminton.evaluation.protocol import SuiteProtocol
    from legged_badminton.evaluation.suite import FIGURES, Plan
    from legged_badminton.utils.cli import CUDA_DEFAULTS, resolve_device

    if args.suite != "paper":
        raise ConfigError(f"--suite: unknown suite {args.suite!r}; known: paper")
    figures = [f.strip() for f in args.scenarios.split(",") if f.strip()]
    bad = [f for f in figures if f not in FIGURES]
    if bad or not figures:
        raise ConfigError(f"--scenarios: unknown {bad or 'empty list'}; known: {', '.join(FIGURES)}")
    device = resolve_device(args.device)
    protocol = SuiteProtocol(num_envs=args.num_envs or (CUDA_DEFAULTS["num_envs"] if device != "cpu" else 8))
    for name in ("trials_per_cell", "cell", "swing_height", "sweep_height", "sweep_trials", "swing_time", "tail",
                 "pre", "value_envs", "value_steps", "value_samples", "torch_compile", "pool_trajectories", "seed",
                 "grid_of"):
        v = getattr(args, name, None)
        if v is not None:
            setattr(protocol, name, v)
    for name in ("grid_x", "grid_y"):
        if getattr(args, name):
            try:
                setattr(protocol, name, _range(getattr(args, name)))
            except ConfigError as e:
                raise ConfigError(f"--{name}: {e}") from None
    if args.speeds:
        protocol.speeds = _speeds(args.speeds)
    protocol.validate()
    out = check_out_dir(args.out)
    specs = resolve_policies(args.task, args.policies, args.load_run, args.checkpoint, args.untrained, args.logs_root)
    plan = Plan({s.name: s for s in specs}, figures, protocol)
    _check_heights(plan)
    return plan, device, out


def _check_heights(plan) -> None:
    """The nominal flight must descend through both swing heights and, for a landing grid, reach the floor
    (computed on the CPU, before any env)."""
    import torch

    from legged_badminton.evaluation.protocol import nominal_flight_pool

    cfg = plan.main_cfg
    sw = cfg.commands["swing"]
    base_h = cfg.robot.init_height if sw.base_height is None else sw.base_height
    pool = nominal_flight_pool(cfg)
    for name in ("swing_height", "sweep_height"):
        h = getattr(plan.protocol, name)
        _, found = pool.crossing_time(torch.zeros(1, dtype=torch.long), torch.tensor([base_h + h]))
        if not bool(found.all()):
            raise ConfigError(f"--{name}: the nominal flight (apex {float(pool.apex[0]):.2f} m) never descends "
                              f"through {h} m above the nominal base ({base_h + h:.2f} m)")
    plan.grid_interceptions()  # a landing grid: the flight must land within the pool's samples (ConfigError)


def main(argv=None):
    from legged_badminton.evaluation.suite import run_suite

    argv = list(sys.argv[1:] if argv is None else argv)
    args = make_parser().parse_args(argv)
    plan, device, out = build(args)
    untrained = [n for n, s in plan.specs.items() if s.untrained]
    names = ", ".join(f"{n}={s.checkpoint or 'UNTRAINED'}" for n, s in plan.specs.items())
    print(f"[suite] policies: {names}")
    if untrained:
        print(f"[suite] UNTRAINED policies ({', '.join(untrained)}): the output is a smoke test, not a result")
    calls = sum(plan.calls(k) for k in plan.runs)
    steps = sum(plan.env_steps(k) for k in plan.runs)
    g = plan.grid_record()
    dx, dy = g["interception_minus_cell_xy_m"]
    print(f"[suite] grid cells are {g['cell_is']}s: interception point = cell + ({dx:+.3f}, {dy:+.3f}) m; "
          f"{g['cells_intercepted_beyond_net']} of {len(plan.protocol.cells())} cells intercepted beyond the net "
          f"(kept: misses)")
    print(f"[suite] {len(plan.runs)} rollouts, {calls} env.step calls, {steps / 1e6:.2f} M env-steps on {device}")
    result = run_suite(plan, device, out, argv=argv, progress=not args.no_progress)
    print(f"[suite] wrote {out / 'paper_suite.json'} and {len(result['figures'])} figures "
          f"in {result['totals']['wall_s']:.0f} s")
    return result


if __name__ == "__main__":
    from legged_badminton.utils.cli import run_cli

    sys.exit(run_cli(main))
