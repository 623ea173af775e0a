"""The results document's numbers: values kept to 7 significant digits (``short``)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from legiq_torch.results.result_cells import short


def _by_text(values: np.ndarray) -> list[float]:  # the rule itself: each value through its 7-digit text
    return [float(f"{x:.7g}") for x in values.tolist()]


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_short_is_each_value_through_its_7_digit_text(dtype):
    # Whole numbers under 10^7 skip the text (their 7 digits are themselves): 9,999,999 stays, 10,000,001
    # becomes 10,000,000, 12,345,678 becomes 12,345,680; fractions, nan and inf go through it.
    rng = np.random.default_rng(0)
    values = np.concatenate([
        [0.0, -0.0, 1.0, -3.0, 2.5, 9_999_999.0, 10_000_001.0, 12_345_678.0, 1e7 + 0.5, math.nan, math.inf, -math.inf],
        rng.normal(size=200) * 10.0 ** rng.integers(-8, 9, 200), rng.integers(0, 10**8, 200)]).astype(dtype)
    got, expected = short(values), _by_text(values)
    assert [math.copysign(1, x) for x in got] == [math.copysign(1, x) for x in expected]  # -0.0 kept
    assert np.array_equal(np.array(got), np.array(expected), equal_nan=True)
    rows = values.reshape(4, -1)  # a 2-d array: a list of its rows' lists
    assert np.array_equal(np.array(short(rows)), np.array([_by_text(row) for row in rows]), equal_nan=True)
    assert short(np.array([10_000_001.0, 12_345_678.0])) == [10_000_000.0, 12_345_680.0]
