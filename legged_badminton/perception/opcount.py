"""Count the ATen operators a piece of torch code issues (a device-independent proxy for GPU kernel launches).

A CUDA-graph replay of many tiny kernels costs roughly a fixed time per kernel, so for a launch-bound step the
number of kernels, not the FLOPs, sets the time. That number can be measured on the CPU: run the code under a
``TorchDispatchMode`` and count the operators that reach the backend. Operators that only create a view (slicing,
``view``, ``expand``, ``transpose``, ...) or only allocate (``empty``) launch no kernel and are counted apart, so
``OpCount.compute`` is the number that tracks the GPU kernel count. It is an estimate: on CUDA a few operators
launch more than one kernel (a strided ``bmm`` that cuBLAS cannot take as is gets a copy first; ``eye`` is a
fill plus a diagonal write), and a compiled graph fuses many into one. The count is deterministic, unlike a
timing, which makes it testable.

    counts = count_ops(lambda: ekf.step(t, z, detected))
    counts.compute, counts.views, counts.by_op.most_common(5)
"""

from __future__ import annotations

import collections
from dataclasses import dataclass, field
from typing import Callable

from torch.utils._python_dispatch import TorchDispatchMode

# Operators that allocate without writing, or re-view without the alias annotation (no kernel on CUDA).
_NO_KERNEL = frozenset({"empty", "empty_like", "empty_strided", "new_empty", "new_empty_strided", "_unsafe_view"})


def _is_view(func) -> bool:
    """True for operators whose result aliases an input without writing to it (views / metadata changes)."""
    returns = func._schema.returns
    return bool(returns) and all(r.alias_info is not None and not r.alias_info.is_write for r in returns)


@dataclass
class OpCount:
    compute: int = 0  # operators that run a kernel (elementwise, reductions, bmm, copies, in-place/out= writes)
    views: int = 0  # views, metadata changes and allocations (no kernel)
    by_op: collections.Counter = field(default_factory=collections.Counter)  # compute operators by name

    @property
    def total(self) -> int:
        return self.compute + self.views


class _Counter(TorchDispatchMode):
    def __init__(self):
        super().__init__()
        self.result = OpCount()

    def __torch_dispatch__(self, func, types, args=(), kwargs=None):
        name = func.overloadpacket.__name__
        if _is_view(func) or name in _NO_KERNEL:
            self.result.views += 1
        else:
            self.result.compute += 1
            self.result.by_op[name] += 1
        return func(*args, **(kwargs or {}))


def count_ops(fn: Callable[[], object]) -> OpCount:
    """Run ``fn()`` once and count the ATen operators it dispatches (eager mode; see the module docstring)."""
    mode = _Counter()
    with mode:
        fn()
    return mode.result
