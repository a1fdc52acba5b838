"""The sweep spec: what is swept, how, and the parameter values of every run.

A :class:`Spec` is built by :func:`~vfm_analysis.studies.sweep.parsing.parse_spec`
(the TOML form is described there): a case (or a user's controller), base
parameters, either a grid of values or distributions sampled with a fixed
seed, and the metrics to record. :meth:`Spec.assignments` gives every run's
values, :meth:`Spec.columns` the table's columns and :meth:`Spec.canonical`
what ``sweep.json`` stores.

Grid runs follow ``itertools.product`` over the parameters in the order of
the spec (the last one varies fastest). Each Monte Carlo run draws from its
own stream, ``numpy.random.default_rng([seed, run])``, the parameters in
spec order, so the same spec and seed give the same table whichever case is
run (Case 2 and Case 3 see the same plants), and changing ``runs`` keeps the
plants of the first runs. Drawn values and ranges (``start, stop, num``) are
rounded to 12 significant digits before they are run, so the CSV states
exactly the values simulated (no ``2.4290000000000003``).

Examples
--------
>>> from vfm_analysis.model.params import paper
>>> spec = Spec(case="open", base=paper(), kind="monte_carlo", parameters=("plant.M",), runs=3, seed=1,
...             distributions=(Distribution("plant.M", "uniform", 0.02, 0.04),), metrics=("final_errors",))
>>> spec.draw(0) == spec.assignments()[0], spec.columns()[4:]
(True, ('plant.M', 'final_e1', 'final_e2', 'final_e3'))
"""

from __future__ import annotations

import itertools
from dataclasses import asdict, dataclass, field, replace

import numpy as np

from vfm_analysis.controllers import laws
from vfm_analysis.model.params import _GROUP_CLASSES, Params, _unknown
from vfm_analysis.studies.sweep.metrics import DEFAULT_METRICS, METRICS, linear_module

__all__ = ["Spec", "Distribution", "SIGNIFICANT_DIGITS", "MAX_RUNS", "parameter_default", "rounded"]

#: Most runs a sweep may have (a grid's points, a Monte Carlo sweep's runs).
MAX_RUNS = 1_000_000
#: Significant digits of drawn and ranged parameter values (what is run is what the table says).
SIGNIFICANT_DIGITS = 12


@dataclass(frozen=True)
class Distribution:
    """A sampling distribution of one parameter (absolute values, SI units).

    Parameters
    ----------
    name : str
        The parameter, ``table.key``.
    kind : str
        ``uniform`` or ``normal``.
    a : float
        The low end (uniform) or the mean (normal), in the parameter's unit.
    b : float
        The high end (uniform) or the standard deviation (normal), in the parameter's unit.
    """

    name: str
    kind: str
    a: float
    b: float

    def sample(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """``n`` draws from ``rng``.

        Parameters
        ----------
        rng : numpy.random.Generator
            The stream drawn from.
        n : int
            Number of draws.

        Returns
        -------
        ndarray
            ``n`` values in the parameter's unit.

        Examples
        --------
        >>> Distribution("plant.M", "uniform", 0.02, 0.04).sample(np.random.default_rng(0), 2).round(4)
        array([0.0327, 0.0254])
        """
        if self.kind == "uniform":
            return rng.uniform(self.a, self.b, n)
        return rng.normal(self.a, self.b, n)


@dataclass(frozen=True)
class Spec:
    """A parsed, validated sweep spec (the TOML form: :mod:`vfm_analysis.studies.sweep.parsing`).

    Parameters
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
                linear_module()

    def with_case(self, case: str) -> Spec:
        """The same sweep for another case (same samples: they do not depend on the case).

        Parameters
        ----------
        case : str
            ``open``, ``pid`` or ``proposed``.

        Returns
        -------
        Spec
            This spec with ``case``, and no user's controller.
        """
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

        Returns
        -------
        Spec
            This spec with ``controller``; its ``case`` is the controller's name.

        Examples
        --------
        >>> from vfm_analysis.studies.sweep import parse_spec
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
        """Column names of the table, in order.

        Returns
        -------
        tuple of str
            ``run``, ``case``, ``status``, ``message``, the parameters, then each metric's columns.
        """
        cols = ["run", "case", "status", "message", *self.parameters]
        for name in self.metrics:
            cols += METRICS[name].columns
        return tuple(cols)

    def assignments(self) -> list[dict]:
        """Parameter values of every run.

        Returns
        -------
        list of dict
            ``[{name: value}, ...]``, indexed by run.
        """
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

        Parameters
        ----------
        index : int
            The run, from 0.

        Returns
        -------
        dict
            ``{name: value}`` in spec order.
        """
        rng = np.random.default_rng([self.seed, int(index)])
        return {d.name: rounded(float(d.sample(rng, 1)[0])) for d in self.distributions}

    def canonical(self) -> dict:
        """JSON-ready description of everything that determines the table.

        A user's controller is described by its name and its type's (or
        function's) qualified name under ``controller``; a paper case has no
        such entry.

        Returns
        -------
        dict
            What ``sweep.json`` stores under ``spec`` (and ``resume`` compares).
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
    [controller], [sensors]) only where they differ from their defaults, so a sweep begun before they existed
    resumes."""
    from vfm_analysis.model.params import Actuators, ControllerModel, Sensors

    described = asdict(base)
    for name, default in (("actuators", Actuators()), ("controller", ControllerModel()), ("sensors", Sensors())):
        if getattr(base, name) == default:
            described.pop(name)
    return described


def rounded(value: float) -> float:
    """``value`` to :data:`SIGNIFICANT_DIGITS` significant digits (0.1 + 0.2 -> 0.3).

    Parameters
    ----------
    value : float
        A drawn or ranged parameter value.

    Returns
    -------
    float
        The value that is run and written to the table.

    Examples
    --------
    >>> rounded(2.4290000000000003), rounded(1 / 3)
    (2.429, 0.333333333333)
    """
    return float(f"{value:.{SIGNIFICANT_DIGITS}g}")


def parameter_default(table: str, key: str):
    """The default value of parameter ``table.key``, which tells its type.

    Parameters
    ----------
    table : str
        A table of the parameter file (``plant``, ``numerics``, ...).
    key : str
        A key of that table.

    Returns
    -------
    object
        The default of the field (None where it has none).

    Examples
    --------
    >>> parameter_default("numerics", "intervals"), parameter_default("numerics", "integrator")
    (10, 'rk4')
    """
    return getattr(_GROUP_CLASSES[table](), key)
