"""Constraint rows per world (MuJoCo-Warp ``nefc``) of a task, with and without ``robot.terrain_collision_bodies``.

    python benchmarks/bench_contact_rows.py [--task anymal_reach] [--num_envs 16] [--steps 300]

Two cases per setting: random actions from the default pose (std 1.0), and robots dropped on their side (the frames
before a fall terminates). Rows per world must stay below ``sim.njmax``; rows beyond it are dropped by the solver.
Runs on the CPU (the counts do not depend on the device).
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402
import torch  # noqa: E402

from legged_badminton.envs import get_task  # noqa: E402
from legged_badminton.utils.cli import Parser, add_flag  # noqa: E402


def rows_random(spec, legs_only, n, steps):
    cfg = spec.env_cfg()
    cfg.num_envs, cfg.domain_rand.push_interval_s = n, None
    if not legs_only:
        cfg.robot.terrain_collision_bodies = None
    env = spec.env_class(cfg, device="cpu")
    g = torch.Generator().manual_seed(0)
    rows = []
    for _ in range(steps):
        env.step(torch.randn(n, env.num_actions, generator=g))
        rows.append(env.solver.mjw_data.nefc.numpy().copy())
    return np.stack(rows), env


def rows_fallen(env, substeps=20):
    half = math.radians(90) / 2
    env.reset_idx(torch.arange(env.num_envs))
    env.joint_q_all[:, 2] = env.env_origins[:, 2] + 0.2
    env.joint_q_all[:, 3:7] = torch.tensor([math.sin(half), 0.0, 0.0, math.cos(half)])
    rows = []
    for _ in range(substeps):
        env.step_physics()
        rows.append(env.solver.mjw_data.nefc.numpy().copy())
    return np.stack(rows)


def main():
    ap = Parser(description=__doc__.splitlines()[0])
    add_flag(ap, "--task", default="anymal_reach")
    add_flag(ap, "--num_envs", type=int, default=16)
    add_flag(ap, "--steps", type=int, default=300)
    a = ap.parse_args()
    spec = get_task(a.task)
    print("| terrain contacts | case | rows per world, mean | max | njmax |\n|---|---|---:|---:|---:|")
    for legs_only in (False, True):
        r, env = rows_random(spec, legs_only, a.num_envs, a.steps)
        f = rows_fallen(env)
        label = "configured bodies" if legs_only else "every collision shape"
        nj = env.cfg.sim.njmax
        print(f"| {label} | {a.num_envs} envs x {a.steps} steps, random actions | {r.mean():.1f} | {r.max()} | {nj} |")
        print(f"| {label} | {a.num_envs} robots on their side, 20 substeps | {f.mean():.1f} | {f.max()} | {nj} |")


if __name__ == "__main__":
    main()
