"""Simulation results on disk: ``result.npz``, ``summary.json``, ``params.toml``.

A result directory holds

* ``result.npz`` -- the arrays of :meth:`SimulationResult.arrays` under the
  names of :data:`RESULT_ARRAYS` (w, w_t and v of shape (len(t), len(x));
  w_L = w[:, -1], the tip deflection; files written before it was stored
  are still read, w_L then taken from w);
* ``summary.json`` -- :meth:`SimulationResult.summary` plus the package
  version, the full parameter set of the run (nested tables), the sample
  rate and the command line;
* ``params.toml`` -- the parameter set of the run with its resolved
  numerics (intervals, dt, t_end, sample_rate), so that loading it and
  simulating again reproduces the arrays bit for bit.

Directories are written atomically (:func:`atomic_directory`): everything goes
into a temporary sibling, which is renamed into place at the end, so a result
directory is either complete or absent. An existing directory is replaced only
on request (``force``) and only if it was written by this package (it holds
the marker file, ``summary.json`` for results). A destination whose folder
cannot be written is refused before anything is computed, and a failing
write (a full disk) leaves nothing behind and names the file it was writing.
:func:`load_result` checks every file, so that a truncated or mixed-up
directory is refused in one line instead of giving wrong numbers.

Examples
--------
>>> import tempfile, pathlib
>>> from vfm_analysis import simulate, paper
>>> from vfm_analysis.results.files import save_result, load_result, run_params
>>> res = simulate("proposed", paper(), t_end=0.01)
>>> out = pathlib.Path(tempfile.mkdtemp()) / "run"
>>> _ = save_result(res, out, argv=["vfm", "simulate"])
>>> stored = load_result(out)
>>> type(stored).__name__, stored.status, bool((stored.w == res.w).all()), stored.summary() == res.summary()
('SimulationResult', 'completed', True, True)
>>> stored.params == run_params(res)
True
"""

from __future__ import annotations

import json
import os
import secrets
import shutil
import tempfile
import zipfile
import zlib
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import asdict
from pathlib import Path

import numpy as np

from vfm_analysis.model.params import Params, from_dict, to_toml
from vfm_analysis.model.params import load as load_params
from vfm_analysis.results.strict import clean, json_text
from vfm_analysis.simulation.actuation import RECORD_ARRAYS, VOLTAGE_RECORD_ARRAYS

__all__ = [
    "save_params",
    "RESULT_ARRAYS",
    "RESULT_FILES",
    "atomic_directory",
    "check_destination",
    "check_writable_parent",
    "resolve_output",
    "refuse_links",
    "open_nofollow",
    "strict_summary",
    "write_text_atomic",
    "check_files",
    "write_files_atomic",
    "run_params",
    "write_result_files",
    "write_netcdf",
    "save_result",
    "load_result",
]

#: Names (and order) of the arrays in ``result.npz``.
RESULT_ARRAYS = (
    "t", "x", "theta", "theta_t", "r", "r_t", "w", "w_t", "w_L", "tau", "u_m", "u_L", "v",
    "e1", "e2", "e3", "lambda1", "lambda2", "lambda3", "energy", "lyapunov", "dissipated",
)

#: The arrays of older files, still read: before ``dissipated`` (damping did not exist then, so it
#: is 0) and, before that, before ``w_L`` (= ``w[:, -1]``) was stored.
_RESULT_ARRAYS_V2 = tuple(name for name in RESULT_ARRAYS if name != "dissipated")
_RESULT_ARRAYS_V1 = tuple(name for name in _RESULT_ARRAYS_V2 if name != "w_L")

#: The arrays that may follow :data:`RESULT_ARRAYS`: a run's actuation record (``[actuators]`` limits or
#: delays), its point inputs alone or with the voltage (:meth:`ActuatorRecord.arrays`).
ACTUATION_LAYOUTS = (RECORD_ARRAYS, RECORD_ARRAYS + VOLTAGE_RECORD_ARRAYS)

#: Files of a result directory; ``summary.json`` is written last and marks it complete.
RESULT_FILES = ("result.npz", "params.toml", "summary.json")


# ----------------------------------------------------------- atomic writes

#: Environment variable through which the ``vfm`` command learns of the temporary files and folders
#: its writes create (``"PID:FD"``: the process that reports and the pipe it writes to), so that the
#: command's supervisor removes them if it has to end the process (see ``vfm_analysis.cli._supervisor``).
TEMPORARY_FD_ENV = "VFM_TEMPORARY_FD"


def _report_temporary(kind: str, path) -> None:
    """Tell the supervising ``vfm`` process of a temporary ``path`` made (``+``; ``?``: a folder made for a
    write, removed only if empty) or gone (``-``). Nothing happens outside a supervised command, and
    only the process the supervisor started reports (a forked worker does not hold its pipe)."""
    target = os.environ.get(TEMPORARY_FD_ENV)
    if not target:
        return
    pid, _, fd = target.partition(":")
    if pid != str(os.getpid()):
        return
    line = os.fsencode(f"{kind}{os.fspath(path)}") + b"\n"
    if b"\n" in line[:-1] or len(line) > 4096:  # one atomic pipe write per line; such a name is not tracked
        return
    try:
        os.write(int(fd), line)
    except OSError:  # the supervisor is gone: nothing to tell
        pass



