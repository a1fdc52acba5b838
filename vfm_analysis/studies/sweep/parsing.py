"""The sweep spec's TOML form and its validation into a :class:`~vfm_analysis.studies.sweep.spec.Spec`.

The spec is a TOML file::

    [sweep]
    case = "proposed"              # open | pid | proposed
    config = "base.toml"           # optional parameter file, relative to the spec
    metrics = ["funnel_held", "settling_time", "peak_inputs", "final_errors"]
    runs = 200                     # Monte Carlo only
    seed = 2018                    # Monte Carlo only
    save_runs = false              # also write one result directory per run

    [fixed.numerics]               # fixed changes to the base parameters
    t_end = 4.0

    [distributions]                # or [grid]; names are table.key as in the parameter file
    "plant.M" = { distribution = "uniform", relative = 0.2 }     # base (1 -/+ 0.2)
    "plant.EI" = { distribution = "uniform", low = 0.16, high = 0.24 }
    "plant.rho" = { distribution = "normal", mean = 0.08, std = 0.004 }

    [grid]
    "proposed.kp1" = [20, 40, 60]
    "proposed.kd1" = { start = 5, stop = 20, num = 4 }          # linspace; scale = "log" for geomspace

:func:`parse_spec` validates the parsed tables (one-line errors naming the
table, the key and what is allowed) into a
:class:`~vfm_analysis.studies.sweep.spec.Spec`; :func:`load_spec` reads the
file first.

Examples
--------
>>> spec = parse_spec({"sweep": {"case": "pid", "metrics": ["final_errors"]},
...                    "grid": {"plant.M": [0.02, 0.03], "pid.k1": [10.0, 20.0]}})
>>> spec.runs, spec.assignments()[1]
(4, {'plant.M': 0.02, 'pid.k1': 20.0})
"""

from __future__ import annotations

import math
from dataclasses import fields
from pathlib import Path

import numpy as np

from vfm_analysis.controllers import laws
from vfm_analysis.model.params import _GROUP_CLASSES, Params, _unknown, from_dict, paper
from vfm_analysis.model.params import load as load_params
from vfm_analysis.studies.sweep.metrics import DEFAULT_METRICS, METRICS
from vfm_analysis.studies.sweep.spec import MAX_RUNS, SIGNIFICANT_DIGITS, Distribution, Spec, parameter_default, rounded

__all__ = ["parse_spec", "load_spec"]

_SPEC_TABLES = ("sweep", "fixed", "grid", "distributions")
_SWEEP_KEYS = ("case", "config", "metrics", "runs", "seed", "save_runs")
_DISTRIBUTIONS = {"uniform": ("low", "high"), "normal": ("mean", "std")}


def _check_parameter(where: str, name) -> tuple[str, str]:
    if not isinstance(name, str) or name.count(".") != 1:
        raise ValueError(f"{where}: parameter {name!r} must be named table.key, e.g. 'plant.M'")
    table, key = name.split(".")
    if table not in _GROUP_CLASSES:
        raise ValueError(f"{where}: {_unknown('table', table, _GROUP_CLASSES)}")
    names = [f.name for f in fields(_GROUP_CLASSES[table])]
    if key not in names:
        raise ValueError(f"{where}: {_unknown(f'key in [{table}]', key, names)}")
    return table, key


def _flatten(where: str, table: dict) -> dict:
    """Accept both ``"plant.M" = ...`` and ``plant.M = ...`` (a nested TOML table)."""
    if not isinstance(table, dict):
        raise ValueError(f"[{where}] must be a table, got {table!r}")
    flat = {}
    for name, value in table.items():
        if "." not in name and name in _GROUP_CLASSES and isinstance(value, dict) and not _is_leaf(value):
            for key, inner in value.items():
                flat[f"{name}.{key}"] = inner
        else:
            flat[name] = value
    for name in flat:
        _check_parameter(where, name)
    return flat


def _is_leaf(value: dict) -> bool:
    return bool(set(value) & {"start", "stop", "num", "distribution"})


def _number(where: str, value, *, integer: bool = False):
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ValueError(f"{where} must be a finite number, got {value!r}")
    if integer:
        if not float(value).is_integer():
            raise ValueError(f"{where} must be an integer, got {value!r}")
        return int(value)
    return float(value)


