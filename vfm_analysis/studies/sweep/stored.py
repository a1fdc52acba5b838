"""A sweep folder read back: its canonical spec and its table, as arrays or on the grid's axes.

Examples
--------
>>> import tempfile
>>> from vfm_analysis.studies.sweep import parse_spec, run
>>> spec = parse_spec({"sweep": {"case": "open", "metrics": ["final_errors"]},
...                    "fixed": {"numerics": {"t_end": 0.01}}, "grid": {"plant.M": [0.02, 0.03]}})
>>> folder = run(spec, tempfile.mkdtemp() + "/s", serial=True, progress=False, log=None).out_dir
>>> stored = load(folder)
>>> stored.kind, stored.parameters, stored.grid_array("final_e1")[1].shape
('grid', ('plant.M',), (2,))
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from vfm_analysis.results import strict
from vfm_analysis.studies.sweep.folder import META_FILE, RUNS_DIR, TABLE_FILE
from vfm_analysis.studies.sweep.metrics import column_label
from vfm_analysis.studies.sweep.point import one_line
from vfm_analysis.studies.sweep.spec import MAX_RUNS
from vfm_analysis.studies.sweep.table import Table, read_table

__all__ = ["Sweep", "load"]


@dataclass(frozen=True)
class Sweep:
    """A sweep directory read back: its spec description and its table.

    Parameters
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

        Parameters
        ----------
        column : str
            A column of the table.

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

        Returns
        -------
        xarray.Dataset
            The table's columns on the grid (or along ``run``).
        """
        flat = self.table.to_xarray()
        flat.attrs["spec"] = strict.dumps(self.spec, sort_keys=True)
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

        Parameters
        ----------
        index : int
            The run.

        Returns
        -------
        StoredResult
            The stored run (:func:`vfm_analysis.results.files.load_result`).

        Raises
        ------
        ValueError
            The index is not a run index, or the run has no stored result.
        """
        from vfm_analysis.results import files

        if isinstance(index, bool) or not isinstance(index, (int, np.integer)) or not 0 <= index < MAX_RUNS:
            raise ValueError(f"index must be a run index (an integer from 0), got {index!r}")
        path = self.path / RUNS_DIR / f"{int(index):06d}"
        if not path.is_dir():
            raise ValueError(f"{path} does not exist: run {index} has no stored result (the sweep was run without "
                             f"save_runs, or the run is not done)")
        return files.load_result(path)


def load(path: str | Path) -> Sweep:
    """Read a sweep directory written by :func:`~vfm_analysis.studies.sweep.execution.run` (finished or not).

    Parameters
    ----------
    path : path
        The sweep folder.

    Returns
    -------
    Sweep
        Its canonical spec and table.

    Raises
    ------
    ValueError
        One line naming the file, if ``sweep.json`` or ``runs.csv`` is
        missing, damaged or not what ``run`` writes.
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
        raise ValueError(f"{meta} is unreadable: {one_line(exc)}") from None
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
