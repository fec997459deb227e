"""A small constrained benchmark task: a 2-D point mass chasing targets under a speed limit.

Vectorized in torch (all envs in one tensor op per step), implements rsl-rl's ``VecEnv`` contract, runs on CPU
or CUDA. It mirrors the structure of the robot problem: a tracking reward that is earned faster by moving faster,
and a per-step state constraint (``|v| <= speed_limit``, standing in for ``|I_total| <= 8 A``) evaluated through
a ``ConstraintManager`` and reported in ``extras["costs"]``.

Dynamics: double integrator, ``v += a_max * clip(action, -1, 1) * dt``, ``p += v * dt`` (semi-implicit Euler),
inside inelastic walls at ``|x|, |y| = arena_half_width``.
A new target is drawn in a disc every ``target_period`` steps; episodes end by time-out only.
Reward per step: ``exp(-|p - target| / reward_length)`` minus ``soft_penalty_weight * sum(costs)`` (0 by default;
the "PPO + soft penalty" baseline sets it).
"""

from __future__ import annotations

import contextlib
import io
import time
from dataclasses import dataclass, field, replace

import torch
from tensordict import TensorDict
from rsl_rl.env import VecEnv
from rsl_rl.runners import OnPolicyRunner

from legged_badminton.algorithms.constraints import ConstraintManager, ConstraintTermCfg
from legged_badminton.errors import ConfigError


def point_mass_speed(env: "PointMassSpeedEnv") -> torch.Tensor:
    """Constraint term: speed |v| [m/s] of the point mass, (num_envs,)."""
    return torch.linalg.vector_norm(env.vel, dim=-1)


def default_constraints() -> dict[str, ConstraintTermCfg]:
    # Indicator cost: J_C is then the discounted violation probability and the budget (0.5 %) an allowed rate of
    # violating steps in the *stochastic* training rollouts. The limit binds (unconstrained PPO peaks at 2-3 m/s
    # between targets) while a speed-capped controller (1.4 m/s) was reported to earn ~190, about PPO's return.
    # kappa starts at 0.1 and the benchmark's adaptive schedule moves it inside [0, 3] (see base_train_cfg).
    return {
        "speed": ConstraintTermCfg(
            func=point_mass_speed, limit=1.5, kappa_init=0.1, kappa_max=3.0, cost_type="indicator", budget=0.005
        )
    }


