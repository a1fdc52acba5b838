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
the spec (the last one varies fastest). Each Monte Carlo run draws from its
own stream, ``numpy.random.default_rng([seed, run])``, the parameters in
spec order, so the same spec and seed give the same table whichever case is
run (Case 2 and Case 3 see the same plants), and changing ``runs`` keeps the
plants of the first runs. Drawn values and ranges (``start, stop, num``) are
rounded to 12 significant digits before they are run, so the CSV states
exactly the values simulated (no ``2.4290000000000003``).

Output directory: ``sweep.json`` (the canonical spec, checked on
``resume``), ``runs.csv`` (rows appended and flushed as runs finish, sorted
by run index when the sweep completes) and, when asked, ``runs/NNNNNN/``
result directories (:mod:`vfm_analysis.results.files`). The table holds no wall-clock
times, so it is byte-for-byte reproducible.

Statuses in the table: those of :class:`~vfm_analysis.SimulationResult`
(``completed``, ``funnel_breach``, ``diverged``, and ``controller_error``
for a user's controller that raised; see :meth:`Spec.with_controller`), ``invalid`` (the sampled
parameters were refused with a ValueError) and ``error`` (any other
exception of the run, with its type and message). A run is *failed* unless
completed. The funnel columns hold ``True`` only for a run that completed
inside the funnel, ``False`` once it was crossed, and an empty cell
(undecided) for a run that stopped before it could be decided. A run that
could not be stored because of the machine (a full disk while writing its
result directory, a worker that died, memory) is not a row: :func:`run`
stores every other row, then raises OSError naming the cause, and
``resume`` repeats those runs.

Execution uses ``dask.distributed`` (a ``LocalCluster`` on this machine's
cores, or an existing scheduler) when the sweep is large enough to gain
from it (:func:`estimated_seconds` against :data:`STARTUP_S`), serially in
this process otherwise (and the log says why). Runs are grouped into a few
tasks per worker (:func:`run_chunk`), so dask's per-task cost is paid a few
times, not once per run; local workers are forked from this process after
it has loaded the compiled kernels (:func:`warm_up`), remote ones run the
warm-up once. The table is the same bytes whatever the executor. A lock
file (``.sweep.lock``, ``fcntl.flock``) refuses a second sweep on a folder
that one is writing to.

Examples
--------
>>> import tempfile
>>> from vfm_analysis.studies import sweep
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
import secrets
import shutil
import sys
import time
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path

import numpy as np

from vfm_analysis.controllers import laws
from vfm_analysis.model.params import _GROUP_CLASSES, Params, _unknown, from_dict, paper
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
    "LOCK_FILE",
    "SIGNIFICANT_DIGITS",
    "STARTUP_S",
    "estimated_seconds",
    "max_local_workers",
    "run_chunk",
    "summary_statistics",
    "format_statistics",
    "warm_up",
]

