"""Env throughput of a task with random actions, next to the raw Newton physics rate of the same model.

    python benchmarks/bench_env.py --task anymal_reach --num_envs 1024 4096 8192 [--steps 200] [--json OUT.json]
                                   [--compile_mode reduce-overhead]

For each size, in the same process:
  env      : env.step(random actions) - physics (CUDA graph) + actuator kernel + observations, rewards, resets
  physics  : the captured physics graph alone (decimation x [actuator kernel + SolverMuJoCo step])
  solver   : SolverMuJoCo.step alone, ``decimation`` times (a separately captured graph, no actuator kernel)
Rates are env-steps (control steps) per second, i.e. num_envs x steps / wall time, after warm-up. Each of the three
starts from freshly reset envs and sees the same random-action sequence (physics and solver get the same joint
targets that env.step would set), so all three carry a similar contact load.
"""

from __future__ import annotations

import datetime
import json
import platform
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import torch  # noqa: E402
import warp as wp  # noqa: E402

from legged_badminton.utils.cli import Parser, add_compile_mode_flag, add_flag  # noqa: E402


def _sync(device):
    if device.startswith("cuda"):
        torch.cuda.synchronize()
        wp.synchronize_device(device)


def timed_rate(env, one_step, steps: int, device: str) -> float:
    """Env-steps per second of ``one_step(k)`` for k < steps, from freshly reset envs after 20 untimed steps (also
    from a reset), so that every section starts from the same contact load."""
    all_envs = torch.arange(env.num_envs, device=device)
    env.reset_idx(all_envs)
    for k in range(min(20, steps)):  # warm-up from the reset state (not timed)
        one_step(k)
    env.reset_idx(all_envs)
    _sync(device)
    t = time.perf_counter()
    for k in range(steps):
        one_step(k)
    _sync(device)
    return env.num_envs * steps / (time.perf_counter() - t)


def bench_one(spec, num_envs: int, steps: int, device: str, compile_mode: str | None = None) -> dict:
    """The three rates from the same start (all envs reset) under the same random-action sequence, so that the
    contact load (standing vs fallen robots, which changes the solver's cost) is alike in all three."""
    cfg = spec.env_cfg()
    cfg.num_envs = num_envs
    if compile_mode is not None:
        cfg.torch_compile_mode = compile_mode
    t0 = time.time()
    env = spec.env_class(cfg, device=device)
    build_s = time.time() - t0
    gen = torch.Generator(device=device).manual_seed(0)
    acts = torch.randn(steps, num_envs, env.num_actions, device=device, generator=gen) * 0.5
    n = cfg.sim.decimation

    def set_targets(k):  # what env.step does before its physics (3 small kernels)
        env.actuator.target.copy_(env.default_joint_pos + env.action_scale * acts[k])

    def solver_only():
        for _ in range(n):
            env.solver.step(env.state_0, env.state_1, env.control, None, cfg.sim.dt)
            env.state_0, env.state_1 = env.state_1, env.state_0
        if n % 2 == 1:
            env.state_1.assign(env.state_0)
            env.state_0, env.state_1 = env.state_1, env.state_0

    solver_graph = None
    if device.startswith("cuda"):
        with env._warp_section():
            with wp.ScopedCapture(device=device) as cap:
                solver_only()
        solver_graph = cap.graph

    def run_solver():
        with env._warp_section():
            if solver_graph is not None:
                wp.capture_launch(solver_graph)
            else:
                solver_only()

    env_rate = timed_rate(env, lambda k: env.step(acts[k]), steps, device)
    phys_rate = timed_rate(env, lambda k: (set_targets(k), env.step_physics()), steps, device)
    solver_rate = timed_rate(env, lambda k: (set_targets(k), run_solver()), steps, device)
    mem = torch.cuda.max_memory_allocated() / 2**30 if device.startswith("cuda") else float("nan")
    out = {"num_envs": num_envs, "env_steps_per_s": env_rate, "physics_steps_per_s": phys_rate,
           "solver_steps_per_s": solver_rate, "env_over_physics": phys_rate / env_rate, "build_s": build_s,
           "torch_peak_mem_gib": mem, "compile_mode": getattr(env, "torch_compile_mode", cfg.torch_compile_mode)}
    del env
    return out


def main():
    p = Parser(description=__doc__)
    add_flag(p, "--task", default="anymal_reach")
    add_flag(p, "--num_envs", type=int, nargs="+", default=[1024, 4096, 8192])
    add_flag(p, "--steps", type=int, default=200)
    add_flag(p, "--device", default="cuda:0" if torch.cuda.is_available() else "cpu")
    add_flag(p, "--json", help="write results here")
    add_compile_mode_flag(p)
    add_flag(p, "--verbose", action="store_true", help="Warp's per-module load lines")
    args = p.parse_args()
    from legged_badminton.utils.progress import configure_warp_output

    configure_warp_output(args.verbose)
    from legged_badminton.envs import get_task

    spec = get_task(args.task)
    card = torch.cuda.get_device_name(0) if args.device.startswith("cuda") else platform.processor() or "cpu"
    rows = []
    for n in args.num_envs:
        r = bench_one(spec, n, args.steps, args.device, args.compile_mode)
        rows.append(r)
        print(json.dumps(r), flush=True)
    date = datetime.date.today().isoformat()
    mode = rows[0]["compile_mode"] if rows else args.compile_mode
    print(f"\n{args.task} on {card} ({args.device}), {date}, {args.steps} timed steps, random actions, "
          f"torch_compile_mode {mode}\n")
    print("| envs | env steps/s | physics graph steps/s | solver-only steps/s | physics/env | build s |")
    print("|---:|---:|---:|---:|---:|---:|")
    for r in rows:
        print(f"| {r['num_envs']} | {r['env_steps_per_s']:,.0f} | {r['physics_steps_per_s']:,.0f} | "
              f"{r['solver_steps_per_s']:,.0f} | {r['env_over_physics']:.2f} | {r['build_s']:.1f} |")
    if args.json:
        Path(args.json).write_text(json.dumps({"card": card, "date": date, "task": args.task, "rows": rows}, indent=2))


if __name__ == "__main__":
    main()
