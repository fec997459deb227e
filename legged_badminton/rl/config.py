"""Training configuration: rsl-rl 5.5.1's OnPolicyRunner settings and the scripts' own keys (seed, iterations,
logging, resume). Typed dataclasses; ``to_rsl_rl()`` gives the dict rsl-rl reads.

``validate()`` checks every field rsl-rl would otherwise reject deep inside a run (or accept and misbehave on), and
names it: ``train.save_interval: expected an integer >= 1, got 0``. Construction runs the cheap checks;
``validate()`` (called by the CLI after the command-line overrides) also resolves ``class_name`` and ``logger``.
"""

from __future__ import annotations

import inspect
import math
from dataclasses import dataclass, field
from typing import Any

from legged_badminton.errors import ConfigError

SEED_LIMIT = 2**32  # numpy's and Python's seeding accept [0, 2^32)
SCHEDULES = ("adaptive", "fixed")
OPTIMIZERS = ("adam", "adamw", "sgd", "rmsprop")  # rsl_rl.utils.resolve_optimizer
ACTIVATIONS = ("elu", "selu", "relu", "crelu", "lrelu", "tanh", "sigmoid", "softplus", "gelu", "swish", "mish",
               "identity")  # rsl_rl.utils.resolve_nn_activation
LOGGER_ALIASES = ("tensorboard", "wandb", "neptune")
# keys of the algorithm dict that construct_algorithm consumes itself (not constructor arguments)
CONSTRUCTION_KEYS = {"class_name", "rnd_cfg", "symmetry_cfg", "share_cnn_encoders", "constraints"}


def _int(name: str, value, lo: int, hi: int | None = None) -> None:
    ok = isinstance(value, int) and not isinstance(value, bool) and value >= lo and (hi is None or value < hi)
    if not ok:
        rng = f">= {lo}" if hi is None else f"in [{lo}, {hi})"
        raise ConfigError(f"{name}: expected an integer {rng}, got {value!r}")


def _number(name: str, value, lo: float, hi: float = math.inf, lo_open: bool = True, hi_open: bool = False) -> None:
    ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
    if ok:
        ok = (value > lo if lo_open else value >= lo) and (value < hi if hi_open else value <= hi)
    if not ok:
        left, right = "(" if lo_open else "[", ")" if hi_open or hi == math.inf else "]"
        raise ConfigError(f"{name}: expected a finite number in {left}{lo}, {hi}{right}, got {value!r}")


def _resolve(name: str, class_name):
    from rsl_rl.utils import resolve_callable

    try:
        return resolve_callable(class_name)
    except (ImportError, AttributeError, ValueError, TypeError) as e:
        raise ConfigError(f"{name}: cannot resolve {class_name!r} ({type(e).__name__}: {e})") from None


def constructor_parameters(cls) -> set[str] | None:
    """Keyword arguments ``cls(...)`` accepts, following ``**kwargs`` up the MRO; None if some ``__init__`` takes
    ``**kwargs`` that nothing above names (then any key may be valid)."""
    names: set[str] = set()
    for klass in cls.__mro__:
        if "__init__" not in klass.__dict__ or klass is object:
            continue
        params = inspect.signature(klass.__init__).parameters.values()
        names |= {p.name for p in params if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)}
        if not any(p.kind is p.VAR_KEYWORD for p in params):
            return names - {"self"}
    return None


