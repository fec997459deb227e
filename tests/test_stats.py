import pytest
import torch

from legged_badminton.utils.stats import StepStats


def test_means_over_masked_entries_across_steps_then_cleared():
    s = StepStats("cpu")
    s.add_mean("a", torch.tensor([1.0, 2.0, 3.0]), torch.tensor([True, False, True]))
    s.add_mean("a", torch.tensor([10.0, 0.0, 0.0]), torch.tensor([True, False, False]))
    s.add_mean("none", torch.tensor([5.0, 6.0]), torch.tensor([False, False]))  # no entry: not emitted
    s.add_mean("rate", torch.tensor(0.25))  # a 0-d value counts once
    s.add_mean("rate", torch.tensor(0.75))
    s.add_max("m", torch.tensor([1.0, 7.0]))
    s.add_max("m", torch.tensor([3.0]))
    out = s.emit()
    assert set(out) == {"a", "rate", "m"}
    assert float(out["a"]) == pytest.approx((1 + 3 + 10) / 3)
    assert float(out["rate"]) == pytest.approx(0.5)
    assert float(out["m"]) == 7.0
    assert s.emit() == {}


def test_bool_values_give_fractions():
    s = StepStats("cpu")
    s.add_mean("f", torch.tensor([True, False, True, True]), torch.tensor([True, True, True, False]))
    assert float(s.emit()["f"]) == pytest.approx(2 / 3)