def resolve_output(path: str | Path) -> Path:
    """The absolute path an output named ``path`` is written at: its folder resolved, its own name kept.

    Resolved once, before any check, so that the check and the write see
    the same path: ``nothere/../keep`` is ``keep`` (not a missing folder),
    ``nothere/..`` and ``.`` are the working directory, and ``link/../keep``
    is where the kernel would put it (the link followed). The last
    component is not followed: a destination that is itself a symbolic link
    is seen as a link (and refused by the checks).

    Parameters
    ----------
    path : str or Path
        The output as the user named it.

    Returns
    -------
    Path
        The absolute path: the folder resolved, the last component kept.

    Examples
    --------
    >>> import os, tempfile, pathlib
    >>> base = pathlib.Path(tempfile.mkdtemp()).resolve()
    >>> resolve_output(base / "nothere" / ".." / "keep") == base / "keep"
    True
    >>> resolve_output(base / "nothere" / "..") == base
    True
    """
    p = Path(path)
    if p.name in ("", ".."):  # ".", "/", "a/..": a folder with no name of its own
        return Path(os.path.realpath(p))
    return Path(os.path.realpath(p.parent)) / p.name


def check_destination(out_dir: str | Path, *, force: bool = False, marker: str = "summary.json") -> Path:
    """Refuse an output directory that exists (unless ``force``), is not ours, or cannot be created.

    Parameters
    ----------
    out_dir : path
        The directory to be written.
    force : bool
        Allow replacing an existing directory written by this package.
    marker : str
        File that the command writes last (``summary.json`` for results): an
        existing directory may be replaced only if it holds it and nothing
        but the entries of the command's manifest
        (:data:`vfm_analysis.results.manifest.WRITTEN`); an empty directory
        may always be replaced with ``force``.

    Returns
    -------
    Path
        ``out_dir`` resolved (:func:`resolve_output`): the path that was
        checked, and the one to write.

    Raises
    ------
    ValueError
        If ``out_dir`` exists and may not be replaced (the message names the
        first foreign entry), is the working directory or one of its
        parents, or its nearest existing parent is not a writable directory
        (checked before any long computation, so that a read-only folder is
        refused at once).

    Examples
    --------
    >>> import tempfile, pathlib
    >>> base = pathlib.Path(tempfile.mkdtemp())
    >>> check_destination(base / "new" / "run") == resolve_output(base / "new" / "run")
    True
    >>> _ = (base / "file").write_text("x")
    >>> check_destination(base / "file" / "run")
    Traceback (most recent call last):
    ...
    ValueError: cannot create ...: ... is not a directory
    """
    from vfm_analysis.results.manifest import COMMANDS, foreign_entries, marker_problem

    given = Path(out_dir)
    out = resolve_output(given)
    if out.exists() or out.is_symlink():
        if out.is_symlink() or not out.is_dir():
            raise ValueError(f"output path {_shown(given, out)} exists and is not a directory; refusing to replace it")
        if not force:
            raise ValueError(f"output directory {_shown(given, out)} already exists; pass force=True to replace it")
        here = Path.cwd().resolve()
        if out == here or out in here.parents:
            raise ValueError(f"output directory {_shown(given, out)} is the working directory or one of its parents; "
                             f"refusing to replace it even with force=True (choose a new folder)")
        if any(out.iterdir()):
            if not (out / marker).is_file():
                raise ValueError(f"output directory {_shown(given, out)} is not empty and has no {marker}; refusing to "
                                 f"replace it even with force=True")
            foreign = foreign_entries(out, marker)
            if foreign:
                raise ValueError(f"output directory {_shown(given, out)} holds {foreign[0]}, which "
                                 f"{COMMANDS.get(marker, 'this command')} does not write; refusing to replace "
                                 f"it even with force=True (move it away or choose another folder)")
            problem = marker_problem(out, marker)
            if problem:
                raise ValueError(f"output directory {_shown(given, out)} was not written by "
                                 f"{COMMANDS.get(marker, 'this command')}: {problem}; refusing to replace it even "
                                 f"with force=True")
    check_writable_parent(out)
    return out


