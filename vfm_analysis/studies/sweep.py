"""Parameter sweeps and Monte Carlo studies of the nonlinear model.

A sweep is many runs of :func:`vfm_analysis.simulation.simulate` for one case, each with
some parameters changed from a base set: either every point of a grid of
values, or ``runs`` samples drawn from distributions with a fixed seed. Each
run becomes one row of a CSV table with the run index, the status and
message of the run, the parameter values used and the metrics asked for.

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

Grid runs follow ``itertools.product`` over the parameters in the order of
the spec (the last one varies fastest). Monte Carlo samples come from
``numpy.random.default_rng(seed)``, drawing all runs of the first parameter,
then all of the second, and so on, so the same spec and seed give the same
table, whichever case is run (Case 2 and Case 3 see the same plants).

Output directory: ``sweep.json`` (the canonical spec, checked on
``resume``), ``runs.csv`` (rows appended and flushed as runs finish, sorted
by run index when the sweep completes) and, when asked, ``runs/NNNNNN/``
result directories (:mod:`vfm_analysis.results.files`). The table holds no wall-clock
times, so it is byte-for-byte reproducible.

Statuses in the table: those of :class:`~vfm_analysis.SimulationResult`
(``completed``, ``funnel_breach``, ``diverged``), ``invalid`` (the sampled
parameters were refused with a ValueError) and ``error`` (any other
exception, with its type and message). A run is *failed* unless completed.

Execution uses ``dask.distributed`` (a ``LocalCluster`` on this machine's
cores, or an existing scheduler); without it the runs go serially in this
process.

Examples
--------
>>> import tempfile
>>> from vfm_analysis import sweep
>>> spec = sweep.parse_spec({
...     "sweep": {"case": "proposed", "metrics": ["funnel_held", "settling_time"]},
...     "fixed": {"numerics": {"t_end": 0.05}},
...     "grid": {"proposed.kp1": [30.0, 40.0]},
... })
>>> spec.kind, spec.runs, spec.columns()[4:]
('grid', 2, ('proposed.kp1', 'funnel_held', 'funnel_held_e1', 'funnel_held_e2', 'funnel_held_e3', 'settling_e1', 'settling_e2', 'settling_e3'))
>>> out = sweep.run(spec, tempfile.mkdtemp() + "/s", serial=True, progress=False, log=None)
>>> table = sweep.read_table(out.table)
>>> table["proposed.kp1"].tolist(), table["status"].tolist(), bool(table["funnel_held"].all())
([30.0, 40.0], ['completed', 'completed'], True)
"""

from __future__ import annotations

import csv
import io as _stdio
import itertools
import json
import math
import os
import sys
import time
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path
from typing import Callable, Mapping

import numpy as np

from vfm_analysis.controllers import laws
from vfm_analysis.model.params import _GROUP_CLASSES, _unknown, Params, from_dict, paper
from vfm_analysis.model.params import load as load_params

__all__ = [
    "Spec",
    "Distribution",
    "Metric",
    "METRICS",
    "DEFAULT_METRICS",
    "FAILED_STATUSES",
    "parse_spec",
    "load_spec",
    "settling_times",
    "run_one",
    "run",
    "SweepOutcome",
    "Table",
    "read_table",
    "Sweep",
    "load",
    "column_label",
    "TABLE_FILE",
    "META_FILE",
]

TABLE_FILE = "runs.csv"
META_FILE = "sweep.json"
RUNS_DIR = "runs"
#: Statuses of failed runs (every status but ``completed``).
FAILED_STATUSES = ("funnel_breach", "diverged", "invalid", "error")
_SIMULATED = ("completed", "funnel_breach", "diverged")
_MAX_RUNS = 1_000_000
_SPEC_TABLES = ("sweep", "fixed", "grid", "distributions")
_SWEEP_KEYS = ("case", "config", "metrics", "runs", "seed", "save_runs")
_DISTRIBUTIONS = {"uniform": ("low", "high"), "normal": ("mean", "std")}
_ERRORS = ("e1", "e2", "e3")


# ------------------------------------------------------------------ metrics


@dataclass(frozen=True)
class Metric:
    """A quantity recorded for every run.

    Attributes
    ----------
    name : str
        Name used in the spec's ``metrics`` list.
    columns : tuple of str
        Columns it adds to the table.
    description : str
        What the columns hold, with units.
    compute : callable
        ``compute(result) -> {column: value}`` for a :class:`SimulationResult`.
    cases : tuple of str
        Cases for which it is defined.
    """

    name: str
    columns: tuple
    description: str
    compute: Callable = field(repr=False)
    cases: tuple = tuple(laws.CASES)


def settling_times(result) -> tuple:
    """Settling time [s] of each error e1, e2, e3 of a run.

    The settling time of e_i is the first sample time after which |e_i| stays
    at or below lambda_i_inf, the final width of its performance funnel (16),
    up to the end of the run. It is NaN when the run did not complete or
    when |e_i| is above lambda_i_inf at the last sample (it has not settled
    within t_end). It is resolved to the output sampling interval. The
    definition is :func:`vfm_analysis.simulation.settling.settling_time`.

    Examples
    --------
    >>> from vfm_analysis import simulate, paper
    >>> ts = settling_times(simulate("proposed", paper()))
    >>> bool(0.5 < ts[0] < 2.0), bool(ts[1] < 4.0)
    (True, True)
    """
    from vfm_analysis.simulation.settling import settling_times as _one_definition

    return _one_definition(result)