def _refuse_unknown_keys(where: str, table: dict, allowed: tuple) -> None:
    for k in table:
        if k not in allowed:
            raise ValueError(f"{where}: {_unknown('key', k, allowed)}")


def _grid_values(name: str, spec) -> tuple:
    table, key = name.split(".")
    default = parameter_default(table, key)
    where = f"grid.{name}"
    if isinstance(spec, dict):
        return _range_values(where, spec, default)
    if not isinstance(spec, list) or not spec:
        raise ValueError(f"{where} must be a non-empty list of values or a table {{start, stop, num}}, got {spec!r}")
    if isinstance(default, str):
        for v in spec:
            if not isinstance(v, str):
                raise ValueError(f"{where} must list strings (the allowed values of {name}), got {v!r}")
        values = tuple(spec)
    else:
        integer = isinstance(default, int)
        values = tuple(_number(f"{where}[{i}]", v, integer=integer) for i, v in enumerate(spec))
    if len(set(values)) != len(values):
        raise ValueError(f"{where} lists a value more than once: {list(values)}")
    return values


def _range_values(where: str, spec: dict, default) -> tuple:
    """The points of a range ``{start, stop, num, scale}``, to :data:`SIGNIFICANT_DIGITS` digits, all distinct."""
    _refuse_unknown_keys(where, spec, ("start", "stop", "num", "scale"))
    for k in ("start", "stop", "num"):
        if k not in spec:
            raise ValueError(f"{where} needs start, stop and num, got {sorted(spec)}")
    if not isinstance(default, float) and default is not None:
        raise ValueError(f"{where}: a range needs a real-valued parameter; give a list of values")
    num = _number(f"{where}.num", spec["num"], integer=True)
    if num < 1 or num > MAX_RUNS:  # checked before anything is allocated
        raise ValueError(f"{where}.num must be between 1 and {MAX_RUNS}, got {num}")
    start, stop = _number(f"{where}.start", spec["start"]), _number(f"{where}.stop", spec["stop"])
    values = tuple(rounded(float(v)) for v in _spaced(where, start, stop, num, spec.get("scale", "linear")))
    if len(set(values)) != len(values):
        raise ValueError(f"{where}: {num} points from {start!r} to {stop!r} are not distinct at "
                         f"{SIGNIFICANT_DIGITS} significant digits")
    return values


def _spaced(where: str, start: float, stop: float, num: int, scale) -> np.ndarray:
    if scale == "linear":
        return np.linspace(start, stop, num)
    if scale == "log":
        if start <= 0 or stop <= 0:
            raise ValueError(f"{where}: scale = 'log' needs positive start and stop, got {start!r}, {stop!r}")
        return np.geomspace(start, stop, num)
    raise ValueError(f"{where}.scale = {scale!r} is not allowed; allowed: linear, log")


def _distribution(name: str, spec, base: Params) -> Distribution:
    table, key = name.split(".")
    where = f"distributions.{name}"
    base_value = getattr(getattr(base, table), key)
    if not isinstance(parameter_default(table, key), float):
        raise ValueError(f"{where}: only real-valued parameters can be sampled; use a [grid] for {name}")
    if not isinstance(spec, dict):
        raise ValueError(f"{where} must be a table such as {{distribution = \"uniform\", low = 1, high = 2}}, "
                         f"got {spec!r}")
    kind = spec.get("distribution")
    if kind not in _DISTRIBUTIONS:
        raise ValueError(f"{where}.distribution = {kind!r} is not allowed; allowed: {', '.join(_DISTRIBUTIONS)}")
    a_key, b_key = _DISTRIBUTIONS[kind]
    _refuse_unknown_keys(where, spec, ("distribution", a_key, b_key, "relative"))
    if "relative" in spec:
        a, b = _relative_bounds(where, spec, kind, base_value, name)
    else:
        if a_key not in spec or b_key not in spec:
            raise ValueError(f"{where}: a {kind} distribution needs {a_key} and {b_key} (or relative)")
        a, b = _number(f"{where}.{a_key}", spec[a_key]), _number(f"{where}.{b_key}", spec[b_key])
    if kind == "uniform" and not a < b:
        raise ValueError(f"{where}: low = {a!r} must be below high = {b!r}")
    if not math.isfinite(b - a) or not math.isfinite(a + b):
        raise ValueError(f"{where}: the range from {a!r} to {b!r} is too wide to sample in floating point")
    if kind == "normal" and not b > 0:
        raise ValueError(f"{where}: std must be positive, got {b!r}")
    return Distribution(name, kind, float(a), float(b))