def refuse_links(root: str | Path, what: str = "the output folder") -> None:
    """Refuse a folder the package writes into that holds a symbolic link anywhere below it.

    Everything under an output folder is the package's own (a sweep's
    table, its ``runs/`` and ``figures/``, the reports' folders): a link
    there would send a write outside it, so it is refused, naming the link,
    as ``rsync`` and ``git`` refuse to write through links they did not
    create. ``root`` itself may be reached through links (the user chose it).

    Parameters
    ----------
    root : str or Path
        The output folder (nothing is checked if it is not a directory).
    what : str, optional
        How the message names the folder (default ``the output folder``).

    Raises
    ------
    ValueError
        Naming the first symbolic link found, in sorted walk order.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> d = pathlib.Path(tempfile.mkdtemp())
    >>> (d / "runs").symlink_to(tempfile.mkdtemp())
    >>> refuse_links(d)
    Traceback (most recent call last):
    ...
    ValueError: .../runs in the output folder is a symbolic link; refusing to write through it (remove the link)
    """
    root = Path(root)
    if not root.is_dir() or root.is_symlink():
        return
    for directory, dirs, files in os.walk(root, followlinks=False):
        for name in sorted(dirs) + sorted(files):
            path = Path(directory) / name
            if path.is_symlink():
                raise ValueError(f"{path} in {what} is a symbolic link; refusing to write through it (remove the link)")


def open_nofollow(path: str | Path, mode: str = "a"):
    """``open(path, mode)`` (text, UTF-8, no newline translation) that refuses a symbolic link (``O_NOFOLLOW``).

    ``mode`` is ``"a"`` (append, create), ``"w"`` (truncate, create) or
    ``"r+b"`` (update an existing file, binary). A link raises a ValueError naming it.

    Parameters
    ----------
    path : str or Path
        The file.
    mode : {"a", "w", "r+b"}, optional
        Append (the default), truncate or update in place.

    Returns
    -------
    file object
        The open file (text, UTF-8, for ``a`` and ``w``; binary for ``r+b``).

    Raises
    ------
    ValueError
        If ``path`` is a symbolic link or ``mode`` is not allowed.
    """
    if mode not in ("a", "w", "r+b"):
        raise ValueError(f"mode must be 'a', 'w' or 'r+b', got {mode!r}")

    def opener(name, flags):
        """``os.open`` that fails on a link in the last component (ELOOP)."""
        return os.open(name, flags | getattr(os, "O_NOFOLLOW", 0), 0o666)

    try:
        if mode == "r+b":
            return open(path, mode, opener=opener)
        return open(path, mode, encoding="utf-8", newline="", opener=opener)
    except OSError as exc:
        if Path(path).is_symlink():
            raise ValueError(f"{path} is a symbolic link; refusing to write through it (remove the link)") from None
        if exc.filename is None and exc.errno is not None and exc.strerror is not None:
            raise OSError(exc.errno, exc.strerror, os.fspath(path)) from None
        raise


def _shown(given: Path, resolved: Path) -> str:
    """The path as the user gave it, with where it resolves to when that differs (``a/../b (= /x/b)``)."""
    if ".." not in given.parts:
        return str(given)
    return f"{given} (= {resolved})"


def check_writable_parent(path: str | Path) -> Path:
    """The nearest existing ancestor of ``path``; a ValueError unless it is a writable directory.

    New files and directories are made next to ``path`` (a temporary sibling
    renamed into place), so this is where write permission is needed.

    Parameters
    ----------
    path : str or Path
        The file or folder to be created.

    Returns
    -------
    Path
        Its nearest existing ancestor.

    Raises
    ------
    ValueError
        If that ancestor is not a directory or is not writable.
    """
    path = Path(path)
    parent = path.absolute().parent
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    if not parent.is_dir():
        raise ValueError(f"cannot create {path}: {parent} is not a directory")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise ValueError(f"cannot create {path}: the folder {parent} is not writable (read-only)")
    return parent


def _relocated(exc: OSError, tmp: Path, out: Path) -> OSError:
    """The same OSError naming the final path instead of the temporary directory."""
    def move(name):
        if name is None:
            return None
        text = os.fspath(name)
        return text.replace(os.fspath(tmp), os.fspath(out), 1) if text.startswith(os.fspath(tmp)) else text

    if exc.errno is None or exc.strerror is None:
        return exc
    return OSError(exc.errno, exc.strerror, move(exc.filename), None, move(exc.filename2))