def _funnel_held(result):
    held = [bool(h) for h in result.funnel_held]
    return {"funnel_held": all(held), **{f"funnel_held_{e}": h for e, h in zip(_ERRORS, held)}}


def _settling(result):
    return {f"settling_{e}": ts for e, ts in zip(_ERRORS, settling_times(result))}


def _peak_inputs(result):
    return {f"peak_{name}": float(np.max(np.abs(a))) if a.size else math.nan
            for name, a in (("tau", result.tau), ("u_m", result.u_m), ("u_L", result.u_L), ("v", result.v))}


def _final_errors(result):
    return {f"final_{e}": float(result.e[i, -1]) for i, e in enumerate(_ERRORS)}


def _peak_errors(result):
    return {f"peak_{e}": float(np.max(np.abs(result.e[i]))) for i, e in enumerate(_ERRORS)}


def _linear_module():
    """The linearisation module, or a ValueError saying it is not available."""
    try:
        from vfm_analysis.linear import models as linear
    except ImportError as exc:
        raise ValueError(f"metric spectral_abscissa is not available: vfm_analysis.linear.models cannot be imported ({exc})") from None
    if not hasattr(linear, "state_space"):
        raise ValueError("metric spectral_abscissa is not available: vfm_analysis.linear.models has no state_space()")
    return linear


def _spectral_abscissa(result):
    # The FD Jacobian on the run's own grid, so that it is the linearisation of the simulated model.
    linear = _linear_module()
    model = linear.state_space(result.case, "fd", result.params, intervals=result.intervals)
    return {"spectral_abscissa": float(np.max(np.real(np.linalg.eigvals(model.A))))}


METRICS: dict[str, Metric] = {m.name: m for m in (
    Metric("funnel_held", ("funnel_held", "funnel_held_e1", "funnel_held_e2", "funnel_held_e3"),
           "whether |e_i| < lambda_i(t) at every step (all three, and each)", _funnel_held),
    Metric("settling_time", ("settling_e1", "settling_e2", "settling_e3"),
           "settling time [s]: first time after which |e_i| <= lambda_i_inf to the end (NaN: not settled)",
           _settling),
    Metric("peak_inputs", ("peak_tau", "peak_u_m", "peak_u_L", "peak_v"),
           "largest |tau| [N m], |u_m| [N], |u_L| [N], |v(x,t)| [V] over the run", _peak_inputs),
    Metric("final_errors", ("final_e1", "final_e2", "final_e3"),
           "errors at the last sample: e1 [rad], e2 [m], e3 [m]", _final_errors),
    Metric("peak_errors", ("peak_e1", "peak_e2", "peak_e3"),
           "largest |e1| [rad], |e2| [m], |e3| [m] over the run", _peak_errors),
    Metric("spectral_abscissa", ("spectral_abscissa",),
           "largest real part [1/s] of the eigenvalues of the closed loop linearised about the set point",
           _spectral_abscissa, cases=("pid", "proposed")),
)}

DEFAULT_METRICS = ("funnel_held", "settling_time", "peak_inputs", "final_errors")

_COLUMN_LABELS = {
    "funnel_held": "funnels held (all three)",
    **{f"funnel_held_{e}": f"funnel of {e} held" for e in _ERRORS},
    **{f"settling_{e}": f"settling time of {e} (s)" for e in _ERRORS},
    "peak_tau": "peak |tau| (N m)", "peak_u_m": "peak |u_m| (N)", "peak_u_L": "peak |u_L| (N)",
    "peak_v": "peak |v| (V)",
    "final_e1": "final e1 (rad)", "final_e2": "final e2 (m)", "final_e3": "final e3 (m)",
    "peak_e1": "peak |e1| (rad)", "peak_e2": "peak |e2| (m)", "peak_e3": "peak |e3| (m)",
    "spectral_abscissa": "spectral abscissa (1/s)",
}
_PARAMETER_UNITS = {
    "plant.L": "m", "plant.rho": "kg/m", "plant.M": "kg", "plant.EI": "N m^2", "plant.I_h": "kg m^2",
    "plant.m": "kg", "plant.b": "m", "plant.g": "m/s^2", "setpoint.theta_d": "rad", "setpoint.r_d": "m",
    "numerics.dt": "s", "numerics.t_end": "s", "numerics.sample_rate": "Hz",
}


def column_label(name: str) -> str:
    """Axis label of a table column, with units where known.

    Examples
    --------
    >>> column_label("settling_e1"), column_label("plant.M"), column_label("proposed.kp1")
    ('settling time of e1 (s)', 'plant.M (kg)', 'proposed.kp1')
    """
    if name in _COLUMN_LABELS:
        return _COLUMN_LABELS[name]
    if name in _PARAMETER_UNITS:
        return f"{name} ({_PARAMETER_UNITS[name]})"
    return name


# --------------------------------------------------------------------- spec