TABLE_FILE = "runs.csv"
META_FILE = "sweep.json"
RUNS_DIR = "runs"
#: Statuses of failed runs (every status but ``completed``).
FAILED_STATUSES = ("funnel_breach", "diverged", "controller_error", "invalid", "error")
_SIMULATED = ("completed", "funnel_breach", "diverged", "controller_error")
_MAX_RUNS = 1_000_000
#: Significant digits of drawn and ranged parameter values (what is run is what the table says).
SIGNIFICANT_DIGITS = 12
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
    any_controller : bool
        Whether it is defined for a user's controller too (from the
        trajectory alone, not from a paper law's linearisation).
    """

    name: str
    columns: tuple
    description: str
    compute: Callable = field(repr=False)
    cases: tuple = tuple(laws.CASES)
    any_controller: bool = True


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


def _all_held(held) -> bool | None:
    """True if every funnel held, False if any was crossed, else None (undecided)."""
    if any(h is False for h in held):
        return False
    if all(h is True for h in held):
        return True
    return None


def _funnel_held(result):
    held = [None if h is None else bool(h) for h in result.funnel_held]
    return {"funnel_held": _all_held(held), **{f"funnel_held_{e}": h for e, h in zip(_ERRORS, held)}}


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
        from vfm_analysis.linear import models
    except ImportError as exc:
        raise ValueError(f"metric spectral_abscissa is not available: vfm_analysis.linear.models cannot be imported ({exc})") from None
    if not hasattr(models, "state_space"):
        raise ValueError("metric spectral_abscissa is not available: vfm_analysis.linear.models has no state_space()")
    return models


def _spectral_abscissa(result):
    # The FD Jacobian on the run's own grid, so that it is the linearisation of the simulated model.
    model = _linear_module().state_space(result.case, "fd", result.params, intervals=result.intervals)
    return {"spectral_abscissa": float(np.max(np.real(np.linalg.eigvals(model.A))))}


METRICS: dict[str, Metric] = {m.name: m for m in (
    Metric("funnel_held", ("funnel_held", "funnel_held_e1", "funnel_held_e2", "funnel_held_e3"),
           "whether |e_i| < lambda_i(t) at every step (all three, and each): True only for a run that "
           "completed inside the funnel, False once it was crossed, empty (undecided) for a run that "
           "stopped first", _funnel_held),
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
           _spectral_abscissa, cases=("pid", "proposed"), any_controller=False),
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
        ``open``, ``pid`` or ``proposed``, or the name of :attr:`controller`.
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
    controller : object, optional
        A controller of the user's (a callable ``f(t, measurements)``, a
        :class:`~vfm_analysis.controllers.base.Controller`, a python-control
        system; see :func:`~vfm_analysis.simulate`) run instead of a paper
        case; ``case`` is then its name. Set it with :meth:`with_controller`.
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
    controller: object = field(default=None, repr=False, compare=False)

    def __post_init__(self) -> None:
        if self.controller is not None:
            self._check_controller()
        elif self.case not in laws.CASES:
            raise ValueError(f"sweep.case = {self.case!r} is not allowed; allowed: {', '.join(laws.CASES)}")
        for name in self.metrics:
            if name not in METRICS:
                raise ValueError(_unknown("metric", name, METRICS))
            if self.controller is not None and not METRICS[name].any_controller:
                raise ValueError(f"metric {name} is defined for the paper's cases {', '.join(METRICS[name].cases)} "
                                 f"(it needs their linearisation), not for controller {self.case!r}")
            if self.controller is None and self.case not in METRICS[name].cases:
                raise ValueError(f"metric {name} is defined for cases {', '.join(METRICS[name].cases)}, "
                                 f"not for case {self.case!r}")
            if name == "spectral_abscissa":
                _linear_module()

    def with_case(self, case: str) -> Spec:
        """The same sweep for another case (same samples: they do not depend on the case)."""
        return replace(self, case=case, controller=None)

    def with_controller(self, controller) -> Spec:
        """The same sweep (same plants) run under a controller of the user's instead of the spec's case.

        Parameters
        ----------
        controller : callable, Controller or control system
            What :func:`~vfm_analysis.simulate` accepts besides a case name:
            ``f(t, measurements) -> actuators``, a
            :class:`~vfm_analysis.controllers.base.Controller`, a
            ``control.StateSpace``, ``TransferFunction`` or
            ``NonlinearIOSystem``. The table's ``case`` is its name, which
            must not be a paper case's. It is sent to the dask workers by
            pickling (cloudpickle, so lambdas and closures travel). ``resume``
            checks its name and type, not its code.

        Examples
        --------
        >>> spec = parse_spec({"sweep": {"case": "open", "metrics": ["final_errors"]},
        ...                    "fixed": {"numerics": {"t_end": 0.01}}, "grid": {"plant.M": [0.1, 0.2]}})
        >>> def damper(t, m):
        ...     return {"tau": -2.0 * m["theta_t"]}
        >>> spec.with_controller(damper).case
        'damper'
        """
        from vfm_analysis.simulation.simulate import _controller_of

        if controller is None or isinstance(controller, str):
            raise ValueError(f"controller must be a callable, a Controller or a control system (for a paper case "
                             f"use with_case), got {controller!r}")
        return replace(self, case=str(_controller_of(controller).name), controller=controller)

    def _check_controller(self) -> None:
        from vfm_analysis.simulation.simulate import _controller_of

        name = str(_controller_of(self.controller).name)
        if name != self.case:
            raise ValueError(f"sweep.case = {self.case!r} must be the controller's name {name!r}")
        if name in laws.CASES:
            raise ValueError(f"controller name {name!r} is a paper case's; give the controller another name "
                             f"(a table's case column must say which controller ran)")

    def _describe_controller(self) -> str:
        c = self.controller
        what = c if callable(c) and not hasattr(c, "output") and hasattr(c, "__qualname__") else type(c)
        return f"{getattr(what, '__module__', '?')}.{getattr(what, '__qualname__', type(c).__name__)}"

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
        return [self.draw(i) for i in range(self.runs)]

    def draw(self, index: int) -> dict:
        """The parameter values of Monte Carlo run ``index``.

        Each run has its own stream, ``numpy.random.default_rng([seed,
        index])``, drawing the parameters in spec order, so run ``index``
        draws the same plant whatever ``runs`` is. Values are rounded to
        :data:`SIGNIFICANT_DIGITS` significant digits before they are run, so
        that the table states exactly what was simulated.
        """
        rng = np.random.default_rng([self.seed, int(index)])
        return {d.name: _rounded(float(d.sample(rng, 1)[0])) for d in self.distributions}

    def canonical(self) -> dict:
        """JSON-ready description of everything that determines the table.

        A user's controller is described by its name and its type's (or
        function's) qualified name under ``controller``; a paper case has no
        such entry.
        """
        user = {} if self.controller is None else {"controller": self._describe_controller()}
        return {
            "case": self.case,
            **user,
            "kind": self.kind,
            "parameters": list(self.parameters),
            "grid": [list(v) for v in self.grid],
            "distributions": [asdict(d) for d in self.distributions],
            "runs": self.runs,
            "seed": self.seed,
            "sampling": (f"numpy.random.default_rng([seed, run]) per run, values to {SIGNIFICANT_DIGITS} "
                         f"significant digits"),
            "metrics": list(self.metrics),
            "columns": list(self.columns()),
            "base": _base_description(self.base),
        }


def _base_description(base) -> dict:
    """The base parameters as in ``sweep.json``: the tables that are not in the paper ([actuators],
    [controller]) only where they differ from their defaults, so a sweep begun before they existed resumes."""
    from vfm_analysis.model.params import Actuators, ControllerModel

    described = asdict(base)
    for name, default in (("actuators", Actuators()), ("controller", ControllerModel())):
        if getattr(base, name) == default:
            described.pop(name)
    return described


def _rounded(value: float) -> float:
    """``value`` to :data:`SIGNIFICANT_DIGITS` significant digits (0.1 + 0.2 -> 0.3).

    >>> _rounded(2.4290000000000003), _rounded(1 / 3)
    (2.429, 0.333333333333)
    """
    return float(f"{value:.{SIGNIFICANT_DIGITS}g}")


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
        if num < 1 or num > _MAX_RUNS:  # checked before anything is allocated
            raise ValueError(f"{where}.num must be between 1 and {_MAX_RUNS}, got {num}")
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
        values = tuple(_rounded(float(v)) for v in values)
        if len(set(values)) != len(values):
            raise ValueError(f"{where}: {num} points from {start!r} to {stop!r} are not distinct at "
                             f"{SIGNIFICANT_DIGITS} significant digits")
        return values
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
    if not math.isfinite(b - a) or not math.isfinite(a + b):
        raise ValueError(f"{where}: the range from {a!r} to {b!r} is too wide to sample in floating point")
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
        declared = 1  # the grid's size from the spec alone, before any axis is built
        for name, values in flat.items():
            size = values.get("num") if isinstance(values, dict) else len(values) if isinstance(values, list) else 1
            if isinstance(size, (int, float)) and not isinstance(size, bool) and math.isfinite(size) and size >= 1:
                declared *= int(size)
            if declared > _MAX_RUNS:
                raise ValueError(f"the grid has more than {_MAX_RUNS} points (at {name}); at most "
                                 f"{_MAX_RUNS} runs are allowed")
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
        if isinstance(runs, bool) or not isinstance(runs, int) or not 1 <= runs <= _MAX_RUNS:
            raise ValueError(f"sweep.runs must be an integer from 1 to {_MAX_RUNS}, got {runs!r}")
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
    (None, an empty cell, for funnel flags) where there is no simulation.
    Ctrl-C during the run raises KeyboardInterrupt, and a failure of the
    machine (OSError such as a full disk while writing ``run_dir``,
    MemoryError) propagates: no row, the run is repeated on resume.
    """
    from vfm_analysis.simulation.simulate import simulate

    row = {"run": int(index), "case": spec.case, "status": "", "message": ""}
    row.update(values)
    for name in spec.metrics:
        for col in METRICS[name].columns:
            row[col] = None if col.startswith("funnel_held") else math.nan
    try:
        params = _apply(spec.base, values)
        result = simulate(spec.case if spec.controller is None else spec.controller, params, progress=False)
    except ValueError as exc:
        row.update(status="invalid", message=_one_line(exc))
        return row
    except (OSError, MemoryError):  # the machine's fault, not the run's: no row, repeated on resume
        raise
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
        from vfm_analysis.results import files

        files.save_result(result, run_dir, argv=["vfm", "sweep", f"run {index}"], force=True)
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
    if value is None:  # an undecided funnel flag
        return ""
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
        if text not in ("True", "False", ""):
            raise ValueError(f"expected True, False or empty (undecided), got {text!r}")
        return None if text == "" else text == "True"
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
        ``funnel_held*``, True only where the funnel is known to have held;
        float elsewhere, NaN where undefined).
    undecided : dict of str to ndarray
        For each ``funnel_held*`` column, True where the run stopped before
        the funnel could be decided (an empty cell in the CSV; the bool
        column is False there).
    """

    columns: tuple
    data: dict = field(repr=False)
    undecided: dict = field(default_factory=dict, repr=False)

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
        status ``invalid`` or ``error`` are not counted. A funnel counts as
        held only where it is known to have held (a run that completed inside
        it): a run that stopped before deciding (a divergence, say) counts as
        not held, never as held. NaN without any simulated run.
        """
        simulated = np.isin(self["status"], _SIMULATED)
        out = {}
        for key, col in (("e1", "funnel_held_e1"), ("e2", "funnel_held_e2"), ("e3", "funnel_held_e3"),
                         ("all", "funnel_held")):
            held = self[col][simulated]
            out[key] = float(np.mean(held)) if held.size else math.nan
        return out


    def to_pandas(self):
        """The table as a pandas DataFrame: the columns in file order, one row per run.

        The same frame as ``pandas.read_csv`` of the ``runs.csv`` it was read
        from (rows sorted by ``run``); needs pandas (the ``formats`` extra).

        Raises
        ------
        ImportError
            If pandas is not installed, with the command that installs it.
        """
        try:
            import pandas as pd
        except ImportError as exc:  # pragma: no cover - depends on the environment
            raise ImportError('Table.to_pandas needs pandas: pip install "vfm_analysis[formats]"') from exc
        def column(name):
            """The column; a funnel flag with undecided runs as objects, NaN where undecided (as read_csv)."""
            values = np.asarray(self.data[name])
            undecided = np.asarray(self.undecided.get(name, np.zeros(values.shape, dtype=bool)), dtype=bool)
            if not undecided.any():
                return values
            out = values.astype(object)
            out[undecided] = np.nan
            return out

        return pd.DataFrame({c: column(c) for c in self.columns}, columns=list(self.columns))

    def to_xarray(self):
        """The table as an ``xarray.Dataset`` along the dimension ``run`` (needs xarray).

        One data variable per column but ``run`` (the coordinate), in file
        order, with a ``long_name`` (:func:`column_label`); each funnel
        column ``funnel_held*`` (True only where the funnel is known to have
        held) comes with ``<column>_undecided`` (True where the run stopped
        before it could be decided, an empty cell of the CSV).

        Examples
        --------
        >>> t = Table(columns=("run", "status", "plant.M"), data={"run": np.array([0, 1]),
        ...           "status": np.array(["completed", "diverged"]), "plant.M": np.array([0.1, 0.2])})
        >>> ds = t.to_xarray()  # doctest: +SKIP
        >>> ds["plant.M"].dims, ds["status"].values.tolist()  # doctest: +SKIP
        (('run',), ['completed', 'diverged'])
        """
        try:
            import xarray as xr
        except ImportError as exc:  # pragma: no cover - depends on the environment
            raise ImportError('Table.to_xarray needs xarray: pip install "vfm_analysis[formats]"') from exc
        data = {}
        for name in self.columns:
            if name == "run":
                continue
            data[name] = ("run", np.asarray(self.data[name]), {"long_name": column_label(name)})
            if name in self.undecided:
                data[f"{name}_undecided"] = ("run", np.asarray(self.undecided[name]),
                                             {"long_name": f"{column_label(name)}: undecided (run stopped first)"})
        run = np.asarray(self.data["run"]) if "run" in self.data else np.arange(len(self))
        return xr.Dataset(data, coords={"run": ("run", run, {"long_name": "run index"})})

    def to_parquet(self, path: str | Path, *, force: bool = False) -> Path:
        """Write the table as Parquet (through :meth:`to_pandas`; needs pyarrow); returns the path.

        The file is written atomically; an existing file is replaced only with
        ``force``, and a symbolic link, a FIFO or a device never
        (:func:`vfm_analysis.results.files.check_files`).
        """
        try:
            import pyarrow  # noqa: F401
        except ImportError as exc:  # pragma: no cover - depends on the environment
            raise ImportError('Table.to_parquet needs pyarrow: pip install "vfm_analysis[formats]"') from exc
        from vfm_analysis.results.files import atomic_file, check_files

        (target,) = check_files([path], force=force)  # never through a link; an existing file only with force
        frame = self.to_pandas()
        with atomic_file(target) as tmp:
            frame.to_parquet(tmp, index=False)
        return Path(path)