@contextmanager
def atomic_directory(out_dir: str | Path, *, force: bool = False, marker: str = "summary.json") -> Iterator[Path]:
    """Context manager yielding a temporary sibling directory renamed to ``out_dir`` on success.

    On any exception (including Ctrl-C) the temporary directory, and any
    parent folder made for it, is removed and ``out_dir`` is left as it
    was; an OSError then names the final path, not the temporary one. With ``force`` an existing directory (see
    :func:`check_destination`) is replaced: it is renamed aside, the new one
    renamed into place, then the old one deleted.

    Parameters
    ----------
    out_dir : str or Path
        The directory to write.
    force : bool, optional
        Replace an existing directory written by this package (default False).
    marker : str, optional
        The file the command writes last, which marks a directory as its own
        (default ``summary.json``; see :func:`check_destination`).

    Yields
    ------
    Path
        The temporary directory to write into.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> out = pathlib.Path(tempfile.mkdtemp()) / "d"
    >>> with atomic_directory(out, marker="a.txt") as tmp:
    ...     _ = (tmp / "a.txt").write_text("hello")
    ...     out.exists()
    False
    >>> sorted(p.name for p in out.iterdir())
    ['a.txt']
    """
    out = check_destination(out_dir, force=force, marker=marker)  # resolved once: the path checked is the one written
    created = [p for p in reversed(out.parents) if not p.exists()]  # outermost first
    for folder in created:
        _report_temporary("?", folder)
    out.parent.mkdir(parents=True, exist_ok=True)
    try:
        tmp = _fresh_sibling(out, "tmp")
    except BaseException:
        _remove_empty(created)
        raise
    try:
        yield tmp
        # Checked again: the directory may have appeared while we were computing.
        check_destination(out, force=force, marker=marker)
        if out.exists():
            old = _fresh_sibling(out, "old")
            os.rename(out, old / out.name)
            try:
                os.rename(tmp, out)
            except BaseException:
                os.rename(old / out.name, out)
                raise
            _remove_written(old, out.name, marker)
        else:
            os.rename(tmp, out)
    except OSError as exc:
        shutil.rmtree(tmp, ignore_errors=True)
        _remove_empty(created)
        moved = _relocated(exc, tmp, out)
        if moved is exc:
            raise
        raise moved from exc
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        _remove_empty(created)
        raise
    finally:
        _report_temporary("-", tmp)
        for folder in created:
            _report_temporary("-", folder)


def _remove_written(old: Path, name: str, marker: str) -> None:
    """Delete the replaced directory (moved to ``old/name``): only the entries the manifest names.

    Anything else (a file that appeared after the check) is kept: the
    directory holding it is left in place and named in a warning.
    """
    import warnings

    from vfm_analysis.results.manifest import matches, patterns_for

    patterns = patterns_for(marker)
    root = old / name
    for directory, dirs, files in os.walk(root, topdown=False):
        base = Path(directory)
        for entry in files + [d for d in dirs if (base / d).is_symlink()]:
            path = base / entry
            if matches(path.relative_to(root).as_posix(), patterns):
                path.unlink(missing_ok=True)
        for entry in dirs:
            try:
                (base / entry).rmdir()
            except OSError:
                pass
    for folder in (root, old):
        try:
            folder.rmdir()
        except OSError:
            warnings.warn(f"kept {old}: it holds files that were not written by this package", stacklevel=3)
            return


def _remove_empty(folders) -> None:
    """Remove the folders made for a write that failed, innermost first, if still empty."""
    for folder in reversed(folders):
        try:
            folder.rmdir()
        except OSError:  # not empty (someone else wrote there) or already gone
            return


def _fresh_sibling(out: Path, kind: str) -> Path:
    """A new hidden directory next to ``out`` (mkdir, so the umask applies, unlike mkdtemp's 0700)."""
    for _ in range(100):
        candidate = out.parent / f".{out.name}.{secrets.token_hex(4)}.{kind}"
        try:
            candidate.mkdir()
        except FileExistsError:
            continue
        except OSError as exc:  # a read-only or full folder: name the folder, not the hidden name
            raise OSError(exc.errno, f"cannot create a directory in {out.parent}: {exc.strerror}") from exc
        if kind == "tmp":  # an "old" sibling holds the replaced result: never removed by the supervisor
            _report_temporary("+", candidate)
        return candidate
    raise OSError(f"cannot create a temporary directory next to {out}")


@contextmanager
def atomic_file(path: str | Path) -> Iterator[Path]:
    """Yield a temporary sibling of ``path``; on success it replaces ``path`` in one step.

    Whatever is written to the yielded path (text, an image, an archive)
    appears at ``path`` only complete; on any error the temporary file is
    removed and ``path`` is left as it was. The file gets the permissions the
    umask gives a new file (``mkstemp`` alone would make it private).

    Parameters
    ----------
    path : str or Path
        The file to write (its folder exists).

    Yields
    ------
    Path
        The temporary file to write.
    """
    path = Path(path)
    fd, name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp" + path.suffix, dir=path.parent)
    os.close(fd)
    _report_temporary("+", name)
    umask = os.umask(0)
    os.umask(umask)
    try:
        yield Path(name)
        os.chmod(name, 0o666 & ~umask)
        os.replace(name, path)
    except OSError as exc:
        Path(name).unlink(missing_ok=True)
        if exc.errno is None or exc.strerror is None:
            raise
        raise OSError(exc.errno, exc.strerror, os.fspath(path)) from exc
    except BaseException:
        Path(name).unlink(missing_ok=True)
        raise
    finally:
        _report_temporary("-", name)