@dataclass
class PointMassSpeedCfg:
    num_envs: int = 512
    dt: float = 0.05
    max_episode_length: int = 240
    target_period: int = 80
    """Steps between target changes (3 targets per episode by default)."""
    target_radius: float = 1.5
    arena_half_width: float = 2.5
    """Walls at |x|, |y| = arena_half_width [m]; must exceed target_radius."""
    accel_max: float = 4.0
    reward_length: float = 0.4
    soft_penalty_weight: float = 0.0
    constraints: dict[str, ConstraintTermCfg] = field(default_factory=default_constraints)

    def validate(self) -> None:
        if not self.arena_half_width > self.target_radius:
            raise ConfigError(
                f"PointMassSpeedCfg.arena_half_width: expected > target_radius ({self.target_radius}), "
                f"got {self.arena_half_width!r}"
            )
        for name in ("dt", "target_radius", "accel_max", "reward_length", "arena_half_width"):
            value = getattr(self, name)
            if not isinstance(value, (int, float)) or not value > 0:
                raise ConfigError(f"PointMassSpeedCfg.{name}: expected a positive number, got {value!r}")
        for name in ("num_envs", "max_episode_length", "target_period"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value <= 0:
                raise ConfigError(f"PointMassSpeedCfg.{name}: expected a positive int, got {value!r}")
        if not isinstance(self.soft_penalty_weight, (int, float)) or self.soft_penalty_weight < 0:
            raise ConfigError(
                f"PointMassSpeedCfg.soft_penalty_weight: expected a number >= 0, got {self.soft_penalty_weight!r}"
            )


class PointMassSpeedEnv(VecEnv):
    """Point mass target tracking with a speed constraint; observation groups ``policy`` (also used by critics)."""

    def __init__(self, cfg: PointMassSpeedCfg | None = None, device: str = "cpu", seed: int = 0) -> None:
        self.cfg = cfg if cfg is not None else PointMassSpeedCfg()
        self.cfg.validate()
        self.device = torch.device(device)
        self.num_envs = self.cfg.num_envs
        self.num_actions = 2
        self.max_episode_length = self.cfg.max_episode_length
        self.generator = torch.Generator(device=self.device).manual_seed(seed)
        self.constraint_manager = ConstraintManager(self.cfg.constraints, self.num_envs, self.device)

        n = self.num_envs
        self.pos = torch.zeros(n, 2, device=self.device)
        self.vel = torch.zeros(n, 2, device=self.device)
        self.target = torch.zeros(n, 2, device=self.device)
        self.episode_length_buf = torch.zeros(n, dtype=torch.long, device=self.device)
        # Bookkeeping of the task reward (without soft penalty) and costs for the benchmark curves.
        self._ep_return = torch.zeros(n, device=self.device)
        self._ep_cost = torch.zeros(n, self.constraint_manager.num_constraints, device=self.device)
        self._reset_stats()
        self._reset_envs(torch.ones(n, dtype=torch.bool, device=self.device))

    # -- helpers ---------------------------------------------------------------------------------------------------
    def _uniform_disc(self, count: int, radius: float) -> torch.Tensor:
        r = radius * torch.sqrt(torch.rand(count, generator=self.generator, device=self.device))
        phi = 2 * torch.pi * torch.rand(count, generator=self.generator, device=self.device)
        return torch.stack((r * torch.cos(phi), r * torch.sin(phi)), dim=-1)

    def _reset_envs(self, mask: torch.Tensor) -> None:
        # Masked writes instead of index lists: no host sync, same code path for any number of resets.
        m = mask.unsqueeze(-1)
        n = self.num_envs
        self.pos = torch.where(m, self._uniform_disc(n, self.cfg.target_radius), self.pos)
        self.vel = torch.where(m, torch.zeros_like(self.vel), self.vel)
        self.target = torch.where(m, self._uniform_disc(n, self.cfg.target_radius), self.target)
        self.episode_length_buf = torch.where(mask, torch.zeros_like(self.episode_length_buf), self.episode_length_buf)

    def _reset_stats(self) -> None:
        k = self.constraint_manager.num_constraints
        self.stat_steps = 0
        self.stat_violations = torch.zeros(k, device=self.device)
        self.stat_cost = torch.zeros(k, device=self.device)
        self.stat_done_return = torch.zeros((), device=self.device)
        self.stat_done_cost = torch.zeros(k, device=self.device)
        self.stat_done_count = torch.zeros((), device=self.device)

    def pop_stats(self) -> dict[str, float | list[float]]:
        """Statistics since the last call: per-step violation rate and cost, mean finished-episode return and cost."""
        steps = max(self.stat_steps, 1)
        count = self.stat_done_count.clamp_min(1.0)
        out = {
            "violation_rate": (self.stat_violations / steps).cpu().tolist(),
            "mean_cost": (self.stat_cost / steps).cpu().tolist(),
            "episodes": int(self.stat_done_count.item()),
            "episode_return": float((self.stat_done_return / count).item()),
            "episode_cost": (self.stat_done_cost / count).cpu().tolist(),
        }
        self._reset_stats()
        return out

    def reset_all(self) -> None:
        """Start a fresh episode in every env and clear the statistics (used for evaluation)."""
        self._reset_envs(torch.ones(self.num_envs, dtype=torch.bool, device=self.device))
        self._ep_return.zero_()
        self._ep_cost.zero_()
        self._reset_stats()

    # -- VecEnv ----------------------------------------------------------------------------------------------------
    def get_observations(self) -> TensorDict:
        rel = self.target - self.pos
        phase = (self.episode_length_buf % self.cfg.target_period).float().unsqueeze(-1) / self.cfg.target_period
        policy = torch.cat((rel, self.vel, self.pos / self.cfg.target_radius, phase), dim=-1)
        return TensorDict({"policy": policy}, batch_size=[self.num_envs], device=self.device)

    def step(self, actions: torch.Tensor) -> tuple[TensorDict, torch.Tensor, torch.Tensor, dict]:
        accel = self.cfg.accel_max * actions.to(self.device).clamp(-1.0, 1.0)
        self.vel = self.vel + accel * self.cfg.dt
        self.pos = self.pos + self.vel * self.cfg.dt
        # Arena walls (inelastic): keeps a diverging policy's observations bounded so runs stay comparable.
        bound = self.cfg.arena_half_width
        hit = self.pos.abs() > bound
        self.pos = self.pos.clamp(-bound, bound)
        self.vel = torch.where(hit, torch.zeros_like(self.vel), self.vel)
        self.episode_length_buf += 1

        dist = torch.linalg.vector_norm(self.target - self.pos, dim=-1)
        task_reward = torch.exp(-dist / self.cfg.reward_length)
        costs = self.constraint_manager.compute(self).clone()
        reward = task_reward - self.cfg.soft_penalty_weight * costs.sum(-1)

        # Bookkeeping (before resets so the last step of an episode counts).
        self._ep_return += task_reward
        self._ep_cost += costs
        self.stat_steps += self.num_envs
        self.stat_violations += (costs > 0).float().sum(0)
        self.stat_cost += costs.sum(0)

        time_outs = self.episode_length_buf >= self.max_episode_length
        done_f = time_outs.float()
        self.stat_done_return += (self._ep_return * done_f).sum()
        self.stat_done_cost += (self._ep_cost * done_f.unsqueeze(-1)).sum(0)
        self.stat_done_count += done_f.sum()
        self._ep_return *= 1.0 - done_f
        self._ep_cost *= 1.0 - done_f.unsqueeze(-1)

        # New target every target_period steps within an episode; full reset at time-out.
        new_target = (self.episode_length_buf % self.cfg.target_period == 0).unsqueeze(-1)
        self.target = torch.where(new_target, self._uniform_disc(self.num_envs, self.cfg.target_radius), self.target)
        self._reset_envs(time_outs)

        extras = {
            "time_outs": time_outs,
            "costs": costs,
            "log": self.constraint_manager.log_dict(),
        }
        return self.get_observations(), reward, time_outs, extras


# ----------------------------------------------------------------------------------------------------------------
# Training / evaluation of one method on the task (used by benchmarks/np3o_benchmark.py and the short test)
# ----------------------------------------------------------------------------------------------------------------

METHODS = ("ppo", "ppo_soft", "np3o")


def base_train_cfg(method: str, num_steps_per_env: int = 24) -> dict:
    algorithm = {
        "class_name": "legged_badminton.algorithms.n_p3o:NP3O" if method == "np3o" else "PPO",
        "learning_rate": 1e-3,
        "num_learning_epochs": 5,
        "num_mini_batches": 4,
        "clip_param": 0.2,
        "gamma": 0.99,
        "lam": 0.95,
        "value_loss_coef": 1.0,
        "entropy_coef": 0.003,
        "desired_kl": 0.01,
        "schedule": "adaptive",
        "max_grad_norm": 1.0,
        "optimizer": "adamw",
    }
    if method == "np3o":
        # Adaptive kappa: +-0.01 per iteration at most, up while the rollout's violation rate is over the budget.
        algorithm.update(
            {"kappa_schedule": "adaptive", "kappa_lr": 0.01, "kappa_min": 0.0, "cost_value_loss_coef": 1.0}
        )
    return {
        "num_steps_per_env": num_steps_per_env,
        "save_interval": 10**9,
        "obs_groups": {"actor": ["policy"], "critic": ["policy"]},
        "algorithm": algorithm,
        "actor": {
            "class_name": "MLPModel",
            "hidden_dims": [64, 64],
            "activation": "elu",
            "obs_normalization": True,
            "distribution_cfg": {
                "class_name": "HeteroscedasticGaussianDistribution",
                "init_std": 0.3,
                "std_type": "log",
                # Actions are clipped by the env, so an unbounded std only buys entropy bonus: bound it.
                "std_range": [0.01, 0.6],
            },
        },
        "critic": {"class_name": "MLPModel", "hidden_dims": [64, 64], "activation": "elu", "obs_normalization": True},
    }


def std_spread(policy, obs) -> tuple[float, float]:
    """Mean and spread (std over envs) of the per-env mean action std of the state-dependent distribution."""
    with torch.inference_mode():
        policy(obs, stochastic_output=True)
        per_env = policy.output_std.mean(-1)
    return float(per_env.mean()), float(per_env.std())


def evaluate(env: PointMassSpeedEnv, policy) -> dict:
    """One full episode per env with the deterministic (mean) policy, from fresh resets."""
    env.reset_all()
    obs = env.get_observations()
    with torch.inference_mode():
        for _ in range(env.max_episode_length):
            obs, _, _, _ = env.step(policy(obs))
    return env.pop_stats()


def run_one(
    method: str,
    seed: int,
    iterations: int,
    num_envs: int,
    penalty_weight: float = 1.0,
    device: str = "cpu",
    kappa: float | None = None,
    cost_type: str | None = None,
    budget: float | None = None,
    kappa_growth: float | None = None,
    kappa_init: float | None = None,
    np3o_options: dict | None = None,
) -> dict:
    """Train ``method`` (one of METHODS) through rsl-rl's OnPolicyRunner; return per-iteration curves and a
    deterministic evaluation (one full episode on every env). ``np3o_options`` are extra N-P3O keys of the
    train cfg's ``algorithm`` section (e.g. ``{"kappa_schedule": "adaptive", "kappa_lr": 0.1}``)."""
    if method not in METHODS:
        raise ConfigError(f"benchmark method: expected one of {METHODS}, got {method!r}")
    torch.manual_seed(seed)
    env_cfg = PointMassSpeedCfg(num_envs=num_envs, soft_penalty_weight=penalty_weight if method == "ppo_soft" else 0.0)
    for name, term in env_cfg.constraints.items():
        if kappa is not None:
            term = replace(term, kappa_init=kappa, kappa_max=kappa)
        if cost_type is not None:
            term = replace(term, cost_type=cost_type)
        if budget is not None:
            term = replace(term, budget=budget)
        if kappa_init is not None:
            term = replace(term, kappa_init=kappa_init)
        env_cfg.constraints[name] = term
    env = PointMassSpeedEnv(env_cfg, device=device, seed=seed)
    with contextlib.redirect_stdout(io.StringIO()):  # rsl-rl prints the model architectures; keep the table readable
        train_cfg = base_train_cfg(method)
        if method == "np3o" and kappa_growth is not None:
            train_cfg["algorithm"].update({"kappa_schedule": "exponential", "kappa_growth": kappa_growth})
        if method == "np3o" and np3o_options:
            train_cfg["algorithm"].update(np3o_options)
        runner = OnPolicyRunner(env, train_cfg, log_dir=None, device=device)
    alg = runner.alg

    # Instrumentation only: keep the dict update() returns (the runner passes it to its logger, which is off here).
    last_losses: dict = {}
    original_update = alg.update

    def recording_update():
        out = original_update()
        last_losses.clear()
        last_losses.update(out)
        return out

    alg.update = recording_update

    curve_keys = ("episode_return", "violation_rate", "mean_cost", "kappa", "violation_term", "std_mean", "std_spread")
    curves: dict[str, list[float]] = {k: [] for k in curve_keys}
    t0 = time.time()
    for it in range(iterations):
        runner.learn(1, init_at_random_ep_len=(it == 0))
        stats = env.pop_stats()
        curves["episode_return"].append(stats["episode_return"] if stats["episodes"] else float("nan"))
        curves["violation_rate"].append(stats["violation_rate"][0])
        curves["mean_cost"].append(stats["mean_cost"][0])
        curves["kappa"].append(float(alg.kappa[0]) if method == "np3o" else 0.0)
        curves["violation_term"].append(float(alg.cost_violation[0]) if method == "np3o" else 0.0)
        m, s = std_spread(alg.get_policy(), env.get_observations())
        curves["std_mean"].append(m)
        curves["std_spread"].append(s)
    train_time = time.time() - t0
    policy = runner.get_inference_policy(device=device)
    final = evaluate(env, policy)
    return {
        "method": method,
        "seed": seed,
        "train_time_s": train_time,
        "curves": curves,
        "eval": {
            "episode_return": final["episode_return"],
            "violation_rate": final["violation_rate"][0],
            "episode_cost": final["episode_cost"][0],
        },
        "last_update": {k: v for k, v in last_losses.items()},
    }