def _relative_bounds(where: str, spec: dict, kind: str, base_value, name: str) -> tuple[float, float]:
    """``(low, high)`` or ``(mean, std)`` of ``relative = r``: base (1 -/+ r), or mean base and std r |base|."""
    a_key, b_key = _DISTRIBUTIONS[kind]
    if a_key in spec or b_key in spec:
        raise ValueError(f"{where}: give either relative or {a_key} and {b_key}, not both")
    rel = _number(f"{where}.relative", spec["relative"])
    if rel <= 0:
        raise ValueError(f"{where}.relative must be positive, got {rel!r}")
    if base_value is None:
        raise ValueError(f"{where}: relative needs a base value, and {name} has none")
    if kind == "uniform":
        a, b = sorted((base_value * (1 - rel), base_value * (1 + rel)))
        return a, b
    return base_value, rel * abs(base_value)


def parse_spec(data: dict, *, root: str | Path | None = None) -> Spec:
    """Build a :class:`Spec` from the parsed TOML tables.

    Parameters
    ----------
    data : dict
        Tables ``sweep``, ``fixed`` (optional), and one of ``grid`` or
        ``distributions``.
    root : path, optional
        Directory against which ``sweep.config`` is resolved (the spec's).

    Returns
    -------
    Spec
        The validated spec.

    Raises
    ------
    ValueError
        A one-line message naming the table, key and allowed values.
    """
    head = _head(data)
    case = head["case"]
    fixed = data.get("fixed", {})
    base = _base(head, fixed, root)
    if case == "proposed":
        from vfm_analysis.model.params import check_initial_errors

        check_initial_errors(base)  # the proposed law starts inside its funnels (Assumption 2)
    metrics = _metrics(head)
    save_runs = head.get("save_runs", False)
    if not isinstance(save_runs, bool):
        raise ValueError(f"sweep.save_runs must be true or false, got {save_runs!r}")

    has_grid, has_dist = "grid" in data, "distributions" in data
    if has_grid == has_dist:
        raise ValueError("the spec needs exactly one of a [grid] table (values) or a [distributions] table "
                         "(Monte Carlo)")
    fixed_names = {f"{t}.{k}" for t, v in fixed.items() for k in v}
    if has_grid:
        flat = _flatten("grid", data["grid"])
        grid = _grid(head, flat)
        runs, seed, dists, kind = math.prod(len(v) for v in grid), None, (), "grid"
    else:
        flat = _flatten("distributions", data["distributions"])
        runs, seed = _monte_carlo_head(head, flat)
        grid, dists, kind = (), tuple(_distribution(name, d, base) for name, d in flat.items()), "monte_carlo"
    both = fixed_names & set(flat)
    if both:
        raise ValueError(f"{sorted(both)[0]} is both fixed and swept; remove it from [fixed]")
    if runs > MAX_RUNS:
        raise ValueError(f"the sweep has {runs} runs; at most {MAX_RUNS} are allowed")
    return Spec(case=case, base=base, kind=kind, parameters=tuple(flat), grid=grid, distributions=dists,
                runs=runs, seed=seed, metrics=metrics, save_runs=save_runs)


def _head(data) -> dict:
    """The ``[sweep]`` table, its keys and its case checked (and the document's tables)."""
    if not isinstance(data, dict):
        raise ValueError("the spec must be a TOML document with a [sweep] table")
    for name in data:
        if name not in _SPEC_TABLES:
            raise ValueError(_unknown("table", name, _SPEC_TABLES))
    head = data.get("sweep")
    if not isinstance(head, dict):
        raise ValueError("the spec needs a [sweep] table with at least case = \"pid\" or \"proposed\"")
    for key in head:
        if key not in _SWEEP_KEYS:
            raise ValueError(_unknown("key in [sweep]", key, _SWEEP_KEYS))
    if "case" not in head:
        raise ValueError(f"sweep.case is missing; allowed: {', '.join(laws.CASES)}")
    if head["case"] not in laws.CASES:
        raise ValueError(f"sweep.case = {head['case']!r} is not allowed; allowed: {', '.join(laws.CASES)}")
    return head


