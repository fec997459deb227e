"""Compile the CUDA kernels of the project's Warp modules ahead of time, on a machine without a GPU.

    python benchmarks/gpu_precompile.py --arch 90 --out kernels.tar.xz [--tasks anymal_reach ...]

A fresh GPU machine otherwise spends minutes compiling MuJoCo-Warp's and Newton's kernels on first use (the GPU
sessions here are short). Warp names a compiled module by a hash of its code and options, not of the device, so
the kernels that a CPU run of the same env loads are the kernels a GPU run looks up. This script builds each
task's env on the CPU (a few worlds, a few steps, every module it touches loads), then has Warp compile every
loaded module for the CUDA architecture ``--arch`` (90: H100/H200) into the local kernel cache and packs the CUDA
artifacts (``.cubin`` and ``.meta``) into ``--out``; untar it into the GPU machine's kernel cache
(``$WARP_CACHE_PATH/<warp version>/``). Modules whose code differs on CUDA (device-specific
branches, CUDA-only paths) get a different hash and are compiled there as usual, so a miss costs only time.
"""

from __future__ import annotations

import sys
import tarfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from legged_badminton.utils.cli import Parser, add_flag  # noqa: E402


def main() -> int:
    p = Parser(description=__doc__)
    add_flag(p, "--arch", type=int, nargs="+", default=[90])
    add_flag(p, "--out", required=True, help="tar.xz of the compiled CUDA artifacts")
    add_flag(p, "--tasks", nargs="*", default=["anymal_reach"])
    args = p.parse_args()
    import torch
    import warp as wp

    wp.init()
    from warp._src import context as wpc

    from legged_badminton.envs import get_task

    t0 = time.time()
    for name in args.tasks:
        spec = get_task(name)
        cfg = spec.env_cfg()
        cfg.num_envs = 2
        cfg.sim.graph_capture = "never"
        env = spec.env_class(cfg, device="cpu")
        for _ in range(3):
            env.step(torch.zeros(env.num_actions).expand(2, -1).contiguous())
        print(f"{name}: env built and stepped on the CPU ({time.time() - t0:.0f} s)", flush=True)
    # only what the CPU run loaded (Newton imports many modules an env never launches)
    mods = [m for m in wpc.user_modules.values() if m.kernels and m.execs]
    ok, failed = 0, []
    for m in mods:
        try:
            wp.compile_aot_module(m, arch=args.arch, module_dir=None, use_ptx=False)
            ok += 1
        except Exception as e:  # a module that cannot compile for CUDA here is compiled on the GPU instead
            failed.append(f"{m.name}: {type(e).__name__}: {str(e).splitlines()[0][:120]}")
    print(f"compiled {ok} of {len(mods)} modules for sm_{args.arch} in {time.time() - t0:.0f} s", flush=True)
    for f in failed:
        print("  not compiled:", f)
    cache = Path(wp.config.kernel_cache_dir)
    ids = {m.get_module_identifier() for m in mods}
    files = [f for d in sorted(ids) if (cache / d).is_dir() for f in sorted((cache / d).iterdir())
             if f.suffix in (".cubin", ".meta") or f.name.endswith(".cubin")]
    # A fresh checkout has no .gpu/k yet: make the folder rather than fail after minutes of compiling.
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    with tarfile.open(args.out, "w:xz") as tar:
        for f in files:
            tar.add(f, arcname=str(f.relative_to(cache)))
    print(f"{len(files)} files, {Path(args.out).stat().st_size / 2**20:.1f} MiB -> {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
