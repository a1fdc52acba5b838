"""What each command writes: the rule by which ``--force`` may replace a folder.

An output folder may be replaced (``--force``) only if every entry in it is
one that the command writing it would write: the patterns of
:data:`WRITTEN`, keyed by the marker file that the command writes last. A
folder holding anything else (a ``thesis.tex``, a ``data/`` folder, a hidden
file of the user's) is refused, and the message names the first foreign
entry, so that ``--force`` never deletes what the package did not write
(the rule of ``git clean`` without ``-x``: only what is known).

The patterns are exact names, or patterns within one folder: a path is
matched component by component, so that ``*`` never crosses ``/``
(``figures/*.png`` is not ``figures/sub/mine.png``, and ``runs/NNNNNN`` is
six digits, not ``runs/000001/notes.txt``). The marker itself must be one
the command wrote (:func:`marker_problem`: a JSON object with the keys it
writes), so that an empty ``{}`` beside a user's files makes nothing
deletable.

Examples
--------
>>> import tempfile, pathlib
>>> d = pathlib.Path(tempfile.mkdtemp())
>>> _ = (d / "summary.json").write_text('{"version": "1", "status": "completed", "case": "open", "params": {}}')
>>> marker_problem(d, "summary.json") is None
True
>>> foreign_entries(d, "summary.json")
[]
>>> _ = (d / "thesis.tex").write_text("a thesis")
>>> foreign_entries(d, "summary.json")
['thesis.tex']
"""

from __future__ import annotations

import fnmatch
from pathlib import Path

__all__ = ["WRITTEN", "COMMANDS", "MARKER_KEYS", "patterns_for", "matches", "foreign_entries", "marker_problem",
           "RUN_LEFTOVERS"]

_RESULT = ("result.npz", "params.toml", "summary.json", "result.nc")
_PAPER_FIGURES = ("fig[0-9][0-9].png",)
_RUN = "runs/" + "[0-9]" * 6  # one run of a sweep: six digits
#: The temporary and replaced siblings of a run (results.files.atomic_directory: ``.NAME.HEX8.tmp``/``.old``),
#: left behind only by a killed sweep: they are the sweep's, so --force and --resume remove them.
_RUN_LEFTOVERS = tuple(f"runs/.{'[0-9]' * 6}.{'[0-9a-f]' * 8}.{kind}" for kind in ("tmp", "old"))

#: Entries (``fnmatch`` patterns on paths relative to the folder, ``/``-separated) that
#: each command writes, keyed by its marker file (written last, it marks the folder complete).
WRITTEN: dict[str, tuple[str, ...]] = {
    # vfm simulate [--plot] [--format netcdf]; one run of a sweep (runs/NNNNNN/)
    "summary.json": _RESULT + _PAPER_FIGURES,
    # vfm figures (fig03.png ... fig18.png); the figure folders of vfm report (paper and linear analysis)
    "figures.json": ("figures.json", "convergence.json", "fig[0-9][0-9].png", "bode_plant.png", "bode_proposed.png",
                     "eigenvalues_clamped.png", "eigenvalues_plant.png", "eigenvalues_pid.png",
                     "eigenvalues_proposed.png", "cross_validation_N[0-9]*.png",
                     "convergence_clamped.png", "convergence_plant.png", "convergence_pid.png",
                     "convergence_proposed.png", "distance.png", "eigen_*_fd.csv", "eigen_*_modal.csv",
                     "distance.csv"),
    # vfm convergence
    "convergence.json": ("convergence.json", "eigen_*_fd.csv", "eigen_*_modal.csv", "distance.csv",
                         "convergence_clamped.png", "convergence_plant.png", "convergence_pid.png",
                         "convergence_proposed.png", "distance.png"),
    # vfm spillover; reports/figures/spillover
    "spillover.json": ("spillover.json", "spillover.csv", "abscissa_vs_modes.png", "eigenvalue_maps.png",
                       "paper_vs_N.png", "residual_energy.png", "critical_damping.png", "convergence_in_N.png",
                       "spillover_physical.json"),
    # vfm hardware
    "hardware.json": ("hardware.json",),
    # vfm sweep (--save-runs adds runs/, --plot adds figures/)
    "sweep.json": ("sweep.json", "runs.csv", ".sweep.lock", "runs", _RUN,
                   *(f"{_RUN}/{name}" for name in _RESULT), *_RUN_LEFTOVERS,
                   *(f"{leftover}/{name}" for leftover in _RUN_LEFTOVERS[:1] for name in _RESULT),
                   f"{_RUN_LEFTOVERS[1]}/{'[0-9]' * 6}",
                   *(f"{_RUN_LEFTOVERS[1]}/{'[0-9]' * 6}/{name}" for name in _RESULT), "figures",
                   "figures/funnel_share.png", "figures/metrics.png", "figures/heatmap_*.png",
                   "figures/metrics_vs_*.png", "figures/histograms.png"),
}

#: Patterns of the leftover temporary siblings of a sweep's runs (see ``_RUN_LEFTOVERS``).
RUN_LEFTOVERS = _RUN_LEFTOVERS

#: Keys that each marker file holds (a JSON object): a marker without them was not written by the package.
MARKER_KEYS: dict[str, tuple[str, ...]] = {
    "summary.json": ("version", "status", "case", "params"),
    "figures.json": ("version", "figures"),
    "convergence.json": ("fd_sizes", "modal_sizes", "eigen"),
    "spillover.json": ("designs", "settings"),
    "hardware.json": ("least_authority", "intervals"),
    "sweep.json": ("version", "spec"),
}