def check_files(paths, *, force: bool = False) -> list[Path]:
    """Refuse output files that exist (unless ``force``), are not regular files, or whose folder cannot be written.

    Checked before any computation, so that an unwritable destination is
    found at once. Each path is resolved once (:func:`resolve_output`) and
    the resolved paths are returned: write those, so that the path checked
    is the path written. Even with ``force``, only a regular file is
    replaced: a directory, a symbolic link (dangling or not), a FIFO, a
    socket or a device node is refused, naming it.

    Parameters
    ----------
    paths : iterable of str or Path
        The output files.
    force : bool, optional
        Allow replacing existing regular files (default False).

    Returns
    -------
    list of Path
        The paths resolved once (:func:`resolve_output`), in the order given.

    Raises
    ------
    ValueError
        Naming the first path that may not be written, and why.
    """
    resolved = []
    for given in map(Path, paths):
        path = resolve_output(given)
        shown = _shown(given, path)
        if path.is_symlink():
            raise ValueError(f"output file {shown} is a symbolic link; refusing to write through it or replace it "
                             f"(remove the link or choose another name)")
        if path.is_dir():
            raise ValueError(f"output file {shown} is a directory")
        if path.exists():
            if not path.is_file():
                raise ValueError(f"output file {shown} exists and is not a regular file (a device, FIFO or socket); "
                                 f"refusing to replace it even with --force")
            if not force:
                raise ValueError(f"output file {shown} already exists; pass --force to replace it")
        if path.parent.exists() and not path.parent.is_dir():
            raise ValueError(f"cannot create {shown}: {path.parent} is not a directory")
        check_writable_parent(path)
        resolved.append(path)
    return resolved


def write_files_atomic(writers: dict, *, force: bool = False) -> list[Path]:
    """Write several files as one unit: each to a temporary sibling, then all moved into place.

    ``writers`` maps each path to ``write(tmp_path)``. Nothing appears until
    every file is complete: a failure or an interruption while writing
    (a full disk, Ctrl-C, SIGTERM) removes the temporary files and leaves
    every destination as it was. The final renames follow one another
    without any computation in between.

    Parameters
    ----------
    writers : dict of path to callable
        ``{path: write(tmp_path)}``: each callable writes its file's content to
        the temporary path it is given.
    force : bool, optional
        Replace existing regular files (default False; see :func:`check_files`).

    Returns
    -------
    list of Path
        The paths as given, in the order of ``writers``.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> d = pathlib.Path(tempfile.mkdtemp())
    >>> [p.name for p in write_files_atomic({d / "a.txt": lambda p: p.write_text("a"),
    ...                                      d / "b.txt": lambda p: p.write_text("b")})]
    ['a.txt', 'b.txt']
    """
    given = list(map(Path, writers))
    paths = check_files(given, force=force)  # resolved once: the paths checked are the paths written
    umask = os.umask(0)
    os.umask(umask)
    created = []  # folders made for the files, outermost first: removed again (if empty) when the write fails
    for path in paths:
        new = [p for p in (*reversed(path.parents),) if not p.exists() and p not in created]
        for folder in new:
            _report_temporary("?", folder)
        created += new
        path.parent.mkdir(parents=True, exist_ok=True)
    temporary: dict[Path, str] = {}
    made: list[str] = []  # every temporary name, reported gone at the end
    current = None
    try:
        for path, write in zip(paths, writers.values()):
            current = path
            fd, name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp" + path.suffix, dir=path.parent)
            os.close(fd)
            temporary[path] = name
            made.append(name)
            _report_temporary("+", name)
            write(Path(name))
            os.chmod(name, 0o666 & ~umask)
        check_files(paths, force=force)  # again: a file may have appeared while we were computing
        for path in paths:
            current = path
            os.replace(temporary.pop(path), path)
    except OSError as exc:
        for name in temporary.values():
            Path(name).unlink(missing_ok=True)
        _remove_empty(created)
        if exc.errno is None or exc.strerror is None:
            raise
        raise OSError(exc.errno, exc.strerror, os.fspath(current)) from exc
    except BaseException:
        for name in temporary.values():
            Path(name).unlink(missing_ok=True)
        _remove_empty(created)
        raise
    finally:
        for name in (*made, *created):
            _report_temporary("-", name)
    return given


def write_text_atomic(path: str | Path, text: str, *, force: bool = True) -> Path:
    """Write a text file through a temporary sibling and :func:`os.replace`.

    Returns ``path`` as given; the file written is ``path`` resolved once
    (:func:`resolve_output`), the path that was checked.

    Parameters
    ----------
    path : str or Path
        The file.
    text : str
        Its content, written as UTF-8 without newline translation.
    force : bool, optional
        Replace an existing regular file (default True).

    Returns
    -------
    Path
        ``path`` as given.

    Raises
    ------
    ValueError
        If ``path`` exists and ``force`` is false, or is not a regular file
        (a directory, a symbolic link, a FIFO, a device: see :func:`check_files`).
    """
    given = Path(path)
    (path,) = check_files([given], force=force)
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_file(path) as tmp:
        # newline="" keeps the text as given (CSV rows end in \r\n by the csv module's choice).
        tmp.write_text(text, encoding="utf-8", newline="")
    return given


