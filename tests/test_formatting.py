"""Rounding of floats in committed files (vfm_analysis.results.formatting, written by results.strict)."""

import json
import math

import numpy as np
import pytest

from vfm_analysis.results.formatting import format_float, round_significant
from vfm_analysis.results.strict import json_text


def test_machine_noise_is_rounded_away():
    # Two values that differ at 1e-15 relative (the size of the cross-machine noise) write the same text.
    x = 0.123456789012345
    y = x * (1 + 1e-15)
    assert x != y
    assert format_float(x) == format_float(y)
    assert json_text({"v": x}) == json_text({"v": y})


def test_twelve_digits_are_kept():
    x = 1.23456789012345
    assert format_float(x) == "1.23456789012"
    assert abs(round_significant(x) - x) <= 0.5e-11 * abs(x)


def test_numpy_and_nonfinite():
    text = json_text({"a": np.array([1.0, np.nan]), "b": np.float64(0.1) + np.float64(0.2), "n": np.int64(3)})
    assert json.loads(text) == {"a": [1.0, None], "b": 0.3, "n": 3}
    assert format_float(math.inf) == "inf"


@pytest.mark.parametrize("digits", [0, 18, 2.5, True])
def test_bad_digits(digits):
    with pytest.raises(ValueError, match="digits"):
        round_significant(1.0, digits)
