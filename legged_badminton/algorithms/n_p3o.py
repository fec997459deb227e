"""N-P3O (Lee et al. 2023): normalized penalized PPO for constrained RL, as a subclass of rsl-rl 5.5.1's PPO.

Per constraint i with per-step cost c_i >= 0, budget b_i (allowed average cost per step) and cost critic head V_Ci:

* cost GAE: ``A_Ci`` by GAE(gamma, lambda) on ``c_i`` with ``V_Ci``; ``R_Ci = A_Ci + V_Ci``;
* normalization over the rollout: ``mu_i = mean(A_Ci)``, ``sigma_i = std(A_Ci)``, ``Â_Ci = (A_Ci - mu_i) / sigma_i``;
* normalized violation: ``viol_i = ((1 - gamma) J_Ci - b_i) / sigma_i`` with ``J_Ci = mean(R_Ci)`` (the paper adds
  ``mu_i`` to the numerator, ``violation_adv_mean=True``; see ``compute_returns`` for why that is off by default);
* clipped pessimistic cost surrogate: ``L_Ci = E[max(r Â_Ci, clip(r, 1-eps, 1+eps) Â_Ci) - Â_Ci] + viol_i`` per
  mini-batch; the ``- Â_Ci`` (``cost_control_variate``, on by default, not in the paper) has rollout mean 0 and no
  gradient, it removes the mini-batch's sampling noise of ``mean(Â_Ci)`` from the value the relu gate sees;
* loss = (PPO surrogate + ``sum_i kappa_i relu(L_Ci)``) / (1 + ``sum_i kappa_i``) (``normalize_policy_loss``, on by
  default; the paper has no denominator) - entropy bonus + value losses (``cost_value_loss_coef`` for the cost critic);
* kappa per update: ``constant``, ``exponential``, ``linear`` (fixed schedules up to ``kappa_max``) or ``adaptive``
  (dual ascent on the rollout's mean cost vs the budget; ``kappa_schedule.py``).

Use it with the plain ``rsl_rl.runners.OnPolicyRunner``: select it with
``train_cfg["algorithm"]["class_name"] = "legged_badminton.algorithms.n_p3o:NP3O"``. No runner subclass is needed:
the runner only calls ``act / process_env_step / compute_returns / update / save / load / broadcast_parameters``,
all of which this class overrides, and it logs every entry of the dict ``update()`` returns under ``Loss/<key>``;
that is where the per-constraint statistics (``<name>/kappa``, ``<name>/violation_rate``, ...) and the
state-dependent std spread (``action_std_spread``) show up in TensorBoard.

The env must expose ``env.constraint_manager`` (a ``ConstraintManager``) and put its costs into
``extras["costs"]`` (num_envs x num_constraints) every step; see ``constraints.py`` for the cost convention.
"""

from __future__ import annotations

import inspect
from collections.abc import Sequence
from dataclasses import dataclass
from itertools import chain

import torch
import torch.nn as nn
from tensordict import TensorDict
from rsl_rl.algorithms import PPO
from rsl_rl.env import VecEnv
from rsl_rl.models import MLPModel
from rsl_rl.utils import compile_model, reduce_gradients_in_buckets, resolve_class, resolve_obs_groups

from legged_badminton.algorithms.constraints import ConstraintManager
from legged_badminton.algorithms.cost_storage import CostRolloutStorage
from legged_badminton.algorithms.kappa_schedule import KappaSchedule, check_schedule_args
from legged_badminton.errors import ConfigError, InputError


@dataclass
class _MiniBatchLosses:
    """The loss terms of one mini-batch: ``total`` is minimized, the scalars are logged, ``loss_c`` (K,) too."""

    total: torch.Tensor
    surrogate: torch.Tensor
    value: torch.Tensor
    cost_value: torch.Tensor
    cost_penalty: torch.Tensor
    entropy: torch.Tensor  # mean over the mini-batch
    loss_c: torch.Tensor

    def logged(self) -> dict[str, torch.Tensor]:
        return {"value": self.value, "surrogate": self.surrogate, "entropy": self.entropy,
                "cost_value": self.cost_value, "cost_penalty": self.cost_penalty}