def _read_rows(path: Path, columns: tuple | None) -> tuple[tuple, list[list[str]], bool]:
    """Header, complete rows and whether a partial last line was found."""
    raw = path.read_bytes()
    partial = bool(raw) and not raw.endswith(b"\n")
    if partial:
        raw = raw[: raw.rfind(b"\n") + 1]
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ValueError(f"{path} is not UTF-8 text (an invalid byte at offset {exc.start}); it is not a sweep "
                         f"table written by vfm sweep") from None
    lines = list(csv.reader(_stdio.StringIO(text)))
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
    undecided = {}
    for j, (name, kind) in enumerate(zip(header, kinds)):
        cells = [r[j] for r in ordered]
        if kind == "bool":
            unknown = np.array([c is None for c in cells], dtype=bool)
            unknown.setflags(write=False)
            undecided[name] = unknown
            cells = [bool(c) for c in cells]
        column = np.array(cells, dtype=dtypes[kind])
        if kind == "str":
            column = column.astype(str) if column.size else np.array([], dtype=str)
        column.setflags(write=False)
        data[name] = column
    return Table(columns=header, data=data, undecided=undecided)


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
        Run indices executed and stored by this call.
    reused : int
        Rows found in the table before this call (``resume``).
    counts : dict
        ``{status: rows}`` of the whole table after this call.
    executor : str
        How the runs were executed (serial, LocalCluster of K workers, or
        the scheduler address), and why serial when it was chosen.
    wall_s : float
        Wall-clock time of this call [s].
    lost : tuple of (int, str)
        Runs that could not be stored for a reason outside the run (a full
        disk, a worker that died), with the reason; they are not in the
        table, so ``resume`` runs them again.
    statistics : dict
        :func:`summary_statistics` of the table (also in ``sweep.json``).
    why_serial : str
        Why the runs went serially when dask was not refused explicitly
        (too small a sweep, dask missing); empty otherwise.
    """

    out_dir: Path
    table: Path
    total: int
    ran: tuple
    reused: int
    counts: dict
    executor: str
    wall_s: float
    lost: tuple = ()
    statistics: dict = field(default_factory=dict, repr=False)
    why_serial: str = ""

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


# ------------------------------------------------------------------ sizes and costs

#: Most workers a LocalCluster may have, per core of this machine (each is a process with open sockets and pipes).
_WORKERS_PER_CORE = 4
#: Tasks per worker: enough to balance the load, few enough that dask's per-task cost (a few ms, plus
#: pickling the spec) is amortised over many runs.
_TASKS_PER_WORKER = 4
#: Estimated cost [s] of starting a LocalCluster whose workers are forked from this (warmed-up) process, and
#: of connecting to a running scheduler; a sweep whose serial cost is below twice this cannot gain from two
#: workers (with two workers the runs take half as long, so the saving is half the serial cost).
STARTUP_S = {"local": 1.5, "scheduler": 1.0}
#: Per-run cost [s] outside the time stepping (assembling the result, metrics, a row), measured on the paper's grid.
_PER_RUN_S = 0.02


def max_local_workers() -> int:
    """The most workers :func:`run` starts in a LocalCluster: 4 per core."""
    return _WORKERS_PER_CORE * (os.cpu_count() or 1)


def estimated_seconds(spec: Spec) -> float:
    """Rough serial cost [s] of a sweep: its runs times the cost of one run of the base parameters.

    From the kernel's measured cost per step (``4e-7 + 1.5e-8 N`` s, see
    :mod:`vfm_analysis.simulation.simulate`) and the base step and span;
    infinite when the base step cannot be resolved (the runs will say why).
    """
    from vfm_analysis.simulation.stability import default_dt

    num = spec.base.numerics
    try:
        dt = num.dt if num.dt is not None else default_dt(spec.base, num.intervals)
    except (ValueError, ArithmeticError):
        return math.inf
    steps = num.t_end / dt
    # A user's controller runs on the generic path, about 30 us per step (vfm_analysis.controllers.callable).
    per_step = 3e-5 if spec.controller is not None else 4e-7 + 1.5e-8 * num.intervals
    return spec.runs * (steps * per_step + _PER_RUN_S)


def _chunks(pending: list, workers: int) -> list[list]:
    """``pending`` split into consecutive chunks, about :data:`_TASKS_PER_WORKER` per worker."""
    size = max(1, math.ceil(len(pending) / (max(1, workers) * _TASKS_PER_WORKER)))
    return [pending[i:i + size] for i in range(0, len(pending), size)]


# ------------------------------------------------------------------ the folder and its lock

LOCK_FILE = ".sweep.lock"
#: Descriptors of the locks held by this process; a forked child (a local dask worker) drops its copies, so
#: that the lock goes with this process and never outlives it in a worker.
_HELD_LOCKS: set[int] = set()


def _drop_inherited_locks() -> None:
    for fd in list(_HELD_LOCKS):
        try:
            os.close(fd)
        except OSError:
            pass
    _HELD_LOCKS.clear()


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_drop_inherited_locks)


def _dying(pid: int) -> bool:
    """True while process ``pid`` is being killed: SIGKILL pending, or exiting (Linux ``/proc``; else False)."""
    try:
        status = Path(f"/proc/{pid}/status").read_text()
        flags = int(Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[6])
    except (OSError, ValueError, IndexError):
        return False
    fields = dict(line.split(":", 1) for line in status.splitlines() if ":" in line)
    pending = int(fields.get("SigPnd", "0").strip(), 16) | int(fields.get("ShdPnd", "0").strip(), 16)
    return bool(pending & (1 << (9 - 1))) or bool(flags & 0x4) or fields.get("State", "").strip()[:1] in ("Z", "X")


def _wait_while_dying(pid: int, bound: float = 30.0) -> bool:
    """Wait (at most ``bound`` s) while the lock's holder is being killed; True if it was (then retry the lock).

    A sweep killed with SIGKILL releases its lock only once the kernel has closed its files: the
    command's supervised child, say, dies a moment after the ``vfm`` process it belongs to.
    """
    if not _dying(pid):
        return False
    deadline = time.monotonic() + bound
    while _dying(pid) and time.monotonic() < deadline:
        time.sleep(0.01)
    return True


class _FolderLock:
    """An exclusive ``fcntl.flock`` on ``DIR/.sweep.lock``: one sweep per folder at a time.

    The lock is released when the process ends, however it ends (the kernel
    drops it), so a killed sweep never leaves a stale lock. The file itself
    stays (removing a lock file races with the next sweep opening it).
    Where ``fcntl`` is missing (Windows) no lock is taken.
    """

    def __init__(self, out: Path):
        self.out = out
        self.fd = None
        self.created: list[Path] = []
        self.lock_created = False

    def acquire(self) -> None:
        try:
            import fcntl
        except ImportError:  # pragma: no cover - not on POSIX
            return
        self.created = [p for p in (*reversed(self.out.absolute().parents), self.out.absolute())
                        if not p.exists()]
        if self.out.exists() and not self.out.is_dir():
            raise ValueError(f"out={self.out} exists and is not a directory")
        from vfm_analysis.results.files import check_writable_parent

        if not self.out.exists():
            check_writable_parent(self.out)
        self.out.mkdir(parents=True, exist_ok=True)
        path = self.out / LOCK_FILE
        self.lock_created = not (path.exists() or path.is_symlink())
        try:  # never through a link: a linked lock file would be truncated to this process's id
            fd = os.open(path, os.O_RDWR | os.O_CREAT | getattr(os, "O_NOFOLLOW", 0), 0o666)
        except OSError as exc:
            self.lock_created = False
            if path.is_symlink():
                raise ValueError(f"{path} is a symbolic link; refusing to write through it (remove the link)") from None
            raise OSError(exc.errno, exc.strerror, os.fspath(path)) from None
        locked = True
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            locked = False
            holder = os.read(fd, 64).decode("ascii", "replace").strip()
            if holder.isdigit() and _wait_while_dying(int(holder)):  # a killed sweep still releasing its files
                try:
                    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                    locked = True
                except OSError:
                    pass
            if not locked:
                os.close(fd)
                who = f" (process {holder})" if holder.isdigit() else ""
                raise ValueError(f"another sweep is writing to {self.out}{who}; wait for it to finish, "
                                 f"or choose another out") from None
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n".encode())
        self.fd = fd
        _HELD_LOCKS.add(fd)

    def release(self, *, remove_created: bool = False) -> None:
        """Drop the lock; with ``remove_created``, also the lock file and the folders made for it (if empty)."""
        if self.fd is None:
            return
        if remove_created and (self.created or self.lock_created):
            (self.out / LOCK_FILE).unlink(missing_ok=True)
            for folder in reversed(self.created):
                try:
                    folder.rmdir()
                except OSError:
                    break
        _HELD_LOCKS.discard(self.fd)
        os.close(self.fd)
        self.fd = None


def _holds_a_sweep(out: Path) -> bool:
    return (out / TABLE_FILE).exists() or (out / META_FILE).exists()


def _clear(out: Path) -> None:
    """Remove a previous sweep from ``out`` (``force``): only the entries ``vfm sweep`` writes, refusing others."""
    from vfm_analysis.results.manifest import foreign_entries, marker_problem

    here = Path.cwd().resolve()
    if out.resolve() == here or out.resolve() in here.parents:
        raise ValueError(f"out={out} is the working directory or one of its parents; refusing to replace it "
                         f"even with force=True (choose a new folder)")
    foreign = foreign_entries(out, META_FILE)
    if foreign:
        raise ValueError(f"out={out} holds {foreign[0]}, which vfm sweep does not write; refusing to replace "
                         f"it even with force=True (move it away or choose another out)")
    if any(p.name != LOCK_FILE for p in out.iterdir()):
        problem = marker_problem(out, META_FILE)
        if problem:  # a user's runs.csv, a hand-made sweep.json: nothing here is known to be ours
            raise ValueError(f"out={out} holds no sweep written by vfm sweep ({problem}); refusing to replace it "
                             f"even with force=True (move it away or choose another out)")
    # Every entry was checked above to be one vfm sweep writes.
    entries = [p for p in sorted(out.iterdir()) if p.name != LOCK_FILE]
    # Moved aside first, one rename per entry, and moved back if one fails: the folder then holds the
    # whole previous sweep or none of it, never a part. Only then is what was moved aside deleted.
    aside = out / f".replaced.{secrets.token_hex(4)}"
    aside.mkdir()
    moved = []
    try:
        for entry in entries:
            os.rename(entry, aside / entry.name)
            moved.append(entry)
    except OSError as exc:
        for entry in reversed(moved):
            os.rename(aside / entry.name, entry)
        aside.rmdir()
        raise OSError(exc.errno, f"cannot clear the previous sweep ({exc.strerror}); it is left as it was",
                      os.fspath(exc.filename) if exc.filename is not None else os.fspath(out)) from exc
    problems = []
    shutil.rmtree(aside, onerror=lambda function, path, info: problems.append((path, info[1])))
    if problems:
        import warnings

        path, error = problems[0]
        warnings.warn(f"the previous sweep was moved out of the way into {aside}, which could not be removed "
                      f"({path}: {error}); remove it by hand", stacklevel=3)


def _remove_run_leftovers(out: Path) -> None:
    """Remove the temporary siblings a killed sweep left in ``out/runs`` (``.NNNNNN.HEX8.tmp``, ``.old``).

    Called with the folder's lock held, so no run of this folder is being
    written. A leftover holding anything but a run's files is kept.
    """
    from vfm_analysis.results.manifest import RUN_LEFTOVERS, _matches, patterns_for

    runs = out / RUNS_DIR
    if not runs.is_dir() or runs.is_symlink():
        return
    patterns = patterns_for(META_FILE)
    for entry in sorted(runs.iterdir()):
        relative = f"{RUNS_DIR}/{entry.name}"
        if not (entry.is_dir() and not entry.is_symlink() and _matches(relative, RUN_LEFTOVERS)):
            continue
        inside = [p for p in entry.rglob("*")]
        if any(p.is_symlink() or not _matches(p.relative_to(out).as_posix(), patterns) for p in inside):
            continue
        for path in sorted(inside, key=lambda p: len(p.parts), reverse=True):
            path.rmdir() if path.is_dir() else path.unlink()
        entry.rmdir()


def _prepare(spec: Spec, out: Path, resume: bool, log, force: bool = False) -> dict[int, list[str]] | None:
    """Check the sweep directory; the rows already stored by run index, or None for a new sweep.

    Called with the folder's lock held. A new sweep's files are not written
    here (see :func:`_create`).
    """
    from vfm_analysis.results.files import open_nofollow, refuse_links

    table = out / TABLE_FILE
    meta = out / META_FILE
    canonical = spec.canonical()
    if out.exists() and not out.is_dir():
        raise ValueError(f"out={out} exists and is not a directory")
    refuse_links(out, f"the sweep folder {out}")  # its table, runs/ and figures/ are written in place
    if force and out.exists():
        _clear(out)
    if _holds_a_sweep(out):
        if not resume:
            raise ValueError(f"{out} already holds a sweep; pass resume=True to continue it, force=True to replace it, "
                             "or choose another out")
        try:
            stored = json.loads(meta.read_text(encoding="utf-8"))["spec"]
        except (OSError, ValueError, KeyError, TypeError):
            raise ValueError(f"{meta} is missing or unreadable; cannot check that {out} belongs to this spec") from None
        if not isinstance(stored, dict) or stored != json.loads(json.dumps(canonical)):
            stored = stored if isinstance(stored, dict) else {}
            differ = [k for k in canonical if stored.get(k) != json.loads(json.dumps(canonical[k]))]
            raise ValueError(f"{out} holds a sweep of a different spec (differs in: {', '.join(differ) or 'layout'}); "
                             "resume with the same spec or choose another out")
        _remove_run_leftovers(out)
        if not table.exists():
            with open_nofollow(table, "w") as f:
                f.write(_row_line(spec.columns(), {c: c for c in spec.columns()}))
            return {}
        header, rows, partial = _read_rows(table, spec.columns())
        if partial:
            # A run cut off while its row was written: drop the fragment, the run is repeated.
            with open_nofollow(table, "r+b") as f:
                data = f.read()
                f.truncate(data.rfind(b"\n") + 1)
        done: dict[int, list[str]] = {}
        for number, row in enumerate(rows, start=2):
            text = row[0]
            # A run index is the row's own: 0 to runs - 1, in plain digits (not -7, not 400 digits, not 1e3).
            if not (text.isascii() and text.isdigit() and len(text) <= 18 and int(text) < spec.runs):
                raise ValueError(f"{table}: row {number} has run index {text[:24]!r}"
                                 f"{'...' if len(text) > 24 else ''}, not an integer from 0 to {spec.runs - 1}; "
                                 f"the table was edited or is not this sweep's (remove the row or choose another out)")
            done.setdefault(int(text), row)
        return done
    others = sorted(p.name for p in out.iterdir() if p.name != LOCK_FILE) if out.exists() else []
    if others:
        raise ValueError(f"out={out} is a non-empty directory that holds no sweep (it holds {others[0]}); "
                         "choose a new or empty directory")
    if resume and log:
        log(f"nothing to resume in {out}: starting the sweep")
    return None


def _meta_text(spec: Spec, statistics: dict | None = None) -> str:
    from vfm_analysis._version import __version__
    from vfm_analysis.results.strict import dumps

    meta = {"version": __version__, "spec": spec.canonical()}
    if statistics is not None:
        meta["statistics"] = statistics
    return dumps(meta, indent=1) + "\n"


def _create(spec: Spec, out: Path) -> None:
    """Write a new sweep directory: sweep.json and the table's header."""
    out.mkdir(parents=True, exist_ok=True)
    _write_atomic(out / META_FILE, _meta_text(spec))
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


