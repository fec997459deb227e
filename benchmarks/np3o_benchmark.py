"""N-P3O vs PPO on the constrained point-mass benchmark (speed limit), several seeds.

Methods (same network, same heteroscedastic std, same PPO hyper-parameters):
  ppo       rsl-rl PPO, no constraint handling (the unconstrained reference return)
  ppo_soft  rsl-rl PPO, reward minus ``penalty_weight * cost`` (same cost as N-P3O)
  np3o      legged_badminton.algorithms.n_p3o:NP3O (adaptive kappa schedule, see benchmark_task.base_train_cfg)

Each run trains through rsl-rl's plain OnPolicyRunner, then evaluates the deterministic (mean) policy for one
full episode on every env. Writes ``<out>/np3o_benchmark.json`` and PNG curves ``<out>/n_p3o_*.png``
(return, cost, violation rate, kappa, std spread; mean and min/max over seeds).

    python benchmarks/np3o_benchmark.py --threads 1 --jobs 2 --out docs   # full comparison: 600 it, 3 seeds, ~25 min
    python benchmarks/np3o_benchmark.py --iterations 20 --seeds 0 --num-envs 128   # smoke run
    python benchmarks/np3o_benchmark.py --reference-controller   # hand-written speed-capped policy, no training
    python benchmarks/np3o_benchmark.py --methods np3o --budget 0.008 --reuse docs/n_p3o_benchmark.json \
        --prefix n_p3o_budget008 --threads 1 --jobs 2 --out docs   # an N-P3O variant against the same baselines
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # runnable from a checkout, installed or not

from legged_badminton.algorithms.benchmark_task import (  # noqa: E402
    METHODS,
    PointMassSpeedCfg,
    PointMassSpeedEnv,
    base_train_cfg,
    evaluate,
    run_one,
)
from legged_badminton.errors import LeggedBadmintonError  # noqa: E402
from legged_badminton.utils.cli import Parser, add_flag  # noqa: E402

def rounded(obj, digits: int = 5):
    """Floats to ``digits`` significant digits so the JSON of curves stays small and readable."""
    if isinstance(obj, float):
        return float(f"{obj:.{digits}g}")
    if isinstance(obj, dict):
        return {k: rounded(v, digits) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [rounded(v, digits) for v in obj]
    return obj


def reference_controller(speed_cap: float, gain: float, accel_max: float = 4.0):
    """Hand-written policy (no learning): head for the target at min(speed_cap, braking speed), P-control on v."""

    def policy(obs):
        o = obs["policy"]
        rel, vel = o[:, :2], o[:, 2:4]
        dist = torch.linalg.vector_norm(rel, dim=-1, keepdim=True)
        # Speed from which 80 % of the full deceleration stops at the target, capped at speed_cap.
        speed = torch.minimum(torch.full_like(dist, speed_cap), torch.sqrt(2.0 * 0.8 * accel_max * dist))
        v_des = rel / dist.clamp_min(1e-6) * speed
        return (gain * (v_des - vel) / accel_max).clamp(-1.0, 1.0)

    return policy


def reference_returns(num_envs: int, seed: int) -> list[dict]:
    """Deterministic evaluation of reference_controller at a few speed caps: what a policy under the limit can earn."""
    env = PointMassSpeedEnv(PointMassSpeedCfg(num_envs=num_envs), seed=seed)
    rows = []
    for cap, gain in ((1.3, 8.0), (1.4, 8.0), (1.49, 8.0), (3.0, 8.0)):
        stats = evaluate(env, reference_controller(cap, gain))
        rows.append({"speed_cap": cap, "gain": gain, "episode_return": stats["episode_return"],
                     "violation_rate": stats["violation_rate"][0]})
    return rows


def _init_worker(threads: int) -> None:
    if threads:
        torch.set_num_threads(threads)


def _run_job(job: dict) -> dict:
    return run_one(**job)


def _report(r: dict) -> None:
    ev = r["eval"]
    tail = r["curves"]["violation_rate"][-10:]
    print(
        f"{r['method']:9s} seed {r['seed']}: eval return {ev['episode_return']:7.2f}  "
        f"violation rate {ev['violation_rate'] * 100:6.2f} %  "
        f"train viol (last 10 it) {sum(tail) / len(tail) * 100:6.2f} %  ({r['train_time_s']:.0f} s)",
        flush=True,
    )


def _reused_runs(args) -> list[dict]:
    """Runs of the methods not trained here, from an earlier benchmark JSON with a matching config."""
    with open(args.reuse) as f:
        old = json.load(f)
    cfg = old["config"]
    for key in ("iterations", "num_envs", "penalty_weight", "device"):
        if cfg[key] != getattr(args, key):
            raise ValueError(f"config.{key} is {cfg[key]!r} there, {getattr(args, key)!r} here")
    wanted = [m for m in METHODS if m not in args.methods]
    picked = [r for r in old["runs"] if r["method"] in wanted and r["seed"] in args.seeds]
    for m in wanted:
        missing = set(args.seeds) - {r["seed"] for r in picked if r["method"] == m}
        if missing:
            raise ValueError(f"no {m} run for seeds {sorted(missing)}")
    for r in picked:
        r["reused_from"] = args.reuse
    return picked


def summarize(runs: list[dict], tail: int) -> dict:
    summary = {}
    for method in METHODS:
        rs = [r for r in runs if r["method"] == method]
        if not rs:
            continue
        ev_ret = [r["eval"]["episode_return"] for r in rs]
        ev_vio = [r["eval"]["violation_rate"] for r in rs]
        tr_vio = [sum(r["curves"]["violation_rate"][-tail:]) / tail for r in rs]
        tr_ret = [sum(r["curves"]["episode_return"][-tail:]) / tail for r in rs]
        summary[method] = {
            "eval_return_mean": sum(ev_ret) / len(ev_ret),
            "eval_return_per_seed": ev_ret,
            "eval_violation_rate_mean": sum(ev_vio) / len(ev_vio),
            "eval_violation_rate_per_seed": ev_vio,
            "train_violation_rate_last_iters_mean": sum(tr_vio) / len(tr_vio),
            "train_return_last_iters_mean": sum(tr_ret) / len(tr_ret),
            "train_time_s_mean": sum(r["train_time_s"] for r in rs) / len(rs),
        }
    if "ppo" in summary and "np3o" in summary:
        summary["np3o_return_fraction_of_ppo"] = summary["np3o"]["eval_return_mean"] / summary["ppo"]["eval_return_mean"]
        per_seed = {r["seed"]: r["eval"]["episode_return"] for r in runs if r["method"] == "ppo"}
        summary["np3o_return_fraction_of_ppo_per_seed"] = [
            r["eval"]["episode_return"] / per_seed[r["seed"]] for r in runs if r["method"] == "np3o" and r["seed"] in per_seed
        ]
    return summary


def plot(runs: list[dict], out_dir: str, prefix: str) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    colors = {"ppo": "tab:blue", "ppo_soft": "tab:orange", "np3o": "tab:green"}
    labels = {"ppo": "PPO (unconstrained)", "ppo_soft": "PPO + soft penalty", "np3o": "N-P3O"}
    panels = [
        ("episode_return", "episode task return"),
        ("mean_cost", "mean cost per step"),
        ("violation_rate", "violation rate (steps with |v| > limit)"),
        ("kappa", "kappa (N-P3O)"),
        ("std_spread", "std spread across states (std of per-env action std)"),
    ]
    paths = []
    fig, axes = plt.subplots(1, len(panels), figsize=(4.2 * len(panels), 3.4))
    for ax, (key, title) in zip(axes, panels):
        for method in METHODS:
            rs = [r for r in runs if r["method"] == method]
            if not rs or (key == "kappa" and method != "np3o"):
                continue
            data = np.array([r["curves"][key] for r in rs], dtype=float)
            x = np.arange(data.shape[1])
            ax.plot(x, np.nanmean(data, 0), color=colors[method], label=labels[method])
            ax.fill_between(x, np.nanmin(data, 0), np.nanmax(data, 0), color=colors[method], alpha=0.2)
        if key == "violation_rate":
            ax.axhline(0.01, color="k", ls="--", lw=0.8, label="1 %")
            ax.set_yscale("symlog", linthresh=0.01)
        ax.set_title(title, fontsize=9)
        ax.set_xlabel("iteration")
    axes[0].legend(fontsize=8)
    fig.tight_layout()
    path = os.path.join(out_dir, f"{prefix}_curves.png")
    fig.savefig(path, dpi=110)
    plt.close(fig)
    paths.append(path)
    return paths


def _parser() -> Parser:
    parser = Parser(description=__doc__)
    add_flag(parser, "--iterations", type=int, default=600)
    add_flag(parser, "--seeds", type=int, nargs="+", default=[0, 1, 2])
    add_flag(parser, "--num-envs", type=int, default=256)
    add_flag(parser, "--penalty-weight", type=float, default=1.0)
    add_flag(parser, "--kappa", type=float, default=None, help="set the task's kappa_init = kappa_max (a fixed kappa with --kappa-schedule constant)")
    add_flag(parser, "--cost-type", default=None, choices=("hinge", "indicator"), help="override the task's cost")
    add_flag(parser, "--kappa-init", type=float, default=None, help="override the task's initial kappa")
    add_flag(parser, "--kappa-growth", type=float, default=None, help="exponential kappa schedule for N-P3O")
    add_flag(parser, "--budget", type=float, default=None, help="override the task's N-P3O budget d")
    add_flag(parser, "--kappa-schedule", default=None, choices=("constant", "exponential", "linear", "adaptive"),
                        help="override the N-P3O kappa schedule of the benchmark train cfg")
    add_flag(parser, "--kappa-lr", type=float, default=None, help="N-P3O kappa_lr (adaptive schedule)")
    add_flag(parser, "--kappa-min", type=float, default=None, help="N-P3O kappa_min (adaptive schedule)")
    add_flag(parser, "--np3o-option", action="append", default=[], metavar="KEY=VALUE",
                        help="any other N-P3O key of the train cfg's algorithm section, VALUE as JSON; repeatable "
                             "(e.g. --np3o-option violation_adv_mean=true --np3o-option cost_control_variate=false "
                             "for the paper's form of the cost surrogate)")
    add_flag(parser, "--reference-controller", action="store_true",
                        help="only evaluate a hand-written speed-capped controller (no training) and exit")
    add_flag(parser, "--reuse", default=None, metavar="JSON",
                        help="take the runs of the methods not in --methods (same seeds) from an earlier benchmark "
                             "JSON with the same iterations, num_envs, penalty weight and device, instead of "
                             "training them again (PPO and PPO + soft do not depend on any N-P3O option)")
    add_flag(parser, "--jobs", type=int, default=1,
                        help="runs in parallel (processes; each uses --threads torch threads)")
    add_flag(parser, "--methods", nargs="+", default=list(METHODS), choices=METHODS)
    add_flag(parser, "--device", default="cuda" if torch.cuda.is_available() else "cpu")
    add_flag(parser, "--out", default="docs")
    add_flag(parser, "--prefix", default="n_p3o")
    add_flag(parser, "--threads", type=int, default=0, help="torch CPU threads (0: torch default)")
    return parser


def _np3o_options(args) -> dict:
    """The N-P3O options of the command line (named flags, then ``--np3o-option KEY=VALUE`` with VALUE as JSON)."""
    options = {k: v for k, v in (("kappa_schedule", args.kappa_schedule), ("kappa_lr", args.kappa_lr),
                                  ("kappa_min", args.kappa_min)) if v is not None}
    for item in args.np3o_option:
        key, sep, value = item.partition("=")
        try:
            if not sep or not key:
                raise ValueError("expected KEY=VALUE")
            options[key] = json.loads(value)
        except ValueError as exc:
            raise ValueError(f"--np3o-option {item!r}: {exc}") from None
    return options


def _run_jobs(jobs: list[dict], processes: int, threads: int) -> list[dict]:
    """Every training run, reported as it finishes; in ``processes`` spawned workers when more than one."""
    runs = []
    if processes > 1:
        import multiprocessing as mp

        with mp.get_context("spawn").Pool(processes, initializer=_init_worker, initargs=(threads,)) as pool:
            for r in pool.imap(_run_job, jobs):
                _report(r)
                runs.append(r)
    else:
        for job in jobs:
            r = _run_job(job)
            _report(r)
            runs.append(r)
    return runs


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    if args.iterations < 1 or args.num_envs < 1 or args.jobs < 1:
        print("error: --iterations, --num-envs and --jobs must be >= 1", file=sys.stderr)
        return 2
    if args.threads:
        torch.set_num_threads(args.threads)
    if args.reference_controller:
        for seed in args.seeds:
            for row in reference_returns(args.num_envs, seed):
                print(f"seed {seed}: speed cap {row['speed_cap']:4.2f} m/s, gain {row['gain']:.0f}: "
                      f"return {row['episode_return']:6.1f}, violation rate {row['violation_rate'] * 100:5.2f} %")
        return 0
    try:
        np3o_options = _np3o_options(args)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    os.makedirs(args.out, exist_ok=True)
    jobs = [
        dict(method=method, seed=seed, iterations=args.iterations, num_envs=args.num_envs,
             penalty_weight=args.penalty_weight, device=args.device, kappa=args.kappa, cost_type=args.cost_type,
             budget=args.budget, kappa_init=args.kappa_init, kappa_growth=args.kappa_growth,
             np3o_options=np3o_options or None)
        for seed in args.seeds
        for method in args.methods
    ]
    try:
        runs = _run_jobs(jobs, args.jobs, args.threads)
    except LeggedBadmintonError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2

    reused_from = None
    if args.reuse:
        try:
            runs = _reused_runs(args) + runs
        except (OSError, ValueError, KeyError) as exc:
            print(f"error: --reuse {args.reuse}: {exc}", file=sys.stderr)
            return 2
        reused_from = args.reuse
    summary = summarize(runs, tail=min(10, args.iterations))
    result = {
        "config": {
            "iterations": args.iterations,
            "seeds": args.seeds,
            "num_envs": args.num_envs,
            "penalty_weight": args.penalty_weight,
            "kappa_override": args.kappa,
            "cost_type_override": args.cost_type,
            "budget_override": args.budget,
            "kappa_init_override": args.kappa_init,
            "kappa_growth": args.kappa_growth,
            "np3o_options": np3o_options,
            "jobs": args.jobs,
            "reused_runs_from": reused_from,
            "threads": args.threads,
            "device": args.device,
            "torch": torch.__version__,
            "train_cfg": {m: base_train_cfg(m) for m in args.methods},
            "command": " ".join(
                ["python", "benchmarks/np3o_benchmark.py", *(argv if argv is not None else sys.argv[1:])]
            ),
        },
        "summary": summary,
        "runs": runs,
    }
    json_path = os.path.join(args.out, f"{args.prefix}_benchmark.json")
    tmp = json_path + ".tmp"
    with open(tmp, "w") as f:
        json.dump(rounded(result), f, indent=1)
    os.replace(tmp, json_path)
    pngs = plot(runs, args.out, args.prefix)
    print(json.dumps(summary, indent=1))
    print(f"wrote {json_path} and {', '.join(pngs)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