def _check_args(actor, critic, cost_critic, storage, constraint_names, kappa_init, kappa_max, budgets,
                kappa_schedule, kappa_growth, kappa_ramp_iterations, kappa_lr, kappa_min, ppo_kwargs) -> int:
    """NP3O's arguments checked before any model moves (a ConfigError naming the field); returns the constraint
    count."""
    k = len(constraint_names)
    if k == 0:
        raise ConfigError("NP3O: at least one constraint is needed, got none")
    for field_name, seq in (("kappa_init", kappa_init), ("kappa_max", kappa_max), ("budgets", budgets)):
        if len(seq) != k:
            raise ConfigError(f"NP3O.{field_name}: expected {k} values (one per constraint), got {len(seq)}")
    check_schedule_args(kappa_schedule, kappa_growth, kappa_ramp_iterations, kappa_lr, kappa_min, kappa_init,
                        budgets)
    if ppo_kwargs.get("rnd_cfg") or ppo_kwargs.get("symmetry_cfg"):
        raise ConfigError("NP3O: rnd_cfg and symmetry_cfg are not supported (costs are not augmented)")
    if actor.is_recurrent or critic.is_recurrent or cost_critic.is_recurrent:
        raise ConfigError("NP3O supports feed-forward models only; got a recurrent actor/critic/cost critic")
    if not isinstance(storage, CostRolloutStorage) or storage.num_constraints != k:
        raise ConfigError(f"NP3O.storage: expected a CostRolloutStorage with {k} constraints")
    return k