#: Significant digits of the statistics in sweep.json (sums of many floats differ in the last digits
#: between machines and orders of summation; ten digits are reproducible).
_STAT_DIGITS = 10


def summary_statistics(table: Table) -> dict:
    """Counts, funnel shares and per-metric statistics of a sweep table (JSON-ready, strict).

    ``metrics`` holds, for every metric column, over the completed runs with
    a finite value: ``n``, ``mean``, ``std`` (population), ``min``,
    ``median`` and ``max``, to 10 significant digits (None where there is no
    value). ``undecided`` counts the rows whose funnel could not be decided.

    Examples
    --------
    >>> t = Table(columns=("run", "status", "peak_tau"), data={"run": np.arange(3),
    ...     "status": np.array(["completed", "completed", "diverged"]), "peak_tau": np.array([1.0, 3.0, 9.0])})
    >>> summary_statistics(t)["metrics"]["peak_tau"]
    {'n': 2, 'mean': 2.0, 'std': 1.0, 'min': 1.0, 'median': 2.0, 'max': 3.0}
    """
    def r(x):
        """``x`` rounded to :data:`_STAT_DIGITS` significant digits, None if it is not finite."""
        return float(f"{x:.{_STAT_DIGITS}g}") if math.isfinite(x) else None

    completed = table["status"] == "completed"
    metrics = {}
    for col in table.metric_columns:
        if col.startswith("funnel_held"):
            continue
        values = np.asarray(table[col], dtype=float)[completed]
        values = values[np.isfinite(values)]
        if values.size:
            metrics[col] = {"n": int(values.size), "mean": r(float(np.mean(values))), "std": r(float(np.std(values))),
                            "min": r(float(np.min(values))), "median": r(float(np.median(values))),
                            "max": r(float(np.max(values)))}
        else:
            metrics[col] = {"n": 0, "mean": None, "std": None, "min": None, "median": None, "max": None}
    out = {"runs": len(table), "status": table.status_counts(), "metrics": metrics}
    if "funnel_held" in table.columns:
        out["funnel_share"] = {k: (r(v) if math.isfinite(v) else None) for k, v in table.funnel_share().items()}
        out["undecided"] = {c: int(np.sum(m)) for c, m in table.undecided.items()}
    return out


