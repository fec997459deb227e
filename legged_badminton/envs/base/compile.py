"""Compiling the env's torch stages: Inductor fusion, and optionally CUDA graphs over the fused kernels.

On an H100 the compiled badminton step is bound by the host, not the GPU (docs/performance.md, "Where the step's
time goes"): the host spends about 4.5 ms launching the post-physics stage's fused kernels while the GPU needs 0.3 ms
for them. ``EnvCfg.torch_compile_mode = "reduce-overhead"`` replays the stages as CUDA graphs (Inductor's cudagraph
trees), one launch per stage. CUDA graphs bake in every tensor's address, so the env's persistent tensors, which the
stages read and update in place, are marked static (``torch._dynamo.mark_static_address``); otherwise Inductor would
copy each into a placeholder on every call and skip the graphs of stages that mutate them. Outputs of a replay live in
the graph's memory and are overwritten by the next step: ``LeggedEnv.step`` hands out copies.
"""

from __future__ import annotations

import dataclasses

import torch


def compile_stages(stages, backend: str, mode: str):
    """``torch.compile`` each stage with static shapes; ``mode`` is Inductor's (EnvCfg.validate checks it)."""
    # the push flag is the only Python value the stages branch on (two graphs). Dynamo keeps its graphs per code
    # object, shared by every env of the process: each env size adds two, and past the default limit (8) the stage
    # would silently run eagerly (a size sweep in one process)
    import torch._dynamo as dynamo

    dynamo.config.recompile_limit = max(dynamo.config.recompile_limit, 64)
    kwargs = {} if mode == "default" else {"mode": mode}
    return tuple(torch.compile(f, dynamic=False, backend=backend, **kwargs) for f in stages)


def persistent_tensors(root, device: torch.device | str) -> list[torch.Tensor]:
    """Every tensor on ``device`` reachable from ``root`` through the project's own objects (attributes, dataclass
    fields), dicts, lists and tuples: the env's buffers, its command terms' and managers' state, the perception's
    filters. Objects of other libraries (Newton's model, Warp arrays, rsl-rl) are not entered."""
    device = torch.device(device)
    found, seen, stack = [], set(), [root]
    while stack:
        obj = stack.pop()
        if id(obj) in seen:
            continue
        seen.add(id(obj))
        if isinstance(obj, torch.Tensor):
            if obj.device.type == device.type and (device.index is None or obj.device.index == device.index):
                found.append(obj)
        elif isinstance(obj, dict):
            stack.extend(obj.values())
        elif isinstance(obj, (list, tuple)):
            stack.extend(obj)
        elif type(obj).__module__.startswith("legged_badminton"):
            if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
                stack.extend(getattr(obj, f.name) for f in dataclasses.fields(obj))
            if hasattr(obj, "__dict__"):
                stack.extend(vars(obj).values())
            for name in getattr(type(obj), "__slots__", ()):
                if hasattr(obj, name):
                    stack.append(getattr(obj, name))
    return found


def mark_static(root, device) -> int:
    """Mark the persistent tensors of ``root`` as static addresses for CUDA graphs; returns how many. Idempotent:
    the env marks again at its first steps, which create the buffers that are made lazily."""
    tensors = persistent_tensors(root, device)
    for t in tensors:
        torch._dynamo.mark_static_address(t)
    return len(tensors)
