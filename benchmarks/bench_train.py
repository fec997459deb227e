"""End-to-end training throughput: real training iterations through the project's runner (rl/runner.py), and where
an iteration's time goes.

    python benchmarks/bench_train.py --task anymal_badminton --num_envs 4096 --iterations 20 [--json OUT.json]

Two timed passes over the same runner, after ``--warmup`` untimed iterations (kernel loads, torch.compile, CUDA
graph capture, allocator growth):

* ``end_to_end``: ``runner.learn(K)`` exactly as training runs it (TensorBoard logging into a temporary directory
  included, no checkpoint inside the timed window), one device synchronization before and after: env-steps/s =
  K x num_steps_per_env x num_envs / wall time.
* ``split``: K more iterations with each phase wrapped in a timer that synchronizes the device before and after it
  (here only, never in the library): ``env_step`` (env.step), ``act`` (policy + critic inference, storing the
  transition's inputs), ``process_env_step`` (storage, bootstrapping, N-P3O's cost bookkeeping), ``logger_step``
  (episode sums), ``returns`` (GAE), ``update`` (epochs x mini-batches, normalizers), ``log`` (per-iteration
  logging) and ``other`` (the loop itself). The synchronizations serialize CPU and GPU, so the split's total is
  slower than end_to_end; its fractions say where the time goes.
"""

from __future__ import annotations

import contextlib
import datetime
import json
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import torch  # noqa: E402

from legged_badminton.utils.atomic import atomic_write_text, check_output_file  # noqa: E402
from legged_badminton.utils.cli import (Parser, SEED, add_compile_mode_flag, add_flag,  # noqa: E402
                                        add_model_compile_flag, build_cfgs, int_in, run_cli, seed_everything)

PHASES = ("env_step", "act", "process_env_step", "logger_step", "returns", "update", "log")


def _sync(device: str) -> None:
    if str(device).startswith("cuda"):
        torch.cuda.synchronize(device)


class PhaseTimers:
    """Wraps the runner's per-phase calls (instance attributes, so the class and the library stay untouched)."""

    def __init__(self, runner, device: str):
        self.device = device
        self.total = {p: 0.0 for p in PHASES}
        self.calls = {p: 0 for p in PHASES}
        self._originals = []
        for owner, attr, phase in ((runner.env, "step", "env_step"), (runner.alg, "act", "act"),
                                   (runner.alg, "process_env_step", "process_env_step"),
                                   (runner.logger, "process_env_step", "logger_step"),
                                   (runner.alg, "compute_returns", "returns"), (runner.alg, "update", "update"),
                                   (runner.logger, "log", "log")):
            self._wrap(owner, attr, phase)

    def _wrap(self, owner, attr: str, phase: str) -> None:
        inner = getattr(owner, attr)
        had_own = attr in vars(owner)
        self._originals.append((owner, attr, inner if had_own else None))

        def timed(*args, **kwargs):
            _sync(self.device)
            t0 = time.perf_counter()
            out = inner(*args, **kwargs)
            _sync(self.device)
            self.total[phase] += time.perf_counter() - t0
            self.calls[phase] += 1
            return out

        setattr(owner, attr, timed)

    def remove(self) -> None:
        for owner, attr, original in reversed(self._originals):
            if original is None:
                delattr(owner, attr)
            else:
                setattr(owner, attr, original)


def _learn(runner, iterations: int) -> None:
    with contextlib.redirect_stdout(open(os.devnull, "w")):  # rsl-rl's per-iteration block: printed, not shown
        runner.learn(iterations)


def _timed_learn(runner, iterations: int, device: str) -> float:
    """Wall time of ``learn(iterations)`` without its closing checkpoint save."""
    saves = []
    save = runner.save

    def timed_save(*args, **kwargs):
        t0 = time.perf_counter()
        save(*args, **kwargs)
        saves.append(time.perf_counter() - t0)

    runner.save = timed_save
    try:
        _sync(device)
        t0 = time.perf_counter()
        _learn(runner, iterations)
        _sync(device)
        wall = time.perf_counter() - t0
    finally:
        del runner.save
    return wall - sum(saves)