def _base(head: dict, fixed, root) -> Params:
    """The base parameters: ``sweep.config`` (or the paper's) with ``[fixed]`` applied."""
    base = paper()
    if "config" in head:
        config = head["config"]
        if not isinstance(config, str) or not config:
            raise ValueError(f"sweep.config must be a path to a parameter TOML file, got {config!r}")
        path = Path(config)
        if not path.is_absolute() and root is not None:
            path = Path(root) / path
        base = load_params(path)
    if not isinstance(fixed, dict):
        raise ValueError(f"[fixed] must hold parameter tables such as [fixed.numerics], got {fixed!r}")
    try:
        return from_dict(fixed, base)
    except ValueError as exc:
        raise ValueError(f"fixed: {exc}") from None


def _metrics(head: dict) -> tuple:
    metrics = head.get("metrics", list(DEFAULT_METRICS))
    if not isinstance(metrics, list) or not metrics or not all(isinstance(m, str) for m in metrics):
        raise ValueError(f"sweep.metrics must be a non-empty list of names; allowed: {', '.join(METRICS)}")
    if len(set(metrics)) != len(metrics):
        raise ValueError(f"sweep.metrics lists a metric more than once: {metrics}")
    for m in metrics:
        if m not in METRICS:
            raise ValueError(f"sweep.metrics: {_unknown('metric', m, METRICS)}")
    return tuple(metrics)


def _grid(head: dict, flat: dict) -> tuple:
    """The values of every grid axis (the grid's size checked from the spec alone first)."""
    if not flat:
        raise ValueError("[grid] is empty; name at least one parameter, e.g. \"proposed.kp1\" = [20, 40]")
    for key in ("runs", "seed"):
        if key in head:
            raise ValueError(f"sweep.{key} applies to Monte Carlo sweeps only; a grid runs every point once")
    declared = 1  # the grid's size from the spec alone, before any axis is built
    for name, values in flat.items():
        size = values.get("num") if isinstance(values, dict) else len(values) if isinstance(values, list) else 1
        if isinstance(size, (int, float)) and not isinstance(size, bool) and math.isfinite(size) and size >= 1:
            declared *= int(size)
        if declared > MAX_RUNS:
            raise ValueError(f"the grid has more than {MAX_RUNS} points (at {name}); at most "
                             f"{MAX_RUNS} runs are allowed")
    return tuple(_grid_values(name, values) for name, values in flat.items())


def _monte_carlo_head(head: dict, flat: dict) -> tuple[int, int]:
    """``(runs, seed)`` of a Monte Carlo sweep, checked."""
    if not flat:
        raise ValueError("[distributions] is empty; name at least one parameter, e.g. \"plant.M\"")
    for key in ("runs", "seed"):
        if key not in head:
            raise ValueError(f"sweep.{key} is missing; a Monte Carlo sweep needs runs and seed (integers)")
    runs = head["runs"]
    if isinstance(runs, bool) or not isinstance(runs, int) or not 1 <= runs <= MAX_RUNS:
        raise ValueError(f"sweep.runs must be an integer from 1 to {MAX_RUNS}, got {runs!r}")
    seed = head["seed"]
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ValueError(f"sweep.seed must be a non-negative integer, got {seed!r}")
    return runs, seed


def load_spec(path: str | Path) -> Spec:
    """Read and validate a sweep spec TOML file; errors name the file and the key.

    Parameters
    ----------
    path : path
        The spec's TOML file; ``sweep.config`` is resolved against its folder.

    Returns
    -------
    Spec
        The validated spec.

    Raises
    ------
    ValueError
        One line naming the file, the table and the key.
    """
    from vfm_analysis.model.params import parse_toml, read_toml_text

    path = Path(path)
    text = read_toml_text(path, "spec")
    try:
        data = parse_toml(text)
    except ValueError as exc:
        raise ValueError(f"{path}: {exc}") from None
    try:
        return parse_spec(data, root=path.parent)
    except ValueError as exc:
        raise ValueError(f"{path}: {exc}") from None
