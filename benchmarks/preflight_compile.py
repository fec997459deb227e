"""Pre-flight for a GPU session, on the CPU: the env's torch stages compiled by Inductor (the backend CUDA uses; here
it emits C++ instead of Triton, the lowering is the same) step like eager ones.

    python benchmarks/preflight_compile.py --task anymal_badminton [--num_envs 2] [--steps 30]
                                           [--device cuda] [--compile_mode reduce-overhead]

Two envs of the task with the same seed and the same random actions, one eager and one compiled; prints the build
and stepping times and the largest difference of rewards and observations. A lowering error shows up here, in about
two minutes, instead of in the first minute of a GPU call. Exit 3 when the difference exceeds ``--tolerance``;
on CUDA two eager runs are compared too, the noise floor of the GPU physics (atomic contact sums).
On a GPU, ``--compile_mode reduce-overhead`` checks the CUDA-graph replay of the stages against eager stepping.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from legged_badminton.envs.badminton.config import with_trajectory_pool  # noqa: E402
from legged_badminton.utils.cli import Parser, add_compile_mode_flag, add_flag, int_in  # noqa: E402


def rollout(spec, mode: str, num_envs: int, steps: int, device: str = "cpu",
            compile_mode: str = "default") -> tuple[list[torch.Tensor], float, float]:
    """``steps`` steps of seeded random actions; returns per step the rewards and observations (one flat tensor per
    step), the build and step times."""
    cfg = spec.env_cfg()
    cfg.num_envs, cfg.seed, cfg.torch_compile, cfg.torch_compile_mode = num_envs, 3, mode, compile_mode
    if "shuttle" in cfg.commands:  # a small trajectory pool: the build is the pool's simulation otherwise
        with_trajectory_pool(cfg, 256)
    t0 = time.time()
    env = spec.env_class(cfg, device=device)
    build = time.time() - t0
    actions = 0.3 * torch.randn(steps, num_envs, env.num_actions, generator=torch.Generator().manual_seed(0))
    actions = actions.to(device)
    t0 = time.time()
    out = []
    for a in actions:
        obs, rew, _, _ = env.step(a)
        out.append(torch.cat([rew.reshape(-1)] + [obs[g].reshape(-1) for g in sorted(obs.keys())]).cpu())
    env.close()
    return out, build, time.time() - t0


def main() -> int:
    p = Parser(description=__doc__)
    add_flag(p, "--task", default="anymal_badminton")
    add_flag(p, "--num_envs", type=int_in(1), default=2)
    add_flag(p, "--steps", type=int_in(1), default=30)
    add_flag(p, "--tolerance", type=float, default=1e-4, help="largest allowed |compiled - eager|")
    add_flag(p, "--noise_floor", type=int, choices=(0, 1), default=None,
             help="also compare two eager runs (default: on CUDA, whose contact sums use atomics)")
    add_flag(p, "--device", default="cpu")
    add_compile_mode_flag(p, default="default")
    args = p.parse_args()
    from legged_badminton.envs import get_task
    from legged_badminton.utils.progress import configure_warp_output

    configure_warp_output(False)
    spec = get_task(args.task)
    floor = args.noise_floor if args.noise_floor is not None else int(args.device.startswith("cuda"))
    results = {}
    for mode in ("never", "always") + (("never again",) if floor else ()):
        results[mode], build, stepping = rollout(spec, mode.split()[0], args.num_envs, args.steps, args.device,
                                                 args.compile_mode if mode == "always" else "default")
        label = f"inductor ({args.compile_mode})" if mode == "always" else mode.replace("never", "eager")
        print(f"{label}: build {build:.1f} s, {args.steps} steps {stepping:.1f} s", flush=True)

    def per_step(a, b):
        return [float((x - y).abs().max()) for x, y in zip(results[a], results[b])]

    def describe(d):
        first = next((i for i, v in enumerate(d) if v > args.tolerance), None)
        return (f"step 1 {d[0]:.3g}, step 5 {d[min(4, len(d) - 1)]:.3g}, largest {max(d):.3g}, first above "
                f"{args.tolerance:g} at step {'none' if first is None else first + 1}")

    steps_diff = per_step("never", "always")
    diff = max(steps_diff)
    print(f"|inductor - eager| per step: {describe(steps_diff)}")
    if floor:  # the same comparison between two eager runs: how far the physics alone drifts
        print(f"|eager - eager| per step (noise floor): {describe(per_step('never', 'never again'))}")
    if args.compile_mode == "reduce-overhead":  # a stage Inductor could not graph runs without one (logged reason)
        import torch._dynamo as dynamo

        print(f"stages left without CUDA graphs: {dynamo.utils.counters['inductor']['cudagraph_skips']}")
    print(f"{args.task}: largest |inductor - eager| over rewards and observations: {diff:.3g}")
    return 0 if diff <= args.tolerance else 3  # 1 is Python's own exit status on an exception


if __name__ == "__main__":
    sys.exit(main())