def format_statistics(statistics: dict) -> list[str]:
    """Lines describing :func:`summary_statistics` (for the command line)."""
    lines = []
    if "funnel_share" in statistics:
        share = statistics["funnel_share"]
        parts = ", ".join(f"{k} {'n/a' if v is None else f'{100 * v:.1f} %'}" for k, v in share.items())
        lines.append(f"funnels held (share of simulated runs): {parts}")
    for col, s in statistics["metrics"].items():
        if s["n"]:
            lines.append(f"{column_label(col)}: median {s['median']:.4g}, mean {s['mean']:.4g}, "
                         f"range [{s['min']:.4g}, {s['max']:.4g}] over {s['n']} completed runs")
        else:
            lines.append(f"{column_label(col)}: no finite value among the completed runs")
    return lines


#: Seconds between the progress lines of a sweep whose stderr is not a terminal (at least one line every 10 s
#: while runs finish).
PROGRESS_LINE_S = 5.0


class _Progress:
    """Counts runs done and failed; drives a tqdm bar on a terminal, else a line every :data:`PROGRESS_LINE_S` s."""

    def __init__(self, total: int, reused: int, failed: int, show: bool):
        self.total, self.done, self.failed = total, reused, failed
        self.bar = None
        self.lines = show and not sys.stderr.isatty()
        self.last = time.monotonic()
        if show and not self.lines:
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
        elif self.lines and (time.monotonic() - self.last >= PROGRESS_LINE_S or self.done == self.total):
            self.last = time.monotonic()
            print(f"sweep: done {self.done} of {self.total}, failed {self.failed}", file=sys.stderr, flush=True)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None