# ----------------------------------------------------------- result files


def run_params(result, sample_rate: float | None = None) -> Params:
    """The parameters of a run with its numerics resolved (intervals, dt, t_end, sample_rate).

    Simulating these parameters again repeats the run step for step. The
    sample rate is the requested one (``params.numerics.sample_rate`` unless
    given) when it yields the run's sampling interval with the run's dt, else
    the rate 1/(every dt) actually used.

    Parameters
    ----------
    result : SimulationResult
        The run.
    sample_rate : float, optional
        The requested output rate [Hz] (default ``result.params.numerics.sample_rate``).

    Returns
    -------
    Params
        ``result.params`` with ``numerics`` resolved: the run's intervals, dt,
        simulated time and sample rate.
    """
    p = result.params
    rate = p.numerics.sample_rate if sample_rate is None else float(sample_rate)
    every = _sample_every(result)
    if max(1, int(round(1.0 / (rate * result.dt)))) != every:
        rate = 1.0 / (every * result.dt)
    return p.replace(numerics={
        "intervals": int(result.intervals),
        "dt": float(result.dt),
        "t_end": _run_t_end(result),
        "sample_rate": float(rate),
    })


def _run_t_end(result) -> float:
    """The simulated time of the run [s].

    ``simulate(..., t_end=...)`` does not write its keyword into
    ``result.params``; a completed run's step count tells the truth. The
    configured value is kept when it gives the same step count with the run's
    dt (it is the rounder number); a run that stopped early keeps it.
    """
    configured = float(result.params.numerics.t_end)
    if result.status != "completed":
        return configured
    exact = float(result.steps * result.dt)
    # simulate() keeps dt when t_end / dt rounds to a step count within 1e-9 relative; so does a
    # shortest decimal of steps * dt (0.03, not 0.030000000000000002).
    for candidate in (configured, float(f"{exact:.12g}")):
        n = int(round(candidate / result.dt))
        if n == result.steps and abs(n * result.dt - candidate) <= 1e-9 * max(1.0, candidate):
            return candidate
    return exact


def _sample_every(result) -> int:
    if result.t.size >= 2:
        return max(1, int(round((result.t[1] - result.t[0]) / result.dt)))
    # A single sample: the run stopped before the first output; any consistent rate will do.
    return max(1, int(round(1.0 / (result.params.numerics.sample_rate * result.dt))))


def write_result_files(result, directory: str | Path, *, argv: Sequence[str] | None = None,
                       sample_rate: float | None = None) -> dict:
    """Write ``result.npz``, ``params.toml`` and ``summary.json`` into an existing directory.

    Not atomic by itself; use :func:`save_result` or :func:`atomic_directory`.
    Returns the summary written.

    Parameters
    ----------
    result : SimulationResult
        The run.
    directory : str or Path
        An existing (temporary) directory.
    argv : sequence of str, optional
        The command line to record.
    sample_rate : float, optional
        The requested output rate [Hz] (default the one in ``result.params``).

    Returns
    -------
    dict
        The summary written to ``summary.json``.
    """
    directory = Path(directory)
    params = run_params(result, sample_rate)
    arrays = result.arrays()
    names = tuple(arrays)
    if names[: len(RESULT_ARRAYS)] != RESULT_ARRAYS or (names[len(RESULT_ARRAYS):] and names[len(RESULT_ARRAYS):]
                                                           not in ACTUATION_LAYOUTS):
        raise ValueError(f"result arrays {tuple(arrays)} differ from the file format {RESULT_ARRAYS}")
    from vfm_analysis._version import __version__  # here, not at import time: the package may still be initialising

    summary = result.summary()
    summary.update({
        "t_end": params.numerics.t_end,
        "version": __version__,
        "argv": list(argv) if argv is not None else None,
        "cwd": os.getcwd(),  # relative paths of argv are relative to it
        "params": asdict(params),
    })
    summary = strict_summary(summary)
    # Every digit: dt and t_last read back exactly (load_result checks them). Before any file: a failure
    # leaves nothing.
    text = json_text(summary, digits=None)
    with _naming(directory / "result.npz"):
        with open(directory / "result.npz", "wb") as handle:
            np.savez(handle, **arrays)
    with _naming(directory / "params.toml"):
        (directory / "params.toml").write_text(to_toml(params), encoding="utf-8")
    with _naming(directory / "summary.json"):  # last: it marks the directory complete
        (directory / "summary.json").write_text(text, encoding="utf-8")
    return summary


