"""Rollout storage with per-constraint cost buffers, on top of rsl-rl's ``RolloutStorage``."""

from __future__ import annotations

from collections.abc import Generator

import torch
from tensordict import TensorDict
from rsl_rl.storage import RolloutStorage

from legged_badminton.errors import ConfigError


class CostRolloutStorage(RolloutStorage):
    """``RolloutStorage`` ("rl" mode) plus costs, cost values, cost returns and cost advantages, each (T, N, K)."""

    class Transition(RolloutStorage.Transition):
        def __init__(self) -> None:
            super().__init__()
            self.costs: torch.Tensor | None = None
            """Costs of the step (N, K), bootstrapped on time-outs."""
            self.cost_values: torch.Tensor | None = None
            """Cost-critic estimates at the current step (N, K)."""

    class Batch(RolloutStorage.Batch):
        def __init__(
            self,
            cost_values: torch.Tensor | None = None,
            cost_advantages: torch.Tensor | None = None,
            cost_returns: torch.Tensor | None = None,
            **kwargs,
        ) -> None:
            super().__init__(**kwargs)
            self.cost_values = cost_values
            self.cost_advantages = cost_advantages
            self.cost_returns = cost_returns

    def __init__(
        self,
        num_envs: int,
        num_transitions_per_env: int,
        obs: TensorDict,
        actions_shape: tuple[int, ...] | list[int],
        num_constraints: int,
        device: str = "cpu",
    ) -> None:
        if num_constraints <= 0:
            raise ConfigError(f"CostRolloutStorage.num_constraints: expected >= 1, got {num_constraints}")
        super().__init__("rl", num_envs, num_transitions_per_env, obs, actions_shape, device)
        self.num_constraints = num_constraints
        shape = (num_transitions_per_env, num_envs, num_constraints)
        self.costs = torch.zeros(shape, device=self.device)
        self.cost_values = torch.zeros(shape, device=self.device)
        self.cost_returns = torch.zeros(shape, device=self.device)
        self.cost_advantages = torch.zeros(shape, device=self.device)
        """Normalized per constraint after ``NP3O.compute_returns``."""

    def add_transition(self, transition: Transition) -> None:  # type: ignore[override]
        # Write the cost fields at the current cursor before the base class advances it.
        if self.step < self.num_transitions_per_env:
            self.costs[self.step].copy_(transition.costs)  # type: ignore[arg-type]
            self.cost_values[self.step].copy_(transition.cost_values)  # type: ignore[arg-type]
        super().add_transition(transition)

    def mini_batch_generator(self, num_mini_batches: int, num_epochs: int = 8) -> Generator[Batch, None, None]:
        """Shuffled flat mini-batches like the base class, carrying the cost fields with the same indices."""
        batch_size = self.num_envs * self.num_transitions_per_env
        mini_batch_size = batch_size // num_mini_batches
        if mini_batch_size == 0:
            raise ConfigError(f"num_mini_batches ({num_mini_batches}) exceeds the rollout size ({batch_size})")
        indices = torch.randperm(num_mini_batches * mini_batch_size, device=self.device)

        observations = self.observations.flatten(0, 1)
        flat = {
            "actions": self.actions.flatten(0, 1),
            "values": self.values.flatten(0, 1),
            "returns": self.returns.flatten(0, 1),
            "old_actions_log_prob": self.actions_log_prob.flatten(0, 1),
            "advantages": self.advantages.flatten(0, 1),
            "cost_values": self.cost_values.flatten(0, 1),
            "cost_returns": self.cost_returns.flatten(0, 1),
            "cost_advantages": self.cost_advantages.flatten(0, 1),
        }
        old_distribution_params = tuple(p.flatten(0, 1) for p in self.distribution_params)  # type: ignore[union-attr]

        for _ in range(num_epochs):
            for i in range(num_mini_batches):
                idx = indices[i * mini_batch_size : (i + 1) * mini_batch_size]
                yield CostRolloutStorage.Batch(
                    observations=observations[idx],  # type: ignore[arg-type]
                    old_distribution_params=tuple(p[idx] for p in old_distribution_params),
                    **{k: v[idx] for k, v in flat.items()},
                )

    def recurrent_mini_batch_generator(self, num_mini_batches: int, num_epochs: int = 8):  # type: ignore[override]
        raise ConfigError("NP3O supports feed-forward models only; recurrent actor/critic are not implemented")