#: Largest marker read [bytes]; the package's markers are far smaller (a sweep's statistics, a run's params).
_MARKER_LIMIT = 16 * 1024 * 1024

#: The command that writes each marker, for messages.
COMMANDS = {
    "summary.json": "vfm simulate",
    "figures.json": "vfm figures",
    "convergence.json": "vfm convergence",
    "spillover.json": "vfm spillover",
    "hardware.json": "vfm hardware",
    "sweep.json": "vfm sweep",
}


def patterns_for(marker: str) -> tuple[str, ...]:
    """The entry patterns of the command whose marker file is ``marker``.

    Parameters
    ----------
    marker : str
        The marker file of a command (``summary.json``, ``sweep.json``, ...:
        the keys of :data:`WRITTEN`).

    Returns
    -------
    tuple of str
        Its entry patterns, ``/``-separated relative paths with ``fnmatch``
        wildcards.

    Raises
    ------
    ValueError
        For a marker no command writes.
    """
    if marker not in WRITTEN:
        raise ValueError(f"no manifest for marker {marker!r}; known: {', '.join(WRITTEN)}")
    return WRITTEN[marker]


def matches(relative: str, patterns) -> bool:
    """Whether the ``/``-separated ``relative`` path matches a pattern component by component (``*`` stays in one).

    Parameters
    ----------
    relative : str
        A path relative to the output folder, ``/``-separated (``runs/000001/result.npz``).
    patterns : iterable of str
        Entry patterns of a manifest (:func:`patterns_for`), ``fnmatch`` patterns per component.

    Returns
    -------
    bool
        True when one pattern has as many components as ``relative`` and each matches.

    Examples
    --------
    >>> matches("runs/000001/result.npz", ["runs/*/result.npz"]), matches("runs/a/b/result.npz", ["runs/*/result.npz"])
    (True, False)
    """
    parts = relative.split("/")
    for pattern in patterns:
        pieces = pattern.split("/")
        if len(pieces) == len(parts) and all(fnmatch.fnmatchcase(a, b) for a, b in zip(parts, pieces)):
            return True
    return False


def marker_problem(folder: str | Path, marker: str) -> str | None:
    """Why ``folder/marker`` is not a marker written by the package, or None if it is.

    A marker is a regular file (not a link) holding a JSON object with the
    keys of :data:`MARKER_KEYS`; ``{}`` or a hand-made file is refused.

    Parameters
    ----------
    folder : str or Path
        The folder holding the marker.
    marker : str
        The marker's file name (a key of :data:`WRITTEN`).

    Returns
    -------
    str or None
        What is wrong with the marker (missing, a link, not JSON, keys
        lacking), or None when it is the package's.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> d = pathlib.Path(tempfile.mkdtemp())
    >>> _ = (d / "sweep.json").write_text("{}")
    >>> marker_problem(d, "sweep.json")
    'sweep.json lacks the keys vfm sweep writes (version, spec)'
    >>> _ = (d / "sweep.json").write_text('{"version": "1", "spec": {}}')
    >>> marker_problem(d, "sweep.json") is None
    True
    """
    import json

    path = Path(folder) / marker
    if path.is_symlink() or not path.is_file():
        return f"{marker} is missing" if not (path.exists() or path.is_symlink()) else f"{marker} is not a regular file"
    try:
        if path.stat().st_size > _MARKER_LIMIT:
            return f"{marker} is larger than any marker the package writes"
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError):
        return f"{marker} is not a JSON file written by the package"
    keys = MARKER_KEYS.get(marker, ())
    if not isinstance(data, dict) or any(k not in data for k in keys):
        return f"{marker} lacks the keys {COMMANDS.get(marker, 'the command')} writes ({', '.join(keys)})"
    return None


def foreign_entries(folder: str | Path, marker: str, *, limit: int = 1) -> list[str]:
    """Entries of ``folder`` (recursively) that the command of ``marker`` does not write.

    Returns at most ``limit`` relative paths (``/``-separated), in sorted
    walk order; empty if the folder may be replaced. Symbolic links are
    never followed (a link is foreign unless its own name matches, and then
    it is removed as a link, not followed).

    Parameters
    ----------
    folder : str or Path
        The folder to be replaced.
    marker : str
        The marker file of the command that wrote it (a key of :data:`WRITTEN`).
    limit : int, optional
        Most entries returned (default 1: the first is enough to refuse).

    Returns
    -------
    list of str
        Relative paths (``/``-separated) of the foreign entries, in sorted walk
        order; empty if the folder may be replaced.
    """
    folder = Path(folder)
    patterns = patterns_for(marker)
    found: list[str] = []

    def walk(directory: Path, prefix: str) -> None:
        """Collect the foreign entries under ``directory`` (names prefixed by ``prefix``), stopping at ``limit``."""
        for entry in sorted(directory.iterdir(), key=lambda p: p.name):
            relative = f"{prefix}{entry.name}"
            if not matches(relative, patterns):
                found.append(relative)
            elif entry.is_dir() and not entry.is_symlink():
                walk(entry, relative + "/")
            if len(found) >= limit:
                return

    walk(folder, "")
    return found[:limit]