# TrainCfg.model_compile: the torch.compile modes rsl-rl accepts for its models (None: not compiled)
MODEL_COMPILE_MODES = (None, "default", "max-autotune-no-cudagraphs")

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

    def validate(self, resolve: bool = True) -> None:
        p = "train.algorithm"
        if not isinstance(self.class_name, str) or not self.class_name:
            raise ConfigError(f"{p}.class_name: expected 'package.module:Class', got {self.class_name!r}")
        _number(f"{p}.learning_rate", self.learning_rate, 0.0)
        _number(f"{p}.gamma", self.gamma, 0.0, 1.0)
        _number(f"{p}.lam", self.lam, 0.0, 1.0, lo_open=False)
        _number(f"{p}.clip_param", self.clip_param, 0.0)
        _number(f"{p}.entropy_coef", self.entropy_coef, 0.0, lo_open=False)
        _number(f"{p}.value_loss_coef", self.value_loss_coef, 0.0, lo_open=False)
        _number(f"{p}.max_grad_norm", self.max_grad_norm, 0.0)
        _int(f"{p}.num_learning_epochs", self.num_learning_epochs, 1)
        _int(f"{p}.num_mini_batches", self.num_mini_batches, 1)
        if self.schedule not in SCHEDULES:
            raise ConfigError(f"{p}.schedule: expected one of {list(SCHEDULES)}, got {self.schedule!r}")
        if self.schedule == "adaptive":
            _number(f"{p}.desired_kl", self.desired_kl, 0.0)
        if not isinstance(self.optimizer, str) or self.optimizer.lower() not in OPTIMIZERS:
            raise ConfigError(f"{p}.optimizer: expected one of {list(OPTIMIZERS)}, got {self.optimizer!r}")
        if not isinstance(self.use_clipped_value_loss, bool):
            raise ConfigError(f"{p}.use_clipped_value_loss: expected a bool, got {self.use_clipped_value_loss!r}")
        if not isinstance(self.extra, dict):
            raise ConfigError(f"{p}.extra: expected a dict, got {type(self.extra).__name__}")
        if resolve:
            self._validate_class()

    def _validate_class(self) -> None:
        p = "train.algorithm"
        cls = _resolve(f"{p}.class_name", self.class_name)
        if not (inspect.isclass(cls) and callable(getattr(cls, "construct_algorithm", None))):
            raise ConfigError(f"{p}.class_name: {self.class_name!r} is not an rsl-rl algorithm class "
                              f"(no construct_algorithm)")
        accepted = constructor_parameters(cls)
        if accepted is None:
            return
        if "entropy_coef_decay" not in accepted:
            raise ConfigError(f"train.entropy_coef_decay: {self.class_name} has no entropy decay (use "
                              f"legged_badminton.rl.ppo:PPO or legged_badminton.algorithms.n_p3o:NP3O)")
        accepted |= CONSTRUCTION_KEYS
        fixed = {f for f in self.__dataclass_fields__ if f != "extra"}
        for key in sorted(set(self.extra) | fixed):
            if key not in accepted and key != "class_name":
                where = f"{p}.extra['{key}']" if key in self.extra else f"{p}.{key}"
                raise ConfigError(f"{where}: not an option of {self.class_name}")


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
    load_run: str = "-1"  # "-1": the run with the newest checkpoint
    checkpoint: int = -1  # -1: the last loadable checkpoint of that run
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
    # observation groups of the env each model reads (rsl-rl's obs_groups): the critic also sees critic-only terms
    obs_groups: dict[str, list[str]] = field(default_factory=lambda: {"actor": ["policy"], "critic": ["policy", "critic"]})
    algorithm: AlgorithmCfg = field(default_factory=AlgorithmCfg)
    logger: str | dict = "tensorboard"
    # rsl-rl reads every observation, reward and done back to the host each step to look for NaN (three GPU syncs
    # per step). The env guards that itself: a world that is non-finite or runs away terminates, its reward is
    # dropped and its solver state is cleared (LeggedEnv._diverged), so the check only costs time.
    check_for_nan: bool = False
    # torch.compile the actor and the critics (rsl-rl's torch_compile_mode): None (off), "default" or
    # "max-autotune-no-cudagraphs". The update is launch-bound (docs/performance.md); rsl-rl rejects the CUDA-graph
    # modes, since its models are called with several batch shapes whose outputs are kept
    model_compile: str | None = None

    def __post_init__(self):
        self.validate(resolve=False)

    def validate(self, resolve: bool = True) -> None:
        """Field checks (ConfigError naming ``train.<field>``); ``resolve`` also imports class_name and logger."""
        for name in ("experiment_name", "run_name"):
            value = getattr(self, name)
            if not isinstance(value, str) or "/" in value or "\\" in value or "\0" in value or value in (".", ".."):
                raise ConfigError(f"train.{name}: expected a directory name (no '/'), got {value!r}")
        if not self.experiment_name:
            raise ConfigError("train.experiment_name: expected a non-empty name, got ''")
        _int("train.max_iterations", self.max_iterations, 0)
        _int("train.num_steps_per_env", self.num_steps_per_env, 1)
        _int("train.save_interval", self.save_interval, 1)
        _int("train.seed", self.seed, 0, SEED_LIMIT)
        _int("train.checkpoint", self.checkpoint, -1)
        if not isinstance(self.load_run, str):
            raise ConfigError(f"train.load_run: expected a run directory name or '-1', got {self.load_run!r}")
        for name in ("actor_hidden_dims", "critic_hidden_dims"):
            dims = getattr(self, name)
            if not (isinstance(dims, (tuple, list)) and dims and all(isinstance(d, int) and d >= 1 for d in dims)):
                raise ConfigError(f"train.{name}: expected a non-empty list of positive integers, got {dims!r}")
        if not isinstance(self.activation, str) or self.activation.lower() not in ACTIVATIONS:
            raise ConfigError(f"train.activation: expected one of {list(ACTIVATIONS)}, got {self.activation!r}")
        lo, hi = self.std_range
        if not (0 < lo < hi and lo <= self.init_std <= hi):
            raise ConfigError(f"train.std_range: expected 0 < min <= init_std ({self.init_std}) <= max, got {self.std_range}")
        _number("train.entropy_coef_decay", self.entropy_coef_decay, 0.0, 1.0)
        if not (isinstance(self.obs_groups, dict) and "actor" in self.obs_groups and "critic" in self.obs_groups
                and all(isinstance(v, (list, tuple)) and v and all(isinstance(g, str) for g in v)
                        for v in self.obs_groups.values())):
            raise ConfigError(f"train.obs_groups: expected {{'actor': [group, ...], 'critic': [group, ...]}}, "
                              f"got {self.obs_groups!r}")
        if self.model_compile not in MODEL_COMPILE_MODES:
            raise ConfigError(f"train.model_compile: expected one of {list(MODEL_COMPILE_MODES)}, got "
                              f"{self.model_compile!r}")
        self._validate_logger(resolve)
        self.algorithm.validate(resolve)

    def _validate_logger(self, resolve: bool) -> None:
        if isinstance(self.logger, str):
            if self.logger not in LOGGER_ALIASES:
                raise ConfigError(f"train.logger: expected one of {list(LOGGER_ALIASES)} or a dict with 'class_name', "
                                  f"got {self.logger!r}")
        elif isinstance(self.logger, dict) and isinstance(self.logger.get("class_name"), str):
            if resolve:
                _resolve("train.logger.class_name", self.logger["class_name"])
        else:
            raise ConfigError(f"train.logger: expected one of {list(LOGGER_ALIASES)} or a dict with 'class_name', "
                              f"got {self.logger!r}")

    def check_rollout(self, num_envs: int) -> None:
        """The rollout must fill every mini-batch (rsl-rl would build empty ones)."""
        size = num_envs * self.num_steps_per_env
        if self.algorithm.num_mini_batches > size:
            raise ConfigError(f"train.algorithm.num_mini_batches: expected <= num_envs x num_steps_per_env = {size}, "
                              f"got {self.algorithm.num_mini_batches}")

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
            "obs_groups": {k: list(v) for k, v in self.obs_groups.items()},
            "run_name": self.run_name,
            "logger": self.logger,
            "check_for_nan": self.check_for_nan,
            "torch_compile_mode": self.model_compile,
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
