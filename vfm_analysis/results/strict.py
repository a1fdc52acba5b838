"""Strict JSON: every file and line of JSON the package writes parses with any JSON reader.

Python's :func:`json.dumps` writes ``NaN`` and ``Infinity`` by default, which
are not JSON (RFC 8259) and which most readers (``jq``, JavaScript, Go,
Rust's serde) refuse. :func:`clean` replaces every non-finite float by
``None`` (``null``) and lists where it did so.

:func:`json_text` is the one writer of the package's JSON files, and
:func:`dumps` (the same encoding, without the final newline) of its JSON
lines on standard output: floats rounded to
:data:`~vfm_analysis.results.formatting.SIGNIFICANT_DIGITS` significant
digits in a file (the README's rule for committed files; ``digits=None``
keeps every digit where a file must read back exactly: a result's
``summary.json``, a sweep's ``sweep.json`` compared with its spec), every
digit in a line unless ``digits`` is given, non-finite floats as ``null``,
numpy scalars and arrays as numbers and lists, ``allow_nan=False`` (a
non-finite value that slipped through fails loudly instead of producing a
file no one can read), keys in the order given unless ``sort_keys``, and a
file's text ending in a newline.

Examples
--------
>>> clean({"a": 1.0, "b": [float("nan"), 2.0], "c": {"d": float("inf")}})
({'a': 1.0, 'b': [None, 2.0], 'c': {'d': None}}, ['b[0]', 'c.d'])
>>> dumps({"x": float("-inf"), "y": 0.1 + 0.2}), dumps({"y": 0.1 + 0.2}, digits=12)
('{"x": null, "y": 0.30000000000000004}', '{"y": 0.3}')
>>> print(json_text({"b": 2.4290000000000003, "a": [1, None]}, indent=1, sort_keys=True), end="")
{
 "a": [
  1,
  null
 ],
 "b": 2.429
}
"""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np

from vfm_analysis.results.formatting import SIGNIFICANT_DIGITS, round_significant

__all__ = ["clean", "dumps", "json_text"]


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


def dumps(obj: Any, *, indent: int | None = None, sort_keys: bool = False, digits: int | None = None) -> str:
    """Strict JSON text of ``obj``: non-finite floats as ``null``, ``allow_nan=False``, floats rounded on request.

    The encoding of every JSON the package writes; a file's text is
    :func:`json_text` (this with a final newline), a line on standard
    output (``vfm ... --json``) this with ``indent=None``.

    Parameters
    ----------
    obj : object
        Data of dicts, lists, tuples, arrays and scalars (numpy scalars and
        arrays allowed).
    indent : int or None, optional
        Indentation of nested values (default None: one line).
    sort_keys : bool, optional
        Write the keys of every object sorted (default False: in the order given).
    digits : int or None, optional
        Significant digits of the floats (1 to 17); None (the default) keeps
        every digit (the shortest text that reads back the same float).

    Returns
    -------
    str
        The JSON text, without a final newline.

    Raises
    ------
    ValueError
        If ``digits`` is not an integer from 1 to 17 or None.
    TypeError
        If ``obj`` holds something JSON cannot represent (a set, an object).
    """
    rounded = obj if digits is None else round_significant(obj, digits)
    cleaned, _ = clean(rounded)
    return json.dumps(cleaned, indent=indent, sort_keys=sort_keys, allow_nan=False)


def json_text(obj: Any, *, indent: int | None = 2, sort_keys: bool = False,
              digits: int | None = SIGNIFICANT_DIGITS) -> str:
    """The text of a JSON file the package writes: :func:`dumps` with ``indent`` and a final newline.

    Parameters
    ----------
    obj : object
        Data of dicts, lists, tuples, arrays and scalars.
    indent : int or None, optional
        Indentation of nested values (default 2).
    sort_keys : bool, optional
        Write the keys sorted (default False).
    digits : int or None, optional
        Significant digits of the floats (default 12); None keeps every
        digit, for a file that must read back exactly (a result's
        ``summary.json``, whose ``dt`` and ``t_last`` are checked against the
        arrays).

    Returns
    -------
    str
        The file's text, ending in a newline.
    """
    return dumps(obj, indent=indent, sort_keys=sort_keys, digits=digits) + "\n"