def bench(task: str, num_envs: int | None, iterations: int, warmup: int, device: str | None, seed: int,
          compile_mode: str | None = None, model_compile: str | None = None) -> dict:
    from types import SimpleNamespace

    from legged_badminton.rl.loading import build_env, build_runner
    from legged_badminton.utils.progress import configure_warp_output

    configure_warp_output(False)
    args = SimpleNamespace(task=task, num_envs=num_envs, device=device, seed=seed, max_iterations=None,
                           compile_mode=compile_mode, model_compile=model_compile)
    spec, env_cfg, train_cfg, device = build_cfgs(args)
    train_cfg.save_interval = 10**9  # no checkpoint inside the timed windows (training saves every 50: amortized)
    seed_everything(train_cfg.seed)
    t0 = time.perf_counter()
    env = build_env(spec, env_cfg, device, "[bench_train]")
    build_s = time.perf_counter() - t0
    runner = build_runner(env, spec.name, train_cfg, device)
    steps_per_iteration = train_cfg.num_steps_per_env * env.num_envs
    with tempfile.TemporaryDirectory(prefix="bench_train_") as logs:
        runner.set_log_dir(logs)  # TensorBoard logging as in training
        t0 = time.perf_counter()
        if warmup:
            _learn(runner, warmup)
        _sync(device)
        warmup_s = time.perf_counter() - t0
        wall = _timed_learn(runner, iterations, device)
        timers = PhaseTimers(runner, device)
        try:
            split_wall = _timed_learn(runner, iterations, device)
        finally:
            timers.remove()
    phases_ms = {p: 1e3 * timers.total[p] / iterations for p in PHASES}
    phases_ms["other"] = max(0.0, 1e3 * split_wall / iterations - sum(phases_ms.values()))
    split_total = sum(phases_ms.values())
    close = getattr(env, "close", None)
    if callable(close):
        close()
    return {
        "task": spec.name,
        "compile_mode": getattr(env, "torch_compile_mode", None),  # as resolved for the device
        "model_compile": train_cfg.model_compile,
        "algorithm": train_cfg.algorithm.class_name, "num_envs": env.num_envs,
        "num_steps_per_env": train_cfg.num_steps_per_env, "iterations": iterations, "warmup_iterations": warmup,
        "env_build_s": round(build_s, 2), "warmup_s": round(warmup_s, 2),
        "end_to_end": {"iteration_ms": round(1e3 * wall / iterations, 2),
                       "env_steps_per_s": round(iterations * steps_per_iteration / wall)},
        "split": {"iteration_ms": round(split_total, 2),
                  "env_steps_per_s": round(1e3 * steps_per_iteration / split_total),
                  "ms_per_iteration": {k: round(v, 3) for k, v in phases_ms.items()},
                  "fraction": {k: round(v / split_total, 4) for k, v in phases_ms.items()}},
        "device": torch.cuda.get_device_name(device) if str(device).startswith("cuda") else platform.processor()
        or platform.machine(),
        "torch": torch.__version__,
        "date": datetime.date.today().isoformat(),
    }


def format_table(r: dict) -> str:
    lines = [f"{r['task']} ({r['algorithm'].rsplit(':', 1)[-1]}), {r['num_envs']} envs x {r['num_steps_per_env']} "
             f"steps, {r['iterations']} iterations on {r['device']} (env stages: {r.get('compile_mode')}, models "
             f"compiled: {r.get('model_compile') or 'no'})",
             f"end to end: {r['end_to_end']['env_steps_per_s']:,} env-steps/s "
             f"({r['end_to_end']['iteration_ms']:.1f} ms per iteration)",
             f"split (synchronized per phase): {r['split']['env_steps_per_s']:,} env-steps/s",
             "| phase | ms / iteration | share |", "|---|---:|---:|"]
    for k, v in r["split"]["ms_per_iteration"].items():
        lines.append(f"| {k} | {v:.2f} | {100 * r['split']['fraction'][k]:.1f} % |")
    return "\n".join(lines)


def main(argv=None) -> dict:
    p = Parser(description=__doc__, prog="bench_train.py")
    add_flag(p, "--task", default="anymal_badminton")
    add_flag(p, "--num_envs", type=int_in(1), help="default: 4096 on CUDA, 8 on the CPU")
    add_flag(p, "--iterations", type=int_in(1), default=20, help="timed iterations per pass")
    add_flag(p, "--warmup", type=int_in(0), default=2, help="untimed iterations first (compile, kernel loads)")
    add_flag(p, "--device", help="'cuda', 'cuda:N' or 'cpu' (default: cuda if available)")
    add_flag(p, "--seed", type=SEED, default=1)
    add_flag(p, "--json", help="also write the result here")
    add_compile_mode_flag(p)
    add_model_compile_flag(p)
    args = p.parse_args(argv)
    out = check_output_file(args.json, "--json") if args.json else None
    result = bench(args.task, args.num_envs, args.iterations, args.warmup, args.device, args.seed, args.compile_mode,
                   args.model_compile)
    print(format_table(result))
    if out is not None:
        atomic_write_text(out, json.dumps(result, indent=2) + "\n")
    return result


if __name__ == "__main__":
    sys.exit(run_cli(main))