@dataclass(frozen=True)
class Distribution:
    """A sampling distribution of one parameter (absolute values, SI units).

    ``kind`` is ``uniform`` (``a`` = low, ``b`` = high) or ``normal``
    (``a`` = mean, ``b`` = standard deviation).
    """

    name: str
    kind: str
    a: float
    b: float

    def sample(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """``n`` draws from ``rng``."""
        if self.kind == "uniform":
            return rng.uniform(self.a, self.b, n)
        return rng.normal(self.a, self.b, n)


@dataclass(frozen=True)
class Spec:
    """A parsed, validated sweep spec (see the module docstring for the TOML form).

    Attributes
    ----------
    case : str
        ``open``, ``pid`` or ``proposed``.
    base : Params
        Base parameters (the config file, or the paper's, with ``[fixed]`` applied).
    kind : str
        ``grid`` or ``monte_carlo``.
    parameters : tuple of str
        Swept parameters, ``table.key``, in the spec's order.
    grid : tuple of tuples
        Values of each parameter (grid sweeps; empty for Monte Carlo).
    distributions : tuple of Distribution
        One per parameter (Monte Carlo; empty for grids).
    runs : int
        Number of runs.
    seed : int or None
        Seed of ``numpy.random.default_rng`` (Monte Carlo).
    metrics : tuple of str
        Names in :data:`METRICS`.
    save_runs : bool
        Write a result directory per run.
    """

    case: str
    base: Params
    kind: str
    parameters: tuple
    grid: tuple = ()
    distributions: tuple = ()
    runs: int = 0
    seed: int | None = None
    metrics: tuple = DEFAULT_METRICS
    save_runs: bool = False

    def __post_init__(self) -> None:
        if self.case not in laws.CASES:
            raise ValueError(f"sweep.case = {self.case!r} is not allowed; allowed: {', '.join(laws.CASES)}")
        for name in self.metrics:
            if name not in METRICS:
                raise ValueError(_unknown("metric", name, METRICS))
            if self.case not in METRICS[name].cases:
                raise ValueError(f"metric {name} is defined for cases {', '.join(METRICS[name].cases)}, "
                                 f"not for case {self.case!r}")
            if name == "spectral_abscissa":
                _linear_module()

    def with_case(self, case: str) -> "Spec":
        """The same sweep for another case (same samples: they do not depend on the case)."""
        return replace(self, case=case)

    def columns(self) -> tuple:
        """Column names of the table, in order."""
        cols = ["run", "case", "status", "message", *self.parameters]
        for name in self.metrics:
            cols += METRICS[name].columns
        return tuple(cols)

    def assignments(self) -> list[dict]:
        """Parameter values of every run, ``[{name: value}, ...]`` indexed by run."""
        if self.kind == "grid":
            return [dict(zip(self.parameters, point)) for point in itertools.product(*self.grid)]
        rng = np.random.default_rng(self.seed)
        draws = [d.sample(rng, self.runs) for d in self.distributions]
        return [{d.name: float(draws[j][i]) for j, d in enumerate(self.distributions)} for i in range(self.runs)]

    def canonical(self) -> dict:
        """JSON-ready description of everything that determines the table."""
        return {
            "case": self.case,
            "kind": self.kind,
            "parameters": list(self.parameters),
            "grid": [list(v) for v in self.grid],
            "distributions": [asdict(d) for d in self.distributions],
            "runs": self.runs,
            "seed": self.seed,
            "metrics": list(self.metrics),
            "columns": list(self.columns()),
            "base": asdict(self.base),
        }


def _field_default(table: str, key: str):
    return getattr(_GROUP_CLASSES[table](), key)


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


def _grid_values(name: str, spec) -> tuple:
    table, key = name.split(".")
    default = _field_default(table, key)
    where = f"grid.{name}"
    if isinstance(spec, dict):
        allowed = ("start", "stop", "num", "scale")
        for k in spec:
            if k not in allowed:
                raise ValueError(f"{where}: {_unknown('key', k, allowed)}")
        for k in ("start", "stop", "num"):
            if k not in spec:
                raise ValueError(f"{where} needs start, stop and num, got {sorted(spec)}")
        if not isinstance(default, float) and default is not None:
            raise ValueError(f"{where}: a range needs a real-valued parameter; give a list of values")
        num = _number(f"{where}.num", spec["num"], integer=True)
        if num < 1:
            raise ValueError(f"{where}.num must be at least 1, got {num}")
        start, stop = _number(f"{where}.start", spec["start"]), _number(f"{where}.stop", spec["stop"])
        scale = spec.get("scale", "linear")
        if scale == "linear":
            values = np.linspace(start, stop, num)
        elif scale == "log":
            if start <= 0 or stop <= 0:
                raise ValueError(f"{where}: scale = 'log' needs positive start and stop, got {start!r}, {stop!r}")
            values = np.geomspace(start, stop, num)
        else:
            raise ValueError(f"{where}.scale = {scale!r} is not allowed; allowed: linear, log")
        return tuple(float(v) for v in values)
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


def _distribution(name: str, spec, base: Params) -> Distribution:
    table, key = name.split(".")
    where = f"distributions.{name}"
    base_value = getattr(getattr(base, table), key)
    if not isinstance(_field_default(table, key), float):
        raise ValueError(f"{where}: only real-valued parameters can be sampled; use a [grid] for {name}")
    if not isinstance(spec, dict):
        raise ValueError(f"{where} must be a table such as {{distribution = \"uniform\", low = 1, high = 2}}, got {spec!r}")
    kind = spec.get("distribution")
    if kind not in _DISTRIBUTIONS:
        raise ValueError(f"{where}.distribution = {kind!r} is not allowed; allowed: {', '.join(_DISTRIBUTIONS)}")
    a_key, b_key = _DISTRIBUTIONS[kind]
    allowed = ("distribution", a_key, b_key, "relative")
    for k in spec:
        if k not in allowed:
            raise ValueError(f"{where}: {_unknown('key', k, allowed)}")
    if "relative" in spec:
        if a_key in spec or b_key in spec:
            raise ValueError(f"{where}: give either relative or {a_key} and {b_key}, not both")
        rel = _number(f"{where}.relative", spec["relative"])
        if rel <= 0:
            raise ValueError(f"{where}.relative must be positive, got {rel!r}")
        if base_value is None:
            raise ValueError(f"{where}: relative needs a base value, and {name} has none")
        if kind == "uniform":
            a, b = sorted((base_value * (1 - rel), base_value * (1 + rel)))
        else:
            a, b = base_value, rel * abs(base_value)
    else:
        if a_key not in spec or b_key not in spec:
            raise ValueError(f"{where}: a {kind} distribution needs {a_key} and {b_key} (or relative)")
        a, b = _number(f"{where}.{a_key}", spec[a_key]), _number(f"{where}.{b_key}", spec[b_key])
    if kind == "uniform" and not a < b:
        raise ValueError(f"{where}: low = {a!r} must be below high = {b!r}")
    if kind == "normal" and not b > 0:
        raise ValueError(f"{where}: std must be positive, got {b!r}")
    return Distribution(name, kind, float(a), float(b))


def parse_spec(data: dict, *, root: str | Path | None = None) -> Spec:
    """Build a :class:`Spec` from the parsed TOML tables.

    Parameters
    ----------
    data : dict
        Tables ``sweep``, ``fixed`` (optional), and one of ``grid`` or
        ``distributions``.
    root : path, optional
        Directory against which ``sweep.config`` is resolved (the spec's).

    Raises
    ------
    ValueError
        A one-line message naming the table, key and allowed values.
    """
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
    case = head["case"]
    if case not in laws.CASES:
        raise ValueError(f"sweep.case = {case!r} is not allowed; allowed: {', '.join(laws.CASES)}")

    base = paper()
    if "config" in head:
        config = head["config"]
        if not isinstance(config, str) or not config:
            raise ValueError(f"sweep.config must be a path to a parameter TOML file, got {config!r}")
        path = Path(config)
        if not path.is_absolute() and root is not None:
            path = Path(root) / path
        base = load_params(path)
    fixed = data.get("fixed", {})
    if not isinstance(fixed, dict):
        raise ValueError(f"[fixed] must hold parameter tables such as [fixed.numerics], got {fixed!r}")
    try:
        base = from_dict(fixed, base)
    except ValueError as exc:
        raise ValueError(f"fixed: {exc}") from None
    if case == "proposed":
        from vfm_analysis.model.params import check_initial_errors

        check_initial_errors(base)  # the proposed law starts inside its funnels (Assumption 2)

    metrics = head.get("metrics", list(DEFAULT_METRICS))
    if not isinstance(metrics, list) or not metrics or not all(isinstance(m, str) for m in metrics):
        raise ValueError(f"sweep.metrics must be a non-empty list of names; allowed: {', '.join(METRICS)}")
    if len(set(metrics)) != len(metrics):
        raise ValueError(f"sweep.metrics lists a metric more than once: {metrics}")
    for m in metrics:
        if m not in METRICS:
            raise ValueError(f"sweep.metrics: {_unknown('metric', m, METRICS)}")
    save_runs = head.get("save_runs", False)
    if not isinstance(save_runs, bool):
        raise ValueError(f"sweep.save_runs must be true or false, got {save_runs!r}")

    has_grid, has_dist = "grid" in data, "distributions" in data
    if has_grid == has_dist:
        raise ValueError("the spec needs exactly one of a [grid] table (values) or a [distributions] table (Monte Carlo)")
    fixed_names = {f"{t}.{k}" for t, v in fixed.items() for k in v}
    if has_grid:
        flat = _flatten("grid", data["grid"])
        if not flat:
            raise ValueError("[grid] is empty; name at least one parameter, e.g. \"proposed.kp1\" = [20, 40]")
        for key in ("runs", "seed"):
            if key in head:
                raise ValueError(f"sweep.{key} applies to Monte Carlo sweeps only; a grid runs every point once")
        grid = tuple(_grid_values(name, values) for name, values in flat.items())
        runs, seed, dists = math.prod(len(v) for v in grid), None, ()
        kind = "grid"
    else:
        flat = _flatten("distributions", data["distributions"])
        if not flat:
            raise ValueError("[distributions] is empty; name at least one parameter, e.g. \"plant.M\"")
        for key in ("runs", "seed"):
            if key not in head:
                raise ValueError(f"sweep.{key} is missing; a Monte Carlo sweep needs runs and seed (integers)")
        runs = head["runs"]
        if isinstance(runs, bool) or not isinstance(runs, int) or runs < 1:
            raise ValueError(f"sweep.runs must be a positive integer, got {runs!r}")
        seed = head["seed"]
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            raise ValueError(f"sweep.seed must be a non-negative integer, got {seed!r}")
        dists = tuple(_distribution(name, d, base) for name, d in flat.items())
        grid = ()
        kind = "monte_carlo"
    both = fixed_names & set(flat)
    if both:
        raise ValueError(f"{sorted(both)[0]} is both fixed and swept; remove it from [fixed]")
    if runs > _MAX_RUNS:
        raise ValueError(f"the sweep has {runs} runs; at most {_MAX_RUNS} are allowed")
    return Spec(case=case, base=base, kind=kind, parameters=tuple(flat), grid=grid, distributions=dists,
                runs=runs, seed=seed, metrics=tuple(metrics), save_runs=save_runs)


def load_spec(path: str | Path) -> Spec:
    """Read and validate a sweep spec TOML file; errors name the file and the key."""
    import tomllib

    from vfm_analysis.model.params import read_toml_text

    path = Path(path)
    text = read_toml_text(path, "spec")
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"{path}: malformed TOML: {exc}") from None
    try:
        return parse_spec(data, root=path.parent)
    except ValueError as exc:
        raise ValueError(f"{path}: {exc}") from None


