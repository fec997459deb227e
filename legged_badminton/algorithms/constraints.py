"""Constraint terms as configuration, and the manager that turns them into per-step costs.

Convention (one place, used by the env and by N-P3O):

* A term function has the signature ``func(env, **params) -> Tensor(num_envs,)`` and returns the raw per-step
  *constrained quantity* (e.g. ``|I_total|`` in amperes), on the env's device.
* The constraint is satisfied while ``value <= limit``. The manager turns the value into a non-negative cost:
  ``cost_type="hinge"``: ``relu(value - limit) / scale`` (how far over the limit, in units of ``scale``);
  ``cost_type="indicator"``: ``1.0`` where ``value > limit`` else ``0.0``.
  Either way ``cost > 0`` exactly when the step violates the limit, so N-P3O's violation rate is ``mean(cost > 0)``.
* ``budget`` is N-P3O's ``d`` expressed as an allowed *average cost per step*: the algorithm enforces
  ``(1 - gamma) * J_C <= budget`` where ``J_C`` is the discounted cost return. ``budget=0`` asks for no violation.
* ``kappa_init`` / ``kappa_max`` bound the penalty weight kappa of this constraint; the growth schedule is
  configured on the algorithm (train cfg ``algorithm`` sub-dict).

The env evaluates ``ConstraintManager.compute(env)`` every control step and puts the result in
``extras["costs"]`` (num_envs x num_constraints, float, env device).
"""

from __future__ import annotations

import importlib
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import torch

from legged_badminton.errors import ConfigError, InputError

COST_TYPES = ("hinge", "indicator")


@dataclass
class ConstraintTermCfg:
    """One constraint: ``func(env, **params) <= limit`` per step, enforced by N-P3O with weight kappa."""

    func: Callable[..., torch.Tensor] | str
    """Term function, or ``"package.module:function"``. Returns the constrained quantity, shape (num_envs,)."""
    limit: float
    """Per-step threshold on the quantity: satisfied while ``value <= limit``."""
    kappa_init: float = 0.1
    """Initial N-P3O penalty weight."""
    params: dict[str, Any] = field(default_factory=dict)
    """Keyword arguments passed to ``func``."""
    kappa_max: float = 1.0
    """Upper bound of the kappa schedule."""
    budget: float = 0.0
    """N-P3O's d as an allowed average cost per step, ``(1-gamma) J_C <= budget``."""
    cost_type: str = "hinge"
    """``"hinge"`` (relu(value - limit) / scale) or ``"indicator"`` (value > limit)."""
    scale: float = 1.0
    """Divisor of the hinge cost (units of the quantity). Ignored by the indicator cost."""
    name: str | None = None
    """Only needed when terms are given as a list; in a dict the key is the name."""


def resolve_term_func(func: Callable | str, where: str) -> Callable:
    """Return the callable named by ``func`` (a callable or ``"module:attr"``); ConfigError naming ``where``."""
    if callable(func):
        return func
    if not isinstance(func, str) or ":" not in func:
        raise ConfigError(f"{where}.func: expected a callable or 'package.module:function', got {func!r}")
    module_name, attr = func.split(":", 1)
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:
        raise ConfigError(f"{where}.func: cannot import module '{module_name}' ({exc})") from None
    resolved = getattr(module, attr, None)
    if resolved is None or not callable(resolved):
        raise ConfigError(f"{where}.func: module '{module_name}' has no callable '{attr}'")
    return resolved


