"""The sweep table ``runs.csv``: how rows are written, read back and summarised.

Each run is one CSV row: the run index, the case, the status and message of
the run, the parameter values used and the metrics asked for; floats to 12
significant digits, funnel flags ``True``, ``False`` or empty (undecided: the
run stopped before the funnel could be decided). The table holds no
wall-clock times, so it is byte-for-byte reproducible. :func:`read_table`
reads it into a :class:`Table`; :func:`summary_statistics` and
:func:`format_statistics` summarise it.

A run is *failed* unless completed (:data:`FAILED_STATUSES`). The funnel
columns hold ``True`` only for a run that completed inside the funnel,
``False`` once it was crossed, and an empty cell (undecided) for a run that
stopped before it could be decided.

Examples
--------
>>> row_line(("run", "status", "peak_tau", "funnel_held"), {"run": 3, "status": "completed", "peak_tau": 0.1,
...          "funnel_held": None})
'3,completed,0.1,\\n'
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from pathlib import Path

import numpy as np

from vfm_analysis.model.params import _GROUP_CLASSES, _unknown
from vfm_analysis.studies.sweep.metrics import column_label
from vfm_analysis.studies.sweep.spec import parameter_default

__all__ = ["Table", "read_table", "read_rows", "row_line", "summary_statistics", "format_statistics",
           "FAILED_STATUSES"]

#: Statuses of failed runs (every status but ``completed``).
FAILED_STATUSES = ("funnel_breach", "diverged", "controller_error", "invalid", "error")
_SIMULATED = ("completed", "funnel_breach", "diverged", "controller_error")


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
            default = parameter_default(table, key)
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


def row_line(columns, row: Mapping) -> str:
    """One CSV line of the table: ``row``'s values in the order of ``columns``, formatted as the table holds them.

    Parameters
    ----------
    columns : sequence of str
        The table's columns.
    row : mapping
        ``{column: value}``; None is an empty cell (an undecided funnel).

    Returns
    -------
    str
        The line, ending in a newline.
    """
    buffer = io.StringIO()
    csv.writer(buffer, lineterminator="\n").writerow([_format(row[c]) for c in columns])
    return buffer.getvalue()


@dataclass(frozen=True)
class Table:
    """A sweep table read back: one entry per column, one element per row.

    Parameters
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
        """The number of rows of each status.

        Returns
        -------
        dict
            ``{status: number of rows}``.
        """
        names, counts = np.unique(self["status"], return_counts=True)
        return {str(n): int(c) for n, c in zip(names, counts)}

    def funnel_share(self) -> dict:
        """Share of simulated runs (completed, funnel_breach, diverged) whose funnels held.

        Runs with status ``invalid`` or ``error`` are not counted. A funnel
        counts as held only where it is known to have held (a run that
        completed inside it): a run that stopped before deciding (a
        divergence, say) counts as not held, never as held.

        Returns
        -------
        dict
            ``{"e1": f, "e2": f, "e3": f, "all": f}`` in [0, 1]; NaN without any simulated run.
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

        Returns
        -------
        pandas.DataFrame
            One column per table column, undecided funnel flags NaN.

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

        Returns
        -------
        xarray.Dataset
            The columns along ``run``.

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
        """Write the table as Parquet (through :meth:`to_pandas`; needs pyarrow).

        The file is written atomically; an existing file is replaced only with
        ``force``, and a symbolic link, a FIFO or a device never
        (:func:`vfm_analysis.results.files.check_files`).

        Parameters
        ----------
        path : path
            The Parquet file.
        force : bool
            Replace an existing file.

        Returns
        -------
        Path
            ``path``.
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


def read_rows(path: Path, columns: tuple | None) -> tuple[tuple, list[list[str]], bool]:
    """The cells of a table file as text: its header, its complete rows and whether a last line was cut off.

    Parameters
    ----------
    path : Path
        A ``runs.csv``.
    columns : tuple of str or None
        The header expected (an empty file then has it); None: whatever the file's first line is.

    Returns
    -------
    header : tuple of str
        The columns.
    rows : list of list of str
        The complete lines, in file order.
    partial : bool
        Whether the file ends in a cut-off line (left out of ``rows``).

    Raises
    ------
    ValueError
        One line naming the file, for bytes that are not UTF-8, another header or a line with another
        number of fields.
    """
    raw = path.read_bytes()
    partial = bool(raw) and not raw.endswith(b"\n")
    if partial:
        raw = raw[: raw.rfind(b"\n") + 1]
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ValueError(f"{path} is not UTF-8 text (an invalid byte at offset {exc.start}); it is not a sweep "
                         f"table written by vfm sweep") from None
    lines = list(csv.reader(io.StringIO(text)))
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

    Parameters
    ----------
    path : path
        The table.

    Returns
    -------
    Table
        Its columns, typed (int, str, bool, float), read-only.

    Raises
    ------
    ValueError
        If the file is missing, has no header or a malformed line.
    """
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"sweep table {path} does not exist")
    header, rows, _ = read_rows(path, None)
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


#: Significant digits of the statistics in sweep.json (sums of many floats differ in the last digits
#: between machines and orders of summation; ten digits are reproducible).
_STAT_DIGITS = 10


def summary_statistics(table: Table) -> dict:
    """Counts, funnel shares and per-metric statistics of a sweep table (JSON-ready, strict).

    ``metrics`` holds, for every metric column, over the completed runs with
    a finite value: ``n``, ``mean``, ``std`` (population), ``min``,
    ``median`` and ``max``, to 10 significant digits (None where there is no
    value). ``undecided`` counts the rows whose funnel could not be decided.

    Parameters
    ----------
    table : Table
        A sweep table.

    Returns
    -------
    dict
        ``runs``, ``status`` (counts), ``metrics``, and with funnel columns ``funnel_share`` and ``undecided``.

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
    """Lines describing :func:`summary_statistics` (for the command line).

    Parameters
    ----------
    statistics : dict
        What :func:`summary_statistics` returns.

    Returns
    -------
    list of str
        The funnel shares, then one line per metric column.
    """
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