# ---------------------------------------------------------------- one run


def _apply(base: Params, values: Mapping) -> Params:
    groups: dict[str, dict] = {}
    for name, value in values.items():
        table, key = name.split(".")
        groups.setdefault(table, {})[key] = value
    return base.replace(**groups)


def _one_line(text: str) -> str:
    return " ".join(str(text).split())


def run_one(spec: Spec, index: int, values: Mapping, run_dir: str | None = None) -> dict:
    """Run one point of a sweep and return its table row (a dict by column).

    Never raises for a bad sample or a failed simulation: those are rows with
    status ``invalid`` or ``error`` and the message; metric columns are NaN
    (False for funnel flags) where there is no simulation. Ctrl-C during the
    run raises KeyboardInterrupt (no row: the run is repeated on resume).
    """
    from vfm_analysis.simulation.simulate import simulate

    row = {"run": int(index), "case": spec.case, "status": "", "message": ""}
    row.update(values)
    for name in spec.metrics:
        for col in METRICS[name].columns:
            row[col] = False if col.startswith("funnel_held") else math.nan
    try:
        params = _apply(spec.base, values)
        result = simulate(spec.case, params, progress=False)
    except ValueError as exc:
        row.update(status="invalid", message=_one_line(exc))
        return row
    except Exception as exc:  # a crash in one run must not end the sweep; the row says what happened
        row.update(status="error", message=_one_line(f"{type(exc).__name__}: {exc}"))
        return row
    if result.status == "interrupted":
        raise KeyboardInterrupt
    row.update(status=result.status, message=_one_line(result.message))
    problems = []
    for name in spec.metrics:
        try:
            row.update(METRICS[name].compute(result))
        except Exception as exc:  # keep the simulation; say which metric failed
            problems.append(f"{name}: {type(exc).__name__}: {exc}")
    if problems:
        row["message"] = _one_line(row["message"] + "; metric failed: " + "; ".join(problems))
    if run_dir is not None:
        from vfm_analysis.results import files as io

        io.save_result(result, run_dir, argv=["vfm", "sweep", f"run {index}"], force=True)
    return row


