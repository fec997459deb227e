"""Raw physics rate of a task's model under alternative solver and contact settings, and where the time goes.

    python benchmarks/bench_physics_options.py --num_envs 4096 --steps 100 [--variants base feet it6 ...] [--json F]
    python benchmarks/bench_physics_options.py --profile --num_envs 4096      # per-kernel GPU time of the base

Each variant builds the env with its settings and times the captured physics graph (decimation x [actuator kernel
+ SolverMuJoCo step], the ``physics`` column of bench_env.py) from freshly reset envs under the same random-action
sequence. It also reports the constraint rows per world and the solver iterations the worlds needed, so that a
faster setting can be checked for what it gives up. ``--profile`` runs the base eagerly under Warp's CUDA activity
timer and prints the kernels that take the most GPU time.
"""

from __future__ import annotations

import collections
import datetime
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np  # noqa: E402
from bench_env import _sync, timed_rate  # noqa: E402
import torch  # noqa: E402
from legged_badminton.utils.cli import Parser, add_flag  # noqa: E402
import warp as wp  # noqa: E402

FEET = [".._FOOT"]
# name -> (description, {dotted cfg field: value})
VARIANTS = {
    "base": ("current config", {}),
    "legs": ("thighs, shanks and feet touch the terrain (the config before commit 793d21a)",
             {"robot.terrain_collision_bodies": [".._THIGH", ".._SHANK"], "robot.terrain_collision_shapes": None}),
    "feet": ("only the foot spheres touch the terrain", {"robot.terrain_collision_bodies": None,
                                                         "robot.terrain_collision_shapes": FEET}),
    "it6": ("solver iterations 6, line search 6", {"sim.iterations": 6, "sim.ls_iterations": 6}),
    "it4": ("solver iterations 4, line search 4", {"sim.iterations": 4, "sim.ls_iterations": 4}),
    "ls4": ("line search 4", {"sim.ls_iterations": 4}),
    "tol": ("solver tolerance 1e-5", {"sim.tolerance": 1e-5}),
    "njmax100": ("njmax 100", {"sim.njmax": 100}),
    "plane": ("flat plane instead of the heightfield", {"terrain.max_height_diff": 0.0}),
    "elliptic": ("elliptic friction cone", {"sim.cone": "elliptic"}),
    "cg": ("CG solver", {"sim.solver": "cg"}),
    "feet_it6": ("feet only + iterations 6/6", {"robot.terrain_collision_bodies": None,
                                                "robot.terrain_collision_shapes": FEET,
                                                "sim.iterations": 6, "sim.ls_iterations": 6}),
    "feet_plane": ("feet only on a plane", {"robot.terrain_collision_bodies": None,
                                            "robot.terrain_collision_shapes": FEET, "terrain.max_height_diff": 0.0}),
}


def _set(cfg, dotted: str, value) -> None:
    obj = cfg
    *path, last = dotted.split(".")
    for p in path:
        obj = getattr(obj, p)
    if not hasattr(obj, last):
        raise SystemExit(f"bench_physics_options: config has no field {dotted!r}")
    setattr(obj, last, value)


def build(spec, num_envs, device, changes):
    cfg = spec.env_cfg()
    cfg.num_envs = num_envs
    for k, v in changes.items():
        _set(cfg, k, v)
    return spec.env_class(cfg, device=device), cfg


def bench_variant(spec, name, num_envs, steps, device) -> dict:
    desc, changes = VARIANTS[name]
    t0 = time.time()
    env, cfg = build(spec, num_envs, device, changes)
    build_s = time.time() - t0
    gen = torch.Generator(device=device).manual_seed(0)
    acts = torch.randn(steps, num_envs, env.num_actions, device=device, generator=gen) * 0.5
    all_envs = torch.arange(num_envs, device=device)
    d = env.solver.mjw_data

    def one(k):
        env.actuator.target.copy_(env.default_joint_pos + env.action_scale * acts[k])
        env.step_physics()

    rate = timed_rate(env, one, steps, device)
    # what the worlds needed, sampled over a second pass (not timed)
    env.reset_idx(all_envs)
    nefc, niter, ncon, zs = [], [], [], []
    for k in range(steps):
        one(k)
        if k % 10 == 9:
            _sync(device)
            nefc.append(d.nefc.numpy().copy())
            niter.append(d.solver_niter.numpy().copy())
            zs.append(env.body_q[:, env.base_body, 2].cpu().numpy().copy())
    nefc, niter = np.concatenate(nefc), np.concatenate(niter)
    z = np.concatenate(zs)
    out = {"variant": name, "description": desc, "num_envs": num_envs, "physics_steps_per_s": rate,
           "build_s": build_s, "nefc_mean": float(nefc.mean()), "nefc_max": int(nefc.max()),
           "njmax": cfg.sim.njmax, "solver_niter_mean": float(niter.mean()), "solver_niter_max": int(niter.max()),
           "solver_iterations": cfg.sim.iterations, "base_z_mean": float(np.nanmean(z)),
           "nonfinite_worlds": int((~np.isfinite(z)).sum())}
    del env
    return out


