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
>>> dumps({"x": 2.4290000000000003, "inf": float("inf")})
'{"x": 2.429, "inf": null}'
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping

import numpy as np

__all__ = ["SIGNIFICANT_DIGITS", "round_significant", "format_float", "dumps", "RoundingEncoder"]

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


def _finite_or_none(value):
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _finite_or_none(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_finite_or_none(v) for v in value]
    return value


class RoundingEncoder(json.JSONEncoder):
    """JSON encoder that rounds floats to ``digits`` significant digits and writes NaN and inf as ``null``.

    Parameters
    ----------
    *args
        Passed to :class:`json.JSONEncoder`.
    digits : int, optional
        Significant digits, default :data:`SIGNIFICANT_DIGITS`.
    **kwargs
        Passed to :class:`json.JSONEncoder` (``indent``, ``sort_keys``, ...);
        ``allow_nan`` is always False (non-finite floats are written as
        ``null`` before encoding).
    """

    def __init__(self, *args, digits: int = SIGNIFICANT_DIGITS, **kwargs):
        kwargs["allow_nan"] = False
        super().__init__(*args, **kwargs)
        self.digits = _check_digits(digits)

    def _prepare(self, o):
        """``o`` rounded, non-finite floats as None."""
        return _finite_or_none(_round(o, self.digits))

    def encode(self, o):
        """JSON text of ``o`` with rounded floats.

        Parameters
        ----------
        o : object
            JSON-ready data (numpy scalars and arrays allowed).

        Returns
        -------
        str
            The JSON text, NaN and inf as ``null``.
        """
        return super().encode(self._prepare(o))

    def iterencode(self, o, _one_shot=False):
        """JSON chunks of ``o`` with rounded floats (used by ``json.dump``).

        Parameters
        ----------
        o : object
            JSON-ready data (numpy scalars and arrays allowed).
        _one_shot : bool, optional
            As in :meth:`json.JSONEncoder.iterencode`.

        Returns
        -------
        iterator of str
            The JSON text in chunks.
        """
        return super().iterencode(self._prepare(o), _one_shot)

    def default(self, o):
        """numpy scalars and arrays as rounded Python numbers and lists.

        Parameters
        ----------
        o : object
            A value the base encoder cannot write.

        Returns
        -------
        object
            Its rounded plain-Python form (non-finite floats None).

        Raises
        ------
        TypeError
            For anything but a numpy scalar or array (as
            :meth:`json.JSONEncoder.default`).
        """
        if isinstance(o, (np.generic, np.ndarray)):
            return self._prepare(o.tolist() if isinstance(o, np.ndarray) else o.item())
        return super().default(o)


def dumps(obj, *, digits: int = SIGNIFICANT_DIGITS, **kwargs) -> str:
    """``json.dumps`` with :class:`RoundingEncoder` (floats rounded, NaN and inf as ``null``).

    Parameters
    ----------
    obj : object
        JSON-ready data (numpy scalars and arrays allowed).
    digits : int, optional
        Significant digits, default :data:`SIGNIFICANT_DIGITS`.
    **kwargs
        Passed to :func:`json.dumps` (``indent``, ``sort_keys``).

    Returns
    -------
    str
        The JSON text, floats rounded, NaN and inf as ``null``.
    """
    return json.dumps(obj, cls=RoundingEncoder, digits=digits, **kwargs)