# ------------------------------------------------------------------- table


def _kind(name: str) -> str:
    if name == "run":
        return "int"
    if name in ("case", "status", "message"):
        return "str"
    if name.startswith("funnel_held"):
        return "bool"
    if "." in name:
        table, key = name.split(".", 1)
        if table in _GROUP_CLASSES and key in {f.name for f in fields(_GROUP_CLASSES[table])}:
            default = _field_default(table, key)
            if isinstance(default, str):
                return "str"
            if isinstance(default, int) and not isinstance(default, bool):
                return "int"
    return "float"


def _format(value) -> str:
    if isinstance(value, (bool, np.bool_)):
        return "True" if value else "False"
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if isinstance(value, (float, np.floating)):
        # 12 significant digits: the same on every machine (runs differ at ~1e-15 between machines).
        from vfm_analysis.results.formatting import format_float

        return format_float(value)
    return str(value)


def _parse(kind: str, text: str):
    if kind == "int":
        return int(text)
    if kind == "bool":
        if text not in ("True", "False"):
            raise ValueError(f"expected True or False, got {text!r}")
        return text == "True"
    if kind == "float":
        return float(text)
    return text


def _row_line(columns, row: Mapping) -> str:
    buffer = _stdio.StringIO()
    csv.writer(buffer, lineterminator="\n").writerow([_format(row[c]) for c in columns])
    return buffer.getvalue()


@dataclass(frozen=True)
class Table:
    """A sweep table read back: one entry per column, one element per row.

    Attributes
    ----------
    columns : tuple of str
        Column names in file order.
    data : dict of str to ndarray
        Columns (int ``run``; str ``case``/``status``/``message``; bool
        ``funnel_held*``; float elsewhere, NaN where undefined).
    """

    columns: tuple
    data: dict = field(repr=False)

    def __len__(self) -> int:
        return 0 if not self.columns else int(self.data[self.columns[0]].size)

    def __getitem__(self, name: str) -> np.ndarray:
        if name not in self.data:
            raise ValueError(_unknown("column", name, self.columns))
        return self.data[name]

    @property
    def parameters(self) -> tuple:
        """Swept parameter columns (``table.key``)."""
        return tuple(c for c in self.columns if "." in c)

    @property
    def metric_columns(self) -> tuple:
        """Metric columns, in file order."""
        fixed = ("run", "case", "status", "message")
        return tuple(c for c in self.columns if c not in fixed and "." not in c)

    def status_counts(self) -> dict:
        """``{status: number of rows}``."""
        names, counts = np.unique(self["status"], return_counts=True)
        return {str(n): int(c) for n, c in zip(names, counts)}

    def funnel_share(self) -> dict:
        """Share of simulated runs (completed, funnel_breach, diverged) whose funnels held.

        Returns ``{"e1": f, "e2": f, "e3": f, "all": f}`` in [0, 1]; runs with
        status ``invalid`` or ``error`` are not counted. NaN without any
        simulated run.
        """
        simulated = np.isin(self["status"], _SIMULATED)
        out = {}
        for key, col in (("e1", "funnel_held_e1"), ("e2", "funnel_held_e2"), ("e3", "funnel_held_e3"),
                         ("all", "funnel_held")):
            held = self[col][simulated]
            out[key] = float(np.mean(held)) if held.size else math.nan
        return out


