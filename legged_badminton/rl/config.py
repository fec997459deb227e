"""Training configuration: rsl-rl 5.5.1's OnPolicyRunner settings and the scripts' own keys (seed, iterations,
logging, resume). Typed dataclasses; ``to_rsl_rl()`` gives the dict rsl-rl reads."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from legged_badminton.errors import ConfigError


@dataclass
class AlgorithmCfg:
    class_name: str = "legged_badminton.rl.ppo:PPO"
    value_loss_coef: float = 1.0
    use_clipped_value_loss: bool = True
    clip_param: float = 0.2
    entropy_coef: float = 0.0016
    num_learning_epochs: int = 5
    num_mini_batches: int = 4
    learning_rate: float = 1.0e-3
    schedule: str = "adaptive"
    gamma: float = 0.995
    lam: float = 0.975
    desired_kl: float = 0.01
    max_grad_norm: float = 1.0
    optimizer: str = "adamw"
    extra: dict[str, Any] = field(default_factory=dict)  # algorithm-specific keys (e.g. N-P3O's kappa schedule)


@dataclass
class TrainCfg:
    """rsl-rl 5.5.1 OnPolicyRunner configuration + the scripts' own keys (seed, iterations, logging, resume)."""

    experiment_name: str = "anymal_reach"
    run_name: str = ""
    max_iterations: int = 3000
    num_steps_per_env: int = 24
    save_interval: int = 50
    seed: int = 1
    resume: bool = False
    load_run: str = "-1"  # "-1": the newest run by modification time
    checkpoint: int = -1  # -1: the last checkpoint of that run
    # observation groups each network reads (rsl-rl's obs_groups); an asymmetric critic reads its own noiseless group
    actor_obs_groups: tuple[str, ...] = ("policy",)
    critic_obs_groups: tuple[str, ...] = ("policy", "critic")
    actor_hidden_dims: tuple[int, ...] = (512, 256, 128)
    critic_hidden_dims: tuple[int, ...] = (512, 256, 128)
    activation: str = "elu"
    init_std: float = 0.5
    # clamp of the action std (in action units): rsl-rl's default (1e-6, 1e6) let the state-dependent std head run away
    # to ~4000 in a GPU run of anymal_reach (iteration 186), after which the physics diverged and learning decayed
    std_range: tuple[float, float] = (0.01, 1.0)
    state_dependent_std: bool = True
    obs_normalization: bool = True
    entropy_coef_decay: float = 0.99993  # per iteration (paper)
    algorithm: AlgorithmCfg = field(default_factory=AlgorithmCfg)
    logger: str = "tensorboard"

    def __post_init__(self):
        if self.max_iterations < 0:
            raise ConfigError(f"train.max_iterations: expected >= 0, got {self.max_iterations}")
        if self.num_steps_per_env < 1:
            raise ConfigError(f"train.num_steps_per_env: expected >= 1, got {self.num_steps_per_env}")
        lo, hi = self.std_range
        if not (0 < lo < hi and lo <= self.init_std <= hi):
            raise ConfigError(f"train.std_range: expected 0 < min <= init_std ({self.init_std}) <= max, got {self.std_range}")

    def to_rsl_rl(self) -> dict:
        """The dict that rsl-rl's OnPolicyRunner reads."""
        dist = {
            "class_name": "HeteroscedasticGaussianDistribution" if self.state_dependent_std else "GaussianDistribution",
            "init_std": self.init_std,
            "std_range": list(self.std_range),
            "std_type": "log" if self.state_dependent_std else "scalar",
        }
        alg = {k: v for k, v in self.algorithm.__dict__.items() if k != "extra"}
        alg["entropy_coef_decay"] = self.entropy_coef_decay
        alg.update(self.algorithm.extra)
        alg["rnd_cfg"] = None
        alg["symmetry_cfg"] = None
        return {
            "num_steps_per_env": self.num_steps_per_env,
            "save_interval": self.save_interval,
            "obs_groups": {"actor": list(self.actor_obs_groups), "critic": list(self.critic_obs_groups)},
            "run_name": self.run_name,
            "logger": self.logger,
            "algorithm": alg,
            "actor": {
                "class_name": "MLPModel",
                "hidden_dims": list(self.actor_hidden_dims),
                "activation": self.activation,
                "obs_normalization": self.obs_normalization,
                "distribution_cfg": dist,
            },
            "critic": {
                "class_name": "MLPModel",
                "hidden_dims": list(self.critic_hidden_dims),
                "activation": self.activation,
                "obs_normalization": self.obs_normalization,
            },
        }