def profile(spec, num_envs, steps, device, top=40) -> list[dict]:
    env, cfg = build(spec, num_envs, device, {"sim.graph_capture": "never"})
    gen = torch.Generator(device=device).manual_seed(0)
    for _ in range(10):
        env.actuator.target.copy_(env.default_joint_pos + env.action_scale * 0.5 *
                                  torch.randn(num_envs, env.num_actions, device=device, generator=gen))
        env.step_physics()
    _sync(device)
    wp.timing_begin(cuda_filter=wp.TIMING_KERNEL)
    for _ in range(steps):
        env.actuator.target.copy_(env.default_joint_pos + env.action_scale * 0.5 *
                                  torch.randn(num_envs, env.num_actions, device=device, generator=gen))
        env.step_physics()
    _sync(device)
    results = wp.timing_end()
    per = collections.defaultdict(lambda: [0.0, 0])
    for r in results:
        nm = r.name.split("kernel_")[-1] if "kernel_" in r.name else r.name
        per[r.name][0] += r.elapsed
        per[r.name][1] += 1
    total = sum(v[0] for v in per.values())
    rows = sorted(({"kernel": k, "ms_per_env_step": v[0] / steps, "launches_per_env_step": v[1] / steps,
                    "share": v[0] / total} for k, v in per.items()), key=lambda r: -r["ms_per_env_step"])
    print(f"\nGPU kernel time per env step (eager, {num_envs} envs, {steps} steps): {total / steps:.3f} ms in "
          f"{sum(v[1] for v in per.values()) / steps:.0f} launches")
    for r in rows[:top]:
        print(f"  {r['ms_per_env_step']:8.4f} ms  {r['share'] * 100:5.1f} %  x{r['launches_per_env_step']:5.1f}  {r['kernel'][:110]}")
    return rows


def main():
    p = Parser(description=__doc__)
    add_flag(p, "--task", default="anymal_reach")
    add_flag(p, "--num_envs", type=int, default=4096)
    add_flag(p, "--steps", type=int, default=100)
    add_flag(p, "--variants", nargs="+", default=list(VARIANTS))
    add_flag(p, "--profile", action="store_true")
    add_flag(p, "--device", default="cuda:0" if torch.cuda.is_available() else "cpu")
    add_flag(p, "--json")
    args = p.parse_args()
    for v in args.variants:
        if v not in VARIANTS:
            raise SystemExit(f"bench_physics_options: unknown variant {v!r}; known: {list(VARIANTS)}")
    from legged_badminton.envs import get_task

    spec = get_task(args.task)
    card = torch.cuda.get_device_name(0) if args.device.startswith("cuda") else "cpu"
    out = {"card": card, "date": datetime.date.today().isoformat(), "task": args.task, "rows": []}
    if args.profile:
        out["profile"] = profile(spec, args.num_envs, min(args.steps, 20), args.device)
    for v in args.variants:
        try:
            r = bench_variant(spec, v, args.num_envs, args.steps, args.device)
        except Exception as e:  # one failing variant must not lose the others' numbers
            r = {"variant": v, "error": f"{type(e).__name__}: {e}"}
        out["rows"].append(r)
        print(json.dumps(r), flush=True)
        if args.json:
            Path(args.json).write_text(json.dumps(out, indent=1))
    print(f"\n{args.task} on {card}, {out['date']}, {args.num_envs} envs, {args.steps} timed steps")
    print("| variant | physics env-steps/s | rows/world mean (max) | solver iters mean (max) | base z mean |")
    print("|---|---:|---:|---:|---:|")
    for r in out["rows"]:
        if "error" in r:
            print(f"| {r['variant']} | error: {r['error'][:80]} | | | |")
            continue
        print(f"| {r['variant']} ({r['description']}) | {r['physics_steps_per_s']:,.0f} | {r['nefc_mean']:.1f} "
              f"({r['nefc_max']}) | {r['solver_niter_mean']:.2f} ({r['solver_niter_max']}) | {r['base_z_mean']:.3f} |")


if __name__ == "__main__":
    main()
