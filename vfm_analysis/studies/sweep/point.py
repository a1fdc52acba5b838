"""The run of one point of a sweep: its table row, whatever happens to the simulation.

:func:`run_one` simulates one point and returns its row; :func:`run_chunk`
runs several (what a dask task does) and sets apart the runs that failed for
a reason outside the run (a full disk, memory), which are not rows and are
repeated on resume.

Statuses in the table: those of :class:`~vfm_analysis.SimulationResult`
(``completed``, ``funnel_breach``, ``diverged``, and ``controller_error``
for a user's controller that raised), ``invalid`` (the sampled parameters
were refused with a ValueError) and ``error`` (any other exception of the
run, with its type and message).

Examples
--------
>>> one_line("a\\n  b"), error_line(OSError(28, "No space left on device", "runs/000003"))
('a b', 'runs/000003: No space left on device')
"""

from __future__ import annotations

import math
from collections.abc import Mapping

from vfm_analysis.model.params import Params
from vfm_analysis.studies.sweep.metrics import METRICS
from vfm_analysis.studies.sweep.spec import Spec

__all__ = ["run_one", "run_chunk", "one_line", "error_line"]


def _apply(base: Params, values: Mapping) -> Params:
    groups: dict[str, dict] = {}
    for name, value in values.items():
        table, key = name.split(".")
        groups.setdefault(table, {})[key] = value
    return base.replace(**groups)


def one_line(text) -> str:
    """``text`` (a message, an exception) on one line, its runs of white space made single spaces.

    Parameters
    ----------
    text : object
        What is said; ``str(text)`` is taken.

    Returns
    -------
    str
        The words of ``str(text)`` joined by single spaces.
    """
    return " ".join(str(text).split())


def error_line(exc: BaseException) -> str:
    """One line for an exception, naming the file of an OSError.

    Parameters
    ----------
    exc : BaseException
        What was raised.

    Returns
    -------
    str
        ``FILE: reason`` for an OSError with a reason, else ``Type: first line of the message``.
    """
    if isinstance(exc, OSError) and exc.strerror:
        where = f"{exc.filename}: " if exc.filename is not None else ""
        return one_line(f"{where}{exc.strerror}")
    text = str(exc).strip()
    return one_line(f"{type(exc).__name__}: {text.splitlines()[0]}" if text else type(exc).__name__)


def _empty_row(spec: Spec, index: int, values: Mapping) -> dict:
    """The row before the run: its values, and NaN (None for funnel flags) in every metric column."""
    row = {"run": int(index), "case": spec.case, "status": "", "message": ""}
    row.update(values)
    for name in spec.metrics:
        for col in METRICS[name].columns:
            row[col] = None if col.startswith("funnel_held") else math.nan
    return row


def _add_metrics(spec: Spec, row: dict, result) -> None:
    """The metrics of ``result`` into ``row``; a metric that fails is said in the message, the others kept."""
    problems = []
    for name in spec.metrics:
        try:
            row.update(METRICS[name].compute(result))
        except Exception as exc:  # keep the simulation; say which metric failed
            problems.append(f"{name}: {type(exc).__name__}: {exc}")
    if problems:
        row["message"] = one_line(row["message"] + "; metric failed: " + "; ".join(problems))


def run_one(spec: Spec, index: int, values: Mapping, run_dir: str | None = None) -> dict:
    """Run one point of a sweep and return its table row (a dict by column).

    Never raises for a bad sample or a failed simulation: those are rows with
    status ``invalid`` or ``error`` and the message; metric columns are NaN
    (None, an empty cell, for funnel flags) where there is no simulation.
    Ctrl-C during the run raises KeyboardInterrupt, and a failure of the
    machine (OSError such as a full disk while writing ``run_dir``,
    MemoryError) propagates: no row, the run is repeated on resume.

    Parameters
    ----------
    spec : Spec
        The sweep.
    index : int
        The run's index, from 0.
    values : mapping
        ``{table.key: value}`` of the run (:meth:`Spec.assignments`).
    run_dir : str, optional
        Where to write the run's result directory (``runs/NNNNNN``); none if None.

    Returns
    -------
    dict
        ``{column: value}`` for every column of :meth:`Spec.columns`.
    """
    from vfm_analysis.simulation.simulate import simulate

    row = _empty_row(spec, index, values)
    try:
        params = _apply(spec.base, values)
        result = simulate(spec.case if spec.controller is None else spec.controller, params, progress=False)
    except ValueError as exc:
        row.update(status="invalid", message=one_line(exc))
        return row
    except (OSError, MemoryError):  # the machine's fault, not the run's: no row, repeated on resume
        raise
    except Exception as exc:  # a crash in one run must not end the sweep; the row says what happened
        row.update(status="error", message=one_line(f"{type(exc).__name__}: {exc}"))
        return row
    if result.status == "interrupted":
        raise KeyboardInterrupt
    row.update(status=result.status, message=one_line(result.message))
    _add_metrics(spec, row, result)
    if run_dir is not None:
        from vfm_analysis.results import files

        files.save_result(result, run_dir, argv=["vfm", "sweep", f"run {index}"], force=True)
    return row


def run_chunk(spec: Spec, items: list) -> tuple[list, list]:
    """Run several points: the rows, and the runs that could not be stored.

    A run whose result directory cannot be written (a full disk) or which
    runs out of memory is not a row: it failed for a reason outside the run
    and is repeated on resume.

    Parameters
    ----------
    spec : Spec
        The sweep.
    items : list
        ``[(index, values, run_dir), ...]`` as :func:`run_one` takes them.

    Returns
    -------
    rows : list of dict
        The rows of the runs that could be stored, in the order of ``items``.
    lost : list of (int, str)
        ``(index, reason)`` of the others.
    """
    rows, lost = [], []
    for index, values, run_dir in items:
        try:
            rows.append(run_one(spec, index, values, run_dir))
        except (OSError, MemoryError) as exc:
            lost.append((int(index), error_line(exc)))
    return rows, lost
