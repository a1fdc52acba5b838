"""Floats written to committed files: rounded to the digits that are meaningful.

A computed float carries rounding noise in its last digits that depends on
the machine (BLAS, vector width, fused multiply-add): the same run differs
at about 1e-15 relative between machines. Written with ``repr`` it changes a
committed file on every machine. The writers of committed text (JSON, CSV,
Markdown) therefore round to :data:`SIGNIFICANT_DIGITS` significant digits,
three digits above that noise; a machine difference then changes a written
value only when the value lies within about 1e-15 of a rounding boundary of
the 12th digit (about one value in a thousand of those that differ at all).

Examples
--------
>>> round_significant(2.4290000000000003)
2.429
>>> round_significant(0.1 + 0.2, 3)
0.3
>>> round_significant({"a": [1.0000000000000002, 7], "b": float("nan")})
{'a': [1.0, 7], 'b': nan}
>>> format_float(1 / 3)
'0.333333333333'

JSON files are written with these digits by
:func:`vfm_analysis.results.strict.json_text`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

__all__ = ["SIGNIFICANT_DIGITS", "round_significant", "format_float"]

#: Significant digits of floats in committed files (machine noise is at about 1e-15 relative).
SIGNIFICANT_DIGITS = 12


def _check_digits(digits) -> int:
    if isinstance(digits, bool) or not isinstance(digits, (int, np.integer)) or not 1 <= digits <= 17:
        raise ValueError(f"digits must be an integer from 1 to 17, got {digits!r}")
    return int(digits)


def round_significant(value, digits: int = SIGNIFICANT_DIGITS):
    """``value`` with every float rounded to ``digits`` significant digits.

    Parameters
    ----------
    value : float, int, str, None, numpy scalar or array, or a list, tuple or mapping of these
        What to round; containers are rounded element by element (a numpy
        array becomes a list, a tuple a list, numpy scalars Python numbers).
    digits : int, optional
        Significant digits (1 to 17), default :data:`SIGNIFICANT_DIGITS`.

    Returns
    -------
    same structure
        Floats rounded (non-finite floats unchanged); ints, bools, strings
        and None unchanged.
    """
    digits = _check_digits(digits)
    return _round(value, digits)


def _round(value, digits):
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        x = float(value)
        return float(f"{x:.{digits}g}") if math.isfinite(x) else x
    if isinstance(value, np.ndarray):
        return _round(value.tolist(), digits)
    if isinstance(value, Mapping):
        return {k: _round(v, digits) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_round(v, digits) for v in value]
    return value


def format_float(value, digits: int = SIGNIFICANT_DIGITS) -> str:
    """A float as text with ``digits`` significant digits (``nan``, ``inf`` as such), for CSV cells.

    Parameters
    ----------
    value : float
        The number (anything ``float()`` accepts).
    digits : int, optional
        Significant digits (1 to 17), default :data:`SIGNIFICANT_DIGITS`.

    Returns
    -------
    str
        The shortest text of the rounded value (``2.429``, not ``2.42900000000``).
    """
    digits = _check_digits(digits)
    x = float(value)
    if not math.isfinite(x):
        return repr(x)
    return repr(float(f"{x:.{digits}g}"))