def write_netcdf(result, path: str | Path) -> Path:
    """Write ``result.to_xarray()`` as NetCDF-4 to ``path`` (inside a temporary result directory).

    The file is encoded in memory first and then written by one plain
    ``write``: a full disk then fails in this call with an OSError naming
    ``path`` (the HDF5 library, writing by itself, crashed the process or
    left a partial file with pages of tracebacks). Call it inside
    :func:`atomic_directory`, which removes the partial directory.

    Parameters
    ----------
    result : SimulationResult
        The run.
    path : str or Path
        The file to write.

    Returns
    -------
    Path
        ``path``.
    """
    import importlib.util

    path = Path(path)
    engine = "h5netcdf" if importlib.util.find_spec("h5netcdf") is not None else "netcdf4"
    data = result.to_xarray().to_netcdf(engine=engine)  # bytes in memory: no HDF5 I/O on the disk
    with _naming(path):
        with open(path, "wb") as handle:
            handle.write(bytes(data))
    return path


def strict_summary(summary: dict) -> dict:
    """``summary`` with non-finite numbers as null and ``null_values`` saying which and why.

    A diverged run has infinite or NaN errors and inputs; JSON has no such
    numbers, so they are written as ``null`` and listed in ``null_values``
    (``{"final_errors.e1": "non-finite: the run diverged ..."}``).

    Parameters
    ----------
    summary : dict
        A summary (:meth:`SimulationResult.summary` and what is added to it).

    Returns
    -------
    dict
        A copy in plain Python types, non-finite numbers as None.
    """
    cleaned, nulls = clean(summary)
    if nulls:
        why = f"non-finite value (status {summary.get('status')}: {summary.get('message')})"
        cleaned["null_values"] = {path: why for path in nulls}
    return cleaned


@contextmanager
def _naming(path: Path) -> Iterator[None]:
    """Make an OSError raised while writing ``path`` name it (a failing write often names nothing)."""
    try:
        yield
    except OSError as exc:
        if exc.filename is not None or exc.errno is None or exc.strerror is None:
            raise
        raise OSError(exc.errno, exc.strerror, os.fspath(path)) from exc


def save_result(result, out_dir: str | Path, *, argv: Sequence[str] | None = None, force: bool = False,
                sample_rate: float | None = None) -> Path:
    """Write a result directory atomically; returns its path.

    Parameters
    ----------
    result : SimulationResult
        The run (complete or partial: its ``status`` goes into summary.json).
    out_dir : path
        Directory to create.
    argv : sequence of str, optional
        Command line to record.
    force : bool
        Replace an existing result directory.
    sample_rate : float, optional
        The requested output rate [Hz] (default: the one in ``result.params``).

    Returns
    -------
    Path
        ``out_dir``.
    """
    with atomic_directory(out_dir, force=force) as tmp:
        write_result_files(result, tmp, argv=argv, sample_rate=sample_rate)
    return Path(out_dir)


def load_result(path: str | Path):
    """Read a result directory written by :func:`save_result`: the run as a ``SimulationResult``.

    ``SimulationResult.load(path)`` is the same call as a method. Every file
    is checked, so that a damaged directory (a truncated copy, a hand-edited
    file) is refused instead of giving wrong numbers: the arrays must be
    those of :data:`RESULT_ARRAYS` (or of an older format: before ``w_L``, then
    taken from ``w``, or before ``dissipated``, then 0) with consistent
    shapes, the summary valid JSON with a known status, and ``params.toml``
    the parameter set recorded in the summary.

    Parameters
    ----------
    path : str or Path
        The result directory.

    Returns
    -------
    SimulationResult
        The stored run, of the type :func:`vfm_analysis.simulate` returns: its
        arrays bit for bit, its summary and actuation record, and ``params``
        those of ``params.toml``. What ``summary.json`` adds (the version,
        the command line) is read with :mod:`json`.

    Raises
    ------
    ValueError
        One line naming the file and what is wrong with it.
    """
    from vfm_analysis.simulation.result import SimulationResult

    path = Path(path)
    if not path.is_dir():
        raise ValueError(f"{path} is not a result directory: it {'is a file' if path.exists() else 'does not exist'}")
    for name in RESULT_FILES:
        if not (path / name).is_file():
            raise ValueError(f"{path} is not a result directory: {name} is missing")
    data = _read_arrays(path / "result.npz")
    summary = _read_summary(path / "summary.json")
    params = load_params(path / "params.toml")
    if not _same_params(summary.get("params"), params):
        raise ValueError(f"{path / 'params.toml'} differs from the parameter set recorded in summary.json "
                         f"(truncated or edited?)")
    n = data["t"].size
    if summary.get("intervals") is not None and summary["intervals"] != data["x"].size - 1:
        raise ValueError(f"{path}: summary.json says intervals = {summary['intervals']!r} but result.npz has "
                         f"{data['x'].size} grid points")
    if summary.get("t_last") is not None and n and summary["t_last"] != float(data["t"][-1]):
        raise ValueError(f"{path}: summary.json ends at t = {summary['t_last']!r} s but result.npz at "
                         f"{float(data['t'][-1])!r} s (files from different runs?)")
    return SimulationResult.from_arrays(data, summary, params)