def _read_rows(path: Path, columns: tuple | None) -> tuple[tuple, list[list[str]], bool]:
    """Header, complete rows and whether a partial last line was found."""
    raw = path.read_bytes()
    partial = bool(raw) and not raw.endswith(b"\n")
    if partial:
        raw = raw[: raw.rfind(b"\n") + 1]
    lines = list(csv.reader(_stdio.StringIO(raw.decode("utf-8"))))
    if not lines:
        if columns is None:
            raise ValueError(f"{path} is empty; it holds no sweep table")
        return tuple(columns), [], partial
    header = tuple(lines[0])
    if columns is not None and header != tuple(columns):
        raise ValueError(f"{path} has columns {list(header)}, expected {list(columns)} for this spec")
    rows = []
    for number, row in enumerate(lines[1:], start=2):
        if len(row) != len(header):
            raise ValueError(f"{path}, line {number}: {len(row)} fields, expected {len(header)}")
        rows.append(row)
    return header, rows, partial


def read_table(path: str | Path) -> Table:
    """Read a sweep table (``runs.csv``); rows sorted by run index, a cut-off last line ignored.

    Raises
    ------
    ValueError
        If the file is missing, has no header or a malformed line.
    """
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"sweep table {path} does not exist")
    header, rows, _ = _read_rows(path, None)
    kinds = [_kind(c) for c in header]
    parsed: dict[int, list] = {}
    for number, row in enumerate(rows, start=2):
        try:
            values = [_parse(k, text) for k, text in zip(kinds, row)]
        except ValueError as exc:
            raise ValueError(f"{path}, line {number}: {exc}") from None
        parsed.setdefault(values[0], values)
    ordered = [parsed[i] for i in sorted(parsed)]
    dtypes = {"int": np.int64, "bool": bool, "float": float, "str": object}
    data = {}
    for j, (name, kind) in enumerate(zip(header, kinds)):
        column = np.array([r[j] for r in ordered], dtype=dtypes[kind])
        if kind == "str":
            column = column.astype(str) if column.size else np.array([], dtype=str)
        column.setflags(write=False)
        data[name] = column
    return Table(columns=header, data=data)


# ---------------------------------------------------------------- execution


@dataclass(frozen=True)
class SweepOutcome:
    """What one call of :func:`run` did.

    Attributes
    ----------
    out_dir : Path
        The sweep directory.
    table : Path
        Its ``runs.csv``.
    total : int
        Runs in the spec.
    ran : tuple of int
        Run indices executed by this call (those missing from the table).
    reused : int
        Rows found in the table before this call (``resume``).
    counts : dict
        ``{status: rows}`` of the whole table after this call.
    executor : str
        How the runs were executed (serial, LocalCluster of K workers, or
        the scheduler address).
    wall_s : float
        Wall-clock time of this call [s].
    """

    out_dir: Path
    table: Path
    total: int
    ran: tuple
    reused: int
    counts: dict
    executor: str
    wall_s: float

    @property
    def failed(self) -> int:
        """Rows whose status is not ``completed``."""
        return sum(n for s, n in self.counts.items() if s != "completed")


def _stderr(message: str) -> None:
    print(message, file=sys.stderr, flush=True)


def _have_distributed() -> bool:
    try:
        import distributed  # noqa: F401
    except ImportError:
        return False
    return True


def _write_atomic(path: Path, text: str) -> None:
    from vfm_analysis.results.files import atomic_file

    with atomic_file(path) as tmp:
        tmp.write_text(text, encoding="utf-8", newline="")


def _prepare(spec: Spec, out: Path, resume: bool, log) -> dict[int, list[str]] | None:
    """Check the sweep directory; the rows already stored by run index, or None for a new sweep.

    A new sweep's directory is not created here (see :func:`_create`), so that
    a failure before the first run (e.g. an unreachable scheduler) leaves nothing behind.
    """
    table = out / TABLE_FILE
    meta = out / META_FILE
    canonical = spec.canonical()
    if out.exists() and not out.is_dir():
        raise ValueError(f"out={out} exists and is not a directory")
    if table.exists() or meta.exists():
        if not resume:
            raise ValueError(f"{out} already holds a sweep; pass resume=True to continue it or choose another out")
        try:
            stored = json.loads(meta.read_text(encoding="utf-8"))["spec"]
        except (OSError, ValueError, KeyError, TypeError):
            raise ValueError(f"{meta} is missing or unreadable; cannot check that {out} belongs to this spec") from None
        if stored != json.loads(json.dumps(canonical)):
            differ = [k for k in canonical if stored.get(k) != json.loads(json.dumps(canonical[k]))]
            raise ValueError(f"{out} holds a sweep of a different spec (differs in: {', '.join(differ) or 'layout'}); "
                             "resume with the same spec or choose another out")
        if not table.exists():
            table.write_text(_row_line(spec.columns(), {c: c for c in spec.columns()}), encoding="utf-8")
            return {}
        header, rows, partial = _read_rows(table, spec.columns())
        if partial:
            # A run cut off while its row was written: drop the fragment, the run is repeated.
            with open(table, "rb+") as f:
                data = f.read()
                f.truncate(data.rfind(b"\n") + 1)
        done: dict[int, list[str]] = {}
        for row in rows:
            done.setdefault(int(row[0]), row)
        return done
    if out.exists() and any(out.iterdir()):
        raise ValueError(f"out={out} is a non-empty directory that holds no sweep; choose a new or empty directory")
    if resume and log:
        log(f"nothing to resume in {out}: starting the sweep")
    return None


