"""The penalty weights kappa of N-P3O's constraints and how they move from one update to the next.

``constant``, ``exponential`` and ``linear`` are fixed schedules from ``kappa_init`` up to ``kappa_max``; ``adaptive``
is dual (Lagrange-multiplier) ascent on the rollout's mean cost against the budget. The schedule holds only
constants; the current kappa lives in the algorithm (it is saved and restored with the checkpoint).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import torch

from legged_badminton.errors import ConfigError

KAPPA_SCHEDULES = ("constant", "exponential", "linear", "adaptive")


def check_schedule_args(kind: str, growth: float, ramp_iterations: int, lr: float, kappa_min: float,
                        kappa_init: Sequence[float], budgets: Sequence[float]) -> None:
    """A ConfigError naming the ``algorithm.*`` field that does not fit the chosen schedule."""
    if kind not in KAPPA_SCHEDULES:
        raise ConfigError(f"algorithm.kappa_schedule: expected one of {KAPPA_SCHEDULES}, got {kind!r}")
    if kind == "exponential" and not growth >= 1.0:
        raise ConfigError(f"algorithm.kappa_growth: expected >= 1.0, got {growth}")
    if kind == "linear" and not ramp_iterations >= 1:
        raise ConfigError(f"algorithm.kappa_ramp_iterations: expected >= 1, got {ramp_iterations}")
    if kind == "adaptive":
        if not (isinstance(lr, (int, float)) and lr > 0):
            raise ConfigError(f"algorithm.kappa_lr: expected a number > 0, got {lr!r}")
        if min(budgets) <= 0.0:
            raise ConfigError(
                f"algorithm.kappa_schedule 'adaptive' adapts kappa to the cost relative to the budget and needs "
                f"every budget > 0, got {list(budgets)} (with budget 0 use 'exponential' or 'constant')"
            )
        if not (isinstance(kappa_min, (int, float)) and 0.0 <= kappa_min <= min(kappa_init)):
            raise ConfigError(
                f"algorithm.kappa_min: expected 0 <= kappa_min <= every kappa_init ({list(kappa_init)}), "
                f"got {kappa_min!r}"
            )


@dataclass(frozen=True)
class KappaSchedule:
    """Per constraint (K,) tensors ``init``, ``max`` and ``budgets`` on the algorithm's device, and the scalars of
    the chosen ``kind``."""

    kind: str
    init: torch.Tensor
    max: torch.Tensor
    budgets: torch.Tensor
    growth: float = 1.0004  # exponential: factor per update
    ramp_iterations: int = 1000  # linear: updates from init to max
    lr: float = 0.01  # adaptive: step per unit of relative excess
    min: float = 0.0  # adaptive: lower bound

    def step(self, kappa: torch.Tensor, num_updates: int, rollout_mean_cost: torch.Tensor) -> torch.Tensor:
        """kappa after update number ``num_updates`` (0-based), given the last rollout's mean cost per step (K,)."""
        if self.kind == "exponential":
            return torch.minimum(kappa * self.growth, self.max)
        if self.kind == "linear":
            frac = min(1.0, (num_updates + 1) / self.ramp_iterations)
            return self.init + (self.max - self.init) * frac
        if self.kind == "adaptive":
            # kappa_i grows while the mean cost per step is over budget_i and shrinks while it is under. The error
            # is the relative excess (mean_cost - budget) / budget, clipped to [-1, 1]: unit-free, and one rollout
            # far over budget (rare events, the first random policy) moves kappa by at most lr, so kappa ramps up
            # from init at most as fast as a linear schedule and keeps rising past it until the budget holds. The
            # penalty itself stays N-P3O's normalized clipped surrogate.
            excess = ((rollout_mean_cost - self.budgets) / self.budgets).clamp(-1.0, 1.0)
            return torch.minimum(torch.clamp(kappa + self.lr * excess, min=self.min), self.max)
        return kappa  # constant
