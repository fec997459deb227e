"""Compiling the env's torch stages: Inductor fusion, and optionally CUDA graphs over the fused kernels.

On an H100 the compiled badminton step is bound by the host, not the GPU (docs/performance.md, "Where the step's
time goes"): the host spends about 4.5 ms launching the post-physics stage's fused kernels while the GPU needs 0.3 ms
for them. ``EnvCfg.torch_compile_mode = "reduce-overhead"`` replays the stages as CUDA graphs (Inductor's cudagraph
trees), one launch per stage. CUDA graphs bake in every tensor's address, so the env's persistent tensors, which the
stages read and update in place, are marked static (``torch._dynamo.mark_static_address``); otherwise Inductor would
copy each into a placeholder on every call and skip the graphs of stages that mutate them. Outputs of a replay live in
the graph's memory and are overwritten by the next step: ``LeggedEnv.step`` hands out copies.

The rule that follows: **stages update persistent state in place.** Every tensor the env, its command terms, the
perception and the actuators keep from one step to the next keeps its identity (its address) for the env's life.
A stage that *rebinds* one (``self.x = torch.where(m, new, self.x)``, ``self.x = self.x + 1``, a new dataclass of
tensors, ``self.last = self.cur``) makes it a graph output, and the next replay overwrites it under whoever still
reads it ("accessing tensor output of CUDAGraphs that has been overwritten by a subsequent run"). So:

    self.x.copy_(torch.where(m, new, self.x))       # a masked update
    self.x.masked_fill_(m, 0.0); self.n.add_(1)      # method calls, also for ``+=``/``|=`` on attributes:
                                                     # Dynamo stores the result back and breaks the identity
    self.last.copy_(self.cur); self.cur.copy_(new)   # a snapshot is a copy into its own buffer, never an alias

and buffers are allocated one per field (never one zeros tensor shared by several names). Derived state
(``LeggedEnv._refresh``) is views of the physics state made once, or buffers copied into. The exceptions are the
shapes that legitimately change, outside the steady state: the random block of ``LeggedEnv._run_stage`` (drawn
per call, widened once if a stage takes more columns) and the shuttle pool grown by the evaluation
(``ShuttleCommand.add_trajectories``, before the first step). tests/test_state_in_place.py checks the rule: every
path of :func:`persistent_tensor_paths` holds the same tensor through steps, resets, pushes and swings.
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


def persistent_tensor_paths(root, device: torch.device | str) -> list[tuple[str, torch.Tensor]]:
    """(path, tensor) for every tensor on ``device`` reachable from ``root`` through the project's own objects
    (attributes, dataclass fields, slots), dicts, lists and tuples, e.g.
    ``"command_manager.terms.shuttle.perception.stream.phase"``. Objects of other libraries (Newton's model, Warp
    arrays, rsl-rl) are not entered. A tensor reachable by several paths is listed under each (aliases); an object
    reachable by several paths is entered once, under the first path found (the order is that of the attributes)."""
    device = torch.device(device)
    found, seen, stack = [], set(), [("", root)]
    while stack:
        path, obj = stack.pop()
        if isinstance(obj, torch.Tensor):
            if obj.device.type == device.type and (device.index is None or obj.device.index == device.index):
                found.append((path, obj))
            continue
        if id(obj) in seen:
            continue
        seen.add(id(obj))
        children = []
        if isinstance(obj, dict):
            children = [(str(k), v) for k, v in obj.items()]
        elif isinstance(obj, tuple) and hasattr(obj, "_fields"):  # a NamedTuple: its fields by name
            children = [(k, getattr(obj, k)) for k in obj._fields]
        elif isinstance(obj, (list, tuple)):
            children = [(f"[{i}]", v) for i, v in enumerate(obj)]
        elif type(obj).__module__.startswith("legged_badminton"):
            names = {}
            if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
                names.update((f.name, None) for f in dataclasses.fields(obj))
            names.update((k, None) for k in getattr(obj, "__dict__", {}))
            names.update((k, None) for k in getattr(type(obj), "__slots__", ()) if hasattr(obj, k))
            children = [(k, getattr(obj, k)) for k in names]
        for name, child in reversed(children):  # depth first, in the children's order
            sep = "" if not path or name.startswith("[") else "."
            stack.append((f"{path}{sep}{name}", child))
    return found


def persistent_tensors(root, device: torch.device | str) -> list[torch.Tensor]:
    """Every tensor on ``device`` reachable from ``root`` (see :func:`persistent_tensor_paths`), each once: the
    env's buffers, its command terms' and managers' state, the perception's filters."""
    unique = {}
    for _, t in persistent_tensor_paths(root, device):
        unique.setdefault(id(t), t)
    return list(unique.values())


def mark_static(root, device) -> int:
    """Mark the persistent tensors of ``root`` as static addresses for CUDA graphs; returns how many. Idempotent:
    the env marks again at its first steps, which create the buffers that are made lazily."""
    tensors = persistent_tensors(root, device)
    for t in tensors:
        torch._dynamo.mark_static_address(t)
    return len(tensors)
