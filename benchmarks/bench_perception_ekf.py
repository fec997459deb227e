"""Benchmark: batched shuttle EKF update + prediction per control step (target <= 0.2 ms for 4096 envs on GPU).

    python benchmarks/bench_perception_ekf.py                 # cuda if available, else cpu
    python benchmarks/bench_perception_ekf.py --device cpu --num-envs 256 --steps 200

One timed step = copy this step's measurements into the static input buffer + ShuttleEKF.step (reset check,
RK4 prediction with Jacobian, covariance propagation, gated Joseph update, two-point init) for all envs, 70 % of
them detecting. On CUDA the step is captured once in a CUDA graph and replayed; eager timings are printed too.
Timing uses CUDA events after warm-up and synchronisation.

"ops per step" is the number of ATen operators one eager step dispatches, views and allocations excluded
(``legged_badminton.perception.opcount``): device-independent, deterministic, and on CUDA about the number of
kernels, which sets the time of a launch-bound graph replay. On CUDA the kernels (and memsets/memcpys) of one
eager step are also counted with the profiler.
"""

from __future__ import annotations

import platform
import sys
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # runnable from a checkout, installed or not

from legged_badminton.perception import ShuttleEKF, TrajectoryPool, TrajectoryPoolConfig  # noqa: E402
from legged_badminton.perception.opcount import count_ops  # noqa: E402
from legged_badminton.utils.cli import Parser, add_flag  # noqa: E402


def make_inputs(n, steps, device, dtype, dt):
    gen = torch.Generator().manual_seed(0)
    pool = TrajectoryPool.generate(TrajectoryPoolConfig(num_trajectories=512, dt=dt), gen, dtype=dtype)
    h = torch.full((n,), 1.6, dtype=dtype)
    idx = pool.sample_for_height(h, gen)
    track = pool.align(idx, h, 1.0 + torch.rand(n, generator=gen, dtype=dtype))
    P, _, flying = pool.lookup_sequence(track, 0.0, steps)
    z = P + 0.04 * torch.randn(P.shape, generator=gen, dtype=dtype)
    det = flying & (torch.rand(flying.shape, generator=gen) < 0.7)
    return z.transpose(0, 1).contiguous().to(device), det.transpose(0, 1).contiguous().to(device)


def cuda_activities_per_step(fn) -> int:
    """GPU activities (kernels, memsets, memcpys) recorded by the profiler during one call of ``fn``."""
    from torch.profiler import ProfilerActivity, profile

    torch.cuda.synchronize()
    with profile(activities=[ProfilerActivity.CUDA]) as prof:
        fn()
        torch.cuda.synchronize()
    return sum(1 for e in prof.events() if e.device_type == torch.autograd.DeviceType.CUDA)


def main():
    ap = Parser()
    add_flag(ap, "--device", default="cuda" if torch.cuda.is_available() else "cpu")
    add_flag(ap, "--num-envs", type=int, default=4096)
    add_flag(ap, "--steps", type=int, default=1000)
    add_flag(ap, "--dt", type=float, default=0.01)
    add_flag(ap, "--no-graph", action="store_true")
    add_flag(ap, "--compile", action="store_true", help="torch.compile the filter step (fused kernels)")
    args = ap.parse_args()
    dev, n, dt = torch.device(args.device), args.num_envs, args.dt
    dtype = torch.float32
    Z, D = make_inputs(n, 200, dev, dtype, dt)
    ekf = ShuttleEKF(n, device=dev, dtype=dtype, compile=args.compile)
    t_buf = torch.zeros(n, device=dev, dtype=dtype)
    z_buf, d_buf = Z[0].clone(), D[0].clone()

    def one_step():
        t_buf.add_(dt)
        ekf.step(t_buf, z_buf, d_buf)

    name = torch.cuda.get_device_name(dev) if dev.type == "cuda" else platform.processor() or platform.machine()
    print(f"device: {dev} ({name}), torch {torch.__version__}, num_envs {n}, dtype float32, "
          f"torch.compile {'on' if args.compile else 'off'}")
    # Operator count of one eager step (a separate eager filter, so that a compiled one is not traced twice).
    counted = ShuttleEKF(n, device=dev, dtype=dtype)
    for k in range(3):
        counted.step(torch.full((n,), (k + 1) * dt, device=dev, dtype=dtype), Z[k], D[k])
    t_next = torch.full((n,), 4 * dt, device=dev, dtype=dtype)
    ops = count_ops(lambda: counted.step(t_next, Z[3], D[3]))
    print(f"ops per step: {ops.compute} (eager ATen operators of ShuttleEKF.step; plus {ops.views} "
          f"views/allocations, no kernel)")
    if dev.type == "cuda":
        s = torch.cuda.Stream()
        s.wait_stream(torch.cuda.current_stream())
        with torch.cuda.stream(s):
            for k in range(30):
                z_buf.copy_(Z[k % 200]); d_buf.copy_(D[k % 200])
                one_step()
        torch.cuda.current_stream().wait_stream(s)
        torch.cuda.synchronize()
        try:
            print(f"GPU activities per step (profiler: kernels + memsets + memcpys, incl. the input copy): "
                  f"{cuda_activities_per_step(one_step)}")
        except (RuntimeError, AttributeError) as e:  # profiler unavailable (e.g. no CUPTI): timing still runs
            print(f"GPU activity count unavailable: {e}")

        def timed(fn, steps):
            start, end = torch.cuda.Event(enable_timing=True), torch.cuda.Event(enable_timing=True)
            start.record()
            for k in range(steps):
                z_buf.copy_(Z[k % 200]); d_buf.copy_(D[k % 200])
                fn()
            end.record()
            torch.cuda.synchronize()
            return start.elapsed_time(end) / steps

        eager = timed(one_step, min(args.steps, 300))
        print(f"eager:      {eager * 1e3:8.1f} us per control step")
        if not args.no_graph:
            graph = torch.cuda.CUDAGraph()
            with torch.cuda.graph(graph):
                one_step()
            for _ in range(10):
                graph.replay()
            torch.cuda.synchronize()
            g_ms = timed(graph.replay, args.steps)
            print(f"cuda graph: {g_ms * 1e3:8.1f} us per control step  (target <= 200 us)")
            print(f"tracking envs at the end: {int(ekf.tracking.sum())}/{n}")
    else:
        for k in range(10):
            one_step()
        t0 = time.perf_counter()
        for k in range(args.steps):
            z_buf.copy_(Z[k % 200]); d_buf.copy_(D[k % 200])
            one_step()
        ms = (time.perf_counter() - t0) / args.steps * 1e3
        print(f"eager (cpu, {torch.get_num_threads()} threads): {ms * 1e3:8.1f} us per control step")
        print(f"tracking envs at the end: {int(ekf.tracking.sum())}/{n}")


if __name__ == "__main__":
    main()
