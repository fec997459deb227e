"""Logging statistics accumulated on the env's device and read back to the host only every few steps.

Per-episode and per-event values (episode reward sums of the envs that reset, reach errors of the envs that swung)
are a variable number of entries per step. Selecting them by boolean index (``values[done]``) or testing
``len(ids) > 0`` makes the host wait for the GPU every step, which serializes the CPU's kernel launches with the
GPU's work. Instead, a step collects its statistics in a :class:`StatBatch` (a masked sum and a count per key, or a
maximum), stacked into a few tensors; :class:`StepStats` adds the batches up on the device, and :meth:`StepStats.emit`
turns them into means with one host read. The env emits every ``EnvCfg.log_interval`` steps.
"""

from __future__ import annotations

import torch


class StatBatch:
    """One step's statistics. Plain Python lists of tensors: it also works inside ``torch.compile``d code."""

    def __init__(self):
        self.keys: list[str] = []
        self.sums: list[torch.Tensor] = []
        self.counts: list[torch.Tensor] = []
        self.max_keys: list[str] = []
        self.maxes: list[torch.Tensor] = []

    def add_mean(self, key: str, values: torch.Tensor, mask: torch.Tensor | None = None) -> None:
        """``values`` (any shape; a 0-d tensor counts once) enter the mean of ``key``; ``mask`` selects entries."""
        v = values.float()
        if mask is None:
            self.sums.append(v.sum())
            self.counts.append(torch.full((), float(max(v.numel(), 1)), device=v.device))
        else:
            self.sums.append(torch.where(mask, v, torch.zeros_like(v)).sum())
            self.counts.append(mask.sum().float())
        self.keys.append(key)

    def add_max(self, key: str, value: torch.Tensor) -> None:
        self.max_keys.append(key)
        self.maxes.append(value.float().max())

    def stacked(self):
        """(keys, sums (K,), counts (K,), max_keys, maxes (M,) or None)."""
        sums = torch.stack(self.sums) if self.sums else None
        counts = torch.stack(self.counts) if self.counts else None
        maxes = torch.stack(self.maxes) if self.maxes else None
        return tuple(self.keys), sums, counts, tuple(self.max_keys), maxes


class StepStats:
    """Running sums and counts (and maxima) of the batches of many steps, on the device. A maximum is the maximum
    over the whole emission window (not a mean of per-step maxima)."""

    def __init__(self, device: str | torch.device):
        self.device = device
        self._acc: dict[tuple[str, ...], list[torch.Tensor]] = {}
        self._max: dict[tuple[str, ...], torch.Tensor] = {}

    def add(self, batch) -> None:
        """Add a :class:`StatBatch` or the tuple of its :meth:`StatBatch.stacked`."""
        keys, sums, counts, max_keys, maxes = batch.stacked() if isinstance(batch, StatBatch) else batch
        if keys:
            acc = self._acc.get(keys)
            if acc is None:
                self._acc[keys] = [sums.clone(), counts.clone()]
            else:  # out of place: a window may mix inference-mode steps (evaluation, rollouts) and ordinary ones
                self._acc[keys] = [acc[0] + sums, acc[1] + counts]
        if max_keys:
            m = self._max.get(max_keys)
            self._max[max_keys] = maxes.clone() if m is None else torch.maximum(m, maxes)

    def emit(self) -> dict[str, torch.Tensor]:
        """Means (0-d tensors) of the keys that received at least one entry, and maxima; then clear. One host read
        per key set (a step has one)."""
        out: dict[str, torch.Tensor] = {}
        for keys, (sums, counts) in self._acc.items():
            host = counts.cpu()
            for i, k in enumerate(keys):
                if host[i] > 0:
                    out[k] = sums[i] / host[i]
        for keys, maxes in self._max.items():
            for i, k in enumerate(keys):
                out[k] = maxes[i]
        self.clear()
        return out

    def clear(self) -> None:
        self._acc, self._max = {}, {}
