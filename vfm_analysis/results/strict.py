"""Strict JSON: every file and line of JSON the package writes parses with any JSON reader.

Python's :func:`json.dumps` writes ``NaN`` and ``Infinity`` by default, which
are not JSON (RFC 8259) and which most readers (``jq``, JavaScript, Go,
Rust's serde) refuse. :func:`clean` replaces every non-finite float by
``None`` (``null``) and lists where it did so, and :func:`dumps` always
writes with ``allow_nan=False``, so that a non-finite value that slipped
through fails loudly instead of producing a file no one can read.

Examples
--------
>>> clean({"a": 1.0, "b": [float("nan"), 2.0], "c": {"d": float("inf")}})
({'a': 1.0, 'b': [None, 2.0], 'c': {'d': None}}, ['b[0]', 'c.d'])
>>> dumps({"x": float("-inf")})
'{"x": null}'
"""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np

__all__ = ["clean", "dumps"]


def clean(obj: Any, where: str = "") -> tuple[Any, list[str]]:
    """A copy of ``obj`` with non-finite floats replaced by None, and the paths replaced.

    Numpy scalars become Python numbers, tuples and arrays become lists.

    Parameters
    ----------
    obj : object
        Data of dicts, lists, tuples, arrays and scalars.
    where : str, optional
        Path of ``obj`` itself, prefixed to the paths listed (default none).

    Returns
    -------
    cleaned : object
        The copy, in plain Python types.
    nulls : list of str
        Paths (``a.b[0]``) of the values replaced, in the order met.
    """
    nulls: list[str] = []

    def walk(value, path):
        """``value`` with non-finite floats replaced by None (recorded by ``path``), in plain Python types."""
        if isinstance(value, dict):
            return {k: walk(v, f"{path}.{k}" if path else str(k)) for k, v in value.items()}
        if isinstance(value, (list, tuple, np.ndarray)):
            return [walk(v, f"{path}[{i}]") for i, v in enumerate(value)]
        if isinstance(value, (bool, np.bool_)):
            return bool(value)
        if isinstance(value, (int, np.integer)):
            return int(value)
        if isinstance(value, (float, np.floating)):
            value = float(value)
            if not math.isfinite(value):
                nulls.append(path)
                return None
            return value
        return value

    return walk(obj, where), nulls


def dumps(obj: Any, **kwargs) -> str:
    """:func:`json.dumps` of :func:`clean` (``obj``) with ``allow_nan=False``.

    Parameters
    ----------
    obj : object
        Data of dicts, lists, tuples, arrays and scalars.
    **kwargs
        Passed to :func:`json.dumps` (``indent``, ``sort_keys``).

    Returns
    -------
    str
        Strict JSON text, non-finite floats as ``null``.
    """
    cleaned, _ = clean(obj)
    return json.dumps(cleaned, allow_nan=False, **kwargs)