def _check_finite(value: Any, where: str, minimum: float | None = None, strict: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(float(value)):
        raise ConfigError(f"{where}: expected a finite number, got {value!r}")
    value = float(value)
    if minimum is not None and (value <= minimum if strict else value < minimum):
        op = ">" if strict else ">="
        raise ConfigError(f"{where}: expected a value {op} {minimum}, got {value}")
    return value


def validate_term(name: str, cfg: ConstraintTermCfg) -> ConstraintTermCfg:
    """Check one term; return a copy with ``func`` resolved to a callable and ``name`` set."""
    where = f"constraints['{name}']"
    if not isinstance(cfg, ConstraintTermCfg):
        raise ConfigError(f"{where}: expected a ConstraintTermCfg, got {type(cfg).__name__}")
    func = resolve_term_func(cfg.func, where)
    _check_finite(cfg.limit, f"{where}.limit")
    kappa_init = _check_finite(cfg.kappa_init, f"{where}.kappa_init", minimum=0.0)
    kappa_max = _check_finite(cfg.kappa_max, f"{where}.kappa_max", minimum=0.0)
    if kappa_max < kappa_init:
        raise ConfigError(f"{where}.kappa_max: expected >= kappa_init ({kappa_init}), got {kappa_max}")
    _check_finite(cfg.budget, f"{where}.budget", minimum=0.0)
    _check_finite(cfg.scale, f"{where}.scale", minimum=0.0, strict=True)
    if cfg.cost_type not in COST_TYPES:
        raise ConfigError(f"{where}.cost_type: expected one of {COST_TYPES}, got {cfg.cost_type!r}")
    if not isinstance(cfg.params, Mapping):
        raise ConfigError(f"{where}.params: expected a dict of keyword arguments, got {type(cfg.params).__name__}")
    return replace(cfg, func=func, params=dict(cfg.params), name=name)


def normalize_terms(
    terms: Mapping[str, ConstraintTermCfg] | Sequence[ConstraintTermCfg] | None,
) -> dict[str, ConstraintTermCfg]:
    """Validate a dict (name -> term) or a list of named terms; return an ordered, validated dict."""
    if terms is None:
        return {}
    if isinstance(terms, Mapping):
        items = list(terms.items())
    elif isinstance(terms, Sequence) and not isinstance(terms, str):
        items = []
        for i, term in enumerate(terms):
            name = getattr(term, "name", None)
            if not isinstance(name, str) or not name:
                raise ConfigError(f"constraints[{i}].name: a list of terms needs a non-empty name on each, got {name!r}")
            items.append((name, term))
    else:
        raise ConfigError(f"constraints: expected a dict of ConstraintTermCfg or a list of them, got {type(terms).__name__}")
    out: dict[str, ConstraintTermCfg] = {}
    for name, term in items:
        if not isinstance(name, str) or not name or "/" in name:
            raise ConfigError(f"constraints: term name must be a non-empty string without '/', got {name!r}")
        if name in out:
            raise ConfigError(f"constraints: duplicate term name '{name}'")
        out[name] = validate_term(name, term)
    return out


class ConstraintManager:
    """Evaluates constraint terms against an env and returns costs (num_envs x num_constraints)."""

    def __init__(
        self,
        terms: Mapping[str, ConstraintTermCfg] | Sequence[ConstraintTermCfg] | None,
        num_envs: int,
        device: str | torch.device = "cpu",
    ) -> None:
        if isinstance(num_envs, bool) or not isinstance(num_envs, int) or num_envs <= 0:
            raise ConfigError(f"ConstraintManager.num_envs: expected a positive int, got {num_envs!r}")
        self.terms = normalize_terms(terms)
        self.names: list[str] = list(self.terms)
        self.num_envs = num_envs
        self.device = torch.device(device)
        k = len(self.names)
        # Per-column constants as tensors so compute() is a handful of batched ops, no per-env Python.
        self._limits = torch.tensor([t.limit for t in self.terms.values()], dtype=torch.float, device=self.device)
        self._scales = torch.tensor([t.scale for t in self.terms.values()], dtype=torch.float, device=self.device)
        self._is_hinge = torch.tensor(
            [t.cost_type == "hinge" for t in self.terms.values()], dtype=torch.bool, device=self.device
        )
        self.values = torch.zeros(num_envs, k, device=self.device)
        """Raw constrained quantities of the last ``compute`` call."""
        self.costs = torch.zeros(num_envs, k, device=self.device)
        """Costs of the last ``compute`` call."""

    @property
    def num_constraints(self) -> int:
        return len(self.names)

    def index(self, name: str) -> int:
        """Column of constraint ``name``; ConfigError listing the known names otherwise."""
        if name not in self.terms:
            raise ConfigError(f"unknown constraint '{name}': the env defines {self.names}")
        return self.names.index(name)

    def compute(self, env: Any) -> torch.Tensor:
        """Evaluate every term on ``env``; return costs (num_envs, num_constraints), float, on the manager device."""
        for j, (name, term) in enumerate(self.terms.items()):
            value = term.func(env, **term.params)
            if not isinstance(value, torch.Tensor) or value.shape != (self.num_envs,):
                got = tuple(value.shape) if isinstance(value, torch.Tensor) else type(value).__name__
                raise InputError(
                    f"constraint '{name}': term function {getattr(term.func, '__name__', term.func)} must return a "
                    f"tensor of shape ({self.num_envs},), got {got}"
                )
            self.values[:, j] = value.to(device=self.device, dtype=torch.float)
        over = self.values - self._limits
        hinge = torch.relu(over) / self._scales
        indicator = (over > 0).float()
        self.costs.copy_(torch.where(self._is_hinge, hinge, indicator))  # in place: CUDA graphs keep addresses
        return self.costs

    def log_dict(self, valid: torch.Tensor | None = None) -> dict[str, torch.Tensor]:
        """Per-term statistics of the last step for ``extras["log"]`` (keys with '/' are logged verbatim).
        ``valid`` (num_envs,) bool: the envs to count (the env passes the worlds whose physics did not diverge)."""
        out: dict[str, torch.Tensor] = {}
        values, costs = self.values, self.costs
        if valid is not None:
            values = torch.where(valid[:, None], values, torch.full_like(values, -torch.inf))
            costs = torch.where(valid[:, None], costs, torch.zeros_like(costs))
        n = valid.sum().clamp(min=1) if valid is not None else self.num_envs
        for j, name in enumerate(self.names):
            out[f"Constraint/{name}/value_max"] = values[:, j].max()
            out[f"Constraint/{name}/violation_rate"] = (costs[:, j] > 0).float().sum() / n
        return out


# ----------------------------------------------------------------------------------------------------------------
# Term functions
# ----------------------------------------------------------------------------------------------------------------


def arm_current_cost(env: Any) -> torch.Tensor:
    """|I_total| [A] of the arm, read from ``env.arm_current`` (num_envs,), computed by the actuator model.

    Returns the constrained quantity; pair it with ``limit=8.0`` (the fuse) so the manager turns it into a cost.
    """
    current = getattr(env, "arm_current", None)
    if not isinstance(current, torch.Tensor):
        raise InputError(
            f"arm_current_cost: env {type(env).__name__} must expose 'arm_current' as a tensor (num_envs,) in A, "
            f"got {type(current).__name__}"
        )
    if current.dim() != 1:
        raise InputError(f"arm_current_cost: env.arm_current must have shape (num_envs,), got {tuple(current.shape)}")
    return current.abs()


def arm_current_constraint(
    max_current: float = 8.0,
    kappa_init: float = 0.1,
    kappa_max: float = 1.0,
    cost_type: str = "indicator",
    budget: float = 0.0,
    scale: float = 1.0,
) -> ConstraintTermCfg:
    """The paper's fuse constraint |I_total| < 8 A as a term config.

    Indicator cost by default: a fuse trips on any excess, and with an indicator ``budget`` is an allowed rate of
    violating steps (see docs/n_p3o.md for the benchmark behind this choice). ``cost_type="hinge"`` gives amperes
    over the limit divided by ``scale``.
    """
    return ConstraintTermCfg(
        func=arm_current_cost,
        limit=max_current,
        kappa_init=kappa_init,
        kappa_max=kappa_max,
        cost_type=cost_type,
        budget=budget,
        scale=scale,
    )
