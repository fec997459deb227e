"""Constraint terms as config, the ConstraintManager, and the arm current term."""

from types import SimpleNamespace

import pytest
import torch

from legged_badminton.algorithms.constraints import (
    ConstraintManager,
    ConstraintTermCfg,
    arm_current_constraint,
    arm_current_cost,
)
from legged_badminton.errors import ConfigError, InputError


def _value(env, key="x"):
    return getattr(env, key)


def test_hinge_and_indicator_costs():
    env = SimpleNamespace(x=torch.tensor([0.5, 1.0, 1.5, 3.0]), y=torch.tensor([-1.0, 2.0, 0.0, 5.0]))
    mgr = ConstraintManager(
        {
            "hinge": ConstraintTermCfg(func=_value, limit=1.0, scale=0.5),
            "ind": ConstraintTermCfg(func=_value, limit=1.0, params={"key": "y"}, cost_type="indicator"),
        },
        num_envs=4,
    )
    costs = mgr.compute(env)
    assert costs.shape == (4, 2) and costs.dtype == torch.float
    torch.testing.assert_close(costs[:, 0], torch.tensor([0.0, 0.0, 1.0, 4.0]))  # relu(x - 1) / 0.5
    torch.testing.assert_close(costs[:, 1], torch.tensor([0.0, 1.0, 0.0, 1.0]))
    log = mgr.log_dict()
    assert float(log["Constraint/hinge/violation_rate"]) == 0.5
    assert float(log["Constraint/ind/value_max"]) == 5.0


def test_arm_current_term_on_fake_env():
    env = SimpleNamespace(arm_current=torch.tensor([2.0, -7.9, 8.5, -10.0, 8.0]))
    mgr = ConstraintManager(
        {"arm_current": arm_current_constraint(), "arm_hinge": arm_current_constraint(cost_type="hinge")}, num_envs=5
    )
    costs = mgr.compute(env)
    torch.testing.assert_close(costs[:, 0], torch.tensor([0.0, 0.0, 1.0, 1.0, 0.0]))  # 8.0 A exactly is allowed
    torch.testing.assert_close(costs[:, 1], torch.tensor([0.0, 0.0, 0.5, 2.0, 0.0]))  # amperes over the limit
    torch.testing.assert_close(arm_current_cost(env), env.arm_current.abs())


def test_log_skips_invalid_envs():
    """log_dict(valid=...): a diverged world (NaN current) counts neither in the max nor in the violation rate."""
    env = SimpleNamespace(arm_current=torch.tensor([2.0, float("nan"), 8.5, 3.0]))
    mgr = ConstraintManager({"arm_current": arm_current_constraint(cost_type="hinge")}, num_envs=4)
    mgr.compute(env)
    log = mgr.log_dict(valid=torch.tensor([True, False, True, True]))
    assert float(log["Constraint/arm_current/value_max"]) == 8.5
    assert float(log["Constraint/arm_current/violation_rate"]) == pytest.approx(1 / 3)


def test_arm_current_term_needs_env_attribute():
    with pytest.raises(InputError, match="arm_current"):
        arm_current_cost(SimpleNamespace())
    with pytest.raises(InputError, match="shape"):
        arm_current_cost(SimpleNamespace(arm_current=torch.zeros(3, 2)))


def test_func_given_by_name_resolves_and_unknown_name_fails():
    cfg = ConstraintTermCfg(func="legged_badminton.algorithms.constraints:arm_current_cost", limit=8.0)
    mgr = ConstraintManager({"arm": cfg}, num_envs=2)
    assert mgr.terms["arm"].func is arm_current_cost
    with pytest.raises(ConfigError, match=r"constraints\['arm'\]\.func: module .* has no callable 'arm_curent'"):
        ConstraintManager(
            {"arm": ConstraintTermCfg(func="legged_badminton.algorithms.constraints:arm_curent", limit=8.0)}, 2
        )
    with pytest.raises(ConfigError, match="cannot import module"):
        ConstraintManager({"arm": ConstraintTermCfg(func="no_such_pkg.mod:f", limit=8.0)}, 2)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"limit": float("nan")}, r"\.limit: expected a finite number"),
        ({"kappa_init": 2.0, "kappa_max": 1.0}, r"\.kappa_max: expected >= kappa_init"),
        ({"kappa_init": -0.1}, r"\.kappa_init: expected a value >= 0"),
        ({"budget": -1.0}, r"\.budget"),
        ({"cost_type": "square"}, r"\.cost_type: expected one of"),
        ({"scale": 0.0}, r"\.scale: expected a value > 0"),
        ({"params": [1, 2]}, r"\.params: expected a dict"),
    ],
)
def test_invalid_term_fields_fail_clearly(kwargs, match):
    term = ConstraintTermCfg(**{"func": _value, "limit": 1.0, **kwargs})
    with pytest.raises(ConfigError, match=r"constraints\['c'\]" + match):
        ConstraintManager({"c": term}, num_envs=2)


def test_list_of_terms_needs_names_and_rejects_duplicates():
    named = [ConstraintTermCfg(func=_value, limit=1.0, name="a"), ConstraintTermCfg(func=_value, limit=2.0, name="b")]
    assert ConstraintManager(named, num_envs=1).names == ["a", "b"]
    with pytest.raises(ConfigError, match="needs a non-empty name"):
        ConstraintManager([ConstraintTermCfg(func=_value, limit=1.0)], num_envs=1)
    with pytest.raises(ConfigError, match="duplicate term name 'a'"):
        ConstraintManager([named[0], named[0]], num_envs=1)


def test_term_returning_wrong_shape_fails_clearly():
    mgr = ConstraintManager({"c": ConstraintTermCfg(func=_value, limit=1.0)}, num_envs=3)
    with pytest.raises(InputError, match=r"constraint 'c'.*shape \(3,\), got \(3, 1\)"):
        mgr.compute(SimpleNamespace(x=torch.zeros(3, 1)))


def test_unknown_index_lists_known_names():
    mgr = ConstraintManager({"arm_current": arm_current_constraint()}, num_envs=1)
    with pytest.raises(ConfigError, match=r"unknown constraint 'arm'.*\['arm_current'\]"):
        mgr.index("arm")
