"""Parameter sweeps and Monte Carlo studies of the nonlinear model.

A sweep is many runs of :func:`vfm_analysis.simulation.simulate` for one case, each with
some parameters changed from a base set: either every point of a grid of
values, or ``runs`` samples drawn from distributions with a fixed seed. Each
run becomes one row of a CSV table with the run index, the status and
message of the run, the parameter values used and the metrics asked for.

The package's modules, one concern each; this namespace exports their public API:

* :mod:`~vfm_analysis.studies.sweep.metrics`: what is recorded for every run
  (:data:`METRICS`) and the columns' labels;
* :mod:`~vfm_analysis.studies.sweep.spec`: the :class:`Spec` and the values
  of every run (grid points, or one random stream per Monte Carlo run);
* :mod:`~vfm_analysis.studies.sweep.parsing`: the spec's TOML form and its
  validation (:func:`parse_spec`, :func:`load_spec`);
* :mod:`~vfm_analysis.studies.sweep.point`: the run of one point and its row
  (:func:`run_one`, :func:`run_chunk`);
* :mod:`~vfm_analysis.studies.sweep.table`: ``runs.csv`` written and read
  back (:class:`Table`, :func:`read_table`) and its statistics;
* :mod:`~vfm_analysis.studies.sweep.folder`: the sweep folder, its lock, and
  what ``resume`` and ``force`` find there;
* :mod:`~vfm_analysis.studies.sweep.cluster`: dask (a LocalCluster or a
  scheduler), the workers' warm-up and the size of the tasks;
* :mod:`~vfm_analysis.studies.sweep.execution`: :func:`run`, serially or on
  dask, each row stored as it finishes;
* :mod:`~vfm_analysis.studies.sweep.stored`: a sweep folder read back
  (:class:`Sweep`, :func:`load`).

Output directory: ``sweep.json`` (the canonical spec, checked on
``resume``), ``runs.csv`` (rows appended and flushed as runs finish, sorted
by run index when the sweep completes) and, when asked, ``runs/NNNNNN/``
result directories (:mod:`vfm_analysis.results.files`). The table holds no wall-clock
times, so it is byte-for-byte reproducible, whatever the executor.

Examples
--------
>>> import tempfile
>>> from vfm_analysis.studies import sweep
>>> spec = sweep.parse_spec({
...     "sweep": {"case": "proposed", "metrics": ["funnel_held", "settling_time"]},
...     "fixed": {"numerics": {"t_end": 0.05}},
...     "grid": {"proposed.kp1": [30.0, 40.0]},
... })
>>> spec.kind, spec.runs, spec.columns()[4:]  # doctest: +NORMALIZE_WHITESPACE
('grid', 2, ('proposed.kp1', 'funnel_held', 'funnel_held_e1', 'funnel_held_e2', 'funnel_held_e3',
 'settling_e1', 'settling_e2', 'settling_e3'))
>>> out = sweep.run(spec, tempfile.mkdtemp() + "/s", serial=True, progress=False, log=None)
>>> table = sweep.read_table(out.table)
>>> table["proposed.kp1"].tolist(), table["status"].tolist(), bool(table["funnel_held"].all())
([30.0, 40.0], ['completed', 'completed'], True)
"""

from vfm_analysis.studies.sweep.cluster import (
    STARTUP_S,
    check_scheduler_address,
    estimated_seconds,
    max_local_workers,
    warm_up,
)
from vfm_analysis.studies.sweep.execution import SweepOutcome, run
from vfm_analysis.studies.sweep.folder import LOCK_FILE, META_FILE, RUNS_DIR, TABLE_FILE
from vfm_analysis.studies.sweep.metrics import DEFAULT_METRICS, METRICS, Metric, column_label, settling_times
from vfm_analysis.studies.sweep.parsing import load_spec, parse_spec
from vfm_analysis.studies.sweep.point import run_chunk, run_one
from vfm_analysis.studies.sweep.spec import SIGNIFICANT_DIGITS, Distribution, Spec
from vfm_analysis.studies.sweep.stored import Sweep, load
from vfm_analysis.studies.sweep.table import FAILED_STATUSES, Table, format_statistics, read_table, summary_statistics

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
    "RUNS_DIR",
    "LOCK_FILE",
    "SIGNIFICANT_DIGITS",
    "STARTUP_S",
    "estimated_seconds",
    "max_local_workers",
    "run_chunk",
    "summary_statistics",
    "format_statistics",
    "warm_up",
    "check_scheduler_address",
]
