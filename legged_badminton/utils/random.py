"""Uniform random numbers drawn ahead of a compiled stage and handed out column by column.

``torch.compile`` cannot trace a ``torch.Generator`` (every ``torch.rand(..., generator=g)`` is a graph break), yet
the env's draws must follow its seeded generator. So a stage receives one (num_envs, k) block of U[0, 1) numbers,
drawn with the generator just before it runs, and takes its columns in a fixed order. The block's width is learned
on the first call (``u=None``: every take draws directly from the generator) and reused from then on.
"""

from __future__ import annotations

import torch


class Uniforms:
    def __init__(self, u: torch.Tensor | None, n: int, generator: torch.Generator, device):
        self.u, self.n, self.generator, self.device = u, n, generator, device
        self.col = 0

    def take(self, k: int) -> torch.Tensor:
        """(n, k) U[0, 1) numbers, the next ``k`` columns of the block."""
        start, self.col = self.col, self.col + k
        if self.u is not None and self.col <= self.u.shape[1]:
            return self.u[:, start:self.col]
        # learning the width (or a block too narrow): straight from the generator
        return torch.rand(self.n, k, device=self.device, generator=self.generator)

    def take1(self) -> torch.Tensor:
        """(n,) U[0, 1) numbers."""
        return self.take(1)[:, 0]

    def take_like(self, x: torch.Tensor) -> torch.Tensor:
        """U[0, 1) numbers shaped like ``x`` (num_envs, ...)."""
        width = x[0].numel() if x.dim() > 1 else 1
        return self.take(width).reshape(x.shape)