def _same_params(recorded, params: Params) -> bool:
    """Whether the parameter set recorded in ``summary.json`` is ``params`` (True when none is recorded).

    A file written before a table or key existed records the parameters of
    its time: the keys it leaves out take their defaults, as they do in its
    ``params.toml`` (a key since removed makes it a different set).
    """
    if recorded is None or recorded == asdict(params):
        return True
    try:
        return asdict(from_dict(recorded)) == asdict(params)
    except (ValueError, TypeError):
        return False


_FIELDS = ("w", "w_t", "v", *VOLTAGE_RECORD_ARRAYS)  # arrays of shape (len(t), len(x)); the others (len(t),) but x


def _read_arrays(npz_path: Path) -> dict:
    try:
        with np.load(npz_path, allow_pickle=False) as npz:
            names = tuple(npz.files)
            data = {name: npz[name] for name in names}
    except (AttributeError, TypeError):  # np.load gave a plain array: a .npy, not an archive
        raise ValueError(f"{npz_path} is not an .npz archive of named arrays") from None
    except OSError as exc:
        if exc.strerror is None:  # zipfile reports some damage as a bare OSError
            raise ValueError(f"{npz_path} is damaged or truncated ({_first_line(exc)})") from None
        raise ValueError(f"cannot read {npz_path}: {exc.strerror}") from None
    except (ValueError, EOFError, KeyError, zipfile.BadZipFile, zlib.error) as exc:
        raise ValueError(f"{npz_path} is damaged or truncated ({_first_line(exc)})") from None
    if names == _RESULT_ARRAYS_V1 and data["w"].ndim == 2:  # an older file: the tip column is w_L
        data["w_L"] = data["w"][:, -1].copy()
        names = _RESULT_ARRAYS_V2
    if names == _RESULT_ARRAYS_V2 and data["t"].ndim == 1:  # written before damping: nothing dissipated
        data["dissipated"] = np.zeros(data["t"].shape)
        data = {name: data[name] for name in RESULT_ARRAYS}
    elif names[: len(RESULT_ARRAYS)] != RESULT_ARRAYS or (names[len(RESULT_ARRAYS):]
                                                          and names[len(RESULT_ARRAYS):] not in ACTUATION_LAYOUTS):
        raise ValueError(f"{npz_path} holds {sorted(names)}, expected {list(RESULT_ARRAYS)} (and, after them, "
                         f"an actuation record: {', '.join(RECORD_ARRAYS + VOLTAGE_RECORD_ARRAYS)})")
    t, x = data["t"], data["x"]
    if t.ndim != 1 or t.size < 1 or x.ndim != 1 or x.size < 2:
        raise ValueError(f"{npz_path}: t and x must be non-empty 1-D arrays, got shapes {t.shape} and {x.shape}")
    for name, a in data.items():
        expected = (t.size, x.size) if name in _FIELDS else x.shape if name == "x" else t.shape
        if a.shape != expected:
            raise ValueError(f"{npz_path}: {name} has shape {a.shape}, expected {expected}")
        if a.dtype.kind != "f":
            raise ValueError(f"{npz_path}: {name} has dtype {a.dtype}, expected floating point")
    if not np.array_equal(data["w_L"], data["w"][:, -1], equal_nan=True):
        raise ValueError(f"{npz_path}: w_L differs from the tip column of w (mixed-up or edited file)")
    return data


def _read_summary(json_path: Path) -> dict:
    from vfm_analysis.simulation.result import STATUSES  # here: io is imported by light-weight tools too

    try:
        summary = json.loads(json_path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise ValueError(f"cannot read {json_path}: {exc.strerror or exc}") from None
    except (UnicodeDecodeError, ValueError) as exc:
        raise ValueError(f"{json_path} is damaged or truncated ({_first_line(exc)})") from None
    if not isinstance(summary, dict):
        raise ValueError(f"{json_path} must hold a JSON object, got {type(summary).__name__}")
    status = summary.get("status")
    if status not in STATUSES:
        raise ValueError(f"{json_path}: status {status!r} is not one of {', '.join(STATUSES)}")
    case = summary.get("case")
    if not isinstance(case, str) or not case.strip():  # a paper case, or the name of a user's controller
        raise ValueError(f"{json_path}: case {case!r} must be a case (open, pid, proposed) or a controller's name")
    return summary


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__

def save_params(p: Params, path: str | Path) -> None:
    """Write parameters to a TOML file, atomically (a temporary sibling renamed into place).

    A failed write (a full disk, a read-only folder) leaves ``path`` as it was.

    Parameters
    ----------
    p : Params
        The parameters.
    path : str or Path
        The TOML file (replaced if it exists; never through a link).
    """
    if Path(path).is_dir():
        raise ValueError(f"parameter file {path} is a directory")
    (path,) = check_files([path], force=True)  # resolved once; never through a link, a FIFO or a device
    with atomic_file(path) as tmp:
        tmp.write_text(to_toml(p), encoding="utf-8")