# ------------------------------------------------------------------ dask


def _quiet_distributed() -> None:
    """Silence distributed's loggers in this process (shutdown chatter after Ctrl-C or a lost worker)."""
    import logging

    for name in ("distributed", "tornado", "asyncio"):
        logging.getLogger(name).setLevel(logging.CRITICAL)


def warm_up(metrics=()) -> str:
    """Load the compiled kernels and what ``metrics`` need in this process, once, before any run.

    A tiny run loads the simulator's compiled kernels from numba's cache;
    ``spectral_abscissa`` also builds a tiny linear model (importing
    python-control and scipy.signal). Each dask worker does this once (:func:`run` calls it on every
    worker, and in this process before forking local workers).
    """
    from vfm_analysis.simulation.simulate import simulate

    simulate("proposed", paper(), intervals=4, t_end=1e-3, progress=False)
    if "spectral_abscissa" in metrics:  # one linear model: imports python-control (seconds) here, not in a run
        _linear_module().state_space("proposed", "fd", paper(), intervals=4)
    return "ready"


#: Longest wait [s] for a scheduler to connect and answer who it is (the connect timeout of
#: ``Client`` does not cover the handshake: a server that accepts and never answers hung it forever).
HANDSHAKE_TIMEOUT_S = 10.0


def check_scheduler_address(address) -> str:
    """The scheduler address as given, or a ValueError saying what is wrong with it (before any connection).

    ``[tcp://]HOST:PORT`` with a port from 1 to 65535 (or ``tls://``, ``ucx://``, ``inproc://``);
    anything else is refused at once.

    Examples
    --------
    >>> check_scheduler_address("tcp://127.0.0.1:8786")
    'tcp://127.0.0.1:8786'
    >>> check_scheduler_address("tcp://127.0.0.1:99999")
    Traceback (most recent call last):
    ...
    ValueError: scheduler 'tcp://127.0.0.1:99999': port 99999 is not from 1 to 65535
    """
    text = address if isinstance(address, str) else ""
    head = f"scheduler {address!r}"
    if not text.strip() or any(c.isspace() for c in text):
        raise ValueError(f"{head} is not an address; expected tcp://HOST:PORT")
    scheme, sep, rest = text.partition("://")
    if not sep:
        scheme, rest = "tcp", text
    if scheme not in ("tcp", "tls", "ucx", "inproc"):
        raise ValueError(f"{head}: unknown protocol {scheme!r}; expected tcp://HOST:PORT")
    if scheme == "inproc":
        return address
    if scheme == "ucx":
        import importlib.util

        if importlib.util.find_spec("ucp") is None and importlib.util.find_spec("distributed_ucxx") is None:
            raise ValueError(f"{head}: ucx:// needs UCX support for dask (distributed-ucxx), which is not installed")
    host, colon, port = rest.rpartition(":")
    if not colon or not host or "/" in rest:
        raise ValueError(f"{head} has no HOST:PORT; expected tcp://HOST:PORT")
    if not port.lstrip("-").isdigit():
        raise ValueError(f"{head}: port {port!r} is not a number; expected tcp://HOST:PORT")
    if not 1 <= int(port) <= 65535:
        raise ValueError(f"{head}: port {port} is not from 1 to 65535")
    return address


def _probe_scheduler(address: str) -> None:
    """Connect to ``address`` and ask its identity, all within :data:`HANDSHAKE_TIMEOUT_S`; a ValueError unless
    a dask scheduler answers (an echo server, a web server, garbage, silence: one line each)."""
    import asyncio

    check_scheduler_address(address)

    async def identity():
        from distributed.comm import connect

        comm = await connect(address, timeout=HANDSHAKE_TIMEOUT_S)
        try:
            await comm.write({"op": "identity", "reply": True})
            return await comm.read()
        finally:
            comm.abort()

    async def bounded():
        return await asyncio.wait_for(identity(), HANDSHAKE_TIMEOUT_S)

    head = f"the dask scheduler at {address!r}"
    try:
        answer = asyncio.run(bounded())
    except TimeoutError:
        raise ValueError(f"cannot connect to {head}: no dask handshake within {HANDSHAKE_TIMEOUT_S:g} s "
                         f"(is it a dask scheduler?)") from None
    except Exception as exc:  # refused, reset, a protocol it does not speak, bytes that are not dask messages
        raise ValueError(f"cannot connect to {head}: {_one_line(exc) or type(exc).__name__} "
                         f"(is it a dask scheduler?)") from None
    if not isinstance(answer, dict) or answer.get("type") != "Scheduler":
        raise ValueError(f"{address!r} answered, but is not a dask scheduler (its identity: "
                         f"{_one_line(str(answer))[:80]})")


def _dask_client(scheduler: str | None, workers: int | None):
    import logging
    import signal

    from distributed import Client, LocalCluster

    if scheduler is not None:
        _probe_scheduler(scheduler)  # one line, within HANDSHAKE_TIMEOUT_S, for anything that is not a scheduler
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
    import multiprocessing

    import dask

    n = workers if workers is not None else (os.cpu_count() or 1)
    # Workers forked from this process start in a fraction of a second with the compiled kernels already
    # loaded (warm_up ran here); spawned ones import numpy, numba and the package and load the kernels each
    # (seconds per worker). Fork unless the user configured another start method, and where it exists.
    method = dask.config.get("distributed.worker.multiprocessing-method", "spawn")
    fork = method == "spawn" and sys.platform.startswith("linux") and "fork" in multiprocessing.get_all_start_methods()
    # Ctrl-C in a terminal goes to the whole process group: the workers ignore it (they inherit SIG_IGN) and
    # this process, which handles it, closes them; otherwise each worker prints its own traceback. They get
    # the default SIGTERM and SIGHUP (the nanny stops them with SIGTERM), not this process's handlers.
    dispositions = {signal.SIGINT: signal.SIG_IGN}
    for name in ("SIGTERM", "SIGHUP"):
        if hasattr(signal, name):
            dispositions[getattr(signal, name)] = signal.SIG_DFL
    previous = {signum: signal.signal(signum, how) for signum, how in dispositions.items()}
    try:
        # One thread per worker process: the numba kernels hold the GIL.
        # dashboard_address=":0": distributed serves its HTTP routes even without a dashboard, on 8787 unless
        # told otherwise, and a second cluster (or a running one) then warns and leaks a socket; any free port.
        options = dict(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=":0",
                       silence_logs=logging.CRITICAL)
        try:
            with dask.config.set({"distributed.worker.multiprocessing-method": "fork" if fork else method}):
                cluster = LocalCluster(**options)
        except RuntimeError:
            if not fork:
                raise
            cluster = LocalCluster(**options)  # fork refused (a sandbox, say): the configured method
    except RuntimeError as exc:
        raise OSError(f"cannot start a dask LocalCluster of {n} workers: {_one_line(exc)}") from None
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)
    return Client(cluster), cluster, f"dask LocalCluster of {n} worker{'s' * (n != 1)}"


