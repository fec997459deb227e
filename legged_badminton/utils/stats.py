"""Logging statistics accumulated on the env's device and read back to the host only every few steps.

Per-episode and per-event values (episode reward sums of the envs that reset, reach errors of the envs that swung)
are a variable number of entries per step. Selecting them by boolean index (``values[done]``) or testing
``len(ids) > 0`` makes the host wait for the GPU every step, which serializes the CPU's kernel launches with the
GPU's work. Here each key keeps a running sum and count (or a running maximum) as device tensors; :meth:`emit`
turns them into means with one host read, and the env calls it every ``EnvCfg.log_interval`` steps.
"""

from __future__ import annotations

import torch


class StepStats:
    def __init__(self, device: str | torch.device):
        self.device = device
        self._sum: dict[str, torch.Tensor] = {}
        self._count: dict[str, torch.Tensor] = {}
        self._max: dict[str, torch.Tensor] = {}

    def add_mean(self, key: str, values: torch.Tensor, mask: torch.Tensor | None = None) -> None:
        """Add ``values`` (any shape; a 0-d tensor counts once) to the mean of ``key``; ``mask`` selects entries."""
        v = values.float()
        if mask is None:
            s, c = v.sum(), torch.full((), float(max(v.numel(), 1)), device=v.device)
        else:
            s, c = torch.where(mask, v, torch.zeros_like(v)).sum(), mask.sum().float()
        if key in self._sum:
            self._sum[key] += s
            self._count[key] += c
        else:
            self._sum[key], self._count[key] = s.clone(), c.clone()

    def add_max(self, key: str, value: torch.Tensor) -> None:
        """Running maximum of ``key`` (``value``: any shape)."""
        m = value.float().max()
        self._max[key] = torch.maximum(self._max[key], m) if key in self._max else m.clone()

    def emit(self) -> dict[str, torch.Tensor]:
        """Means (0-d tensors) of the keys that received at least one entry, and maxima; then clear. One host read."""
        out: dict[str, torch.Tensor] = {}
        keys = list(self._sum)
        if keys:
            counts = torch.stack([self._count[k] for k in keys]).cpu()
            for i, k in enumerate(keys):
                if counts[i] > 0:
                    out[k] = self._sum[k] / counts[i]
        out.update(self._max)
        self._sum, self._count, self._max = {}, {}, {}
        return out

    def clear(self) -> None:
        self._sum, self._count, self._max = {}, {}, {}
