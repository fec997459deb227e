import pytest
import torch

from legged_badminton.utils.stats import StatBatch, StepStats


def _step(a_vals, a_mask, rate, m):
    b = StatBatch()
    b.add_mean("a", torch.tensor(a_vals), torch.tensor(a_mask))
    b.add_mean("none", torch.tensor([5.0, 6.0]), torch.tensor([False, False]))  # no entry: not emitted
    b.add_mean("rate", torch.tensor(rate))  # a 0-d value counts once
    b.add_max("m", torch.tensor(m))
    return b


def test_means_over_masked_entries_across_steps_then_cleared():
    s = StepStats("cpu")
    s.add(_step([1.0, 2.0, 3.0], [True, False, True], 0.25, [1.0, 7.0]))
    s.add(_step([10.0, 0.0, 0.0], [True, False, False], 0.75, [3.0]).stacked())
    out = s.emit()
    assert set(out) == {"a", "rate", "m"}
    assert float(out["a"]) == pytest.approx((1 + 3 + 10) / 3)
    assert float(out["rate"]) == pytest.approx(0.5)
    assert float(out["m"]) == 7.0
    assert s.emit() == {}


def test_bool_values_give_fractions():
    b = StatBatch()
    b.add_mean("f", torch.tensor([True, False, True, True]), torch.tensor([True, True, True, False]))
    s = StepStats("cpu")
    s.add(b)
    assert float(s.emit()["f"]) == pytest.approx(2 / 3)


def test_window_mixing_inference_mode_and_ordinary_steps():
    """An evaluation (inference mode) that stops inside a window, then ordinary steps: no in-place update of an
    inference tensor."""
    s = StepStats("cpu")
    with torch.inference_mode():
        b = StatBatch()
        b.add_mean("a", torch.tensor([1.0]))
        s.add(b)
    b = StatBatch()
    b.add_mean("a", torch.tensor([3.0]))
    s.add(b)
    assert float(s.emit()["a"]) == pytest.approx(2.0)