def _close(client, cluster, *, quick: bool = False) -> None:
    if quick:
        _quiet_distributed()
    if client is not None:
        try:
            client.close(timeout=2 if quick else 10)
        except Exception:  # closing a broken connection: nothing more to do
            pass
    if cluster is not None:
        try:
            cluster.close(timeout=5 if quick else 30)
        except Exception:
            pass


def _check_client(client, scheduler, workers, serial) -> None:
    """Refuse a ``client`` that is not a running ``distributed.Client`` or that comes with other executors."""
    if scheduler is not None or workers is not None or serial:
        raise ValueError("client runs the sweep on the given dask client; drop scheduler, workers and serial=True")
    try:
        from distributed import Client
    except ImportError:
        raise ValueError("client needs dask.distributed: pip install 'vfm_analysis[sweep]'") from None
    if not isinstance(client, Client):
        raise ValueError(f"client must be a distributed.Client, got {type(client).__name__}")
    if client.status != "running":
        raise ValueError(f"client must be a running distributed.Client, got one whose status is {client.status!r}")


def _address(client) -> str:
    try:
        return str(client.scheduler.address)
    except AttributeError:  # pragma: no cover - an unusual client
        return "unknown address"


def run_chunk(spec: Spec, items: list) -> tuple[list, list]:
    """Run ``[(index, values, run_dir), ...]``: the rows, and ``(index, reason)`` of runs that could not be stored.

    A run whose result directory cannot be written (a full disk) or which
    runs out of memory is not a row: it failed for a reason outside the run
    and is repeated on resume.
    """
    rows, lost = [], []
    for index, values, run_dir in items:
        try:
            rows.append(run_one(spec, index, values, run_dir))
        except (OSError, MemoryError) as exc:
            lost.append((int(index), _error_line(exc)))
    return rows, lost


def _error_line(exc: BaseException) -> str:
    """One line for an exception, naming the file of an OSError."""
    if isinstance(exc, OSError) and exc.strerror:
        where = f"{exc.filename}: " if exc.filename is not None else ""
        return _one_line(f"{where}{exc.strerror}")
    text = str(exc).strip()
    return _one_line(f"{type(exc).__name__}: {text.splitlines()[0]}" if text else type(exc).__name__)