def _create(spec: Spec, out: Path) -> None:
    """Write a new sweep directory: sweep.json and the table's header."""
    from vfm_analysis._version import __version__

    out.mkdir(parents=True, exist_ok=True)
    _write_atomic(out / META_FILE, json.dumps({"version": __version__, "spec": spec.canonical()}, indent=1) + "\n")
    _write_atomic(out / TABLE_FILE, _row_line(spec.columns(), {c: c for c in spec.columns()}))


def _finish_table(spec: Spec, table: Path) -> None:
    """Rewrite the table sorted by run index, one row per run (atomically)."""
    header, rows, _ = _read_rows(table, spec.columns())
    unique: dict[int, list[str]] = {}
    for row in rows:
        unique.setdefault(int(row[0]), row)
    buffer = _stdio.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(header)
    for index in sorted(unique):
        writer.writerow(unique[index])
    _write_atomic(table, buffer.getvalue())


class _Progress:
    """Counts runs done and failed; drives an optional tqdm bar."""

    def __init__(self, total: int, reused: int, failed: int, show: bool):
        self.total, self.done, self.failed = total, reused, failed
        self.bar = None
        if show:
            from tqdm import tqdm

            self.bar = tqdm(total=total, initial=reused, desc="sweep", unit="run", file=sys.stderr,
                            dynamic_ncols=True)
            self._postfix()

    def _postfix(self, refresh=True):
        self.bar.set_postfix_str(f"done {self.done}, failed {self.failed}, remaining {self.total - self.done}",
                                 refresh=refresh)

    def update(self, status: str) -> None:
        self.done += 1
        self.failed += status != "completed"
        if self.bar is not None:
            self._postfix(refresh=False)
            self.bar.update(1)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def _dask_client(scheduler: str | None, workers: int | None):
    import logging

    from distributed import Client, LocalCluster

    if scheduler is not None:
        try:
            client = Client(scheduler, timeout="15s")
        except (OSError, TimeoutError, ValueError) as exc:
            raise ValueError(f"cannot connect to the dask scheduler at {scheduler!r}: {_one_line(exc)}") from None
        if workers is not None:
            try:
                client.wait_for_workers(workers, timeout=60)
            except TimeoutError:
                have = len(client.scheduler_info().get("workers", {}))
                client.close()
                raise ValueError(f"workers={workers}: the cluster at {scheduler} has only {have} workers after 60 s") from None
        return client, None, f"dask scheduler {scheduler}"
    n = workers if workers is not None else (os.cpu_count() or 1)
    # One thread per worker process: the numba kernels hold the GIL.
    try:
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None,
                               silence_logs=logging.CRITICAL)
    except RuntimeError as exc:
        raise OSError(f"cannot start a dask LocalCluster of {n} workers: {_one_line(exc)}") from None
    return Client(cluster), cluster, f"dask LocalCluster of {n} worker{'s' * (n != 1)}"