class NP3O(PPO):
    """Normalized Penalized Proximal Policy Optimization (Lee et al. 2023, on P3O by Zhang et al. 2022)."""

    def __init__(
        self,
        actor: MLPModel,
        critic: MLPModel,
        cost_critic: MLPModel,
        storage: CostRolloutStorage,
        constraint_names: Sequence[str],
        kappa_init: Sequence[float],
        kappa_max: Sequence[float],
        budgets: Sequence[float],
        kappa_schedule: str = "exponential",
        kappa_growth: float = 1.0004,
        kappa_ramp_iterations: int = 1000,
        kappa_lr: float = 0.01,
        kappa_min: float = 0.0,
        cost_value_loss_coef: float = 1.0,
        cost_adv_eps: float = 1e-8,
        violation_adv_mean: bool = False,
        cost_control_variate: bool = True,
        entropy_coef_decay: float = 1.0,
        normalize_policy_loss: bool = True,
        **ppo_kwargs,
    ) -> None:
        k = _check_args(actor, critic, cost_critic, storage, constraint_names, kappa_init, kappa_max, budgets,
                        kappa_schedule, kappa_growth, kappa_ramp_iterations, kappa_lr, kappa_min, ppo_kwargs)
        super().__init__(actor, critic, storage, **ppo_kwargs)

        self.cost_critic = cost_critic.to(self.device)
        self._raw_cost_critic = self.cost_critic
        # One optimizer for all three models: the adaptive LR loop sets every param group, so the cost critic
        # follows the same schedule as the reward critic.
        self.optimizer.add_param_group({"params": list(self.cost_critic.parameters())})
        self.transition = CostRolloutStorage.Transition()

        self.constraint_names = list(constraint_names)
        self.num_constraints = k
        as_tensor = dict(dtype=torch.float, device=self.device)
        self.budgets = torch.tensor(list(budgets), **as_tensor)
        self.kappa_schedule = KappaSchedule(
            kappa_schedule, torch.tensor(list(kappa_init), **as_tensor), torch.tensor(list(kappa_max), **as_tensor),
            self.budgets, float(kappa_growth), int(kappa_ramp_iterations), float(kappa_lr), float(kappa_min))
        self.kappa = self.kappa_schedule.init.clone()
        self.rollout_mean_cost = torch.zeros(k, device=self.device)
        """Mean raw cost per step of the last rollout (all ranks), the signal of the adaptive kappa schedule."""
        self.cost_value_loss_coef = cost_value_loss_coef
        self.cost_adv_eps = cost_adv_eps
        self.violation_adv_mean = bool(violation_adv_mean)
        self.cost_control_variate = bool(cost_control_variate)
        self.entropy_coef_decay = entropy_coef_decay
        self.normalize_policy_loss = bool(normalize_policy_loss)
        self.num_updates = 0
        self.cost_columns: torch.Tensor | None = None
        """Columns of extras["costs"] to enforce when the train cfg selects a subset of the env's constraints."""
        self.num_env_costs = k
        """Width of extras["costs"] as the env reports it."""

        # Per-rollout constants of the cost surrogate, set by compute_returns().
        self.cost_violation = torch.zeros(k, device=self.device)
        self.cost_adv_mean = torch.zeros(k, device=self.device)
        self.cost_adv_std = torch.ones(k, device=self.device)
        self.cost_return_mean = torch.zeros(k, device=self.device)
        # Rollout statistics of the raw (not bootstrapped) costs, accumulated on device without syncs.
        self._stat_cost_sum = torch.zeros(k, device=self.device)
        self._stat_violations = torch.zeros(k, device=self.device)
        self._stat_samples = torch.zeros((), device=self.device)
        self._episode_cost = torch.zeros(storage.num_envs, k, device=self.device)
        self._done_cost_sum = torch.zeros(k, device=self.device)
        self._done_count = torch.zeros((), device=self.device)

    # ------------------------------------------------------------------------------------------------------------
    # Rollout
    # ------------------------------------------------------------------------------------------------------------

    def act(self, obs: TensorDict) -> torch.Tensor:
        actions = super().act(obs)
        self.transition.cost_values = self.cost_critic(obs).detach()
        return actions

    def process_env_step(
        self, obs: TensorDict, rewards: torch.Tensor, dones: torch.Tensor, extras: dict[str, torch.Tensor]
    ) -> None:
        costs = extras.get("costs") if isinstance(extras, dict) else None
        expected = (self.storage.num_envs, self.num_env_costs)
        if not isinstance(costs, torch.Tensor) or tuple(costs.shape) != expected:
            got = tuple(costs.shape) if isinstance(costs, torch.Tensor) else type(costs).__name__
            raise InputError(f"NP3O: extras['costs'] must be a tensor of shape {expected}, got {got}")
        costs = costs.to(device=self.device, dtype=torch.float)
        if self.cost_columns is not None:
            costs = costs[:, self.cost_columns]
        self.transition.costs = costs.clone()
        # Bootstrap costs on time-outs exactly as rsl-rl bootstraps rewards: an episode cut by the time limit would
        # have kept accruing cost, so the cost critic must not learn that the state is cost-free.
        if "time_outs" in extras:
            time_outs = extras["time_outs"].to(self.device).float().unsqueeze(1)
            self.transition.costs += self.gamma * self.transition.cost_values * time_outs  # type: ignore[operator]

        # Statistics of the raw costs (in place: these buffers live outside the runner's inference mode).
        self._stat_cost_sum += costs.sum(0)
        self._stat_violations += (costs > 0).float().sum(0)
        self._stat_samples += costs.shape[0]
        done = dones.to(self.device).float().view(-1, 1)
        self._episode_cost += costs
        self._done_cost_sum += (self._episode_cost * done).sum(0)
        self._done_count += done.sum()
        self._episode_cost *= 1.0 - done

        super().process_env_step(obs, rewards, dones, extras)
        self.cost_critic.reset(dones)

    def compute_returns(self, obs: TensorDict) -> None:
        super().compute_returns(obs)
        st: CostRolloutStorage = self.storage  # type: ignore[assignment]
        last_cost_values = self.cost_critic(obs).detach()
        advantage = torch.zeros_like(last_cost_values)
        # Cost GAE, all constraints at once; the loop runs over time steps only.
        for step in reversed(range(st.num_transitions_per_env)):
            next_values = last_cost_values if step == st.num_transitions_per_env - 1 else st.cost_values[step + 1]
            not_terminal = 1.0 - st.dones[step].float()  # (N, 1) broadcasts over constraints
            delta = st.costs[step] + not_terminal * self.gamma * next_values - st.cost_values[step]
            advantage = delta + not_terminal * self.gamma * self.lam * advantage
            st.cost_returns[step].copy_(advantage + st.cost_values[step])
        raw = (st.cost_returns - st.cost_values).flatten(0, 1)
        mean, std = self._rollout_moments(raw)
        std = std.clamp_min(self.cost_adv_eps)
        st.cost_advantages.copy_(((st.cost_returns - st.cost_values) - mean) / std)
        self.cost_adv_mean = mean
        self.cost_adv_std = std
        self.cost_return_mean = self._rollout_moments(st.cost_returns.flatten(0, 1), std=False)[0]
        # The surrogate's value at the rollout policy (r = 1) is the normalized violation of that policy: the centered
        # advantages average to 0 there, as true advantages do on-policy. Adding mu back (the paper's formula,
        # violation_adv_mean=True) adds the cost critic's bias and noise (mu != 0 only through those) with weight 1
        # next to the (1 - gamma)-weighted violation, and lets it decide the relu gate.
        excess = (1.0 - self.gamma) * self.cost_return_mean - self.budgets
        self.cost_violation = (excess + mean if self.violation_adv_mean else excess) / std

    def _rollout_moments(self, x: torch.Tensor, std: bool = True) -> tuple[torch.Tensor, torch.Tensor | None]:
        """Mean and (unbiased) std per constraint of ``x`` (B, K), over every rank's rollout when multi-GPU: the
        normalization and the violation term (J_C against the budget) are then the same on all ranks, as kappa is."""
        if not self.is_multi_gpu:
            return x.mean(0), (x.std(0) if std else None)
        total = torch.cat((x.sum(0), torch.tensor([x.shape[0]], dtype=x.dtype, device=x.device)))
        torch.distributed.all_reduce(total, op=torch.distributed.ReduceOp.SUM)
        count = total[-1]
        mean = total[:-1] / count
        if not std:
            return mean, None
        sq = ((x - mean) ** 2).sum(0)  # two passes: no cancellation of a large mean
        torch.distributed.all_reduce(sq, op=torch.distributed.ReduceOp.SUM)
        return mean, (sq / (count - 1).clamp_min(1.0)).sqrt()

    # ------------------------------------------------------------------------------------------------------------
    # Update
    # ------------------------------------------------------------------------------------------------------------

    def _adapt_learning_rate(self, old_params: tuple[torch.Tensor, ...], new_params: tuple[torch.Tensor, ...]) -> None:
        """rsl-rl's KL-adaptive learning rate (same rule and multi-GPU sync as PPO.update)."""
        with torch.inference_mode():
            kl_mean = torch.mean(self.actor.get_kl_divergence(old_params, new_params))
            if self.is_multi_gpu:
                torch.distributed.all_reduce(kl_mean, op=torch.distributed.ReduceOp.SUM)
                kl_mean /= self.gpu_world_size
            if self.gpu_global_rank == 0:
                if kl_mean > self.desired_kl * 2.0:
                    self.learning_rate = max(1e-5, self.learning_rate / 1.5)
                elif self.desired_kl / 2.0 > kl_mean > 0.0:
                    self.learning_rate = min(1e-2, self.learning_rate * 1.5)
            if self.is_multi_gpu:
                lr_tensor = torch.tensor(self.learning_rate, device=self.device)
                torch.distributed.broadcast(lr_tensor, src=0)
                self.learning_rate = lr_tensor.item()
            for param_group in self.optimizer.param_groups:
                param_group["lr"] = self.learning_rate

    def cost_penalty(
        self, ratio: torch.Tensor, cost_advantages: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Return (sum_i kappa_i relu(L_Ci), L_C per constraint) for ratios (B,) and normalized cost advantages (B, K)."""
        r = ratio.unsqueeze(-1)
        surrogate = cost_advantages * r
        surrogate_clipped = cost_advantages * torch.clamp(r, 1.0 - self.clip_param, 1.0 + self.clip_param)
        # Pessimistic for a cost: take the larger of the two (PPO takes the smaller advantage for a reward).
        surrogate_pess = torch.max(surrogate, surrogate_clipped)
        if self.cost_control_variate:
            # Subtract the surrogate's value at r = 1, i.e. A_C itself: its rollout mean is exactly 0 (centered), so
            # the rollout-level L_C and the gradient are unchanged, but the mini-batch estimate loses the sampling
            # noise of mean(A_C) over the mini-batch: on the point-mass benchmark that noise (std 0.023) is about three
            # times the typical |viol_i| (0.008), so without this term it, not the budget, would set the relu gate.
            surrogate_pess = surrogate_pess - cost_advantages
        loss_c = surrogate_pess.mean(0) + self.cost_violation
        return (self.kappa * torch.relu(loss_c)).sum(), loss_c

    def policy_objective(self, surrogate_loss: torch.Tensor, penalty: torch.Tensor) -> torch.Tensor:
        """Reward surrogate plus cost penalty, divided by ``1 + sum_i kappa_i`` if ``normalize_policy_loss``.

        The normalized form (as in PPO-Lagrangian, Ray et al. 2019) is a convex combination of the reward and cost
        objectives: its scale does not grow with kappa, so the entropy bonus keeps the weight next to the policy
        objective that it has in PPO, and exploration does not fade as kappa rises. Without it (the paper's form),
        the policy loss grows with kappa and the entropy bonus counts ``1 + kappa`` times less next to it.
        """
        loss = surrogate_loss + penalty
        return loss / (1.0 + self.kappa.sum()) if self.normalize_policy_loss else loss

    def update(self) -> dict[str, float]:
        # the logged losses are summed on the device and read once per update: an ``.item()`` per mini-batch made the
        # host wait for the device's backward pass and optimizer step 20 times an iteration
        names = ("value", "surrogate", "entropy", "cost_value", "cost_penalty")
        sums = torch.zeros(len(names), device=self.device)
        sums_std = torch.zeros(2, device=self.device)
        sums_loss_c = torch.zeros(self.num_constraints, device=self.device)
        num_batches = 0
        for batch in self.storage.mini_batch_generator(self.num_mini_batches, self.num_learning_epochs):
            losses = self._mini_batch_losses(batch)
            self._gradient_step(losses.total)
            with torch.no_grad():
                logged = losses.logged()
                sums += torch.stack([logged[n].detach().float() for n in names])
                # Spread of the state-dependent std across the batch: std over samples of the per-sample mean std.
                per_sample_std = self.actor.output_std.detach().float().mean(-1)
                # a one-sample mini-batch has no spread (std's n - 1 would be 0)
                spread = per_sample_std.std() if per_sample_std.numel() > 1 else per_sample_std.new_zeros(())
                sums_std += torch.stack((per_sample_std.mean(), spread))
                sums_loss_c += losses.loss_c.detach().float()
            num_batches += 1

        obs = self.storage.observations.flatten(0, 1)
        self.actor.update_normalization(obs)
        self.critic.update_normalization(obs)
        self.cost_critic.update_normalization(obs)

        loss_dict = dict(zip(names, (sums / num_batches).tolist()))
        std_stats = (sums_std / num_batches).tolist()
        loss_dict["action_std_mean"] = std_stats[0]
        loss_dict["action_std_spread"] = std_stats[1]
        loss_dict.update(self._constraint_stats(sums_loss_c / num_batches))

        self._step_kappa()
        self.entropy_coef *= self.entropy_coef_decay
        self.num_updates += 1
        self.storage.clear()
        return loss_dict

    def _mini_batch_losses(self, batch) -> _MiniBatchLosses:
        """The loss terms of one mini-batch (and the KL-adaptive learning rate step, which needs its forward pass)."""
        k = self.num_constraints
        if self.normalize_advantage_per_mini_batch:
            with torch.no_grad():
                batch.advantages = (batch.advantages - batch.advantages.mean()) / (batch.advantages.std() + 1e-8)

        with torch.amp.autocast(  # type: ignore[attr-defined]
            device_type=torch.device(self.device).type, enabled=self.use_mixed_precision, dtype=torch.bfloat16
        ):
            self.actor(batch.observations, stochastic_output=True)
            actions_log_prob = self.actor.get_output_log_prob(batch.actions)
            values = self.critic(batch.observations)
            cost_values = self.cost_critic(batch.observations)
            distribution_params = self.actor.output_distribution_params
            entropy = self.actor.output_entropy

            if self.desired_kl is not None and self.schedule == "adaptive":
                self._adapt_learning_rate(batch.old_distribution_params, distribution_params)

            ratio = torch.exp(actions_log_prob - torch.squeeze(batch.old_actions_log_prob))
            advantages = torch.squeeze(batch.advantages)
            surrogate = -advantages * ratio
            surrogate_clipped = -advantages * torch.clamp(ratio, 1.0 - self.clip_param, 1.0 + self.clip_param)
            surrogate_loss = torch.max(surrogate, surrogate_clipped).mean()

            value_loss = self._value_loss(values, batch.values, batch.returns)
            # Cost value loss: mean over samples, summed over constraints (each head has its own target).
            cost_value_loss = self._value_loss(cost_values, batch.cost_values, batch.cost_returns) * k
            penalty, loss_c = self.cost_penalty(ratio, batch.cost_advantages)

            total = (
                self.policy_objective(surrogate_loss, penalty)
                + self.value_loss_coef * value_loss
                + self.cost_value_loss_coef * cost_value_loss
                - self.entropy_coef * entropy.mean()
            )
        return _MiniBatchLosses(total, surrogate_loss, value_loss, cost_value_loss, penalty, entropy.mean(), loss_c)

    def _gradient_step(self, loss: torch.Tensor) -> None:
        """Backward, gradient all-reduce across ranks, per-network norm clipping, optimizer step."""
        self.optimizer.zero_grad()
        loss.backward()
        if self.is_multi_gpu:
            self.reduce_parameters()
        nn.utils.clip_grad_norm_(self.actor.parameters(), self.max_grad_norm)
        nn.utils.clip_grad_norm_(self.critic.parameters(), self.max_grad_norm)
        nn.utils.clip_grad_norm_(self.cost_critic.parameters(), self.max_grad_norm)
        self.optimizer.step()

    def _value_loss(self, values: torch.Tensor, old_values: torch.Tensor, returns: torch.Tensor) -> torch.Tensor:
        if self.use_clipped_value_loss:
            clipped = old_values + (values - old_values).clamp(-self.clip_param, self.clip_param)
            return torch.max((values - returns).pow(2), (clipped - returns).pow(2)).mean()
        return (returns - values).pow(2).mean()

    def _constraint_stats(self, mean_loss_c: torch.Tensor) -> dict[str, float]:
        """Per-constraint numbers of this rollout (logged as Loss/<name>/<stat>); resets the accumulators."""
        if self.is_multi_gpu:
            # kappa must stay identical on every rank: pool the cost statistics before they feed the schedule.
            pooled = torch.cat((self._stat_cost_sum, self._stat_violations, self._stat_samples.view(1)))
            torch.distributed.all_reduce(pooled, op=torch.distributed.ReduceOp.SUM)
            k = self.num_constraints
            self._stat_cost_sum.copy_(pooled[:k])
            self._stat_violations.copy_(pooled[k : 2 * k])
            self._stat_samples.copy_(pooled[2 * k])
        samples = self._stat_samples.clamp_min(1.0)
        self.rollout_mean_cost = self._stat_cost_sum / samples
        stats = {
            "kappa": self.kappa,
            "violation_rate": self._stat_violations / samples,
            "mean_cost": self._stat_cost_sum / samples,
            "cost_return": self.cost_return_mean,
            "violation_term": self.cost_violation,
            "cost_surrogate": mean_loss_c,
        }
        # One device->host copy for everything.
        names = list(stats)
        table = torch.stack([stats[n].float() for n in names]).cpu().tolist()
        has_episodes = bool(self._done_count.item() > 0)
        episode_cost = (self._done_cost_sum / self._done_count.clamp_min(1.0)).cpu().tolist()
        out: dict[str, float] = {}
        for i, cname in enumerate(self.constraint_names):
            for j, stat in enumerate(names):
                out[f"{cname}/{stat}"] = table[j][i]
            if has_episodes:
                out[f"{cname}/episode_cost"] = episode_cost[i]
        for buf in (self._stat_cost_sum, self._stat_violations, self._stat_samples, self._done_cost_sum, self._done_count):
            buf.zero_()
        return out

    def _step_kappa(self) -> None:
        """Advance the kappa schedule by one update (``kappa_schedule.py``)."""
        self.kappa = self.kappa_schedule.step(self.kappa, self.num_updates, self.rollout_mean_cost)

    # ------------------------------------------------------------------------------------------------------------
    # Modes, persistence, compile, multi-GPU
    # ------------------------------------------------------------------------------------------------------------

    def train_mode(self) -> None:
        super().train_mode()
        self.cost_critic.train()

    def eval_mode(self) -> None:
        super().eval_mode()
        self.cost_critic.eval()

    def save(self) -> dict:
        saved = super().save()
        saved["cost_critic_state_dict"] = self._raw_cost_critic.state_dict()
        saved["np3o_state"] = {
            "constraint_names": list(self.constraint_names),
            "kappa": self.kappa.detach().cpu(),
            "num_updates": self.num_updates,
            "entropy_coef": self.entropy_coef,
        }
        return saved

    def load(self, loaded_dict: dict, load_cfg: dict | None, strict: bool) -> bool:
        """Load like PPO plus the cost critic (``load_cfg["cost_critic"]``) and kappa state (``load_cfg["kappa"]``)."""
        load_iteration = super().load(loaded_dict, load_cfg, strict)
        want_cost_critic = load_cfg is None or bool(load_cfg.get("cost_critic"))
        want_kappa = load_cfg is None or bool(load_cfg.get("kappa"))
        if want_cost_critic:
            if "cost_critic_state_dict" not in loaded_dict:
                if strict:
                    raise ConfigError("NP3O.load: checkpoint has no 'cost_critic_state_dict' (a plain PPO checkpoint?)")
            else:
                self._raw_cost_critic.load_state_dict(loaded_dict["cost_critic_state_dict"], strict=strict)
        if want_kappa:
            state = loaded_dict.get("np3o_state")
            if state is None:
                if strict:
                    raise ConfigError("NP3O.load: checkpoint has no 'np3o_state' (kappa); pass load_cfg kappa=False")
            else:
                if list(state["constraint_names"]) != self.constraint_names:
                    raise ConfigError(
                        f"NP3O.load: checkpoint constraints {list(state['constraint_names'])} differ from "
                        f"the configured {self.constraint_names}"
                    )
                self.kappa = state["kappa"].to(self.device, dtype=torch.float).clone()
                self.num_updates = int(state["num_updates"])
                self.entropy_coef = float(state["entropy_coef"])
        return load_iteration

    def compile(self, mode: str | None = None) -> None:
        super().compile(mode)
        self.cost_critic = compile_model(self._raw_cost_critic, mode)  # type: ignore[assignment]

    def broadcast_parameters(self) -> None:
        super().broadcast_parameters()
        for tensor in self._raw_cost_critic.state_dict().values():
            torch.distributed.broadcast(tensor, src=0)

    def reduced_parameters(self):
        """Parameters whose gradients are averaged across ranks: actor, critic and cost critic."""
        return chain(self.actor.parameters(), self.critic.parameters(), self.cost_critic.parameters())

    def reduce_parameters(self) -> None:
        reduce_gradients_in_buckets(self.reduced_parameters(), self.gpu_world_size, self.grad_reduce_bucket_mb)

    # ------------------------------------------------------------------------------------------------------------
    # Construction from the rsl-rl train cfg
    # ------------------------------------------------------------------------------------------------------------

    @staticmethod
    def construct_algorithm(obs: TensorDict, env: VecEnv, cfg: dict, device: str) -> NP3O:
        """Build actor, critic, cost critic, cost storage and NP3O from the train cfg and ``env.constraint_manager``.

        N-P3O keys in ``cfg["algorithm"]``: ``constraints`` (names to enforce, default all of the env's),
        ``kappa_schedule``, ``kappa_growth``, ``kappa_ramp_iterations``, ``kappa_lr``, ``kappa_min``,
        ``cost_value_loss_coef``, ``cost_adv_eps``, ``violation_adv_mean``, ``cost_control_variate``,
        ``entropy_coef_decay``, ``normalize_policy_loss``. ``cfg["cost_critic"]`` (optional) configures the cost critic model like
        ``cfg["critic"]`` (default: the critic's config); it reads the ``cost_critic`` obs set, default the critic's.
        """
        alg_class, alg_cfg = resolve_class(cfg["algorithm"])
        actor_class, actor_cfg = resolve_class(cfg["actor"])
        critic_class, critic_cfg = resolve_class(cfg["critic"])
        cost_cfg_src = cfg.get("cost_critic") or {k: v for k, v in cfg["critic"].items() if k != "distribution_cfg"}
        cost_critic_class, cost_critic_cfg = resolve_class(cost_cfg_src)

        manager = getattr(env, "constraint_manager", None)
        if not isinstance(manager, ConstraintManager):
            raise ConfigError(
                f"NP3O needs env.constraint_manager (a ConstraintManager); {type(env).__name__} has "
                f"{type(manager).__name__}"
            )
        selected = alg_cfg.pop("constraints", None)
        names = list(manager.names) if selected is None else list(selected)
        for name in names:
            if not isinstance(name, str) or name not in manager.terms:
                raise ConfigError(
                    f"algorithm.constraints: unknown constraint {name!r}; the env defines {manager.names}"
                )
        if len(set(names)) != len(names):
            raise ConfigError(f"algorithm.constraints: duplicate names in {names}")
        terms = [manager.terms[n] for n in names]

        accepted = set(inspect.signature(NP3O.__init__).parameters) | set(inspect.signature(PPO.__init__).parameters)
        reserved = {"self", "actor", "critic", "cost_critic", "storage", "constraint_names", "kappa_init",
                    "kappa_max", "budgets", "device", "multi_gpu_cfg", "ppo_kwargs"}
        for key in alg_cfg:
            if key not in accepted - reserved and key != "share_cnn_encoders":
                raise ConfigError(f"algorithm.{key}: not an NP3O/PPO option (accepted: {sorted(accepted - reserved)})")

        cfg["obs_groups"] = resolve_obs_groups(obs, cfg["obs_groups"], ["actor", "critic"])
        cfg["obs_groups"].setdefault("cost_critic", list(cfg["obs_groups"]["critic"]))

        actor: MLPModel = actor_class(obs, cfg["obs_groups"], "actor", env.num_actions, **actor_cfg).to(device)
        if alg_cfg.pop("share_cnn_encoders", None):
            critic_cfg["cnns"] = actor.cnns
        critic: MLPModel = critic_class(obs, cfg["obs_groups"], "critic", 1, **critic_cfg).to(device)
        cost_critic: MLPModel = cost_critic_class(
            obs, cfg["obs_groups"], "cost_critic", len(names), **cost_critic_cfg
        ).to(device)
        print(f"Actor Model: {actor}\nCritic Model: {critic}\nCost Critic Model: {cost_critic}")

        storage = CostRolloutStorage(
            env.num_envs, cfg["num_steps_per_env"], obs, [env.num_actions], len(names), device
        )
        alg: NP3O = alg_class(
            actor,
            critic,
            cost_critic,
            storage,
            constraint_names=names,
            kappa_init=[t.kappa_init for t in terms],
            kappa_max=[t.kappa_max for t in terms],
            budgets=[t.budget for t in terms],
            device=device,
            multi_gpu_cfg=cfg["multi_gpu"],
            **alg_cfg,
        )
        if names != manager.names:
            # The env reports every term it defines; NP3O keeps the selected columns.
            alg.cost_columns = torch.tensor([manager.index(n) for n in names], device=device)
            alg.num_env_costs = manager.num_constraints
        alg.compile(cfg.get("torch_compile_mode"))
        return alg