def run(spec: Spec, out_dir: str | Path, *, resume: bool = False, scheduler: str | None = None,
        workers: int | None = None, serial: bool | None = None, save_runs: bool | None = None,
        progress: bool = True, log: Callable | None = _stderr, force: bool = False,
        client=None) -> SweepOutcome:
    """Run a sweep, storing each row as it finishes.

    Parameters
    ----------
    spec : Spec
        The sweep.
    out_dir : path
        Sweep directory; must be new or empty unless ``resume`` or ``force``.
    resume : bool
        Continue the sweep stored in ``out_dir``: runs whose rows are present
        are skipped, the rest are run. The stored spec must be the same.
    scheduler : str, optional
        Address of an existing dask scheduler (``tcp://host:port``). Per-run
        directories then need a file system shared with the workers.
    workers : int, optional
        Workers of the LocalCluster (default: this machine's cores, at most
        :func:`max_local_workers`); with ``scheduler``, wait until the
        cluster has this many.
    serial : bool, optional
        True: run in this process, without dask. False: use dask. None (the
        default): dask when ``scheduler`` or ``workers`` is given, or when the
        sweep's estimated serial cost (:func:`estimated_seconds`) is above
        twice the cost of starting a cluster (:data:`STARTUP_S`); serial
        otherwise, and ``log`` says so.
    save_runs : bool, optional
        Write ``runs/NNNNNN/`` result directories (default: the spec's).
    progress : bool
        Show a progress bar (runs done, failed, remaining) on stderr.
    log : callable or None
        Receives one-line messages (serial choice, resume); stderr by default.
    force : bool
        Replace a sweep stored in ``out_dir`` (only the files ``vfm sweep``
        writes; anything else there is refused).
    client : distributed.Client, optional
        An existing dask client to run on (its cluster's workers); it is
        used as it is and left open (not closed, not resized). Excludes
        ``scheduler``, ``workers`` and ``serial=True``. Per-run directories
        then need a file system shared with its workers.

    Returns
    -------
    SweepOutcome
        Runs that could not be stored (``lost``: a full disk, a dead worker)
        are left out of the table and repeated by ``resume``; :func:`run`
        then raises OSError after storing everything else.

    Raises
    ------
    ValueError
        Bad options, an ``out_dir`` holding something else, a resume with a
        different spec, an unreachable scheduler, another sweep writing to
        ``out_dir`` (a lock refuses it).
    OSError
        Some runs could not be stored (after every other row is stored).
    KeyboardInterrupt
        After storing every finished row (continue with ``resume=True``).
    """
    if not isinstance(spec, Spec):
        raise ValueError(f"spec must be a Spec, got {type(spec).__name__}")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise ValueError(f"workers must be a positive integer, got {workers!r}")
    if workers is not None and scheduler is None and workers > max_local_workers():
        raise ValueError(f"workers={workers}: a local cluster may have at most {max_local_workers()} workers "
                         f"({_WORKERS_PER_CORE} per core of this machine)")
    if serial and (scheduler is not None or workers is not None):
        raise ValueError("serial runs use no dask workers; drop scheduler and workers, or serial=True")
    if client is not None:
        _check_client(client, scheduler, workers, serial)
        serial = False
    if resume and force:
        raise ValueError("resume=True continues the stored sweep and force=True replaces it; choose one")
    if scheduler is not None:
        check_scheduler_address(scheduler)  # a malformed address or port is refused before anything is done
    note = ""
    if serial is None:
        if scheduler is not None or workers is not None:
            serial = False
        elif (os.cpu_count() or 1) < 2:
            serial = True
            note = " (one core: a dask cluster cannot run anything in parallel here)"
        else:
            cost = estimated_seconds(spec)
            serial = cost < 2 * STARTUP_S["local"]
            if serial:
                note = (f" (estimated {cost:.2g} s of runs: too few for a dask cluster, whose start costs about "
                        f"{STARTUP_S['local']:.2g} s, to gain; pass workers=K to use one anyway)")
    if not serial and not _have_distributed():
        if scheduler is not None or workers is not None:
            raise ValueError("scheduler and workers need dask.distributed: pip install 'vfm_analysis[sweep]'")
        note = " (dask.distributed is not installed; pip install 'vfm_analysis[sweep]' to run in parallel)"
        serial = True
    save_runs = spec.save_runs if save_runs is None else bool(save_runs)

    start = time.perf_counter()
    from vfm_analysis.results.files import resolve_output

    out = resolve_output(out_dir)  # once, before any check: the folder checked is the folder written
    lock = _FolderLock(out)
    lock.acquire()
    started = False
    try:
        stored = _prepare(spec, out, resume, log, force=force)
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
        lost: list[tuple] = []
        executor = "serial"
        if serial and note and pending and log:
            log(f"running serially{note}")
        given, client, cluster = client, None, None  # a given client is used, never closed (see _close)
        if pending and given is not None:
            client, executor = given, f"the given dask client ({_address(given)})"
        elif pending and not serial:
            if scheduler is None:
                warm_up(spec.metrics)  # here first: the local workers are forked from this process
            client, cluster, executor = _dask_client(scheduler, workers)
        if stored is None:
            try:
                _create(spec, out)
            except BaseException:
                _close(None if given is not None else client, cluster, quick=True)
                raise
        started = True
        bar = _Progress(spec.runs, len(done), failed_before, progress and bool(pending))
        interrupted = False
        try:
            from vfm_analysis.results.files import open_nofollow

            with open_nofollow(table_path, "a") as table:
                def store(row):
                    try:
                        table.write(_row_line(columns, row))
                        table.flush()  # a killed sweep keeps every finished row
                    except OSError as exc:
                        raise OSError(exc.errno, exc.strerror, os.fspath(table_path)) from exc
                    ran.append(row["run"])
                    bar.update(row["status"])

                if pending and not serial:
                    from distributed import as_completed

                    try:
                        client.run(warm_up, spec.metrics)  # every worker loads the kernels once, in parallel
                    except Exception as exc:
                        raise OSError(f"the dask workers could not load the simulator: {_error_line(exc)}") from None
                    n_workers = len(client.scheduler_info().get("workers", {})) or 1
                    futures = {}
                    for chunk in _chunks(pending, n_workers):
                        items = [(i, assignments[i], run_dir(i)) for i in chunk]
                        futures[client.submit(run_chunk, spec, items, pure=False)] = chunk
                    try:
                        for future in as_completed(futures):
                            chunk = futures.pop(future)
                            try:
                                rows, failures = future.result()
                            except Exception as exc:  # a worker that died, a lost connection: not the runs' fault
                                rows, failures = [], [(i, _error_line(exc)) for i in chunk]
                            for row in rows:
                                store(row)
                            lost.extend(failures)
                    except BaseException:
                        _quiet_distributed()
                        client.cancel(list(futures))
                        raise
                else:
                    for i in pending:
                        rows, failures = run_chunk(spec, [(i, assignments[i], run_dir(i))])
                        for row in rows:
                            store(row)
                        lost.extend(failures)
        except KeyboardInterrupt:
            interrupted = True
            bar.close()
            if log:
                log(f"interrupted: {len(done) + len(ran)} of {spec.runs} runs stored in {table_path}; "
                    "continue with resume=True")
            raise
        finally:
            bar.close()
            _close(None if given is not None else client, cluster, quick=interrupted)
        _finish_table(spec, table_path)
        table = read_table(table_path)
        statistics = summary_statistics(table)
        _write_atomic(out / META_FILE, _meta_text(spec, statistics))
    finally:
        lock.release(remove_created=not started)
    if lost:
        first_index, first_reason = lost[0]
        raise OSError(f"{len(lost)} of {len(pending)} runs could not be stored (run {first_index}: {first_reason}); "
                      f"the other rows are in {table_path}; fix the cause and continue with resume=True")
    return SweepOutcome(out_dir=Path(out_dir), table=table_path, total=spec.runs, ran=tuple(sorted(ran)), reused=len(done),
                        counts=table.status_counts(), executor=executor, wall_s=time.perf_counter() - start,
                        lost=tuple(lost), statistics=statistics, why_serial=note.strip(" ()") if serial else "")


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

    def to_xarray(self):
        """The table as an ``xarray.Dataset``: on the grid's axes for a grid sweep, along ``run`` otherwise.

        A grid sweep's dimensions are its parameters (coordinates their
        values, in spec order); every other column is a variable on that grid
        (``run`` included), missing runs of an unfinished sweep NaN (numbers),
        empty strings, or False with ``<funnel column>_undecided`` True. A
        Monte Carlo sweep gives :meth:`Table.to_xarray`. The canonical spec is
        the attribute ``spec`` (JSON). Needs xarray.
        """
        flat = self.table.to_xarray()
        flat.attrs["spec"] = json.dumps(self.spec, sort_keys=True)
        flat.attrs["case"] = self.case
        if self.kind != "grid":
            return flat
        import xarray as xr

        axes = [tuple(v) for v in self.spec["grid"]]
        shape = [len(a) for a in axes]
        runs = np.asarray(self.table["run"], dtype=int)
        data = {}
        for name, var in flat.data_vars.items():
            if name in self.parameters:
                continue
            values = np.asarray(var.values)
            fill = {"f": np.nan, "b": False, "U": "", "O": ""}.get(values.dtype.kind, np.nan)
            undecided_fill = name.endswith("_undecided")
            full = np.full(math.prod(shape), True if undecided_fill else fill,
                           dtype=values.dtype if values.dtype.kind in "fbUO" else float)
            full[runs] = values
            data[name] = (self.parameters, full.reshape(shape), dict(var.attrs))
        full_run = np.full(math.prod(shape), -1, dtype=np.int64)
        full_run[runs] = runs
        data["run"] = (self.parameters, full_run.reshape(shape), {"long_name": "run index (-1: not run yet)"})
        coords = {name: (name, np.asarray(values), {"long_name": column_label(name)})
                  for name, values in zip(self.parameters, axes)}
        return xr.Dataset(data, coords=coords, attrs=dict(flat.attrs))

    def result(self, index: int):
        """Run ``index``'s result directory ``runs/NNNNNN`` read back (a ``StoredResult``, not simulated again).

        Its ``to_result()``, ``to_xarray()`` and ``to_timeresponse()`` give the
        trajectory; only sweeps run with ``save_runs`` have these directories.
        """
        from vfm_analysis.results import files

        if isinstance(index, bool) or not isinstance(index, (int, np.integer)) or not 0 <= index < _MAX_RUNS:
            raise ValueError(f"index must be a run index (an integer from 0), got {index!r}")
        path = self.path / RUNS_DIR / f"{int(index):06d}"
        if not path.is_dir():
            raise ValueError(f"{path} does not exist: run {index} has no stored result (the sweep was run without "
                             f"save_runs, or the run is not done)")
        return files.load_result(path)


def load(path: str | Path) -> Sweep:
    """Read a sweep directory written by :func:`run` (finished or not).

    Raises
    ------
    ValueError
        One line naming the file, if ``sweep.json`` or ``runs.csv`` is
        missing, damaged or not what :func:`run` writes.
    """
    path = Path(path)
    meta = path / META_FILE
    if not meta.is_file():
        raise ValueError(f"{path} is not a sweep directory: {META_FILE} is missing")
    try:
        spec = json.loads(meta.read_text(encoding="utf-8"))["spec"]
    except OSError as exc:
        raise ValueError(f"cannot read {meta}: {exc.strerror or exc}") from None
    except (ValueError, KeyError, TypeError) as exc:
        raise ValueError(f"{meta} is unreadable: {_one_line(exc)}") from None
    expected = {"case": str, "kind": str, "parameters": list, "grid": list}
    if not isinstance(spec, dict):
        raise ValueError(f"{meta} is damaged: its spec is not a JSON object")
    for key, kind in expected.items():
        if not isinstance(spec.get(key), kind):
            raise ValueError(f"{meta} is damaged: spec.{key} is missing or not a {kind.__name__}")
    if spec["kind"] not in ("grid", "monte_carlo"):
        raise ValueError(f"{meta} is damaged: spec.kind = {spec['kind']!r} is not grid or monte_carlo")
    if spec["kind"] == "grid" and (len(spec["grid"]) != len(spec["parameters"])
                                   or not all(isinstance(v, list) and v for v in spec["grid"])):
        raise ValueError(f"{meta} is damaged: spec.grid does not list values for each parameter")
    return Sweep(path=path, spec=spec, table=read_table(path / TABLE_FILE))