def run(spec: Spec, out_dir: str | Path, *, resume: bool = False, scheduler: str | None = None,
        workers: int | None = None, serial: bool = False, save_runs: bool | None = None,
        progress: bool = True, log: Callable | None = _stderr) -> SweepOutcome:
    """Run a sweep, storing each row as it finishes.

    Parameters
    ----------
    spec : Spec
        The sweep.
    out_dir : path
        Sweep directory; must be new or empty unless ``resume``.
    resume : bool
        Continue the sweep stored in ``out_dir``: runs whose rows are present
        are skipped, the rest are run. The stored spec must be the same.
    scheduler : str, optional
        Address of an existing dask scheduler (``tcp://host:port``). Per-run
        directories then need a file system shared with the workers.
    workers : int, optional
        Workers of the LocalCluster (default: this machine's cores); with
        ``scheduler``, wait until the cluster has this many.
    serial : bool
        Run in this process, without dask.
    save_runs : bool, optional
        Write ``runs/NNNNNN/`` result directories (default: the spec's).
    progress : bool
        Show a progress bar (runs done, failed, remaining) on stderr.
    log : callable or None
        Receives one-line messages (serial fallback, resume); stderr by default.

    Returns
    -------
    SweepOutcome

    Raises
    ------
    ValueError
        Bad options, an ``out_dir`` holding something else, a resume with a
        different spec, an unreachable scheduler.
    KeyboardInterrupt
        After storing every finished row (continue with ``resume=True``).
    """
    if not isinstance(spec, Spec):
        raise ValueError(f"spec must be a Spec, got {type(spec).__name__}")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise ValueError(f"workers must be a positive integer, got {workers!r}")
    if serial and (scheduler is not None or workers is not None):
        raise ValueError("serial runs use no dask workers; drop scheduler and workers, or serial=True")
    if not serial and not _have_distributed():
        if scheduler is not None or workers is not None:
            raise ValueError("scheduler and workers need dask.distributed: pip install 'vfm_analysis[sweep]'")
        if log:
            log("dask.distributed is not installed: running the sweep serially in this process "
                "(pip install 'vfm_analysis[sweep]' to run in parallel)")
        serial = True
    save_runs = spec.save_runs if save_runs is None else bool(save_runs)

    start = time.perf_counter()
    out = Path(out_dir)
    stored = _prepare(spec, out, resume, log)
    done = {} if stored is None else stored
    table_path = out / TABLE_FILE
    assignments = spec.assignments()
    columns = spec.columns()
    pending = [i for i in range(spec.runs) if i not in done]
    if done and log:
        log(f"resuming: {len(done)} of {spec.runs} runs already in {table_path}, {len(pending)} to run")
    status_col = columns.index("status")
    failed_before = sum(row[status_col] != "completed" for row in done.values())

    def run_dir(i):
        return str(out / RUNS_DIR / f"{i:06d}") if save_runs else None

    ran: list[int] = []
    executor = "serial"
    client = cluster = None
    if pending and not serial:
        client, cluster, executor = _dask_client(scheduler, workers)
    if stored is None:
        try:
            _create(spec, out)
        except BaseException:
            if client is not None:
                client.close()
            if cluster is not None:
                cluster.close()
            raise
    bar = _Progress(spec.runs, len(done), failed_before, progress and bool(pending))
    try:
        with open(table_path, "a", encoding="utf-8", newline="") as table:
            def store(row):
                table.write(_row_line(columns, row))
                table.flush()  # a killed sweep keeps every finished row
                ran.append(row["run"])
                bar.update(row["status"])

            if pending and not serial:
                from distributed import as_completed

                futures = {client.submit(run_one, spec, i, assignments[i], run_dir(i), pure=False): i
                           for i in pending}
                for future in as_completed(futures):
                    i = futures.pop(future)
                    try:
                        row = future.result()
                    except Exception as exc:  # e.g. a worker that died: the row says so
                        row = _failed_row(spec, i, assignments[i], f"{type(exc).__name__}: {exc}")
                    store(row)
            else:
                for i in pending:
                    store(run_one(spec, i, assignments[i], run_dir(i)))
    except KeyboardInterrupt:
        bar.close()
        if log:
            log(f"interrupted: {len(done) + len(ran)} of {spec.runs} runs stored in {table_path}; "
                "continue with resume=True")
        raise
    finally:
        bar.close()
        if client is not None:
            client.close()
        if cluster is not None:
            cluster.close()
    _finish_table(spec, table_path)
    counts = read_table(table_path).status_counts()
    return SweepOutcome(out_dir=out, table=table_path, total=spec.runs, ran=tuple(sorted(ran)), reused=len(done),
                        counts=counts, executor=executor, wall_s=time.perf_counter() - start)


def _failed_row(spec: Spec, index: int, values: Mapping, message: str) -> dict:
    row = {"run": int(index), "case": spec.case, "status": "error", "message": _one_line(message), **values}
    for name in spec.metrics:
        for col in METRICS[name].columns:
            row[col] = False if col.startswith("funnel_held") else math.nan
    return row


# -------------------------------------------------------------- stored sweep


@dataclass(frozen=True)
class Sweep:
    """A sweep directory read back: its spec description and its table.

    Attributes
    ----------
    path : Path
        The directory.
    spec : dict
        The canonical spec stored in ``sweep.json`` (:meth:`Spec.canonical`).
    table : Table
        The rows of ``runs.csv``.
    """

    path: Path
    spec: dict = field(repr=False)
    table: Table = field(repr=False)

    @property
    def kind(self) -> str:
        """``grid`` or ``monte_carlo``."""
        return self.spec["kind"]

    @property
    def parameters(self) -> tuple:
        """Swept parameters in spec order."""
        return tuple(self.spec["parameters"])

    @property
    def case(self) -> str:
        """The case of the runs."""
        return self.spec["case"]

    def grid_array(self, column: str) -> tuple[list, np.ndarray]:
        """A column of a grid sweep arranged on the grid.

        Returns
        -------
        axes : list of tuples
            The values of each parameter.
        values : ndarray
            Shape ``(len(axes[0]), len(axes[1]), ...)``; NaN where a run is
            missing (an unfinished sweep) or the value is undefined.
        """
        if self.kind != "grid":
            raise ValueError(f"{self.path} is a {self.kind} sweep, not a grid")
        axes = [tuple(v) for v in self.spec["grid"]]
        values = np.full(math.prod(len(a) for a in axes), np.nan)
        column_data = np.asarray(self.table[column], dtype=float)
        values[self.table["run"]] = column_data
        return axes, values.reshape([len(a) for a in axes])


def load(path: str | Path) -> Sweep:
    """Read a sweep directory written by :func:`run` (finished or not)."""
    path = Path(path)
    meta = path / META_FILE
    if not meta.is_file():
        raise ValueError(f"{path} is not a sweep directory: {META_FILE} is missing")
    try:
        spec = json.loads(meta.read_text(encoding="utf-8"))["spec"]
    except (ValueError, KeyError, TypeError) as exc:
        raise ValueError(f"{meta} is unreadable: {exc}") from None
    return Sweep(path=path, spec=spec, table=read_table(path / TABLE_FILE))
